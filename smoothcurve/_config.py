"""Problem files: the TOML schema of ``smoothcurve plan`` (and ``statics``).

Unknown keys, missing required keys and invalid values raise :class:`ConfigError`, whose message
names the key (e.g. ``segment.EI``).
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

from ._obstacles import Obstacles
from ._planning import PlanningProblem
from ._segment import Segment


class ConfigError(ValueError):
    """A problem file that does not follow the schema."""


# section -> {key: (required, kind)}; kind is "pos" (finite > 0), "int+" (integer >= 1),
# "float", "bool", "vec2", "vec3"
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
    "contact": {"force_max": (False, "pos"), "points": (False, "int+")},
    "target": {"pose": (True, "vec3")},
    "solver": {"starts": (False, "int+"), "seed": (False, "int"), "n_check": (False, "int+")},
}
_OBSTACLE = {"center": (True, "vec2"), "radius": (True, "pos")}
_PRESSURE_UNITS = {"psi": 6894.757293168, "kPa": 1e3, "Pa": 1.0}  # Pa per unit
DEFAULTS = {
    "force_max": 60.0,
    "contact_force_max": 20.0,
    "points": 1,
    "starts": 64,
    "seed": 0,
    "n_check": 20,
}


def _value(where: str, value, kind: str):
    def bad(what):
        raise ConfigError(f"{where}: {what}, got {value!r}")

    if kind == "units":
        if value not in _PRESSURE_UNITS:
            bad(f"must be one of {', '.join(_PRESSURE_UNITS)}")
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
        return value
    if kind in ("vec2", "vec3"):
        n = int(kind[-1])
        if not isinstance(value, list) or len(value) != n:
            bad(f"must be a list of {n} numbers")
        return [_value(f"{where}[{i}]", v, "float") for i, v in enumerate(value)]
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        bad("must be a number")
    value = float(value)
    if not math.isfinite(value):
        bad("must be finite")
    if kind == "pos" and value <= 0:
        bad("must be > 0")
    return value


def _section(data: dict, name: str, schema: dict, where: str) -> dict:
    if not isinstance(data, dict):
        raise ConfigError(f"{where} must be a table")
    for key in data:
        if key not in schema:
            raise ConfigError(f"{where}.{key}: unknown key (allowed: {', '.join(schema)})")
    out = {}
    for key, (required, kind) in schema.items():
        if key in data:
            out[key] = _value(f"{where}.{key}", data[key], kind)
        elif required:
            raise ConfigError(f"{where}.{key}: missing required key")
    return out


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
    allowed = set(_SCHEMA) | {"obstacles"}
    for key in data:
        if key not in allowed:
            raise ConfigError(f"{key}: unknown section (allowed: {', '.join(sorted(allowed))})")
    if "segment" not in data:
        raise ConfigError("segment: missing required section")
    seg = _section(data["segment"], "segment", _SCHEMA["segment"], "segment")
    act = _section(data.get("actuators", {}), "actuators", _SCHEMA["actuators"], "actuators")
    con = _section(data.get("contact", {}), "contact", _SCHEMA["contact"], "contact")
    sol = _section(data.get("solver", {}), "solver", _SCHEMA["solver"], "solver")
    units = act.get("units", "psi")
    if "pressure_max" in act:
        if "force_max" in act:
            raise ConfigError("actuators: give force_max or pressure_max, not both")
        if area is None:
            raise ConfigError(
                "actuators.pressure_max: converting a pressure to a force needs a module "
                "calibration (--calibration FILE, written by smoothcurve calibrate)"
            )
        act["force_max"] = area * pressure_to_pa(act["pressure_max"], units)
    if "target" in data:
        target = _section(data["target"], "target", _SCHEMA["target"], "target")["pose"]
    elif require_target:
        raise ConfigError("target: missing required section")
    else:
        target = [seg["L0"], 0.0, 0.0]
    obstacles_raw = data.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise ConfigError("obstacles must be an array of tables ([[obstacles]])")
    circles = [
        _section(o, "obstacles", _OBSTACLE, f"obstacles[{i}]") for i, o in enumerate(obstacles_raw)
    ]
    try:
        segment = Segment(**seg)
    except ValueError as err:
        raise ConfigError(f"segment: {err}") from None
    try:
        problem = PlanningProblem(
            segment=segment,
            target=target,
            obstacles=Obstacles.from_list(circles),
            force_max=act.get("force_max", DEFAULTS["force_max"]),
            contact_force_max=con.get("force_max", DEFAULTS["contact_force_max"]),
            n_contacts=con.get("points", DEFAULTS["points"]),
            n_check=sol.get("n_check", DEFAULTS["n_check"]),
        )
    except ValueError as err:
        raise ConfigError(str(err)) from None
    settings = {
        "starts": sol.get("starts", DEFAULTS["starts"]),
        "seed": sol.get("seed", DEFAULTS["seed"]),
        "units": units,
    }
    return problem, settings


def load_problem(
    path, *, require_target: bool = True, area: float | None = None
) -> tuple[PlanningProblem, dict]:
    """Read a problem file; errors name the file and the key (see :func:`parse_problem`)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{path}: not valid TOML: {err}") from None
    try:
        return parse_problem(data, require_target=require_target, area=area)
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def example_path(name: str = "behind_obstacle") -> Path:
    """Path of a problem file shipped with the package."""
    return Path(__file__).parent / "examples" / f"{name}.toml"
