"""Tests of the augmented-Lagrangian solver: HS optima, batching, failure codes, gradients."""

from __future__ import annotations

import hs_problems as hs
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smoothcurve  # noqa: F401  (switches on float64)
from smoothcurve.solver import (
    RESULTS,
    Solution,
    SolverOptions,
    SolveStatus,
    solve_constrained,
    status_message,
)

# Backtracking compiles fastest and suffices from these standard starts (from random starts
# zoom, the default, is the robust choice).
BFGS_AL_BOUNDS = SolverOptions(bounds="constraints", linesearch="backtracking")
TIGHT = SolverOptions(stationarity_tol=1e-9)
LEAST_SQUARES = SolverOptions(least_squares=True)


def _objective_ok(f, f_star):
    return abs(f - f_star) <= 1e-6 * max(1.0, abs(f_star))


def _check_hs(problem: hs.HSProblem, sol: Solution):
    assert int(sol.result) == SolveStatus.SUCCESS, status_message(sol.result)
    x = np.asarray(sol.x)
    f = problem.value(x)
    assert _objective_ok(f, problem.f_star), (f, problem.f_star)
    assert problem.violation(x) <= 1e-8
    if problem.x_star is not None:
        np.testing.assert_allclose(x, problem.x_star, atol=1e-5)


# Scalar form. Bounded problems whose objective is unbounded outside the box (HS004 and HS071
# are cubic) need the default projection; the others also run with the bounds in the AL, which
# compiles faster.
# (HS004 and HS043 are in the benchmark; each solver configuration costs a compile here.)
SCALAR_CASES = [
    (hs.HS001, BFGS_AL_BOUNDS),
    (hs.HS006, SolverOptions()),
    # LBFGS's default hager-zhang line search takes ~5 s to compile; zoom shows the path.
    (hs.HS035, SolverOptions(bounds="constraints", inner_solver="lbfgs", linesearch="zoom")),
    (hs.HS038, BFGS_AL_BOUNDS),
    (hs.HS039, SolverOptions()),
    (hs.HS071, TIGHT),  # the options of the gradient test, which reuses this compilation
]


def _case_id(problem, options):
    if problem.lower is None and problem.upper is None:
        return f"{problem.name}-{options.resolved_inner_solver}"
    if options.resolved_bounds == "project":
        return f"{problem.name}-lbfgsb-projected-bounds"
    return f"{problem.name}-{options.resolved_inner_solver}-bounds-in-al"


@pytest.mark.parametrize(
    "problem,options", SCALAR_CASES, ids=[_case_id(p, o) for p, o in SCALAR_CASES]
)
def test_hs_scalar_form(problem, options):
    x0 = jnp.asarray(problem.x0)
    sol = solve_constrained(
        problem.fun, x0, problem.jax_params, **problem.kwargs(), options=options
    )
    _check_hs(problem, sol)


@pytest.mark.parametrize("problem", hs.LEAST_SQUARES, ids=lambda p: p.name)
def test_hs_least_squares_form(problem):
    x0 = jnp.asarray(problem.x0)
    sol = solve_constrained(problem.residual, x0, **problem.kwargs(), options=LEAST_SQUARES)
    _check_hs(problem, sol)
    np.testing.assert_allclose(float(sol.stats.objective), problem.value(sol.x))


def _kkt_measures(problem: hs.HSProblem, sol: Solution):
    """Violation, stationarity, complementarity and min multiplier from the returned solution.

    Recomputed from the problem's own functions (not the solver's stats); one start, so it can
    be vmapped over a batch.
    """
    x, m, p = sol.x, sol.multipliers, problem.jax_params
    lo, up = jnp.asarray(problem.lower, float), jnp.asarray(problem.upper, float)

    def lagrangian(x_):
        return (
            problem.fun(x_, p)
            + jnp.dot(m.eq, problem.eq(x_, p))
            + jnp.dot(m.ineq, problem.ineq(x_, p))
            + jnp.dot(m.bounds, x_)
        )

    h, g = problem.eq(x, p), problem.ineq(x, p)
    violation = jnp.max(jnp.concatenate([jnp.abs(h), g, lo - x, x - up, jnp.zeros(1)]))
    # Scaled as Stats.stationarity is: by max(1, |grad f|_inf).
    scale = jnp.maximum(1.0, jnp.max(jnp.abs(jax.grad(problem.fun)(x, p))))
    stationarity = jnp.max(jnp.abs(jax.grad(lagrangian)(x))) / scale
    comp = jnp.max(
        jnp.concatenate(
            [
                jnp.abs(m.ineq * g),
                jnp.abs(jnp.minimum(m.bounds, 0.0) * (x - lo)),
                jnp.abs(jnp.maximum(m.bounds, 0.0) * (up - x)),
            ]
        )
    )
    return violation, stationarity, comp, jnp.min(m.ineq)


@jax.jit
def _hs071_kkt_and_objective(batch):
    """_kkt_measures and the objective of every member of a batch of HS071 solutions, in one
    compiled program (run eagerly, each of their operations compiled a program of its own)."""
    p = hs.HS071
    measures = jax.vmap(lambda s: _kkt_measures(p, s))(batch)
    return measures, jax.vmap(lambda x: p.fun(x, p.jax_params))(batch.x)


@pytest.mark.slow
def test_hs071_256_starts_one_vmap():
    p = hs.HS071
    x0 = jnp.asarray(p.random_starts(256))
    solve = lambda x: solve_constrained(p.fun, x, p.jax_params, **p.kwargs())  # noqa: E731
    batch = jax.jit(jax.vmap(solve))(x0)
    codes = np.asarray(batch.result)
    success = codes == SolveStatus.SUCCESS
    # Measured: 256/256 SUCCESS, 240 of them at the global optimum, the rest at other KKT
    # points (IPOPT from the same starts: 235). The floors leave room for other rounding.
    assert success.mean() >= 0.95, np.bincount(codes, minlength=len(RESULTS))
    measures, f = _hs071_kkt_and_objective(batch)
    viol, stat, comp, mu_min = (np.asarray(a)[success] for a in measures)
    assert np.all(viol <= 1e-8), viol.max()
    assert np.all(stat <= 1.01e-6), stat.max()  # the default stationarity_tol
    assert np.all(comp <= 1e-8), comp.max()
    assert np.all(mu_min >= 0.0)
    f = np.asarray(f)[success]
    at_global = f < 17.02
    np.testing.assert_allclose(f[at_global], p.f_star, rtol=1e-6)
    assert at_global.sum() >= 0.6 * success.sum()


def _sum_of_squares(x, p):
    return jnp.sum(x**2)


def _contradictory(x, p):
    return jnp.stack([x[0] + 1.0, 1.0 - x[0]])  # x <= -1 and x >= 1


def test_infeasible_is_never_success():
    x0 = jnp.array([0.3, 0.2])
    sol = solve_constrained(_sum_of_squares, x0, ineq=_contradictory)
    assert int(sol.result) == SolveStatus.INFEASIBLE, status_message(sol.result)
    assert float(sol.stats.violation) > 0.5
    assert float(sol.stats.rho) == SolverOptions().resolved(jnp.float64)["rho_max"]
    with pytest.raises(RuntimeError, match="INFEASIBLE"):
        solve_constrained(_sum_of_squares, x0, ineq=_contradictory, throw=True)


def _log_problem(x, p):
    return jnp.sum(jnp.log(x) ** 2) + p


def _first_is_two(x, p):
    return x[:1] - 2.0


def test_nonfinite_is_reported():
    # log of a negative start: NaN at once.
    sol = solve_constrained(_log_problem, jnp.array([-1.0, 1.0]), 0.0, eq=_first_is_two)
    assert int(sol.result) == SolveStatus.NONFINITE
    assert int(sol.stats.outer_steps) == 0
    # A NaN parameter, same compiled solve; the returned iterate stays finite.
    sol = solve_constrained(_log_problem, jnp.array([1.5, 1.0]), jnp.nan, eq=_first_is_two)
    assert int(sol.result) == SolveStatus.NONFINITE
    assert np.all(np.isfinite(np.asarray(sol.x)))
    assert "NaN" in status_message(sol.result)
    with pytest.raises(RuntimeError, match="NONFINITE"):
        solve_constrained(
            _log_problem, jnp.array([1.5, 1.0]), jnp.nan, eq=_first_is_two, throw=True
        )
    # Least-squares form (Levenberg-Marquardt) too.
    sol = solve_constrained(
        lambda x, p: jnp.log(x) + p,
        jnp.array([1.5, 1.0]),
        jnp.nan,
        eq=_first_is_two,
        options=LEAST_SQUARES,
    )
    assert int(sol.result) == SolveStatus.NONFINITE
    # The same problem with a finite parameter converges.
    sol = solve_constrained(_log_problem, jnp.array([1.5, 1.0]), 0.0, eq=_first_is_two, throw=True)
    np.testing.assert_allclose(np.asarray(sol.x), [2.0, 1.0], atol=1e-6)


def test_throw_needs_concrete_values():
    with pytest.raises(ValueError, match="throw=False"):
        jax.jit(lambda x: solve_constrained(_log_problem, x, 0.0, throw=True).x)(jnp.ones(2))


# A parametrized least-squares problem: the point of the disc |x - c| <= r with x0 >= lower
# nearest to a target a. params = (a, c, r), all traced.
def _nearest(x, p):
    return x - p[0]


def _disc(x, p):
    a, c, r = p
    return jnp.stack([jnp.sum((x - c) ** 2) - r**2])


def _solve_nearest(x0, p, lower=-0.25, options=LEAST_SQUARES):
    lower = jnp.stack([jnp.asarray(lower, float), -jnp.inf])
    return solve_constrained(_nearest, x0, p, ineq=_disc, lower=lower, options=options)


_TARGETS = [(0.2, 0.1), (2.0, 1.0), (-1.5, 0.8), (0.5, -0.4), (-2.0, -2.0), (1.0, 2.5)]
_PARAMS = [
    (jnp.array(a), jnp.array([0.1, -0.2]), jnp.array(1.0 + 0.1 * k)) for k, a in enumerate(_TARGETS)
]
_batched_nearest = jax.jit(jax.vmap(_solve_nearest, in_axes=(None, 0)))


def _stack(trees):
    return jax.tree.map(lambda *a: jnp.stack(a), *trees)


def test_vmap_over_params_matches_loop_and_user_jit_matches_call():
    x0 = jnp.zeros(2)
    loop = [_solve_nearest(x0, p) for p in _PARAMS]
    batch = _batched_nearest(x0, _stack(_PARAMS))
    jitted = jax.jit(_solve_nearest)(x0, _PARAMS[1])
    for i, sol in enumerate(loop):
        assert int(sol.result) == SolveStatus.SUCCESS
        assert int(batch.result[i]) == int(sol.result)
        np.testing.assert_allclose(np.asarray(batch.x[i]), np.asarray(sol.x), atol=1e-12)
        np.testing.assert_allclose(
            np.asarray(batch.multipliers.ineq[i]), np.asarray(sol.multipliers.ineq), atol=1e-10
        )
    np.testing.assert_allclose(np.asarray(jitted.x), np.asarray(loop[1].x), atol=1e-12)
    # New parameter values and a new start reuse the compiled solve.
    from smoothcurve.solver.augmented_lagrangian import _solve_raw_jit as _solve_jit

    before = _solve_jit._cache_size()
    _solve_nearest(jnp.ones(2), (jnp.array([3.0, 0.0]), jnp.zeros(2), jnp.array(2.0)))
    assert _solve_jit._cache_size() == before


def test_converged_members_are_frozen():
    x0 = jnp.zeros(2)
    batch = _batched_nearest(x0, _stack(_PARAMS))
    steps = np.asarray(batch.stats.outer_steps)
    assert steps.min() < steps.max() < SolverOptions().max_steps
    for i in np.flatnonzero(steps < steps.max()):
        # Frozen once converged: the same point, steps and inner iterations as a lone solve.
        single = _solve_nearest(x0, _PARAMS[i])
        assert steps[i] == int(single.stats.outer_steps)
        assert int(batch.stats.inner_steps[i]) == int(single.stats.inner_steps)
        np.testing.assert_allclose(np.asarray(batch.x[i]), np.asarray(single.x), atol=1e-12)


def test_max_steps_code():
    opts = SolverOptions(least_squares=True, max_steps=1)
    sol = _solve_nearest(jnp.zeros(2), _PARAMS[1], options=opts)
    assert int(sol.result) == SolveStatus.MAX_STEPS
    assert int(sol.stats.outer_steps) == 1


# Implicit differentiation, against central differences.
def _hs071_solution(params):
    p = hs.HS071
    return solve_constrained(p.fun, jnp.asarray(p.x0), params, **p.kwargs(), options=TIGHT)


def _central_differences(fn, p, h):
    # the steps and differences in NumPy (the same float64 arithmetic; in eager JAX each of
    # these operations compiled a program of its own): only fn runs JAX
    p = np.asarray(p, dtype=float)
    cols = []
    for k in range(p.shape[0]):
        e = np.zeros_like(p)
        e[k] = h
        plus, minus = (np.asarray(fn(jnp.asarray(p + s * e))) for s in (1.0, -1.0))
        cols.append((plus - minus) / (2 * h))
    return np.stack(cols, axis=-1)


def test_implicit_gradient_hs071_matches_finite_differences():
    p = hs.HS071.jax_params
    sol = _hs071_solution(p)
    assert int(sol.result) == SolveStatus.SUCCESS
    assert float(sol.x[0]) == 1.0  # the lower bound on x1 is active
    x_of = lambda q: _hs071_solution(q).x  # noqa: E731
    jac = jax.jacrev(x_of)(p)
    fd = _central_differences(x_of, p, 1e-3)
    np.testing.assert_allclose(np.asarray(jac), np.asarray(fd), atol=1e-5)
    np.testing.assert_allclose(np.asarray(jac[0]), 0.0, atol=1e-12)  # x1 stays on its bound


def test_implicit_gradient_least_squares_forward_and_reverse():
    # Target (-1.5, 0.8): the disc constraint and the bound x0 >= lower are both active.
    c = jnp.array([0.1, -0.2])

    def solution(q):
        return _solve_nearest(jnp.zeros(2), (q[:2], c, q[2]), lower=q[3])

    def x_and_mu(q):
        sol = solution(q)
        return jnp.concatenate([sol.x, sol.multipliers.ineq, sol.multipliers.bounds[:1]])

    q = jnp.array([-1.5, 0.8, 1.0, -0.25])
    sol = solution(q)
    assert int(sol.result) == SolveStatus.SUCCESS
    assert float(sol.multipliers.ineq[0]) > 0 and float(sol.multipliers.bounds[0]) < 0
    jac = jax.jacrev(x_and_mu)(q)
    fd = _central_differences(x_and_mu, q, 1e-5)
    np.testing.assert_allclose(np.asarray(jac), np.asarray(fd), atol=1e-6)
    np.testing.assert_allclose(np.asarray(jax.jacfwd(x_and_mu)(q)), np.asarray(jac), atol=1e-12)


def test_float32_start_uses_float32_tolerances():
    # (From the standard start, float32 LM stalls on HS038 near the saddle of Wood's function,
    # which float64 escapes; the solver rightly reports MAX_STEPS there.)
    p = hs.HS001
    x0 = jnp.asarray(p.x0, jnp.float32)
    sol = solve_constrained(p.residual, x0, **p.kwargs(), options=LEAST_SQUARES)
    assert sol.x.dtype == jnp.float32 and sol.stats.violation.dtype == jnp.float32
    assert int(sol.result) == SolveStatus.SUCCESS, status_message(sol.result)
    assert p.value(sol.x) < 1e-6
    assert float(sol.stats.stationarity) <= 1e-3 and float(sol.stats.stationarity) > 1e-9
    np.testing.assert_allclose(np.asarray(sol.x), p.x_star, atol=1e-3)


def test_options_are_hashable_and_validated():
    assert hash(SolverOptions()) == hash(SolverOptions())
    assert SolverOptions(max_steps=3) != SolverOptions()
    with pytest.raises(ValueError):
        SolverOptions(inner_solver="lm")  # needs least_squares=True
    with pytest.raises(ValueError):
        SolverOptions(least_squares=True, bounds="project")
    assert SolverOptions(least_squares=True).resolved_inner_solver == "lm"
    assert SolveStatus.SUCCESS.message == status_message(0)
