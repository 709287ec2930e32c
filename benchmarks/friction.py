"""Coulomb friction in the model against the frictionless model and the exact rod, and plans
of targets that need friction (docs/friction.md).

    python benchmarks/friction.py [--only mu0 | onset | suite] [--quick] [--mu0-scenarios 10]
        [--targets 10] [--starts 64] [--seed 0] [--cache]

Three sections, each in ``benchmarks/results/friction.md`` (``--only`` reruns one section and
keeps the others' text):

- ``mu0``: on the planted suites of ``benchmarks/planning_suite.py`` (the one-module suite with
  its targets moved onto the rod, ``--targets rod``, and the three-module ``arm3`` suite), the
  statics of the planted forces and the plans with every obstacle's ``friction = 0`` against
  the same obstacles without the key; and the frictional statics from rest with mu = 0
  (``solve_frictional``) against the frictionless contact-adapted statics
  (``solve_statics_adapted``) for the same forces.
- ``onset``: the load at which a contact first slips, the model against the exact rod
  (``smoothcurve.reference``), each to 1e-7 in the load factor: (a) the two-module wall case
  of tests/test_exact_rod_friction.py (``slip_onset`` of both); (b) a post, loaded until its
  contact slides, then unloaded: the onset of the backward slip, bisected in both along the
  same load path; (c) a three-module arm whose tip touches a wall (``slip_onset`` of both).
- ``suite``: one-module targets on a post that only friction holds: the exact rod's tip after
  a witness schedule from rest (a ramp to G, on which the contact slides, then a leg to F on
  which it sticks with |f_t| in [0.3, 0.9] mu f_n, mu = 0.5), planned by ``smoothcurve.plan``
  with mu = 0 and with mu = 0.5; the frictional plan's schedule is followed on the exact rod.

The friction cases use modules with k_axial = 1e8 N/m (lengths L0 to 1e-6): the exact rod's
ramp from rest keeps its lengths, and a frictional equilibrium depends on the length path.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import re
import time
from pathlib import Path

import jax
import numpy as np
from _machine import RESULTS, machine, write_result

import smoothcurve as sc
from smoothcurve.reference import exact_rod
from smoothcurve.reference import slip_onset as rod_slip_onset
from smoothcurve.statics.adapted import solve_statics_adapted
from smoothcurve.statics.friction import slip_onset, solve_frictional

HERE = Path(__file__).parent
K_AXIAL = 1e8  # N/m: lengths L0 + (N_a1 + N_a2) / K_AXIAL, within 1e-6 of L0
# N/m: the tip-on-a-wall cases, whose pinned tip is stiff: a length 1e-6 off moves f_t by 3e-4
K_AXIAL_WALL = 1e12
EI, D = 1.0, 0.05  # N m^2, m
BISECT_TOL = 1e-7  # the onset's load factor
MU_SUITE = 0.5
STICK_RANGE = (0.3, 0.9)  # |f_t| / (mu f_n) of a suite target's sticking contact
ROD_LEG_STEPS = 10  # exact-rod steps per leg after the first (which is a ramp of 20)
SECTIONS = ("mu0", "onset", "suite")
LEG = (2.0, 10.0)  # N: the length of the witness's leg G -> F


def timed(fun, *args, **kwargs):
    t0 = time.perf_counter()
    out = fun(*args, **kwargs)
    return out, time.perf_counter() - t0


def couples_of(forces) -> np.ndarray:
    """Each module's actuator couple M_a = d (N_a2 - N_a1) [N m] of (M, 2) forces [N]."""
    F = np.reshape(np.asarray(forces, dtype=float), (-1, 2))
    return D * (F[:, 1] - F[:, 0])


def lengths_of(L0, forces) -> np.ndarray:
    """Each module's length L0 + (N_a1 + N_a2) / k_axial [m]."""
    F = np.reshape(np.asarray(forces, dtype=float), (-1, 2))
    return np.broadcast_to(np.asarray(L0, dtype=float), (F.shape[0],)) + F.sum(1) / K_AXIAL


def rod_follow(L0, obstacles, schedule, mu, steps=20, leg_steps=ROD_LEG_STEPS, previous=None):
    """The exact rod along ``schedule`` ((legs, M, 2) waypoints [N]): the ramp from rest to the
    first in ``steps`` steps (lengths those of the first waypoint), each next leg in
    ``leg_steps`` steps with the model's lengths and couples at each step. Returns the
    RodSolution at each waypoint (None from the first that fails)."""
    out, sol = [], previous
    start = None if previous is None else schedule[0]
    for j, w in enumerate(schedule):
        w = np.asarray(w, dtype=float)
        if sol is None:
            sol = exact_rod(lengths_of(L0, w), EI, couples_of(w), obstacles, friction=mu,
                            steps=steps)  # fmt: skip
        else:
            a = np.asarray(schedule[j - 1] if j else start, dtype=float)
            for k in range(1, leg_steps + 1):
                f = a + k / leg_steps * (w - a)
                sol = exact_rod(lengths_of(L0, f), EI, couples_of(f), obstacles, friction=mu,
                                previous=sol)  # fmt: skip
                if not sol.converged:
                    break
        if not sol.converged:
            return out + [None] * (len(schedule) - j)
        out.append(sol)
    return out


# --- section 1: mu = 0 ------------------------------------------------------------------------


def _strip(obstacles, mu=None):
    """The obstacles rebuilt from their JSON without the friction key, or with friction mu."""
    items = []
    for item in obstacles.to_json():
        item = {k: v for k, v in item.items() if k != "friction"}
        if mu is not None:
            item["friction"] = mu
        items.append(item)
    return sc.Obstacles.from_list(items)


def _contacts_of(sol) -> np.ndarray:
    return np.array([[float(s), float(f)] for s, f, _ in sol.contacts]).reshape(-1, 2)


def _tip_diff(a, b) -> float:
    d = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    d[2] = math.atan2(math.sin(d[2]), math.cos(d[2]))
    return float(np.max(np.abs(d)))


def mu0_suite(name, problems, starts, scenarios):
    """Per scenario: statics with and without the key, plans with and without it, and the
    frictional path with mu = 0 against the adapted statics. Returns (rows, timings)."""
    rows = []
    for i, (problem, forces) in enumerate(problems[:scenarios]):
        seg = problem.segment
        L0 = float(np.sum(seg.L0))
        bare, zero = _strip(problem.obstacles), _strip(problem.obstacles, 0.0)
        s_b, t_sb = timed(sc.solve_statics, seg, forces, bare)
        s_z, t_sz = timed(sc.solve_statics, seg, forces, zero)
        cb, cz = _contacts_of(s_b), _contacts_of(s_z)
        statics_d = max(
            _tip_diff(s_b.tip_pose, s_z.tip_pose),
            float(np.max(np.abs(cb - cz), initial=0.0)) if cb.shape == cz.shape else math.inf,
        )
        p_b = dataclasses.replace(problem, obstacles=bare)
        p_z = dataclasses.replace(problem, obstacles=zero)
        r_b, t_pb = timed(sc.plan, p_b, jax.random.key(i), starts)
        r_z, t_pz = timed(sc.plan, p_z, jax.random.key(i), starts)
        plan_d = max(
            _tip_diff(r_b.tip_pose, r_z.tip_pose),
            float(np.max(np.abs(np.asarray(r_b.forces) - np.asarray(r_z.forces)))),
        )
        eq, t_fr = timed(solve_frictional, seg, forces, zero)
        (_, ref), t_ad = timed(solve_statics_adapted, seg, forces, bare)
        fr_d = _tip_diff(eq.tip_pose, ref.tip_pose)
        n_fr = sum(c.state != "separated" for c in eq.contacts)
        n_ad = int(np.sum(np.abs(np.asarray(ref.contact_force)) > 0))
        rows.append(
            dict(
                suite=name, i=i, L0=L0, statics_d=statics_d, plan_d=plan_d,
                status=(r_b.status.name, r_z.status.name), fr_d=fr_d,
                fr_status=eq.status.name, ad_residual=float(ref.residual),
                contacts=(n_fr, n_ad), t=(t_sb, t_sz, t_pb, t_pz, t_fr, t_ad),
                compile=(r_b.compile_s, r_z.compile_s), solve=(r_b.solve_s, r_z.solve_s),
            )
        )  # fmt: skip
        print(
            f"{name} {i:2d}: statics {statics_d:.1e}  plans {r_b.status.name}/"
            f"{r_z.status.name} {plan_d:.1e}  frictional(mu=0) - adapted {fr_d:.1e} "
            f"({eq.status.name}, contacts {n_fr}/{n_ad})  [{t_pb:.1f} s, {t_pz:.1f} s]",
            flush=True,
        )
    return rows


def section_mu0(args) -> list:
    from planning_suite import arm_of, load_or_build, rod_planted

    n = args.mu0_scenarios
    rows = []
    suite, _ = load_or_build(20, args.seed, 1)
    one = []
    for s in suite:
        problem, _ = rod_planted(s)
        if problem is not None:
            one.append((problem, np.asarray(s.forces)))
    rows += mu0_suite("rod (1 module)", one, args.starts, n)
    suite3, _ = load_or_build(20, args.seed, 3)
    three = [(s.problem, np.asarray(s.forces)) for s in suite3]
    rows += mu0_suite("arm3", three, args.starts, n)
    assert arm_of  # the suites' arms are planning_suite's

    tol = 1e-6
    lines = [
        "## 1. mu = 0 equals today's answers",
        "",
        f"Command: `python benchmarks/friction.py --only mu0 --mu0-scenarios {n} --starts "
        f"{args.starts} --seed {args.seed}`. Machine: {machine()}.",
        "",
        "Scenes: the first "
        f"{n} scenarios of `benchmarks/planning_suite.py`'s one-module suite with its targets "
        "on the rod (`--targets rod`, seed 0, the planted forces; unplanted ones skipped) and "
        "of its three-module `arm3` suite (seed 0). *key*: the obstacles rebuilt from their "
        "JSON without the `friction` key; *mu = 0*: with `friction = 0.0`. Statics: "
        "`sc.solve_statics` (the global model) of the planted forces; plans: "
        f"`sc.plan(problem, key(i), {args.starts})` (contact-adapted, verified). Largest "
        "difference: max over tip pose [m, m, rad] and contact (sigma, force) or plan forces "
        "[N]. Frictional: `solve_frictional` from rest (20 steps) with mu = 0 against "
        "`solve_statics_adapted`, tip pose.",
        "",
        "| suite | scenarios | statics: largest difference | plans: largest difference | "
        "plan statuses equal | frictional mu = 0 vs adapted: largest tip difference, same "
        f"branch (<= {tol:g} L0) | branch disagreements | median plan [s] (key, mu = 0) | "
        "median frictional / adapted statics [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name in dict.fromkeys(r["suite"] for r in rows):
        rs = [r for r in rows if r["suite"] == name]
        same = [r for r in rs if r["fr_d"] <= tol * r["L0"]]
        other = [r for r in rs if r["fr_d"] > tol * r["L0"]]
        t = np.array([r["t"] for r in rs])
        lines.append(
            f"| {name} | {len(rs)} | {max(r['statics_d'] for r in rs):.1e} | "
            f"{max(r['plan_d'] for r in rs):.1e} | "
            f"{sum(r['status'][0] == r['status'][1] for r in rs)}/{len(rs)} | "
            + (f"{max(r['fr_d'] for r in same):.1e} ({len(same)})" if same else "- (0)")
            + f" | {len(other)} | {np.median(t[1:, 2]):.2f}, {np.median(t[1:, 3]):.2f} | "
            f"{np.median(t[1:, 4]):.2f} / {np.median(t[1:, 5]):.2f} |"
        )
    lines += ["", "Per scenario:", ""]
    lines += [
        "| suite | # | statics | plans (status key / mu = 0) | plan difference | frictional "
        "mu = 0 status | tip: frictional - adapted [m] | contacts (frictional, adapted) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['suite']} | {r['i']} | {r['statics_d']:.1e} | {r['status'][0].lower()} / "
            f"{r['status'][1].lower()} | {r['plan_d']:.1e} | {r['fr_status'].lower()} | "
            f"{r['fr_d']:.1e} | {r['contacts'][0]}, {r['contacts'][1]} |"
        )
    first = [r for r in rows if r["i"] == 0]
    lines += [
        "",
        "First scenario of each suite (compile included): "
        + "; ".join(
            f"{r['suite']}: plan {r['t'][2]:.1f} s (compile {r['compile'][0]:.1f} s), "
            f"frictional statics {r['t'][4]:.1f} s, adapted statics {r['t'][5]:.1f} s"
            for r in first
        )
        + ". The medians leave the first scenario out.",
    ]
    return lines


# --- section 2: the onset of slip -------------------------------------------------------------


def _wall_case():
    """tests/test_exact_rod_friction.py's wall: through the free tip at a base couple of 2 N m,
    outward normal at -70 degrees."""
    m, L = 2.0, 0.5
    a = m * L
    p = [math.sin(a) / m + L * math.cos(a), (1 - math.cos(a)) / m + L * math.sin(a)]
    ang = math.radians(-70.0)
    return {"type": "halfplane", "point": p, "normal": [math.cos(ang), math.sin(ang)]}


def _arm(M, L0):
    return sc.Arm.uniform(sc.Segment(EI=EI, k_axial=K_AXIAL_WALL, L0=L0, d=D, n_modes=3), M)


def onset_by_ramp(label, M, L0, final_couples, obstacle, mu):
    """slip_onset of the model and of the exact rod along the ramp from rest to
    ``final_couples`` [N m] (the model's forces N = [0, M_a / d])."""
    arm = _arm(M, L0)
    forces = np.stack([np.zeros(M), np.asarray(final_couples) / D], axis=1)
    obs = sc.Obstacles.from_list([dict(obstacle, friction=mu)])
    m1, t_first = timed(slip_onset, arm, forces, obs, rtol=BISECT_TOL)
    m2, t_model = timed(slip_onset, arm, forces, obs, rtol=BISECT_TOL)
    rod, t_rod = timed(rod_slip_onset, [L0] * M, EI, final_couples, [obstacle], mu, rtol=BISECT_TOL)
    ref = np.asarray(final_couples, dtype=float)
    lam_m, lam_r = m2.load_factor, rod.load_factor
    c = m2.contact
    return dict(
        case=label, what="ramp from rest", lam=(lam_m, lam_r),
        load=(None if lam_m is None else lam_m * ref[0], None if lam_r is None else lam_r * ref[0]),
        t=(t_first, t_model, t_rod), rod_ok=rod.converged, rod_msg=rod.message,
        where=("tip" if c is not None and c.at_tip else f"module {c.module}, sigma {c.sigma:.3f}")
        if c is not None else "-",
        same=m1.load_factor == m2.load_factor,
    )  # fmt: skip


def _bisect(slips, tol=BISECT_TOL):
    """The smallest lambda in [0, 1] at which ``slips(lambda)`` holds (slips(0) False, slips(1)
    True), to ``tol``; and the number of trials."""
    lo, hi, n = 0.0, 1.0, 0
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        n += 1
        lo, hi = (lo, mid) if slips(mid) else (mid, hi)
    return 0.5 * (lo + hi), n


def onset_on_unloading(label, center, radius, G, H, mu):
    """A post: the ramp from rest to G [N] (the contact slides as it loads), then the straight
    path G -> H: the load factor on it at which the contact, sticking since G, slips back;
    bisected in the model (``solve_frictional(previous=)``, one step) and in the exact rod
    (``exact_rod(previous=)``, one step, the model's lengths)."""
    seg = sc.Segment(EI=EI, k_axial=K_AXIAL, L0=1.0, d=D, n_modes=3)
    obs = sc.Obstacles.from_list([sc.Circle(tuple(center), radius, friction=mu)])
    G, H = np.asarray(G, float), np.asarray(H, float)

    def path(lam):
        return G + lam * (H - G)

    def run_model():
        eq_g = solve_frictional(seg, G, obs)

        def slips(lam):
            eq = solve_frictional(seg, path(lam), obs, previous=eq_g)
            assert eq.status.successful, eq.reason
            return eq.contacts[0].state == "slip"

        return eq_g, _bisect(slips)

    (eq_g, (lam_first, _)), t_first = timed(run_model)
    (eq_g, (lam_m, n_m)), t_model = timed(run_model)
    rods = [(tuple(center), radius)]

    def run_rod():
        (sol_g,) = rod_follow(1.0, rods, [G], mu)

        def slips(lam):
            f = path(lam)
            sol = exact_rod(lengths_of(1.0, f), EI, couples_of(f), rods, friction=mu,
                            previous=sol_g)  # fmt: skip
            assert sol.converged, sol.message
            return sol.contacts[0].state == "slip"

        return sol_g, _bisect(slips)

    (sol_g, (lam_r, n_r)), t_rod = timed(run_rod)
    c, rc = eq_g.contacts[0], sol_g.contacts[0]
    M_of = lambda lam: float(couples_of(path(lam))[0])  # noqa: E731
    return dict(
        case=label, what=f"unloading from G = {G.tolist()} N towards H = {H.tolist()} N",
        lam=(lam_m, lam_r), load=(M_of(lam_m), M_of(lam_r)), t=(t_first, t_model, t_rod),
        rod_ok=True, rod_msg="converged", where=f"module 0, sigma {c.sigma:.3f}",
        same=lam_first == lam_m, trials=(n_m, n_r), couple_g=M_of(0.0),
        at_g=(c.state, c.normal_force, c.friction_force, rc.state, rc.force, rc.friction_force),
    )  # fmt: skip


def section_onset(args) -> list:
    rows = []
    wall = _wall_case()
    rows.append(onset_by_ramp("(a) wall, two 0.5 m modules, mu = 0.3", 2, 0.5, [3.5, 0.0],
                              wall, 0.3))  # fmt: skip
    print(rows[-1], flush=True)
    post_c, post_r = (0.223671, 0.223591), 0.179477
    G = np.array([0.164, 51.444])
    rows.append(onset_on_unloading("(b) post, one 1 m module, mu = 0.3", post_c, post_r, G,
                                   0.9 * G, 0.3))  # fmt: skip
    print(rows[-1], flush=True)
    # (c) three modules of 1/3 m, couples [2, 1, 0] N m ramped to 3x; the wall through the free
    # tip at the 1x couples, outward normal at -98 degrees
    free = exact_rod([1 / 3] * 3, EI, [2.0, 1.0, 0.0])
    ang = math.radians(-98.0)
    wall3 = {"type": "halfplane", "point": free.tip_pose[:2].tolist(),
             "normal": [math.cos(ang), math.sin(ang)]}  # fmt: skip
    rows.append(onset_by_ramp("(c) wall, three 1/3 m modules, mu = 0.3", 3, 1 / 3,
                              [6.0, 3.0, 0.0], wall3, 0.3))  # fmt: skip
    print(rows[-1], flush=True)
    lines = [
        "## 2. Onset of slip: the model against the exact rod",
        "",
        f"Command: `python benchmarks/friction.py --only onset`. Machine: {machine()}.",
        "",
        f"Modules: EI = {EI} N m^2, d = {D} m, k_axial = {K_AXIAL_WALL:g} N/m ((a), (c)) and "
        f"{K_AXIAL:g} N/m ((b)), 3 modes; actuator "
        "forces N = [0, M_a / d]. The onset's load factor lambda to 1e-7 in both (the "
        "model's `slip_onset(rtol=1e-7)` and the rod's `slip_onset(rtol=1e-7)`; in (b) "
        "bisection on the contact's state after one load step from G, to 1e-7 in lambda, "
        "in both). Onset load: the base module's couple M_a [N m] at the onset. Model "
        "time: the second call (the first, compile included, in brackets).",
        "",
        "- (a) the wall case of tests/test_exact_rod_friction.py: the base couple ramped to "
        "3.5 N m, the tip on a half-plane through the free tip at 2 N m, normal at -70 deg.",
        f"- (b) the post of smoothcurve/examples/on_the_rod.toml (centre {post_c}, r = "
        f"{post_r} m): forces ramped from rest to G = {G.tolist()} N (20 steps; the contact "
        "slides, towards the base), then unloaded along G -> 0.9 G: the contact sticks, "
        "then slips forwards; lambda is the fraction of the way to 0.9 G.",
        "- (c) three 1/3 m modules, couples [2, 1, 0] N m ramped to [6, 3, 0] N m, the tip on "
        "a half-plane through the free tip at [2, 1, 0] N m, normal at -98 deg.",
        "",
        "| case | where | onset lambda: model | exact rod | onset M_a [N m]: model | exact "
        "rod | relative difference of M_a | of the load change since G (b) | model [s] "
        "(first) | exact rod [s] |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lm, lr = r["lam"]
        Mm, Mr = r["load"]
        if lm is None or lr is None:
            rel, rel_d = "-", "-"
        else:
            rel = f"{abs(Mm - Mr) / abs(Mr):.1e}"
            rel_d = "-"
            if "couple_g" in r:
                rel_d = f"{abs(Mm - Mr) / abs(Mr - r['couple_g']):.1e}"
        fmt = lambda v, p=10: "none" if v is None else f"{v:.{p}f}"  # noqa: E731
        lines.append(
            f"| {r['case']} | {r['where']} | {fmt(lm)} | {fmt(lr)} | {fmt(Mm)} | {fmt(Mr)} | "
            f"{rel} | {rel_d} | {r['t'][1]:.2f} ({r['t'][0]:.1f}) | {r['t'][2]:.2f} |"
        )
    b = rows[1]
    cs = b["at_g"]
    lines += [
        "",
        f"(b) at G: model contact {cs[0]}, f_n = {cs[1]:.6f} N, f_t = {cs[2]:.6f} N; exact rod "
        f"{cs[3]}, f_n = {cs[4]:.6f} N, f_t = {cs[5]:.6f} N. Bisection trials: "
        f"{b['trials'][0]} (model), {b['trials'][1]} (rod). The first and second model calls "
        "give the same lambda: "
        + ", ".join(f"{r['case'][:3]} {'yes' if r['same'] else 'no'}" for r in rows)
        + ".",
    ]
    return lines


# --- section 3: targets that need friction ----------------------------------------------------


def _suite_segment():
    return sc.Segment(EI=EI, k_axial=K_AXIAL, L0=1.0, d=D, n_modes=3)


def draw_targets(n, seed, starts, off_reach=0.0, max_draws=600):
    """Witness schedules [G, F] on a post, each checked in the model and on the exact rod:
    the contact slides on the ramp to G and sticks on the leg to F with |f_t| / (mu f_n) in
    STICK_RANGE at F (both). The target is the exact rod's tip at F; with ``off_reach`` > 0
    kept only where the frictionless planner's best (``sc.plan(problem with mu = 0, 0,
    starts)``) misses it by more than ``off_reach`` times the plan's tolerances."""
    seg = _suite_segment()
    rng = np.random.default_rng(seed)
    out, draws = [], 0
    why = dict.fromkeys(["scene", "G not one slipping contact", "F not one sticking contact",
                         "stick outside the range or f_n > 20 N", "exact rod differs",
                         "frictionless planner reaches it"], 0)  # fmt: skip
    while len(out) < n and draws < max_draws:
        draws += 1
        center = np.array([0.2237, 0.2236]) + rng.uniform(-0.06, 0.06, 2)
        radius = float(rng.uniform(0.12, 0.22))
        if center[1] - radius < 0.02 or np.linalg.norm(center) < 1.1 * radius:
            why["scene"] += 1
            continue
        G = np.array([rng.uniform(0.0, 5.0), rng.uniform(35.0, 58.0)])
        ang = rng.uniform(0, 2 * np.pi)
        F = np.clip(G + rng.uniform(*LEG) * np.array([np.cos(ang), np.sin(ang)]), 0, 60)
        obs = sc.Obstacles.from_list([sc.Circle(tuple(center), radius, friction=MU_SUITE)])
        eq_g = solve_frictional(seg, G, obs)
        if not eq_g.status.successful or [c.state for c in eq_g.active] != ["slip"]:
            why["G not one slipping contact"] += 1
            continue
        eq_f = solve_frictional(seg, F, obs, previous=eq_g, steps=10)
        if not eq_f.status.successful or [c.state for c in eq_f.active] != ["stick"]:
            why["F not one sticking contact"] += 1
            continue
        used = eq_f.active[0].friction_used
        if not STICK_RANGE[0] <= used <= STICK_RANGE[1] or eq_f.active[0].normal_force > 20:
            why["stick outside the range or f_n > 20 N"] += 1
            continue
        rods = [(tuple(center), radius)]
        sol_g, sol_f = rod_follow(1.0, rods, [G, F], MU_SUITE)
        if sol_f is None or len(sol_f.contacts) != 1 or sol_f.contacts[0].state != "stick":
            why["exact rod differs"] += 1
            continue
        rc = sol_f.contacts[0]
        rod_used = abs(rc.friction_force) / (MU_SUITE * rc.force)
        if not STICK_RANGE[0] <= rod_used <= STICK_RANGE[1]:
            why["exact rod differs"] += 1
            continue
        t = dict(center=center.tolist(), radius=radius, target=sol_f.tip_pose.tolist())
        if off_reach > 0:
            free = sc.plan(_problem(t, 0.0), 0, starts)
            if free.position_error <= off_reach * 1e-3 and free.heading_error <= off_reach * 1e-2:
                why["frictionless planner reaches it"] += 1
                continue
        out.append(
            dict(
                center=center.tolist(), radius=radius, G=G.tolist(), F=F.tolist(),
                target=sol_f.tip_pose.tolist(), model_tip=eq_f.tip_pose.tolist(),
                friction_used=[float(used), float(rod_used)],
                f_n=[float(eq_f.active[0].normal_force), float(rc.force)],
                sigma=[float(eq_f.active[0].sigma), float(rc.arc_fraction)],
            )
        )  # fmt: skip
        print(f"target {len(out) - 1} (draw {draws}): used {used:.2f} (rod {rod_used:.2f})",
              flush=True)  # fmt: skip
    return out, (draws, why)


def load_or_draw(n, seed, starts, off_reach=0.0):
    tag = "" if off_reach == 0 else f"_off{off_reach:g}_starts{starts}"
    path = HERE / "data" / f"friction_suite{tag}_seed{seed}_n{n}.json"
    if path.exists():
        data = json.loads(path.read_text())
        return data["targets"], (data["draws"], data["rejected"]), path, 0.0
    t0 = time.perf_counter()
    targets, (draws, why) = draw_targets(n, seed, starts, off_reach)
    path.write_text(json.dumps({"targets": targets, "draws": draws, "rejected": why}, indent=1))
    draws = (draws, why)
    return targets, draws, path, time.perf_counter() - t0


def _problem(t, mu):
    obs = sc.Obstacles.from_list([sc.Circle(tuple(t["center"]), t["radius"], friction=mu)])
    return sc.PlanningProblem(segment=_suite_segment(), target=tuple(t["target"]), obstacles=obs)


def section_suite(args) -> list:
    n = args.targets
    targets, (draws, why), path, build_s = load_or_draw(n, args.seed, args.starts, args.off_reach)
    rejected = "; ".join(f"{k}: {v}" for k, v in why.items() if v)
    if not targets:
        return [
            "## 3. A planted suite of targets that need friction",
            "",
            f"No target kept of {draws} draws (rejected: {rejected}).",
        ]
    print(f"{len(targets)} targets from {draws} draws ({path}), built in {build_s:.0f} s")
    rows, first = [], {}
    for i, t in enumerate(targets):
        row = dict(i=i)
        for name, mu in (("free", 0.0), ("friction", MU_SUITE)):
            problem = _problem(t, mu)
            r, wall = timed(sc.plan, problem, 0, args.starts, tolerances=args.tol)
            if i == 0:
                first[name] = (wall, r.compile_s)
                r, wall = timed(sc.plan, problem, 0, args.starts, tolerances=args.tol)
            row[name] = (r, wall)
        r = row["friction"][0]
        rod_d = math.nan
        if r.friction is not None:
            sols = rod_follow(1.0, [(tuple(t["center"]), t["radius"])],
                              np.asarray(r.friction["schedule"]), MU_SUITE)  # fmt: skip
            if sols[-1] is not None:
                rod_d = float(np.hypot(*(sols[-1].tip_pose[:2] - np.asarray(t["target"][:2]))))
                row["rod_state"] = [c.state for c in sols[-1].contacts]
        row["rod_d"] = rod_d
        rows.append(row)
        f = row["free"][0]
        print(
            f"{i:2d}: mu=0 {f.status.name} ({f.position_error:.1e} m, {row['free'][1]:.1f} s) | "
            f"mu={MU_SUITE} {r.status.name} ({r.position_error:.1e} m, {row['friction'][1]:.1f}"
            f" s) exact rod {rod_d:.1e} m",
            flush=True,
        )
    free_solved = sum(r["free"][0].status.name == "SOLVED" for r in rows)
    solved = sum(r["friction"][0].status.name == "SOLVED" for r in rows)
    held = sum(r["friction"][0].status.name == "SOLVED" and r["rod_d"] <= 1e-4 for r in rows)
    t_free = np.median([r["free"][1] for r in rows])
    t_fr = np.median([r["friction"][1] for r in rows])
    s_free = np.median([r["free"][0].solve_s for r in rows])
    s_fr = np.median([r["friction"][0].solve_s for r in rows])
    lines = [
        "## 3. A planted suite of targets that need friction",
        "",
        f"Command: `python benchmarks/friction.py --only suite --targets {n} --starts "
        f"{args.starts} --seed {args.seed}"
        + ("" if args.off_reach == 0 else f" --off-reach {args.off_reach:g}")
        + ("" if args.position_tol is None else f" --position-tol {args.position_tol:g}")
        + ("" if args.heading_tol is None else f" --heading-tol {args.heading_tol:g}")
        + f"`. Machine: {machine()}.",
        "",
        f"Scenes: one 1 m module (EI = {EI} N m^2, d = {D} m, k_axial = {K_AXIAL:g} N/m, 3 "
        "modes), a post drawn around the example's (centre (0.2237, 0.2236) +- 0.06 m, r in "
        f"[0.12, 0.22] m), mu = {MU_SUITE}. Witness: forces ramped from rest to G (N_a1 in "
        f"[0, 5] N, N_a2 in [35, 58] N; the contact must slide), then a leg to F = G + "
        f"{LEG[0]:g}..{LEG[1]:g} N in a random direction, on which it must stick with "
        "|f_t| / (mu f_n) in "
        f"{list(STICK_RANGE)} at F, in the model (`solve_frictional`) and on the exact rod "
        "(the ramp in 20 steps, the leg in 10, the model's lengths), f_n <= 20 N. Target: "
        "the exact rod's tip at F"
        + (
            ""
            if args.off_reach == 0
            else f", kept only where the frictionless planner's best (`sc.plan(problem with "
            f"mu = 0, 0, {args.starts})`) misses it by more than {args.off_reach:g} x its "
            "tolerance (position or heading): the frictionless column's not_reached is by "
            "construction"
        )
        + f". {len(targets)} targets kept of {draws} draws (rejected: {rejected}; seed "
        f"{args.seed}, `{path.relative_to(HERE.parent)}`). Plans: `sc.plan(problem, 0, "
        f"{args.starts})` with the post's friction 0 (frictionless) and {MU_SUITE} "
        f"(frictional), defaults otherwise (contact-adapted, verified), tolerances "
        f"{args.tol.position:g} L0 and {args.tol.heading:g} rad. Exact rod: the frictional "
        "plan's schedule followed from rest (20 steps, "
        "then 10 a leg), its tip against the target. Times: wall clock of `sc.plan` (target "
        "0 planned twice, the second counted; its first call in the table: compile included "
        "unless the suite was drawn in the same run, which compiles the frictionless planner).",
        "",
        "| measure | frictionless (mu = 0) | frictional (mu = 0.5) |",
        "| --- | --- | --- |",
        f"| SOLVED | {free_solved}/{len(rows)} | {solved}/{len(rows)} |",
        f"| SOLVED and the schedule holds on the exact rod within 1e-4 L0 | - | "
        f"{held}/{len(rows)} |",
        f"| median plan, wall clock [s] | {t_free:.2f} | {t_fr:.2f} ({t_fr / t_free:.1f}x) |",
        f"| median `solve_s` [s] | {s_free:.2f} | {s_fr:.2f} |",
        f"| first call, wall clock (compile_s) [s] | {first['free'][0]:.1f} "
        f"({first['free'][1]:.1f}) | {first['friction'][0]:.1f} ({first['friction'][1]:.1f}) |",
        "",
        "| # | witness G -> F [N] | stick used (model, rod) | mu = 0: status, tip error [m] | "
        "mu = 0.5: status | schedule [N] | tip error [m], heading error [rad] | exact rod: "
        "tip from target [m] (contact) | plan [s] (mu = 0, mu = 0.5) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row, t in zip(rows, targets, strict=True):
        f, (r, _) = row["free"][0], row["friction"]
        sched = "-"
        if r.friction is not None:
            sched = " -> ".join(
                "(" + ", ".join(f"{v:.2f}" for v in np.ravel(w)) + ")"
                for w in r.friction["schedule"]
            )
        G, F = t["G"], t["F"]
        lines.append(
            f"| {row['i']} | ({G[0]:.2f}, {G[1]:.2f}) -> ({F[0]:.2f}, {F[1]:.2f}) | "
            f"{t['friction_used'][0]:.2f}, {t['friction_used'][1]:.2f} | "
            f"{f.status.name.lower()}, {f.position_error:.1e} | {r.status.name.lower()} | "
            f"{sched} | {r.position_error:.1e}, {r.heading_error:.1e} | {row['rod_d']:.1e} "
            f"({', '.join(row.get('rod_state', ['-']))}) | {row['free'][1]:.2f}, "
            f"{row['friction'][1]:.2f} |"
        )
    return lines


# --- the file -------------------------------------------------------------------------------


def _merge(sections: dict) -> list:
    """friction.md's sections: those given, the others kept from the file as it is."""
    old = {}
    path = RESULTS / "friction.md"
    if path.exists():
        parts = re.split(r"^<!-- section: (\w+) -->$", path.read_text(), flags=re.M)
        for name, text in zip(parts[1::2], parts[2::2], strict=True):
            old[name] = text.strip("\n").splitlines()
    lines = [
        "# Coulomb friction: mu = 0, the onset of slip against the exact rod, and plans that "
        "need friction",
        "",
        "Written by `python benchmarks/friction.py` (a section at a time with `--only`); "
        "each section gives its command and machine.",
    ]
    for name in SECTIONS:
        body = sections.get(name) or old.get(name)
        if body:
            lines += ["", f"<!-- section: {name} -->", *body]
    return lines


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--only", choices=SECTIONS, default=None)
    ap.add_argument("--quick", action="store_true", help="3 scenarios a mu0 suite, 3 targets")
    ap.add_argument("--mu0-scenarios", type=int, default=10)
    ap.add_argument("--targets", type=int, default=10)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--off-reach",
        type=float,
        default=0.0,
        help="keep only suite targets the frictionless planner misses by this many tolerances",
    )
    ap.add_argument("--cache", action="store_true", help="JAX's persistent compilation cache")
    ap.add_argument(
        "--position-tol",
        type=float,
        default=None,
        help="the suite's plan tolerance in L0 (default Tolerances().position)",
    )
    ap.add_argument(
        "--heading-tol",
        type=float,
        default=None,
        help="the suite's plan tolerance in rad (default Tolerances().heading)",
    )
    args = ap.parse_args()
    tol = sc.Tolerances()
    args.tol = dataclasses.replace(
        tol,
        position=tol.position if args.position_tol is None else args.position_tol,
        heading=tol.heading if args.heading_tol is None else args.heading_tol,
    )
    if args.quick:
        args.mu0_scenarios, args.targets = 3, 3
    if args.cache:
        sc.enable_compilation_cache()
    run = SECTIONS if args.only is None else (args.only,)
    sections = {}
    for name in run:
        t0 = time.perf_counter()
        sections[name] = {"mu0": section_mu0, "onset": section_onset, "suite": section_suite}[name](
            args
        )
        sections[name] += ["", f"Section run time: {time.perf_counter() - t0:.0f} s."]
        write_result("friction.md", _merge(sections), echo=False)
    print("\n".join(_merge(sections)))


if __name__ == "__main__":
    main()
