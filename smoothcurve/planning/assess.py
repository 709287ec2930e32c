"""The verdict on one candidate plan, in the problem's units: equilibrium, non-penetration
along the whole backbone, real contacts, and the target."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .._core.tolerances import Tolerances
from ..contact.shapes import gaps, min_gap, nearest
from ..model import body
from ..model.energy import backbone_normal
from .formulation import _pose_error, to_physical
from .problem import PlanningProblem, PlanStatus

LOCAL_MIN_STEP = 1e-3  # arc fraction either side of a contact for its local-minimum test


def _judge_contacts(problem: PlanningProblem, q, c, f_N, tol: Tolerances):
    """Judge each contact force itself (model.md §5), in the problem's units.

    A contact is active when |f| > ``tol.contact_force`` * contact_force_max. An active contact
    must sit on the nearest obstacle (|gap| <= ``tol.contact_gap`` L0), push along that
    obstacle's outward normal (the angle between F and n_out at most ``tol.contact_angle``; this
    is the tangency too), and sit at a local minimum of the gap along the backbone (the gap
    LOCAL_MIN_STEP either side is no lower, to ``tol.contact_gap`` L0).

    Returns (active, ok, gap [m], angle [rad], obstacle index), one entry a contact; an inactive
    contact is ok whatever its geometry.
    """
    seg = problem.segment
    L0 = body.length_scale(seg)
    if problem.obstacles.count == 0:
        zero = jnp.zeros_like(c)
        return (
            jnp.zeros(c.shape, bool),
            jnp.ones(c.shape, bool),
            zero + L0,
            zero,
            jnp.zeros(c.shape, dtype=jnp.int32),
        )
    active = jnp.abs(f_N) > tol.contact_force * problem.contact_force_max

    fr = body.frames(seg, q)

    def one(ci, fi):
        p = body.point(seg, q, ci, fr)
        g, n_out, j = nearest(problem.obstacles, p)
        normal = backbone_normal(body.heading(seg, q, ci, fr))
        angle = jnp.arctan2(
            jnp.abs(fi * (normal[0] * n_out[1] - normal[1] * n_out[0])), fi * jnp.dot(normal, n_out)
        )
        steps = jnp.array([-LOCAL_MIN_STEP, LOCAL_MIN_STEP])
        sides = jnp.clip(ci + steps, 0.0, body.span(seg))
        g_sides = jax.vmap(lambda t: gaps(problem.obstacles, body.point(seg, q, t, fr))[j])(sides)
        is_min = jnp.min(g_sides) >= g - tol.contact_gap * L0
        ok = (jnp.abs(g) <= tol.contact_gap * L0) & (angle <= tol.contact_angle) & is_min
        return ok, g, angle, j

    ok, g, angle, j = jax.vmap(one)(c, f_N)
    return active, ok | ~active, g, angle, j


def assess_candidate(problem: PlanningProblem, sol, tol: Tolerances):
    """Check one candidate in the problem's units (:mod:`smoothcurve._core.tolerances`).

    Inactive contacts (|f| at most ``tol.contact_force`` of the bound) are dropped: their force
    is reported as 0 and the equilibrium must hold without them. Non-penetration is the exact
    check of :func:`min_gap` along the whole backbone.
    """
    seg = problem.segment
    z = sol.x
    forces, q, cs, cf = to_physical(problem, z)
    forces = jnp.maximum(forces, 0.0)  # the bound u >= 0 holds to rounding: no -1e-16 N
    e, tip = _pose_error(problem, q)
    active, contact_ok, g, angle, obstacle = _judge_contacts(problem, q, cs, cf, tol)
    cf = jnp.where(active, cf, 0.0)
    r = body.equilibrium_residual(seg, q, forces, cs, cf, jnp.zeros((0,)), jnp.zeros((0, 2)))
    L0 = body.length_scale(seg)
    pos_err = jnp.linalg.norm(e[:2])
    head_err = jnp.abs(e[2])
    eq_res = jnp.max(jnp.abs(r))
    gap_min, gap_sigma, _ = min_gap(seg, q, problem.obstacles, tol.dense_points)
    comp = (
        jnp.max(jnp.abs(g * cf)) / (L0 * problem.contact_force_max)
        if problem.n_contacts
        else jnp.asarray(0.0)
    )
    finite = jnp.all(jnp.isfinite(z)) & jnp.isfinite(pos_err) & jnp.isfinite(eq_res)
    status = jnp.select(
        [
            ~finite,
            eq_res > tol.equilibrium * body.moment_scale(seg),
            gap_min < -tol.penetration * L0,
            ~jnp.all(contact_ok),
            (pos_err > tol.position * L0) | (head_err > tol.heading),
        ],
        [
            PlanStatus.NONFINITE,
            PlanStatus.NOT_IN_EQUILIBRIUM,
            PlanStatus.PENETRATION,
            PlanStatus.CONTACT_INVALID,
            PlanStatus.NOT_REACHED,
        ],
        PlanStatus.SOLVED,
    )
    return dict(
        status=status,
        cost=2.0 * sol.stats.objective,
        forces=forces,
        q=q,
        tip=tip,
        position_error=pos_err,
        heading_error=head_err,
        equilibrium_residual=eq_res,
        min_gap=gap_min,
        min_gap_sigma=gap_sigma,
        complementarity=comp,
        contact_sigma=cs,
        contact_force=cf,
        contact_active=active,
        contact_obstacle=obstacle,
        contact_gap=g,
        contact_angle=angle,
        solver_result=sol.result,
        outer_steps=sol.stats.outer_steps,
    )
