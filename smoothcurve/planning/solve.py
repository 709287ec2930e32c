"""Solving the starts: the solver's settings, one start's two stages, the release of floating
contacts, the contact-free fallback, and the compiled blocks of starts."""

from __future__ import annotations

import concurrent.futures
import dataclasses
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from .._compile import cache as _cache
from .._compile.sharding import pad_rows
from .._core.jit import jit
from .._core.tolerances import Tolerances
from ..contact.shapes import min_gap
from ..model import body
from ..solver import SolverOptions, solve_constrained
from ..statics.kernel import arc_modes
from .assess import assess_candidate
from .formulation import (
    ALPHA_MAX,
    _contact_geometry,
    equalities,
    force_max,
    free_inequalities,
    inequalities,
    n_forces,
    plan_residual,
    to_physical,
    unpack,
    variable_bounds,
)
from .problem import PlanningProblem, PlanStatus
from .starts import _random_starts, _reached

# The budget (outer x inner steps) comes from benchmarks/plan_options.py, on the planted
# scenarios with the reaching starts: 6 x 5 solves as many as 8 x 15 or 6 x 10 in far less
# time, and 4 x 5 solves fewer. Short inexact inner solves lose nothing (each outer step
# updates the multipliers anyway), and the batch runs as long as its slowest start, so a small
# inner cap is what makes it fast. rho_init = 1e3 with a 0.01 decrease test halves the outer
# steps of good starts.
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
# only approach slowly: it takes a longer budget (8 x 15), so that its plan is an equilibrium
# (at 6 x 10 the example's plan is off it by 1.4e-8 N m).
FREE_PLAN_OPTIONS = dataclasses.replace(PLAN_OPTIONS, max_steps=8, max_inner_steps=15)


# An arm has M times the unknowns and its contacts may sit on any module: on the planted
# three-module suite (benchmarks/planning_suite.py, before verification, 7 check points per
# module) 6 x 6 solves as many scenarios as 8 x 8 or 8 x 6 in less time, and 7 x 5 or 6 x 5
# solve fewer; 20 check points per module take longer for no more scenarios
ARM_PLAN_OPTIONS = dataclasses.replace(PLAN_OPTIONS, max_steps=6, max_inner_steps=6)


# Two or more contacts: each start must find every contact's branch, and few starts do. On the
# planted two-contact suites (benchmarks/planning_suite.py --obstacles) 8 x 10 solves more
# scenarios than the shorter budgets (6 x 5 for one module, 6 x 6 for three modules), which
# save some time but lose scenarios
MULTI_CONTACT_STEPS = {"max_steps": 8, "max_inner_steps": 10}


# (heuristics on/off, slack bound): a Scholtes-type schedule ending at exact complementarity
STAGES = ((1.0, 1.0), (0.0, 0.0))


def _solve_one(problem: PlanningProblem, z0, contact: bool, options: SolverOptions):
    """Run the stages with one compiled solve (a scan over the stage parameters).

    With contact off the contact forces are held at exactly zero: every function sees z with
    its f entries masked, so a loosely converged bound cannot leak a small force into the plan.
    """
    stages = jnp.asarray(STAGES)
    m, a = problem.n_contacts, n_forces(problem)
    keep = jnp.ones_like(z0) if contact else jnp.ones_like(z0).at[a : a + m].set(0.0)

    def masked(fn):
        return fn if contact else (lambda z, p: fn(z * keep, p))

    # With one mode every shape is an arc, contact or not, and it can graze an obstacle between
    # the check points (the behind_obstacle example at n_modes = 1: without them every start
    # ends 1.5 mm deep, PENETRATION, instead of the honest NOT_REACHED): it gets the witness
    # rows too.
    witness = not contact or problem.segment.n_modes == 1
    ineq = free_inequalities if witness and problem.obstacles.count > 0 else inequalities

    def stage(z, s):
        lower, upper = variable_bounds(problem, contact, s[1])
        sol = solve_constrained(
            masked(plan_residual),
            jnp.clip(z, lower, upper),
            (problem, {"heuristics": s[0]}),
            eq=masked(equalities),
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
        sol = dataclasses.replace(sol, x=release_floating(problem, sol.x))
    return sol


RELEASE_GAP = 1e-6  # L0: a contact farther than this from every obstacle touches nothing


RELEASE_STEPS = 8


def release_floating(problem: PlanningProblem, z):
    """Drop the forces of contacts that touch nothing, and re-balance the shape without them.

    The relaxed complementarity |gap f| <= y can end with a tiny force (say 1e-5 N) at a contact
    that sits millimetres off the obstacle: a start that wants no contact at all. Such a force
    is released (set to 0) and Newton on the equilibrium rows, with the actuator forces fixed,
    moves alpha to the nearby equilibrium without it. The result is judged like any other by
    :func:`_assess`; contacts that touch are left as they are.
    """
    seg = problem.segment
    u, f, c, y, alpha = unpack(problem, z)
    forces, q, cs, _ = to_physical(problem, z)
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


START_CHUNK = 256  # starts solved at once; more run one chunk after another (bounded memory)


def chunked_vmap(fn, xs, chunk: int):
    """``fn`` over the leading axis of the pytree ``xs``: one start after another on the CPU,
    else a ``vmap``, at most ``chunk`` rows at a time.

    On the CPU the starts run in sequence (``lax.map``): under ``vmap`` every while loop runs
    as long as its slowest member, and batching the nested solver loops is most of the trace.
    In sequence the planner's program is a little smaller and traces far faster, and XLA
    compiles and runs it about as fast as the ``vmap`` (``benchmarks/planner_program.py``).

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
    out = assess_candidate(problem, sol, tol)
    if contact or problem.obstacles.count == 0 or problem.segment.follower_force:
        return out
    forces, _, _, _ = to_physical(problem, sol.x)
    forces = jnp.clip(forces, 0.0, force_max(problem))  # as _assess reads them
    arc = assess_candidate(
        problem, dataclasses.replace(sol, x=_arcs_z(problem, sol.x, forces)), tol
    )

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
    modes = arc_modes(seg, forces)
    start = n_forces(problem) + 3 * problem.n_contacts  # where alpha begins in z
    x = x.at[: n_forces(problem)].set(jnp.ravel(forces / force_max(problem)))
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
        _, q, _, _ = to_physical(problem, arcs(t))
        return min_gap(seg, q, problem.obstacles, tol.dense_points)[0] >= margin

    def step(_, bracket):
        lo, hi = bracket
        mid = 0.5 * (lo + hi)
        ok = clears(mid)
        return jnp.where(ok, mid, lo), jnp.where(ok, hi, mid)

    t, _ = jax.lax.fori_loop(0, SHRINK_BISECTIONS, step, (jnp.asarray(0.0), jnp.asarray(1.0)))
    return assess_candidate(problem, dataclasses.replace(sol, x=arcs(t)), tol)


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

    return chunked_vmap(one, z0s, chunk)


_STATIC = ("contact", "tol", "options", "chunk")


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

    return chunked_vmap(one, (leaves, z0s), chunk)


def _prefetch_planner(problem: PlanningProblem, static: dict) -> None:
    """Start building the CPU planner program that :func:`_run` will ask for (one block of
    starts, whatever their number), before the starts exist: only their shape counts."""
    if jax.default_backend() != "cpu":
        return
    n_z = n_forces(problem) + 3 * problem.n_contacts + body.n_alpha(problem.segment)  # _unpack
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


_plan_batch_jit = jit(_plan_batch, static_argnames=(*_STATIC, "reach"))
_plan_rows_jit = jit(_plan_rows, static_argnames=("treedef", *_STATIC))


START_BLOCK = 16  # starts a compiled program takes at once on the CPU (see _run)


def _cores() -> int:
    """The CPU cores this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


def _each_block(run, blocks: list) -> list:
    """``[run(b) for b in blocks]``, the blocks on as many threads as there are cores: XLA runs
    one compiled program on several threads at once, each block of starts on one core, so the
    blocks finish well before they would one after another, with the same results to the
    bit."""
    workers = min(len(blocks), _cores())
    if workers < 2:
        return [run(b) for b in blocks]
    with concurrent.futures.ThreadPoolExecutor(workers, "smoothcurve-run") as pool:
        return list(pool.map(run, blocks))


def run_blocks(fn, fixed, rows, static, block: int = START_BLOCK):
    """Compile the jitted ``fn(*fixed, rows, **static)`` once (kept in memory and, with the
    cache enabled, on disk: :func:`smoothcurve._compile.cache.compiled`) and run it over ``rows`` (a
    pytree whose leaves share a leading axis: the starts).

    On the CPU the program takes ``block`` rows and is called once a block (the last block
    padded with copies of the first row), so every start count, and every ``chunk``, shares
    one compiled program (16 and 64 starts compile once). The starts of a block run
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
