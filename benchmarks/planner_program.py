"""The planner's compiled program on the built-in example (issue 15): its size and what it costs
to trace, lower, compile and run, with the starts in sequence (the CPU default) or in a ``vmap``.

    python benchmarks/planner_program.py [--starts 64] [--variants map,vmap]

Each variant runs in a fresh process (no compilation cache): ``jax.jit(_plan_batch)`` is
traced, lowered to StableHLO (its line count is the program's size) and compiled, then run
twice; the starts solved come from the second run. ``vmap`` replaces the sequential
``lax.map`` over the starts by a ``vmap`` (what an accelerator gets). Writes
``benchmarks/results/planner_program.md``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from _machine import machine, write_result

CHILD = """
import json, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import numpy as np
import smoothcurve as sc
from smoothcurve.planning import plan as P
from smoothcurve.planning import solve as _solve
from smoothcurve.planning import starts as _starts
from smoothcurve.io.config import example_path
variant, n = sys.argv[1], int(sys.argv[2])
if variant == "vmap":
    _solve._chunked_vmap = lambda fn, xs, chunk: jax.vmap(fn)(xs)
problem, _ = sc.load_problem(example_path("behind_obstacle"))
z0s = _starts._random_starts(problem, jax.random.key(0), n, True)
options = _solve._default_options(None, True, problem)
f = jax.jit(_solve._plan_batch, static_argnames=_solve._STATIC)
t0 = time.perf_counter()
traced = f.trace(problem, z0s, contact=True, tol=sc.Tolerances(), options=options)
t1 = time.perf_counter()
lowered = traced.lower()
t2 = time.perf_counter()
lines = lowered.as_text().count(chr(10))
compiled = lowered.compile()
t3 = time.perf_counter()
jax.block_until_ready(compiled(problem, z0s))
t4 = time.perf_counter()
out = jax.block_until_ready(compiled(problem, z0s))
t5 = time.perf_counter()
solved = int(np.sum(np.asarray(out["status"]) == int(sc.PlanStatus.SOLVED)))
print(json.dumps(dict(trace=t1 - t0, lower=t2 - t1, xla=t3 - t2, run=t5 - t4, lines=lines,
                      solved=solved)))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--variants", default="map,vmap")
    args = ap.parse_args()
    rows = []
    for variant in args.variants.split(","):
        out = subprocess.run(
            [sys.executable, "-c", CHILD, variant, str(args.starts)],
            capture_output=True,
            text=True,
            check=True,
        )
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append((variant, r))
        print(variant, r, flush=True)
    lines = [
        f"# The planner's program: built-in example, {args.starts} starts",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/planner_program.py --starts "
        f"{args.starts} --variants {args.variants}`. Each variant in a fresh process, no cache.",
        "",
        "| starts run | StableHLO lines | trace [s] | lower [s] | XLA [s] | run [s] | solved |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    names = {"map": "in sequence (lax.map, CPU default)", "vmap": "vmap"}
    lines += [
        f"| {names.get(v, v)} | {r['lines']} | {r['trace']:.1f} | {r['lower']:.1f} | "
        f"{r['xla']:.1f} | {r['run']:.2f} | {r['solved']}/{args.starts} |"
        for v, r in rows
    ]
    write_result("planner_program.md", lines)


if __name__ == "__main__":
    main()
