"""One interface over a :class:`Segment` and an :class:`Arm` for the statics and the planner.

The solvers work on a flat vector of bending modes ``alpha`` (n for a segment, M n for an arm,
module by module) with every length fixed by the length condition, and name points by s in
[0, span] (span = 1 for a segment, whose s is sigma, and M for an arm). Everything dispatches on
the Python type, so under jit each body compiles its own program and a segment's program holds
nothing of an arm's. Lengths in m, forces in N, moments in N m.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .._core.validate import array_module
from . import chain
from . import energy as seg_energy
from . import kinematics as seg_kin
from .arm import Arm
from .basis import bending_weights
from .segment import Segment


def _on_values(x):
    """x as a NumPy array when concrete (its reductions then compile nothing), else as is."""
    return array_module(x).asarray(x)


def is_arm(body) -> bool:
    return isinstance(body, Arm)


def check_body(body, name: str = "segment"):
    if not isinstance(body, (Segment, Arm)):
        raise TypeError(f"{name} must be a Segment or an Arm, got {type(body).__name__}")
    return body


def n_modules(body) -> int:
    return body.M if is_arm(body) else 1


def span(body) -> int:
    """The range of s: [0, 1] for a segment (sigma), [0, M] for an arm."""
    return n_modules(body)


def n_alpha(body) -> int:
    return n_modules(body) * body.n_modes


def force_shape(body) -> tuple:
    return (body.M, 2) if is_arm(body) else (2,)


def length_scale(body):
    """The arm's rest length [m]: L0, or the sum of the modules' L0."""
    return _on_values(body.L0).sum() if is_arm(body) else body.L0


def stiffness_scale(body):
    """EI [N m^2], or the largest module EI: with length_scale, the unit of the verdicts."""
    return _on_values(body.EI).max() if is_arm(body) else body.EI


def moment_scale(body):
    """EI / L [N m]: the unit of the equilibrium rows."""
    return stiffness_scale(body) / length_scale(body)


def lengths(body, forces):
    """The length condition L = L0 + N_a / k_axial [m]: a scalar, or (M,) for an arm."""
    if is_arm(body):
        return body.L0 + (forces[:, 0] + forces[:, 1]) / body.k_axial
    return body.L0 + (forces[0] + forces[1]) / body.k_axial


def assemble(body, alpha, L):
    """q (n + 1,) or Q (M, n + 1) from the flat modes and the length(s)."""
    if is_arm(body):
        return jnp.concatenate([alpha.reshape(body.M, body.n_modes), L[:, None]], axis=1)
    return jnp.append(alpha, L)


def alpha_of(body, q):
    """The flat modes of q or Q."""
    return q[:, :-1].ravel() if is_arm(body) else q[:-1]


def actuator_moments(body, forces):
    """M_a = d (N_a2 - N_a1) [N m] of every module, shape (M,) ((1,) for a segment)."""
    if is_arm(body):
        return chain._actuation(body, forces)[1]
    return seg_energy._actuation(body, forces)[1][None]


def turn_index(body):
    """Positions of each module's alpha_1 (its turn) in the flat modes."""
    return np.arange(n_modules(body)) * body.n_modes


def frames(body, q):
    """What every point of one shape shares, computed once: an arm's module frames (see
    :func:`smoothcurve.model.chain._frames`); None for a segment. Pass it to point and heading when
    evaluating many points of one shape, so the program holds it once."""
    return chain._frames(body, q) if is_arm(body) else None


def point(body, q, s, fr=None):
    return chain._point(body, q, s, fr) if is_arm(body) else seg_kin.point_unchecked(body, q, s)


def heading(body, q, s, fr=None):
    return chain._heading(body, q, s, fr) if is_arm(body) else seg_kin.heading_unchecked(body, q, s)


def curvature(body, q, s):
    return chain._curvature(body, q, s) if is_arm(body) else seg_kin._curvature(body, q, s)


def module_length(body, q, s):
    """L [m] of the module at s: ds/dsigma of the arc length, so dP/ds = L t."""
    return q[body.locate(s)[0], -1] if is_arm(body) else q[-1]


def points(body, q, s):
    """Points [m] at many s, shape (k, 2)."""
    return chain._points(body, q, s) if is_arm(body) else seg_kin._backbone(body, q, s)


def grid_points(body, q, n_panels: int):
    """Points [m] at s = 0, 1/n_panels, ..., span: (span n_panels + 1, 2), composite rule."""
    if is_arm(body):
        return chain._grid_points(body, q, n_panels)
    return seg_kin._grid_points(body, q, n_panels)


def tip_pose(body, q):
    return chain._tip_pose(body, q) if is_arm(body) else seg_kin.tip_pose_unchecked(body, q)


def potential_energy(body, q):
    if is_arm(body):
        return chain._potential_energy(body, q)
    return seg_energy._potential_energy(body, q)


def equilibrium_residual(body, q, forces, contact_s, contact_force, load_s, load):
    """The bending rows, flat (n_alpha,) [N m]."""
    if is_arm(body):
        r = chain._equilibrium_residual(body, q, forces, contact_s, contact_force, load_s, load)
        return r.ravel()
    return seg_energy._equilibrium_residual(body, q, forces, contact_s, contact_force, load_s, load)


def alpha_jacobian(body, q, s):
    """dP(s)/dalpha (2, n_alpha) [m/rad], closed form."""
    if is_arm(body):
        return chain._point_jacobian(body, q, s)[:, :, :-1].reshape(2, -1)
    return seg_energy._alpha_jacobian(body, q, s)


def weights(body):
    """1/(2k - 1) per flat mode: V_b = sum EI_j / (2 L_j) weights * alpha^2."""
    return np.tile(bending_weights(body.n_modes), n_modules(body))
