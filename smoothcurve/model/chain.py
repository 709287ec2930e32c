"""The chain of modules (model.md §8): kinematics, energy and equilibrium of an :class:`Arm`
(kernels, and the checks at the public boundary of :mod:`smoothcurve.model.functions`).

An arm's configuration is Q (M, n + 1), row j = [alpha_j1 .. alpha_jn, L_j] in module j's own
frame; s in [0, M] names a point, s = j + sigma (0-based module j, arc fraction sigma). Module j
starts at module j - 1's tip pose, so its points are p_{j-1} + R(theta_{j-1}) P_loc(q_j, sigma)
and its headings theta_{j-1} + phi(q_j, sigma). The modules are array axes (vmap and cumsum), not
a Python loop. Lengths in m, headings in rad, curvature in 1/m, forces in N, moments in N m.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import device_array, jit
from .._core.validate import check_finite, is_concrete
from . import kinematics as seg_kin
from .arm import Arm, proto
from .basis import bending_weights
from .energy import backbone_normal

# --- kernels (one configuration, no checks) -------------------------------------------------


def _rotate(theta, v):
    """R(theta) v for a rotation angle theta [rad] and a vector v (2,) (both may be batched)."""
    c, s = jnp.cos(theta), jnp.sin(theta)
    return jnp.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


@jax.jit
def _frames(arm: Arm, Q):
    """Every module's base and tip pose: (p_base (M, 2), theta_base (M,), p_tip (M, 2),
    theta_tip (M,)) in m and rad, the composition of the modules' local tips."""
    seg = proto(arm)
    local_tip = jax.vmap(lambda q: seg_kin.point_unchecked(seg, q, 1.0))(Q)
    theta_tip = jnp.cumsum(Q[:, 0])
    theta_base = theta_tip - Q[:, 0]
    step = _rotate(theta_base, local_tip)
    p_tip = jnp.cumsum(step, axis=0)
    return p_tip - step, theta_base, p_tip, theta_tip


@jax.jit
def _point(arm: Arm, Q, s, frames=None):
    p_base, theta_base, _, _ = _frames(arm, Q) if frames is None else frames
    j, sigma = arm.locate(s)
    return p_base[j] + _rotate(theta_base[j], seg_kin.point_unchecked(proto(arm), Q[j], sigma))


@jax.jit
def _heading(arm: Arm, Q, s, frames=None):
    theta_base = (_frames(arm, Q) if frames is None else frames)[1]
    j, sigma = arm.locate(s)
    return theta_base[j] + seg_kin.heading_unchecked(proto(arm), Q[j], sigma)


def _curvature(arm: Arm, Q, s):
    j, sigma = arm.locate(s)
    return seg_kin._curvature(proto(arm), Q[j], sigma)


def _tip_pose(arm: Arm, Q):
    _, _, p_tip, theta_tip = _frames(arm, Q)
    return jnp.concatenate([p_tip[-1], theta_tip[-1:]])


def _points(arm: Arm, Q, s):
    """Points [m] at many arm coordinates s (k,), the frames computed once: (k, 2)."""
    frames = _frames(arm, Q)
    return jax.vmap(lambda t: _point(arm, Q, t, frames))(s)


def _grid_points(arm: Arm, Q, n_panels: int):
    """Points [m] at s = 0, 1/n_panels, ..., M, shape (M n_panels + 1, 2): each module's
    composite-rule grid (:func:`smoothcurve.model.kinematics._grid_points`) placed in its frame."""
    seg = proto(arm)
    p_base, theta_base, _, _ = _frames(arm, Q)
    local = jax.vmap(lambda q: seg_kin._grid_points(seg, q, n_panels)[1:])(Q)  # (M, n_panels, 2)
    pts = p_base[:, None, :] + _rotate(theta_base[:, None], local)
    return jnp.concatenate([jnp.zeros((1, 2), pts.dtype), pts.reshape(-1, 2)])


@jax.jit
def _tip_jacobians(arm: Arm, Q):
    """Every module's local tip Jacobian dP_loc(q_j, 1)/dq_j, (M, 2, n + 1), closed form."""
    seg = proto(arm)
    return jax.vmap(lambda q: seg_kin._point_jacobian_closed(seg, q, 1.0))(Q)


@jax.jit
def _point_jacobian(arm: Arm, Q, s, frames=None, tip_jacobians=None):
    """dP(s)/dQ (2, M, n + 1) by the chain rule of model.md §8 (closed form, no nested AD).

    Module j's own rows are its local Jacobian turned into the world frame. A module i nearer
    the base moves its tip, and everything beyond follows as a rigid body:
    dP/dq_i = dp_i/dq_i + z x (P - p_i) dtheta_i/dq_i with dtheta_i/dq_i = e_1.
    """
    seg = proto(arm)
    frames = _frames(arm, Q) if frames is None else frames
    _, theta_base, p_tip, _ = frames
    j, sigma = arm.locate(s)
    P = _point(arm, Q, s, frames)
    local_tip_jac = _tip_jacobians(arm, Q) if tip_jacobians is None else tip_jacobians
    turned = _rotate(theta_base[:, None], jnp.swapaxes(local_tip_jac, 1, 2))  # (M, n + 1, 2)
    arm_to_point = P[None, :] - p_tip  # (M, 2)
    e1 = jnp.zeros(Q.shape[1]).at[0].set(1.0)
    swing = jnp.stack([-arm_to_point[:, 1], arm_to_point[:, 0]], axis=-1)  # z x (P - p_i)
    proximal = turned + e1[None, :, None] * swing[:, None, :]
    own_local = seg_kin._point_jacobian_closed(seg, Q[j], sigma)  # (2, n + 1)
    own = _rotate(theta_base[j], own_local.T)  # (n + 1, 2)
    index = jnp.arange(Q.shape[0])[:, None, None]
    J = jnp.where(index < j, proximal, 0.0)
    J = jnp.where(index == j, own[None], J)
    return jnp.transpose(J, (2, 0, 1))


def _potential_energy(arm: Arm, Q):
    alpha, L = Q[:, :-1], Q[:, -1]
    bending = arm.EI / (2.0 * L) * (alpha**2 @ bending_weights(arm.n_modes))
    return jnp.sum(bending + 0.5 * arm.k_axial * (L - arm.L0) ** 2)


def _actuation(arm: Arm, forces):
    """(N_a (M,), M_a (M,)): each module's net axial force [N] and moment [N m]."""
    return forces[:, 0] + forces[:, 1], arm.d * (forces[:, 1] - forces[:, 0])


@jax.jit
def _equilibrium_residual(arm: Arm, Q, forces, contact_s, contact_force, load_s, load):
    """Bending rows of every module, (M, n) [N m]:
    -dV/dalpha_j + M_a,j e_1 + sum_i (dP_i/dalpha_j)^T F_i over the contacts and loads i."""
    alpha, L = Q[:, :-1], Q[:, -1]
    _, m_a = _actuation(arm, forces)
    r = -(arm.EI / L)[:, None] * bending_weights(arm.n_modes) * alpha
    r = r.at[:, 0].add(m_a)
    frames, tip_jacobians = _frames(arm, Q), _tip_jacobians(arm, Q)

    def work(s, F):
        J = _point_jacobian(arm, Q, s, frames, tip_jacobians)
        return jnp.einsum("d,dmk->mk", F, J[:, :, :-1])

    def contact_term(s, f):
        return work(s, f * backbone_normal(_heading(arm, Q, s, frames)))

    r = r + jnp.sum(jax.vmap(contact_term)(contact_s, contact_force), axis=0)
    return r + jnp.sum(jax.vmap(work)(load_s, load), axis=0)


def _length_residual(arm: Arm, Q, forces):
    n_a, _ = _actuation(arm, forces)
    return Q[:, -1] - arm.L0 - n_a / arm.k_axial


def _tip_jacobian(arm: Arm, Q):
    return jax.jacfwd(_tip_pose, argnums=1)(arm, Q)


_heading_jit = jit(jax.vmap(_heading, in_axes=(None, None, 0)))
_curvature_jit = jit(jax.vmap(_curvature, in_axes=(None, None, 0)))
_point_jit = jit(_point)
_frames_jit = jit(_frames)
_points_jit = jit(_points)
_tip_pose_jit = jit(_tip_pose)
_point_jacobian_jit = jit(_point_jacobian)
_tip_jacobian_jit = jit(_tip_jacobian)
_potential_energy_jit = jit(_potential_energy)
_equilibrium_residual_jit = jit(_equilibrium_residual)
_length_residual_jit = jit(_length_residual)


# --- checks at the public boundary ----------------------------------------------------------


def check_Q(arm: Arm, Q):
    """Q must be (M, n_modes + 1), finite, every length > 0; returns it as an array."""
    Q = device_array(Q, np.float64)
    shape = (arm.M, arm.n_modes + 1)
    if Q.shape != shape:
        raise ValueError(
            f"Q must have shape {shape} (a row [alpha_1..alpha_{arm.n_modes}, L] per module), "
            f"got {Q.shape}"
        )
    check_finite("Q", Q)
    if is_concrete(Q):
        lengths = np.asarray(Q)[:, -1]
        bad = np.flatnonzero(lengths <= 0.0)
        if bad.size:
            raise ValueError(
                f"module {int(bad[0]) + 1}: the length Q[{int(bad[0])}, -1] = L must be > 0, "
                f"got {float(lengths[bad[0]])!r}"
            )
    return Q


def check_s(arm: Arm, s):
    """s is an arm coordinate: a scalar or array in [0, M]."""
    s = jnp.asarray(s, dtype=float)
    check_finite("s", s)
    if is_concrete(s) and (np.any(np.asarray(s) < 0.0) or np.any(np.asarray(s) > arm.M)):
        raise ValueError(
            f"s is an arm coordinate and must lie in [0, M] = [0, {arm.M}], got {np.asarray(s)!r}"
        )
    return s


def check_forces(arm: Arm, forces):
    """Actuator forces (M, 2) [N], a row (N_a1, N_a2) per module (a flat 2 M vector is taken)."""
    forces = jnp.asarray(forces, dtype=float)
    if forces.shape == (2 * arm.M,):
        forces = forces.reshape(arm.M, 2)
    if forces.shape != (arm.M, 2):
        raise ValueError(
            f"forces must be (N_a1, N_a2) in N for each of the {arm.M} modules, shape "
            f"({arm.M}, 2), got {forces.shape}"
        )
    check_finite("forces", forces)
    return forces


def _as_points(arm: Arm, pairs, what: str, width: int | None):
    if pairs is None:
        empty = np.zeros((0,) if width is None else (0, width))
        return device_array(np.zeros((0,))), device_array(empty)
    s, value = pairs
    s = jnp.atleast_1d(check_s(arm, s))
    value = jnp.asarray(value, dtype=float)
    if width is None:
        value = jnp.atleast_1d(value)
        ok = value.shape == s.shape
    else:
        if value.shape == (width,) and s.shape == (1,):
            value = value[None]
        ok = value.shape == (s.shape[0], width)
    if s.ndim != 1 or not ok:
        raise ValueError(
            f"{what} must be (s (m,), value) arrays with one value per point, got {s.shape} and "
            f"{value.shape}"
        )
    check_finite(what, value)
    return s, value
