"""Problem files: the TOML schema of ``smoothcurve plan`` (and ``statics``).

Unknown keys, missing required keys and invalid values raise :class:`ConfigError`, whose message
is one line and names the key (e.g. ``segment.EI``), and, from :func:`load_problem`, the file.
Numbers must be finite and at most ``MAX_MAGNITUDE`` (1e150) in size, so that their squares (in
the distances the checks compute) stay finite in float64; integers must fit in 64 bits, the range
TOML defines.
"""

from __future__ import annotations

import math
import re
import reprlib
import tomllib
from pathlib import Path

import numpy as np

from .._core.names import MODELS, one_line
from ..contact.shapes import Obstacles
from ..model.arm import Arm
from ..model.segment import Segment
from ..planning.problem import PlanningProblem
from .files import EXAMPLES, FileError, example_path, read_text, show_path  # noqa: F401


class ConfigError(ValueError):
    """A problem file that does not follow the schema."""


# section -> {key: (required, kind)}; kind is "pos" (finite > 0), "int+" (integer >= 1),
# "nonneg" (finite >= 0), "float", "bool", "vec2", "vec3", "points" (>= 3 vec2)
_SCHEMA = {
    "segment": {
        "EI": (True, "pos"),
        "k_axial": (True, "pos"),
        "L0": (True, "pos"),
        "d": (True, "pos"),
        "n_modes": (False, "int+"),
        "n_nodes": (False, "int+"),
        "follower_force": (False, "bool"),
    },
    "actuators": {
        "force_max": (False, "pos"),
        "pressure_max": (False, "pos"),
        "units": (False, "units"),
    },
    "contact": {
        "force_max": (False, "pos"),
        "points": (False, "int+"),
        "n_contacts": (False, "int+"),  # another name for points
        "friction": (False, "nonneg"),  # the obstacles' default Coulomb coefficient
    },
    "target": {"pose": (True, "vec3")},
    "solver": {
        "starts": (False, "int+"),
        "seed": (False, "int"),
        "n_check": (False, "int+"),
        "model": (False, "model"),
    },
    "arm": {"modules": (True, "int+")},
    "trajectory": {
        "steps": (False, "int+"),
        "max_force_step": (False, "pos"),
        "max_pressure_step": (False, "pos"),
        "start": (False, "start"),
        "dwell": (False, "pos"),
    },
}
MAX_MODULES = 64  # an arm of more modules is refused (its programs grow with M)
_OBSTACLES = {  # [[obstacles]] type -> its keys (model.md §9)
    "circle": {"center": (True, "vec2"), "radius": (True, "pos")},
    "halfplane": {"point": (True, "vec2"), "normal": (True, "vec2")},
    "box": {
        "center": (True, "vec2"),
        "size": (True, "vec2"),
        "angle": (False, "float"),
        "rounding": (False, "nonneg"),
    },
    "polygon": {"vertices": (True, "points"), "rounding": (False, "nonneg")},
    "capsule": {"a": (True, "vec2"), "b": (True, "vec2"), "radius": (True, "pos")},
}
for _keys in _OBSTACLES.values():
    _keys["friction"] = (False, "nonneg")  # Coulomb coefficient (default: [contact] friction)
_PRESSURE_UNITS = {"psi": 6894.757293168, "kPa": 1e3, "Pa": 1.0}  # Pa per unit
DEFAULTS = {
    "force_max": 60.0,
    "contact_force_max": 20.0,
    "points": 1,
    "starts": 64,
    "seed": 0,
    "n_check": 20,
    "steps": 20,
    "dwell": 5.0,  # actuator time constants per trajectory step
}


MAX_MAGNITUDE = 1e150  # largest |number| accepted: its square stays finite in float64
_INT_MIN, _INT_MAX = -(2**63), 2**63 - 1  # TOML integers are 64-bit
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


class _Repr(reprlib.Repr):
    """A short one-line repr: long strings, lists, tables and integers are cut."""

    def __init__(self):
        super().__init__()
        self.maxlevel, self.maxlist, self.maxdict = 3, 8, 6
        self.maxstring, self.maxother, self.maxlong = 60, 60, 40

    def repr_int(self, x, level):
        if abs(x) >= 10**self.maxlong:  # repr of a huge int is slow, or refused (> 4300 digits)
            return f"<an integer of about {round(x.bit_length() * math.log10(2))} digits>"
        return repr(x)


_REPR = _Repr()


def _show(value) -> str:
    """A value for a message: one line, short, never raising."""
    try:
        return one_line(_REPR.repr(value))
    except Exception:
        return f"<a {type(value).__name__}>"


def _key(key) -> str:
    """A key for a message: bare keys as they are, others quoted (so a message stays one line)."""
    return key if isinstance(key, str) and _BARE_KEY.fullmatch(key) else _show(key)


def _value(where: str, value, kind: str):
    def bad(what):
        raise ConfigError(f"{where}: {what}, got {_show(value)}")

    if kind == "units":
        if not isinstance(value, str) or value not in _PRESSURE_UNITS:
            bad(f"must be one of {', '.join(_PRESSURE_UNITS)}")
        return value
    if kind == "model":
        if value not in MODELS:
            bad(f"must be one of {', '.join(map(repr, MODELS))}")
        return value
    if kind == "start":
        if value != "rest":
            bad('must be "rest" (the unpressurised arm)')
        return value
    if kind == "bool":
        if not isinstance(value, bool):
            bad("must be true or false")
        return value
    if kind in ("int", "int+"):
        if not isinstance(value, int) or isinstance(value, bool):
            bad("must be an integer")
        if kind == "int+" and value < 1:
            bad("must be >= 1")
        if not _INT_MIN <= value <= _INT_MAX:
            bad(f"must fit in a 64-bit integer ({_INT_MIN} .. {_INT_MAX})")
        return value
    if kind == "points":
        if not isinstance(value, list) or len(value) < 3:
            bad("must be a list of at least 3 [x, y] points")
        return [_value(f"{where}[{i}]", v, "vec2") for i, v in enumerate(value)]
    if kind in ("vec2", "vec3"):
        n = int(kind[-1])
        if not isinstance(value, list) or len(value) != n:
            bad(f"must be a list of {n} numbers")
        return [_value(f"{where}[{i}]", v, "float") for i, v in enumerate(value)]
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        bad("must be a number")
    if isinstance(value, float) and not math.isfinite(value):
        bad("must be finite")
    if kind == "pos" and value <= 0:
        bad("must be > 0")
    if kind == "nonneg" and value < 0:
        bad("must be >= 0")
    if abs(value) > MAX_MAGNITUDE:  # exact for any int, so no OverflowError below
        bad(f"must be at most {MAX_MAGNITUDE:g} in magnitude")
    return float(value)


def _section(data: dict, name: str, schema: dict, where: str) -> dict:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must be a table, got {_show(data)}")
    for key in data:
        if key not in schema:
            raise ConfigError(f"{where}.{_key(key)}: unknown key (allowed: {', '.join(schema)})")
    out = {}
    for key, (required, kind) in schema.items():
        if key in data:
            out[key] = _value(f"{where}.{key}", data[key], kind)
        elif required:
            raise ConfigError(f"{where}.{key}: missing required key")
    return out


def _n_contacts(con: dict) -> int:
    """[contact] points, or its other name n_contacts (both: they must agree)."""
    if "points" in con and "n_contacts" in con and con["points"] != con["n_contacts"]:
        raise ConfigError(
            f"contact: points = {con['points']} and n_contacts = {con['n_contacts']} name the "
            "same number; give one"
        )
    return con.get("points", con.get("n_contacts", DEFAULTS["points"]))


def _obstacle(data, where: str) -> dict:
    """One [[obstacles]] table: its ``type`` (default "circle") and that type's keys."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must be a table, got {_show(data)}")
    data = dict(data)
    kind = data.pop("type", "circle")
    if kind not in _OBSTACLES:
        raise ConfigError(
            f"{where}.type: must be one of {', '.join(_OBSTACLES)}, got {_show(kind)}"
        )
    return {"type": kind, **_section(data, "obstacles", _OBSTACLES[kind], where)}


def _obstacles(shapes: list, friction: float) -> Obstacles:
    """The obstacles of the file, ``friction`` the default Coulomb coefficient; a shape's own
    check (a clockwise polygon, a zero normal, ...) names the obstacle and the key."""
    try:
        return Obstacles.from_list(shapes, friction=friction)
    except ValueError as err:
        raise ConfigError(f"obstacles: {one_line(err)}") from None


def pressure_to_pa(value, units: str):
    """A pressure in ``units`` (psi, kPa or Pa) in Pa."""
    return value * _PRESSURE_UNITS[units]


def parse_problem(
    data: dict, *, require_target: bool = True, area: float | None = None
) -> tuple[PlanningProblem, dict]:
    """(PlanningProblem, settings) from a parsed TOML document.

    ``area`` is the calibrated piston area [m^2] (from ``smoothcurve calibrate``); it lets
    ``[actuators] pressure_max`` (in ``units``, default psi) stand for the force bound
    ``force_max = area * pressure_max``.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"the problem must be a table of sections, got {_show(data)}")
    allowed = set(_SCHEMA) | {"obstacles", "modules"}
    for key in data:
        if key not in allowed:
            raise ConfigError(
                f"{_key(key)}: unknown section (allowed: {', '.join(sorted(allowed))})"
            )
    segment = _body(data)
    act = _section(data.get("actuators", {}), "actuators", _SCHEMA["actuators"], "actuators")
    con = _section(data.get("contact", {}), "contact", _SCHEMA["contact"], "contact")
    sol = _section(data.get("solver", {}), "solver", _SCHEMA["solver"], "solver")
    units = act.get("units", "psi")
    if "pressure_max" in act:
        areas = _pressure_areas(act, "actuators", "pressure_max", "force_max", area)
        n_mod = segment.M if isinstance(segment, Arm) else 1
        if len(areas) not in (1, n_mod):
            raise ConfigError(
                f"actuators.pressure_max: {len(areas)} calibrations for {n_mod} modules; give one "
                "for all modules or one per module"
            )
        forces = []
        for a in areas:
            try:
                a = float(a)
            except (TypeError, ValueError):
                raise ConfigError(
                    "actuators.pressure_max: the piston area must be a number [m^2], got "
                    f"{_show(a)}"
                ) from None
            force = a * pressure_to_pa(act["pressure_max"], units)
            if not math.isfinite(force) or force <= 0:
                raise ConfigError(
                    f"actuators.pressure_max: {act['pressure_max']!r} {units} on the calibrated "
                    f"piston area {a!r} m^2 gives force_max = {force!r} N, which must be finite "
                    "and > 0"
                )
            forces.append(force)
        act["force_max"] = forces[0] if len(forces) == 1 else forces
    if "target" in data:
        target = _section(data["target"], "target", _SCHEMA["target"], "target")["pose"]
    elif require_target:
        raise ConfigError("target: missing required section")
    else:
        target = [float(np.sum(segment.L0)), 0.0, 0.0]  # the straight arm
    obstacles_raw = data.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise ConfigError(
            f"obstacles: must be an array of tables ([[obstacles]]), got {_show(obstacles_raw)}"
        )
    shapes = [_obstacle(o, f"obstacles[{i}]") for i, o in enumerate(obstacles_raw)]
    try:
        problem = PlanningProblem(
            segment=segment,
            target=target,
            obstacles=_obstacles(shapes, con.get("friction", 0.0)),
            force_max=act.get("force_max", DEFAULTS["force_max"]),
            contact_force_max=con.get("force_max", DEFAULTS["contact_force_max"]),
            n_contacts=_n_contacts(con),
            n_check=sol.get("n_check", DEFAULTS["n_check"]),
        )
    except ValueError as err:  # the obstacles and the target, checked against the arm
        raise ConfigError(one_line(err)) from None
    settings = {
        "starts": sol.get("starts", DEFAULTS["starts"]),
        "seed": sol.get("seed", DEFAULTS["seed"]),
        "model": sol.get("model"),  # None: the default (smoothcurve._core.names.model_for)
        "units": units,
    }
    if "trajectory" in data:
        settings["trajectory"] = trajectory_settings(data["trajectory"], units, area)
    return problem, settings


def _pressure_areas(table: dict, where: str, pressure_key: str, force_key: str, area) -> list:
    """The piston areas [m^2] (a list) that turn ``where.pressure_key`` into a force: refuses
    a table that also gives ``force_key``, and a pressure without a calibration."""
    if force_key in table:
        raise ConfigError(f"{where}: give {force_key} or {pressure_key}, not both")
    if area is None:
        raise ConfigError(
            f"{where}.{pressure_key}: converting a pressure to a force needs a module "
            "calibration (--calibration FILE, written by smoothcurve calibrate)"
        )
    return list(area) if isinstance(area, (list, tuple)) else [area]


def trajectory_settings(table=None, units: str = "psi", area=None) -> dict:
    """``[trajectory]``, or its defaults without one: steps, the rate max_force_step [N per
    actuator per step] (or, with a calibration, max_pressure_step in the [actuators] units:
    the smallest piston area's force), start ("rest") and dwell (the time per step in actuator
    time constants)."""
    table = {} if table is None else table
    traj = _section(table, "trajectory", _SCHEMA["trajectory"], "trajectory")
    if "max_pressure_step" in traj:
        areas = _pressure_areas(traj, "trajectory", "max_pressure_step", "max_force_step", area)
        pa = pressure_to_pa(traj.pop("max_pressure_step"), units)
        traj["max_force_step"] = min(float(a) * pa for a in areas)
    return {
        "steps": traj.get("steps", DEFAULTS["steps"]),
        "max_force_step": traj.get("max_force_step"),
        "start": traj.get("start", "rest"),
        "dwell": traj.get("dwell", DEFAULTS["dwell"]),
    }


def _segment(table, where: str) -> Segment:
    seg = _section(table, "segment", _SCHEMA["segment"], where)
    try:
        return Segment(**seg)
    except ValueError as err:
        raise ConfigError(one_line(f"{where}: {err}")) from None


def _body(data: dict):
    """The Segment or Arm of a problem: ``[segment]`` alone (one module), ``[segment]`` with
    ``[arm] modules = M`` (M identical modules), or ``[[modules]]`` tables, base to tip."""
    if "modules" in data:
        if "segment" in data or "arm" in data:
            other = "segment" if "segment" in data else "arm"
            raise ConfigError(
                f"{other}: give the modules either as [[modules]] tables or as [segment] "
                "(with [arm] modules = M), not both"
            )
        tables = data["modules"]
        if not isinstance(tables, list) or not tables:
            raise ConfigError(
                f"modules: must be an array of tables ([[modules]]), got {_show(tables)}"
            )
        if len(tables) > MAX_MODULES:
            raise ConfigError(f"modules: at most {MAX_MODULES} modules, got {len(tables)}")
        segs = [_segment(t, f"modules[{i}]") for i, t in enumerate(tables)]
        for i, seg in enumerate(segs):
            for field in ("n_modes", "n_nodes", "follower_force"):
                if getattr(seg, field) != getattr(segs[0], field):
                    raise ConfigError(
                        f"modules[{i}].{field}: {getattr(seg, field)!r} differs from modules[0]'s "
                        f"{getattr(segs[0], field)!r}; every module must have the same"
                    )
        return _arm(segs, "modules[0].follower_force")
    if "segment" not in data:
        raise ConfigError("segment: missing required section")
    seg = _segment(data["segment"], "segment")
    if "arm" not in data:
        return seg
    M = _section(data["arm"], "arm", _SCHEMA["arm"], "arm")["modules"]
    if M > MAX_MODULES:
        raise ConfigError(f"arm.modules: at most {MAX_MODULES} modules, got {M}")
    return seg if M == 1 else _arm([seg] * M, "segment.follower_force")


def _arm(segs, where: str):
    if len(segs) == 1:
        return segs[0]
    try:
        return Arm.from_segments(segs)
    except ValueError as err:
        raise ConfigError(one_line(f"{where}: {err}")) from None


def load_problem(
    path, *, require_target: bool = True, area: float | None = None
) -> tuple[PlanningProblem, dict]:
    """Read a problem file; errors name the file and the key (see :func:`parse_problem`)."""
    path = Path(path)
    shown = show_path(path)
    try:
        text = read_text(path, "problem file")
    except FileError as err:
        raise ConfigError(str(err)) from None
    try:
        data = tomllib.loads(text)
    except RecursionError:
        raise ConfigError(f"{shown}: not valid TOML: arrays or tables nested too deeply") from None
    except ValueError as err:  # TOMLDecodeError, or an integer of over 4300 digits
        raise ConfigError(f"{shown}: not valid TOML: {one_line(err)}") from None
    try:
        return parse_problem(data, require_target=require_target, area=area)
    except ConfigError as err:
        raise ConfigError(f"{shown}: {err}") from None
