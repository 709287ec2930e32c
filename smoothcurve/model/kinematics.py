"""Kinematics of one segment for one configuration q = [alpha_1 .. alpha_n, L].

Public functions validate their input when it is concrete and then call jitted kernels;
the underscored kernels take validated arrays and are what other modules compose and vmap.
Lengths are in m, headings in rad, curvature in 1/m.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from .._core.jit import jit
from .._core.trig import sincos
from .basis import gauss_legendre01, heading_basis, legendre
from .segment import Segment

# --- kernels (one configuration, no checks) -------------------------------------------------
# _point and _heading (and _sincos, the arm's frames and points, an obstacle's signed distance)
# are jax.jit functions: the statics and the planner call them dozens of times, under vmap,
# jvp and grad, and JAX traces a jitted function (and each transformation of it) once per
# shape instead of at every call, which shortens the tracing of the statics kernel and of the
# planner markedly. XLA inlines the calls, so their results and their XLA compile time are
# those of plain functions.


@jax.jit
def heading_unchecked(seg: Segment, q, sigma):
    return _phase(q[:-1], heading_basis(seg.n_modes, sigma))


def _phase(alpha, b):
    """phi at the nodes, sum_k alpha_k b_k, spelled out: under vmap, XLA's CPU dot over so few
    terms is several times slower than these fused multiply-adds."""
    return sum(alpha[k] * b[k] for k in range(alpha.shape[0]))


def _moments(seg: Segment, q, sigma):
    """The Gauss–Legendre moments sigma sum_j w_j [1, b_1..b_n](sigma t_j) [cos, sin] phi_j.

    Returns (m_cos, m_sin), each (n+1,), dimensionless: P = L [m_cos[0], m_sin[0]],
    dP/dalpha_k = L [-m_sin[k], m_cos[k]] and dP/dL = [m_cos[0], m_sin[0]].
    """
    t, w = gauss_legendre01(seg.n_nodes)
    b = heading_basis(seg.n_modes, sigma * t)
    s, c = sincos(_phase(q[:-1], b))
    wb = sigma * jnp.concatenate([w[None], w * b])
    return wb @ c, wb @ s


def _jacobian_from_moments(q, m_cos, m_sin):
    L = q[-1]
    return jnp.stack(
        [
            jnp.concatenate([-L * m_sin[1:], m_cos[:1]]),
            jnp.concatenate([L * m_cos[1:], m_sin[:1]]),
        ]
    )


def _point_jacobian_closed(seg: Segment, q, sigma):
    """dP(sigma)/dq (2, n + 1) from the moments: one pass of first-order work (no nested AD)."""
    return _jacobian_from_moments(q, *_moments(seg, q, sigma))


def _curvature(seg: Segment, q, sigma):
    return jnp.tensordot(q[:-1], legendre(seg.n_modes, sigma), axes=1) / q[-1]


@jax.jit
def point_unchecked(seg: Segment, q, sigma):
    """P(sigma) = L * integral_0^sigma [cos phi, sin phi], by Gauss–Legendre on [0, sigma]."""
    t, w = gauss_legendre01(seg.n_nodes)
    sin_phi, cos_phi = sincos(heading_unchecked(seg, q, sigma * t))
    return q[-1] * sigma * jnp.stack([jnp.dot(w, cos_phi), jnp.dot(w, sin_phi)])


def tip_pose_unchecked(seg: Segment, q):
    p = point_unchecked(seg, q, 1.0)
    return jnp.stack([p[0], p[1], q[0]])


def _backbone(seg: Segment, q, sigmas):
    return jax.vmap(lambda s: point_unchecked(seg, q, s))(sigmas)


def panel_nodes(seg: Segment, n_panels: int) -> int:
    """Gauss nodes per panel of :func:`_grid_points`: the segment's rule spread over the panels,
    plus 5 (within 1e-12 L of :func:`_point` for n_modes <= 6, |alpha_k| <= 2 pi; tested)."""
    return 5 + -(-seg.n_nodes // n_panels)


def _grid_moments(seg: Segment, q, n_panels: int):
    """Cumulative composite-rule moments on the grid sigma_k = k / n_panels, k = 0..n_panels.

    Returns (m_cos, m_sin), each (n_panels + 1, n + 1), dimensionless: column 0 integrates
    [cos, sin] phi and column i >= 1 integrates b_i [cos, sin] phi over [0, sigma_k], so that
    P_k = L [m_cos[k, 0], m_sin[k, 0]] (the same layout as :func:`_moments`, a row a point).
    Only the segment's static fields (n_modes, n_nodes) are used.
    """
    t, w = gauss_legendre01(panel_nodes(seg, n_panels))
    sigma = (jnp.arange(n_panels)[:, None] + t[None, :]) / n_panels  # (n_panels, nodes)
    b = heading_basis(seg.n_modes, sigma)
    sin_phi, cos_phi = sincos(_phase(q[:-1], b))
    wb = jnp.concatenate([jnp.ones_like(b[:1]), b]) * (w / n_panels)  # (n + 1, n_panels, nodes)
    zero = jnp.zeros((1, seg.n_modes + 1), sin_phi.dtype)

    def cumulative(f):
        return jnp.concatenate([zero, jnp.cumsum(jnp.sum(wb * f, axis=-1).T, axis=0)])

    return cumulative(cos_phi), cumulative(sin_phi)


def _grid_points_plain(seg: Segment, q, n_panels: int):
    m_cos, m_sin = _grid_moments(seg, q, n_panels)
    return q[-1] * jnp.stack([m_cos[:, 0], m_sin[:, 0]], axis=-1)


def _grid_points(seg: Segment, q, n_panels: int):
    """Backbone points [m] at sigma = 0, 1/n_panels, ..., 1, shape (n_panels + 1, 2).

    Composite Gauss–Legendre: each panel's integral once, then a cumulative sum, so the whole
    grid costs n_panels * panel_nodes heading evaluations instead of one full rule a point. Its
    derivative in q comes from the same moments (one primal pass, then a (2, n + 1) Jacobian a
    point times the tangent), which under ``jacfwd`` of the planner's constraints is cheaper
    than pushing every tangent through the quadrature. The points depend on q and the static
    fields only. tests/test_model.py checks the derivative against autodiff of
    :func:`_grid_points_plain`.
    """
    return _grid_points_q(q, seg.n_modes, seg.n_nodes, n_panels)


@functools.partial(jax.custom_jvp, nondiff_argnums=(1, 2, 3))
def _grid_points_q(q, n_modes, n_nodes, n_panels):
    return _grid_points_plain(Segment(n_modes=n_modes, n_nodes=n_nodes), q, n_panels)


@_grid_points_q.defjvp
def _grid_points_jvp(n_modes, n_nodes, n_panels, primals, tangents):
    (q,), (q_dot,) = primals, tangents
    m_cos, m_sin = _grid_moments(Segment(n_modes=n_modes, n_nodes=n_nodes), q, n_panels)
    L = q[-1]
    d_L = jnp.stack([m_cos[:, 0], m_sin[:, 0]], axis=-1)  # (n_panels + 1, 2): the points / L
    d_alpha = L * jnp.stack([-m_sin[:, 1:], m_cos[:, 1:]], axis=1)  # (n_panels + 1, 2, n)
    return L * d_L, d_alpha @ q_dot[:-1] + d_L * q_dot[-1]


def _point_jacobian(seg: Segment, q, sigma):
    return jax.jacfwd(point_unchecked, argnums=1)(seg, q, sigma)


def _tip_jacobian(seg: Segment, q):
    return jax.jacfwd(tip_pose_unchecked, argnums=1)(seg, q)


_heading_jit = jit(heading_unchecked)
_curvature_jit = jit(_curvature)
_point_jit = jit(point_unchecked)
tip_pose_unchecked_jit = jit(tip_pose_unchecked)
backbone_jit = jit(_backbone)
_point_jacobian_jit = jit(_point_jacobian)
_tip_jacobian_jit = jit(_tip_jacobian)
