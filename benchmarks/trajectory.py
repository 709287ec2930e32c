"""Quasi-static trajectories (issue 14): executable schedules from rest by
``smoothcurve.plan_trajectory``, against the naive ramp (plan the final shape, ramp the forces
linearly from zero) and against IPOPT (CasADi) on the same transcription, all checked with the
forward statics.

    python benchmarks/trajectory.py [--targets 10] [--starts 64] [--steps 20] [--rate 6]
        [--modules 1 3] [--seed 0] [--suite reachable | behind | ramp-misses | shape] [--ipopt]
        [--ipopt-cap 120]

Suites:

- ``reachable`` (default): ``smoothcurve.testing.scenarios.planted_trajectories``. Each target
is the
  last shape of a known schedule from rest (straight to a random via point, then to random last
  forces, within the rate) that the forward statics follows step by step, pressed on a circle
  at a pose no contact-free shape reaches. An executable schedule exists by construction. The
  table also says how often the straight ramp of the witness's own last forces gets there.
- ``behind``: the report's scene (``planted_trajectories(scene="behind", ramp_misses=True)``):
  a circle just to one side of the straight arm's line; the witness extends first, slides
  under it and then bends into it, and every target is one that the straight ramp of the
  witness's last forces misses (it bends too early and passes on the circle's other side).
- ``ramp-misses``: the ``reachable`` draws, keeping only targets that the straight ramp of the
  witness's last forces misses: the arm meets the circle on the other side, or takes another
  branch. Such targets are rare: for one module, 100 draws (5.5 min on 2 cores) kept none;
  every draw that passed the other tests was reached by the straight ramp of its own last forces.
- ``shape``: the shape suites of ``benchmarks/planning_suite.py``, keeping the scenarios whose
  arm at rest clears the obstacle. Most of their targets sit on a branch that no force path
  from rest reaches (see the notes it writes).

One module is the reference segment; three modules are thirds of it, three times its k_axial.
A three-module arm reaches nearly every pose near the circle without contact, so its
``reachable`` targets only press on the circle at the end (``ARC_MARGIN``).

``--ipopt``: for each target, the same reference paths as ``plan_trajectory`` (the same key,
both passes, the same plan), each step the same NLP (``_trajectory._step_residual``'s cost,
the planner's equality and inequality rows, the rate as bounds on the forces, the two stages)
solved by IPOPT through CasADi (``benchmarks/planning.py``'s CasADi model of the planner's
rows), one schedule after another in the same order, each judged by the planner's ``_assess``
and checked with the same ``check_executable``, until one is executable or ``--ipopt-cap``
seconds pass. The JAX steps' witness rows (each obstacle's gap at the backbone's gap minimum)
have no smooth CasADi form: IPOPT's steps have 40 check points per module instead of the
planner's panels, so that a shape cannot pass through the circle between them.

``--model``: the model that answers (``plan_trajectory(model=...)``, contact-adapted by
default). ``--rod``: every target is moved onto the exact elastic rod: the witness's schedule
is followed by the exact rod itself (``smoothcurve.reference.exact_rod``, each step in
ROD_SUBSTEPS sub-steps, each solved warm from the one before: a quasi-static follower of the
real rod, independent of the planner's models), and the target is the rod's last tip pose.
The straight ramp of the witness's last forces is followed by the exact rod the same way, and
the table says how often it lands there too. Each schedule's ``verification.exact_rod`` gives
the largest tip deviation of the exact rod from the schedule's steps.

Writes ``benchmarks/results/trajectory.md`` (``trajectory_<suite>_<modules>.md`` for other
choices).
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np
from _machine import machine, write_result

import smoothcurve as sc
from smoothcurve._core.tolerances import Tolerances
from smoothcurve.contact.shapes import min_gap
from smoothcurve.model import body
from smoothcurve.planning.formulation import to_physical, variable_bounds
from smoothcurve.planning.plan import PlanStatus
from smoothcurve.planning.solve import STAGES, release_floating
from smoothcurve.testing.scenarios import planted_suite, planted_trajectories
from smoothcurve.trajectory.executability import _start_state, check_executable, naive_ramp
from smoothcurve.trajectory.schedule import _references
from smoothcurve.trajectory.steps import SMOOTH_SHAPE, TRACK_SHAPE, _predicted


def arm_of(modules: int):
    if modules == 1:
        return sc.Segment()
    return sc.Arm.uniform(sc.Segment(L0=1.0 / modules, k_axial=300.0 * modules), modules)


def clear_at_rest(problem) -> bool:
    seg = problem.segment
    F = np.zeros(body.force_shape(seg))
    q = body.assemble(seg, np.zeros(body.n_alpha(seg)), body.lengths(seg, F))
    return float(min_gap(seg, q, problem.obstacles, 1001)[0]) >= 0.0


# L0: how far every contact-free shape stays from a target's pose. A three-module arm reaches
# nearly every pose near a circle without contact (300 draws kept no target at 0.05; at 0 the
# kept targets' contact-free shapes came within 4-9 mm), so its targets need only press on the
# circle at the end: a schedule from rest among the obstacle, not a pose only contact reaches
ARC_MARGIN = {False: 0.05, True: 0.0}


ROD_SUBSTEPS = 8


def rod_follow(seg, forces, circles):
    """The exact rod along a schedule of ``forces`` [N] (K + 1 rows, from rest), each step in
    ROD_SUBSTEPS sub-steps warm from the one before: (the last RodSolution, all converged)."""
    from smoothcurve.reference import exact_rod

    EI, L0, k, d = (np.atleast_1d(np.asarray(getattr(seg, f), float))
                    for f in ("EI", "L0", "k_axial", "d"))  # fmt: skip
    M = L0.shape[0]
    forces = np.asarray(forces, float).reshape(len(forces), M, 2)
    rod, ok = None, True
    for a, b in zip(forces[:-1], forces[1:], strict=True):
        for t in np.linspace(0.0, 1.0, ROD_SUBSTEPS + 1)[1:]:
            f = a + t * (b - a)
            L = L0 + f.sum(axis=1) / k
            rod = exact_rod(list(L), list(EI), list(d * (f[:, 1] - f[:, 0])), circles, guess=rod)
            ok &= rod.converged
    return rod, ok


def on_the_rod(problem, witness, steps):
    """``problem`` with its target moved to the exact rod's end of the witness's schedule,
    and whether the exact rod under the straight ramp of the same last forces lands there
    (within Tolerances.position of L0): (problem or None when the rod fails, ramp reaches)."""
    import dataclasses

    obs = problem.obstacles
    circles = [(np.asarray(c), float(r)) for c, r in zip(obs.centers, obs.radii, strict=True)]
    rod, ok = rod_follow(problem.segment, witness.forces, circles)
    if not ok:
        return None, None
    last = np.asarray(witness.forces[-1], float)
    ramp = [last * k / steps for k in range(steps + 1)]
    end, ok_ramp = rod_follow(problem.segment, ramp, circles)
    L0 = float(body.length_scale(problem.segment))
    reaches = ok_ramp and np.hypot(*(end.tip_pose[:2] - rod.tip_pose[:2])) <= TOL.position * L0
    return dataclasses.replace(problem, target=tuple(float(v) for v in rod.tip_pose)), reaches


def targets_of(suite, modules, n, steps, rate, seed):
    """[(index, problem, witness or None)]: n targets, and how many were drawn."""
    seg = arm_of(modules)
    if suite in ("reachable", "behind", "ramp-misses"):
        kept = planted_trajectories(n, seed=seed, segment=seg, n_steps=steps, max_force_step=rate,
                                    ramp_misses=suite != "reachable", max_tries=300,
                                    arc_margin=ARC_MARGIN[modules > 1],
                                    scene="behind" if suite == "behind" else "across")  # fmt: skip
        return [(i, p.problem, p) for i, p in enumerate(kept)], n
    out, drawn = [], 0
    for i, s in enumerate(planted_suite(4 * n, seed=seed, segment=seg)):
        if len(out) == n:
            break
        drawn += 1
        if clear_at_rest(s.problem):
            out.append((i, s.problem, None))
    return out, drawn


# --- IPOPT on the same transcription ------------------------------------------------------------

_predicted_jit = jax.jit(_predicted)
_release_jit = jax.jit(release_floating)
_physical_jit = jax.jit(to_physical)
WITNESS_ROUNDS = 4  # IPOPT solves per stage at most, each adding the gap minimum as a witness
TOL = Tolerances()


@jax.jit
def _min_gap_jit(problem, z):
    _, q, _, _ = to_physical(problem, z)
    return min_gap(problem.segment, q, problem.obstacles, TOL.dense_points)


class IpoptSteps:
    """One step's NLP in CasADi: ``_step_residual``'s cost over the planner's rows (the CasADi
    model of ``benchmarks/planning.py``), the rate as bounds on u. The check-point rows are dense
    (``dense_checks`` per module) in place of the JAX witness rows."""

    def __init__(self, problem, dense_checks: int = 40):
        import casadi as ca
        from planning import CasadiModel

        self.model = model = CasadiModel(problem, dense_checks, witnesses=WITNESS_ROUNDS)
        a, m, n_alpha = 2 * model.M, model.m, model.M * model.n
        z = ca.SX.sym("z", a + 3 * m + n_alpha)
        p = ca.SX.sym("p", model.functions.size1_in(1))  # the model's, its witness last
        ref = ca.SX.sym("ref", a + 2 * n_alpha + 2)  # u_ref, alpha_ref, alpha_prev, track, final
        u_ref, alpha_ref = ref[:a], ref[a : a + n_alpha]
        alpha_prev, track, final = ref[a + n_alpha : a + 2 * n_alpha], ref[-2], ref[-1]
        residual, eqs, ineqs = model.functions(z, p)
        u, y, alpha = z[:a], z[a + 2 * m : a + 3 * m], z[a + 3 * m :]
        cost = (
            final * ca.sumsqr(residual)
            + (1 - final) * float(problem.weights.beta1) * ca.sumsqr(y)
            + (1 - final) * track * ca.sumsqr(u - u_ref)
            + (1 - final) * TRACK_SHAPE * ca.sumsqr(alpha - alpha_ref)
            + SMOOTH_SHAPE * ca.sumsqr(alpha - alpha_prev)
        )
        nlp = {"x": z, "p": ca.vertcat(p, ref), "f": cost, "g": ca.vertcat(eqs, ineqs)}
        opts = {
            "print_time": False,
            "ipopt": {"print_level": 0, "tol": 1e-10, "max_iter": 200, "sb": "yes",
                      "bound_relax_factor": 0.0},
        }  # fmt: skip
        self.solver = ca.nlpsol("steps", "ipopt", nlp, opts)
        self.a, self.n_alpha = a, n_alpha
        self.L0 = float(body.length_scale(problem.segment))

    @staticmethod
    def _gap_minimum(problem, z):
        """(gap [m], arm coordinate) of the backbone's gap minimum, as the planner checks it."""
        gap, s, _ = _min_gap_jit(problem, jnp.asarray(z))
        return float(gap), float(s)

    def schedule(self, problem, z_start, du, ref):
        """One start's steps in order, as ``_trajectory._schedule`` takes them: (z per step
        (K, nz), PlanStatus per step as the planner's ``_assess`` judges it)."""
        from planning import judge, params

        a, model = self.a, self.model
        K = ref["u"].shape[0]
        z_prev, zs, status = np.asarray(z_start, float), [], []
        for k in range(K):
            final = float(k == K - 1)
            lo_u, hi_u = np.maximum(z_prev[:a] - du, 0.0), np.minimum(z_prev[:a] + du, 1.0)
            x = z_prev.copy()
            x[:a] = np.clip(ref["u"][k], lo_u, hi_u)
            if ref["predict"][k] > 0:
                x = np.asarray(_predicted_jit(problem, jnp.asarray(x)))
            r = np.concatenate([ref["u"][k], ref["alpha"][k], z_prev[-self.n_alpha :],
                                [ref["track"][k], final]])  # fmt: skip
            result, steps = 0, 0
            witness = np.full(WITNESS_ROUNDS, self._gap_minimum(problem, x)[1])
            for h, y_max in STAGES:
                lo, hi = (np.array(b) for b in variable_bounds(problem, True, y_max))
                lo[:a], hi[:a] = lo_u, hi_u
                for w in range(WITNESS_ROUNDS):  # add the gap minimum as a witness, re-solve
                    p = np.concatenate([model.parameters(problem, h * final), witness, r])
                    sol = self.solver(
                        x0=np.clip(x, lo, hi), p=p, lbx=lo, ubx=hi, lbg=model.lbg, ubg=model.ubg
                    )
                    st = self.solver.stats()
                    x = np.asarray(sol["x"]).ravel()
                    result = 0 if st.get("success", False) else 1
                    steps += int(st.get("iter_count", 0))
                    gap, at = self._gap_minimum(problem, x)
                    if gap >= -TOL.penetration * self.L0 or w + 1 == WITNESS_ROUNDS:
                        break
                    witness[w + 1 :] = at
            x = np.asarray(_release_jit(problem, jnp.asarray(x)))
            status.append(judge(problem, x, params(problem, 0.0), result, steps))
            zs.append(x)
            z_prev = x
        return np.stack(zs), np.asarray(status)


def ipopt_trajectory(problem, result, key, n_starts, n_steps, rate, cap):
    """IPOPT's schedules on the same reference paths, one after another, until one holds in
    the model at every step and is executable: (executable, wall [s], schedules tried, capped)."""
    t0 = time.perf_counter()
    steps_nlp = IpoptSteps(problem)
    setup = time.perf_counter() - t0
    f0, q0, c0 = _start_state(problem, None, 40)
    z_start, du, refs = _references(
        problem, jax.random.key(key), result.plan, f0, q0, c0, n_starts, n_steps, rate
    )
    t0 = time.perf_counter()
    tried = 0
    for i in range(refs["u"].shape[0]):
        if time.perf_counter() - t0 > cap:
            return False, time.perf_counter() - t0, tried, True, setup
        tried += 1
        zs, status = steps_nlp.schedule(problem, z_start, du, {k: v[i] for k, v in refs.items()})
        ok = np.isin(status[:-1], (PlanStatus.SOLVED, PlanStatus.NOT_REACHED)).all()
        if not (ok and status[-1] == PlanStatus.SOLVED):
            continue
        forces, q = zip(*[_physical_jit(problem, jnp.asarray(z))[:2] for z in zs], strict=True)
        forces = np.concatenate([np.asarray(f0)[None], np.stack(forces)])
        q = np.concatenate([np.asarray(q0)[None], np.stack(q)])
        if check_executable(problem, forces, q).executable:
            return True, time.perf_counter() - t0, tried, False, setup
    return False, time.perf_counter() - t0, tried, False, setup


# --- the table ------------------------------------------------------------------------------------


def run_suite(a, modules):
    targets, drawn = targets_of(a.suite, modules, a.targets, a.steps, a.rate, a.seed)
    rows = []
    for i, problem, witness in targets:
        rod_ramp = None
        if a.rod:
            problem, rod_ramp = on_the_rod(problem, witness, a.steps)
            if problem is None:
                print(modules, i, "skipped: the exact rod does not follow the witness", flush=True)
                continue
        t0 = time.perf_counter()
        r = sc.plan_trajectory(problem, i, a.starts, a.steps, max_force_step=a.rate,
                               model=a.model)  # fmt: skip
        wall = time.perf_counter() - t0
        ramp = None
        if r.plan.status == sc.PlanStatus.SOLVED:
            ramp = naive_ramp(problem, r.plan, a.steps).executable
        v = r.verification
        rod = None if v is None or v.exact_rod is None else v.exact_rod.get("max_tip_deviation_m")
        row = dict(i=i, status=r.status.name.lower(), ramp=ramp, compile_s=r.compile_s,
                   run_s=r.solve_s + r.verify_s, plan_s=r.plan.solve_s, wall_s=wall,
                   solved=r.n_solved, run=r.n_run, total=r.n_starts,
                   checked=r.n_checked, plan=r.plan.status.name.lower(),
                   witness_ramp=None if witness is None else (
                       rod_ramp if a.rod else witness.ramp_reaches),
                   rod=rod, model=r.model)  # fmt: skip
        if a.ipopt:
            ok, t, tried, capped, setup = ipopt_trajectory(
                problem, r, i, a.starts, a.steps, a.rate, a.ipopt_cap
            )
            row.update(ipopt=ok, ipopt_s=t, ipopt_tried=tried, ipopt_capped=capped,
                       ipopt_setup_s=setup)  # fmt: skip
        rows.append(row)
        print(modules, row, flush=True)
    return rows, drawn


def _largest(rows, modules) -> str:
    devs = [r["rod"] for r in rows if r["rod"] is not None and r["status"] == "solved"]
    L0 = float(body.length_scale(arm_of(modules)))
    return f"{max(devs) / L0:.1e}" if devs else "-"


def _count(rows, key, want=True):
    return sum(r.get(key) == want for r in rows)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", type=int, default=10)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--rate", type=float, default=6.0)
    ap.add_argument("--modules", type=int, nargs="+", default=[1, 3])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--suite", choices=("reachable", "behind", "ramp-misses", "shape"),
                    default="reachable")  # fmt: skip
    ap.add_argument("--ipopt", action="store_true", help="IPOPT (CasADi) on the same steps")
    ap.add_argument("--ipopt-cap", type=float, default=120.0, help="IPOPT seconds per target")
    ap.add_argument("--model", choices=("contact-adapted", "global"), default="contact-adapted")
    ap.add_argument("--rod", action="store_true", help="targets moved onto the exact rod")
    a = ap.parse_args()
    sc.enable_compilation_cache()
    ipopt = f" --ipopt --ipopt-cap {a.ipopt_cap:g}" if a.ipopt else ""
    suite = {
        "reachable": "targets reached from rest by a known schedule "
        "(`planted_trajectories`: an executable schedule exists)",
        "behind": "the report's scene: targets behind a circle beside the straight arm's line, "
        "reached from rest by a known schedule that extends first and then bends into the "
        "circle, and missed by the straight ramp of the same last forces "
        '(`planted_trajectories(scene="behind", ramp_misses=True)`)',
        "ramp-misses": "targets reached from rest by a known schedule that the straight ramp of "
        "the same last forces misses (`planted_trajectories(ramp_misses=True)`)",
        "shape": "the shape suites' targets (`planted_suite`) whose arm at rest clears the "
        "obstacle",
    }[a.suite]
    lines = [
        "# Quasi-static trajectories on planted suites (issue 14)",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/trajectory.py "
        f"--targets {a.targets} --starts {a.starts} --steps {a.steps} --rate {a.rate:g} "
        f"--modules {' '.join(map(str, a.modules))} --seed {a.seed} --suite {a.suite}"
        f" --model {a.model}{' --rod' if a.rod else ''}{ipopt}`.",
        "",
        f"Model: {a.model}."
        + (
            " Targets on the exact rod: the witness's schedule followed by the exact rod "
            "(ROD_SUBSTEPS sub-steps a step); the witness's ramp column follows the straight "
            "ramp with the exact rod too."
            if a.rod
            else ""
        ),
        "",
        f"Suite: {suite}. {a.starts} starts, {a.steps} steps, rate {a.rate:g} N per actuator a "
        "step, from rest. Naive ramp: the plan's final forces ramped linearly from zero, "
        "followed by the forward statics. Executable: the statics follows every step (within "
        "1e-6 of the arm's length, stable). Run: solve and verify per target, the plan's "
        "included (on the CPU a plan of 16 starts first, and the full plan only when the ramp "
        "to its cheapest shape falls short). Every median leaves out the first target (ours "
        "compiles there). IPOPT gets the same plan, and its time does not include it.",
        "",
    ]
    head = ("| suite | targets (drawn) | plan solved | executable schedules | naive ramp "
            "executable | ramp of the witness's forces reaches it | median run [s] | max run [s] "
            "| of which the plan, median [s] | first compile [s] | exact rod, largest step "
            "deviation [L0] |")  # fmt: skip
    sep = "|---|---|---|---|---|---|---|---|---|---|---|"
    if a.ipopt:
        head += " IPOPT executable | IPOPT median [s] | IPOPT capped | IPOPT median / ours |"
        sep += "---|---|---|---|"
    lines += [head, sep]
    details = []
    for m in a.modules:
        rows, drawn = run_suite(a, m)
        n = len(rows)
        run = np.array([r["run_s"] for r in rows[1:]] or [rows[0]["run_s"]])
        plan_s = np.array([r["plan_s"] for r in rows[1:]] or [rows[0]["plan_s"]])
        witness = "-" if a.suite == "shape" else f"{_count(rows, 'witness_ramp')}/{n}"
        line = (
            f"| {m} module{'s' if m > 1 else ''} | {n} ({drawn}) | "
            f"{sum(r['plan'] == 'solved' for r in rows)}/{n} | "
            f"{sum(r['status'] == 'solved' for r in rows)}/{n} | {_count(rows, 'ramp')}/{n} | "
            f"{witness} | {np.median(run):.2f} | {run.max():.2f} | {np.median(plan_s):.2f} | "
            f"{rows[0]['compile_s']:.1f} | {_largest(rows, m)} |"
        )
        if a.ipopt:
            # over the same targets as ours: the first one's is left out of both
            ipopt_s = np.median([r["ipopt_s"] for r in rows[1:]] or [rows[0]["ipopt_s"]])
            line += (
                f" {_count(rows, 'ipopt')}/{n} | {ipopt_s:.1f} "
                f"| {_count(rows, 'ipopt_capped')}/{n} | {ipopt_s / np.median(run):.1f}x |"
            )
        lines.append(line)
        for r in rows:
            text = (
                f"- {m} module(s), target {r['i']}: {r['status']} (plan {r['plan']}, "
                f"{r['solved']} of {r['run']} solved schedules ({r['total']} drawn) hold in the "
                f"model, {r['checked']} checked; naive "
                f"ramp {'executable' if r['ramp'] else 'not executable'}"
            )
            if r["witness_ramp"] is not None:
                text += f"; the witness's ramp {'reaches' if r['witness_ramp'] else 'misses'} it"
            text += f"), run {r['run_s']:.2f} s"
            if r["rod"] is not None:
                text += f", exact rod within {r['rod']:.1e} m of every step"
            if a.ipopt:
                text += (
                    f"; IPOPT {'executable' if r['ipopt'] else 'none executable'} after "
                    f"{r['ipopt_tried']} schedules, {r['ipopt_s']:.1f} s"
                    f"{' (capped)' if r['ipopt_capped'] else ''}"
                )
            details.append(text)
    lines += ["", "Per target:", "", *details, ""]
    default = a.modules == [1, 3] and a.suite == "reachable" and not a.rod
    default &= a.model == "contact-adapted"
    tag = ("_rod" if a.rod else "") + ("_global" if a.model == "global" else "")
    name = "trajectory.md" if default else (
        f"trajectory_{a.suite}_{'_'.join(map(str, a.modules))}{tag}.md"
    )  # fmt: skip
    write_result(name, lines)


if __name__ == "__main__":
    main()
