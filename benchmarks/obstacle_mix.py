"""Compile and solve time of a scene of mixed obstacle kinds against one circle (issue 13).

    python benchmarks/obstacle_mix.py [--starts 64]

Plans the built-in example (its circle), then the same target among four obstacles of four
kinds (its circle, a floor, a box and a capsule, the last three out of the way), each in a
fresh Python process with no compilation cache, and writes
``benchmarks/results/obstacle_mix.md``: the compile time, and the median solve time of three
further keys after it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from _machine import machine, write_result

SCENES = {
    "one circle": "[]",
    "circle + half-plane + box + capsule": (
        "[sc.HalfPlane((0.0, -0.6), (0.0, 1.0)),"
        " sc.Box((1.6, 0.2), (0.3, 0.2), angle=0.4),"
        " sc.Capsule((-0.9, 0.2), (-0.9, 0.8), 0.05)]"
    ),
}

CHILD = """
import json, time, jax, numpy as np, smoothcurve as sc
from smoothcurve._config import example_path
problem, _ = sc.load_problem(example_path())
extra = {extra}
circle = sc.Circle(problem.obstacles.centers[0], problem.obstacles.radii[0])
problem = sc.PlanningProblem(problem.segment, problem.target, [circle, *extra])
first = sc.plan(problem, jax.random.key(0), {starts}, verify=False)
again = [sc.plan(problem, jax.random.key(k), {starts}, verify=False) for k in (1, 2, 3)]
solve_s = float(np.median([r.solve_s for r in again]))
status = [r.status.name for r in [first, *again]]
print(json.dumps({{"compile_s": first.compile_s, "solve_s": solve_s, "status": status}}))
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--starts", type=int, default=64)
    args = ap.parse_args()
    rows = {}
    for name, extra in SCENES.items():
        code = CHILD.format(extra=extra, starts=args.starts)
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, check=True
        ).stdout
        rows[name] = json.loads(out.strip().splitlines()[-1])
        print(name, rows[name], flush=True)
    base = rows["one circle"]
    lines = [
        f"# Obstacle mix: compile and solve time ({args.starts} starts)",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/obstacle_mix.py --starts "
        f"{args.starts}`. Each scene in a fresh process, no compilation cache; the solve is the "
        "median of three keys after the compile.",
        "",
        "| scene | compile [s] | solve [s] | compile / circle | solve / circle | statuses |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in rows.items():
        lines.append(
            f"| {name} | {r['compile_s']:.1f} | {r['solve_s']:.3f} | "
            f"{r['compile_s'] / base['compile_s']:.2f}x | {r['solve_s'] / base['solve_s']:.2f}x | "
            f"{', '.join(s.lower() for s in r['status'])} |"
        )
    write_result("obstacle_mix.md", lines)


if __name__ == "__main__":
    main()
