"""Where the planner's starts end and where its time goes (the profile behind ``PLAN_OPTIONS``).

    python benchmarks/planner_profile.py [--scenarios 20] [--starts 64]

On the saved planted suite (``benchmarks/planning_suite.py``), with the default options:
1. the statuses of every start, from plain random starts (``_random_starts``) and from the
   target-reaching starts the planner makes of them inside its program (``_reached``);
2. what the starts cost to make (after their compile) at 16, 64 and 256 starts;
3. one Levenberg-Marquardt Jacobian of the full least-squares residual (objective, equalities,
   inequalities and bounds) for a batch of ``--starts``, the step that dominates a solve.
Writes ``benchmarks/results/planner_profile.md``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from _machine import machine, write_result
from planning_suite import load_or_build

import smoothcurve as sc
from smoothcurve.planning.formulation import (
    equalities,
    inequalities,
    plan_residual,
    variable_bounds,
)
from smoothcurve.planning.plan import Tolerances
from smoothcurve.planning.solve import PLAN_OPTIONS, _plan_batch_jit
from smoothcurve.planning.starts import _initial_guesses, _random_starts

HERE = Path(__file__).parent


def best_ms(fn, *args, repeats=5, number=50):
    jax.block_until_ready(fn(*args))
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(number):
            out = fn(*args)
        jax.block_until_ready(out)
        best = min(best, (time.perf_counter() - t0) / number)
    return 1e3 * best


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--scenarios", type=int, default=20)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    suite, path = load_or_build(args.scenarios, args.seed)
    n, tol = args.starts, Tolerances()
    names = [s.name.lower() for s in sc.PlanStatus]
    counts = {"random": np.zeros(len(names), int), "reaching": np.zeros(len(names), int)}
    scenarios = {"random": 0, "reaching": 0}
    for i, s in enumerate(suite):
        key = jax.random.key(i)
        z0s = _random_starts(s.problem, key, n, True)
        for kind, reach in (("random", False), ("reaching", True)):
            out = _plan_batch_jit(
                s.problem, z0s, contact=True, tol=tol, options=PLAN_OPTIONS, reach=reach
            )
            status = np.asarray(out["status"])
            counts[kind] += np.bincount(status, minlength=len(names))
            scenarios[kind] += bool(np.any(status == sc.PlanStatus.SOLVED))
    total = len(suite) * n
    lines = [
        f"# Planner profile: {len(suite)} planted scenarios, {n} starts",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/planner_profile.py --scenarios "
        f"{args.scenarios} --starts {n}`. Suite: `{path.relative_to(HERE.parent)}`. Options: "
        f"`PLAN_OPTIONS` ({PLAN_OPTIONS.max_steps} x {PLAN_OPTIONS.max_inner_steps} steps).",
        "",
        "## How the starts end",
        "",
        "| starts | scenarios solved | " + " | ".join(names) + " |",
        "| --- | --- | " + " | ".join("---" for _ in names) + " |",
    ]
    for kind, c in counts.items():
        cells = " | ".join(f"{v} ({100 * v / total:.0f}%)" for v in c)
        lines.append(f"| {kind} | {scenarios[kind]}/{len(suite)} | {cells} |")

    problem = suite[0].problem
    lines += ["", "## Making the starts (after compile)", "", "| starts | ms |", "| --- | --- |"]
    for k in (16, 64, 256):
        ms = best_ms(lambda k=k: _initial_guesses(problem, jax.random.key(0), k, True))
        lines.append(f"| {k} | {ms:.2f} |")

    stage = (problem, {"heuristics": jnp.asarray(1.0)})
    lower, upper = variable_bounds(problem, True, 1.0)

    def lm_residual(z):
        pieces = [plan_residual(z, stage), equalities(z, stage), inequalities(z, stage)]
        return jnp.concatenate([*pieces, lower - z, z - upper])

    z0s = _initial_guesses(problem, jax.random.key(0), n, True)
    rows = jax.eval_shape(lm_residual, z0s[0]).shape[0]
    values_ms = best_ms(jax.jit(jax.vmap(lm_residual)), z0s)
    jacobian_ms = best_ms(jax.jit(jax.vmap(jax.jacfwd(lm_residual))), z0s)
    lines += [
        "",
        f"## One Jacobian of the {rows}-row least-squares residual, batch of {n}",
        "",
        "| what | ms |",
        "| --- | --- |",
        f"| values | {values_ms:.3f} |",
        f"| forward-mode Jacobian | {jacobian_ms:.3f} |",
    ]
    write_result("planner_profile.md", lines)


if __name__ == "__main__":
    main()
