"""Wall time of one-off CLI runs: ``smoothcurve plan --example``, first (empty compilation cache)
and repeat (warm cache), plus a refused bad input.

    python benchmarks/latency.py [--starts 64]

Each run is a fresh process with its own ``SMOOTHCURVE_CACHE_DIR`` (a new temporary folder, so
the first run compiles everything). Writes ``benchmarks/results/latency.md``.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time

from _machine import machine, write_result

CLI = [sys.executable, "-m", "smoothcurve.cli"]


def run(argv, env) -> tuple[float, int, str]:
    t0 = time.perf_counter()
    out = subprocess.run(CLI + argv, capture_output=True, text=True, env=env)
    return time.perf_counter() - t0, out.returncode, out.stdout + out.stderr


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--starts", type=int, default=64)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, SMOOTHCURVE_CACHE_DIR=cache)
        plan = ["plan", "--example", "--starts", str(args.starts)]
        for label in ("first run (empty cache)", "repeat run (warm cache)"):
            wall, code, text = run(plan, env)
            timing = re.search(r"timing: (.*)", text)
            rows.append((label, wall, code, timing.group(1) if timing else ""))
            print(rows[-1], flush=True)
        wall, code, _ = run(["plan", "--example", "--json", "/nonexistent/x.json"], env)
        rows.append(("bad output path (refused)", wall, code, ""))
        wall, code, _ = run(["--help"], env)
        rows.append(("--help", wall, code, ""))
    lines = [
        f"# One-off CLI runs: `smoothcurve plan --example --starts {args.starts}`",
        "",
        f"Machine: {machine()}. Command: `python benchmarks/latency.py --starts {args.starts}`. "
        "Wall time of a fresh process each, imports included.",
        "",
        "| run | wall [s] | exit code | the run's own timing line |",
        "| --- | --- | --- | --- |",
    ]
    lines += [f"| {label} | {wall:.1f} | {code} | {timing} |" for label, wall, code, timing in rows]
    write_result("latency.md", lines)


if __name__ == "__main__":
    main()
