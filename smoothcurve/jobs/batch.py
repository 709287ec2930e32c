"""The batch job: plan every problem of a JSON-lines file into a JSON-lines file of results,
resumably (``smoothcurve batch``).

Input: one problem a line, a JSON object with an ``id`` (a string or an integer) and the
sections of a problem file (``segment`` or ``modules``, ``target``, ``obstacles``, ``contact``,
``actuators``, ``solver.n_check``). Output: one line a problem, ``{"id": ..., "line": ...}``
and the plan's JSON (:meth:`PlanResult.to_dict`); a bad line gives ``"status": "invalid"``
and the error instead, with its ``id`` when one can be read.

- **One compile a shape:** the valid problems are grouped by their static shape
  (:attr:`PlanningProblem.key`); each group runs in calls of ``chunk`` problems
  (:func:`smoothcurve.plan_batch`, spread over the local devices), the last one padded.
- **Starts by id:** problem ``id`` gets the key ``fold_in(key(seed), crc32(id))``, so its
  result does not depend on which other problems share its call, or on a resume.
- **Resumable:** each output line is written by one ``write`` on a file opened for appending,
  and flushed; a run stopped at any point loses at most the call in flight. A rerun skips the
  ids (and id-less bad lines) already in the output, after cutting off a torn last line that
  a killed process may have left.
- **Across hosts:** with ``share = (index, count)``, this process takes the lines i (0-based)
  with i % count == index (:mod:`smoothcurve.jobs.distributed`).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import sys
import time
import zlib
from pathlib import Path

from .._core.names import one_line
from ..io.files import FileError, read_text, show_path

_ID = re.compile(r'"id"\s*:\s*("(?:[^"\\]|\\.)*"|-?\d+)')
PER_LINE_SETTINGS = ("starts", "seed")  # set for the whole batch by --starts and --seed


@dataclasses.dataclass(frozen=True)
class Line:
    """One input line: its 1-based number, its id (None when none can be read), and either the
    parsed problem with its model (``[solver] model``, None: the default) or the error that
    makes it invalid."""

    number: int
    id: object
    problem: object = None
    error: str | None = None
    model: str | None = None

    @property
    def done_key(self):
        """How an output line names this input line: by id, or by line number without one."""
        return ("id", _id_text(self.id)) if self.id is not None else ("line", self.number)


def _id_text(value) -> str:
    return json.dumps(value)


def _read_id(text: str):
    """The id of a line that is not valid JSON, when a plain ``"id": value`` can be found."""
    match = _ID.search(text)
    if match is None:
        return None
    try:
        return json.loads(match.group(1))
    except ValueError:
        return None


def parse_line(number: int, text: str) -> Line:
    """Parse one input line into a :class:`Line` (never raises on bad content)."""
    from ..io.config import parse_problem

    try:
        data = json.loads(text)
    except (ValueError, RecursionError) as err:
        return Line(number, _read_id(text), error=f"not valid JSON: {one_line(err)}")
    if not isinstance(data, dict):
        return Line(number, None, error=f"a line must be a JSON object, got {type(data).__name__}")
    if "id" not in data:
        return Line(number, None, error="missing 'id'")
    pid = data.pop("id")
    if isinstance(pid, bool) or not isinstance(pid, (str, int)):
        return Line(number, None, error=f"'id' must be a string or an integer, got {pid!r}")
    solver = data.get("solver")
    if isinstance(solver, dict):
        for key in PER_LINE_SETTINGS:
            if key in solver:
                return Line(
                    number,
                    pid,
                    error=f"solver.{key}: set for the whole batch (--{key}), not per line",
                )
    try:
        problem, settings = parse_problem(data)
    except (ValueError, TypeError) as err:  # ConfigError is a ValueError
        return Line(number, pid, error=one_line(err))
    except Exception as err:  # noqa: BLE001 (one odd line must not stop the batch)
        return Line(number, pid, error=f"unexpected {type(err).__name__}: {one_line(err)}")
    return Line(number, pid, problem=problem, model=settings["model"])


def read_done(out: Path) -> set:
    """The ``done_key`` of every whole line already in ``out``; a torn last line (a process
    killed while writing it) is cut off the file first."""
    if not out.exists():
        return set()
    raw = out.read_bytes()
    keep = raw.rfind(b"\n") + 1  # everything after the last newline is a torn line
    done = set()
    good = 0
    for line in raw[:keep].split(b"\n")[:-1]:
        try:
            record = json.loads(line)
        except ValueError:
            break  # a damaged line: keep what precedes it, replan from here
        if not isinstance(record, dict):
            break
        good += len(line) + 1
        if "id" in record:
            done.add(("id", _id_text(record["id"])))
        elif "line" in record:
            done.add(("line", record["line"]))
    if good < len(raw):
        with open(out, "r+b") as f:
            f.truncate(good)
    return done


class _Writer:
    """Appends whole lines to the output: one ``os.write`` a line, fsync'd after each call."""

    def __init__(self, path: Path):
        self.fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)

    def write(self, record: dict) -> None:
        data = (json.dumps(_finite(record), allow_nan=False) + "\n").encode()
        os.write(self.fd, data)

    def sync(self) -> None:
        os.fsync(self.fd)

    def close(self) -> None:
        os.fsync(self.fd)
        os.close(self.fd)


def _finite(value):
    """``value`` with every NaN or infinity (an error of a start that never got near) as null,
    so that every line is strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


def invalid_record(line: Line) -> dict:
    record = {} if line.id is None else {"id": line.id}
    return {**record, "line": line.number, "status": "invalid", "message": line.error}


def _key_of(seed: int, pid):
    import jax

    return jax.random.fold_in(jax.random.key(seed), zlib.crc32(_id_text(pid).encode()) >> 1)


class _Progress:
    """A progress line on stderr: redrawn in place on a terminal, one line a call otherwise."""

    def __init__(self, total: int, stream=None):
        self.total, self.done, self.t0 = total, 0, time.perf_counter()
        self.stream = stream or sys.stderr
        self.tty = getattr(self.stream, "isatty", lambda: False)()

    def advance(self, n: int) -> None:
        self.done += n
        elapsed = time.perf_counter() - self.t0
        rate = self.done / elapsed if elapsed > 0 else 0.0
        width = 30
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        text = f"[{bar}] {self.done}/{self.total} problems, {rate:.2f} problems/s"
        end = "\r" if self.tty and self.done < self.total else "\n"
        print(("\r" if self.tty else "") + text, end=end, file=self.stream, flush=True)


@dataclasses.dataclass(frozen=True)
class BatchSummary:
    """What a batch run did: problems planned (and solved), bad lines, lines skipped because
    the output had them, compiled calls, the wall time [s] of the planning and, of it, the
    seconds spent compiling (or loading) the planner."""

    planned: int
    solved: int
    invalid: int
    skipped: int
    calls: int
    plan_s: float
    compile_s: float
    n_starts: int

    def line(self) -> str:
        run_s = self.plan_s - self.compile_s
        rate = self.planned / run_s if run_s > 0 else 0.0
        return (
            f"batch: planned {self.planned} problems ({self.solved} solved) in "
            f"{self.plan_s:.1f} s over {self.calls} calls, of which {self.compile_s:.1f} s "
            f"compiling: {rate:.2f} problems/s, {rate * self.n_starts:.1f} starts/s beside "
            f"the compile (verification included); {self.invalid} invalid lines reported, "
            f"{self.skipped} already done and skipped"
        )


def run_batch(
    problems_path,
    out_path,
    *,
    n_starts: int = 64,
    chunk: int = 256,
    seed: int = 0,
    share: tuple[int, int] = (0, 1),
    devices=None,
    progress: bool = True,
) -> BatchSummary:
    """Plan every problem of ``problems_path`` (JSON lines) into ``out_path`` (JSON lines),
    skipping what ``out_path`` already holds (see the module docstring).

    Args:
        n_starts: random starts a problem, >= 1.
        chunk: problems a compiled call, >= 1 (a stop loses at most one call).
        seed: the PRNG seed of every problem's starts (with its id).
        share: (index, count): plan only lines i with i % count == index.
        devices: the local devices each call is spread over (see :func:`smoothcurve.plan`).
    """
    for name, value, low in (("n_starts", n_starts, 1), ("chunk", chunk, 1)):
        if not isinstance(value, int) or isinstance(value, bool) or value < low:
            raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")
    index, count = share
    if not (isinstance(count, int) and count >= 1 and isinstance(index, int)) or not (
        0 <= index < count
    ):
        raise ValueError(f"share must be (index, count) with 0 <= index < count, got {share!r}")
    problems_path, out_path = Path(problems_path), Path(out_path)
    texts = read_text(problems_path, "problems file (JSON lines)").split("\n")
    if out_path.resolve() == problems_path.resolve():
        raise FileError(f"{show_path(out_path)}: the output must not be the problems file")
    done = read_done(out_path)
    writer = _Writer(out_path)
    try:
        return _plan_lines(texts, done, writer, n_starts, chunk, seed, share, devices, progress)
    finally:
        writer.close()


def _plan_call(problems, keys, n_starts, devices, model=None):
    """One compiled call of the batch (verified plans), in ``model`` (None: the default)."""
    from ..planning.plan import plan_batch

    return plan_batch(problems, keys, n_starts, devices=devices, model=model)


def _plan_lines(texts, done, writer, n_starts, chunk, seed, share, devices, progress):
    index, count = share
    seen, skipped, invalid, todo = set(), 0, 0, []
    for i, text in enumerate(texts):
        if i % count != index or not text.strip():
            continue
        line = parse_line(i + 1, text)
        if line.done_key in done:
            skipped += 1
            continue
        if line.error is None and line.done_key in seen:
            line = dataclasses.replace(line, problem=None, error=f"duplicate id {line.id!r}")
            line = dataclasses.replace(line, id=None)  # named by its line number instead
        seen.add(line.done_key)
        if line.error is not None:
            writer.write(invalid_record(line))
            invalid += 1
        else:
            todo.append(line)
    writer.sync()
    groups: dict = {}
    for line in todo:
        groups.setdefault((line.problem.key, line.model), []).append(line)
    bar = _Progress(len(todo)) if progress and todo else None
    planned = solved = calls = 0
    compile_s = 0.0
    t0 = time.perf_counter()
    for lines in groups.values():
        size = min(chunk, len(lines))
        for start in range(0, len(lines), size):
            part = lines[start : start + size]
            padded = part + [part[0]] * (size - len(part))  # one program a shape
            keys = [_key_of(seed, line.id) for line in padded]
            results = _plan_call([line.problem for line in padded], keys, n_starts, devices,
                                 part[0].model)  # fmt: skip
            compile_s += results[0].compile_s
            for line, result in zip(part, results, strict=False):
                writer.write({"id": line.id, "line": line.number, **result.to_dict()})
                solved += result.status.name == "SOLVED"
            writer.sync()
            planned += len(part)
            calls += 1
            if bar is not None:
                bar.advance(len(part))
    elapsed = time.perf_counter() - t0
    return BatchSummary(planned, solved, invalid, skipped, calls, elapsed, compile_s, n_starts)
