"""One quasi-static step and the schedules of many starts (model.md §10): each step an
equilibrium near the last, tracking a reference path of forces."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit
from .._core.tolerances import Tolerances
from ..model import body
from ..planning.assess import assess_candidate
from ..planning.formulation import (
    ALPHA_MAX,
    equalities,
    force_max,
    free_inequalities,
    inequalities,
    n_forces,
    plan_residual,
    to_physical,
    unpack,
    variable_bounds,
    witness_gaps,
    witnesses,
)
from ..planning.problem import PlanningProblem
from ..planning.solve import (
    PLAN_OPTIONS,
    STAGES,
    START_CHUNK,
    chunked_vmap,
    release_floating,
)
from ..solver import SolverOptions, solve_constrained
from ..statics.kernel import arc_modes

VIA_SPREAD = 1.0  # via points are drawn uniformly in [0, VIA_SPREAD * force_max] per actuator

# Weights of one step's cost (on the scaled z: u = N / force_max, alpha in rad): the reference
# forces are tracked closely, its shapes weakly (they only tell the side of an obstacle), and a
# change of shape from the previous step costs a little, so that each step is the equilibrium
# next to the previous one.
TRACK_FORCE = 1e2


TRACK_SHAPE = 1e-4


SMOOTH_SHAPE = 1e-3


# The steps' budget: a step starts next to its answer (the previous step's), so it needs less
# than a plan from a random start; the last step, which reaches the target, gets the same.
TRAJECTORY_OPTIONS = dataclasses.replace(PLAN_OPTIONS, max_steps=8, max_inner_steps=8)


def _step_residual(z, params):
    """One step's cost: the planner's (the target) on the last step, else tracking of the
    reference; and the change of shape from the previous step."""
    problem, stage, ref = params
    u, _, _, y, alpha = unpack(problem, z)
    final = ref["final"]
    track = jnp.concatenate(
        [
            jnp.sqrt(ref["track"]) * (u - ref["u"]),
            jnp.sqrt(TRACK_SHAPE) * (alpha - ref["alpha"]),
        ]
    )
    return jnp.concatenate(
        [
            final * plan_residual(z, (problem, stage)),
            (1.0 - final) * jnp.sqrt(problem.weights.beta1) * y,
            (1.0 - final) * track,
            jnp.sqrt(SMOOTH_SHAPE) * (alpha - ref["alpha_prev"]),
        ]
    )


def _planner_rows(fn):
    """A planner row function of ``(z, (problem, stage))`` taking this module's params."""
    return lambda z, params: fn(z, params[:2])


PREDICTOR_STEPS = 8


def _predicted(problem, z):
    """The start of a step: the previous shape moved by Newton on the equilibrium rows to the
    new forces, the contact forces and places held, and each idle contact (force 0) moved to
    where the backbone comes closest to an obstacle. Without the latter an idle contact drifts
    (nothing holds it in free steps), and when the arm reaches the obstacle the solve would
    rather undo the new forces (they are free variables too) than find the contact."""
    seg = problem.segment
    u, f, c, y, alpha = unpack(problem, z)
    forces, _, cs, cf = to_physical(problem, z)
    L = body.lengths(seg, forces)

    def residual(a):
        q = body.assemble(seg, a, L)
        r = body.equilibrium_residual(seg, q, forces, cs, cf, jnp.zeros((0,)), jnp.zeros((0, 2)))
        return r / body.moment_scale(seg)

    def newton(_, a):
        step = jnp.linalg.solve(jax.jacfwd(residual)(a), residual(a))
        return a - jnp.clip(jnp.nan_to_num(step), -0.5, 0.5)

    moved = jax.lax.fori_loop(0, PREDICTOR_STEPS, newton, alpha)
    ok = jnp.all(jnp.isfinite(moved)) & (jnp.max(jnp.abs(residual(moved))) < 1e-6)
    alpha = jnp.where(ok, jnp.clip(moved, -ALPHA_MAX, ALPHA_MAX), alpha)
    if problem.obstacles.count:
        # an idle contact waits where the backbone comes closest to an obstacle (the lowest
        # gap minima first): there it can take up the load when the arm arrives
        q = body.assemble(seg, alpha, L)
        order = jnp.argsort(witness_gaps(problem, q))
        s_w = jnp.resize(witnesses(problem, q)[order], c.shape)
        c = jnp.where(f == 0.0, s_w, c)
    return jnp.concatenate([u, f, c, y, alpha])


def _solve_step(problem, z_prev, ref, du, contact: bool, options: SolverOptions):
    """Step k: the planner's NLP from the previous step's answer ``z_prev``, the rate limit as
    bounds on u (``du`` per actuator, in u units), the stage schedule of :func:`_solve_one`."""
    m, a = problem.n_contacts, n_forces(problem)
    keep = jnp.ones_like(z_prev) if contact else jnp.ones_like(z_prev).at[a : a + m].set(0.0)
    # the witness rows (each obstacle's gap at its gap minimum) on every step: a step that
    # grazes an obstacle between the check points is as unusable as one that misses the target
    ineq = free_inequalities if problem.obstacles.count else inequalities

    def masked(fn):
        return fn if contact else (lambda z, p: fn(z * keep, p))

    u_prev = z_prev[:a]
    rate_lo, rate_hi = jnp.maximum(u_prev - du, 0.0), jnp.minimum(u_prev + du, 1.0)
    plain = z_prev.at[:a].set(jnp.clip(ref["u"], rate_lo, rate_hi))
    x0 = jnp.where(ref["predict"] > 0, _predicted(problem, plain), plain)

    def stage(z, s):
        lower, upper = variable_bounds(problem, contact, s[1])
        lower, upper = lower.at[:a].set(rate_lo), upper.at[:a].set(rate_hi)
        sol = solve_constrained(
            masked(_step_residual),
            jnp.clip(z, lower, upper),
            (problem, {"heuristics": s[0] * ref["final"]}, ref),
            eq=masked(_planner_rows(equalities)),
            ineq=masked(_planner_rows(ineq)),
            lower=lower,
            upper=upper,
            options=options,
        )
        sol = dataclasses.replace(sol, x=sol.x * keep)
        return sol.x, sol

    _, sols = jax.lax.scan(stage, x0, jnp.asarray(STAGES))
    sol = jax.tree_util.tree_map(lambda v: v[-1], sols)
    if contact:
        sol = dataclasses.replace(sol, x=release_floating(problem, sol.x))
    return sol


def _schedule(problem, z_start, du, ref, contact: bool, tol: Tolerances, options):
    """One start: the steps in order (a scan), each judged by the planner's :func:`_assess`.

    ``ref``: the reference path, arrays with one row a step k = 1..K (``u``, ``alpha``) and
    ``final`` (1 on the last step)."""
    n_steps = ref["u"].shape[0]

    def step(z_prev, r):
        _, _, _, _, alpha_prev = unpack(problem, z_prev)
        sol = _solve_step(problem, z_prev, dict(r, alpha_prev=alpha_prev), du, contact, options)
        return sol.x, sol

    final = (jnp.arange(n_steps) == n_steps - 1).astype(z_start.dtype)
    _, sols = jax.lax.scan(step, z_start, dict(ref, final=final))
    out = jax.vmap(lambda s: assess_candidate(problem, s, tol))(sols)
    out["z"] = sols.x
    return out


def _schedules(problem, z_start, du, refs, contact, tol, options, chunk=START_CHUNK):
    def one(ref):
        return _schedule(problem, z_start, du, ref, contact, tol, options)

    return chunked_vmap(one, refs, chunk)


def _z_of(problem: PlanningProblem, forces, q, contacts) -> np.ndarray:
    """The planner's scaled z of one equilibrium: forces [N], q, contacts (s, force [N])."""
    seg = problem.segment
    m = problem.n_contacts
    u = np.ravel(np.asarray(forces, float) / np.asarray(force_max(problem)))
    f, c = np.zeros(m), np.full(m, 0.5 * body.span(seg))
    for i, (s, force) in enumerate(contacts[:m]):
        f[i], c[i] = force / problem.contact_force_max, s
    alpha = np.asarray(body.alpha_of(seg, jnp.asarray(q, dtype=float)))
    return np.concatenate([u, f, c, np.zeros(m), alpha])


def _reference_paths(problem, z_start, finals, n_starts, n_steps, du, rng):
    """One reference path per start: forces from the start's through a via point (none for the
    first start of each final plan: the straight ramp; then the structured ones of
    :func:`_via`, then random) to a final plan's, an equal L-inf step in every step; shapes
    from the arcs of those forces to the final plan's shape.

    A via point whose path needs more than ``du`` a step is pulled towards the straight line
    until it fits. Returns dict(u (n_starts, K, a), alpha (n_starts, K, n)) and the index of
    the final plan of each start."""
    seg = problem.segment
    a = n_forces(problem)
    n_alpha = body.n_alpha(seg)
    fmax = np.broadcast_to(np.asarray(force_max(problem)), body.force_shape(seg)).ravel()
    u0 = z_start[:a]
    t = np.arange(1, n_steps + 1) / n_steps
    us, alphas, which = [], [], []
    for i in range(n_starts):
        j = i % len(finals)
        u1, alpha1 = finals[j][:a], finals[j][-n_alpha:]
        kind = i // len(finals)
        via = None if kind == 0 else _via(u0, u1, kind, rng)
        for shrink in (1.0, 0.5, 0.25, 0.0):
            if via is None or shrink == 0.0:
                knots = np.stack([u0, u1])
            else:
                mid = 0.5 * (u0 + u1)
                knots = np.stack([u0, mid + shrink * (via - mid), u1])
            legs = np.abs(np.diff(knots, axis=0)).max(axis=1)
            if legs.sum() / n_steps <= np.min(du) * (1.0 - 1e-9) or shrink == 0.0:
                break
        arc = np.concatenate([[0.0], np.cumsum(legs)])
        arc = arc / arc[-1] if arc[-1] > 0 else np.linspace(0.0, 1.0, arc.size)
        u_path = np.stack([np.interp(t, arc, knots[:, d]) for d in range(a)], axis=1)
        forces = u_path.reshape((n_steps, *body.force_shape(seg))) * fmax.reshape(
            body.force_shape(seg)
        )
        arcs = np.asarray(_arc_modes_path(seg, jnp.asarray(forces)))
        w = t[:, None] ** 2  # the plan's shape weighs in towards the end
        us.append(u_path)
        alphas.append((1.0 - w) * arcs + w * alpha1)
        which.append(j)
    return dict(u=np.stack(us), alpha=np.stack(alphas)), np.asarray(which)


def _via(u0, u1, kind: int, rng) -> np.ndarray:
    """The via point of path ``kind`` >= 1 (u units, a flat (2M,) vector): 1 extends first
    (both actuators of a module to the smaller of their final values), 2 moves the larger
    actuator of each module first, 3 the smaller one first; then random, uniform in
    [0, VIA_SPREAD] per actuator."""
    pair0, pair1 = u0.reshape(-1, 2), u1.reshape(-1, 2)
    larger = pair1 == pair1.max(axis=1, keepdims=True)
    if kind == 1:
        return np.repeat(pair1.min(axis=1), 2)
    if kind == 2:
        return np.where(larger, pair1, pair0).ravel()
    if kind == 3:
        return np.where(larger, pair0, pair1).ravel()
    return rng.uniform(0.0, VIA_SPREAD, u0.shape[0])


def _both_ways(refs: dict, n_steps: int) -> dict:
    """Every reference path twice: first followed loosely (forces tracked with weight 1, each
    step started from the previous shape), so that the solve may trade the reference forces
    for a nearby branch; then closely (weight TRACK_FORCE, each step started from the
    predictor :func:`_predicted`), so that the arm keeps to the reference forces."""
    n = refs["u"].shape[0]
    out = {k: np.concatenate([v, v]) for k, v in refs.items()}
    ones = np.ones((n, n_steps))
    out["track"] = np.concatenate([ones, TRACK_FORCE * ones])
    out["predict"] = np.concatenate([0.0 * ones, ones])
    return out


_arc_modes_path = jit(jax.vmap(arc_modes, in_axes=(None, 0)))
