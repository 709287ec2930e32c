"""Energy and equilibrium of one segment (model.md §2–4).

Forces in N, moments in N m, energies in J, lengths in m.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import device_array, jit
from .._core.validate import check_finite, check_sigma
from .basis import bending_weights
from .kinematics import _point_jacobian_closed, heading_unchecked
from .segment import Segment


def _potential_energy(seg: Segment, q):
    alpha, L = q[:-1], q[-1]
    bending = seg.EI / (2.0 * L) * jnp.dot(bending_weights(seg.n_modes), alpha**2)
    axial = 0.5 * seg.k_axial * (L - seg.L0) ** 2
    return bending + axial


def _actuation(seg: Segment, forces):
    """(N_a, M_a): net axial force [N] and tip moment M_a = d (N_a2 - N_a1) [N m]."""
    return forces[0] + forces[1], seg.d * (forces[1] - forces[0])


def backbone_normal(phi):
    """The backbone normal [sin phi, -cos phi] along which a contact force acts."""
    return jnp.stack([jnp.sin(phi), -jnp.cos(phi)])


def _alpha_jacobian(seg: Segment, q, sigma):
    """dP(sigma)/dalpha [m/rad], closed form (tests compare it with autodiff)."""
    return _point_jacobian_closed(seg, q, sigma)[:, :-1]


def _equilibrium_residual(seg: Segment, q, forces, contact_sigma, contact_force, load_sigma, load):
    """The alpha rows of  -dV/dalpha + M_a e_1 + sum_i J_i^T F_i  (n_modes,) [N m]."""
    alpha, L = q[:-1], q[-1]
    n_a, m_a = _actuation(seg, forces)
    r = -seg.EI / L * bending_weights(seg.n_modes) * alpha
    r = r.at[0].add(m_a)

    def contact_term(s, f):
        return _alpha_jacobian(seg, q, s).T @ (f * backbone_normal(heading_unchecked(seg, q, s)))

    def load_term(s, f):
        return _alpha_jacobian(seg, q, s).T @ f

    r = r + jnp.sum(jax.vmap(contact_term)(contact_sigma, contact_force), axis=0)
    r = r + jnp.sum(jax.vmap(load_term)(load_sigma, load), axis=0)
    if seg.follower_force:
        tangent = jnp.stack([jnp.cos(alpha[0]), jnp.sin(alpha[0])])
        r = r + n_a * (_alpha_jacobian(seg, q, 1.0).T @ tangent)
    return r


def _length_residual(seg: Segment, q, forces):
    n_a, _ = _actuation(seg, forces)
    return q[-1] - seg.L0 - n_a / seg.k_axial


def static_residual(seg: Segment, q, forces, contact_sigma, contact_force, load_sigma, load):
    """Equilibrium rows with the length condition appended: (n_modes + 1,)."""
    r = _equilibrium_residual(seg, q, forces, contact_sigma, contact_force, load_sigma, load)
    return jnp.concatenate([r, _length_residual(seg, q, forces)[None]])


_potential_energy_jit = jit(_potential_energy)
_equilibrium_residual_jit = jit(_equilibrium_residual)
_length_residual_jit = jit(_length_residual)


def _check_forces(forces):
    forces = jnp.asarray(forces, dtype=float)
    if forces.shape != (2,):
        raise ValueError(f"forces must be (N_a1, N_a2) in N, shape (2,), got {forces.shape}")
    check_finite("forces", forces)
    return forces


def as_contacts(contacts):
    """Normalise contacts to arrays (sigma (m,), signed normal force f (m,) [N])."""
    if contacts is None:
        return jnp.zeros((0,)), jnp.zeros((0,))
    sigma, force = contacts
    sigma = jnp.atleast_1d(check_sigma(sigma))
    force = jnp.atleast_1d(jnp.asarray(force, dtype=float))
    if sigma.ndim != 1 or force.shape != sigma.shape:
        raise ValueError(
            f"contacts must be (sigma, force) arrays of equal length m, got {sigma.shape} and "
            f"{force.shape}"
        )
    check_finite("contact force", force)
    return sigma, force


def as_loads(loads):
    """Normalise point loads to arrays (sigma (p,), [Fx, Fy] (p, 2) [N])."""
    if loads is None:
        return device_array(np.zeros((0,))), device_array(np.zeros((0, 2)))
    sigma, force = loads
    sigma = jnp.atleast_1d(check_sigma(sigma))
    force = jnp.asarray(force, dtype=float)
    if force.ndim == 1 and force.shape == (2,) and sigma.shape == (1,):
        force = force[None, :]
    if sigma.ndim != 1 or force.shape != (sigma.shape[0], 2):
        raise ValueError(
            f"loads must be (sigma (p,), [Fx, Fy] (p, 2)) arrays, got {sigma.shape} and "
            f"{force.shape}"
        )
    check_finite("load", force)
    return sigma, force
