"""Wall time of one-off CLI runs as a user meets them: ``smoothcurve plan`` from a wheel install,
first (empty compilation cache), repeat (warm cache) and first after ``smoothcurve warmup``,
beside IPOPT's one-off run of the same problem.

    python benchmarks/latency.py [--cases rod,arm3] [--runs 3] [--no-ipopt] [--against REV]

Cases: ``rod``, the default example (``plan --example``: on_the_rod, contact-adapted model);
``arm3``, the three-module example; ``n3``, ``n6``, ``n12``: the report's example
``behind_obstacle`` (global model) with that many modes. The package is built as a wheel and
installed into a fresh virtual environment that sees this interpreter's dependencies (a ``.pth``
file), so the runs import the installed wheel, as a user's do. Each first run gets a new cache
folder (``SMOOTHCURVE_CACHE_DIR``); the repeat reuses it; "after warmup" runs ``smoothcurve
warmup`` on the case in a new folder first (its time is given too). Timings on shared cores vary
from run to run, so each is made ``--runs`` times: the table gives the median and the range.
IPOPT: a fresh process that imports JAX and CasADi, makes 16 starts and runs IPOPT
(``benchmarks/planning.py``'s CasADi model) from each, as a user without smoothcurve's planner
would. ``--against REV`` also times git revision REV's wheel, each of its runs right after the
current one's, so that drift during a session falls on both alike. Writes
``benchmarks/results/latency.md`` (``latency_against.md`` with ``--against``)."""

from __future__ import annotations

import argparse
import os
import re
import site
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import machine, write_result

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "smoothcurve" / "examples"
IPOPT_STARTS = 16
NAMES = {
    "rod": "plan --example (on_the_rod, contact-adapted)",
    "arm3": "three_modules",
    "n3": "behind_obstacle, n_modes 3",
    "n6": "behind_obstacle, n_modes 6",
    "n12": "behind_obstacle, n_modes 12",
}


def run(cmd, env) -> tuple[float, int, str]:
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=env.get("HOME"))
    return time.perf_counter() - t0, out.returncode, out.stdout + out.stderr


def install_wheel(source: Path, folder: Path) -> Path:
    """Build ``source``'s wheel and install it, without its dependencies, into a new venv that
    sees this interpreter's site-packages; returns the venv's ``smoothcurve`` script."""
    wheels = folder / "wheels"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "-w", str(wheels), str(source)],
        check=True,
    )
    venv = folder / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    py = venv / "bin" / "python"
    purelib = subprocess.run(
        [py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    (Path(purelib) / "deps.pth").write_text("\n".join(site.getsitepackages()) + "\n")
    (wheel,) = wheels.glob("smoothcurve-*.whl")
    subprocess.run([py, "-m", "pip", "install", "-q", "--no-deps", str(wheel)], check=True)
    return venv / "bin" / "smoothcurve"


def problem_args(case: str, folder: Path) -> list[str]:
    """The ``plan`` arguments of a case (a built-in example, or a TOML written to ``folder``)."""
    if case == "rod":
        return ["--example"]
    if case == "arm3":
        return ["--example", "three_modules"]
    n = int(case[1:])
    text = (EXAMPLES / "behind_obstacle.toml").read_text()
    text, count = re.subn(r"(?m)^n_modes = \d+", f"n_modes = {n}", text)
    assert count == 1, "the example sets n_modes once"
    path = folder / f"behind_obstacle_n{n}.toml"
    path.write_text(text)
    return [str(path)]


def runs_of(cli: Path, args: list[str], cache: Path, home: Path, extra_env=None) -> dict:
    """(wall [s], exit code, status, compile [s], solve [s]) of a first run, a repeat, and
    warmup then a first run; compile and solve are the plan's own timing line."""
    env = dict(os.environ, HOME=str(home), **(extra_env or {}))
    env.pop("PYTHONDONTWRITEBYTECODE", None)  # bytecode as a user's Python writes it
    out = {}
    for label, folder, cmds in (
        ("first", cache / "a", [("plan", args)]),
        ("repeat", cache / "a", [("plan", args)]),
        ("warmup", cache / "b", [("warmup", args)]),
        ("first after warmup", cache / "b", [("plan", args)]),
    ):
        env["SMOOTHCURVE_CACHE_DIR"] = str(folder)
        for command, more in cmds:
            wall, code, text = run([str(cli), command, *more], env)
            status = re.search(r"^status: (\S+)", text, re.M)
            timing = re.search(r"timing: compile ([0-9.]+) s, solve ([0-9.]+) s", text)
            split = tuple(map(float, timing.groups())) if timing else (float("nan"),) * 2
            out[label] = (wall, code, status.group(1) if status else "", *split)
    return out


IPOPT_SCRIPT = """
import sys, time
t0 = time.perf_counter()
sys.path.insert(0, sys.argv[3])
import jax
jax.config.update("jax_enable_x64", True)
import smoothcurve as sc
from planning import CasadiModel, judge
from smoothcurve.planning.starts import _initial_guesses
from smoothcurve.planning.plan import PlanStatus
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


def median(values) -> str:
    values = sorted(v for v in values if v == v) or [float("nan")]
    mid = values[len(values) // 2]
    if mid != mid:  # NaN: no timing line (warmup prints none)
        return ""
    digits = 2 if mid < 1 else 1
    spread = f" ({values[0]:.{digits}f}-{values[-1]:.{digits}f})" if len(values) > 1 else ""
    return f"{mid:.{digits}f}" + spread


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--cases", default="rod,arm3")
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--no-ipopt", action="store_true")
    ap.add_argument("--against", metavar="REV", help="also time revision REV's wheel")
    ap.add_argument(
        "--against-env",
        default="",
        metavar="VAR=VALUE",
        help="an environment variable for REV's runs only (e.g. SMOOTHCURVE_NO_SHIPPED=1)",
    )
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        home = tmp / "home"
        home.mkdir()
        builds = {"this checkout": install_wheel(ROOT, tmp / "this")}
        if args.against:
            tree = tmp / "against-tree"
            git = ["git", "worktree", "add", "-f", "-q", str(tree), args.against]
            subprocess.run(git, cwd=ROOT, check=True)
            try:
                builds[args.against] = install_wheel(tree, tmp / "against")
            finally:
                subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT)
        for case in args.cases.split(","):
            plan_args = problem_args(case, tmp)
            results = {name: [] for name in builds}
            for r in range(args.runs):  # the builds in turn: drift hits both alike
                for name, cli in builds.items():
                    cache = tmp / f"cache-{name.replace(' ', '_')}-{case}-{r}"
                    use_env = args.against_env and name != "this checkout"
                    extra = dict([args.against_env.split("=", 1)]) if use_env else {}
                    results[name].append(runs_of(cli, plan_args, cache, home, extra))
                    print(case, name, results[name][-1], flush=True)
            for name, runs in results.items():
                for label in runs[0]:
                    code, status = runs[0][label][1:3]
                    walls, compiles, solves = ([one[label][k] for one in runs] for k in (0, 3, 4))
                    rows.append(
                        (NAMES.get(case, case), name, label, median(walls), median(compiles),
                         median(solves), code, status)
                    )  # fmt: skip
            if not args.no_ipopt:
                path = plan_args[-1] if case[0] == "n" else None
                if path is None:
                    example = "on_the_rod" if case == "rod" else "three_modules"
                    path = str(EXAMPLES / f"{example}.toml")
                cmd = [sys.executable, "-c", IPOPT_SCRIPT, path, str(IPOPT_STARTS)]
                wall, code, text = run([*cmd, str(ROOT / "benchmarks")], dict(os.environ))
                line = re.search(r"IPOPT: .*", text)
                note = line.group(0) if line else text.strip().splitlines()[-1]
                rows.append(
                    (NAMES.get(case, case), "IPOPT one-off", note, f"{wall:.1f}", "", "", code, "")
                )
                print(rows[-1], flush=True)
    command = " ".join(["python benchmarks/latency.py", *sys.argv[1:]])
    lines = [
        "# One-off CLI runs from a wheel install",
        "",
        f"Machine: {machine()}. Command: `{command}`. Wall time of a fresh process each, "
        "imports included. first: an empty cache folder; repeat: the same folder again; warmup: "
        "`smoothcurve warmup` with the same arguments into a new folder, then a first run "
        f"there. Median of {args.runs} (range). compile and solve: the plan's own timing line. "
        + (f"{args.against}'s runs with `{args.against_env}`." if args.against_env else ""),
        "",
        "| problem | build | run | wall [s] | compile [s] | solve [s] | exit code | status |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    lines += ["| " + " | ".join(map(str, row)) + " |" for row in rows]
    write_result("latency_against.md" if args.against else "latency.md", lines)


if __name__ == "__main__":
    main()
