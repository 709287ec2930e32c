"""The public model functions: points, headings, curvature, tip pose and their Jacobians, the
potential energy and the equilibrium rows of a :class:`Segment` or an :class:`Arm`.

Each is defined here once, for both bodies: it checks its input (where concrete) and calls the
body's jitted kernel (:mod:`smoothcurve.model.kinematics` and :mod:`smoothcurve.model.energy`
for a segment, :mod:`smoothcurve.model.chain` for an arm). A segment names its points by the
arc fraction sigma in [0, 1] and has q = [alpha_1 .. alpha_n, L]; an arm by s in [0, M] and has
Q (M, n + 1). A contact-adapted shape is an arm chain of its pieces
(:meth:`smoothcurve.model.shape.Shape.chain`). Lengths in m, headings in rad, curvature in 1/m,
forces in N, moments in N m, energy in J.
"""

from __future__ import annotations

import jax.numpy as jnp

from .._core.validate import check_q, check_sigma
from . import chain
from . import energy as seg_energy
from . import kinematics as seg_kin
from .arm import Arm
from .segment import Segment


def _scalar(s, name: str):
    if s.ndim != 0:
        raise ValueError(f"{name} takes a scalar s (sigma of a segment), got shape {s.shape}")
    return s


def _count(n):
    if not isinstance(n, int) or n < 2:
        raise ValueError(f"backbone needs an integer n >= 2 points, got {n!r}")
    return n


def _require_body(body):
    if not isinstance(body, (Segment, Arm)):
        raise TypeError(f"expected a Segment or an Arm, got {type(body).__name__}")
    return isinstance(body, Arm)


def heading(body, q, s):
    """Heading [rad] of the backbone tangent at s (a scalar or array).

    Segment: s is the arc fraction sigma in [0, 1] and q = [alpha_1 .. alpha_n, L];
    phi(0) = 0 and phi(1) = alpha_1. Arm: s in [0, M] and Q (M, n + 1); the heading is the sum
    of the turns alpha_i1 of the modules before plus phi of the module at s.
    """
    if not _require_body(body):
        return seg_kin._heading_jit(body, check_q(body, q), check_sigma(s))
    s = chain.check_s(body, s)
    return chain._heading_jit(body, chain.check_Q(body, q), s.ravel()).reshape(s.shape)


def curvature(body, q, s):
    """Curvature [1/m] at s (a scalar or array): (1/L) sum_k alpha_k P~_{k-1}(sigma) of the
    module at s. At a joint of an arm (integer s) it is the distal module's value."""
    if not _require_body(body):
        return seg_kin._curvature_jit(body, check_q(body, q), check_sigma(s))
    s = chain.check_s(body, s)
    return chain._curvature_jit(body, chain.check_Q(body, q), s.ravel()).reshape(s.shape)


def point(body, q, s):
    """Backbone point (x, y) [m] at a scalar s, base at the origin heading +x.

    Segment: s = sigma in [0, 1]. Arm: s in [0, M].
    """
    if not _require_body(body):
        return seg_kin._point_jit(body, check_q(body, q), _scalar(check_sigma(s), "point"))
    s = chain.check_s(body, s)
    if s.ndim != 0:
        raise ValueError(f"point takes a scalar s; use backbone for many, got {s.shape}")
    return chain._point_jit(body, chain.check_Q(body, q), s)


def backbone(body, q, n: int = 101):
    """n >= 2 backbone points [m] from base to tip, shape (n, 2).

    Segment: equally spaced in arc length. Arm: equally spaced in s over [0, M], so each module
    gets the same number of points, equally spaced along it.
    """
    if not _require_body(body):
        return seg_kin.backbone_jit(body, check_q(body, q), jnp.linspace(0.0, 1.0, _count(n)))
    if not isinstance(n, int) or n < 2:
        raise ValueError(f"backbone needs an integer n >= 2 points, got {n!r}")
    return chain._points_jit(body, chain.check_Q(body, q), jnp.linspace(0.0, body.M, n))


def tip_pose(body, q):
    """Tip pose [x (m), y (m), heading (rad)]; the heading is alpha_1 summed over the modules."""
    if not _require_body(body):
        return seg_kin.tip_pose_unchecked_jit(body, check_q(body, q))
    return chain._tip_pose_jit(body, chain.check_Q(body, q))


def point_jacobian(body, q, s):
    """dP(s)/dq at a scalar s [m/rad and m/m].

    Segment: shape (2, n + 1). Arm: shape (2, M (n + 1)), the columns of module j at
    j (n + 1) .. (j + 1)(n + 1) - 1, by the chain rule of model.md §8.
    """
    if not _require_body(body):
        return seg_kin._point_jacobian_jit(
            body, check_q(body, q), _scalar(check_sigma(s), "point_jacobian")
        )
    s = chain.check_s(body, s)
    if s.ndim != 0:
        raise ValueError(f"point_jacobian takes a scalar s, got shape {s.shape}")
    return chain._point_jacobian_jit(body, chain.check_Q(body, q), s).reshape(2, -1)


def tip_jacobian(body, q):
    """d[x, y, heading]_tip / dq by autodiff: (3, n + 1) for a Segment, (3, M (n + 1)) for an
    Arm (columns ordered as Q.ravel())."""
    if not _require_body(body):
        return seg_kin._tip_jacobian_jit(body, check_q(body, q))
    return chain._tip_jacobian_jit(body, chain.check_Q(body, q)).reshape(3, -1)


def potential_energy(body, q):
    """V = sum over modules of EI/(2L) sum_k alpha_k^2/(2k-1) + k_axial/2 (L - L0)^2  [J]."""
    if not _require_body(body):
        return seg_energy._potential_energy_jit(body, check_q(body, q))
    return chain._potential_energy_jit(body, chain.check_Q(body, q))


def equilibrium_residual(body, q, forces, contacts=None, loads=None):
    """The bending equilibrium rows [N m]: (n,) for a Segment, (M, n) for an Arm.

    r_j = -dV/dalpha_j + M_a,j e_1 + sum_i (dP_i/dalpha_j)^T F_i, summed over the contacts and
    loads i; a force on a module nearer the base does no work on module j.

    Args:
        body: a :class:`Segment` or an :class:`Arm`.
        q: q (n + 1,) or Q (M, n + 1).
        forces: actuator forces [N], (N_a1, N_a2) per module: (2,) or (M, 2).
        contacts: None or (s (m,), f (m,)): forces F = f [sin phi, -cos phi] [N] normal to the
            backbone at s (sigma for a Segment, s in [0, M] for an Arm), f of either sign.
        loads: None or (s (p,), F (p, 2)): fixed-direction point loads [Fx, Fy] [N].
    """
    if not _require_body(body):
        cs, cf = seg_energy.as_contacts(contacts)
        ls, lf = seg_energy.as_loads(loads)
        F = seg_energy._check_forces(forces)
        return seg_energy._equilibrium_residual_jit(body, check_q(body, q), F, cs, cf, ls, lf)
    Q = chain.check_Q(body, q)
    cs, cf = chain._as_points(body, contacts, "contacts", None)
    ls, lf = chain._as_points(body, loads, "loads", 2)
    return chain._equilibrium_residual_jit(
        body, Q, chain.check_forces(body, forces), cs, cf, ls, lf
    )


def length_residual(body, q, forces):
    """The length condition L - L0 - N_a / k_axial [m] of every module: a scalar for a
    Segment, (M,) for an Arm."""
    if not _require_body(body):
        return seg_energy._length_residual_jit(
            body, check_q(body, q), seg_energy._check_forces(forces)
        )
    return chain._length_residual_jit(
        body, chain.check_Q(body, q), chain.check_forces(body, forces)
    )
