"""Circular obstacles: gaps, the contact normal, and the dense non-penetration check (model.md §5).

Lengths in m. A gap g = |P - P_o| - r is > 0 outside an obstacle and < 0 inside it.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ._kinematics import _grid_points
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


def dense_min_gap(seg, q, obstacles: Obstacles, n_points: int = 1001):
    """Smallest gap [m] over n_points equally spaced backbone points and all obstacles.

    This is the check every candidate must pass; it returns +inf with no obstacles.
    """
    if not isinstance(n_points, int) or n_points < 2:
        raise ValueError(f"the dense check needs an integer n_points >= 2, got {n_points!r}")
    if obstacles.count == 0:
        return jnp.asarray(jnp.inf)
    pts = _grid_points(seg, q, n_points - 1)  # sigma = linspace(0, 1, n_points)
    return jnp.min(jax.vmap(lambda p: gaps(obstacles, p))(pts))
