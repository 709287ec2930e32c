"""Property-based fuzzing of the problem files (``smoothcurve.io.config``): nothing lost, nothing
cryptic.

Every invalid problem, as a dict or as a file, must raise :class:`ConfigError` (never another
exception) with a one-line message that names the offending key, or the file; every valid one
must parse, and keep every value it was given. Validity is decided by :func:`oracle`, written here
from the README's schema and its physical rules, independently of the package's own checks.
"""

from __future__ import annotations

import copy
import datetime
import errno
import json
import math
import os
import pathlib
import re
import tomllib

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, currently_in_test_context, given, settings
from hypothesis import event as _event
from hypothesis import note as _note
from hypothesis import strategies as st

from smoothcurve import cli
from smoothcurve.io.config import ConfigError, load_problem, parse_problem

FUZZ = settings(
    max_examples=150,
    deadline=None,
    derandomize=True,  # the same examples on every run: CI is reproducible
    database=None,
    suppress_health_check=[HealthCheck.too_slow],  # a parse builds JAX arrays (~1 ms)
)

# --- the oracle: the schema and the physical rules, from the README --------------------------

MAX_MAGNITUDE = 1e150  # documented in smoothcurve/_config.py: squares must stay finite
INT_MIN, INT_MAX = -(2**63), 2**63 - 1  # TOML integers are 64-bit
PA_PER = {"psi": 0.45359237 * 9.80665 / 0.0254**2, "kPa": 1e3, "Pa": 1.0}  # from definitions
SCHEMA = {
    "segment": {
        "EI": (True, "pos"),
        "k_axial": (True, "pos"),
        "L0": (True, "pos"),
        "d": (True, "pos"),
        "n_modes": (False, "count"),
        "n_nodes": (False, "count"),
        "follower_force": (False, "bool"),
    },
    "actuators": {
        "force_max": (False, "pos"),
        "pressure_max": (False, "pos"),
        "units": (False, "units"),
    },
    "contact": {"force_max": (False, "pos"), "points": (False, "count")},
    "target": {"pose": (True, "vec3")},
    "solver": {"starts": (False, "count"), "seed": (False, "int"), "n_check": (False, "count")},
}
OBSTACLE = {"center": (True, "vec2"), "radius": (True, "pos")}
SECTIONS = set(SCHEMA) | {"obstacles"}
BARE = re.compile(r"[A-Za-z0-9_-]+")


def _is_number(v) -> bool:
    return type(v) in (int, float)


def _valid_value(v, kind: str) -> bool:
    if kind == "bool":
        return type(v) is bool
    if kind == "units":
        return type(v) is str and v in PA_PER
    if kind in ("count", "int"):
        return type(v) is int and (1 if kind == "count" else INT_MIN) <= v <= INT_MAX
    if kind in ("vec2", "vec3"):
        n = int(kind[-1])
        return type(v) is list and len(v) == n and all(_valid_value(x, "float") for x in v)
    if not _is_number(v):
        return False
    if type(v) is float and not math.isfinite(v):
        return False
    if kind == "pos" and not v > 0:
        return False
    return abs(v) <= MAX_MAGNITUDE


def _key_name(where: str | None, key) -> str:
    """How a message names ``key`` (in section ``where``): a bare key as is, others quoted."""
    shown = key if type(key) is str and BARE.fullmatch(key) else repr(key)[:25]  # may be cut
    return shown if where is None else f"{where}.{shown}"


def _check_section(table, where: str, schema: dict, issues: list) -> dict | None:
    """The table's valid values (or None), appending a regex naming each problem to issues."""
    if type(table) is not dict:
        issues.append(re.escape(where))
        return None
    ok = True
    for key in table:
        if key not in schema:
            issues.append(re.escape(_key_name(where, key)))
            ok = False
    for key, (required, kind) in schema.items():
        if key in table:
            if not _valid_value(table[key], kind):
                issues.append(re.escape(f"{where}.{key}"))
                ok = False
        elif required:
            issues.append(re.escape(f"{where}.{key}"))
            ok = False
    return table if ok else None


def _close(a, b, rel=1e-12) -> bool:
    return math.isfinite(a) and math.isfinite(b) and abs(a - b) <= rel * max(abs(a), abs(b))


def oracle(data, area=None, require_target=True):
    """(issues, maybe, expected): regexes of which the message must match one (issues: it must
    raise; maybe: a value within rounding of a physical limit, so either outcome is right), and
    the expected values of a valid problem."""
    issues: list[str] = []
    if type(data) is not dict:
        return ["problem"], [], None
    for key in data:
        if key not in SECTIONS:
            issues.append(re.escape(_key_name(None, key)))
    tables = {}
    for name in SCHEMA:
        if name in data:
            tables[name] = _check_section(data[name], name, SCHEMA[name], issues)
        elif name == "segment" or (name == "target" and require_target):
            issues.append(name)
        else:
            tables[name] = {}
    circles = []
    raw = data.get("obstacles", [])
    if type(raw) is not list:
        issues.append("obstacles")
    else:
        for i, o in enumerate(raw):
            circles.append(_check_section(o, f"obstacles[{i}]", OBSTACLE, issues))
    act = tables.get("actuators")
    force_max = 60.0
    if act:
        units = act.get("units", "psi")
        if "pressure_max" in act:
            if "force_max" in act:
                issues.append("actuators")
            elif area is None:
                issues.append(r"actuators\.pressure_max")
            else:
                force_max = area * (act["pressure_max"] * PA_PER[units])
                if not (math.isfinite(force_max) and force_max > 0):
                    issues.append(r"actuators\.pressure_max")
        else:
            force_max = float(act.get("force_max", 60.0))
    if issues:
        return issues, [], None
    # valid by the schema: now the physics. An obstacle must not contain the base (the origin)
    # nor the target tip, nor be smaller than L0/500 in radius (README); the tip can be no
    # farther from the base than the longest length, L0 + 2 force_max / k_axial.
    seg = {
        k: float(v) if k in ("EI", "k_axial", "L0", "d") else v
        for k, v in tables["segment"].items()
    }
    L0, k_axial = seg["L0"], seg["k_axial"]
    pose = [float(v) for v in tables["target"]["pose"]] if "target" in data else [L0, 0.0, 0.0]
    maybe = []

    def refuse_below(margin, scale, pattern):  # margin < 0 is a problem, margin > 0 is fine
        if abs(margin) <= 1e-12 * scale:
            maybe.append(pattern)  # within rounding of the limit: either outcome is right
        elif margin < 0:
            issues.append(pattern)

    smallest = L0 / 500
    for i, c in enumerate(circles):
        cx, cy, r = float(c["center"][0]), float(c["center"][1]), float(c["radius"])
        name = rf"obstacle(s\[{i}\]| {i})"
        dist = math.hypot(cx, cy)
        refuse_below(dist - r, dist + r, name + ".*base")  # it contains the base (the origin)
        refuse_below(r - smallest, smallest, name + ".*L0/500")  # too small to resolve
        to_tip = math.hypot(pose[0] - cx, pose[1] - cy)
        refuse_below(to_tip - r, to_tip + r, "target.*" + name)  # the tip inside it
    reach, longest = math.hypot(pose[0], pose[1]), L0 + 2.0 * force_max / k_axial
    if "target" not in data:
        pass  # the default target [L0, 0, 0] is always within L0 + 2 force_max / k_axial
    elif math.isfinite(longest) and abs(reach - longest) <= 1e-12 * longest:
        maybe.append("target.*unreachable")
    elif reach > longest:
        issues.append("target.*unreachable")
    con, sol = tables["contact"], tables["solver"]
    expected = {
        "segment": seg,
        "pose": pose,
        "circles": [([float(x) for x in c["center"]], float(c["radius"])) for c in circles],
        "force_max": force_max,
        "contact_force_max": float(con.get("force_max", 20.0)),
        "n_contacts": con.get("points", 1),
        "n_check": sol.get("n_check", 20),
        "settings": {
            "starts": sol.get("starts", 64),
            "seed": sol.get("seed", 0),
            "model": sol.get("model"),  # None: the default model
            "units": tables["actuators"].get("units", "psi"),
        },
    }
    return issues, maybe, expected


def _assert_one_line(msg: str) -> None:
    assert msg and len(msg.splitlines()) == 1 and "\n" not in msg and "\r" not in msg, repr(msg)
    assert len(msg) < 2000, f"an over-long message: {len(msg)} characters"
    assert "Traceback" not in msg


def _assert_kept(result, expected) -> None:
    """A valid problem keeps every value it was given (nothing lost)."""
    problem, settings_ = result
    seg = problem.segment
    for key in ("EI", "k_axial", "L0", "d"):
        assert getattr(seg, key) == expected["segment"][key], key
    assert seg.n_modes == expected["segment"].get("n_modes", 3)
    if "n_nodes" in expected["segment"]:
        assert seg.n_nodes == expected["segment"]["n_nodes"]
    assert seg.follower_force is expected["segment"].get("follower_force", False)
    np.testing.assert_array_equal(np.asarray(problem.target), expected["pose"])
    circles = expected["circles"]
    assert problem.obstacles.count == len(circles)
    if circles:
        np.testing.assert_array_equal(
            np.asarray(problem.obstacles.centers), [c for c, _ in circles]
        )
        np.testing.assert_array_equal(np.asarray(problem.obstacles.radii), [r for _, r in circles])
    assert _close(float(problem.force_max), expected["force_max"])
    assert float(problem.contact_force_max) == expected["contact_force_max"]
    assert problem.n_contacts == expected["n_contacts"]
    assert problem.n_check == expected["n_check"]
    assert settings_ == expected["settings"]


def note(text: str) -> None:
    if currently_in_test_context():  # check_parse runs in plain tests too
        _note(text)


def event(text: str) -> None:
    if currently_in_test_context():
        _event(text)


def check_parse(data, area=None, require_target=True, *, prefix=None, parse=None):
    """Parse (``parse``, default parse_problem on data) and compare with the oracle on data.

    ``prefix``: a file path every error message must name too.
    """
    issues, maybe, expected = oracle(data, area, require_target)
    note(f"oracle: issues {issues}, maybe {maybe}")
    where = f"{data!r:.300} (area {area!r}, require_target {require_target})"
    if parse is None:

        def parse():
            return parse_problem(copy.deepcopy(data), require_target=require_target, area=area)

    try:
        result = parse()
    except ConfigError as err:
        msg = str(err)
        note(f"message: {msg!r}")
        _assert_one_line(msg)
        if prefix is not None:
            assert prefix in msg, f"the file is not named: {msg!r}"
        assert issues or maybe, f"a valid problem was refused: {msg!r}, {where}"
        assert any(re.search(p, msg) for p in issues + maybe), (
            f"the message names none of {issues + maybe}: {msg!r}, {where}"
        )
        event("refused" if issues else "refused at a limit")
        for p in issues + maybe:
            if ".*" in p and re.search(p, msg):  # a physical check
                rule = "tip in an obstacle" if p.startswith("target.*obst") else p.split(".*")[1]
                event(f"refused by the physics: {rule}")
        return None
    assert not issues, f"an invalid problem was accepted (expected one of {issues}): {where}"
    if not maybe:
        _assert_kept(result, expected)
    event("accepted")
    return result


# --- strategies -------------------------------------------------------------------------------


def _log_uniform(lo: float, hi: float):
    return st.floats(math.log10(lo), math.log10(hi)).map(lambda e: 10.0**e)


positive = st.one_of(_log_uniform(1e-3, 1e3), st.integers(1, 1000))  # ints where floats go


@st.composite
def valid_problems(draw):
    """(data, area, require_target): a problem valid by the schema and the physics."""
    L0 = draw(
        st.one_of(_log_uniform(1e-3, 1e3), st.integers(1, 10), st.sampled_from([1e-100, 1e100]))
    )
    seg = {"EI": draw(positive), "k_axial": draw(positive), "L0": L0}
    seg["d"] = draw(st.floats(1e-3, 0.5)) * L0
    for key, strat in (
        ("n_modes", st.integers(1, 8)),
        ("n_nodes", st.integers(1, 64)),
        ("follower_force", st.booleans()),
    ):
        if draw(st.booleans()):
            seg[key] = draw(strat)
    data = {"segment": seg}
    area, force_max = None, 60.0
    kind = draw(st.sampled_from(["none", "empty", "force", "pressure"]))
    if kind == "empty":
        data["actuators"] = {}
    elif kind == "force":
        force_max = draw(positive)
        data["actuators"] = {"force_max": force_max}
    elif kind == "pressure":
        area = draw(_log_uniform(1e-6, 1e-2))
        act = {"pressure_max": draw(positive)}
        units = "psi"
        if draw(st.booleans()):
            units = act["units"] = draw(st.sampled_from(sorted(PA_PER)))
        data["actuators"] = act
        force_max = area * act["pressure_max"] * PA_PER[units]
    if draw(st.booleans()):
        data["contact"] = draw(
            st.fixed_dictionaries({}, optional={"force_max": positive, "points": st.integers(1, 4)})
        )
    if draw(st.booleans()):
        data["solver"] = draw(
            st.fixed_dictionaries(
                {},
                optional={
                    "starts": st.integers(1, 500),
                    "seed": st.integers(INT_MIN, INT_MAX),
                    "n_check": st.integers(1, 200),
                },
            )
        )
    longest = float(L0) + 2.0 * float(force_max) / float(seg["k_axial"])
    require_target = draw(st.booleans()) or draw(st.booleans())
    if require_target or draw(st.booleans()):
        reach = min(longest, MAX_MAGNITUDE) * draw(st.floats(0.0, 0.99))
        angle = draw(st.floats(-math.pi, math.pi))
        heading = draw(st.one_of(st.floats(-10.0, 10.0), st.integers(-3, 3)))
        data["target"] = {"pose": [reach * math.cos(angle), reach * math.sin(angle), heading]}
    tip = data["target"]["pose"] if "target" in data else [float(L0), 0.0]
    obstacles = []
    for _ in range(draw(st.integers(0, 3))):
        r = float(L0) * draw(st.floats(1.001 / 500, 2.0))
        dist = r * (1.0 + draw(st.floats(1e-3, 10.0)))
        angle = draw(st.floats(-math.pi, math.pi))
        center = [dist * math.cos(angle), dist * math.sin(angle)]
        if math.hypot(tip[0] - center[0], tip[1] - center[1]) > r * (1.0 + 1e-6):
            obstacles.append({"center": center, "radius": r})  # not over the target tip
    if obstacles or draw(st.booleans()):
        data["obstacles"] = obstacles
    return data, area, require_target


scalars = st.one_of(
    st.text(max_size=8),
    st.booleans(),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**70), 2**70),
    st.datetimes(),
    st.dates(),
    st.times(),
)
EXTREMES = [  # NaN, infinities, huge, negative, zero, tiny, over 64 bits, wrong types
    math.nan,
    math.inf,
    -math.inf,
    1e308,
    -1e308,
    1e300,
    1e200,
    1e151,
    1e150,
    -1e150,
    -1.0,
    -1,
    0,
    0.0,
    -0.0,
    5e-324,
    10**400,
    -(10**400),
    2**63,
    2**63 - 1,
    -(2**63) - 1,
    3.0,
    2.5,
    True,
    False,
    "1.0",
    "",
    "psi",
    [],
    {},
    [1.0],
    [1.0, 2.0, 3.0, 4.0],
]
# a fresh copy each time: a mutation must not change the shared [] or {}
extremes = st.sampled_from(EXTREMES).map(copy.deepcopy)


def odd_values(toml_only=False):
    """Wrong types and edge values: strings, lists, tables, booleans, None, NaN, huge, ..."""
    leaves = st.one_of(scalars, extremes) if toml_only else st.one_of(scalars, extremes, st.none())
    keys = st.text(max_size=12)
    return st.recursive(
        leaves,
        lambda inner: st.one_of(
            st.lists(inner, max_size=4), st.dictionaries(keys, inner, max_size=3)
        ),
        max_leaves=6,
    )


def _positions(data):
    """(container, key) of every value in the problem, nested tables and lists included."""
    out = []

    def walk(node):
        items = node.items() if isinstance(node, dict) else enumerate(node)
        for k, v in list(items):
            out.append((node, k))
            if isinstance(v, (dict, list)):
                walk(v)

    walk(data)
    return out


@st.composite
def mutated_problems(draw, toml_only=False):
    """(data, area, require_target): a valid problem with 1-3 mutations (most make it invalid)."""
    data, area, require_target = draw(valid_problems())
    odd = odd_values(toml_only)
    new_key = st.one_of(
        st.text(max_size=12),
        st.sampled_from(["EI", "pose", "center", "radius", "obstacle", "Segment", "ei", "L0 "]),
    )
    if not toml_only:
        new_key = st.one_of(new_key, st.integers(), st.none())
    for _ in range(draw(st.integers(1, 3))):
        how = draw(
            st.sampled_from(
                [  # the simplest first (hypothesis leans to it): the deepest checks
                    "physics",
                    "extreme value",
                    "odd value",
                    "vector length",
                    "pressure",
                    "obstacles",
                    "delete",
                    "unknown key",
                    "odd section",
                    "unknown section",
                ]
            )
        )
        event(how)
        positions = _positions(data)
        if how == "unknown section":
            data[draw(new_key)] = draw(odd)
        elif how == "unknown key":
            tables = [node[k] for node, k in positions if isinstance(node[k], dict)]
            if tables:
                draw(st.sampled_from(tables))[draw(new_key)] = draw(odd)
        elif how == "delete" and positions:
            node, k = draw(st.sampled_from(positions))
            del node[k]
        elif how in ("odd value", "extreme value") and positions:
            node, k = draw(st.sampled_from(positions))
            node[k] = draw(odd if how == "odd value" else extremes)
        elif how == "odd section":
            data[draw(st.sampled_from(sorted(SECTIONS)))] = draw(odd)
        elif how == "vector length":
            vec = st.lists(st.floats(-2.0, 2.0), max_size=6)
            if draw(st.booleans()) and isinstance(data.get("target"), dict):
                data["target"]["pose"] = draw(vec)
            elif isinstance(data.get("obstacles"), list) and data["obstacles"]:
                o = draw(st.sampled_from(data["obstacles"]))
                if isinstance(o, dict):
                    o["center"] = draw(vec)
        elif how == "obstacles":
            choice = draw(st.integers(0, 2))
            if choice == 0:
                data["obstacles"] = draw(odd)
            else:
                obs = data.setdefault("obstacles", [])
                if isinstance(obs, list):
                    entry = draw(odd) if choice == 1 else {"center": [1.0, 1.0], "radius": 0.5}
                    obs.insert(draw(st.integers(0, len(obs))), entry)
        elif how == "physics":
            mutate_physics(draw, data)
        elif how == "pressure":
            act = data.get("actuators")
            if not isinstance(act, dict):
                act = data["actuators"] = {}
            act["pressure_max"] = draw(st.one_of(positive, extremes, _log_uniform(1e-320, 1e-300)))
            choice = draw(st.integers(0, 2))
            if choice == 0:
                area = None
            elif choice == 1:
                act["force_max"] = draw(positive)
            else:
                area = draw(st.sampled_from([1e-4, 1e-300, 1e200, math.inf, math.nan, -1.0, 0.0]))
    if draw(st.integers(0, 9)) == 0:
        data = draw(odd)  # not a table at all
    return data, area, require_target


def _number(table, key, default):
    v = table.get(key, default) if isinstance(table, dict) else default
    return float(v) if _valid_value(v, "pos") else default


def mutate_physics(draw, data):
    """Break one physical rule, in a problem that may stay valid by the schema (or sit at a limit).

    The rules: no obstacle contains the base or the target tip, none is below L0/500 in radius,
    the tip is within the longest length.
    """
    seg = data.get("segment")
    L0 = _number(seg, "L0", 1.0)
    what = draw(st.sampled_from(["base", "small", "far", "tip"]))
    target = data.get("target")
    pose = target.get("pose") if isinstance(target, dict) else None
    if not (type(pose) is list and len(pose) == 3 and all(_valid_value(v, "float") for v in pose)):
        pose = [L0, 0.0, 0.0]
    if what == "far":
        act = data.get("actuators")
        force = _number(act, "force_max", 60.0) if isinstance(act, dict) else 60.0
        longest = L0 + 2.0 * force / _number(seg, "k_axial", 300.0)
        reach = min(longest * draw(st.floats(1.0, 100.0)), MAX_MAGNITUDE)
        angle = draw(st.floats(-math.pi, math.pi))
        pose = [reach * math.cos(angle), reach * math.sin(angle), 0.0]
        if isinstance(target, dict):
            target["pose"] = pose
        else:
            data["target"] = {"pose": pose}
        return
    obs = data.get("obstacles")
    if not isinstance(obs, list):
        obs = data["obstacles"] = []
    entries = [o for o in obs if isinstance(o, dict)]
    if entries:
        o = draw(st.sampled_from(entries))
    else:
        o = {"center": [-L0, -L0], "radius": 0.1 * L0}
        obs.insert(draw(st.integers(0, len(obs))), o)
    if what == "base":  # a circle over the origin
        r = L0 * draw(st.floats(0.01, 1.0))
        angle = draw(st.floats(-math.pi, math.pi))
        off = r * draw(st.floats(0.0, 1.0))
        o["radius"], o["center"] = r, [off * math.cos(angle), off * math.sin(angle)]
    elif what == "small":
        o["radius"] = L0 / 500 * draw(st.floats(1e-6, 1.0))
    else:  # a circle over the target tip
        r = L0 * draw(st.floats(1.0 / 400, 0.5))
        off = r * draw(st.floats(0.0, 1.0))
        angle = draw(st.floats(-math.pi, math.pi))
        o["radius"] = r
        o["center"] = [pose[0] + off * math.cos(angle), pose[1] + off * math.sin(angle)]


# --- TOML text (a small writer: every value inline, every key quoted) -------------------------


def _toml_string(s: str) -> str:
    return json.dumps(s, ensure_ascii=False).replace("\x7f", "\\u007f")


def _toml_value(v) -> str:
    if type(v) is bool:
        return "true" if v else "false"
    if type(v) is int:
        return str(v)
    if type(v) is float:
        return repr(v)  # 1e+300, inf, -inf, nan are TOML floats
    if type(v) is str:
        return _toml_string(v)
    if isinstance(v, (datetime.datetime, datetime.date, datetime.time)):
        return v.isoformat()
    if type(v) is list:
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if type(v) is dict:
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"not TOML: {v!r}")


def _toml_key(k) -> str:
    if type(k) is not str:
        raise TypeError(f"not a TOML key: {k!r}")
    return _toml_string(k)


def to_toml(data) -> str | None:
    """TOML text whose parse is ``data``, or None where TOML cannot say it."""
    if type(data) is not dict:
        return None
    try:
        text = "".join(f"{_toml_key(k)} = {_toml_value(v)}\n" for k, v in data.items())
        parsed = tomllib.loads(text)
    except (TypeError, ValueError, RecursionError):
        return None
    return text if _same_with_nan(parsed, data) else None


def _same_with_nan(a, b) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_with_nan(a[k], b[k]) for k in a)
    if isinstance(a, list):
        return len(a) == len(b) and all(_same_with_nan(x, y) for x, y in zip(a, b, strict=True))
    return a == b


# --- the properties ---------------------------------------------------------------------------


@FUZZ
@given(valid_problems())
def test_valid_problems_parse_and_keep_their_values(case):
    data, area, require_target = case
    issues, maybe, _ = oracle(data, area, require_target)
    assert not issues and not maybe, "the generator made an invalid problem"
    assert check_parse(data, area, require_target) is not None


@FUZZ
@given(mutated_problems())
def test_any_problem_parses_or_names_what_is_wrong(case):
    check_parse(*case)


@st.composite
def physics_problems(draw):
    """A valid problem with one physical rule broken (or brought to its limit)."""
    data, area, require_target = draw(valid_problems())
    mutate_physics(draw, data)
    return data, area, require_target


@settings(FUZZ, max_examples=100)
@given(physics_problems())
def test_physically_bad_problems_are_refused_naming_the_problem(case):
    check_parse(*case)


@settings(FUZZ, max_examples=100)
@given(mutated_problems(toml_only=True), st.data())
def test_problem_files_parse_or_name_the_file_and_the_key(tmp_path_factory, case, extra):
    data, area, require_target = case
    text = to_toml(data)
    assume(text is not None)
    path = tmp_path_factory.mktemp("fuzz") / "problem.toml"
    newline = extra.draw(st.sampled_from(["\n", "\r\n"]))
    path.write_bytes(text.replace("\n", newline).encode("utf-8"))
    check_parse(
        data,
        area,
        require_target,
        prefix=str(path),
        parse=lambda: load_problem(path, require_target=require_target, area=area),
    )


@settings(FUZZ, max_examples=100)
@given(valid_problems(), st.data())
def test_damaged_files_parse_or_name_the_file(tmp_path_factory, case, extra):
    """Bytes cut, inserted or replaced in a good file (invalid UTF-8 and TOML among them)."""
    data, area, require_target = case
    raw = bytearray(to_toml(data).encode("utf-8"))
    for _ in range(extra.draw(st.integers(1, 4))):
        at = extra.draw(st.integers(0, len(raw)))
        how = extra.draw(st.sampled_from(["cut", "insert", "replace"]))
        junk = extra.draw(
            st.one_of(
                st.binary(min_size=1, max_size=4),
                st.sampled_from(
                    [
                        b"\xff",
                        b"\xfe\xff",
                        b"\xc3",
                        b"\x80",
                        b"\x00",
                        b"[",
                        b"]",
                        b"=",
                        b'"',
                        b"\n",
                        b"{",
                    ]
                ),
            )
        )
        if how == "cut":
            del raw[at : at + len(junk)]
        elif how == "insert":
            raw[at:at] = junk
        else:
            raw[at : at + len(junk)] = junk
    path = tmp_path_factory.mktemp("fuzz") / "damaged.toml"
    path.write_bytes(bytes(raw))
    try:
        load_problem(path, require_target=require_target, area=area)
    except ConfigError as err:
        _assert_one_line(str(err))
        assert str(path) in str(err)
        event("refused: " + str(err).removeprefix(f"{path}: ").split(":")[0][:20])
    else:
        event("accepted")


@settings(FUZZ, max_examples=75)
@given(st.one_of(st.binary(max_size=64), st.binary(max_size=64).map(lambda b: b"\xff\xfe" + b)))
def test_random_bytes_are_refused_naming_the_file(tmp_path_factory, raw):
    path = tmp_path_factory.mktemp("fuzz") / "bytes.toml"
    path.write_bytes(raw)
    with pytest.raises(ConfigError) as err:
        load_problem(path)
    _assert_one_line(str(err.value))
    assert str(path) in str(err.value)
    try:
        raw.decode("utf-8")
    except UnicodeDecodeError as bad:
        assert f"not UTF-8 text (byte 0x{raw[bad.start]:02x} at position {bad.start})" in str(
            err.value
        )


# --- files that cannot be read, or are not TOML -----------------------------------------------

BAD_FILES = {  # case: (the bytes, or how to make the path; what the message must say)
    "missing": (None, "no such file"),
    "directory": ("mkdir", "folder"),
    "parent is a file": ("parent", "cannot read"),
    "link loop": ("loop", "cannot read"),
    "not UTF-8": (b"\xff\xfe[segment]\nEI = 1.0\n", "not UTF-8 text (byte 0xff at position 0)"),
    "Latin-1": ('[segment]\nEI = 1.0 # "\u00e9"\n'.encode("latin-1"), "not UTF-8 text (byte 0xe9"),
    "not TOML": (b"[segment\nEI = 1", "not valid TOML"),
    "duplicate key": (b"[segment]\nEI = 1.0\nEI = 2.0\n", "not valid TOML"),
    "unterminated string": (b'[segment]\nEI = "1.0\n\n', "not valid TOML"),
    "nested too deeply": (b"a = " + b"[" * 5000 + b"]" * 5000 + b"\n", "not valid TOML"),
    "a 5000-digit integer": (b"[segment]\nEI = " + b"9" * 5000 + b"\n", "not valid TOML"),
    "empty": (b"", "segment: missing required section"),
    "a bare key": (
        b"[segment]\nEI = 1.0\nk_axial = 300.0\nL0 = 1.0\nd = 0.05\nstiff = 1\n",
        "segment.stiff: unknown key",
    ),
}


def _bad_file(tmp_path, case):
    raw, _ = BAD_FILES[case]
    path = tmp_path / "problem.toml"
    if raw == "mkdir":
        path.mkdir()
    elif raw == "parent":
        (tmp_path / "file").write_text("")
        path = tmp_path / "file" / "problem.toml"
    elif raw == "loop":
        path.symlink_to(path)
    elif raw is not None:
        path.write_bytes(raw)
    return path


@pytest.mark.parametrize("case", sorted(BAD_FILES))
def test_bad_files_name_the_file(tmp_path, case):
    path = _bad_file(tmp_path, case)
    with pytest.raises(ConfigError) as err:
        load_problem(path)
    msg = str(err.value)
    _assert_one_line(msg)
    assert msg.startswith(f"{path}: ") and BAD_FILES[case][1] in msg, msg


def test_a_path_with_odd_characters_is_named_on_one_line(tmp_path):
    for name in ("a\nb.toml", "nul\x00.toml"):
        with pytest.raises(ConfigError) as err:
            load_problem(tmp_path / name)
        _assert_one_line(str(err.value))
        assert repr(str(tmp_path / name))[1:-1] in str(err.value)


def test_unreadable_file_names_the_file(tmp_path, monkeypatch):
    """The read itself refused (EACCES). A read that raises it, not chmod 0: CI runs as root,
    which reads any file whatever its mode, so a chmod would never reach this path there."""
    path = tmp_path / "problem.toml"
    path.write_text("[segment]\n")
    real = pathlib.Path.read_bytes
    refused = []

    def read_bytes(self):
        if self == path:
            refused.append(self)
            raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), str(self))
        return real(self)

    monkeypatch.setattr(pathlib.Path, "read_bytes", read_bytes)
    with pytest.raises(ConfigError) as err:
        load_problem(path)
    assert refused == [path]  # the loader's read was the one refused
    msg = str(err.value)
    _assert_one_line(msg)
    assert msg.startswith(f"{path}: ") and "permission denied" in msg, msg


# --- the command line: a bad file is one line on stderr and exit code 2, before any compile ---

GOOD = (
    "[segment]\nEI = 1.0\nk_axial = 300.0\nL0 = 1.0\nd = 0.05\n[target]\npose = [0.3, 0.7, 2.6]\n"
)
CLI_CASES = {
    "not UTF-8": (b"\xff\xfe" + GOOD.encode(), "not UTF-8"),
    "unknown key": (
        GOOD.replace("d = 0.05", "d = 0.05\nstiffness = 2.0").encode(),
        "segment.stiffness",
    ),
    "NaN": (GOOD.replace("EI = 1.0", "EI = nan").encode(), "segment.EI"),
    "huge integer": (GOOD.replace("L0 = 1.0", "L0 = " + "9" * 400).encode(), "segment.L0"),
    "directory": (None, "folder"),
}


@pytest.mark.parametrize("case", sorted(CLI_CASES))
def test_cli_bad_file_is_one_line_and_exit_2(tmp_path, capsys, case):
    raw, named = CLI_CASES[case]
    path = tmp_path / "problem.toml"
    if raw is None:
        path.mkdir()
    else:
        path.write_bytes(raw)
    assert cli.main(["plan", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "Traceback" not in err
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"error: {path}: ") and named in lines[0], lines[0]


# --- every value slot with every edge value (deterministic, ~2,000 parses) ---------------------

FULL = {
    "segment": {"EI": 1.0, "k_axial": 300.0, "L0": 1.0, "d": 0.05, "n_modes": 3, "n_nodes": 20},
    "actuators": {"force_max": 60.0},
    "contact": {"force_max": 20.0, "points": 1},
    "target": {"pose": [0.3, 0.75, 2.67]},
    "obstacles": [{"center": [0.22, 0.22], "radius": 0.18}, {"center": [-0.5, 0.5], "radius": 0.1}],
    "solver": {"starts": 64, "seed": 0, "n_check": 20},
}
SLOTS = [
    *(("segment", k) for k in SCHEMA["segment"]),
    *(("actuators", k) for k in SCHEMA["actuators"]),
    *(("contact", k) for k in SCHEMA["contact"]),
    *(("solver", k) for k in SCHEMA["solver"]),
    ("target", "pose"),
    *(("target", "pose", i) for i in range(3)),
    ("obstacles",),
    *(("obstacles", i) for i in range(2)),
    ("obstacles", 1, "center"),
    ("obstacles", 1, "center", 0),
    ("obstacles", 1, "center", 1),
    ("obstacles", 1, "radius"),
    *((k,) for k in SCHEMA),
]
EDGE_VALUES = [
    *EXTREMES,
    None,
    "nan",
    "60",
    [1.0, 2.0],
    [[1.0, 2.0]],
    {"value": 1.0},
    {"center": [1.0, 1.0], "radius": 0.5},
    [{"center": [1.0, 1.0], "radius": 0.5}],
    datetime.date(2024, 1, 1),
    datetime.datetime(2024, 1, 1, 12, 0),
    datetime.time(12, 0),
    [[[[[[[[1.0]]]]]]]],
    1,
    2,
    7,
    1e-3,
    1e-100,
    -1e-300,
    123456789,
]


def _replace(data, slot, value):
    node = data
    for key in slot[:-1]:
        node = node[key]
    node[slot[-1]] = copy.deepcopy(value)


@pytest.mark.parametrize("pressure", [False, True], ids=["force", "pressure"])
def test_every_slot_with_every_edge_value(pressure):
    for slot in SLOTS:
        for value in EDGE_VALUES:
            data = copy.deepcopy(FULL)
            if pressure:
                data["actuators"] = {"pressure_max": 40.0, "units": "psi"}
            _replace(data, slot, value)
            check_parse(data, area=1e-3 if pressure else None)


def _put(data, slot, value):
    """Set ``slot`` in ``data`` to ``value``, making the sections and obstacles on the way."""
    node = data
    for key, nxt in zip(slot[:-1], slot[1:], strict=True):
        if isinstance(node, list):
            while len(node) <= key:
                node.append({"center": [-1.0, -1.0], "radius": 0.5})
        elif key not in node or not isinstance(node[key], (dict, list)):
            node[key] = [] if isinstance(nxt, int) else {}
            if key == "target":
                node[key]["pose"] = [0.3, 0.75, 2.67]
        node = node[key]
    if isinstance(node, list):
        while len(node) <= slot[-1]:
            node.append(None)
    node[slot[-1]] = copy.deepcopy(value)


@pytest.mark.parametrize("slot", SLOTS, ids=lambda slot: ".".join(map(str, slot)))
@settings(FUZZ, max_examples=25)  # per slot (hypothesis would favour the first of a sampled list)
@given(case=valid_problems(), value=st.one_of(extremes, odd_values()))
def test_one_value_replaced_in_a_random_problem(slot, case, value):
    data, area, require_target = case
    _put(data, slot, value)
    check_parse(data, area, require_target)


@settings(FUZZ, max_examples=100)
@given(
    case=valid_problems(),
    pressure=st.one_of(
        positive, extremes, _log_uniform(1e-320, 1e-300), _log_uniform(1e140, 1e150)
    ),
    units=st.one_of(st.none(), st.sampled_from([*PA_PER, "bar", "PSI"])),
    area=st.one_of(
        st.none(), _log_uniform(1e-6, 1e-2), st.floats(), st.sampled_from([1e-300, 1e300])
    ),
    also_force=st.booleans(),
)
def test_pressures_and_piston_areas(case, pressure, units, area, also_force):
    data, _, require_target = case
    act = data["actuators"] = {"pressure_max": pressure}
    if units is not None:
        act["units"] = units
    if also_force:
        act["force_max"] = 60.0
    check_parse(data, area, require_target)


@pytest.mark.parametrize(
    "pressure_max,units,area",
    [
        (40.0, "psi", None),  # no calibration
        (40.0, "psi", 1e-3),
        (1e-300, "Pa", 1e-30),  # the force underflows to 0
        (1e150, "psi", 1e200),  # the force overflows to inf
        (40.0, "kPa", math.inf),
        (40.0, "kPa", math.nan),
        (40.0, "kPa", -1e-3),
        (40.0, "kPa", 0.0),
        (40.0, "bar", 1e-3),
    ],
)
def test_pressures_give_a_finite_positive_force_or_are_named(pressure_max, units, area):
    data = copy.deepcopy(FULL)
    data["actuators"] = {"pressure_max": pressure_max, "units": units}
    check_parse(data, area=area)


# --- a few fixed cases the fuzzing found -----------------------------------------------------

BASE = {
    "segment": {"EI": 1.0, "k_axial": 300.0, "L0": 1.0, "d": 0.05},
    "target": {"pose": [0.3, 0.75, 2.67]},
    "obstacles": [{"center": [0.22, 0.22], "radius": 0.18}],
}


@pytest.mark.parametrize(
    "path,value,named",
    [
        (("segment", "EI"), 10**400, "segment.EI"),  # was OverflowError
        (("target", "pose"), [10**400, 0.0, 0.0], r"target.pose\[0\]"),  # was OverflowError
        (("actuators",), {"units": []}, "actuators.units"),  # was TypeError (unhashable)
        (("solver",), {"seed": 2**64}, "solver.seed"),  # jax.random.key raised OverflowError
        (("obstacles",), [{"center": [1e200, 0.0], "radius": 2e200}], r"obstacles\[0\]"),
        (("segment", "EI"), [[[[[[1.0]]]]]], "segment.EI"),
    ],
)
def test_found_by_fuzzing(path, value, named):
    data = copy.deepcopy(BASE)
    node = data
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    with pytest.raises(ConfigError, match=named) as err:
        parse_problem(data)
    _assert_one_line(str(err.value))


@pytest.mark.parametrize(
    "path",
    [
        ("segment",),
        ("target",),
        ("segment", "EI"),
        ("segment", "k_axial"),
        ("segment", "L0"),
        ("segment", "d"),
        ("target", "pose"),
        ("obstacles", 0, "center"),
        ("obstacles", 0, "radius"),
    ],
)
def test_missing_required_keys_are_named(path):
    data = copy.deepcopy(BASE)
    node = data
    for key in path[:-1]:
        node = node[key]
    del node[path[-1]]
    named = ".".join(str(k) for k in path).replace(".0", "[0]")
    with pytest.raises(ConfigError, match=re.escape(named) + ": missing") as err:
        parse_problem(data)
    _assert_one_line(str(err.value))


def test_not_a_table_at_all():
    for data in (None, [], "segment", 1.0):
        with pytest.raises(ConfigError, match="problem") as err:
            parse_problem(data)
        _assert_one_line(str(err.value))


def test_keys_with_line_breaks_stay_on_one_line():
    data = copy.deepcopy(BASE)
    data["segment"]["E\nI"] = 1.0
    with pytest.raises(ConfigError, match=re.escape("segment.'E\\nI': unknown key")) as err:
        parse_problem(data)
    _assert_one_line(str(err.value))
