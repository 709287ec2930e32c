"""Derivatives of a solved plan with respect to its target, its obstacles or its modules.

A solved plan minimises the planner's polishing cost (the last stage: the pose error and the
force effort, ``Weights.Q`` and ``Weights.R``)

    C(v, theta) = 1/2 sum_i Q_i e_i^2 + 1/2 R |u|^2,    u = forces / force_max,

over v = (u, alpha, f, sigma) on the equilibrium with its active contacts held,

    h(v, theta) = [equilibrium; gap = 0 and tangency at each active contact] = 0

(the statics' KKT system, ``_statics._kkt_residual``), with the actuators at a bound held there.
Its stationarity, grad C + dh^T lambda = 0 with h = 0, is a square system in (v, lambda); the
implicit function theorem on it, linearised at the plan, gives dv/dtheta. The multipliers
lambda are the least-squares solution of the stationarity at the plan. A plan is accepted as
it is: an arm's plan reaches its target with forces that are only roughly the cheapest (the
effort weight R is small, so the cost is flat along the arm's redundant directions), and the
derivative then follows the linearised constraints exactly (equilibrium, contacts, and the tip
through the pose-error weight) and the cost's preference among the redundant directions.
The derivatives hold for this active set (contacts and bounds), and jump where it changes.

A single module has two actuators, so the tip poses its equilibria reach with a contact held
form a surface, not a volume: a target moved off that surface is met in the least-squares
sense of C, and the predicted tip moves by the projection of the target's step onto the
surface. An arm of several modules reaches a neighbourhood of the target in every direction.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit, quick
from ..model import body
from ..statics.kernel import force_unit, kkt_residual
from .problem import PlanStatus

WRT = ("target", "obstacles", "segment")
BOUND_MARGIN = 1e-9  # of force_max: an actuator this close to 0 or force_max is held at it
EQUILIBRIUM = 1e-6  # largest scaled equilibrium and contact residual of a plan it accepts


def _theta(problem):
    """Every parameter as one flat vector (the target, then x, y, r of each obstacle, then EI,
    k_axial, L0, d of each module), and how to put it back: one compiled program serves every
    ``wrt``. Returns (theta, put, the slice of each ``wrt``)."""
    seg, obs = problem.segment, problem.obstacles
    names = ("EI", "k_axial", "L0", "d")  # of each module, base to tip, for an arm
    values = jnp.stack([jnp.ravel(jnp.asarray(getattr(seg, k), dtype=float)) for k in names], 1)
    K = obs.radii.shape[0]
    theta = jnp.concatenate(
        [
            jnp.asarray(problem.target, dtype=float),
            jnp.concatenate([obs.centers, obs.radii[:, None]], axis=1).ravel(),
            values.ravel(),
        ]
    )
    cut = (3, 3 + 3 * K)

    def put(t):
        o = t[cut[0] : cut[1]].reshape(K, 3)
        v = t[cut[1] :].reshape(values.shape)
        if body.is_arm(seg):
            new = seg.replace(**{k: v[:, i] for i, k in enumerate(names)})
        else:
            new = seg.replace(**{k: v[0, i] for i, k in enumerate(names)})
        return new, t[:3], dataclasses.replace(obs, centers=o[:, :2], radii=o[:, 2])

    parts = {"target": slice(0, 3), "obstacles": slice(*cut), "segment": slice(cut[1], None)}
    return theta, put, parts


def plan_jacobian(result, wrt: str) -> dict:
    """Derivatives of a solved plan's variables with respect to ``wrt``, its active set held.

    Args:
        result: a :class:`PlanResult` whose status is SOLVED (or VERIFICATION_FAILED: solved in
            the model).
        wrt: ``"target"`` (k = 3: x [m], y [m], heading [rad]), ``"obstacles"`` (k = 3 per
            obstacle, in order: centre x, centre y [m], radius [m]; for a shape other than a
            circle, its reference point (``Obstacles.centers``: a translation of the whole
            shape) and its rounding ``Obstacles.radii``) or ``"segment"`` (k = 4
            per module, base to tip: EI [N m^2], k_axial [N/m], L0 [m], d [m]).

    Returns:
        A dict of arrays whose last axis runs over the k parameters: ``"forces"`` (M, 2, k)
        for an arm, (2, k) for one module [N per unit]; ``"q"`` (M, n + 1, k) or (n + 1, k);
        ``"contact_sigma"`` and ``"contact_force"`` (m, k), for the plan's m contacts
        (``result.contacts``: arm coordinate s, and N); ``"tip_pose"`` (3, k). An actuator at
        a bound (0 or force_max) stays there: its rows are zero. See the module docstring.
    """
    if wrt not in WRT:
        raise ValueError(f"wrt must be one of {WRT}, got {wrt!r}")
    if result.status not in (PlanStatus.SOLVED, PlanStatus.VERIFICATION_FAILED):
        raise ValueError(
            f"plan_jacobian needs a solved plan, got status {result.status.name.lower()}"
        )
    if getattr(result, "model", "global") != "global":
        raise NotImplementedError(
            f"plan_jacobian differentiates the global model's plans; this plan is "
            f"{result.model} (plan with model='global' to differentiate it)"
        )
    problem = result.problem
    seg = problem.segment
    if problem.segment.follower_force:
        raise NotImplementedError("plan_jacobian is built for the main-text model only")
    K = problem.obstacles.count
    slots = [c.obstacle for c in result.contacts]
    if len(set(slots)) != len(slots):
        raise NotImplementedError("plan_jacobian holds one contact an obstacle")
    active = np.zeros(K, bool)
    s0, f0 = np.zeros(K), np.zeros(K)
    for c in result.contacts:
        active[c.obstacle], s0[c.obstacle], f0[c.obstacle] = True, c.s, c.force
    shape = np.shape(result.forces)  # (2,) or (M, 2)
    fmax = np.asarray(problem.force_max, float)
    fmax = np.broadcast_to(fmax[:, None] if fmax.ndim else fmax, shape).reshape(-1)
    u0 = np.asarray(result.forces, float).reshape(-1) / fmax
    free = (u0 > BOUND_MARGIN) & (u0 < 1.0 - BOUND_MARGIN)
    alpha0 = np.asarray(body.alpha_of(seg, jnp.asarray(result.q)))
    x0 = np.concatenate([alpha0, f0 / float(force_unit(seg)), s0])
    out = _jacobian_jit(
        problem,
        jnp.asarray(u0),
        jnp.asarray(x0),
        jnp.asarray(active),
        jnp.asarray(s0),
        jnp.asarray(free),
        jnp.asarray(fmax),
    )
    jac, residual = (jax.tree.map(np.asarray, v) for v in out)
    if not np.isfinite(residual) or residual > EQUILIBRIUM:
        raise ValueError(
            "the plan is not an equilibrium with its contacts (scaled residual "
            f"{float(residual):.3g}); plan_jacobian needs a plan the planner solved"
        )
    cols = _theta(problem)[2][wrt]
    out = {k: v[..., cols] for k, v in jac.items()}
    rows = [c.obstacle for c in result.contacts]
    out["contact_sigma"] = out["contact_sigma"][rows]
    out["contact_force"] = out["contact_force"][rows]
    return out


def _jacobian(problem, u0, x0, active, s_pin, free, fmax):
    theta0, put, _ = _theta(problem)
    n_u = u0.shape[0]
    seg0 = problem.segment
    w = problem.weights

    def physical(v, theta):
        seg, target, obs = put(theta)
        u = jnp.where(free, v[:n_u], u0)
        forces = (u * fmax).reshape(body.force_shape(seg0))
        return seg, target, obs, u, forces, v[n_u:]

    def cost(v, theta):
        seg, target, _, u, forces, x = physical(v, theta)
        q = body.assemble(seg, x[: body.n_alpha(seg)], body.lengths(seg, forces))
        d = body.tip_pose(seg, q) - target
        e = jnp.stack([d[0], d[1], jnp.arctan2(jnp.sin(d[2]), jnp.cos(d[2]))])
        e = e.at[:2].divide(body.length_scale(seg))
        return 0.5 * jnp.sum(jnp.asarray(w.Q) * e**2) + 0.5 * w.R * jnp.sum(u**2)

    def h(v, theta):
        seg, _, obs, _, forces, x = physical(v, theta)
        empty = jnp.zeros((0,))
        return kkt_residual(x, seg, forces, obs, empty, jnp.zeros((0, 2)), active, s_pin)

    v0 = jnp.concatenate([u0, x0])
    g = jax.grad(cost)(v0, theta0)
    A = jax.jacfwd(h)(v0, theta0)
    held = jnp.concatenate([~free, jnp.zeros(x0.shape, bool)])  # bound actuators: v_i fixed
    g = jnp.where(held, 0.0, g)
    A = jnp.where(held[None, :], 0.0, A)
    lam = -jnp.linalg.lstsq(A.T, g)[0]  # the plan's multipliers

    def kkt(v, lam_, theta):
        grad_l = jax.grad(lambda v_: cost(v_, theta) + jnp.dot(lam_, h(v_, theta)))(v)
        grad_l = jnp.where(held, v - v0, grad_l)
        return jnp.concatenate([grad_l, h(v, theta)])

    z_n = v0.shape[0]

    def F(z):
        return kkt(z[:z_n], z[z_n:], theta0)

    z = jnp.concatenate([v0, lam])
    Kz = jax.jacfwd(F)(z)
    Kt = jax.jacfwd(lambda t: kkt(v0, lam, t))(theta0)
    dv = -jnp.linalg.solve(Kz, Kt)[:z_n]

    def outputs(v, theta):
        seg, _, _, _, forces, x = physical(v, theta)
        n, K = body.n_alpha(seg), active.shape[0]
        q = body.assemble(seg, x[:n], body.lengths(seg, forces))
        return {
            "forces": forces,
            "q": q,
            "tip_pose": body.tip_pose(seg, q),
            "contact_force": jnp.where(active, x[n : n + K] * force_unit(seg), 0.0),
            "contact_sigma": jnp.where(active, x[n + K :], 0.0),
        }

    d_v = jax.jacfwd(outputs, argnums=0)(v0, theta0)
    d_t = jax.jacfwd(outputs, argnums=1)(v0, theta0)
    jac = jax.tree.map(lambda a, b: jnp.tensordot(a, dv, axes=1) + b, d_v, d_t)
    return jac, jnp.max(jnp.abs(h(v0, theta0)))


_jacobian_jit = jit(quick(_jacobian))
