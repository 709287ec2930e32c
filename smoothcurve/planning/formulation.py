"""The planning problem as a constrained program (report eq. 2, corrected as in model.md
§5-6): the scaled variables z, the equilibrium, contact and pose rows, the witnesses of
non-penetration, and the bounds."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..contact.shapes import gap_of, gaps, nearest, normal_of
from ..model import body
from ..model.energy import backbone_normal
from .problem import PlanningProblem

ALPHA_MAX = 2.0 * np.pi  # rad; the quadrature rule of Segment.n_nodes holds up to here


def unpack(problem: PlanningProblem, z):
    m, n, a = problem.n_contacts, body.n_alpha(problem.segment), n_forces(problem)
    u = z[0:a]
    f = z[a : a + m]
    c = z[a + m : a + 2 * m]
    y = z[a + 2 * m : a + 3 * m]
    alpha = z[a + 3 * m : a + 3 * m + n]
    return u, f, c, y, alpha


def n_forces(problem: PlanningProblem) -> int:
    return 2 * body.n_modules(problem.segment)


def force_max(problem: PlanningProblem):
    """The actuator bound [N] in the shape of the forces: a scalar, or (M, 1) for an arm."""
    fmax = jnp.asarray(problem.force_max)
    return fmax[:, None] if body.is_arm(problem.segment) else fmax


def check_panels(problem: PlanningProblem) -> int:
    """Non-penetration check points per module during the solve: ``n_check`` spread over the
    whole backbone, ceil(n_check / M) on each of the M modules (at the ends of equal panels).

    On the planted three-module suite (``benchmarks/planning_suite.py``) 7 per module solve as
    many scenarios as 20 per module, in less time: the check rows' Jacobian is most of a step,
    and the dense exact check after the solve catches what falls between the points."""
    return -(-problem.n_check // body.n_modules(problem.segment))


def to_physical(problem: PlanningProblem, z):
    """(forces [N], q, contact sigma, contact force [N]) from the scaled decision vector."""
    seg = problem.segment
    u, f, c, _, alpha = unpack(problem, z)
    forces = u.reshape(body.force_shape(seg)) * force_max(problem)
    q = body.assemble(seg, alpha, body.lengths(seg, forces))
    return forces, q, c, f * problem.contact_force_max


def _contact_geometry(problem: PlanningProblem, q, c, f_scaled):
    """Per contact: gap [m], scaled repulsion lambda, d gap / d sigma [m], obstacle index.

    With no obstacles there is nothing to touch: gaps are L0, forces are fixed at zero.
    """
    seg = problem.segment
    if problem.obstacles.count == 0:
        zero = jnp.zeros_like(c)
        return zero + body.length_scale(seg), zero, zero, jnp.zeros(c.shape, dtype=jnp.int32)

    fr = body.frames(seg, q)

    def one(ci, fi):
        p = body.point(seg, q, ci, fr)
        phi = body.heading(seg, q, ci, fr)
        g, n_out, j = nearest(problem.obstacles, p)
        lam = fi * jnp.dot(backbone_normal(phi), n_out)
        tangent = jnp.stack([jnp.cos(phi), jnp.sin(phi)])
        dg = body.module_length(seg, q, ci) * jnp.dot(n_out, tangent)
        return g, lam, dg, j

    return jax.vmap(one)(c, f_scaled)


def _pose_error(problem: PlanningProblem, q):
    tip = body.tip_pose(problem.segment, q)
    d = tip - problem.target
    return jnp.stack([d[0], d[1], jnp.arctan2(jnp.sin(d[2]), jnp.cos(d[2]))]), tip


def plan_residual(z, params):
    problem, stage = params
    w, L0 = problem.weights, body.length_scale(problem.segment)
    u, f, c, y, _ = unpack(problem, z)
    _, q, _, _ = to_physical(problem, z)
    e, _ = _pose_error(problem, q)
    e = e.at[:2].divide(L0)
    g, lam, _, _ = _contact_geometry(problem, q, c, f)
    heur = stage["heuristics"]
    return jnp.concatenate(
        [
            jnp.sqrt(jnp.asarray(w.Q)) * e,
            jnp.sqrt(w.R) * u,
            heur * jnp.sqrt(w.Q_c) * g / L0,
            heur * jnp.sqrt(w.beta2) * (1.0 - lam),
            jnp.sqrt(w.beta1) * y,
        ]
    )


def equalities(z, params):
    problem, _ = params
    seg = problem.segment
    _, f, c, _, _ = unpack(problem, z)
    forces, q, cs, cf = to_physical(problem, z)
    empty = jnp.zeros((0,))
    r = body.equilibrium_residual(seg, q, forces, cs, cf, empty, jnp.zeros((0, 2)))
    _, _, dg, _ = _contact_geometry(problem, q, c, f)
    return jnp.concatenate([r / body.moment_scale(seg), f * dg / body.length_scale(seg)])


def inequalities(z, params):
    problem, _ = params
    seg = problem.segment
    _, f, c, y, _ = unpack(problem, z)
    _, q, _, _ = to_physical(problem, z)
    pts = body.grid_points(seg, q, check_panels(problem))[1:]  # every module's panel ends
    check = jax.vmap(lambda p: _check_gap(problem.obstacles, p))(pts).ravel()
    g, lam, _, _ = _contact_geometry(problem, q, c, f)
    L0 = body.length_scale(seg)
    comp = g / L0 * f
    return jnp.concatenate([-check / L0, -g / L0, -lam, comp - y, -comp - y])


def _check_gap(obstacles, p):
    """The gap [m] of a check point p: every obstacle's (k,) for k <= 1; else the nearest
    obstacle's alone (1,), chosen on the values and differentiated through that one obstacle.

    Non-penetration of every obstacle at p is non-penetration of the nearest, and one row per
    check point instead of k keeps the least-squares system and its forward-mode Jacobian the
    size of one obstacle's. The choice switches only where two obstacles are equally near.
    """
    if obstacles.count <= 1:
        return gaps(obstacles, p)
    return nearest(obstacles, p)[0][None]


WITNESS_BISECTIONS = 8  # halvings of each witness's bracket before its final secant step


def witnesses(problem: PlanningProblem, q):
    """Arm coordinate s of each obstacle's gap minimum along the backbone, shape (k,).

    The lowest check point (the grid of :func:`check_panels`, base included: the same points
    as the check rows, so the program computes them once), refined within its neighbouring
    check points by bisection on the sign of d gap / ds = grad g(P) . L t, then one secant
    step on d gap / ds (its error in s is of the order of the bracket squared, so the gap is
    exact to far below the dense check's tolerance). The gaps come from :func:`gaps` and their
    gradient in P from autodiff, so any obstacle shape serves. Not differentiated: the caller
    holds s fixed.
    """
    seg = problem.segment
    q = jax.lax.stop_gradient(q)
    n = check_panels(problem)
    grid = jnp.linspace(0.0, body.span(seg), body.span(seg) * n + 1)
    g = jax.vmap(lambda p: gaps(problem.obstacles, p))(body.grid_points(seg, q, n))  # (n, k)
    i = jnp.argmin(g, axis=0)
    fr = body.frames(seg, q)
    ks = jnp.arange(problem.obstacles.count)

    def slope(s):  # d gap_k / ds of every obstacle k at its own s[k]
        def one(s_k, k):
            p = body.point(seg, q, s_k, fr)
            grad = normal_of(problem.obstacles, k, p)
            phi = body.heading(seg, q, s_k, fr)
            length = body.module_length(seg, q, s_k)
            return length * (grad[0] * jnp.cos(phi) + grad[1] * jnp.sin(phi))

        return jax.vmap(one)(s, ks)

    def bisect(_, bracket):
        a, b, ga, gb = bracket
        t = 0.5 * (a + b)
        gt = slope(t)
        down = gt < 0
        return (
            jnp.where(down, t, a),
            jnp.where(down, b, t),
            jnp.where(down, gt, ga),
            jnp.where(down, gb, gt),
        )

    lo = grid[jnp.maximum(i - 1, 0)]
    hi = grid[jnp.minimum(i + 1, grid.shape[0] - 1)]
    a, b, ga, gb = jax.lax.fori_loop(0, WITNESS_BISECTIONS, bisect, (lo, hi, slope(lo), slope(hi)))
    # the slope rises through zero in [a, b]; at the base or the tip it may not change sign
    secant = a - ga * (b - a) / jnp.where(gb > ga, gb - ga, 1.0)
    return jnp.where(ga >= 0, a, jnp.where(gb <= 0, b, jnp.clip(secant, a, b)))


def witness_gaps(problem: PlanningProblem, q):
    """Gap [m] of each obstacle at its gap minimum along the backbone (:func:`_witnesses`),
    differentiable through the backbone point at fixed s: shape (k,).

    At a minimum d gap / ds = 0, so holding s fixed loses nothing to first order.
    """
    seg = problem.segment
    s = witnesses(problem, q)
    fr = body.frames(seg, q)

    def one(s_k, k):
        return gap_of(problem.obstacles, k, body.point(seg, q, s_k, fr))

    return jax.vmap(one)(s, jnp.arange(problem.obstacles.count))


def free_inequalities(z, params):
    """The inequalities with contact off: those of :func:`_inequalities`, and each obstacle's
    gap at its gap minimum along the backbone (a witness point, :func:`_witness_gaps`) >= 0, so
    that the best arc cannot graze an obstacle between the check points."""
    problem, _ = params
    _, q, _, _ = to_physical(problem, z)
    witness = witness_gaps(problem, q) / body.length_scale(problem.segment)
    return jnp.concatenate([inequalities(z, params), -witness])


def variable_bounds(problem: PlanningProblem, contact, y_max):
    m, n, a = problem.n_contacts, body.n_alpha(problem.segment), n_forces(problem)
    f_hi = 1.0 if contact else 0.0
    lower = jnp.concatenate(
        [jnp.zeros(a), -f_hi * jnp.ones(m), jnp.zeros(m), jnp.zeros(m), -ALPHA_MAX * jnp.ones(n)]
    )
    upper = jnp.concatenate(
        [
            jnp.ones(a),
            f_hi * jnp.ones(m),
            body.span(problem.segment) * jnp.ones(m),
            y_max * jnp.ones(m),
            ALPHA_MAX * jnp.ones(n),
        ]
    )
    return lower, upper
