"""Compile and solve time of a scene of mixed obstacle kinds against one circle (issue 13).

    python benchmarks/obstacle_mix.py [--starts 64] [--rounds 6] [--compile-rounds 2]

Plans the built-in example (its circle), then the same target among four obstacles of four
kinds (its circle, a floor, a box and a capsule, the last three out of the way), and writes
``benchmarks/results/obstacle_mix.md``: the compile time of each scene (in a fresh Python
process with no compilation cache, the least of ``--compile-rounds``), and the median solve
time over ``--rounds`` further keys, the two scenes solved in turn in one process.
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
from smoothcurve.io.config import example_path
problem, _ = sc.load_problem(example_path("behind_obstacle"))
circle = sc.Circle(problem.obstacles.centers[0], problem.obstacles.radii[0])
scenes = {{name: sc.PlanningProblem(problem.segment, problem.target, [circle, *extra])
          for name, extra in {scenes}.items()}}
first = {{name: sc.plan(p, jax.random.key(0), {starts}, verify=False, model="global")
         for name, p in scenes.items()}}
solve = {{name: [] for name in scenes}}
status = {{name: [r.status.name] for name, r in first.items()}}
for k in range({rounds}):  # the scenes in turn, so that a change of machine load hits them alike
    for name, p in scenes.items():
        r = sc.plan(p, jax.random.key(1 + k), {starts}, verify=False, model="global")
        solve[name].append(r.solve_s)
        status[name].append(r.status.name)
print(json.dumps({{name: {{"compile_s": first[name].compile_s,
                         "solve_s": float(np.median(solve[name])), "status": status[name]}}
                  for name in scenes}}))
"""


def _child(scenes: dict, starts: int, rounds: int) -> dict:
    code = CHILD.format(
        scenes="{" + ", ".join(f"{k!r}: {v}" for k, v in scenes.items()) + "}",
        starts=starts,
        rounds=rounds,
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=6, help="solves of each scene, in turn")
    ap.add_argument("--compile-rounds", type=int, default=2, help="compiles of each scene")
    args = ap.parse_args()
    compile_s = {name: [] for name in SCENES}
    for _ in range(args.compile_rounds):  # each compile in a fresh process of its own, in turn
        for name, extra in SCENES.items():
            compile_s[name].append(_child({name: extra}, args.starts, 0)[name]["compile_s"])
            print(name, f"compile {compile_s[name][-1]:.1f} s", flush=True)
    compile_s = {name: min(v) for name, v in compile_s.items()}  # the least disturbed
    rows = _child(SCENES, args.starts, args.rounds)  # the solves, interleaved in one process
    base = rows["one circle"]
    lines = [
        f"# Obstacle mix: compile and solve time ({args.starts} starts)",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/obstacle_mix.py --starts "
        f"{args.starts} --rounds {args.rounds} --compile-rounds {args.compile_rounds}`. Each "
        "compile in a fresh process of its own, no compilation cache, the scenes in turn; the "
        "compile time is the least of its rounds. The solves run in one process: the scenes in "
        f"turn, {args.rounds} rounds, so that a change of machine load hits both alike; the "
        "solve is the median over the rounds.",
        "",
        "| scene | compile [s] | solve [s] | compile / circle | solve / circle | statuses |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for name, r in rows.items():
        solved = sum(s == "SOLVED" for s in r["status"])
        lines.append(
            f"| {name} | {compile_s[name]:.1f} | {r['solve_s']:.3f} | "
            f"{compile_s[name] / compile_s['one circle']:.2f}x | "
            f"{r['solve_s'] / base['solve_s']:.2f}x | {solved}/{len(r['status'])} solved |"
        )
    write_result("obstacle_mix.md", lines)


if __name__ == "__main__":
    main()
