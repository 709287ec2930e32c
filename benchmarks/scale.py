"""Throughput of ``plan_batch`` against batch size and device count (issue 16).

    python benchmarks/scale.py [--devices 1,2,4] [--problems 4,16,64] [--starts 16]

Each device count runs in a fresh process; on a CPU host the devices are virtual
(``XLA_FLAGS=--xla_force_host_platform_device_count=D``), so they share the same cores. Each
batch is the one-module planted suite (benchmarks/data, 20 scenarios) repeated to the batch
size, planned with ``verify=False``: the first call gives the compile time, a second call of
the same shape the solve time. Memory is the process's peak resident set after each batch
(``ru_maxrss``, monotone, imports and compiles included). Writes
``benchmarks/results/scale.md``, and the suite as JSON lines for ``smoothcurve batch``
(``benchmarks/data/planted_suite_seed0_n20.jsonl``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

from _machine import machine, write_result

HERE = Path(__file__).parent
SUITE = HERE / "data" / "planted_suite_seed0_n20.json"
JSONL = HERE / "data" / "planted_suite_seed0_n20.jsonl"

CHILD = """
import json, resource, sys, time
import jax, numpy as np
import smoothcurve as sc
rows = json.load(open(sys.argv[1]))
sizes, starts = [int(v) for v in sys.argv[2].split(",")], int(sys.argv[3])
seg = sc.Segment()
suite = [sc.PlanningProblem(segment=seg, target=r["target"],
         obstacles=sc.Obstacles.from_list([(r["center"], r["radius"])])) for r in rows]
devices = len(jax.local_devices())
for n in sizes:
    problems = [suite[i % len(suite)] for i in range(n)]
    first = sc.plan_batch(problems, jax.random.key(0), starts, verify=False)
    again = sc.plan_batch(problems, jax.random.key(0), starts, verify=False)
    print(json.dumps(dict(devices=devices, problems=n, starts=starts,
        compile_s=first[0].compile_s, solve_s=again[0].solve_s,
        solved=sum(r.status.name == "SOLVED" for r in again),
        same=all(int(a.status) == int(b.status) for a, b in zip(first, again)),
        result_bytes_per_start=sum(np.asarray(v).nbytes for v in first[0].starts.values()) / starts,
        peak_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        platform=jax.devices()[0].platform)), flush=True)
"""


def suite_jsonl() -> Path:
    """The planted suite as problem lines for ``smoothcurve batch`` (written once)."""
    rows = json.loads(SUITE.read_text())
    lines = [
        json.dumps(
            {
                "id": f"planted{i}",
                "segment": {"EI": 1.0, "k_axial": 300.0, "L0": 1.0, "d": 0.05},
                "target": {"pose": r["target"]},
                "obstacles": [{"center": r["center"], "radius": r["radius"]}],
            }
        )
        for i, r in enumerate(rows)
    ]
    JSONL.write_text("\n".join(lines) + "\n")
    return JSONL


def run(devices: int, sizes: str, starts: int) -> list:
    env = {**os.environ, "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices}"}
    out = subprocess.run(
        [sys.executable, "-c", CHILD, str(SUITE), sizes, str(starts)],
        capture_output=True,
        text=True,
        env=env,
    )
    if out.returncode:
        raise RuntimeError(out.stderr.strip().splitlines()[-1])
    return [json.loads(line) for line in out.stdout.splitlines() if line.startswith("{")]


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--devices", default="1,2,4")
    ap.add_argument("--problems", default="4,16,64")
    ap.add_argument("--starts", type=int, default=16)
    args = ap.parse_args()
    suite_jsonl()
    rows = []
    for d in (int(v) for v in args.devices.split(",")):
        for r in run(d, args.problems, args.starts):
            rows.append(r)
            print(r, flush=True)
    base = {r["problems"]: r["solve_s"] for r in rows if r["devices"] == rows[0]["devices"]}
    lines = [
        "# Throughput of `plan_batch` against batch size and device count",
        "",
        f"Machine: {machine()}; platform {rows[0]['platform']}, float64. Command: "
        f"`python benchmarks/scale.py --devices {args.devices} --problems {args.problems} "
        f"--starts {args.starts}`. The one-module planted suite (20 scenarios) repeated to each "
        "batch size, `verify=False`. Solve = a second call of the same shape; compile = the "
        "first call's. On a CPU the devices are virtual "
        "(`--xla_force_host_platform_device_count`): they share the machine's cores, so they "
        "cannot add speed beyond the core count; the table shows what sharding costs there.",
        "",
        "| devices | problems | starts | compile [s] | solve [s] | problems/s | starts/s "
        "| speed-up | solved | peak memory [MB] |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        rate = r["problems"] / r["solve_s"]
        lines.append(
            f"| {r['devices']} | {r['problems']} | {r['starts']} | {r['compile_s']:.1f} | "
            f"{r['solve_s']:.2f} | {rate:.1f} | {rate * r['starts']:.0f} | "
            f"{base[r['problems']] / r['solve_s']:.2f}x | {r['solved']}/{r['problems']} | "
            f"{r['peak_mb']:.0f} |"
        )
    per_start = rows[0]["result_bytes_per_start"]
    top = max(rows, key=lambda r: r["problems"] * r["starts"])
    lines += [
        "",
        "Memory: problems x starts run in chunks of 256 rows (`chunk`), so the solver's working "
        "memory is that of one chunk whatever the batch; what grows with the batch is its "
        f"inputs and results, {per_start / 1024:.1f} KiB a start. The largest batch above "
        f"({top['problems']} problems x {top['starts']} starts) peaked at "
        f"{top['peak_mb']:.0f} MB, compiles included; at that rate 1 GiB holds the results of "
        f"about {2**30 / per_start:,.0f} starts, so on this 24 GiB host memory does not bound a "
        "batch before time does. `smoothcurve batch` keeps only one call's results "
        "(`--chunk` problems) in memory at a time.",
    ]
    write_result("scale.md", lines)


if __name__ == "__main__":
    main()
