"""Every benchmark, one after another, and where its results went.

    python benchmarks/run_all.py [--only kinematics,solver,...] [--list]

Runs each script below with this interpreter (from the repository root, as their docstrings
say), prints its output as it goes, then a table of elapsed times and result files. The whole
run takes about an hour on a 2-core machine, most of it the sequential SciPy/IPOPT baselines of
``planning.py``; run on a quiet machine, since the timings are wall-clock.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).parent
ROOT = HERE.parent
# name: (script arguments, result files under benchmarks/results/)
BENCHMARKS = {
    "kinematics": ([], ["kinematics.md"]),
    "solver": ([], ["solver.md"]),
    "planning_suite": ([], ["planning_suite.md"]),
    "planning_suite_arm3": (["--modules", "3"], ["planning_suite_arm3.md"]),
    "plan_options": ([], ["plan_options.md"]),
    "planner_profile": ([], ["planner_profile.md"]),
    "planning": (
        ["--starts", "16,64", "--fd-starts", "16", "--max-seconds-per-scenario", "120"],
        ["planning.md", "planning_success_vs_time.png"],
    ),
    "planning_arm3": (
        "--modules 3 --scenarios 10 --starts 64 --methods smoothcurve,slsqp,ipopt".split(),
        ["planning_arm3.md", "planning_arm3_success_vs_time.png"],
    ),
    "memory": ([], ["memory.md"]),
    "verdicts": ([], ["verdicts.md"]),
    "latency": ([], ["latency.md"]),
    "replanning": ([], ["replanning.md"]),
    "scale": ([], ["scale.md"]),
    "gradients": ([], ["gradients.md"]),
    "figures": ([], ["plan_example.png", "plan_contact_vs_free.png"]),
}
# names that run another name's script
SCRIPTS = {"planning_suite_arm3": "planning_suite", "planning_arm3": "planning"}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--only", default="", help="comma-separated names (default: all)")
    ap.add_argument("--list", action="store_true", help="list the benchmarks and exit")
    args = ap.parse_args()
    names = [n for n in args.only.split(",") if n] or list(BENCHMARKS)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        ap.error(f"unknown benchmark(s) {unknown}; choose from {', '.join(BENCHMARKS)}")
    if args.list:
        for name, (argv, outputs) in BENCHMARKS.items():
            cmd = " ".join([f"python benchmarks/{SCRIPTS.get(name, name)}.py", *argv])
            print(f"{name:15s} {cmd} -> {', '.join(outputs)}")
        return 0
    done = []
    for name in names:
        argv, outputs = BENCHMARKS[name]
        cmd = [sys.executable, str(HERE / f"{SCRIPTS.get(name, name)}.py"), *argv]
        print(f"=== {name}: {' '.join(cmd[1:])}", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call(cmd, cwd=ROOT)
        done.append((name, rc, time.perf_counter() - t0, outputs))
    print("\nbenchmark        status  minutes  results")
    for name, rc, seconds, outputs in done:
        files = ", ".join(str((HERE / "results" / f).relative_to(ROOT)) for f in outputs)
        print(f"{name:15s}  {'ok' if rc == 0 else f'rc={rc}':6s}  {seconds / 60:7.1f}  {files}")
    return max(rc for _, rc, _, _ in done)


if __name__ == "__main__":
    sys.exit(main())
