"""CSV files of a replanning run (``smoothcurve replan``): target poses, one a row, and the
obstacles' centres for each row.

- Targets: header ``x_m,y_m,heading_rad`` (the columns in any order; others are ignored),
  then one target pose a line [m, m, rad].
- Obstacles: header ``obstacle,x_m,y_m``, then one line per obstacle per target row, in order:
  with k obstacles in the problem, lines 1 .. k (after the header) place obstacles 0 .. k - 1
  for the first target row, the next k lines for the second, and so on. Target rows past the
  end of the file keep the last centres.

A line that cannot be read makes its target row bad: it is reported, with its file and line
number, and skipped; the other rows are still planned. A file whose header lacks a column is
refused whole. Blank lines are skipped. No physics and no JAX here.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math

from .files import FileError, show_path

TARGET_COLUMNS = ("x_m", "y_m", "heading_rad")
OBSTACLE_COLUMNS = ("obstacle", "x_m", "y_m")


@dataclasses.dataclass(frozen=True)
class Row:
    """One target row: its 1-based ``number`` among the rows, its ``line`` in the targets
    file, the ``target`` [m, m, rad] (None when bad), the obstacles' ``centers`` [m] for it
    (None: unchanged) and ``error`` ("" when good: where and why it cannot be planned)."""

    number: int
    line: int
    target: tuple | None
    centers: tuple | None = None
    error: str = ""


def _records(text: str, path, columns: tuple, what: str):
    """(line number, {column: text}) of each non-blank data line; a FileError when the header
    lacks a column."""
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    names = [h.strip() for h in header] if header else []
    missing = [c for c in columns if c not in names]
    if missing:
        raise FileError(
            f"{show_path(path)}: the {what} header must name the columns {','.join(columns)} "
            f"(missing {', '.join(missing)}; found {','.join(names) or 'no header'})"
        )
    where = {c: names.index(c) for c in columns}
    for cells in reader:
        if not any(cell.strip() for cell in cells):
            continue
        yield reader.line_num, {c: (cells[i] if i < len(cells) else "") for c, i in where.items()}


def _number(text: str, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{column} is not a number: {text.strip()!r}") from None
    if not math.isfinite(value):
        raise ValueError(f"{column} must be finite, got {text.strip()!r}")
    return value


def read_targets(text: str, path) -> list[Row]:
    """The rows of a targets CSV (module docstring); a bad line is a Row with its error."""
    rows = []
    for line, record in _records(text, path, TARGET_COLUMNS, "targets"):
        number = len(rows) + 1
        try:
            pose = tuple(_number(record[c], c) for c in TARGET_COLUMNS)
        except ValueError as err:
            rows.append(Row(number, line, None, error=f"{show_path(path)} line {line}: {err}"))
        else:
            rows.append(Row(number, line, pose))
    return rows


def with_obstacles(rows: list[Row], text: str, path, n_obstacles: int) -> list[Row]:
    """``rows`` with the obstacles' centres of an obstacles CSV (module docstring); a bad
    obstacle line makes its target row bad. Returns (rows, notes): notes on lines that belong
    to no row."""
    groups: dict[int, dict] = {}  # target row index -> {obstacle: (x, y)} or an error
    errors: dict[int, str] = {}
    count = 0
    for line, record in _records(text, path, OBSTACLE_COLUMNS, "obstacles"):
        row, slot = divmod(count, max(n_obstacles, 1))
        count += 1
        try:
            k = int(record["obstacle"])
        except ValueError:
            errors.setdefault(
                row, f"{show_path(path)} line {line}: obstacle is not an integer: "
                f"{record['obstacle'].strip()!r}"
            )  # fmt: skip
            continue
        if k != slot:
            errors.setdefault(
                row, f"{show_path(path)} line {line}: expected obstacle {slot} (one line per "
                f"obstacle per target row, in order: {n_obstacles} a row), got {k}"
            )  # fmt: skip
            continue
        try:
            xy = (_number(record["x_m"], "x_m"), _number(record["y_m"], "y_m"))
        except ValueError as err:
            errors.setdefault(row, f"{show_path(path)} line {line}: {err}")
            continue
        groups.setdefault(row, {})[k] = xy
    notes = []
    if n_obstacles and count % n_obstacles:
        notes.append(
            f"{show_path(path)}: {count} obstacle lines is not a multiple of {n_obstacles}; "
            "the last row's group is incomplete"
        )
    if count > n_obstacles * len(rows):
        notes.append(f"{show_path(path)}: lines past the {len(rows)} target rows are not used")
    out, last = [], None
    for i, row in enumerate(rows):
        group = groups.get(i)
        if i in errors:
            out.append(dataclasses.replace(row, error=row.error or errors[i]))
            continue
        if group is not None and len(group) != n_obstacles:
            error = f"{show_path(path)}: target row {row.number} has no line for every obstacle"
            out.append(dataclasses.replace(row, error=row.error or error))
            continue
        if group is not None:
            last = tuple(group[k] for k in range(n_obstacles))
        out.append(dataclasses.replace(row, centers=last))
    return out, notes
