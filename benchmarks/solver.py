"""Benchmark of the constrained solver on Hock-Schittkowski problems against IPOPT and SLSQP.

Run from the repository root: ``python benchmarks/solver.py``. It solves each problem of
``tests/hs_problems.py`` from its standard start and from 256 random starts with

- ``solve_constrained`` (scalar form with default options, and the least-squares form with
  Levenberg-Marquardt where the objective is a sum of squares): one start, and the 256 starts in
  one ``jit(vmap)`` call;
- IPOPT through CasADi (exact derivatives by CasADi), the starts one after another;
- SciPy SLSQP with exact JAX gradients, the starts one after another;

and writes ``benchmarks/results/solver.md`` (also printed). A start counts as *verified* when
its objective is within 1e-6 (relative, absolute when f* = 0) of the published optimum and its
constraint violation is <= 1e-8, whatever the solver reported. Times are wall-clock medians
after compilation (``block_until_ready``); compile times are listed separately.
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import time
import warnings
from pathlib import Path

import casadi as ca
import jax
import jax.numpy as jnp
import numpy as np
import scipy
from scipy.optimize import minimize

import smoothcurve  # noqa: F401  (float64)
from smoothcurve.solver import SolverOptions, SolveStatus, solve_constrained

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
import hs_problems as hs  # noqa: E402

N_STARTS = 256
REPEATS = 5


def verified(problem: hs.HSProblem, x) -> bool:
    f = problem.value(x)
    ok_f = abs(f - problem.f_star) <= 1e-6 * max(1.0, abs(problem.f_star))
    return bool(np.all(np.isfinite(x))) and ok_f and problem.violation(x) <= 1e-8


def median_time(fn, repeats=REPEATS):
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def bench_ours(problem: hs.HSProblem, least_squares: bool):
    fun = problem.residual if least_squares else problem.fun
    options = SolverOptions(least_squares=least_squares)
    params = problem.jax_params

    def solve(x0):
        return solve_constrained(fun, x0, params, **problem.kwargs(), options=options)

    x0 = jnp.asarray(problem.x0)
    t = time.perf_counter()
    single = jax.jit(solve).lower(x0).compile()
    compile_single = time.perf_counter() - t
    sol = jax.block_until_ready(single(x0))
    t_single = median_time(lambda: jax.block_until_ready(single(x0)))

    starts = jnp.asarray(problem.random_starts(N_STARTS))
    t = time.perf_counter()
    batched = jax.jit(jax.vmap(solve)).lower(starts).compile()
    compile_batch = time.perf_counter() - t
    batch = jax.block_until_ready(batched(starts))
    t_batch = median_time(lambda: jax.block_until_ready(batched(starts)), repeats=3)
    xs = np.asarray(batch.x)
    return dict(
        single=dict(
            success=int(sol.result) == SolveStatus.SUCCESS,
            verified=verified(problem, np.asarray(sol.x)),
            iterations=f"{int(sol.stats.outer_steps)} / {int(sol.stats.inner_steps)}",
            time=t_single,
            compile=compile_single,
        ),
        batch=dict(
            success=int(np.sum(np.asarray(batch.result) == SolveStatus.SUCCESS)),
            verified=sum(verified(problem, x) for x in xs),
            iterations=f"{np.mean(batch.stats.outer_steps):.1f} / "
            f"{np.mean(batch.stats.inner_steps):.0f} (max {int(np.max(batch.stats.outer_steps))})",
            time=t_batch / N_STARTS,
            total=t_batch,
            compile=compile_batch,
        ),
    )


def ipopt_solver(problem: hs.HSProblem):
    n = problem.n
    X = ca.SX.sym("x", n)
    xs = [X[i] for i in range(n)]
    p = None if problem.params is None else np.asarray(problem.params, float)
    eqs = [] if problem.eqs is None else list(problem.eqs(xs, p))
    ineqs = [] if problem.ineqs is None else list(problem.ineqs(xs, p))
    nlp = {"x": X, "f": problem.objective(xs, p)}
    if eqs or ineqs:
        nlp["g"] = ca.vertcat(*eqs, *ineqs)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
    solver = ca.nlpsol("s", "ipopt", nlp, opts)
    lo, up = problem.bounds()
    kw = dict(lbx=lo, ubx=up)
    if eqs or ineqs:
        kw.update(
            lbg=[0.0] * len(eqs) + [-np.inf] * len(ineqs),
            ubg=[0.0] * (len(eqs) + len(ineqs)),
        )

    def run(x0):
        out = solver(x0=np.asarray(x0, float), **kw)
        st = solver.stats()
        return np.asarray(out["x"]).ravel(), bool(st["success"]), int(st["iter_count"])

    return run


def slsqp_solver(problem: hs.HSProblem):
    p = problem.jax_params
    f = jax.jit(lambda x: problem.fun(x, p))
    df = jax.jit(jax.grad(lambda x: problem.fun(x, p)))
    cons = []
    if problem.eq is not None:
        h = jax.jit(lambda x: problem.eq(x, p))
        dh = jax.jit(jax.jacfwd(lambda x: problem.eq(x, p)))
        cons.append(
            dict(type="eq", fun=lambda x: np.asarray(h(x)), jac=lambda x: np.asarray(dh(x)))
        )
    if problem.ineq is not None:
        g = jax.jit(lambda x: -problem.ineq(x, p))  # SLSQP: c(x) >= 0
        dg = jax.jit(jax.jacfwd(lambda x: -problem.ineq(x, p)))
        cons.append(
            dict(type="ineq", fun=lambda x: np.asarray(g(x)), jac=lambda x: np.asarray(dg(x)))
        )
    lo, up = problem.bounds()
    bounds = list(zip(lo, up, strict=True)) if problem.lower or problem.upper else None

    def run(x0):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = minimize(
                lambda x: float(f(x)),
                np.asarray(x0, float),
                jac=lambda x: np.asarray(df(x)),
                method="SLSQP",
                bounds=bounds,
                constraints=cons,
                options=dict(maxiter=500, ftol=1e-10),
            )
        return res.x, bool(res.success), int(res.nit)

    run(np.asarray(problem.x0))  # compile the JAX derivatives
    return run


def bench_sequential(problem: hs.HSProblem, run):
    x, ok, it = run(problem.x0)
    t_single = median_time(lambda: run(problem.x0))
    starts = problem.random_starts(N_STARTS)
    t = time.perf_counter()
    results = [run(x0) for x0 in starts]
    total = time.perf_counter() - t
    return dict(
        single=dict(
            success=ok,
            verified=verified(problem, x),
            iterations=str(it),
            time=t_single,
            compile=None,
        ),
        batch=dict(
            success=sum(r[1] for r in results),
            verified=sum(verified(problem, r[0]) for r in results),
            iterations=f"{np.mean([r[2] for r in results]):.1f}",
            time=total / N_STARTS,
            total=total,
            compile=None,
        ),
    )


def fmt_time(t):
    if t is None:
        return "-"
    return f"{t * 1e3:.2f} ms" if t < 1.0 else f"{t:.2f} s"


def main():
    rows = []
    for problem in hs.ALL:
        entries = [
            ("ours: AL + " + ("LBFGSB" if problem.lower or problem.upper else "BFGS"), False)
        ]
        if problem.residual is not None:
            entries.append(("ours: AL + LM (least squares)", True))
        for label, ls in entries:
            print(f"{problem.name} {label} ...", flush=True)
            rows.append((problem.name, label, bench_ours(problem, ls)))
        print(f"{problem.name} IPOPT ...", flush=True)
        rows.append(
            (problem.name, "IPOPT (CasADi)", bench_sequential(problem, ipopt_solver(problem)))
        )
        print(f"{problem.name} SLSQP ...", flush=True)
        rows.append((problem.name, "SciPy SLSQP", bench_sequential(problem, slsqp_solver(problem))))

    yes = lambda b: "yes" if b else "**no**"  # noqa: E731
    lines = [
        "# Constrained solver benchmark: Hock-Schittkowski problems",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPU cores "
        f"(shared with other work, so times are indicative), float64. jax {jax.__version__}, "
        f"casadi {ca.__version__}, scipy {scipy.__version__}. Generated by "
        "`python benchmarks/solver.py`.",
        "",
        "*Verified*: objective within 1e-6 of the published optimum (relative; absolute when "
        "f* = 0) and constraint violation <= 1e-8, checked independently of the solver's own "
        "report. Iterations: ours `outer / inner` (AL steps / inner-solver iterations); IPOPT and "
        "SLSQP their own iteration counts. Times are medians after compilation; ours were "
        "compiled separately (column *compile*).",
        "",
        "## One start (the standard HS start)",
        "",
        "| problem | solver | reported success | verified | iterations | time per solve "
        "| compile |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, label, r in rows:
        s = r["single"]
        lines.append(
            f"| {name} | {label} | {yes(s['success'])} | {yes(s['verified'])} | "
            f"{s['iterations']} | {fmt_time(s['time'])} | {fmt_time(s['compile'])} |"
        )
    lines += [
        "",
        f"## {N_STARTS} random starts (uniform in the box; +-(|x0| + 3) where unbounded)",
        "",
        "Ours: all starts in one `jit(vmap)` call; IPOPT and SLSQP: one start after another. "
        "*Verified* counts starts that reached the published (global) optimum; the others may "
        "be other local KKT points.",
        "",
        "| problem | solver | reported success | verified at f* | mean iterations "
        "| time per start | batch total | compile |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for name, label, r in rows:
        b = r["batch"]
        lines.append(
            f"| {name} | {label} | {b['success']}/{N_STARTS} | {b['verified']}/{N_STARTS} | "
            f"{b['iterations']} | {fmt_time(b['time'])} | {fmt_time(b['total'])} | "
            f"{fmt_time(b['compile'])} |"
        )
    text = "\n".join(lines) + "\n"
    out = ROOT / "benchmarks" / "results" / "solver.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
