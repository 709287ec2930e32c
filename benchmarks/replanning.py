"""Issue 48: warm-started replanning (``sc.Replanner``) on three sequences, beside cold plans and
IPOPT warm-started on the global model.

    python benchmarks/replanning.py [--cases rod,arm3] [--steps 200] [--quick] [--no-ipopt]
        [--cache]

Cases: ``rod``, the default example (on_the_rod: one segment leaning on a circle); ``arm3``, the
three-module example. For each, a cold plan to the file's target (64 starts) gives forces F0,
and three sequences run through one :class:`smoothcurve.Replanner` each (64 starts for its
cold plans, verification on, the exact rod off during the timing):

- smooth: targets along the exact rod's equilibria (``smoothcurve.reference.exact_rod``, each
  warm from the last) under forces varied smoothly around F0 (one period of a sine a force,
  amplitudes ``SMOOTH_AMPLITUDE``), so that every target is reachable;
- drift: the file's target fixed while the obstacle's centre runs once round a small circle
  through its place (radius ``DRIFT_RADIUS``); a segment has two forces for three tip
  coordinates, so its target is reached only within the tolerance, while an arm's redundancy
  keeps it reachable;
- jump: the target alternates between the file's and the tip of a contact-free shape (an arc of
  each module, bent away from the obstacle): leaving the obstacle drops the contact; coming
  back needs one, which a warm solve of the free shape cannot add, so it falls back cold.

Per sequence: the median and 99th percentile time a replan, as ``solve_s + verify_s`` (the
kernel, the warm statics and the dense check; compile excluded and given apart) and as the
wall time of the ``plan`` call (its Python, the new problem's checks and the result included);
the fractions solved and warm; and, for every solved answer afterwards, its forces on the exact
rod: "held" when the rod's tip is within 1e-4 L0 of the target (smooth) or of the planned tip
(drift, jump). Beside them, in the same run: the cold ``plan`` with 1 and 64 starts (median
wall of ``COLD_REPEATS`` targets of the smooth sequence, verification included), and IPOPT
(CasADi, ``benchmarks/planning.py``'s model of the global formulation, its last stage)
warm-started from its previous answer along the smooth sequence, judged by the planner's
checks (skipped without CasADi); and IPOPT on the contact-adapted model's own equations
(``benchmarks/ipopt_adapted.py``: the warm kernel's NLP, its layout that of the first plan),
warm-started (x and multipliers) from its previous answer along the same sequence, judged as
the replanner judges a warm answer, its time against the warm replan's and the warm kernel's.
Writes ``benchmarks/results/replanning.md``.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _machine import machine, write_result

import smoothcurve as sc
from smoothcurve.io.config import example_path, load_problem
from smoothcurve.model import body
from smoothcurve.planning.verify import exact_rod_check

HERE = Path(__file__).parent
CASES = {
    "rod": ("on_the_rod", "one segment (on_the_rod)"),
    "arm3": ("three_modules", "3-module arm"),
}
SMOOTH_AMPLITUDE = 2.0  # [N], each actuator force's sine amplitude along the smooth sequence
DRIFT_RADIUS = {"rod": 1e-3, "arm3": 1e-2}  # [m]
JUMPS = 10  # round trips in the jump sequence
COLD_REPEATS = 5
N_STARTS = 64
HELD = 1e-4  # [L0]
IPOPT_SETTINGS = ("tol 1e-10", "tol 1e-8, constraints 1e-10")  # ipopt_adapted.SETTINGS' keys


def rod_tip(problem, F, guess=None):
    """(the exact rod's tip [m, m, rad] under module forces F (M, 2) [N], its solution)."""
    from smoothcurve.reference import exact_rod

    seg = problem.segment
    EI, k, L0, d = (
        np.atleast_1d(np.asarray(getattr(seg, f), float)) for f in ("EI", "k_axial", "L0", "d")
    )
    F = np.reshape(F, (-1, 2))
    L = L0 + F.sum(axis=1) / k
    circles = [
        (np.asarray(c), float(r))
        for c, r in zip(
            np.asarray(problem.obstacles.centers), np.asarray(problem.obstacles.radii), strict=True
        )
    ]
    rod = exact_rod(list(L), list(EI), list(d * (F[:, 1] - F[:, 0])), circles, guess=guess)
    return rod.tip_pose, rod


def plan_guess(result):
    """A plan as the exact rod's start (its base moment and contacts), so that the rod is solved
    on the plan's side of the obstacle (without one it starts from the contact-free rod)."""
    from smoothcurve.reference import Contact, RodSolution

    seg, q = result.problem.segment, np.asarray(result.q)
    Q = np.reshape(q, (body.n_modules(seg), -1))
    starts = np.concatenate([[0.0], np.cumsum(Q[:, -1])[:-1]])
    contacts = [
        Contact(
            starts[k.module] + k.sigma * Q[k.module, -1], abs(k.force), k.obstacle,
            np.asarray(sc.point(seg, q, k.s)), float(sc.heading(seg, q, k.s)), np.zeros(2), False,
        )
        for k in result.contacts
    ]  # fmt: skip
    EI = float(np.atleast_1d(np.asarray(seg.EI))[0])
    none = np.zeros(0)
    return RodSolution(
        s=none, points=np.zeros((0, 2)), heading=none, moment=none, tip_pose=np.zeros(3),
        base_moment=EI * float(sc.curvature(seg, q, 0.0)), contacts=contacts, min_gap=np.nan,
        residual=np.nan, converged=False, message="the plan, as a start",
    )  # fmt: skip


def smooth_targets(problem, cold, steps):
    """Targets along the exact rod's equilibria of forces varied smoothly around those of the
    plan ``cold`` (the first rod started from it)."""
    F0 = np.reshape(np.asarray(cold.forces), (-1, 2))
    M = F0.shape[0]
    phase = np.arange(2 * M).reshape(M, 2) * (np.pi / (2 * M))  # each force its own phase
    low = F0 < SMOOTH_AMPLITUDE  # a force near its lower bound rises and falls back instead
    fmax = np.broadcast_to(np.asarray(problem.force_max, float), (M,))[:, None]
    targets, rod = [], plan_guess(cold)
    for t in np.linspace(0.0, 1.0, steps + 1)[1:]:
        wave = np.where(low, 0.5 * (1.0 - np.cos(2 * np.pi * t)), np.sin(2 * np.pi * t + phase))
        F = np.clip(F0 + SMOOTH_AMPLITUDE * wave, 0.0, fmax)
        tip, rod = rod_tip(problem, F, rod)
        if not rod.converged:
            raise RuntimeError(f"the exact rod did not converge at forces {F.ravel()}")
        targets.append(tip)
    return targets


def free_target(problem):
    """The tip of a contact-free shape: every module an arc bent counter-clockwise by 10 N
    (its exact equilibrium), checked clear of the obstacles."""
    seg = problem.segment
    M = body.n_modules(seg)
    EI, k, L0, d = (
        np.atleast_1d(np.asarray(getattr(seg, f), float)) for f in ("EI", "k_axial", "L0", "d")
    )
    F = np.tile([0.0, 10.0], (M, 1))
    L = L0 + F.sum(axis=1) / k
    turn = d * (F[:, 1] - F[:, 0]) / EI * L  # each module's alpha_1: its total turn [rad]
    Q = np.column_stack([turn, np.zeros((M, seg.n_modes - 1)), L])
    q = Q if body.is_arm(seg) else Q[0]
    pts = np.asarray(sc.backbone(seg, q, 401))
    c, r = np.asarray(problem.obstacles.centers), np.asarray(problem.obstacles.radii)
    assert (np.linalg.norm(pts[:, None] - c[None], axis=-1) - r).min() > 0.0, "not clear"
    return np.asarray(sc.tip_pose(seg, q))


def percentile(values, p):
    return float(np.percentile(np.asarray(values), p)) if len(values) else float("nan")


def run_sequence(problem, steps_in):
    """Replan through ``steps_in`` (dicts of plan keywords) with a fresh Replanner, cold first
    to ``problem``'s own target. Returns the rows of results (and the first, cold one apart)."""
    rp = sc.Replanner(problem, n_starts=N_STARTS)
    first = rp.plan()
    out = []
    for kw in steps_in:
        t0 = time.perf_counter()
        r = rp.plan(**kw)
        wall = time.perf_counter() - t0
        out.append((r, wall, rp.reason))
    return first, out


def held(result, against) -> bool | None:
    """The answer's forces on the exact rod land within HELD L0 of the target ("target") or
    of the planned tip ("plan"); None when the answer is not solved."""
    if result.status != sc.PlanStatus.SOLVED:
        return None
    L0 = float(body.length_scale(result.problem.segment))
    try:
        rod = exact_rod_check(result)
    except (ValueError, ArithmeticError, RuntimeError):
        return False
    key = "tip_deviation_m" if against == "target" else "plan_difference_m"
    return bool(rod["converged"] and rod[key] <= HELD * L0)


def summarise(name, case, rows, against):
    replan = [r.solve_s + r.verify_s for r, _, _ in rows]
    wall = [w - r.compile_s for r, w, _ in rows]  # compile excluded, as in replan
    warm = [r.warm for r, _, _ in rows]
    solved = [r.status == sc.PlanStatus.SOLVED for r, _, _ in rows]
    holds = [held(r, against) for r, _, _ in rows]
    warm_t = [t for t, w in zip(replan, warm, strict=True) if w]
    warm_wall = [t for t, w in zip(wall, warm, strict=True) if w]
    cold_wall = [t for t, w in zip(wall, warm, strict=True) if not w]
    compile_s = sum(r.compile_s for r, _, _ in rows)
    n_solved = sum(solved)
    n_held = sum(1 for h in holds if h)
    reasons = sorted({why for r, _, why in rows if not r.warm})
    return {
        "sequence": name,
        "case": case,
        "n": len(rows),
        "warm replan median ms": 1e3 * np.median(warm_t) if warm_t else float("nan"),
        "warm replan p99 ms": 1e3 * percentile(warm_t, 99),
        "warm wall median ms": 1e3 * np.median(warm_wall) if warm_wall else float("nan"),
        "warm wall p99 ms": 1e3 * percentile(warm_wall, 99),
        "cold fallback wall median ms": 1e3 * np.median(cold_wall) if cold_wall else float("nan"),
        "compile s": compile_s,
        "solved": n_solved / len(rows),
        "warm": sum(warm) / len(rows),
        "held": f"{n_held}/{n_solved}",
        "reasons": reasons,
    }


PARTS = (
    ("new problem (PlanningProblem checks)", "replan", "Replanner._problem"),
    ("warm kernel (resolve)", "adapted", "resolve"),
    ("warm statics (statics_from)", "adapted", "statics_from"),
    ("evaluation and dense check (judged)", "adapted", "judged"),
    ("PlanResult (_answer)", "replan", "Replanner._answer"),
    ("verification verdict (_verification)", "replan", "Replanner._verification"),
)


def profile_parts(problem, targets):
    """Median wall [ms] of each part of a warm replan along ``targets`` (a second pass, each
    part timed by a wrapper), and of the whole call."""
    import collections

    from smoothcurve.contact import adapted
    from smoothcurve.planning import replan

    spent = collections.defaultdict(list)
    saved = []
    for label, where, name in PARTS:
        owner = adapted if where == "adapted" else replan.Replanner
        attr = name.split(".")[-1]
        fn = getattr(owner, attr)
        saved.append((owner, attr, fn))

        def timed(*a, _fn=fn, _label=label, **k):
            t0 = time.perf_counter()
            out = _fn(*a, **k)
            spent[_label].append(time.perf_counter() - t0)
            return out

        setattr(owner, attr, timed)
    try:
        rp = sc.Replanner(problem, n_starts=N_STARTS)
        rp.plan()
        rp.plan(target=targets[0])
        spent.clear()
        total = []
        for t in targets[1:]:
            t0 = time.perf_counter()
            rp.plan(target=t)
            total.append(time.perf_counter() - t0)
    finally:
        for owner, attr, fn in saved:
            setattr(owner, attr, fn)
    parts = {label: 1e3 * float(np.median(spent[label])) for label, _, _ in PARTS}
    return parts, 1e3 * float(np.median(total))


def cold_baselines(problem, targets):
    """Median wall [s] of a cold plan (verify on) with 1 and 64 starts over a few targets, the
    compile excluded (one plan of each first), and the fraction solved."""
    import dataclasses

    out = {}
    picks = [targets[i] for i in np.linspace(0, len(targets) - 1, COLD_REPEATS).astype(int)]
    for n in (1, N_STARTS):
        sc.plan(problem, 0, n)  # compile
        walls, solved = [], 0
        for t in picks:
            p = dataclasses.replace(problem, target=t)
            t0 = time.perf_counter()
            r = sc.plan(p, 0, n)
            walls.append(time.perf_counter() - t0)
            solved += r.status == sc.PlanStatus.SOLVED
        out[n] = (float(np.median(walls)), solved / len(picks))
    return out


def ipopt_warm(problem, targets):
    """IPOPT warm-started from its previous answer along ``targets`` on the global model:
    (median s, p99 s, fraction solved by the planner's checks, setup s), or a reason string."""
    if importlib.util.find_spec("casadi") is None:
        return "CasADi is not installed (pip install casadi): IPOPT skipped"
    sys.path.insert(0, str(HERE))
    import dataclasses

    from planning import CasadiModel, judge, params

    from smoothcurve.planning.formulation import variable_bounds
    from smoothcurve.planning.solve import STAGES

    t0 = time.perf_counter()
    model = CasadiModel(problem)
    setup = time.perf_counter() - t0
    start = sc.plan(problem, 0, 16, model="global")
    z = _global_z(problem, start)
    h, y_max = STAGES[-1]
    lo, hi = (np.asarray(b) for b in variable_bounds(problem, True, y_max))
    times, solved = [], 0
    for t in targets:
        p = dataclasses.replace(problem, target=t)
        t1 = time.perf_counter()
        sol = model.solver(
            x0=np.clip(z, lo, hi), p=model.parameters(p, h), lbx=lo, ubx=hi, lbg=model.lbg,
            ubg=model.ubg,
        )  # fmt: skip
        times.append(time.perf_counter() - t1)
        stats = model.solver.stats()
        z = np.asarray(sol["x"]).ravel()
        code = judge(p, z, params(p, h), 0 if stats.get("success") else 1, stats["iter_count"])
        solved += code == int(sc.PlanStatus.SOLVED)
    return float(np.median(times)), percentile(times, 99), solved / len(targets), setup


def _global_z(problem, result):
    """The planner's decision vector z = [u, f, c, y, alpha] of a global plan's best start."""
    st, b = result.starts, result.best
    seg = problem.segment
    M = body.n_modules(seg)
    fmax = np.broadcast_to(np.asarray(problem.force_max, float), (M,))
    u = (np.reshape(st["forces"][b], (M, 2)) / fmax[:, None]).ravel()
    f = np.asarray(st["contact_force"][b]) / float(problem.contact_force_max)
    c = np.asarray(st["contact_sigma"][b])
    q = np.reshape(st["q"][b], (M, -1))
    return np.concatenate([u, f, c, np.zeros_like(c), q[:, :-1].ravel()])


def ipopt_adapted_warm(problem, first, targets, settings):
    """IPOPT (CasADi) on the contact-adapted model's own equations
    (``benchmarks/ipopt_adapted.py``), warm-started from its previous answer (x and
    multipliers) along ``targets``, from the warm start the Replanner took of its first, cold
    plan ``first`` (the same layout throughout), judged as the replanner judges a warm answer;
    ``settings``: IPOPT's stopping rules (a key of ``ipopt_adapted.SETTINGS``). Returns a
    dict, or a reason string."""
    if importlib.util.find_spec("casadi") is None:
        return "CasADi is not installed (pip install casadi): IPOPT skipped"
    if first.status != sc.PlanStatus.SOLVED or first.pieces is None:
        return "the first plan is not a solved contact-adapted answer: nothing to start from"
    sys.path.insert(0, str(HERE))
    import collections
    import dataclasses

    import ipopt_adapted as ia

    from smoothcurve.contact import adapted

    tol = sc.Tolerances()
    modules, x, idx, fmax, fcmax = ia.warm_start_of(problem, first)
    programs, weights = adapted.Programs(), np.asarray(problem.weights.Q, np.float64)

    def kernel(x0, target):  # the replanner's warm kernel, as Replanner._warm runs it
        return adapted.resolve(
            problem.segment, modules, x0, problem.obstacles, idx, np.asarray(target), weights,
            fmax, fcmax, run=programs,
        )  # fmt: skip

    kernel(x, problem.target)  # its program, compiled or loaded
    t0 = time.perf_counter()
    solver = ia.AdaptedIpopt(problem, modules, idx, fmax, fcmax, settings)
    x, first_s, _ = solver.solve(x, problem.target)  # CasADi's and IPOPT's first call
    setup = time.perf_counter() - t0
    times, iters, codes, solved, strict = [], [], collections.Counter(), 0, 0
    runs, jax_times, paired = [], [], []
    for t in targets:
        t1 = time.perf_counter()
        kernel(x, t)  # from the same start, just before: the same load on the machine
        paired.append(time.perf_counter() - t1)
        x_new, seconds, stats = solver.solve(x, t)
        times.append(seconds)
        iters.append(int(stats["iter_count"]))
        runs.append(solver.state.runs)
        jax_times.append(solver.state.seconds)
        codes[stats["return_status"]] += 1
        j = ia.judge(dataclasses.replace(problem, target=t), solver, x_new, x, tol)
        solved += j["status"] == sc.PlanStatus.SOLVED and j["verified"]
        strict += j["tip_ok"] and j["residual"] <= 1e-9
        x = x_new
    n = len(targets)
    return {
        "median": float(np.median(times)),
        "p99": percentile(times, 99),
        "solved": solved / n,
        "strict": strict / n,
        "iters": (float(np.median(iters)), max(iters)),
        "runs": tuple(float(v) for v in np.median(np.asarray(runs), axis=0)),
        "jax_median": float(np.median(jax_times)),
        "codes": dict(codes),
        "kernel": float(np.median(paired)),
        "paired": float(np.median(np.asarray(times) / np.asarray(paired))),
        "setup": setup,
        "jax_s": solver.jax_s,
        "casadi_s": solver.casadi_s,
        "first_s": first_s,
        "n": n,
        "m": solver.m,
        "nx": solver.nx,
    }


def ipopt_adapted_lines(results, rows, profiles, skipped):
    """The results file's table of IPOPT on the contact-adapted model, and what it solves."""
    lines = [
        "",
        "IPOPT warm on the contact-adapted model (smooth sequence; `benchmarks/ipopt_adapted.py`):",
        "",
        "| case | IPOPT stopping | solves | IPOPT warm, contact-adapted model: median / p99 [ms]"
        " | solved"
        " (planner's verdict) | tip in tolerance, max \\|h\\| <= 1e-9 | IPOPT iterations median"
        " / max | program runs a solve, values / derivatives (median) | of which in JAX,"
        " median [ms] | IPOPT returns | setup [s] | IPOPT / warm replan median | IPOPT / warm"
        " kernel median | warm kernel, same start, paired: median [ms] | IPOPT / paired kernel"
        " (median of ratios) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
        " --- |",
    ]
    if skipped:
        return lines[:-3] + ["", "Not run (--no-ipopt)."]
    for (label, settings), ip in results.items():
        if isinstance(ip, str):
            lines.append(f"| {label} | {settings} | {ip} |" + " |" * 12)
            continue
        warm = next(r for r in rows if r["case"] == label and r["sequence"] == "smooth")
        kernel = profiles[label][0]["warm kernel (resolve)"] if label in profiles else np.nan
        codes = "; ".join(f"{k} {v}" for k, v in sorted(ip["codes"].items()))
        lines.append(
            f"| {label} | {settings} | {ip['n']} | {1e3 * ip['median']:.2f} / "
            f"{1e3 * ip['p99']:.2f} | "
            f"{100 * ip['solved']:.1f}% | {100 * ip['strict']:.1f}% | {ip['iters'][0]:.0f} / "
            f"{ip['iters'][1]} | {ip['runs'][0]:.0f} / {ip['runs'][1]:.0f} | "
            f"{1e3 * ip['jax_median']:.2f} | {codes} | {ip['setup']:.1f} (JAX compile "
            f"{ip['jax_s']:.1f}, CasADi {ip['casadi_s']:.2f}, first solve {ip['first_s']:.2f}) | "
            f"{1e3 * ip['median'] / warm['warm replan median ms']:.1f} | "
            f"{1e3 * ip['median'] / kernel:.1f} | {1e3 * ip['kernel']:.2f} | {ip['paired']:.1f} |"
        )
    lines += [
        "",
        "The NLP is the warm kernel's own problem: the unknowns x = [u, c, f, alpha, mu] of the"
        " contact-adapted model with the layout of the Replanner's first plan (its contacts'"
        " modules and obstacles) fixed; min 0.5 |e(x)|^2 + 0.5 PROXIMAL |x_fc - x_prev,fc|^2"
        " (e: the weighted tip-pose error; x_fc: forces and contacts, as the kernel's proximal"
        " term) s.t. h(x) = 0 (`contact.adapted.equalities`: equilibrium, curvature continuity,"
        " gap and tangency at each contact), 0 <= u <= 1. IPOPT: limited-memory Hessian,"
        " warm start of x and of the multipliers from its previous answer"
        " (warm_start_init_point, bound pushes 1e-9, mu_init 1e-6), at most"
        f" {_ipopt_max_iter()} iterations; stopping: tol 1e-10 = IPOPT's tol (its scaled NLP"
        " error: dual infeasibility, constraint violation, complementarity) and constr_viol_tol"
        " (max |h|) 1e-10, IPOPT's other defaults (an acceptable exit, 15 iterations within"
        " 1e-6, lets max |h| up to 1e-2 through); tol 1e-8, constraints 1e-10 = tol 1e-8 with"
        " constr_viol_tol and acceptable_constr_viol_tol 1e-10 (the equalities held 100 times"
        " tighter than the planner's 1e-8, the optimality as the planner needs it)."
        " The objective, its gradient, h and its dense Jacobian are JAX programs compiled"
        " ahead of time, called from `casadi.Callback`s (`eval_buffer`, with their Jacobians"
        " as Callbacks); each program runs once per new point. Time: the `nlpsol` call only;"
        " setup (JAX compile, CasADi construction, the first solve, to the file's target) apart."
        " Solved: the replanner's verdict of a warm answer (adapted_status: residual <= 1e-8,"
        " forces in bounds, no penetration, repulsive contacts, tip within 1e-3 L0 and 1e-2"
        " rad) and its warm verification (the adapted statics of the answer's forces lands"
        " within 1e-6 L0 of its tip). Warm replan = the table above's (kernel, warm statics and"
        " dense check); warm kernel = its `resolve` part alone (the profile below), the"
        " solve-for-solve comparison. Paired: the warm kernel (`contact.adapted.resolve`, the"
        " replanner's own call, bound rounds included) timed just before each IPOPT solve from"
        " the same start to the same target, so that both meet the same load on the shared"
        " machine; the last column is the median of the per-solve ratios.",
    ]
    return lines


def _ipopt_max_iter():
    sys.path.insert(0, str(HERE))
    import ipopt_adapted

    return ipopt_adapted.MAX_ITER


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="rod,arm3")
    ap.add_argument(
        "--steps", type=int, default=200, help="replans in the smooth and drift sequences"
    )
    ap.add_argument("--quick", action="store_true", help="60 steps, 4 jumps, a short IPOPT run")
    ap.add_argument(
        "--no-ipopt", action="store_true", help="skip both IPOPT rows (global and adapted)"
    )
    ap.add_argument(
        "--cache",
        action="store_true",
        help="use the usual compilation cache (default: a new, empty one, so that the compile "
        "times are a first run's)",
    )
    args = ap.parse_args()
    steps = 60 if args.quick else args.steps
    jumps = 4 if args.quick else JUMPS
    cache = sc.enable_compilation_cache(None if args.cache else tempfile.mkdtemp())
    print(f"compilation cache: {cache}", flush=True)
    t_all = time.perf_counter()
    rows, baselines, ipopt, ipopt_adapted, profiles, firsts = [], {}, {}, {}, {}, {}
    for case in args.cases.split(","):
        name, label = CASES[case]
        problem = load_problem(example_path(name))[0]
        print(f"{label}: cold plan and targets", flush=True)
        t0 = time.perf_counter()
        cold = sc.plan(problem, 0, N_STARTS)
        first_wall = time.perf_counter() - t0
        targets = smooth_targets(problem, cold, steps)
        first, smooth = run_sequence(problem, [{"target": t} for t in targets])
        firsts[label] = first
        rows.append(summarise("smooth", label, smooth, "target"))
        rows[-1]["first"] = (first_wall, first.compile_s)
        c0 = np.asarray(problem.obstacles.centers)[0]
        ts = np.linspace(0.0, 1.0, steps + 1)[1:]
        drift = [
            {
                "obstacles": [
                    c0
                    + DRIFT_RADIUS[case]
                    * np.array([np.cos(2 * np.pi * t) - 1, np.sin(2 * np.pi * t)])
                ]
            }
            for t in ts
        ]
        _, drifted = run_sequence(problem, drift)
        rows.append(summarise("drift", label, drifted, "plan"))
        free = free_target(problem)
        there = np.asarray(problem.target)
        jump = [{"target": t} for _ in range(jumps) for t in (free, there)]
        _, jumped = run_sequence(problem, jump)
        rows.append(summarise("jump", label, jumped, "plan"))
        profiles[label] = profile_parts(problem, targets[:60])
        print(f"{label}: cold baselines", flush=True)
        baselines[label] = cold_baselines(problem, targets)
        if not args.no_ipopt:
            print(f"{label}: IPOPT", flush=True)
            ipopt[label] = ipopt_warm(problem, targets[: 40 if args.quick else len(targets)])
            print(f"{label}: IPOPT on the contact-adapted model", flush=True)
            for settings in IPOPT_SETTINGS:
                ipopt_adapted[label, settings] = ipopt_adapted_warm(
                    problem, firsts[label], targets[: 40 if args.quick else len(targets)], settings
                )
    total = time.perf_counter() - t_all
    lines = [
        "# Replanning: warm-started plans along target and obstacle sequences (issue 48)",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/replanning.py"
        + (" --quick" if args.quick else f" --steps {steps}")
        + (" --no-ipopt" if args.no_ipopt else "")
        + f"` ({total:.0f} s). CPU, float64, one process; the machine's 2 cores are shared with"
        " whatever else runs, so single timings vary.",
        "",
        "Replan = `solve_s + verify_s` of a warm answer (the warm kernel, the warm adapted statics"
        " and the dense check; compile excluded); wall = the whole `Replanner.plan` call (the new"
        " problem's checks and the result included). Cold fallback = the wall of a call that"
        " planned cold (its failed warm attempt included). Held: solved answers whose forces on"
        f" the exact rod land within {HELD:g} L0 of the target (smooth) or of the planned tip"
        " (drift, jump).",
        "",
        "| case | sequence | replans | warm replan median / p99 [ms] | warm wall median / p99 [ms]"
        " | cold fallback wall median [ms] | compile [s] | solved | warm | held | why cold |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in rows:
        lines.append(
            f"| {r['case']} | {r['sequence']} | {r['n']} | {r['warm replan median ms']:.2f} / "
            f"{r['warm replan p99 ms']:.2f} | {r['warm wall median ms']:.2f} / "
            f"{r['warm wall p99 ms']:.2f} | {r['cold fallback wall median ms']:.0f} | "
            f"{r['compile s']:.1f} | {100 * r['solved']:.1f}% | {100 * r['warm']:.1f}% | "
            f"{r['held']} | {'; '.join(r['reasons'])[:200]} |"
        )
    lines += [
        "",
        "Drift: a segment has two forces for three tip coordinates, so as its obstacle moves the"
        " fixed target leaves what it can reach (within the 1e-3 L0 and 1e-2 rad tolerance);"
        " those steps are not solved cold either (the warm columns time the warm answers"
        " only). The arm's redundancy keeps its target reachable. Jump: going to the free shape"
        " drops the contact warm (and verifies the new layout once with the cold verification);"
        " coming back needs a contact, which only a cold plan adds. The arm's jumps are all"
        " cold: its warm solves fail (the forces reach their bounds, or the target is missed)"
        " and fall back.",
        "",
        "Compile, in a new cache folder: the first cold plan (the planner, its refinement and"
        " verification) takes "
        + ", ".join(f"{r['first'][0]:.1f} s wall ({r['case']})" for r in rows if "first" in r)
        + "; the warm check's program then "
        + ", ".join(f"{r['first'][1]:.1f} s ({r['case']})" for r in rows if "first" in r)
        + ". A warm layout met for the first time (another number of contacts) compiles its"
        " programs then (the compile column). Nothing compiles again while only the target or"
        " the obstacles' values change.",
        "",
        "| case | cold plan, 1 start [ms] (solved) | cold plan, 64 starts [ms] (solved) |"
        " IPOPT warm, global model: median / p99 [ms] (solved) |",
        "| --- | --- | --- | --- |",
    ]
    for label, b in baselines.items():
        ip = ipopt.get(label)
        if ip is None:
            ip_text = "not run (--no-ipopt)"
        elif isinstance(ip, str):
            ip_text = ip
        else:
            ip_text = (
                f"{1e3 * ip[0]:.1f} / {1e3 * ip[1]:.1f} ({100 * ip[2]:.0f}%; CasADi setup "
                f"{ip[3]:.1f} s)"
            )
        lines.append(
            f"| {label} | {1e3 * b[1][0]:.0f} ({100 * b[1][1]:.0f}%) | "
            f"{1e3 * b[N_STARTS][0]:.0f} ({100 * b[N_STARTS][1]:.0f}%) | {ip_text} |"
        )
    lines += ipopt_adapted_lines(ipopt_adapted, rows, profiles, args.no_ipopt)
    labels = list(profiles)
    lines += [
        "",
        "Where a warm replan's time goes (smooth sequence, 60 replans again, each part timed by a"
        " wrapper; median [ms]):",
        "",
        "| part | " + " | ".join(labels) + " |",
        "| --- | " + " | ".join("---" for _ in labels) + " |",
    ]
    for part, _, _ in PARTS:
        lines.append(
            f"| {part} | " + " | ".join(f"{profiles[k][0][part]:.2f}" for k in labels) + " |"
        )
    lines.append(
        "| whole `plan` call | " + " | ".join(f"{profiles[k][1]:.2f}" for k in labels) + " |"
    )
    lines += [
        "",
        "IPOPT solves the global model's last stage (heuristics off, exact complementarity) from"
        " its previous answer (the call's time only, no verification); the global model misses"
        " many of the exact rod's targets beyond tolerance, so its solved fraction measures that"
        " model, and its time is the comparison.",
    ]
    write_result("replanning.md", lines)


if __name__ == "__main__":
    main()
