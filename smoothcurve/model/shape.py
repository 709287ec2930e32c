"""One interface over the shapes of both curvature models.

A shape is a body in one :class:`~smoothcurve._core.names.Model`: the global model's modes q,
one polynomial per module (:class:`ModesShape`), or the contact-adapted model's
:class:`~smoothcurve.model.pieces.Pieces` (:class:`PiecesShape`). Both reduce to an arm chain
of Legendre polynomials (:meth:`Shape.chain`: the body itself, or the pieces as an arm), so
every point, heading and tip pose below is the chain's, defined once in
:mod:`smoothcurve.model.body`. Statics, plans, trajectories, their JSON and their figures use
only this interface, whichever model answered (:func:`shape_of`).

Lengths in m, angles in rad. Numpy in, numpy out.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._core.jit import jit
from .._core.names import Model
from . import body, chain
from . import pieces as _pieces

_points = jit(body.points)
_point_heading = jit(lambda b, q, s: (body.point(b, q, s), body.heading(b, q, s)))


class Shape(Protocol):
    """The shape of a body in one curvature model."""

    model: Model

    def chain(self) -> tuple:
        """(a Segment or an Arm, its q or Q): the shape as a chain of Legendre polynomials."""

    def backbone(self, n_per_module: int) -> np.ndarray:
        """(M, n_per_module, 2) points [m], each module's equally spaced in arc fraction."""

    def pose(self, module: int, sigma: float) -> tuple[np.ndarray, float]:
        """(point [m], heading [rad]) at arc fraction ``sigma`` of ``module``."""

    def module_tips(self) -> np.ndarray:
        """(M, 3) each module's tip pose [m, m, rad]."""

    def global_q(self) -> np.ndarray:
        """The global modes and lengths nearest the shape: q (n + 1,) or Q (M, n + 1)."""

    def module_json(self, j: int) -> dict:
        """Module j's shape keys in the JSON (docs/json.md)."""

    def module_lines(self, j: int, name: str) -> list[str]:
        """Module j's shape in the summary's lines, each starting with ``name``."""


@dataclasses.dataclass(frozen=True)
class ModesShape:
    """A shape of the global model: q (n + 1,) of a segment or Q (M, n + 1) of an arm."""

    body: object
    q: np.ndarray
    model = Model.GLOBAL

    def chain(self) -> tuple:
        return self.body, np.asarray(self.q, dtype=float)

    def backbone(self, n_per_module: int) -> np.ndarray:
        M = body.n_modules(self.body)
        sig = np.linspace(0.0, 1.0, n_per_module)
        s = np.concatenate([j + sig for j in range(M)])
        pts = _points(self.body, jnp.asarray(self.q, dtype=float), jnp.asarray(s))
        return np.asarray(pts).reshape(M, n_per_module, 2)

    def pose(self, module: int, sigma: float) -> tuple[np.ndarray, float]:
        s = module + sigma if body.is_arm(self.body) else sigma
        p, phi = _point_heading(self.body, jnp.asarray(self.q, dtype=float), s)
        return np.asarray(p), float(phi)

    def module_tips(self) -> np.ndarray:
        b, q = self.chain()
        if not body.is_arm(b):
            return np.asarray(_cache.call(body.tip_pose, b, q))[None]
        _, _, p_tip, theta_tip = _cache.call(chain._frames, b, q)
        return np.column_stack([np.asarray(p_tip), np.asarray(theta_tip)])

    def global_q(self) -> np.ndarray:
        return np.asarray(self.q, dtype=float)

    def _rows(self) -> np.ndarray:
        return np.atleast_2d(np.asarray(self.q, dtype=float))

    def module_json(self, j: int) -> dict:
        return {"q": [float(v) for v in self._rows()[j]]}

    def module_lines(self, j: int, name: str) -> list[str]:
        return [f"{name}q: [" + ", ".join(f"{v:.6g}" for v in self._rows()[j]) + "]"]


@dataclasses.dataclass(frozen=True)
class PiecesShape:
    """A shape of the contact-adapted model: the body's :class:`Pieces`."""

    body: object
    pieces: _pieces.Pieces
    model = Model.CONTACT_ADAPTED

    def chain(self) -> tuple:
        return _pieces.piece_arm(self.body, self.pieces.module), self.pieces.Q

    def backbone(self, n_per_module: int) -> np.ndarray:
        return _pieces.points(self.body, self.pieces, n_per_module)

    def pose(self, module: int, sigma: float) -> tuple[np.ndarray, float]:
        return _pieces.break_pose(self.body, self.pieces, module, sigma)

    def module_tips(self) -> np.ndarray:
        return _pieces.module_tips(self.body, self.pieces)

    def global_q(self) -> np.ndarray:
        return self.pieces.global_q(self.body)

    def module_json(self, j: int) -> dict:
        p = self.pieces
        return {
            "pieces": p.to_json(body.n_modules(self.body))[j],
            "length": float(np.sum(p.length[p.module == j])),
        }

    def module_lines(self, j: int, name: str) -> list[str]:
        p = self.pieces
        return [
            f"{name}piece sigma [{p.sigma[i, 0]:.4f}, {p.sigma[i, 1]:.4f}]: modes ["
            + ", ".join(f"{v:.6g}" for v in p.alpha[i])
            + f"] rad, length {p.length[i]:.6g} m"
            for i in np.flatnonzero(p.module == j)
        ]


def shape_of(b, q=None, pieces: _pieces.Pieces | None = None) -> Shape:
    """The shape of body ``b``: its ``pieces`` (contact-adapted) where given, else its global
    modes ``q``."""
    if pieces is not None:
        return PiecesShape(b, pieces)
    if q is None:
        raise ValueError("a shape needs its global modes q or its contact-adapted pieces")
    return ModesShape(b, q)
