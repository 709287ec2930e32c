"""Closed-form derivatives of one segment: the report's Appendix C, corrected and for n modes.

Configuration q = [alpha_1 .. alpha_n, L] (alpha in rad, L in m), arc fraction sigma = s/L,
heading phi(sigma) = sum_k alpha_k b_k(sigma) with b_k = integral_0^sigma P~_{k-1} (model.md §1),
and Lagrangian  Lag = -V,  V = EI/(2L) sum_k alpha_k^2/(2k-1) + k_axial/2 (L - L0)^2  (§2).

Every function here takes ONE configuration. The public functions validate their input like
the rest of smoothcurve and then call jitted kernels; they also work under ``jax.jit`` and
``jax.vmap``, where only shapes are checked (see ``benchmarks/kinematics.py``). Position
derivatives use exactly the Gauss–Legendre rule of :func:`smoothcurve.point` (``seg.n_nodes``
nodes on [0, sigma]), so they are the exact derivatives of the computed positions, not of the
exact integral, and agree with autodiff to rounding.

Corrections to the report's Appendix C (C.2 and C.3):

* dLag/dalpha_k = -EI alpha_k / ((2k - 1) L). The report prints dLag/dalpha_2 = -EI/L, without
  the alpha_2 / 3.
* d^2Lag/dL^2 = -EI/L^3 sum_k alpha_k^2/(2k-1) - k_axial. The report prints EI/(4 L^3).
* d^2Lag/(dalpha_k dL) = EI alpha_k / ((2k - 1) L^2). The report prints alpha_2/(2 L^2) for
  k = 2 (its alpha_3/(5 L^2) is right).
* The axial stiffness is k_axial [N/m] where the report writes E A_eff (model.md §2).
* d^2phi/(dalpha_3 dL) at fixed s is -s/L^2 + 6 s^2/L^3 - 6 s^3/L^4. The report prints
  2 s^2/L^3 for the middle term and labels the line alpha_2. Its total dphi/dL is right.
* The report's Leibniz forms (its eqs. 4-5) for dx_c/dL and dy_c/dL are right and equal P/L
  (model.md §1). This module uses P/L, which is cheaper and exact for the quadrature.

Units: dphi/dalpha [rad/rad], dphi/dL [rad/m], dP/dalpha [m/rad], dP/dL [m/m],
dLag/dalpha [N m], dLag/dL [N]. Lag's Hessian is in N m (alpha-alpha), N (alpha-L) and N/m (L-L).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit
from .._core.trig import sincos
from .._core.validate import check_q, check_sigma
from . import chain as _chain
from .arm import Arm
from .basis import bending_weights, gauss_legendre01, heading_basis
from .energy import _actuation, _check_forces, _equilibrium_residual, _potential_energy
from .kinematics import (
    _curvature,
    _jacobian_from_moments,
    _moments,
    _phase,
    _point_jacobian,
    _point_jacobian_closed,
    _tip_jacobian,
    heading_unchecked,
    point_unchecked,
    tip_pose_unchecked,
)
from .segment import Segment

__all__ = [
    "dheading_dalpha",
    "dheading_dL",
    "dpoint_dalpha",
    "dpoint_dL",
    "point_jacobian",
    "tip_jacobian",
    "tip_pose_and_jacobian",
    "dlagrangian_dq",
    "lagrangian_hessian",
    "gradient_check",
]

# --- kernels (one configuration, no checks) -------------------------------------------------


def _dheading_dalpha(seg: Segment, q, sigma):
    return heading_basis(seg.n_modes, sigma)


def _dheading_dL(seg: Segment, q, sigma):
    # phi(q, s) = sum_k alpha_k b_k(s/L), so at fixed s: -(s/L^2) sum_k alpha_k P~_{k-1}(s/L).
    return -sigma * _curvature(seg, q, sigma)


_point_jacobian_analytic = _point_jacobian_closed  # the kernel the equilibrium residual uses


def _dpoint_dalpha(seg: Segment, q, sigma):
    return _point_jacobian_analytic(seg, q, sigma)[:, :-1]


def _dpoint_dL(seg: Segment, q, sigma):
    m_cos, m_sin = _moments(seg, q, sigma)
    return jnp.stack([m_cos[0], m_sin[0]])


@functools.cache
def _tip_rule(n_modes: int, n_nodes: int):
    """The constant tip quadrature: b_k at the nodes (n, m) and the weights [w; w b] (n+1, m)."""
    t, w = gauss_legendre01(n_nodes)
    with jax.ensure_compile_time_eval():
        b = np.asarray(heading_basis(n_modes, t))
    return b, np.concatenate([w[None], w * b])


def _tip_pose_and_jacobian(seg: Segment, q):
    """The fused tip kernel: one sin/cos per node feeds the pose and all of its Jacobian."""
    b, wb = _tip_rule(seg.n_modes, seg.n_nodes)
    s, c = sincos(_phase(q[:-1], b))
    m_cos, m_sin = wb @ c, wb @ s
    L = q[-1]
    pose = jnp.stack([L * m_cos[0], L * m_sin[0], q[0]])
    # d(tip heading)/dq = d(alpha_1)/dq = e_1: b_k(1) = 0 for k >= 2, and no L dependence.
    heading_row = jnp.zeros(seg.n_modes + 1).at[0].set(1.0)
    jac = jnp.concatenate([_jacobian_from_moments(q, m_cos, m_sin), heading_row[None]])
    return pose, jac


def _tip_jacobian_analytic(seg: Segment, q):
    return _tip_pose_and_jacobian(seg, q)[1]


def _dlagrangian_dq(seg: Segment, q):
    alpha, L = q[:-1], q[-1]
    wa = bending_weights(seg.n_modes) * alpha
    d_alpha = -seg.EI / L * wa
    d_L = seg.EI / (2.0 * L**2) * jnp.dot(wa, alpha) - seg.k_axial * (L - seg.L0)
    return jnp.concatenate([d_alpha, d_L[None]])


def _lagrangian_hessian(seg: Segment, q):
    alpha, L = q[:-1], q[-1]
    weights = bending_weights(seg.n_modes)
    wa = weights * alpha
    aa = jnp.diag(-seg.EI / L * weights)
    al = seg.EI / L**2 * wa
    ll = -seg.EI / L**3 * jnp.dot(wa, alpha) - seg.k_axial
    top = jnp.concatenate([aa, al[:, None]], axis=1)
    bottom = jnp.concatenate([al, ll[None]])[None]
    return jnp.concatenate([top, bottom])


_dheading_dalpha_jit = jit(_dheading_dalpha)
_dheading_dL_jit = jit(_dheading_dL)
_dpoint_dalpha_jit = jit(_dpoint_dalpha)
_dpoint_dL_jit = jit(_dpoint_dL)
_point_jacobian_jit = jit(_point_jacobian_analytic)
_tip_jacobian_jit = jit(_tip_jacobian_analytic)
_tip_pose_and_jacobian_jit = jit(_tip_pose_and_jacobian)
_dlagrangian_dq_jit = jit(_dlagrangian_dq)
_lagrangian_hessian_jit = jit(_lagrangian_hessian)


# --- public API -------------------------------------------------------------------------------


def _scalar_sigma(name: str, sigma):
    sigma = check_sigma(sigma)
    if sigma.ndim != 0:
        raise ValueError(f"{name} takes a scalar sigma, got shape {sigma.shape}")
    return sigma


def dheading_dalpha(seg: Segment, q, sigma):
    """dphi(sigma)/dalpha_k = b_k(sigma) [rad/rad], shape (n_modes,) + sigma.shape.

    Independent of q (phi is linear in alpha) and the same at fixed sigma and at fixed s.
    sigma is an arc fraction in [0, 1], a scalar or an array.
    """
    return _dheading_dalpha_jit(seg, check_q(seg, q), check_sigma(sigma))


def dheading_dL(seg: Segment, q, sigma):
    """dphi/dL [rad/m] at fixed arc length s = sigma L (the report's convention), shape sigma.shape.

    dphi/dL|_s = -(sigma/L) sum_k alpha_k P~_{k-1}(sigma) = -sigma kappa(sigma). At fixed sigma
    the heading does not depend on L at all, so that derivative is 0; it is the one that
    :func:`tip_jacobian` and :func:`smoothcurve.tip_jacobian` use for the tip heading.
    """
    return _dheading_dL_jit(seg, check_q(seg, q), check_sigma(sigma))


def dpoint_dalpha(seg: Segment, q, sigma):
    """dP(sigma)/dalpha [m/rad], shape (2, n_modes), for a scalar arc fraction sigma.

    dP/dalpha_k = L integral_0^sigma [-sin phi, cos phi] b_k dsigma', by the Gauss–Legendre rule
    of :func:`smoothcurve.point` (``seg.n_nodes`` nodes on [0, sigma]).
    """
    return _dpoint_dalpha_jit(seg, check_q(seg, q), _scalar_sigma("dpoint_dalpha", sigma))


def dpoint_dL(seg: Segment, q, sigma):
    """dP(sigma)/dL = P(sigma)/L [m/m], shape (2,), at fixed arc fraction sigma (a scalar).

    Equal to the report's Leibniz form (its eqs. 4-5),
    sigma [cos phi(sigma), sin phi(sigma)] + integral_0^{sigma L} [-sin phi, cos phi] dphi/dL|_s ds.
    """
    return _dpoint_dL_jit(seg, check_q(seg, q), _scalar_sigma("dpoint_dL", sigma))


def point_jacobian(seg: Segment, q, sigma):
    """dP(sigma)/dq in closed form, shape (2, n_modes + 1) [m/rad | m/m]; sigma a scalar.

    Columns: :func:`dpoint_dalpha`, then :func:`dpoint_dL`. Equals the autodiff
    :func:`smoothcurve.point_jacobian` to rounding.
    """
    return _point_jacobian_jit(seg, check_q(seg, q), _scalar_sigma("point_jacobian", sigma))


def tip_jacobian(seg: Segment, q):
    """d[x (m), y (m), heading (rad)]_tip / dq in closed form, shape (3, n_modes + 1).

    Rows x and y are :func:`point_jacobian` at sigma = 1; the heading row is e_1 because the tip
    heading is exactly alpha_1.
    """
    return _tip_jacobian_jit(seg, check_q(seg, q))


def tip_pose_and_jacobian(seg: Segment, q):
    """(tip pose (3,), tip Jacobian (3, n_modes + 1)) from one fused kernel.

    The pose is [x (m), y (m), heading (rad)] as in :func:`smoothcurve.tip_pose`; the Jacobian is
    :func:`tip_jacobian`. One sin/cos per quadrature node serves both, which makes this the fast
    path for batches. It works under ``jax.vmap``; for batches of 1e5 and more, map it over
    slices so that the (batch x nodes) intermediates stay in cache (faster on a CPU; see
    ``benchmarks/kinematics.py``)::

        fast = jit(lambda qs: jax.lax.map(
            lambda q: tip_pose_and_jacobian(seg, q), qs, batch_size=8192))
        poses, jacobians = fast(qs)  # (N, 3), (N, 3, n_modes + 1)
    """
    return _tip_pose_and_jacobian_jit(seg, check_q(seg, q))


def dlagrangian_dq(seg: Segment, q):
    """dLag/dq for Lag = -V, shape (n_modes + 1,): [N m] for the alpha rows, [N] for L.

    dLag/dalpha_k = -EI alpha_k / ((2k - 1) L);
    dLag/dL = EI/(2 L^2) sum_k alpha_k^2/(2k - 1) - k_axial (L - L0).
    """
    return _dlagrangian_dq_jit(seg, check_q(seg, q))


def lagrangian_hessian(seg: Segment, q):
    """d^2Lag/dq^2 for Lag = -V in closed form, symmetric, shape (n_modes + 1, n_modes + 1).

    d^2Lag/dalpha_j dalpha_k = -delta_jk EI / ((2k - 1) L)  [N m];
    d^2Lag/dalpha_k dL = EI alpha_k / ((2k - 1) L^2)  [N]  (report: alpha_2/(2 L^2), wrong);
    d^2Lag/dL^2 = -EI/L^3 sum_k alpha_k^2/(2k - 1) - k_axial  [N/m]  (report: EI/(4 L^3), wrong).
    """
    return _lagrangian_hessian_jit(seg, check_q(seg, q))


# --- gradient check -------------------------------------------------------------------------


def _lagrangian(seg: Segment, q):
    return -_potential_energy(seg, q)


def _heading_at_fixed_s(seg: Segment, q, s):
    return heading_unchecked(seg, q, s / q[-1])


def _central_jacobian(f, q, h):
    """Central differences of f: R^(n+1) -> R^p at q with steps h (n+1,): shape (p, n+1)."""
    eye = jnp.diag(h)
    rows = jax.vmap(lambda e: (f(q + e) - f(q - e)) / (2.0 * jnp.sum(e)))(eye)
    return jnp.moveaxis(rows, 0, -1)


def _central_hessian(f, q, h):
    """Second central differences of a scalar f from function values only: (n+1, n+1)."""
    eye = jnp.diag(h)

    def entry(ei, ej):
        return (f(q + ei + ej) - f(q + ei - ej) - f(q - ei + ej) + f(q - ei - ej)) / (
            4.0 * jnp.sum(ei) * jnp.sum(ej)
        )

    return jax.vmap(lambda ei: jax.vmap(lambda ej: entry(ei, ej))(eye))(eye)


@jit
def _references(seg: Segment, q, sigma, forces, h, h2):
    """Autodiff and central-difference versions of every closed form, one compiled call."""
    s = sigma * q[-1]
    fixed_s = functools.partial(_heading_at_fixed_s, seg, s=s)
    point = functools.partial(point_unchecked, seg, sigma=sigma)
    tip = functools.partial(tip_pose_unchecked, seg)
    lag = functools.partial(_lagrangian, seg)
    empty = jnp.zeros((0,)), jnp.zeros((0,)), jnp.zeros((0,)), jnp.zeros((0, 2))

    def residual(q):
        return _equilibrium_residual(seg, q, forces, *empty)

    def residual_fd(q):
        # The same residual from finite differences of V and of the tip position.
        n_a, m_a = _actuation(seg, forces)
        r = _central_jacobian(lambda p: lag(p)[None], q, h)[0, :-1].at[0].add(m_a)
        if seg.follower_force:
            jac = _central_jacobian(tip, q, h)
            tangent = jnp.stack([jnp.cos(q[0]), jnp.sin(q[0])])
            r = r + n_a * (jac[:2, :-1].T @ tangent)
        return r

    dphi_ad = jax.grad(fixed_s)(q)
    dphi_fd = _central_jacobian(lambda p: fixed_s(p)[None], q, h)[0]
    return {
        "heading": (dphi_ad, dphi_fd),
        "point_jacobian": (_point_jacobian(seg, q, sigma), _central_jacobian(point, q, h)),
        "tip_jacobian": (_tip_jacobian(seg, q), _central_jacobian(tip, q, h)),
        "dlagrangian_dq": (jax.grad(lag)(q), _central_jacobian(lambda p: lag(p)[None], q, h)[0]),
        "lagrangian_hessian": (jax.hessian(lag)(q), _central_hessian(lag, q, h2)),
        "equilibrium": (residual(q), residual_fd(q)),
    }


def gradient_check(seg: Segment, q, sigma=0.5, forces=None, step: float = 1e-6):
    """Compare every closed form here with autodiff and with central finite differences.

    Args:
        seg: the segment, or an :class:`~smoothcurve.Arm` (then q is Q (M, n + 1), sigma is
            the arm coordinate s in [0, M], forces are (M, 2), and the entries are
            ``"point_jacobian"``, ``"tip_jacobian"`` and ``"dlagrangian_dq"`` (closed forms
            by the chain rule of model.md §8) and, with forces, ``"equilibrium"``).
        q: one configuration [alpha_1 .. alpha_n (rad), L (m)].
        sigma: the arc fraction in [0, 1] where the heading and point Jacobians are checked.
        forces: None, or actuator forces (N_a1, N_a2) [N]: then the alpha rows of the
            equilibrium residual (model.md §4, no contacts or loads, follower force as
            ``seg.follower_force``) are checked too, the closed form against
            :func:`smoothcurve.equilibrium_residual` and against finite differences.
        step: the relative finite-difference step: coordinate i moves by
            ``step * max(1, |q_i|)``. The Hessian, taken from second differences of function
            values only, uses ``step ** (2/3)`` (1e-4 for the default), where its truncation
            and rounding errors balance.

    Returns:
        A dict with one entry per derivative: ``"heading"`` (the heading's gradient at fixed
        s = sigma L: [b_1..b_n, dheading_dL]), ``"point_jacobian"``, ``"tip_jacobian"``,
        ``"dlagrangian_dq"``, ``"lagrangian_hessian"`` and, with forces, ``"equilibrium"``.
        Each entry is a dict of floats: ``"analytic_vs_autodiff"``, ``"analytic_vs_fd"`` and
        ``"autodiff_vs_fd"``, the largest absolute differences, in the quantity's units, and
        ``"scale"``, the largest absolute value of the closed form, to judge them by.

    With the defaults, |alpha_k| <= 2 pi and L in [0.3, 2] m, analytic and autodiff agree to
    about 1e-15 times max(1, scale), and either agrees with finite differences to about 2e-10
    of it for the first derivatives and 2e-7 for the Hessian (its second differences are
    truncation-bound at small L). A wrong closed form shows up as a discrepancy of the order of
    the quantity itself.

    Example::

        >>> import smoothcurve as sc
        >>> from smoothcurve import analytic
        >>> report = analytic.gradient_check(sc.Segment(), [1.0, -0.5, 0.3, 0.9])
        >>> max(d["analytic_vs_autodiff"] for d in report.values()) < 1e-10
        True
    """
    if not (isinstance(step, (int, float)) and 0.0 < step < 1.0):
        raise ValueError(f"step must be a float in (0, 1), got {step!r}")
    if isinstance(seg, Arm):
        return _arm_gradient_check(seg, q, sigma, forces, step)
    q = check_q(seg, q)
    sigma = _scalar_sigma("gradient_check", sigma)
    if forces is not None:
        forces = _check_forces(forces)
    scale = jnp.maximum(1.0, jnp.abs(q))
    refs = _references(
        seg,
        q,
        sigma,
        jnp.zeros(2) if forces is None else forces,
        step * scale,
        step ** (2 / 3) * scale,
    )

    analytic = {
        "heading": jnp.concatenate(
            [dheading_dalpha(seg, q, sigma), dheading_dL(seg, q, sigma)[None]]
        ),
        "point_jacobian": point_jacobian(seg, q, sigma),
        "tip_jacobian": tip_jacobian(seg, q),
        "dlagrangian_dq": dlagrangian_dq(seg, q),
        "lagrangian_hessian": lagrangian_hessian(seg, q),
    }
    if forces is not None:
        # dLag/dalpha + M_a e_1 (+ N_a J_tip^T tangent), assembled from the closed forms.
        n_a, m_a = _actuation(seg, forces)
        r = analytic["dlagrangian_dq"][:-1].at[0].add(m_a)
        if seg.follower_force:
            tangent = jnp.stack([jnp.cos(q[0]), jnp.sin(q[0])])
            r = r + n_a * (analytic["tip_jacobian"][:2, :-1].T @ tangent)
        analytic["equilibrium"] = r

    return _report(analytic, refs)


def _report(analytic: dict, refs: dict) -> dict:
    def gap(a, b):
        return float(jnp.max(jnp.abs(a - b)))

    report = {}
    for name, value in analytic.items():
        ad, fd = refs[name]
        report[name] = {
            "analytic_vs_autodiff": gap(value, ad),
            "analytic_vs_fd": gap(value, fd),
            "autodiff_vs_fd": gap(ad, fd),
            "scale": float(jnp.max(jnp.abs(value))),
        }
    return report


# --- arms (model.md §8) --------------------------------------------------------------------------


def _arm_dlagrangian_dq(arm: Arm, Q):
    """dLag/dQ (M, n + 1) in closed form, module by module: -EI_j alpha_jk / ((2k - 1) L_j)
    [N m] and EI_j / (2 L_j^2) sum_k alpha_jk^2 / (2k - 1) - k_axial,j (L_j - L0_j) [N]."""
    alpha, L = Q[:, :-1], Q[:, -1]
    w = bending_weights(arm.n_modes)
    d_alpha = -(arm.EI / L)[:, None] * w * alpha
    d_L = arm.EI / (2.0 * L**2) * (alpha**2 @ w) - arm.k_axial * (L - arm.L0)
    return jnp.concatenate([d_alpha, d_L[:, None]], axis=1)


@jit
def _arm_references(arm: Arm, Q, s, forces, h):
    shape = Q.shape
    flat = Q.ravel()

    def as_Q(x):
        return x.reshape(shape)

    def point(x):
        return _chain._point(arm, as_Q(x), s)

    def tip(x):
        return _chain._tip_pose(arm, as_Q(x))

    def lag(x):
        return -_chain._potential_energy(arm, as_Q(x))

    empty = jnp.zeros((0,)), jnp.zeros((0,)), jnp.zeros((0,)), jnp.zeros((0, 2))
    _, m_a = _chain._actuation(arm, forces)
    lag_fd = _central_jacobian(lambda x: lag(x)[None], flat, h)[0].reshape(shape)
    return {
        "point_jacobian": (jax.jacfwd(point)(flat), _central_jacobian(point, flat, h)),
        "tip_jacobian": (jax.jacfwd(tip)(flat), _central_jacobian(tip, flat, h)),
        "dlagrangian_dq": (jax.grad(lag)(flat).reshape(shape), lag_fd),
        "equilibrium": (
            _chain._equilibrium_residual(arm, Q, forces, *empty),
            lag_fd[:, :-1].at[:, 0].add(m_a),
        ),
    }


def _arm_gradient_check(arm: Arm, Q, s, forces, step):
    """:func:`gradient_check` for an arm: the chain rule of model.md §8 (point and tip
    Jacobians, columns ordered as Q.ravel()), the energy gradient and, with forces (M, 2), the
    bending rows, each against autodiff and central differences. ``s`` is in [0, M]."""
    Q = _chain.check_Q(arm, Q)
    s = _chain.check_s(arm, s)
    if s.ndim != 0:
        raise ValueError(f"gradient_check takes a scalar s, got shape {s.shape}")
    F = jnp.zeros((arm.M, 2)) if forces is None else _chain.check_forces(arm, forces)
    h = step * jnp.maximum(1.0, jnp.abs(Q.ravel()))
    refs = _arm_references(arm, Q, s, F, h)
    frames = _chain._frames(arm, Q)
    tip_rows = _chain._point_jacobian(arm, Q, float(arm.M), frames).reshape(2, -1)
    turns = jnp.zeros(Q.shape).at[:, 0].set(1.0).ravel()  # the tip heading is sum_j alpha_j1
    d_lag = _arm_dlagrangian_dq(arm, Q)
    _, m_a = _chain._actuation(arm, F)
    analytic = {
        "point_jacobian": _chain._point_jacobian(arm, Q, s, frames).reshape(2, -1),
        "tip_jacobian": jnp.concatenate([tip_rows, turns[None]]),
        "dlagrangian_dq": d_lag,
    }
    if forces is None:
        refs.pop("equilibrium")
    else:
        analytic["equilibrium"] = d_lag[:, :-1].at[:, 0].add(m_a)
    return _report(analytic, refs)
