"""What one forward statics solve (``solve_statics``) costs to compile and to run, with XLA's
full optimisation (what the package uses) and with its :func:`quick` options (backend
optimisation off, what the planner's small programs use).

    python benchmarks/statics_compile.py [--repeats 3]

Cases: a segment under a dead tip load (no obstacle), a segment beside a circle it does not
touch, a segment leaning on a peg (notebook 06's) from the contact-free arc and from its
equilibrium, and three modules beside a circle. Each case and option set runs in a fresh
process without a compilation cache: the statics kernel is traced and lowered, compiled with
those options, run once, then timed over 20 runs (the median). Writes
``benchmarks/results/statics_compile.md``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys

from _machine import machine, write_result

CHILD = """
import json, sys, time
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
import smoothcurve as sc
from smoothcurve.statics import kernel as st_kernel
from smoothcurve.statics import solve as st
from smoothcurve._core.jit import COMPILER_OPTIONS, QUICK_OPTIONS
case, options = sys.argv[1], sys.argv[2]
q0 = None
if case == "segment, dead tip load":
    seg = sc.Segment(EI=1.0, k_axial=1e9, L0=1.0, n_modes=3)
    forces, obstacles, loads = [0.0, 0.0], [], ([1.0], [[0.0, -2.0]])
elif case == "segment, circle":
    seg = sc.Segment(n_modes=3)
    forces, obstacles, loads = [0.0, 20.0], [sc.Circle((0.5, 0.3), 0.1)], None
elif case.startswith("segment, leaning on a peg"):
    seg = sc.Segment()  # notebook 06's: the built-in example's plan, leaning on its peg
    forces, obstacles, loads = [0.164, 51.444], [((0.223671, 0.223591), 0.179477)], None
    if case.endswith("from its equilibrium"):
        # (from the batch's program: the timed compile must not find this one in memory)
        q0 = np.asarray(sc.solve_statics_batch(seg, [forces], obstacles)[0].q)
else:
    seg = sc.Arm.uniform(sc.Segment(EI=1.0, k_axial=900.0, L0=1 / 3, d=0.05), 3)
    forces = np.array([[0.0, 20.0], [30.0, 5.0], [0.0, 40.0]])
    obstacles, loads = [sc.Circle((0.5, 0.3), 0.1)], None
args = st.check_inputs(seg, forces, obstacles, loads, q0, 40)
seg = jax.tree.map(lambda v: jnp.asarray(v, dtype=float), seg)
args = (seg, args[0], *jax.tree.map(lambda v: jnp.asarray(v, dtype=float), args[1:]))
opts = COMPILER_OPTIONS if options == "full" else QUICK_OPTIONS
f = jax.jit(st_kernel.statics_kernel, static_argnums=6, compiler_options=opts)
t0 = time.perf_counter()
lowered = f.trace(*args, 40).lower()
t1 = time.perf_counter()
compiled = lowered.compile()
t2 = time.perf_counter()
out = jax.block_until_ready(compiled(*args))
runs = []
for _ in range(20):
    t = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    runs.append(time.perf_counter() - t)
print(json.dumps(dict(trace=t1 - t0, xla=t2 - t1, run=sorted(runs)[10],
                      status=int(out["status"]), tip=np.asarray(out["tip"]).tolist())))
"""

CASES = (
    "segment, dead tip load",
    "segment, circle",
    "segment, leaning on a peg, from the arc",
    "segment, leaning on a peg, from its equilibrium",
    "three modules, circle",
)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeats", type=int, default=3, help="fresh processes per case and options")
    args = ap.parse_args()
    lines = [
        "# One forward statics solve: compile and run, full optimisation against quick",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/statics_compile.py --repeats "
        f"{args.repeats}`. A fresh process each, no cache; medians of {args.repeats} (range). "
        "'quick' is the package's option set for programs that run for milliseconds (XLA's "
        "backend optimisation off); `solve_statics` and its batches use the full one.",
        "",
        "| case | options | trace and lower [s] | XLA compile [s] | one solve [ms] | status | "
        "tip agrees with full |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for case in CASES:
        tips = {}
        for options in ("full", "quick"):
            got = []
            for _ in range(args.repeats):
                out = subprocess.run(
                    [sys.executable, "-c", CHILD, case, options],
                    capture_output=True,
                    text=True,
                    check=True,
                )
                got.append(json.loads(out.stdout.strip().splitlines()[-1]))
            tips[options] = got[0]["tip"]

            def cell(key, scale=1.0, fmt="{:.2f}", got=got):
                vals = [g[key] * scale for g in got]
                mid = statistics.median(vals)
                return f"{fmt.format(mid)} ({fmt.format(min(vals))}-{fmt.format(max(vals))})"

            agree = max(abs(a - b) for a, b in zip(tips[options], tips["full"], strict=True))
            lines.append(
                f"| {case} | {options} | {cell('trace')} | {cell('xla')} | "
                f"{cell('run', 1e3, '{:.1f}')} | {got[0]['status']} | {agree:.1e} |"
            )
            print(lines[-1], flush=True)
    write_result("statics_compile.md", lines, echo=False)


if __name__ == "__main__":
    main()
