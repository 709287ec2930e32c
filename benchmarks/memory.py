"""Peak memory and time per start of ``plan`` with many starts, chunked and unchunked (issue 18).

    python benchmarks/memory.py [--starts 64,2000,20000] [--chunks 256,0]

Each run is a fresh Python process that plans the built-in example with ``verify=False`` and
reports its own peak resident memory (``ru_maxrss``). ``--chunks 0`` means no chunking (all
starts in one ``vmap``, the planner before issue 18). Writes ``benchmarks/results/memory.md``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from _machine import machine, write_result

CHILD = """
import json, resource, sys, time
import jax
import smoothcurve as sc
from smoothcurve.io.config import example_path, load_problem
n, chunk = int(sys.argv[1]), int(sys.argv[2])
problem, _ = load_problem(example_path("behind_obstacle"))
t0 = time.perf_counter()
r = sc.plan(problem, jax.random.key(0), n, verify=False, chunk=chunk or n, model="global")
wall = time.perf_counter() - t0
print(json.dumps(dict(compile_s=r.compile_s, solve_s=r.solve_s, wall_s=wall, solved=r.n_solved,
                      peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def run(n: int, chunk: int) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(n), str(chunk)], capture_output=True, text=True
    )
    if out.returncode:
        return {"error": out.stderr.strip().splitlines()[-1]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--starts", default="64,2000,20000")
    ap.add_argument("--chunks", default="256,0", help="0 = unchunked")
    args = ap.parse_args()
    rows = []
    for n in (int(v) for v in args.starts.split(",")):
        for chunk in (int(v) for v in args.chunks.split(",")):
            r = run(n, chunk)
            rows.append((n, chunk, r))
            print(n, chunk or "none", r, flush=True)
    lines = [
        "# Peak memory and speed of `plan` with many starts (the built-in example)",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/memory.py --starts {args.starts} "
        f"--chunks {args.chunks}`. One fresh process a row, `verify=False`; peak = the "
        "process's maximum resident memory (imports and compile included).",
        "",
        "| starts | chunk | peak memory [MB] | solve [s] | solve per start [ms] | compile [s] | "
        "starts solved |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for n, chunk, r in rows:
        label = str(chunk) if chunk else "none"
        if "error" in r:
            lines.append(f"| {n} | {label} | failed: {r['error']} | | | | |")
            continue
        lines.append(
            f"| {n} | {label} | {r['peak_mb']:.0f} | {r['solve_s']:.2f} | "
            f"{1e3 * r['solve_s'] / n:.2f} | {r['compile_s']:.1f} | {r['solved']} |"
        )
    write_result("memory.md", lines)


if __name__ == "__main__":
    main()
