"""The starts of a plan: random draws within the bounds, and the contact-seeking start that
leans each draw on the nearest obstacle."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from .._core.jit import jit, quick
from ..contact.shapes import nearest
from ..model import body
from ..model.energy import backbone_normal
from .formulation import ALPHA_MAX, unpack
from .problem import PlanningProblem

# rad: how unevenly an arm's starts share the tip heading among the modules. Planted arm
# shapes turn unevenly (alpha_1 of (1.7, 1.32, 0.48) for a heading of 3.5 rad): with equal
# shares only (+-0.1) some scenarios of the three-module arm against a wall are solved from no
# start, and with every other start spread by +-0.8 several starts solve each of them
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
    u, f, c, y, alpha = unpack(problem, z)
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
    cols = jax.vmap(lambda s, p: body.alpha_jacobian(seg, q, s).T @ backbone_normal(p))(c_new, phi)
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

    On the planted suite several times as many reaching starts solve as random ones
    (``benchmarks/planner_profile.py``); a start whose Newton step fails stays random.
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
