"""Circular obstacles: gaps, the contact normal, and the exact non-penetration check (model.md §5).

Lengths in m. A gap g = |P - P_o| - r is > 0 outside an obstacle and < 0 inside it.

The non-penetration check (:func:`min_gap`) samples the backbone densely, then refines each
obstacle's lowest sampled local minima of the gap by a safeguarded Newton search on dg/dsigma,
so that no penetration can hide between the samples. It resolves obstacles down to
``MIN_RADIUS_FRACTION * L0`` (refused below that by :func:`check_resolvable`): a circle that
small could pass between two samples of a 1001-point check unseen, and is below any real
arm's scale.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from . import _body as body
from ._validate import check_finite


@dataclasses.dataclass(frozen=True)
class Obstacles:
    """Circles in the plane of the arm (a pytree).

    Attributes:
        centers: (k, 2) centres [m].
        radii: (k,) radii [m], > 0.
    """

    centers: jax.Array
    radii: jax.Array

    @classmethod
    def from_list(cls, circles) -> Obstacles:
        """Build from ``[(center, radius), ...]`` or ``[{"center": .., "radius": ..}, ...]``."""
        centers, radii = [], []
        for i, circle in enumerate(circles):
            if isinstance(circle, dict):
                center, radius = circle["center"], circle["radius"]
            else:
                center, radius = circle
            center = np.asarray(center, dtype=float)
            if center.shape != (2,):
                raise ValueError(f"obstacle {i}: center must be [x, y] in m, got {center!r}")
            check_finite(f"obstacle {i} center", center)
            radius = float(radius)
            if not np.isfinite(radius) or radius <= 0.0:
                raise ValueError(f"obstacle {i}: radius must be finite and > 0 m, got {radius!r}")
            centers.append(center)
            radii.append(radius)
        return cls(jnp.asarray(np.reshape(centers, (-1, 2))), jnp.asarray(np.asarray(radii)))

    @property
    def count(self) -> int:
        return int(self.radii.shape[0])


jax.tree_util.register_dataclass(Obstacles, data_fields=["centers", "radii"], meta_fields=[])


def gaps(obstacles: Obstacles, p):
    """Gap [m] of point p (2,) to every obstacle, shape (k,)."""
    return jnp.linalg.norm(p[None, :] - obstacles.centers, axis=1) - obstacles.radii


def nearest(obstacles: Obstacles, p):
    """(gap [m], outward unit normal (2,), index) of the obstacle nearest to point p."""
    g = gaps(obstacles, p)
    j = jnp.argmin(g)
    diff = p - obstacles.centers[j]
    return g[j], diff / jnp.linalg.norm(diff), j


MIN_RADIUS_FRACTION = 1.0 / 500.0  # smallest obstacle radius the checks resolve, in L0
REFINE_CANDIDATES = 3  # sampled local minima refined per obstacle
REFINE_STEPS = 24  # safeguarded Newton steps per candidate (bisection alone: 2h / 2^24)


def check_resolvable(obstacles: Obstacles, L0: float) -> None:
    """Refuse obstacles smaller than ``MIN_RADIUS_FRACTION * L0`` [m] (see the module doc)."""
    smallest = MIN_RADIUS_FRACTION * float(L0)
    for i, r in enumerate(np.asarray(obstacles.radii)):
        if r < smallest:
            raise ValueError(
                f"obstacle {i}: radius {r:.3g} m is below L0/500 = {smallest:.3g} m, the smallest "
                "obstacle the model and its non-penetration check resolve"
            )


def check_base_outside(obstacles: Obstacles) -> None:
    """Refuse an obstacle that contains the base of the arm (the origin)."""
    if obstacles.count == 0:
        return
    for i, g in enumerate(np.asarray(gaps(obstacles, jnp.zeros(2)))):
        if g <= 0:
            raise ValueError(f"obstacle {i} contains the base of the arm (gap {g:.3g} m)")


def _gap_derivatives(seg, q, center, radius, sigma):
    """(g [m], dg/dsigma [m], d2g/dsigma2 [m]) of one circle at the backbone point sigma.

    Closed form: P' = L t and P'' = L^2 kappa n_left, with t the unit tangent and n_left the
    tangent turned by +90 degrees.
    """
    L = body.module_length(seg, q, sigma)
    phi = body.heading(seg, q, sigma)
    t = jnp.stack([jnp.cos(phi), jnp.sin(phi)])
    d = body.point(seg, q, sigma) - center
    rho = jnp.linalg.norm(d)
    d1 = L * t
    d2 = L**2 * body.curvature(seg, q, sigma) * jnp.stack([-t[1], t[0]])
    g1 = jnp.dot(d, d1) / rho
    g2 = (jnp.dot(d1, d1) + jnp.dot(d, d2)) / rho - g1**2 / rho
    return rho - radius, g1, g2


def _refine(seg, q, center, radius, lo, hi, t0):
    """The smallest gap [m] of one circle on [lo, hi], from t0: safeguarded Newton on dg/dsigma.

    Keeps a bracket around the sign change of dg/dsigma and falls back to bisection whenever a
    Newton step leaves it or the gap is locally concave; returns (gap, sigma).
    """

    def body(_, state):
        a, b, t = state
        _, g1, g2 = _gap_derivatives(seg, q, center, radius, t)
        a = jnp.where(g1 < 0, t, a)
        b = jnp.where(g1 < 0, b, t)
        newton = t - g1 / jnp.where(g2 > 0, g2, 1.0)
        inside = (g2 > 0) & (newton > a) & (newton < b)
        return a, b, jnp.where(inside, newton, 0.5 * (a + b))

    _, _, t = jax.lax.fori_loop(0, REFINE_STEPS, body, (lo, hi, t0))
    return _gap_derivatives(seg, q, center, radius, t)[0], t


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

    def per_obstacle(center, radius, lo_k, hi_k, idx_k):
        return jax.vmap(lambda a, b, i: _refine(seg, q, center, radius, a, b, sig[i]))(
            lo_k, hi_k, idx_k
        )

    g_ref, s_ref = jax.vmap(per_obstacle)(obstacles.centers, obstacles.radii, lo, hi, idx)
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
