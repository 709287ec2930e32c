"""Wall time of one-off CLI runs (issue 15): ``smoothcurve plan`` on the built-in examples, first
(empty compilation cache) and repeat (warm cache), beside IPOPT's one-off run of the same problem.

    python benchmarks/latency.py [--starts 64] [--cases rod,n3,n6,n12,arm3] [--runs 3]
        [--no-ipopt] [--against REV]

Cases: ``rod``, the default example ``on_the_rod`` (planned with the default, contact-adapted
model, issue 19); the report's example ``behind_obstacle`` (the global model) at n_modes 3 (as
shipped), 6 and 12 (the same file with ``n_modes`` changed); the three-module example
``three_modules``. The package ships the exported programs of ``rod`` and ``arm3``
(``smoothcurve/_shipped.py``) and, for a CPU with the build machine's features, their machine
code, so their first run traces nothing and may compile nothing, and ``n3`` shares the rod's
planner and statics; each of the three also gets a first run with the machine code ignored
(``SMOOTHCURVE_NO_SHIPPED_CODE=1``, "shipped code ignored": what a user on another CPU waits
for) and one with everything shipped ignored (``SMOOTHCURVE_NO_SHIPPED=1``, "nothing shipped"),
the one to compare n_modes 6 and 12 with.
Each run is a fresh process with its own ``SMOOTHCURVE_CACHE_DIR`` per case (a new temporary folder,
so the first run compiles everything); the split comes from the CLI's own "where the time went"
line. Timings on shared cores vary by 10-30% from run to run, so each first and repeat run is made
``--runs`` times (each time with a new cache folder): the table gives the median, the range, and the
split of the run nearest the median. IPOPT: a fresh process that imports JAX and CasADi, makes the
same starts and runs IPOPT (``benchmarks/planning.py``'s CasADi model, both stages) from 16 of them
one after another, as a user without smoothcurve's planner would. ``--against REV`` also runs the
same first and repeat runs of every case with the package of git revision REV (a temporary
worktree), in the same session, each run of REV right after the checkout's of the same case, so
that the machine's drift during a session falls on both alike (until 2026-12-23 all of REV's
runs came after all of the checkout's, and a drift of about 15% showed as a difference). Writes
``benchmarks/results/latency.md`` (``latency_against.md`` with ``--against``; another ``--cases``
list writes ``latency_<cases>.md``). The package is byte-compiled first (``compileall``, as
``pip install`` leaves it) and the runs write bytecode as a user's Python does, whatever
``PYTHONDONTWRITEBYTECODE`` says: set, as on this project's machines, every run compiled the
package's source again (0.2 s of each, measured on 2026-12-23)."""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import machine, write_result

ROOT = Path(__file__).resolve().parents[1]
CLI = [sys.executable, "-m", "smoothcurve.cli"]
EXAMPLES = ROOT / "smoothcurve" / "examples"
IPOPT_STARTS = 16
CASES = "rod,n3,n6,n12,arm3"  # the default; other case lists write latency_<cases>.md
SHIPPED_CASES = ("rod", "n3", "arm3")  # whose programs come with the package (_shipped.py)
IGNORED = (  # first runs of those with part of what the package ships passed over
    ("first, shipped code ignored", "SMOOTHCURVE_NO_SHIPPED_CODE"),
    ("first, nothing shipped", "SMOOTHCURVE_NO_SHIPPED"),
)


def run(cmd, env, cwd=None) -> tuple[float, int, str]:
    env = {k: v for k, v in env.items() if k != "PYTHONDONTWRITEBYTECODE"}  # as a user's Python
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=cwd or ROOT)
    return time.perf_counter() - t0, out.returncode, out.stdout + out.stderr


def first_and_repeat(path, starts, cache, source=None, runs=("first", "repeat"), ignore=None):
    """Rows (run, wall, exit code, status, split) of a first and a repeat CLI run of ``path``
    with the cache folder ``cache``; ``source``: a checkout whose package is run instead;
    ``ignore``: the variable that makes the package pass over what it ships
    (``SMOOTHCURVE_NO_SHIPPED``: all of it; ``SMOOTHCURVE_NO_SHIPPED_CODE``: its machine code,
    so that the shipped exported programs are compiled here, as on a CPU they were not built
    for)."""
    env = dict(os.environ, SMOOTHCURVE_CACHE_DIR=str(cache))
    if source is not None:
        env["PYTHONPATH"] = str(source)
    if ignore is not None:
        env[ignore] = "1"
    rows = []
    for label in runs:
        wall, code, text = run(CLI + ["plan", str(path), "--starts", str(starts)], env, source)
        split = re.search(r"where the time went: (.*)", text) or re.search(r"timing: (.*)", text)
        status = re.search(r"^status: (\S+)", text, re.M)
        rows.append(
            (
                label,
                wall,
                code,
                status.group(1) if status else "?",
                split.group(1) if split else text.strip().splitlines()[-1],
            )
        )
        print(rows[-1], flush=True)
    return rows


def median_rows(runs: list[list[tuple]]) -> list[tuple]:
    """One row per label from ``runs`` (each a list of first_and_repeat rows): the median wall
    time with its range, and the exit code, status and split of the run nearest the median."""
    out = []
    for rows in zip(*runs, strict=True):
        walls = sorted(r[1] for r in rows)
        median = walls[len(walls) // 2]
        near = min(rows, key=lambda r: abs(r[1] - median))
        spread = f" ({walls[0]:.1f}-{walls[-1]:.1f})" if len(walls) > 1 else ""
        out.append((near[0], f"{median:.1f}{spread}", *near[2:]))
    return out


def problem_file(case: str, folder: Path, examples: Path = EXAMPLES) -> Path:
    """The TOML of a case: a shipped example, or the one-module example with n_modes changed
    (from ``examples``, the package's examples folder)."""
    if case == "arm3":
        return examples / "three_modules.toml"
    if case == "rod":
        return examples / "on_the_rod.toml"
    n = int(case[1:])
    text = (examples / "behind_obstacle.toml").read_text()
    text, count = re.subn(r"(?m)^n_modes = \d+", f"n_modes = {n}", text)
    assert count == 1, "the example sets n_modes once"
    path = folder / f"behind_obstacle_n{n}.toml"
    path.write_text(text)
    return path


IPOPT_SCRIPT = """
import sys, time
t0 = time.perf_counter()
sys.path.insert(0, "benchmarks")
import jax
jax.config.update("jax_enable_x64", True)
import smoothcurve as sc
from planning import CasadiModel, judge
from smoothcurve._planning import _initial_guesses
from smoothcurve._planning import PlanStatus
problem, _ = sc.load_problem(sys.argv[1])
z0s = _initial_guesses(problem, jax.random.key(0), int(sys.argv[2]), True)
model = CasadiModel(problem)
t1 = time.perf_counter()
solved = 0
for z0 in z0s:
    z, p, result, steps = model.start(problem, z0)
    solved += judge(problem, z, p, result, steps) == PlanStatus.SOLVED
t2 = time.perf_counter()
print(f"IPOPT: {solved} of {len(z0s)} starts solved; setup {t1 - t0:.2f} s, solves {t2 - t1:.2f} s")
"""


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--starts", type=int, default=64)
    ap.add_argument("--cases", default=CASES)
    ap.add_argument("--runs", type=int, default=3, help="first and repeat runs of each case")
    ap.add_argument("--no-ipopt", action="store_true")
    ap.add_argument("--against", metavar="REV", help="also time the example with revision REV")
    args = ap.parse_args()
    rows, against_rows = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        tree = None
        if args.against:
            tree = tmp / "against"
            subprocess.run(
                ["git", "worktree", "add", "-f", "-q", str(tree), args.against],
                cwd=ROOT,
                check=True,
            )
        compile_all = [sys.executable, "-m", "compileall", "-q", "smoothcurve"]
        for source in (ROOT, tree):  # byte-compiled, as pip install leaves a package
            if source is not None:
                subprocess.run(compile_all, cwd=source)
        try:
            for case in args.cases.split(","):
                path = problem_file(case, tmp)
                if tree is not None:
                    example = problem_file(case, tree, tree / "smoothcurve" / "examples")
                runs, against = [], []
                for r in range(args.runs):  # the two revisions in turn: drift hits both alike
                    runs.append(first_and_repeat(path, args.starts, tmp / f"cache-{case}-{r}"))
                    if tree is not None:
                        cache = tmp / f"against-{case}-{r}"
                        against.append(first_and_repeat(example, args.starts, cache, tree))
                rows += [(case, *row) for row in median_rows(runs)]
                if against:
                    label = f"{case}, against {args.against}"
                    against_rows += [(label, *row) for row in median_rows(against)]
                if case in SHIPPED_CASES:  # the same first run without the package's programs
                    for label, ignore in IGNORED:
                        cache = tmp / f"cache-{case}-{ignore}"
                        once = first_and_repeat(
                            path, args.starts, cache, runs=(label,), ignore=ignore
                        )
                        rows += [(case, *row) for row in median_rows([once])]
                if not args.no_ipopt and case not in ("arm3", "rod"):
                    wall, code, text = run(
                        [sys.executable, "-c", IPOPT_SCRIPT, str(path), str(IPOPT_STARTS)],
                        os.environ,
                    )
                    line = re.search(r"IPOPT: .*", text)
                    rows.append(
                        (
                            case,
                            f"IPOPT, {IPOPT_STARTS} starts",
                            f"{wall:.1f}",
                            code,
                            "",
                            line.group(0) if line else text.strip().splitlines()[-1],
                        )
                    )
                    print(rows[-1], flush=True)
        finally:
            if tree is not None:
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT)
        rows += against_rows
        env = dict(os.environ, SMOOTHCURVE_CACHE_DIR=str(tmp / "cache-n3"))
        wall, code, _ = run(CLI + ["plan", "--example", "--json", "/nonexistent/x.json"], env)
        rows.append(("", "bad output path (refused)", f"{wall:.1f}", code, "", ""))
        wall, code, _ = run(CLI + ["--help"], env)
        rows.append(("", "--help", f"{wall:.1f}", code, "", ""))
        wall, code, _ = run([sys.executable, "-c", "import smoothcurve, jax"], env)
        rows.append(("", "import smoothcurve and jax", f"{wall:.1f}", code, "", ""))
    names = {
        "n3": "example, n_modes 3",
        "n6": "example, n_modes 6",
        "n12": "example, n_modes 12",
        "arm3": "three_modules",
        "rod": "on_the_rod (contact-adapted)",
    }
    command = " ".join(["python benchmarks/latency.py", *sys.argv[1:]])
    lines = [
        f"# One-off CLI runs: `smoothcurve plan PROBLEM --starts {args.starts}`",
        "",
        f"Machine: {machine()}. Command: `{command}`. "
        "Wall time of a fresh process each, imports included; first = empty cache folder, "
        f"repeat = the same folder again; median of {args.runs} (range), each with a new folder.",
        "",
        "| problem | run | wall [s] | exit code | status | where the time went (the CLI's line) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    lines += [
        f"| {names.get(case, case)} | {label} | {wall} | {code} | {status} | {split} |"
        for case, label, wall, code, status, split in rows
    ]
    name = "latency" if args.cases == CASES else "latency_" + args.cases.replace(",", "-")
    write_result(f"{name}_against.md" if args.against else f"{name}.md", lines)


if __name__ == "__main__":
    main()
