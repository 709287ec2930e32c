"""Where the test suite's time goes (issue 15's CI goal): each test's wall time, and the JAX
compile events inside the pytest processes (XLA compile, tracing, lowering to MLIR, time the
persistent cache saved), by test file and by compiled function.

    python benchmarks/suite_profile.py [PYTEST ARGS ...]

Runs ``python -m pytest -p no:benchmark`` (the project's settings: two xdist workers) with a
small plugin that records ``jax.monitoring``'s duration events per test into one JSON-lines file
per worker, then writes ``benchmarks/results/suite_profile.md``. Only the pytest processes are
seen: the time of the subprocesses that tests start (the CLI, the notebooks' kernels) counts in
their tests' wall time but is not split. A test's wall time includes the module fixtures it
set up.

The compiles that both workers made are found by their persistent-cache keys. Those are
comparable between the workers' folders only because ``tests/conftest.py`` turns off XLA's GPU
caches (``JAX_PERSISTENT_CACHE_ENABLE_XLA_CACHES=none``): with them on, JAX puts the cache
folder's path into every key, on the CPU too, and no two folders ever share one.
"""

from __future__ import annotations

import collections
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))
from _machine import machine, write_result  # noqa: E402

PLUGIN = """
import json, os, threading, time
import jax.monitoring
import pytest
from jax._src import compiler

_current = ["collect"]
_log = open(os.path.join(os.environ["SUITE_PROFILE_DIR"],
                         os.environ.get("PYTEST_XDIST_WORKER", "main") + ".jsonl"), "a")
_key = threading.local()  # the persistent-cache key of the compile this thread is in
_miss = compiler.log_persistent_cache_miss


def _log_miss(module_name, cache_key):
    _key.value = cache_key
    return _miss(module_name, cache_key)


compiler.log_persistent_cache_miss = _log_miss


def _listen(event, duration, **kwargs):
    key = getattr(_key, "value", None) if event.endswith("backend_compile_duration") else None
    record = [_current[0], event, duration, str(kwargs.get("fun_name", "")), key]
    _log.write(json.dumps(record) + "\\n")
    if key is not None:
        _key.value = None


jax.monitoring.register_event_duration_secs_listener(_listen)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _current[0] = item.nodeid
    t = time.perf_counter()
    yield
    _log.write(json.dumps([item.nodeid, "TEST", time.perf_counter() - t, "", None]) + "\\n")
    _log.flush()
"""

EVENTS = {
    "xla": "/jax/core/compile/backend_compile_duration",
    "trace": "/jax/core/compile/jaxpr_trace_duration",
    "mlir": "/jax/core/compile/jaxpr_to_mlir_module_duration",
    "saved": "/jax/compilation_cache/compile_time_saved_sec",
}


def _records(folder: Path):
    """(worker, test, event, seconds, function, persistent-cache key or None) per event."""
    for path in sorted(folder.glob("*.jsonl")):
        for line in path.read_text().splitlines():
            yield (path.stem, *json.loads(line))


def _shared(records) -> tuple[int, float]:
    """XLA compiles of a program (by its persistent-cache key) that another worker compiled
    too, and their seconds beyond each key's cheapest compile: what one cache folder shared by
    the workers could save at most."""
    compiles = collections.defaultdict(list)
    for worker, _, _, seconds, _, key in records:
        if key is not None:
            compiles[key].append((worker, seconds))
    count, seconds = 0, 0.0
    for done in compiles.values():
        if len({worker for worker, _ in done}) > 1:
            times = sorted(s for _, s in done)
            count, seconds = count + len(times) - 1, seconds + sum(times[1:])
    return count, seconds


def _table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    return lines + ["| " + " | ".join(map(str, row)) + " |" for row in rows]


def main(argv):
    with tempfile.TemporaryDirectory(prefix="suite-profile-") as tmp:
        tmp = Path(tmp)
        (tmp / "suite_profile_plugin.py").write_text(PLUGIN)
        env = dict(os.environ, SUITE_PROFILE_DIR=str(tmp))
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(tmp), env.get("PYTHONPATH")]))
        # (pytest-benchmark, where installed, refuses to run beside xdist)
        command = [sys.executable, "-m", "pytest", "-p", "suite_profile_plugin", "-p"]
        command += ["no:benchmark", "-q", *argv]
        t0 = time.perf_counter()
        done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        summary = (done.stdout.strip().splitlines() or ["(no output)"])[-1]
        records = list(_records(tmp))
    if not any(event == "TEST" for _, _, event, _, _, _ in records):
        sys.exit(f"pytest ran no test:\n{done.stdout[-3000:]}{done.stderr[-3000:]}")

    totals = collections.Counter()
    by_file = collections.defaultdict(collections.Counter)
    by_fun, fun_count = collections.Counter(), collections.Counter()
    kinds = {event: kind for kind, event in EVENTS.items()}
    for _, test, event, seconds, fun, _ in records:
        kind = "test" if event == "TEST" else kinds.get(event)
        if kind is None:
            continue
        totals[kind] += seconds
        by_file[test.split("::")[0]][kind] += seconds
        if kind == "xla":
            by_fun[fun] += seconds
            fun_count[fun] += 1

    def row(name, c):
        rest = c["test"] - c["xla"] - c["trace"] - c["mlir"]
        return [name] + [f"{c[k]:.0f}" for k in ("test", "xla", "trace", "mlir")] + [f"{rest:.0f}"]

    shared = _shared(records)
    shown = " ".join(["python benchmarks/suite_profile.py", *argv])
    lines = [
        "# Where the test suite's time goes",
        "",
        f"Machine: {machine()}. Command: `{shown}` (pytest with the project's settings).",
        "",
        f"pytest: {summary}; wall {wall:.0f} s. Seconds below are summed over both workers; "
        "'other' is a test's wall time outside the compile events of its own process: running, "
        "and the subprocesses it starts (the CLI, the notebooks' kernels). Compiles on the "
        "package's background threads count for the test that is running when they end, and may "
        "overlap one another, so 'other' can be negative.",
        "",
        *_table(
            ["", "tests' wall [s]", "XLA compile [s]", "tracing [s]", "to MLIR [s]", "other [s]"],
            [row("all", totals)]
            + [
                row(f"`{name}`", c)
                for name, c in sorted(by_file.items(), key=lambda item: -item[1]["test"])
            ],
        ),
        "",
        f"The persistent compilation cache saved {totals['saved']:.0f} s (JAX's estimate). "
        f"Each worker has a cache folder of its own; {shared[0]} XLA compiles ({shared[1]:.0f} s) "
        "were of a program that the other worker compiled too (the same persistent-cache key): "
        "what one folder shared by the workers could save at most.",
        "",
        "XLA compile by compiled function (the 15 largest; `jit(call)` is the package's cached "
        "programs: planners, refinement, verification):",
        "",
        *_table(
            ["function", "compiles", "XLA compile [s]"],
            [[f"`{f}`", fun_count[f], f"{s:.0f}"] for f, s in by_fun.most_common(15)],
        ),
        "",
    ]
    write_result("suite_profile.md", lines)
    return done.returncode


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
