"""Quasi-static trajectories (issue 14) on the planted suites: executable schedules from rest
by ``smoothcurve.plan_trajectory`` against the naive ramp (plan the final shape, ramp the forces
linearly from zero), both checked with the forward statics.

    python benchmarks/trajectory.py [--targets 10] [--starts 64] [--steps 20] [--rate 6]
        [--modules 1 3] [--seed 0]

The planted suites are those of ``benchmarks/planning_suite.py`` (one module: the reference
segment; three modules: thirds of it, three times its k_axial), keeping the scenarios whose arm
at rest clears the obstacle (a planted circle may cover the straight arm: no schedule from rest
exists then). Writes ``benchmarks/results/trajectory.md`` (``trajectory_<modules>.md`` for other
``--modules``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _machine import machine, write_result

import smoothcurve as sc
from smoothcurve import _body as body
from smoothcurve._obstacles import min_gap
from smoothcurve._scenarios import planted_suite
from smoothcurve._trajectory import naive_ramp


def arm_of(modules: int):
    if modules == 1:
        return sc.Segment()
    return sc.Arm.uniform(sc.Segment(L0=1.0 / modules, k_axial=300.0 * modules), modules)


def clear_at_rest(problem) -> bool:
    seg = problem.segment
    F = np.zeros(body.force_shape(seg))
    q = body.assemble(seg, np.zeros(body.n_alpha(seg)), body.lengths(seg, F))
    return float(min_gap(seg, q, problem.obstacles, 1001)[0]) >= 0.0


def run_suite(modules, targets, starts, steps, rate, seed):
    seg = arm_of(modules)
    rows, drawn = [], 0
    pool = planted_suite(4 * targets, seed=seed, segment=seg)
    for i, s in enumerate(pool):
        if len(rows) == targets:
            break
        drawn += 1
        if not clear_at_rest(s.problem):
            continue
        t0 = time.perf_counter()
        r = sc.plan_trajectory(s.problem, i, starts, steps, max_force_step=rate)
        wall = time.perf_counter() - t0
        ramp = None
        if r.plan.status == sc.PlanStatus.SOLVED:
            ramp = naive_ramp(s.problem, r.plan, steps).executable
        rows.append(dict(i=i, status=r.status.name.lower(), ramp=ramp, compile_s=r.compile_s,
                         run_s=r.solve_s + r.verify_s, wall_s=wall, solved=r.n_solved,
                         checked=r.n_checked, plan=r.plan.status.name.lower()))  # fmt: skip
        print(modules, rows[-1], flush=True)
    return rows, drawn


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", type=int, default=10)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--rate", type=float, default=6.0)
    ap.add_argument("--modules", type=int, nargs="+", default=[1, 3])
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    sc.enable_compilation_cache()
    lines = [
        "# Quasi-static trajectories on the planted suites (issue 14)",
        "",
        f"Machine: {machine()}. {a.starts} starts, {a.steps} steps, rate {a.rate:g} N per "
        "actuator a step, from rest. The naive ramp: the plan's final forces ramped linearly "
        "from zero, followed by the forward statics. Executable: the statics follows every "
        "step (within 1e-6 of the arm's length, stable). Run time: solve and verify, after "
        "the first target's compile (the plan's included).",
        "",
        "| suite | targets (drawn) | plan solved | executable schedules | naive ramp executable "
        "| median run [s] | max run [s] | first compile [s] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    details = []
    for m in a.modules:
        rows, drawn = run_suite(m, a.targets, a.starts, a.steps, a.rate, a.seed)
        n = len(rows)
        ok = sum(r["status"] == "solved" for r in rows)
        planned = sum(r["plan"] == "solved" for r in rows)
        ramp = sum(bool(r["ramp"]) for r in rows)
        run = np.array([r["run_s"] for r in rows[1:]] or [rows[0]["run_s"]])
        lines.append(
            f"| {m} module{'s' if m > 1 else ''} | {n} ({drawn}) | {planned}/{n} | {ok}/{n} | "
            f"{ramp}/{n} | {np.median(run):.2f} | {run.max():.2f} | {rows[0]['compile_s']:.1f} |"
        )
        details += [f"- {m} module(s), scenario {r['i']}: {r['status']} (plan {r['plan']}, "
                    f"{r['solved']} starts hold in the model, {r['checked']} checked; naive "
                    f"ramp {'executable' if r['ramp'] else 'not executable'}), "
                    f"run {r['run_s']:.2f} s" for r in rows]  # fmt: skip
    lines += ["", "Per target:", "", *details, ""]
    name = (
        "trajectory.md" if a.modules == [1, 3] else f"trajectory_{'_'.join(map(str, a.modules))}.md"
    )
    write_result(name, lines)


if __name__ == "__main__":
    main()
