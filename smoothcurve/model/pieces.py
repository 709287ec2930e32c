"""The contact-adapted shape: each module split at its contacts into pieces (model.md §11).

A concentrated contact force makes the bending moment's slope jump at the contact, so the exact
curvature has a kink there, which one Legendre polynomial over the whole module meets only
slowly. Module j with contacts at arc fractions c_1 < ... < c_K is split at them into K + 1
pieces, [0, c_1], ..., [c_K, 1]; each piece has its own n_modes + PIECE_EXTRA_MODES
shifted-Legendre modes over its own arc (:func:`piece_modes`), and the curvature is continuous
at every break (:func:`continuity`; only its slope jumps).

The pieces are an arm chain (:mod:`smoothcurve.model.chain`) whose piece p has length
l_p = L_j (hi_p - lo_p) and module j's EI and d (:func:`piece_arm`), so every point, heading
and tip pose of a contact-adapted shape is the chain's. This module holds that geometry; the
contact-adapted equilibrium and its solves are :mod:`smoothcurve.contact.adapted`.

Lengths in m, angles in rad.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._core.validate import is_concrete
from . import body, chain
from .arm import Arm
from .basis import gauss_legendre01, legendre

PIECE_EXTRA_MODES = 2  # see piece_modes


@dataclasses.dataclass(frozen=True)
class Pieces:
    """The contact-adapted shape of a body (numpy arrays, base to tip).

    Attributes:
        module: (P,) the module of each piece (0-based).
        sigma: (P, 2) each piece's [start, end] arc fraction of its module.
        alpha: (P, n) each piece's modes over its own arc [rad].
        length: (P,) each piece's length [m].
    """

    module: np.ndarray
    sigma: np.ndarray
    alpha: np.ndarray
    length: np.ndarray

    def to_json(self, n_modules: int) -> list:
        """For each module, its pieces as {"sigma": [start, end] (arc fractions of the module),
        "modes": [alpha_1 .. alpha_n] (rad), "length": the piece's length (m)}."""
        return [
            [
                {
                    "sigma": [float(v) for v in self.sigma[p]],
                    "modes": [float(v) for v in self.alpha[p]],
                    "length": float(self.length[p]),
                }
                for p in np.flatnonzero(self.module == j)
            ]
            for j in range(n_modules)
        ]

    @property
    def Q(self) -> np.ndarray:
        """The pieces as the rows [alpha_1 .. alpha_n, l] of their arm chain, (P, n + 1)."""
        return np.column_stack([self.alpha, self.length])

    def global_q(self, b) -> np.ndarray:
        """Each module's global modes nearest the pieces' curvature (L2 projection, alpha_1
        the module's exact turn) and its length: q (n + 1,) of a segment, Q (M, n + 1) of an
        arm."""
        M = body.n_modules(b)
        Q = global_modes(self.alpha, self.sigma[:, 0], self.sigma[:, 1], self.module, M,
                         b.n_modes)  # fmt: skip
        L = np.bincount(self.module, weights=self.length, minlength=M)
        q = np.column_stack([Q, L])
        return q if body.is_arm(b) else q[0]


def layout(modules) -> tuple:
    """The static layout: the module of each break, base to tip (a sorted tuple of ints)."""
    return tuple(int(m) for m in modules)


def structure(n_modules: int, modules: tuple):
    """The layout's arrays (owner (P,), ends (K,)), int32: each piece's module, and the piece
    that ends at each break. The kernels take them as arrays, not as a static layout, so that
    one compiled program serves every layout of K breaks on M modules (an arm's plan is then
    compiled before its contacts are known)."""
    counts = np.bincount(np.asarray(modules, dtype=int), minlength=n_modules) + 1
    owner = np.repeat(np.arange(n_modules, dtype=np.int32), counts)
    ends = np.asarray([m + i for i, m in enumerate(modules)], dtype=np.int32)
    return owner, ends


def arcs(n_modules: int, modules, c):
    """Each piece's (module, start, end arc fraction) for breaks of ``modules`` at ``c``."""
    owner, ends = structure(n_modules, modules)
    lo, hi = np.zeros(owner.shape[0]), np.ones(owner.shape[0])
    lo[ends + 1], hi[ends] = c, c
    return owner, lo, hi


def _module_params(b):
    params = tuple(getattr(b, f) for f in ("EI", "k_axial", "L0", "d"))
    if is_concrete(params):  # numpy: no eager JAX operations (each one a small program)
        return tuple(np.atleast_1d(np.asarray(v)) for v in params)
    return tuple(jnp.atleast_1d(v) for v in params)


def piece_arm(b, owner):
    """The pieces as an :class:`Arm` with the modules' EI and d (L0, k_axial unused)."""
    EI, k, L0, d = (v[owner] for v in _module_params(b))
    return Arm(EI=EI, k_axial=k, L0=L0, d=d, n_modes=piece_modes(b))


def piece_modes(b) -> int:
    """Modes per piece: the body's n_modes + PIECE_EXTRA_MODES, the fewest that hold a planted
    equilibrium close to the exact rod (benchmarks/fidelity.py)."""
    return b.n_modes + PIECE_EXTRA_MODES


def continuity(n: int, Q, ends):
    """kappa at each break from the left minus from the right [1/m], (K,)."""
    left = Q[ends, :-1] @ np.ones(n) / Q[ends, -1]
    right = Q[ends + 1, :-1] @ ((-1.0) ** np.arange(n)) / Q[ends + 1, -1]
    return left - right


def projected_modes(n: int, alpha_global, lo, hi):
    """Each piece's n modes that reproduce the global curvature (of alpha_global's n_g <= n
    modes) on its arc, (P, n): exact, since a polynomial restricted to a sub-interval keeps its
    degree.

    alpha_p,k = (2k - 1) (hi - lo) sum_i alpha_i int_0^1 P~_{i-1}(lo + (hi - lo) t) P~_{k-1}(t) dt
    """
    n_g = alpha_global.shape[1]
    t, w = gauss_legendre01(max(n, n_g) + 2)
    local = legendre(n, t)  # (n, nodes)
    sig = lo[:, None] + (hi - lo)[:, None] * t[None, :]  # (P, nodes)
    glob = jnp.einsum("pi,ipt->pt", alpha_global, legendre(n_g, sig))  # kappa L_j, (P, nodes)
    k = 2.0 * np.arange(1, n + 1) - 1.0
    return k * (hi - lo)[:, None] * jnp.einsum("pt,kt,t->pk", glob, local, w)


def _shifted(m: int, x):
    """The first m shifted Legendre polynomials at x, (m, len(x)). Numpy."""
    return np.polynomial.legendre.legvander(2.0 * x - 1.0, m - 1).T


def global_modes(pieces_alpha, lo, hi, owner, n_modules: int, n: int):
    """The n global modes nearest the pieces' curvature (L2 projection per module), (M, n):
    alpha_1 is each module's exact turn. Numpy."""
    n_p = pieces_alpha.shape[1]
    t, w = gauss_legendre01(n + n_p + 2)
    out = np.zeros((n_modules, n))
    k = 2.0 * np.arange(1, n + 1) - 1.0
    for p in range(pieces_alpha.shape[0]):
        width = hi[p] - lo[p]
        sig = lo[p] + width * t
        kappa_L = (pieces_alpha[p] @ _shifted(n_p, t)) / width  # kappa L_j
        out[owner[p]] += k * width * (_shifted(n, sig) * kappa_L * w).sum(axis=1)
    return out


def merged_modes(n_modules: int, modules, c, alpha, kept_modules, kept_c):
    """The modes (P', n) of the pieces of the layout (``kept_modules``, ``kept_c``), a coarser
    one (breaks dropped) than (``modules``, ``c``) with modes ``alpha`` (P, n): on each merged
    piece the modes nearest the old pieces' curvature (an L2 projection; curvature times module
    length is kept). Numpy."""
    owner, lo, hi = arcs(n_modules, modules, c)
    new_owner, new_lo, new_hi = arcs(n_modules, kept_modules, kept_c)
    n = alpha.shape[1]
    t, w = gauss_legendre01(4 * n + 8)  # the merged curvature has a kink: many nodes
    k = 2.0 * np.arange(1, n + 1) - 1.0
    new_alpha = np.zeros((new_owner.shape[0], n))
    for p in range(new_owner.shape[0]):
        width = new_hi[p] - new_lo[p]
        sig = new_lo[p] + width * t
        mine = np.flatnonzero(owner == new_owner[p])
        old = mine[np.clip(np.searchsorted(hi[mine], sig, side="left"), 0, mine.size - 1)]
        tau = (sig - lo[old]) / (hi[old] - lo[old])
        kappa_L = np.einsum("kt,tk->t", _shifted(n, tau), alpha[old]) / (hi[old] - lo[old])
        new_alpha[p] = k * width * (_shifted(n, t) * (kappa_L * w)[None, :]).sum(axis=1)
    return new_alpha


def break_pose(b, pieces: Pieces, module: int, sigma: float):
    """(point [m], heading [rad]) of the pieces' backbone at the break nearest arc fraction
    ``sigma`` of ``module`` (where a contact sits). Numpy."""
    arm = piece_arm(b, pieces.module)
    p_base, theta_base, _, _ = chain._frames_jit(arm, jnp.asarray(pieces.Q))
    idx = np.flatnonzero(pieces.module == module)
    p = idx[np.argmin(np.abs(pieces.sigma[idx, 0] - sigma))]
    return np.asarray(p_base[p]), float(theta_base[p])


def points(b, pieces: Pieces, n_per_module: int):
    """Backbone points [m] of the pieces, n_per_module per module equally spaced in arc
    fraction: (M, n_per_module, 2). Numpy."""
    M = body.n_modules(b)
    arm = piece_arm(b, pieces.module)
    sig = np.linspace(0.0, 1.0, n_per_module)
    s = []
    for j in range(M):
        idx = np.flatnonzero(pieces.module == j)
        lo, hi = pieces.sigma[idx, 0], pieces.sigma[idx, 1]
        p = np.clip(np.searchsorted(hi, sig, side="left"), 0, idx.size - 1)
        s.append(idx[p] + (sig - lo[p]) / (hi[p] - lo[p]))
    pts = chain._points_jit(arm, jnp.asarray(pieces.Q), jnp.asarray(np.concatenate(s)))
    return np.asarray(pts).reshape(M, n_per_module, 2)


def module_tips(b, pieces: Pieces) -> np.ndarray:
    """Each module's tip pose [m, m, rad] (the end of its last piece): (M, 3). Numpy."""
    arm = piece_arm(b, pieces.module)
    _, _, p_tip, theta_tip = _cache.call(chain._frames, arm, pieces.Q)
    last = [int(np.flatnonzero(pieces.module == j)[-1]) for j in range(body.n_modules(b))]
    return np.column_stack([np.asarray(p_tip), np.asarray(theta_tip)])[last]
