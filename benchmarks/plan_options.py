"""How the planner's iteration budget trades success for time (backs ``PLAN_OPTIONS``).

    python benchmarks/plan_options.py [--scenarios 20] [--starts 64] [--budgets 8x15,6x10,...]

Plans every scenario of the saved planted suite (``benchmarks/planning_suite.py``) with each
budget "outer x inner" (``SolverOptions.max_steps`` x ``max_inner_steps``, the same for both
stages) and writes ``benchmarks/results/plan_options.md``: scenarios solved, mean fraction of
starts solved, median and worst batch time, compile time.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import jax
import numpy as np
from _machine import machine, write_result
from planning_suite import load_or_build

import smoothcurve as sc
from smoothcurve.planning.solve import PLAN_OPTIONS

HERE = Path(__file__).parent


def run(suite, n_starts, outer, inner, n_check):
    options = dataclasses.replace(PLAN_OPTIONS, max_steps=outer, max_inner_steps=inner)
    solved, frac, times, compile_s = 0, [], [], 0.0
    for i, s in enumerate(suite):
        problem = dataclasses.replace(s.problem, n_check=n_check)
        r = sc.plan(
            problem, jax.random.key(i), n_starts, options=options, verify=False, model="global"
        )
        solved += r.status == sc.PlanStatus.SOLVED
        frac.append(r.n_solved / n_starts)
        times.append(r.solve_s)
        compile_s = max(compile_s, r.compile_s)
    return dict(
        solved=int(solved),
        frac=float(np.mean(frac)),
        median=float(np.median(times)),
        worst=float(np.max(times)),
        compile=compile_s,
    )


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", type=int, default=20)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--budgets", default="8x15,6x10,6x6,6x5,6x3,4x5")
    ap.add_argument("--n-check", default="20", help="comma-separated check-point counts")
    args = ap.parse_args()
    suite, path = load_or_build(args.scenarios, args.seed)
    lines = [
        f"# Planner iteration budget: {len(suite)} planted scenarios, {args.starts} starts",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/plan_options.py --scenarios "
        f"{args.scenarios} --starts {args.starts} --budgets {args.budgets} --n-check "
        f"{args.n_check}`. Suite: `{path.relative_to(HERE.parent)}`. Other settings as "
        "`PLAN_OPTIONS`; solved as `plan(verify=False)` reports it (the dense `_assess`).",
        "",
        "| outer x inner | check points | scenarios solved | mean starts solved | median batch [s] "
        "| worst batch [s] | compile [s] |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for n_check in (int(v) for v in args.n_check.split(",")):
        for budget in args.budgets.split(","):
            outer, inner = (int(v) for v in budget.split("x"))
            t0 = time.perf_counter()
            r = run(suite, args.starts, outer, inner, n_check)
            row = (
                f"| {outer} x {inner} | {n_check} | {r['solved']}/{len(suite)} | "
                f"{100 * r['frac']:.0f}% | {r['median']:.3f} | {r['worst']:.3f} | "
                f"{r['compile']:.1f} |"
            )
            print(row, f"({time.perf_counter() - t0:.0f} s)", flush=True)
            lines.append(row)
    write_result("plan_options.md", lines, echo=False)


if __name__ == "__main__":
    main()
