"""Contact-implicit shape planning (report eq. 2, corrected as in model.md §5–6), multi-start.

The decision vector of one start, scaled so that every entry is O(1):

    z = [u (2 M), f (m), c (m), y (m), alpha (M n)]

with u = (N_a1, N_a2) / force_max of each of the M modules (M = 1 for a segment), f the signed
normal contact forces / contact force_max, c the contacts' arm coordinates s (the arc fraction
for a segment, s in [0, M] for an arm), y the complementarity slacks and alpha the curvature
modes, module by module. Every length is eliminated through its module's length condition
L = L0 + N_a / k_axial. The body (segment or arm) is reached through :mod:`smoothcurve.model.body`.

Constraints (all scaled by L0, EI/L0 or the force bounds):
- equilibrium (n rows of report eq. 1) = 0;
- tangency at each contact: f_i * dg/ds(c_i) = 0, so a loaded contact sits at a local
  minimum of the gap and the backbone cannot dip into the obstacle beside it;
- non-penetration gap >= 0 at N_check check points (the nearest obstacle) and at each c_i; with
  contact off also at each obstacle's gap minimum along the backbone (a witness point, found
  afresh at every evaluation and held fixed in the derivatives: :func:`_free_inequalities`),
  so that the best arc cannot graze an obstacle between the check points;
- repulsion lambda_i = F_i . n_out >= 0, n_out the outward normal of the nearest obstacle;
- relaxed complementarity |gap_i * f_i| <= y_i, with the slack bound driven to zero.

Complementarity and tangency are written with the force f_i itself, not with lambda_i: lambda_i
vanishes whenever the backbone normal is perpendicular to n_out, so conditions on lambda alone
let a force float off its obstacle (issue 20). Together they make a nonzero force sit on its
obstacle, tangent to it, where F_i is along n_out; :func:`_assess` checks exactly that.

The solve runs in stages (a Scholtes-type schedule): the first stage keeps the report's
heuristics (contact proximity Q_c, contact-force reward beta_2, slack penalty beta_1 with slack
allowed), the last stage has no heuristics and y = 0, so the returned point satisfies the exact
complementarity gap_i * f_i = 0. Every stage is the same compiled least-squares augmented
Lagrangian (Levenberg–Marquardt inner solves) with different traced weights and bounds.
"""

from __future__ import annotations

import concurrent.futures
import dataclasses
import functools
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._compile.sharding import pad_rows, resolve_devices, run_sharded
from .._core.jit import jit, prng_key, quick
from .._core.names import MODELS, model_for
from .._core.tolerances import Tolerances
from ..contact import adapted as _adapted
from ..contact.shapes import gap_of, gaps, min_gap, nearest, normal_of
from ..model import body
from ..model.energy import _normal
from ..solver import SolverOptions, solve_constrained
from ..statics.solve import _arc_modes
from .problem import PlanningProblem, PlanStatus, Weights  # noqa: F401 (re-exported)
from .result import Contact, PlanResult, _solved_by_cost, _summarise, _summarise_as, _verified  # noqa: F401 (re-exported)
from .verify import _exact_rod_or_none, prefetch_verify, verify_adapted

ALPHA_MAX = 2.0 * np.pi  # rad; the quadrature rule of Segment.n_nodes holds up to here


# --- the formulation, for one start -------------------------------------------------------------


def _unpack(problem: PlanningProblem, z):
    m, n, a = problem.n_contacts, body.n_alpha(problem.segment), _n_forces(problem)
    u = z[0:a]
    f = z[a : a + m]
    c = z[a + m : a + 2 * m]
    y = z[a + 2 * m : a + 3 * m]
    alpha = z[a + 3 * m : a + 3 * m + n]
    return u, f, c, y, alpha


def _n_forces(problem: PlanningProblem) -> int:
    return 2 * body.n_modules(problem.segment)


def _force_max(problem: PlanningProblem):
    """The actuator bound [N] in the shape of the forces: a scalar, or (M, 1) for an arm."""
    fmax = jnp.asarray(problem.force_max)
    return fmax[:, None] if body.is_arm(problem.segment) else fmax


def check_panels(problem: PlanningProblem) -> int:
    """Non-penetration check points per module during the solve: ``n_check`` spread over the
    whole backbone, ceil(n_check / M) on each of the M modules (at the ends of equal panels).

    On the planted three-module suite (20 scenarios, 64 starts, 8 x 8) 20 per module solved
    20/20 at 2.76 s median, 7 per module 20/20 at 1.76 s: the check rows' Jacobian is most of a
    step, and the dense exact check after the solve catches what falls between the points."""
    return -(-problem.n_check // body.n_modules(problem.segment))


def _physical(problem: PlanningProblem, z):
    """(forces [N], q, contact sigma, contact force [N]) from the scaled decision vector."""
    seg = problem.segment
    u, f, c, _, alpha = _unpack(problem, z)
    forces = u.reshape(body.force_shape(seg)) * _force_max(problem)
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
        lam = fi * jnp.dot(_normal(phi), n_out)
        tangent = jnp.stack([jnp.cos(phi), jnp.sin(phi)])
        dg = body.module_length(seg, q, ci) * jnp.dot(n_out, tangent)
        return g, lam, dg, j

    return jax.vmap(one)(c, f_scaled)


def _pose_error(problem: PlanningProblem, q):
    tip = body.tip_pose(problem.segment, q)
    d = tip - problem.target
    return jnp.stack([d[0], d[1], jnp.arctan2(jnp.sin(d[2]), jnp.cos(d[2]))]), tip


def _residual(z, params):
    problem, stage = params
    w, L0 = problem.weights, body.length_scale(problem.segment)
    u, f, c, y, _ = _unpack(problem, z)
    _, q, _, _ = _physical(problem, z)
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


def _equalities(z, params):
    problem, _ = params
    seg = problem.segment
    _, f, c, _, _ = _unpack(problem, z)
    forces, q, cs, cf = _physical(problem, z)
    empty = jnp.zeros((0,))
    r = body.equilibrium_residual(seg, q, forces, cs, cf, empty, jnp.zeros((0, 2)))
    _, _, dg, _ = _contact_geometry(problem, q, c, f)
    return jnp.concatenate([r / body.moment_scale(seg), f * dg / body.length_scale(seg)])


def _inequalities(z, params):
    problem, _ = params
    seg = problem.segment
    _, f, c, y, _ = _unpack(problem, z)
    _, q, _, _ = _physical(problem, z)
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


def _witnesses(problem: PlanningProblem, q):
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


def _witness_gaps(problem: PlanningProblem, q):
    """Gap [m] of each obstacle at its gap minimum along the backbone (:func:`_witnesses`),
    differentiable through the backbone point at fixed s: shape (k,).

    At a minimum d gap / ds = 0, so holding s fixed loses nothing to first order.
    """
    seg = problem.segment
    s = _witnesses(problem, q)
    fr = body.frames(seg, q)

    def one(s_k, k):
        return gap_of(problem.obstacles, k, body.point(seg, q, s_k, fr))

    return jax.vmap(one)(s, jnp.arange(problem.obstacles.count))


def _free_inequalities(z, params):
    """The inequalities with contact off: those of :func:`_inequalities`, and each obstacle's
    gap at its gap minimum along the backbone (a witness point, :func:`_witness_gaps`) >= 0, so
    that the best arc cannot graze an obstacle between the check points."""
    problem, _ = params
    _, q, _, _ = _physical(problem, z)
    witness = _witness_gaps(problem, q) / body.length_scale(problem.segment)
    return jnp.concatenate([_inequalities(z, params), -witness])


def _bounds(problem: PlanningProblem, contact, y_max):
    m, n, a = problem.n_contacts, body.n_alpha(problem.segment), _n_forces(problem)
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


# rad: how unevenly an arm's starts share the tip heading among the modules. Planted arm
# shapes turn unevenly (alpha_1 of (1.7, 1.32, 0.48) for a heading of 3.5 rad); with equal
# shares only (+-0.1) the three-module arm against a wall solved 18/20 (64 starts), and two
# scenarios at no start; with every other start spread by +-0.8, those two at 7-8 starts each
SHARE_SPREAD = 0.8


@quick
def _random_starts(problem: PlanningProblem, key, n_starts, contact):
    seg = problem.segment
    m, n, M = problem.n_contacts, seg.n_modes, body.n_modules(seg)
    ku, kf, kc, ka, kb = jax.random.split(key, 5)
    u = jax.random.uniform(ku, (n_starts, 2 * M))
    f = jax.random.uniform(kf, (n_starts, m), minval=-1.0, maxval=1.0) * (1.0 if contact else 0.0)
    c = jax.random.uniform(kc, (n_starts, m), minval=0.05, maxval=M - 0.05)
    y = jnp.zeros((n_starts, m))
    # the tip heading is exactly the sum of the modules' alpha_1, so each starts near its share
    # of the target heading (anywhere within pi of it when the heading has no weight); the
    # higher modes span the range seen in contact shapes (|alpha_k| up to about 4.5 on the
    # planted suite)
    spread = jnp.where(jnp.asarray(problem.weights.Q)[2] > 0, 0.1, jnp.pi)
    a1 = problem.target[2] / M + spread * jax.random.uniform(
        ka, (n_starts, M, 1), minval=-1, maxval=1
    )
    if M > 1:  # every other start shares the heading unevenly among the modules (same sum)
        d = jax.random.uniform(
            jax.random.fold_in(key, 7), (n_starts, M, 1), minval=-SHARE_SPREAD, maxval=SHARE_SPREAD
        )
        a1 = a1 + (d - d.mean(axis=1, keepdims=True)) * (jnp.arange(n_starts) % 2)[:, None, None]
    rest = jax.random.uniform(kb, (n_starts, M, n - 1), minval=-3.0, maxval=3.0)
    if M > 1:  # shorter modules bend less each: planted arm shapes have |alpha_3..| < 1
        rest = rest * jnp.concatenate([jnp.ones(1), jnp.full(n - 2, 1.0 / 3.0)])
    alpha = jnp.concatenate([jnp.clip(a1, -ALPHA_MAX, ALPHA_MAX), rest], axis=2)
    return jnp.concatenate([u, f, c, y, alpha.reshape(n_starts, M * n)], axis=1)


_SEED_GRID = 100  # backbone points per module searched for each start's contact


def _reaching_start(problem: PlanningProblem, z):
    """Move one random start onto a shape whose tip is at the target, touching where it is
    closest to an obstacle, with the forces that best balance it.

    1. Keep every alpha_1 (the turns) and alpha_3..alpha_n; Newton on (a, L) puts the tip at
       the target position, with alpha_2 = a in every module and the total length L shared
       among the modules in proportion to their L0 (for one segment: alpha_2 and L).
    2. Put contact i at the i-th lowest local minimum of the gap along the backbone.
    3. The equilibrium rows are linear in each module's N_a2 - N_a1 and in the contact forces
       (N_a1 + N_a2 is fixed by L): solve them in the least-squares sense, then clip to the
       bounds.

    Returns (z, ok); ok is False when Newton did not land within 1e-6 L0 with admissible
    lengths and alpha_2, and the caller keeps the random start. Needs n_modes >= 2 and an
    obstacle.
    """
    seg = problem.segment
    n, m, M = seg.n_modes, problem.n_contacts, body.n_modules(seg)
    u, f, c, y, alpha = _unpack(problem, z)
    A = alpha.reshape(M, n)
    L0 = jnp.atleast_1d(seg.L0)
    L0_total = jnp.sum(L0)
    L_max = L0 + 2.0 * jnp.atleast_1d(problem.force_max) / seg.k_axial

    def module_lengths(v):  # the total length v[1] shared in proportion to L0
        return L0 + (v[1] - L0_total) * (L0 / L0_total)

    def shape(v):  # v = (a, L): alpha_2 of every module and the total length
        modes = A.at[:, 1].set(v[0])
        L = module_lengths(v)
        return body.assemble(seg, modes.ravel(), L if body.is_arm(seg) else L[0])

    def tip_error(v):
        return body.tip_pose(seg, shape(v))[:2] - problem.target[:2]

    def newton(_, v):
        step = jnp.linalg.solve(jax.jacfwd(tip_error)(v), tip_error(v))
        return v - jnp.clip(jnp.nan_to_num(step), -1.0, 1.0)

    v0 = jnp.stack([A[0, 1], 0.5 * (L0_total + jnp.sum(L_max))])
    v = jax.lax.fori_loop(0, 12, newton, v0)
    q = shape(v)
    L = module_lengths(v)
    ok = jnp.linalg.norm(tip_error(v)) <= 1e-6 * L0_total
    ok = ok & jnp.all(L >= L0) & jnp.all(L <= L_max) & (jnp.abs(v[0]) <= ALPHA_MAX)
    # contacts at the lowest local minima of the gap (interior grid points)
    pts = body.grid_points(seg, q, _SEED_GRID)
    g = jax.vmap(lambda p: nearest(problem.obstacles, p)[0])(pts)
    interior = g[1:-1]
    is_min = (interior <= g[:-2]) & (interior <= g[2:])
    order = jnp.argsort(jnp.where(is_min, interior, jnp.inf))[:m]
    found = jnp.take(is_min, order)
    c_new = jnp.where(found, (order + 1) / _SEED_GRID, c)
    # forces: -EI_j/L_j W alpha_j + d_j D_j e_1 + sum_i F_i J_ij^T n_i = 0, D_j = N_a2 - N_a1
    fr = body.frames(seg, q)
    phi = jax.vmap(lambda s: body.heading(seg, q, s, fr))(c_new)
    cols = jax.vmap(lambda s, p: body.alpha_jacobian(seg, q, s).T @ _normal(p))(c_new, phi)
    turns = jnp.zeros((M * n, M)).at[body.turn_index(seg), jnp.arange(M)].set(jnp.atleast_1d(seg.d))
    A_eq = jnp.concatenate([turns, (cols * found[:, None]).T], axis=1)
    stiff = jnp.repeat(jnp.atleast_1d(seg.EI) / L, n)
    b = stiff * body.weights(seg) * body.alpha_of(seg, q)
    sol = jnp.linalg.lstsq(A_eq, b)[0]
    total = jnp.atleast_1d(seg.k_axial) * (L - L0)
    forces = 0.5 * jnp.stack([total - sol[:M], total + sol[:M]], axis=1)  # (M, 2)
    fmax = jnp.atleast_1d(problem.force_max)[:, None]
    u_new = jnp.clip(forces / fmax, 0.0, 1.0).ravel()
    f_new = jnp.where(found, jnp.clip(sol[M:] / problem.contact_force_max, -1.0, 1.0), f)
    z_new = jnp.concatenate([u_new, f_new, c_new, y, body.alpha_of(seg, q)])
    ok = ok & jnp.all(jnp.isfinite(z_new))
    return jnp.where(ok, z_new, z), ok


@functools.partial(jit, static_argnames=("n_starts", "contact"))
def _initial_guesses(problem: PlanningProblem, key, n_starts, contact):
    """The starts: random, then (with contact) moved onto target-reaching contact shapes.

    On the 20-scenario planted suite (64 starts, seed i for scenario i) the reaching starts
    raised the fraction of starts solved from 19% to 72%; a start whose Newton step fails stays
    random (about a quarter of them).
    """
    z = _random_starts(problem, key, n_starts, contact)
    return jax.vmap(lambda zi: _reached(problem, zi, contact))(z)


def _reached(problem: PlanningProblem, z, contact: bool):
    """One random start moved onto a reaching contact shape (:func:`_reaching_start`) when
    contact is on and there are modes to move; the planner does this inside its own program,
    so that the program that draws the starts is tiny and every start count shares the
    planner's (see :func:`_run`)."""
    if not contact or problem.segment.n_modes < 2:
        return z
    return _reaching_start(problem, z)[0]


# The budget, from benchmarks/plan_options.py (20 planted scenarios, 64 reaching starts, 2
# cores; outer x inner steps, scenarios solved, median batch): 8 x 15 20/20 0.38 s, 6 x 10 20/20
# 0.21 s, 6 x 5 20/20 0.11 s, 6 x 3 20/20 0.09 s, 4 x 5 17/20 0.11 s. Short inexact inner solves
# lose nothing (each outer step updates the multipliers anyway), and the batch runs as long as
# its slowest start, so a small inner cap is what makes it fast. rho_init = 1e3 with a 0.01
# decrease test halves the outer steps of good starts (about 10 -> 4-6).
PLAN_OPTIONS = SolverOptions(
    least_squares=True,
    max_steps=6,
    max_inner_steps=5,
    rho_init=1e3,
    violation_decrease=0.01,
    inner_tol_init=1e-6,
    feasibility_tol=1e-10,
    complementarity_tol=1e-10,
    stationarity_tol=1e-7,
)
# Contact off, the best a start can do is an arc grazing the obstacle, which the check points
# only approach slowly: it keeps the longer budget (8 x 15) the planner had before the reaching
# starts, so that its plan is an equilibrium (at 6 x 10 the example's was not, to 1.4e-8 N m).
FREE_PLAN_OPTIONS = dataclasses.replace(PLAN_OPTIONS, max_steps=8, max_inner_steps=15)
# An arm has M times the unknowns and its contacts may sit on any module: on the planted
# three-module suite (benchmarks/planning_suite.py, 20 scenarios, 64 starts, before
# verification, 2-core AMD EPYC), 7 check points per module: 8 x 8 solved 20/20 at 1.76 s,
# 8 x 6 20/20 at 1.39 s, 6 x 6 20/20 at 1.09 s, 7 x 5 18/20 at 1.08 s, 6 x 5 18/20 at 0.94 s;
# 20 per module: 8 x 8 20/20 at 2.76 s, 8 x 5 19/20 at 1.72 s
ARM_PLAN_OPTIONS = dataclasses.replace(PLAN_OPTIONS, max_steps=6, max_inner_steps=6)
# Two or more contacts: each start must find every contact's branch, and few starts do. On the
# planted two-contact suites (64 starts, 2-core AMD EPYC) 8 x 10 solved, for one module, a wall
# and a post 20/20 and two posts 19/20 (6 x 5: 19/20 and 18/20, at about 0.85 of the time), and
# for three modules a wall and a post 18/20 (6 x 6: 17/20, at about 0.6 of the time)
MULTI_CONTACT_STEPS = {"max_steps": 8, "max_inner_steps": 10}
# (heuristics on/off, slack bound): a Scholtes-type schedule ending at exact complementarity
_STAGES = ((1.0, 1.0), (0.0, 0.0))


def _solve_one(problem: PlanningProblem, z0, contact: bool, options: SolverOptions):
    """Run the stages with one compiled solve (a scan over the stage parameters).

    With contact off the contact forces are held at exactly zero: every function sees z with
    its f entries masked, so a loosely converged bound cannot leak a small force into the plan.
    """
    stages = jnp.asarray(_STAGES)
    m, a = problem.n_contacts, _n_forces(problem)
    keep = jnp.ones_like(z0) if contact else jnp.ones_like(z0).at[a : a + m].set(0.0)

    def masked(fn):
        return fn if contact else (lambda z, p: fn(z * keep, p))

    # With one mode every shape is an arc, contact or not, and it can graze an obstacle between
    # the check points (the behind_obstacle example at n_modes = 1: every start ended 1.5 mm
    # deep, PENETRATION, instead of the honest NOT_REACHED): it gets the witness rows too.
    witness = not contact or problem.segment.n_modes == 1
    ineq = _free_inequalities if witness and problem.obstacles.count > 0 else _inequalities

    def stage(z, s):
        lower, upper = _bounds(problem, contact, s[1])
        sol = solve_constrained(
            masked(_residual),
            jnp.clip(z, lower, upper),
            (problem, {"heuristics": s[0]}),
            eq=masked(_equalities),
            ineq=masked(ineq),
            lower=lower,
            upper=upper,
            options=options,
        )
        sol = dataclasses.replace(sol, x=sol.x * keep)
        return sol.x, sol

    _, sols = jax.lax.scan(stage, z0, stages)
    sol = jax.tree_util.tree_map(lambda a: a[-1], sols)
    if contact:
        sol = dataclasses.replace(sol, x=_release_floating(problem, sol.x))
    return sol


RELEASE_GAP = 1e-6  # L0: a contact farther than this from every obstacle touches nothing
RELEASE_STEPS = 8


def _release_floating(problem: PlanningProblem, z):
    """Drop the forces of contacts that touch nothing, and re-balance the shape without them.

    The relaxed complementarity |gap f| <= y can end with a tiny force (say 1e-5 N) at a contact
    that sits millimetres off the obstacle: a start that wants no contact at all. Such a force
    is released (set to 0) and Newton on the equilibrium rows, with the actuator forces fixed,
    moves alpha to the nearby equilibrium without it. The result is judged like any other by
    :func:`_assess`; contacts that touch are left as they are.
    """
    seg = problem.segment
    u, f, c, y, alpha = _unpack(problem, z)
    forces, q, cs, _ = _physical(problem, z)
    g, _, _, _ = _contact_geometry(problem, q, c, f)
    off = jnp.abs(g) > RELEASE_GAP * body.length_scale(seg)
    f_kept = jnp.where(off, 0.0, f)
    L = body.lengths(seg, forces)

    def residual(a):
        q_a = body.assemble(seg, a, L)
        cf = f_kept * problem.contact_force_max
        empty = jnp.zeros((0,))
        r = body.equilibrium_residual(seg, q_a, forces, cs, cf, empty, jnp.zeros((0, 2)))
        return r / body.moment_scale(seg)

    def newton(_, a):
        step = jnp.linalg.solve(jax.jacfwd(residual)(a), residual(a))
        return a - jnp.clip(jnp.nan_to_num(step), -0.5, 0.5)

    released = jax.lax.fori_loop(0, RELEASE_STEPS, newton, alpha)
    alpha = jnp.where(jnp.any(off), jnp.clip(released, -ALPHA_MAX, ALPHA_MAX), alpha)
    return jnp.concatenate([u, f_kept, c, y, alpha])


LOCAL_MIN_STEP = 1e-3  # arc fraction either side of a contact for its local-minimum test


def _judge_contacts(problem: PlanningProblem, q, c, f_N, tol: Tolerances):
    """Judge each contact force itself (model.md §5, issue 20), in the problem's units.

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
        normal = _normal(body.heading(seg, q, ci, fr))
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


def _assess(problem: PlanningProblem, sol, tol: Tolerances):
    """Check one candidate in the problem's units (:mod:`smoothcurve._core.tolerances`).

    Inactive contacts (|f| at most ``tol.contact_force`` of the bound) are dropped: their force
    is reported as 0 and the equilibrium must hold without them. Non-penetration is the exact
    check of :func:`min_gap` along the whole backbone.
    """
    seg = problem.segment
    z = sol.x
    forces, q, cs, cf = _physical(problem, z)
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


START_CHUNK = 256  # starts solved at once; more run one chunk after another (bounded memory)


def _chunked_vmap(fn, xs, chunk: int):
    """``fn`` over the leading axis of the pytree ``xs``: one start after another on the CPU,
    else a ``vmap``, at most ``chunk`` rows at a time.

    On the CPU the starts run in sequence (``lax.map``): under ``vmap`` every while loop runs
    as long as its slowest member, and batching the nested solver loops is most of the trace.
    On the built-in example (64 starts, 2-core AMD EPYC, ``benchmarks/planner_program.py``)
    sequence against ``vmap``: trace 5.1 s against 9.3 s, XLA 14.5 s against 14.0 s, run 0.21
    s against 0.18 s, 14.0k against 15.2k lines of StableHLO.

    Elsewhere (an accelerator), up to ``chunk`` rows this is a plain ``vmap``. Beyond, the
    rows are padded (with copies of the first) to whole chunks and run by a ``lax.map`` over
    the chunks, so that peak memory stays that of one chunk and the compiled body is the same
    for every chunk.
    """
    if jax.default_backend() == "cpu":
        return jax.lax.map(fn, xs)
    n = jax.tree.leaves(xs)[0].shape[0]
    if n <= chunk:
        return jax.vmap(fn)(xs)
    k = -(-n // chunk)
    padded, _ = pad_rows(xs, chunk)
    split = jax.tree.map(lambda a: a.reshape(k, chunk, *a.shape[1:]), padded)
    out = jax.lax.map(jax.vmap(fn), split)
    return jax.tree.map(lambda a: a.reshape(k * chunk, *a.shape[2:])[:n], out)


def _answer(problem: PlanningProblem, z0, contact: bool, tol: Tolerances, options, reach=True):
    """One random start ``z0`` moved onto a reaching shape (:func:`_reached`; not with
    ``reach=False``, for benchmarks), solved and assessed (:func:`_assess`).

    With contact off, the equilibrium of any forces is known exactly: each module an arc
    (main-text model). A start whose solve ends off an equilibrium, or penetrating, is replaced
    by the arcs of its own forces when they clear every obstacle on the dense check, else by
    those of the largest share of its forces that clears (:func:`_shrunk_arcs`), so that its
    answer is a true contact-free equilibrium: SOLVED or NOT_REACHED (unless even the
    unpressurised rest shape penetrates).
    """
    z0 = _reached(problem, z0, contact) if reach else z0
    sol = _solve_one(problem, z0, contact, options)
    out = _assess(problem, sol, tol)
    if contact or problem.obstacles.count == 0 or problem.segment.follower_force:
        return out
    forces, _, _, _ = _physical(problem, sol.x)
    forces = jnp.clip(forces, 0.0, _force_max(problem))  # as _assess reads them
    arc = _assess(problem, dataclasses.replace(sol, x=_arcs_z(problem, sol.x, forces)), tol)

    def free(status):
        return (status == PlanStatus.SOLVED) | (status == PlanStatus.NOT_REACHED)

    use = free(arc["status"]) & ~free(out["status"])
    out = jax.tree.map(lambda a, b: jnp.where(use, b, a), out, arc)
    # When the arcs of its forces penetrate too, the start falls back on the arcs of t times
    # its forces, t the largest that clears (bisection, t = 0 the rest shape): NOT_REACHED with
    # a clear backbone. A lax.cond, so that on the CPU a start that needs none pays nothing.
    return jax.lax.cond(
        free(out["status"]),
        lambda: out,
        lambda: _shrunk_arcs(problem, sol, forces, tol),
    )


def _arcs_z(problem: PlanningProblem, x, forces):
    """The decision vector x with the given forces [N] and their contact-free arcs."""
    seg = problem.segment
    modes = _arc_modes(seg, forces)
    start = _n_forces(problem) + 3 * problem.n_contacts  # where alpha begins in z
    x = x.at[: _n_forces(problem)].set(jnp.ravel(forces / _force_max(problem)))
    return x.at[start : start + modes.shape[0]].set(modes)


SHRINK_BISECTIONS = 6  # halvings of the force scale t in [0, 1] of the contact-free fallback


def _shrunk_arcs(problem: PlanningProblem, sol, forces, tol: Tolerances):
    """The assessed arcs of t * forces, t in [0, 1] the largest (to 1 / 2^SHRINK_BISECTIONS)
    whose backbone clears every obstacle on the dense check; t = 0 when none does."""
    seg = problem.segment
    margin = -tol.penetration * body.length_scale(seg)

    def arcs(t):
        return _arcs_z(problem, sol.x, t * forces)

    def clears(t):
        _, q, _, _ = _physical(problem, arcs(t))
        return min_gap(seg, q, problem.obstacles, tol.dense_points)[0] >= margin

    def step(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        ok = clears(mid)
        return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)

    t, _ = jax.lax.fori_loop(0, SHRINK_BISECTIONS, step, (jnp.asarray(0.0), jnp.asarray(1.0)))
    return _assess(problem, dataclasses.replace(sol, x=arcs(t)), tol)


def _plan_batch(
    problem: PlanningProblem,
    z0s,
    contact: bool,
    tol: Tolerances,
    options: SolverOptions,
    chunk: int = START_CHUNK,
    reach: bool = True,
):
    def one(z0):
        return _answer(problem, z0, contact, tol, options, reach)

    return _chunked_vmap(one, z0s, chunk)


_STATIC = ("contact", "tol", "options", "chunk")
_plan_batch_jit = jit(_plan_batch, static_argnames=(*_STATIC, "reach"))


def _plan_rows(rows, treedef, contact, tol, options, chunk=START_CHUNK):
    """Plan rows of (problem, start): ``rows = (leaves, z0s)``, every leaf of a problem
    stacked along the rows (one row per problem x start), at most ``chunk`` rows at a time.

    The problems travel as stacked leaves: a PlanningProblem of batched arrays is only valid
    inside the trace (its fields are validated as scalars when concrete).
    """
    leaves, z0s = rows

    def one(row):
        problem = jax.tree.unflatten(treedef, row[0])
        return _answer(problem, row[1], contact, tol, options)

    return _chunked_vmap(one, (leaves, z0s), chunk)


_plan_rows_jit = jit(_plan_rows, static_argnames=("treedef", *_STATIC))


def plan(
    problem: PlanningProblem,
    key,
    n_starts: int = 64,
    *,
    contact: bool = True,
    tolerances: Tolerances = Tolerances(),  # noqa: B008
    options: SolverOptions | None = None,
    verify: bool = True,
    chunk: int = START_CHUNK,
    exact: bool | None = None,
    devices=None,
    model: str | None = None,
) -> PlanResult:
    """Plan forces, contacts and shape so the tip reaches ``problem.target``.

    Runs ``n_starts`` initial guesses drawn from the PRNG ``key`` (random, then moved onto
    shapes whose tip is at the target and which touch an obstacle where they come closest to
    it) in one jitted ``vmap`` call and checks each candidate on a dense backbone. The same key
    gives the same result; a second problem with the same :attr:`PlanningProblem.key` and
    ``n_starts`` reuses the compile. ``compile_s`` and ``solve_s`` include the starts.

    Args:
        problem: the :class:`PlanningProblem`.
        key: a ``jax.random`` key, or an int seed.
        n_starts: number of random starts, >= 1.
        contact: False fixes every contact force at zero (obstacles stay solid): report Fig. 4a.
        tolerances: what counts as solved.
        options: the augmented-Lagrangian settings of every stage; by default
            ``PLAN_OPTIONS``, or ``FREE_PLAN_OPTIONS`` with contact off.
        verify: check the best solved plans with the forward statics
            (:func:`smoothcurve.verify`); SOLVED then means that the statics holds the plan.
        chunk: starts solved at once; more run one chunk after another, so that peak memory
            is bounded whatever ``n_starts`` (the result is the same, up to rounding).
        exact: with ``verify``, also apply the plan's forces to the exact elastic rod
            (``verification.exact_rod``, :func:`smoothcurve.planning.verify.exact_rod_check`); None
            (default) does so when SciPy is installed. It measures the model's error on the
            real rod and does not change the status.
        devices: the local devices the starts are spread over (``shard_map``): None (default)
            uses all of them, an int the first that many, or give a sequence of devices. With
            one device the compiled program is also kept on disk
            (:mod:`smoothcurve._compile.cache`).
        model: "contact-adapted" (:mod:`smoothcurve.contact.adapted`) or "global" (the report's
            whole-module modes); None (default) is "contact-adapted", or "global" for a
            follower-force segment. Contact-adapted: the starts run in the global model, which
            finds the contact branch, and the best of them (solved, or closest) is then
            re-solved with each module split at its contacts, so that the plan holds on the
            exact rod (the global model misses it by 2.7% of L on the example); ``pieces``
            holds the shape. Without contact both are the same (the arcs are exact).
    """
    model = _check_model(model, problem)
    devices = resolve_devices(devices)
    _check_n_starts(n_starts)
    _check_chunk(chunk)
    key = prng_key(key) if isinstance(key, int) else key
    contact = contact and problem.obstacles.count > 0  # nothing to lean on without obstacles
    options = _default_options(options, contact, problem)
    static = dict(contact=contact, tol=tolerances, options=options, chunk=chunk)
    if len(devices) == 1:  # what the plan needs compiles in background threads meanwhile, in
        # the order it is needed: the planner while this thread makes the starts, then the
        # refinement, the statics last
        _prefetch_planner(problem, static)
        if model == _adapted.MODEL and contact:
            _adapted.prefetch(problem)
        if verify:
            prefetch_verify(problem)
    (z0s,), seed_compile_s, seed_s = _timed_starts([problem], [key], n_starts, contact)
    if len(devices) == 1:
        starts, compile_s, solve_s = _run(_plan_batch_jit, (problem,), z0s, static)
    else:
        starts, compile_s, solve_s = run_sharded(_plan_batch, (problem,), z0s, static, devices)
    compile_s, solve_s = compile_s + seed_compile_s, solve_s + seed_s
    result = _summarise(problem, starts, compile_s, solve_s, contact, n_starts)
    if model == _adapted.MODEL and contact:
        return _adapted_answer(result, tolerances, verify, exact)
    if model == _adapted.MODEL:
        result = dataclasses.replace(result, model_note="no contact: its arcs are exact")
    if not verify:
        return result
    result = _verified([result], tolerances)[0]
    if result.verification is None:
        return result
    return _with_exact_rod(result, exact)


def _with_exact_rod(result, exact):
    t0 = time.perf_counter()
    rod = _exact_rod_or_none(result, exact)
    return dataclasses.replace(
        result,
        verification=dataclasses.replace(result.verification, exact_rod=rod),
        verify_s=result.verify_s + time.perf_counter() - t0,
    )


ADAPT_TRIES = 4  # global candidates refined, of the solved (cheapest first) and of the closest


def _check_model(model, problem) -> str:
    """The model a plan uses (see :func:`plan`), or a ValueError."""
    model = model_for(model, problem.segment.follower_force)
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(map(repr, MODELS))}, got {model!r}")
    if model == _adapted.MODEL and problem.segment.follower_force:
        raise ValueError(
            "the contact-adapted model is built for the main-text actuation; a Segment with "
            "follower_force=True plans with model='global'"
        )
    return model


def _adapted_candidates(result) -> list:
    starts = result.starts
    solved = list(_solved_by_cost(starts)[:ADAPT_TRIES])
    feasible = np.flatnonzero(starts["status"] == PlanStatus.NOT_REACHED)
    L0 = float(body.length_scale(result.problem.segment))
    err = starts["position_error"][feasible] / L0 + starts["heading_error"][feasible]
    return solved + list(feasible[np.argsort(err, kind="stable")][:ADAPT_TRIES])


def _adapted_status(problem, ref, tol: Tolerances):
    """(status, position error [m], heading error [rad]) of a contact-adapted answer."""
    L0 = float(body.length_scale(problem.segment))
    d = ref.tip_pose - np.asarray(problem.target)
    pos, head = float(np.hypot(d[0], d[1])), float(abs(np.arctan2(np.sin(d[2]), np.cos(d[2]))))
    if not (np.isfinite(ref.residual) and np.all(np.isfinite(ref.tip_pose))):
        status = PlanStatus.NONFINITE
    elif ref.residual > tol.equilibrium or not ref.in_bounds:
        status = PlanStatus.NOT_IN_EQUILIBRIUM
    elif ref.min_gap < -tol.penetration * L0:
        status = PlanStatus.PENETRATION
    elif not ref.repulsion_ok:
        status = PlanStatus.CONTACT_INVALID
    elif pos > tol.position * L0 or head > tol.heading:
        status = PlanStatus.NOT_REACHED
    else:
        status = PlanStatus.SOLVED
    return status, pos, head


def _adapted_answer(result, tol: Tolerances, verify: bool, exact):
    """Refine global candidates in the contact-adapted model (:func:`plan`'s ``model``): the
    first that solves (and, with ``verify``, whose adapted statics holds it), else the
    reachable one closest to the target; the global answer stays when none refines. The
    refinement's time (its compile included, on a first call) joins ``solve_s``."""
    refine_s = verify_s = 0.0
    problem = result.problem
    seg = problem.segment
    L0 = float(body.length_scale(seg))
    best, note = None, "no start of the global model to refine"
    for k in _adapted_candidates(result):
        cand = _summarise_as(result, int(k))
        contacts = [(c.module, c.sigma, c.force, c.obstacle) for c in cand.contacts]
        if not contacts:
            note = "the global answer touches nothing: its arcs are exact"
            continue
        t1 = time.perf_counter()
        ref = _adapted.refine_plan(problem, cand.q, cand.forces, contacts)
        refine_s += time.perf_counter() - t1
        status, pos, head = _adapted_status(problem, ref, tol)
        if status not in (PlanStatus.SOLVED, PlanStatus.NOT_REACHED):
            note = f"the contact-adapted refinement failed: {status.message}"
            continue
        contacts = [
            Contact(float(c), float(f), int(o), int(j))
            for j, c, f, o in zip(
                ref.contact_module,
                ref.contact_sigma,
                ref.contact_force,
                ref.contact_obstacle,
                strict=True,
            )
        ]
        adapted = dataclasses.replace(
            cand,
            status=status,
            forces=ref.forces if body.is_arm(seg) else ref.forces[0],
            q=ref.global_q(seg),
            contacts=contacts,
            tip_pose=ref.tip_pose,
            position_error=pos,
            heading_error=head,
            model=_adapted.MODEL,
            pieces=ref.pieces,
            verification=None,
        )
        if status == PlanStatus.SOLVED and verify:
            t1 = time.perf_counter()
            v = verify_adapted(adapted, tolerances=tol)
            verify_s += time.perf_counter() - t1
            adapted = dataclasses.replace(adapted, verification=v)
            if not v.holds:
                adapted = dataclasses.replace(adapted, status=PlanStatus.VERIFICATION_FAILED)
        err = pos / L0 + head
        if best is None or _better(adapted, err, best):
            best = (adapted, err)
        if adapted.status == PlanStatus.SOLVED:
            break
    timing = dict(solve_s=result.solve_s + refine_s, verify_s=verify_s, refine_s=refine_s)
    if best is None:
        return dataclasses.replace(result, model_note=note, **timing)
    out = dataclasses.replace(best[0], **timing)
    return _with_exact_rod(out, exact) if out.verification is not None else out


def _better(adapted, err, best) -> bool:
    rank = {PlanStatus.SOLVED: 0, PlanStatus.VERIFICATION_FAILED: 1, PlanStatus.NOT_REACHED: 2}
    return (rank[adapted.status], err) < (rank[best[0].status], best[1])


def plan_batch(
    problems,
    key,
    n_starts: int = 16,
    *,
    contact: bool = True,
    tolerances: Tolerances = Tolerances(),  # noqa: B008
    options: SolverOptions | None = None,
    verify: bool = True,
    chunk: int = START_CHUNK,
    devices=None,
    model: str | None = None,
) -> list[PlanResult]:
    """Plan many problems at once: one compiled call over problems x starts (a ``vmap`` of rows).

    The problems must share :attr:`PlanningProblem.key` (modes, contacts, check points and the
    number of obstacles); their targets, obstacles, bounds, weights and segment values may differ.
    Problem ``i`` gets the starts of ``plan(problems[i], jax.random.fold_in(key, i), n_starts)``
    and the same result, up to floating-point reassociation in the batch. ``key`` may also be a
    sequence of keys (or int seeds), one per problem: then problem ``i`` gets the starts of
    ``plan(problems[i], key[i], n_starts)``, whatever else is in the batch.

    The problems x starts rows are spread over ``devices`` (see :func:`plan`; by default every
    local device), padded to a multiple of the device count; the statuses and shapes are those
    of the one-device call.

    Returns one :class:`PlanResult` a problem; their ``compile_s`` and ``solve_s`` are those of
    the whole batch [s] (the starts included). ``verify=True`` (the default) checks every solved
    plan with the forward statics, all problems in one compiled call a round (see
    :func:`plan`); their ``verify_s`` is that of the whole batch. With ``verify=False`` each
    result says that it was not verified. Problems x starts run in chunks of about ``chunk``
    starts (see :func:`plan`). ``model`` as in :func:`plan`: the contact-adapted model (the
    default) refines each problem's answer as :func:`plan` does, one problem after another
    (every problem with as many contacts shares the compiled kernels, in whichever modules they
    lie), without the exact-rod check.
    """
    problems = list(problems)
    if not problems or not all(isinstance(p, PlanningProblem) for p in problems):
        raise ValueError("problems must be a non-empty sequence of PlanningProblem")
    model = [_check_model(model, p) for p in problems][0]  # one key: one follower_force
    shapes = {p.key for p in problems}
    if len(shapes) > 1:
        raise ValueError(
            "plan_batch needs problems of one static shape (PlanningProblem.key: n_modes, "
            f"n_nodes, follower_force, n_contacts, n_check, obstacle count); got {sorted(shapes)}"
        )
    _check_n_starts(n_starts)
    _check_chunk(chunk)
    devices = resolve_devices(devices)
    keys = _problem_keys(key, len(problems))
    contact = contact and problems[0].obstacles.count > 0
    flat = [jax.tree.flatten(p) for p in problems]
    treedef = flat[0][1]
    # one row per problem x start: every problem leaf repeated over that problem's starts
    leaves = [
        jnp.repeat(jnp.stack(column), n_starts, axis=0)
        for column in zip(*(f[0] for f in flat), strict=True)
    ]
    z0s, seed_compile_s, seed_s = _timed_starts(problems, keys, n_starts, contact)
    z0s = jnp.concatenate(z0s)
    options = _default_options(options, contact, problems[0])
    static = dict(treedef=treedef, contact=contact, tol=tolerances, options=options, chunk=chunk)
    if len(devices) == 1:
        out, compile_s, solve_s = _run(_plan_rows_jit, (), (leaves, z0s), static)
    else:
        out, compile_s, solve_s = run_sharded(_plan_rows, (), (leaves, z0s), static, devices)
    compile_s, solve_s = compile_s + seed_compile_s, solve_s + seed_s
    out = {k: v.reshape(len(problems), n_starts, *v.shape[1:]) for k, v in out.items()}
    results = [
        _summarise(p, {k: v[i] for k, v in out.items()}, compile_s, solve_s, contact, n_starts)
        for i, p in enumerate(problems)
    ]
    if model == _adapted.MODEL and contact:
        return [_adapted_answer(r, tolerances, verify, exact=False) for r in results]
    return _verified(results, tolerances) if verify else results


def _problem_keys(key, n_problems: int) -> list:
    """One PRNG key per problem: ``fold_in(key, i)`` from one key or int seed, or the given
    sequence of keys or int seeds (one per problem)."""
    if isinstance(key, (list, tuple)):
        if len(key) != n_problems:
            raise ValueError(f"key: {len(key)} keys for {n_problems} problems (one per problem)")
        return [prng_key(k) if isinstance(k, int) else k for k in key]
    key = prng_key(key) if isinstance(key, int) else key
    return [jax.random.fold_in(key, i) for i in range(n_problems)]


def _prefetch_planner(problem: PlanningProblem, static: dict) -> None:
    """Start building the CPU planner program that :func:`_run` will ask for (one block of
    starts, whatever their number), before the starts exist: only their shape counts."""
    if jax.default_backend() != "cpu":
        return
    n_z = _n_forces(problem) + 3 * problem.n_contacts + body.n_alpha(problem.segment)  # _unpack
    block = jax.ShapeDtypeStruct((START_BLOCK, n_z), jnp.float64)
    _cache.prefetch(_plan_batch_jit, (problem, block), dict(static, chunk=START_CHUNK))


def _timed_starts(problems, keys, n_starts, contact):
    """Every problem's starts, and the seconds spent compiling (or loading) and making them."""
    t0 = time.perf_counter()
    static = dict(n_starts=n_starts, contact=contact)
    args = (problems[0], keys[0])
    program = _cache.compiled(_random_starts, args, static)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    z0s = [jax.block_until_ready(program(p, k)) for p, k in zip(problems, keys, strict=True)]
    return z0s, compile_s, time.perf_counter() - t0


def _default_options(options, contact, problem=None):
    if options is None:
        one_mode = problem is not None and problem.segment.n_modes == 1
        if not contact or one_mode:  # one mode: arcs with witness rows, as with contact off
            return FREE_PLAN_OPTIONS
        arm = problem is not None and body.n_modules(problem.segment) > 1
        options = ARM_PLAN_OPTIONS if arm else PLAN_OPTIONS
        if problem is not None and problem.n_contacts > 1:
            return dataclasses.replace(options, **MULTI_CONTACT_STEPS)
        return options
    if not isinstance(options, SolverOptions):
        raise TypeError(f"options must be a SolverOptions, got {type(options).__name__}")
    return options


def _check_n_starts(n_starts):
    if not isinstance(n_starts, int) or isinstance(n_starts, bool) or n_starts < 1:
        raise ValueError(f"n_starts must be an integer >= 1, got {n_starts!r}")


def _check_chunk(chunk):
    if not isinstance(chunk, int) or isinstance(chunk, bool) or chunk < 1:
        raise ValueError(f"chunk must be an integer >= 1 (starts solved at once), got {chunk!r}")


START_BLOCK = 16  # starts a compiled program takes at once on the CPU (see _run)


def _cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _each_block(run, blocks: list) -> list:
    """``[run(b) for b in blocks]``, the blocks on as many threads as there are cores: XLA runs
    one compiled program on several threads at once, each block of starts on one core (64
    starts of the three-module arm, 4 blocks on 2 cores: 0.41-0.46 s against 0.86-1.27 s one
    after another; the same results to the bit)."""
    workers = min(len(blocks), _cores())
    if workers < 2:
        return [run(b) for b in blocks]
    with concurrent.futures.ThreadPoolExecutor(workers, "smoothcurve-run") as pool:
        return list(pool.map(run, blocks))


def _run(fn, fixed, rows, static, block: int = START_BLOCK):
    """Compile the jitted ``fn(*fixed, rows, **static)`` once (kept in memory and, with the
    cache enabled, on disk: :func:`smoothcurve._compile.cache.compiled`) and run it over ``rows`` (a
    pytree whose leaves share a leading axis: the starts).

    On the CPU the program takes ``block`` rows and is called once a block (the last block
    padded with copies of the first row), so every start count, and every ``chunk``, shares
    one compiled program: 16 and 64 starts no longer compile twice. The starts of a block run
    one after another there (:func:`_chunked_vmap`), and the blocks on as many threads as
    there are cores (:func:`_each_block`), so the blocks cost nothing but the padding.
    Elsewhere all rows go in one call.

    Returns (the per-row arrays as numpy, compile seconds, run seconds).
    """
    n = jax.tree.leaves(rows)[0].shape[0]
    blocks = [rows]
    if jax.default_backend() == "cpu":
        static = dict(static, chunk=START_CHUNK)  # no effect on the CPU program: share it
        padded, _ = pad_rows(jax.tree.map(np.asarray, rows), block)  # NumPy slices: no programs
        k = jax.tree.leaves(padded)[0].shape[0] // block
        blocks = [
            jax.tree.map(lambda a, i=i: a[i * block : (i + 1) * block], padded) for i in range(k)
        ]
    t0 = time.perf_counter()
    program = _cache.compiled(fn, (*fixed, blocks[0]), static)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    outs = _each_block(lambda b: jax.block_until_ready(program(*fixed, b)), blocks)
    solve_s = time.perf_counter() - t0
    keys = outs[0].keys()
    return (
        {k: np.concatenate([np.asarray(o[k]) for o in outs])[:n] for k in keys},
        compile_s,
        solve_s,
    )
