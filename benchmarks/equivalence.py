"""Are this checkout's answers those of another revision? Plans and statics of the built-in
examples through the CLI, their JSON compared number by number (timings left out).

    python benchmarks/equivalence.py --against REV

Each run is a fresh process with a cache folder of its own; REV runs from a temporary git
worktree (``PYTHONPATH``). Writes ``benchmarks/results/equivalence.md``: per case, how many
numbers differ and the largest difference, and any other difference (a key, a status)."""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from _machine import machine, write_result

ROOT = Path(__file__).resolve().parents[1]
CASES = {
    "plan --example": ["plan", "--example"],
    "plan --example three_modules": ["plan", "--example", "three_modules"],
    "plan --example behind_obstacle --starts 16": [
        "plan",
        "--example",
        "behind_obstacle",
        "--starts",
        "16",
    ],  # fmt: skip
    "statics on_the_rod (contact-adapted)": [
        "statics",
        "{tree}/smoothcurve/examples/on_the_rod.toml",
        "--forces",
        "0.164",
        "51.444",
    ],  # fmt: skip
    "statics behind_obstacle (global)": [
        "statics",
        "{tree}/smoothcurve/examples/behind_obstacle.toml",
        "--model",
        "global",
        "--forces",
        "0.164",
        "51.44",
    ],  # fmt: skip
}


def answers(tree: Path, folder: Path) -> dict:
    """Each case's JSON (without its timing) from the package in ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree), SMOOTHCURVE_CACHE_DIR=str(folder / "cache"))
    out = {}
    for i, (name, args) in enumerate(CASES.items()):
        path = folder / f"{i}.json"
        cmd = [sys.executable, "-m", "smoothcurve.cli", *[a.format(tree=tree) for a in args]]
        subprocess.run([*cmd, "--json", str(path)], env=env, capture_output=True, cwd=folder)
        out[name] = json.loads(path.read_text()) if path.exists() else None
        if out[name] is not None:
            out[name].pop("timing", None)
    return out


def differences(a, b, path=""):
    """(path, absolute difference or a description) of every place where a and b differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        found = []
        for k in sorted(set(a) | set(b)):
            if k not in a or k not in b:
                found.append((f"{path}/{k}", "only in " + ("this checkout" if k in b else "REV")))
            else:
                found += differences(a[k], b[k], f"{path}/{k}")
        return found
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [(path, f"{len(a)} entries against {len(b)}")]
        pairs = enumerate(zip(a, b, strict=True))
        return [d for i, (x, y) in pairs for d in differences(x, y, f"{path}[{i}]")]
    if isinstance(a, float) and isinstance(b, float):
        same = a == b or (math.isnan(a) and math.isnan(b))
        return [] if same else [(path, abs(a - b))]
    return [] if a == b else [(path, f"{a!r} against {b!r}")]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--against", required=True, metavar="REV")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        tree = tmp / "tree"
        git = ["git", "worktree", "add", "-f", "-q", str(tree), args.against]
        subprocess.run(git, cwd=ROOT, check=True)
        try:
            (tmp / "rev").mkdir()
            (tmp / "this").mkdir()
            old = answers(tree, tmp / "rev")
            new = answers(ROOT, tmp / "this")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT)
    rows = []
    for name in CASES:
        if old[name] is None or new[name] is None:
            rows.append(f"| {name} | no JSON (REV: {old[name] is not None}, this: "
                        f"{new[name] is not None}) | | |")  # fmt: skip
            continue
        found = differences(old[name], new[name])
        numbers = [d for _, d in found if isinstance(d, float)]
        other = [f"{p}: {d}" for p, d in found if not isinstance(d, float)]
        largest = f"{max(numbers):.3g}" if numbers else "0"
        rows.append(f"| {name} | {len(numbers)} | {largest} | {'; '.join(other[:3]) or 'none'} |")
    command = " ".join(["python benchmarks/equivalence.py", *sys.argv[1:]])
    lines = [
        f"# This checkout's answers against {args.against}",
        "",
        f"Machine: {machine()}. Command: `{command}`. The CLI's JSON of each case, timings left "
        "out, compared number by number.",
        "",
        "| case | numbers that differ | largest difference | other differences |",
        "| --- | --- | --- | --- |",
        *rows,
    ]
    write_result("equivalence.md", lines)


if __name__ == "__main__":
    main()
