"""The exact rod's obstacles: circles and half-planes, read from the forms the reference takes
(:func:`_obstacle`), and their geometry along a surface parameter psi per contact (a circle's
polar angle [rad], a half-plane's coordinate along its line [m]); ``rod`` is the exact rod's
data (:class:`smoothcurve.reference.rod._Rod`). Lengths in m."""

from __future__ import annotations

import math

import numpy as np


def _vector2(value, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{what} must be [x, y], got {value!r}") from err
    if arr.shape != (2,):
        raise ValueError(f"{what} must have shape (2,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{what} must be finite, got {value!r}")
    return arr


def _obstacle(ob, k: int):
    """One obstacle as ``("circle", centre [m], radius [m])`` or ``("halfplane", point [m],
    unit normal to the free side)``, from ``(centre, radius)``, a dict with ``"type"``
    (``"circle"``: ``"center"``/``"centre"``, ``"radius"``; ``"halfplane"``: ``"point"``,
    ``"normal"``) or an object with attributes ``center``/``centre`` and ``radius``, or
    ``point`` and ``normal``."""
    if isinstance(ob, dict):
        kind = ob.get("type")
        get = ob.get
    elif hasattr(ob, "normal") and hasattr(ob, "point"):
        kind = "halfplane"

        def get(name, _ob=ob):
            return getattr(_ob, name, None)
    elif hasattr(ob, "radius") and (hasattr(ob, "center") or hasattr(ob, "centre")):
        kind = "circle"

        def get(name, _ob=ob):
            return getattr(_ob, name, None)
    else:
        try:
            centre, radius = ob
        except (TypeError, ValueError) as err:
            raise ValueError(
                f"obstacle {k} must be (centre (2,), radius), a half-plane "
                f"{{'type': 'halfplane', 'point': [x, y], 'normal': [nx, ny]}} or a circle "
                f"{{'type': 'circle', 'center': [x, y], 'radius': r}}, got {ob!r}"
            ) from err
        kind = "circle"
        pair = {"center": centre, "radius": radius}
        get = pair.get
    if kind == "circle":
        centre = get("center")
        if centre is None:
            centre = get("centre")
        if centre is None or get("radius") is None:
            raise ValueError(f"obstacle {k}: a circle needs a centre and a radius, got {ob!r}")
        centre = _vector2(centre, f"obstacle {k}: centre")
        try:
            radius = float(get("radius"))
        except (TypeError, ValueError) as err:
            raise ValueError(f"obstacle {k}: radius must be a number, got {ob!r}") from err
        if not np.isfinite(radius):
            raise ValueError(f"obstacle {k}: centre and radius must be finite, got {ob!r}")
        if radius <= 0:
            raise ValueError(f"obstacle {k}: radius must be > 0 [m], got {radius}")
        return "circle", centre, radius
    if kind == "halfplane":
        if get("point") is None or get("normal") is None:
            raise ValueError(f"obstacle {k}: a half-plane needs a point and a normal, got {ob!r}")
        point = _vector2(get("point"), f"obstacle {k}: point")
        normal = _vector2(get("normal"), f"obstacle {k}: normal")
        size = float(np.hypot(*normal))
        if size <= 0:
            raise ValueError(f"obstacle {k}: the half-plane's normal must be nonzero")
        return "halfplane", point, normal / size
    raise ValueError(
        f"obstacle {k}: unknown type {kind!r} (use 'circle' or 'halfplane'), got {ob!r}"
    )


# ---- obstacle geometry: a surface parameter psi per contact ---------------------------------
# A circle's psi is the polar angle of the contact point [rad]; a half-plane's is the point's
# coordinate along its line, along (-n_y, n_x) from its point [m].


def _surface(rod, k: int, psi: float):
    """Point [m], outward unit normal and counter-clockwise unit tangent of obstacle ``k`` at
    its surface parameter ``psi``."""
    if rod.kinds[k] == "circle":
        c, s = math.cos(psi), math.sin(psi)
        r = rod.radii[k]
        return (rod.centres[k, 0] + r * c, rod.centres[k, 1] + r * s), (c, s), (-s, c)
    nx, ny = float(rod.normals[k, 0]), float(rod.normals[k, 1])
    x0, y0 = float(rod.centres[k, 0]), float(rod.centres[k, 1])
    return (x0 - psi * ny, y0 + psi * nx), (nx, ny), (-ny, nx)


def _param_of(rod, k: int, p) -> float:
    """The surface parameter psi of obstacle ``k`` nearest the point ``p`` [m]."""
    rel = np.asarray(p, dtype=float) - rod.centres[k]
    if rod.kinds[k] == "circle":
        return math.atan2(rel[1], rel[0])
    return float(-rel[0] * rod.normals[k, 1] + rel[1] * rod.normals[k, 0])


def _surface_distance(rod, k: int, psi1: float, psi0: float) -> float:
    """The distance [m] along obstacle ``k``'s surface from psi0 to psi1, counter-clockwise
    positive (a circle: the shorter way round)."""
    if rod.kinds[k] == "circle":
        return float(rod.radii[k] * math.remainder(psi1 - psi0, 2 * math.pi))
    return float(psi1 - psi0)


def _gap_of(rod, k: int, px, py):
    """Signed distance [m] of the points (px, py) from obstacle ``k`` (negative inside)."""
    if rod.kinds[k] == "circle":
        return np.hypot(px - rod.centres[k, 0], py - rod.centres[k, 1]) - rod.radii[k]
    return (px - rod.centres[k, 0]) * rod.normals[k, 0] + (py - rod.centres[k, 1]) * rod.normals[
        k, 1
    ]


def _outward_normal(rod, k: int, p) -> np.ndarray:
    """Obstacle ``k``'s outward unit normal at its nearest point to ``p`` [m]."""
    if rod.kinds[k] == "circle":
        rel = np.asarray(p, dtype=float) - rod.centres[k]
        return rel / np.hypot(*rel)
    return rod.normals[k].copy()
