"""Obstacles of any convex shape: signed distances, outward normals, and the exact
non-penetration check (model.md §5 and §9).

Lengths in m. Every obstacle is described by its signed distance g(p): negative inside, positive
outside, |grad g| = 1, and the outward normal is grad g. One formula serves every bounded shape:
a rounded convex polygon, the distance to a convex polygon (its ``vertices``, offsets from its
``centers`` row) minus a rounding radius (its ``radii`` row). A circle is one vertex, a capsule
two, a box four. A half-plane is g = n . (p - point) - radii (radii 0). Every obstacle of a list
is one row of the same arrays, padded to the largest vertex count, so that a mix of kinds is
one compiled program; ``kinds`` is data (a float code a row), not a static field.

The non-penetration check (:func:`min_gap`) samples the backbone densely, then refines each
obstacle's lowest sampled local minima of the gap by a safeguarded Newton search on dg/dsigma,
so that no penetration can hide between the samples. It resolves obstacles down to
``MIN_RADIUS_FRACTION * L0`` (refused below that by :func:`check_resolvable`): a shape that
small could pass between two samples of a 1001-point check unseen, and is below any real
arm's scale.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._core.jit import device_array, jit
from .._core.validate import check_finite, is_concrete
from ..model import body

KINDS = ("circle", "halfplane", "box", "polygon", "capsule")
_CODE = {k: float(i) for i, k in enumerate(KINDS)}
_HALFPLANE = _CODE["halfplane"]


def _vec2(value, what: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (2,):
        raise ValueError(f"{what} must be [x, y] in m, got {value!r}")
    check_finite(what, v)
    return v


def _positive(value, what: str, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be a number, got {value!r}") from None
    if not np.isfinite(v) or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{what} must be finite and {bound} m, got {v!r}")
    return v


def _convex_ccw(vertices, what: str) -> np.ndarray:
    """Check a convex, counter-clockwise polygon (k >= 3 vertices [m]); returns (k, 2)."""
    v = np.asarray(vertices, dtype=float)
    if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
        raise ValueError(f"{what}: vertices must be a list of >= 3 [x, y] points, got {vertices!r}")
    check_finite(f"{what} vertices", v)
    e = np.roll(v, -1, axis=0) - v
    length = np.linalg.norm(e, axis=1)
    scale = float(np.max(length))
    if np.any(length <= 1e-12 * max(scale, 1e-300)):
        raise ValueError(f"{what}: degenerate polygon (two consecutive vertices coincide)")
    cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
    area = 0.5 * float(
        np.sum(v[:, 0] * np.roll(v, -1, 0)[:, 1] - v[:, 1] * np.roll(v, -1, 0)[:, 0])
    )
    if abs(area) <= 1e-12 * scale**2:
        raise ValueError(f"{what}: degenerate polygon (zero area: its vertices are collinear)")
    if area < 0:
        raise ValueError(f"{what}: the vertices run clockwise; give them counter-clockwise")
    if np.any(cross < -1e-12 * scale**2):
        raise ValueError(f"{what}: the polygon is not convex; build it as a union of convex ones")
    return v


@dataclasses.dataclass(frozen=True)
class Circle:
    """A disc: ``center`` [x, y] [m], ``radius`` [m] > 0. g(p) = |p - center| - radius."""

    center: jax.Array
    radius: jax.Array
    friction: float | None = None  # Coulomb coefficient; None: the list's default

    def _row(self, what="circle"):
        return (
            "circle",
            _vec2(self.center, f"{what} center"),
            None,
            _positive(self.radius, f"{what} radius"),
            None,
        )


@dataclasses.dataclass(frozen=True)
class HalfPlane:
    """A wall or a floor: the points p with n . (p - point) < 0 are inside; ``point`` [m] lies on
    its boundary and ``normal`` (any length > 0, normalised) points to the free side."""

    point: jax.Array
    normal: jax.Array
    friction: float | None = None  # Coulomb coefficient; None: the list's default

    def _row(self, what="halfplane"):
        n = _vec2(self.normal, f"{what} normal")
        size = float(np.linalg.norm(n))
        if size <= 0.0:
            raise ValueError(f"{what}: normal must be nonzero, got {self.normal!r}")
        return "halfplane", _vec2(self.point, f"{what} point"), None, 0.0, n / size


@dataclasses.dataclass(frozen=True)
class Box:
    """A rectangle: ``center`` [x, y] [m], ``size`` [width, height] [m] > 0 before rotation,
    ``angle`` [rad] counter-clockwise, and ``rounding`` [m] >= 0: the set of points within
    ``rounding`` of the rectangle (model.md §9: the polygon's distance minus the rounding)."""

    center: jax.Array
    size: jax.Array
    angle: float = 0.0
    rounding: float = 0.0
    friction: float | None = None  # Coulomb coefficient; None: the list's default

    def _row(self, what="box"):
        size = np.asarray(self.size, dtype=float)
        if size.shape != (2,):
            raise ValueError(f"{what}: size must be [width, height] in m, got {self.size!r}")
        w = _positive(size[0], f"{what} size[0] (width)")
        h = _positive(size[1], f"{what} size[1] (height)")
        angle = float(self.angle)
        if not np.isfinite(angle):
            raise ValueError(f"{what}: angle must be finite [rad], got {self.angle!r}")
        c, s = np.cos(angle), np.sin(angle)
        corners = np.array([[-w, -h], [w, -h], [w, h], [-w, h]]) / 2.0
        local = corners @ np.array([[c, s], [-s, c]])
        rounding = _positive(self.rounding, f"{what} rounding", allow_zero=True)
        return "box", _vec2(self.center, f"{what} center"), local, rounding, None


@dataclasses.dataclass(frozen=True)
class Polygon:
    """A convex polygon: ``vertices`` (k >= 3, [x, y] [m], counter-clockwise), and ``rounding``
    [m] >= 0 (the set of points within ``rounding`` of the polygon)."""

    vertices: jax.Array
    rounding: float = 0.0
    friction: float | None = None  # Coulomb coefficient; None: the list's default

    def _row(self, what="polygon"):
        v = _convex_ccw(self.vertices, what)
        center = v.mean(axis=0)
        rounding = _positive(self.rounding, f"{what} rounding", allow_zero=True)
        return "polygon", center, v - center, rounding, None


@dataclasses.dataclass(frozen=True)
class Capsule:
    """The points within ``radius`` [m] > 0 of the segment from ``a`` to ``b`` ([x, y] [m])."""

    a: jax.Array
    b: jax.Array
    radius: float
    friction: float | None = None  # Coulomb coefficient; None: the list's default

    def _row(self, what="capsule"):
        a, b = _vec2(self.a, f"{what} a"), _vec2(self.b, f"{what} b")
        if np.linalg.norm(b - a) <= 0.0:
            raise ValueError(f"{what}: a and b coincide; a capsule of zero length is a Circle")
        center = 0.5 * (a + b)
        local = np.stack([a - center, b - center])
        return "capsule", center, local, _positive(self.radius, f"{what} radius"), None


SHAPES = {
    "circle": Circle,
    "halfplane": HalfPlane,
    "box": Box,
    "polygon": Polygon,
    "capsule": Capsule,
}
for _shape in SHAPES.values():
    jax.tree_util.register_dataclass(
        _shape, data_fields=[f.name for f in dataclasses.fields(_shape)], meta_fields=[]
    )


def _friction(value, what: str) -> float:
    """A Coulomb coefficient: a finite number >= 0."""
    try:
        mu = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what}: friction must be a number >= 0, got {value!r}") from None
    if not np.isfinite(mu) or mu < 0.0:
        raise ValueError(f"{what}: friction must be a finite number >= 0, got {value!r}")
    return mu


def _shape_of(item, i: int):
    """A shape object from a shape, a ``(center, radius)`` pair or a dict (with ``type``)."""
    if isinstance(item, tuple(SHAPES.values())):
        return item
    if isinstance(item, dict):
        item = dict(item)
        kind = item.pop("type", "circle")
        if kind not in SHAPES:
            raise ValueError(f"obstacle {i}: type must be one of {list(SHAPES)}, got {kind!r}")
        fields = dataclasses.fields(SHAPES[kind])
        names = [f.name for f in fields]
        unknown = sorted(set(item) - set(names))
        if unknown:
            raise ValueError(f"obstacle {i} ({kind}): unknown key {unknown[0]!r}; it takes {names}")
        for f in fields:
            if f.default is dataclasses.MISSING and f.name not in item:
                raise ValueError(f"obstacle {i} ({kind}): missing key {f.name!r}")
        return SHAPES[kind](**item)
    try:
        center, radius = item
    except (TypeError, ValueError):
        raise ValueError(
            f"obstacle {i} must be a shape (sc.Circle, sc.Box, ...), a dict or a (center, radius) "
            f"pair, got {item!r}"
        ) from None
    return Circle(center, radius)


@dataclasses.dataclass(frozen=True)
class Obstacles:
    """Obstacles of any convex shape in the plane of the arm (a pytree), one row each.

    Attributes:
        centers: (k, 2) [m]: a circle's centre, a polygon's reference point (its vertex mean),
            a half-plane's boundary point.
        radii: (k,) [m]: the rounding (a circle's or capsule's radius; 0 for a half-plane).
        vertices: (k, V, 2) [m]: polygon vertices as offsets from ``centers``, counter-clockwise,
            padded by repeating the last one; a circle has one vertex at 0. Default: circles.
        normals: (k, 2): a half-plane's unit normal to the free side; 0 for bounded shapes.
        kinds: (k,) float codes into ``KINDS`` (data, so that a mix compiles once).
        friction: (k,) Coulomb friction coefficients mu >= 0 (dimensionless): a contact's
            tangential force obeys |f_t| <= mu f_n (docs/friction.md). Default 0: frictionless.

    ``Obstacles(centers, radii)`` are circles. Build a mix with :meth:`from_list`.
    """

    centers: jax.Array
    radii: jax.Array
    vertices: jax.Array = None
    normals: jax.Array = None
    kinds: jax.Array = None
    friction: jax.Array = None

    def __post_init__(self):
        k = jnp.shape(self.radii)[0]
        if self.vertices is None:
            object.__setattr__(self, "vertices", jnp.zeros((k, 1, 2)))
        if self.normals is None:
            object.__setattr__(self, "normals", jnp.zeros((k, 2)))
        if self.kinds is None:
            object.__setattr__(self, "kinds", jnp.zeros((k,)))
        if self.friction is None:
            object.__setattr__(self, "friction", jnp.zeros((k,)))

    @classmethod
    def from_list(cls, items, friction: float = 0.0) -> Obstacles:
        """Build from shapes (:class:`Circle`, :class:`HalfPlane`, :class:`Box`,
        :class:`Polygon`, :class:`Capsule`), ``(center, radius)`` pairs (circles), or dicts
        with a ``type`` key and the shape's fields (no ``type``: a circle). ``friction`` is
        the Coulomb coefficient of every shape that does not give its own."""
        shapes = [_shape_of(item, i) for i, item in enumerate(items)]
        rows = [shape._row(f"obstacle {i}") for i, shape in enumerate(shapes)]
        mu = [
            _friction(friction if s.friction is None else s.friction, f"obstacle {i}")
            for i, s in enumerate(shapes)
        ]
        V = max([1] + [0 if r[2] is None else len(r[2]) for r in rows])
        verts = np.zeros((len(rows), V, 2))
        normals = np.zeros((len(rows), 2))
        for i, (_, _, local, _, normal) in enumerate(rows):
            if local is not None and len(local):
                verts[i, : len(local)] = local
                verts[i, len(local) :] = local[-1]
            if normal is not None:
                normals[i] = normal
        return cls(
            device_array(np.reshape(np.asarray([r[1] for r in rows], dtype=float), (-1, 2))),
            device_array([r[3] for r in rows], np.float64),
            device_array(verts),
            device_array(normals),
            device_array([_CODE[r[0]] for r in rows], np.float64),
            device_array(mu, np.float64),
        )

    @property
    def count(self) -> int:
        return int(self.radii.shape[0])

    def kind(self, i: int) -> str:
        """The kind of obstacle i (concrete obstacles only)."""
        return KINDS[int(np.asarray(self.kinds)[i])]

    def to_json(self) -> list:
        """Each obstacle as a dict with its ``type`` and the keys of the problem file [m, rad]."""
        out = []
        c, r = np.asarray(self.centers), np.asarray(self.radii)
        v, n = np.asarray(self.vertices), np.asarray(self.normals)
        for i in range(self.count):
            kind = self.kind(i)
            if kind == "circle":
                d = {"center": c[i].tolist(), "radius": float(r[i])}
            elif kind == "halfplane":
                d = {"point": c[i].tolist(), "normal": n[i].tolist()}
            elif kind == "capsule":
                d = {
                    "a": (c[i] + v[i, 0]).tolist(),
                    "b": (c[i] + v[i, 1]).tolist(),
                    "radius": float(r[i]),
                }
            elif kind == "box":
                e0, e1 = v[i, 1] - v[i, 0], v[i, 2] - v[i, 1]
                d = {
                    "center": c[i].tolist(),
                    "size": [float(np.linalg.norm(e0)), float(np.linalg.norm(e1))],
                    "angle": float(np.arctan2(e0[1], e0[0])),
                    "rounding": float(r[i]),
                }
            else:
                _, first = np.unique(v[i], axis=0, return_index=True)
                d = {"vertices": (c[i] + v[i][np.sort(first)]).tolist(), "rounding": float(r[i])}
            mu = float(np.asarray(self.friction)[i])
            out.append({"type": kind, **d, **({"friction": mu} if mu else {})})
        return out

    @property
    def frictional(self) -> bool:
        """Whether any obstacle has friction (concrete obstacles only)."""
        return bool(np.any(np.asarray(self.friction) > 0.0))


jax.tree_util.register_dataclass(
    Obstacles,
    data_fields=["centers", "radii", "vertices", "normals", "kinds", "friction"],
    meta_fields=[],
)


def _safe_sqrt(x):
    positive = x > 0.0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def _pick(x, i):
    """x[i] for an index i of x (1-D), as a masked sum: no gather, and one term's derivative."""
    return jnp.sum(jnp.where(jnp.arange(x.shape[0]) == i, x, 0.0))


@jax.jit
def _signed_distance(center, radius, vertices, normal, kind, p):
    """g(p) [m] of one obstacle row (see the module doc): exact, and smooth wherever the
    nearest feature is unique (on an edge it is the edge line's distance, with no square root
    at g = 0)."""
    half = jnp.dot(normal, p - center) - radius
    if vertices.shape[0] == 1:  # static: every bounded shape of the list is a circle
        d = p - center - vertices[0]
        return jnp.where(kind == _HALFPLANE, half, _safe_sqrt(jnp.dot(d, d)) - radius)
    a = center + vertices  # (V, 2)
    e = jnp.roll(a, -1, axis=0) - a
    w = p - a
    len2 = jnp.sum(e * e, axis=1)
    real = len2 > 0.0  # padding repeats the last vertex: zero-length edges
    inv = jnp.where(real, 1.0 / jnp.where(real, len2, 1.0), 0.0)
    t = jnp.sum(w * e, axis=1) * inv  # projection onto each edge's line, 0..1 on the edge
    line = (e[:, 1] * w[:, 0] - e[:, 0] * w[:, 1]) * jnp.sqrt(inv)  # outward for CCW
    line = jnp.where(real, line, -jnp.inf)
    area = jnp.sum(a[:, 0] * jnp.roll(a, -1, 0)[:, 1] - a[:, 1] * jnp.roll(a, -1, 0)[:, 0])
    # Convex: inside, and wherever p projects onto an edge from its outer side, the distance
    # is the largest edge-line distance (so no square root at g = 0 on a face); elsewhere p
    # is nearest to a vertex. A capsule's core (two vertices, zero area) has no inside. No
    # argmin and gather: without them the planner of a scene of mixed kinds compiles and
    # solves markedly faster (benchmarks/obstacle_mix.py).
    face = jnp.any(real & (t >= 0.0) & (t <= 1.0) & (line >= 0.0))
    inside = (area > 0.0) & jnp.all(line <= 0.0)
    # The largest and smallest entries by index, not jnp.max / jnp.min: their derivative rule
    # divides by the count of entries equal to the result, and XLA may compute the entries and
    # the result with different rounding in different fusions, so that the count is 0 and the
    # derivative NaN (seen in reverse mode through the statics, at a box's face).
    w2 = jnp.sum(w * w, axis=1)
    vertex = _safe_sqrt(_pick(w2, jnp.argmin(w2)))
    poly = jnp.where(face | inside, _pick(line, jnp.argmax(line)), vertex) - radius
    return jnp.where(kind == _HALFPLANE, half, poly)


def _rows(obstacles: Obstacles):
    o = obstacles
    return o.centers, o.radii, o.vertices, o.normals, o.kinds


def gaps(obstacles: Obstacles, p):
    """Gap [m] of point p (2,) to every obstacle, shape (k,)."""
    return jax.vmap(_signed_distance, in_axes=(0, 0, 0, 0, 0, None))(*_rows(obstacles), p)


def _row(obstacles: Obstacles, k):
    return tuple(a[k] for a in _rows(obstacles))


def gap_of(obstacles: Obstacles, k, p):
    """Gap [m] of point p (2,) to obstacle k (an index, may be traced)."""
    return _signed_distance(*_row(obstacles, k), p)


def normal_of(obstacles: Obstacles, k, p):
    """The outward unit normal grad g (2,) of obstacle k at point p."""
    return jax.grad(lambda x: _signed_distance(*_row(obstacles, k), x))(p)


def nearest(obstacles: Obstacles, p):
    """(gap [m], outward unit normal (2,), index) of the obstacle nearest to point p."""
    j = jnp.argmin(gaps(obstacles, p))
    g, n = jax.value_and_grad(lambda x: _signed_distance(*_row(obstacles, j), x))(p)
    return g, n, j


def signed_distance(shape, p):
    """g(p) [m] of one shape (a :class:`Circle`, :class:`Box`, ...) at points p (..., 2)."""
    obs = Obstacles.from_list([shape])
    p = jnp.asarray(p, dtype=float)
    flat = p.reshape(-1, 2)
    return jax.vmap(lambda x: gap_of(obs, 0, x))(flat).reshape(p.shape[:-1])


def outward_normal(shape, p):
    """The outward unit normal grad g (..., 2) of one shape at points p (..., 2)."""
    obs = Obstacles.from_list([shape])
    p = jnp.asarray(p, dtype=float)
    return jax.vmap(lambda x: normal_of(obs, 0, x))(p.reshape(-1, 2)).reshape(p.shape)


MIN_RADIUS_FRACTION = 1.0 / 500.0  # smallest obstacle radius the checks resolve, in L0
REFINE_CANDIDATES = 3  # sampled local minima refined per obstacle
REFINE_STEPS = 24  # safeguarded Newton steps per candidate (bisection alone: 2h / 2^24)


def obstacle_size(obstacles: Obstacles) -> np.ndarray:
    """Each bounded obstacle's size [m]: its rounding plus its farthest vertex from its centre
    (a circle's radius); +inf for a half-plane."""
    reach = np.max(np.linalg.norm(np.asarray(obstacles.vertices), axis=-1), axis=-1)
    size = np.asarray(obstacles.radii) + reach
    return np.where(np.asarray(obstacles.kinds) == _HALFPLANE, np.inf, size)


def check_resolvable(obstacles: Obstacles, L0: float) -> None:
    """Refuse obstacles smaller than ``MIN_RADIUS_FRACTION * L0`` [m] (see the module doc)."""
    smallest = MIN_RADIUS_FRACTION * float(L0)
    for i, r in enumerate(obstacle_size(obstacles)):
        if r < smallest:
            what = "radius" if obstacles.kind(i) == "circle" else "its size"
            raise ValueError(
                f"obstacle {i}: {what} {r:.3g} m is below L0/500 = {smallest:.3g} m, the "
                "smallest obstacle the model and its non-penetration check resolve"
            )


def check_base_outside(obstacles: Obstacles) -> None:
    """Refuse an obstacle that contains (or touches) the base of the arm (the origin)."""
    if obstacles.count == 0 or not is_concrete(obstacles):
        return
    for i, g in enumerate(np.asarray(_cache.call(gaps, obstacles, np.zeros(2)))):
        if g <= 0:
            raise ValueError(
                f"obstacle {i} ({obstacles.kind(i)}) contains the base of the arm at the origin "
                f"(gap {g:.3g} m)"
            )


def _gap_derivatives(seg, q, row, sigma):
    """(g [m], dg/dsigma [m], d2g/dsigma2 [m]) of one obstacle row at the backbone point sigma.

    P' = L t and P'' = L^2 kappa n_left (t the unit tangent, n_left it turned by +90 degrees),
    and g' = grad g . P', g'' = P'^T H P' + grad g . P'' with the gradient and Hessian of the
    signed distance in the plane.
    """
    L = body.module_length(seg, q, sigma)
    phi = body.heading(seg, q, sigma)
    t = jnp.stack([jnp.cos(phi), jnp.sin(phi)])
    p = body.point(seg, q, sigma)

    def g(x):
        return _signed_distance(*row, x)

    d1 = L * t
    d2 = L**2 * body.curvature(seg, q, sigma) * jnp.stack([-t[1], t[0]])
    grad = jax.grad(g)(p)
    hess = jax.hessian(g)(p)
    return g(p), jnp.dot(grad, d1), d1 @ hess @ d1 + jnp.dot(grad, d2)


def _refine(seg, q, row, lo, hi, t0):
    """The smallest gap [m] of one obstacle on [lo, hi], from t0: safeguarded Newton on
    dg/dsigma.

    Keeps a bracket around the sign change of dg/dsigma and falls back to bisection whenever a
    Newton step leaves it or the gap is locally concave; returns (gap, sigma).
    """

    def step(_, state):
        a, b, t = state
        _, g1, g2 = _gap_derivatives(seg, q, row, t)
        a = jnp.where(g1 < 0, t, a)
        b = jnp.where(g1 < 0, b, t)
        newton = t - g1 / jnp.where(g2 > 0, g2, 1.0)
        inside = (g2 > 0) & (newton > a) & (newton < b)
        return a, b, jnp.where(inside, newton, 0.5 * (a + b))

    _, _, t = jax.lax.fori_loop(0, REFINE_STEPS, step, (lo, hi, t0))
    return _gap_derivatives(seg, q, row, t)[0], t


def min_gap(seg, q, obstacles: Obstacles, n_points: int = 1001):
    """The smallest gap [m] along the whole backbone, and where: (gap, sigma, obstacle index).

    The backbone is sampled at ``n_points`` equally spaced arc fractions; for each obstacle, its
    ``REFINE_CANDIDATES`` lowest sampled local minima (ends included) are refined within their
    neighbouring samples by :func:`_refine`. Returns (+inf, 0, 0) with no obstacles.
    """
    if not isinstance(n_points, int) or n_points < 2:
        raise ValueError(f"the dense check needs an integer n_points >= 2, got {n_points!r}")
    if obstacles.count == 0:
        return jnp.asarray(jnp.inf), jnp.asarray(0.0), jnp.asarray(0, dtype=jnp.int32)
    span = body.span(seg)  # an arm samples each of its M modules at n_points
    sig = jnp.linspace(0.0, span, span * (n_points - 1) + 1)
    pts = body.grid_points(seg, q, n_points - 1)  # at sig
    n_points = sig.shape[0]
    g = jax.vmap(lambda p: gaps(obstacles, p))(pts).T  # (k, n_points)
    padded = jnp.pad(g, ((0, 0), (1, 1)), constant_values=jnp.inf)
    is_min = (g <= padded[:, :-2]) & (g <= padded[:, 2:])
    n_cand = min(REFINE_CANDIDATES, n_points)
    _, idx = jax.lax.top_k(-jnp.where(is_min, g, jnp.inf), n_cand)  # (k, n_cand)
    lo = sig[jnp.maximum(idx - 1, 0)]
    hi = sig[jnp.minimum(idx + 1, n_points - 1)]

    def per_obstacle(row, lo_k, hi_k, idx_k):
        return jax.vmap(lambda a, b, i: _refine(seg, q, row, a, b, sig[i]))(lo_k, hi_k, idx_k)

    g_ref, s_ref = jax.vmap(per_obstacle)(_rows(obstacles), lo, hi, idx)
    sampled = jnp.argmin(g)
    k_s, i_s = jnp.divmod(sampled, n_points)
    refined = jnp.argmin(g_ref)
    k_r, c_r = jnp.divmod(refined, n_cand)
    use_ref = g_ref[k_r, c_r] < g[k_s, i_s]
    return (
        jnp.where(use_ref, g_ref[k_r, c_r], g[k_s, i_s]),
        jnp.where(use_ref, s_ref[k_r, c_r], sig[i_s]),
        jnp.where(use_ref, k_r, k_s).astype(jnp.int32),
    )


min_gap_jit = jit(min_gap, static_argnums=3)  # for checks on concrete shapes
