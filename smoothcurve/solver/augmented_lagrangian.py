"""Powell-Hestenes-Rockafellar augmented Lagrangian for small, smooth constrained problems.

For ``min f(x)  s.t.  h(x) = 0,  g(x) <= 0`` (bounds are folded into g, see ``_kkt``) the
method minimises, for fixed multipliers ``lam``, ``mu >= 0`` and penalty ``rho``,

    L_rho(x) = f + lam.h + rho/2 |h|^2 + 1/(2 rho) sum(max(0, mu + rho g)^2 - mu^2)

with an unconstrained inner solver, then updates ``lam += rho h``, ``mu = max(0, mu + rho g)``
and multiplies rho by ``rho_growth`` (up to ``rho_max``) when the violation
``V = max(|h|, |min(-g, mu/rho)|)`` did not fall below ``violation_decrease`` times its previous
value. In the least-squares form ``f = 0.5 |r|^2`` and, up to a constant,

    L_rho = 0.5 | [r;  sqrt(rho) (h + lam/rho);  sqrt(rho) max(0, g + mu/rho)] |^2,

so the inner problem goes to Levenberg-Marquardt.

Bounds (``SolverOptions.bounds``), compared on HS071 (cubic objective, 1 <= x <= 5) from
uniform random starts in one ``jit(vmap)``, float64:

- as AL inequalities, BFGS/backtracking inner: many starts fail, most of them NONFINITE.
  Outside the box the AL of a cubic objective is unbounded below and the first quasi-Newton
  steps run off to it.
- as AL inequalities, LBFGS/hager-zhang: every start succeeds, but the compile takes several
  times as long.
- projected in the inner solver (jaxopt LBFGSB, zoom line search): every start succeeds (at
  the global optimum at least as often as IPOPT from the same starts), and the iterates never
  leave the box. With backtracking LBFGSB fails on every HS problem; with hager-zhang HS004
  takes impractically long to compile.
- smooth map ``x = l + (u - l)(1 + sin z)/2``, BFGS: many starts end INFEASIBLE and the batch
  is slow (active bounds sit where the map is flat); HS038 runs out of outer steps.

So the scalar form projects by default (robust, and safe for objectives undefined outside the
box), and ``bounds="constraints"`` is the cheaper choice when f is bounded below: LBFGSB is slow
under ``vmap`` when some member needs many iterations (HS001). The least-squares form always
takes the bounds into the AL: a sum of squares plus the PHR terms is bounded below, LM needs no
line search, and jaxopt has no projected LM.

Inner solvers (random starts, ``benchmarks/solver.py``, ``benchmarks/results/solver.md``):
Levenberg-Marquardt on the least-squares form solves every start of HS001/HS006/HS038 and runs
a batch orders of magnitude faster than BFGS/LBFGSB on the same problems. BFGS with jaxopt's
backtracking line search fails from many HS006 starts (most of them NONFINITE) and some HS039
starts; with zoom from none, hence the default. LBFGS with hager-zhang is as robust but
compiles several times longer.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .._core.jit import jit
from .._core.validate import is_concrete
from . import adapter as _adapter
from . import lm as _lm
from .kkt import Problem, kkt_tangent
from .options import SolverOptions
from .solution import Multipliers, Solution, SolveStatus, Stats, status_message


class _State(NamedTuple):
    x: jax.Array
    lam: jax.Array
    mu: jax.Array
    rho: jax.Array
    v_prev: jax.Array  # violation V of the previous step, for the penalty test
    scale: jax.Array  # max(1, |grad f|_inf) at x
    step: jax.Array
    inner_steps: jax.Array
    stall: jax.Array
    done: jax.Array
    result: jax.Array
    violation: jax.Array
    stationarity: jax.Array
    complementarity: jax.Array
    objective: jax.Array


def _inf_norm(v):
    return jnp.max(jnp.abs(v), initial=0.0)


def _box(theta, x):
    """Lower and upper bounds as arrays like x (+-inf where absent)."""
    _, lower, upper = theta
    lo = jnp.full_like(x, -jnp.inf) if lower is None else lower
    up = jnp.full_like(x, jnp.inf) if upper is None else upper
    return lo, up


def _penalised(problem: Problem, project: bool, x, theta):
    """The inequalities handled by the augmented Lagrangian (bounds too unless projected)."""
    return problem.g(x, theta[0]) if project else problem.g_all(x, theta)


def _bound_multipliers(x, grad_l, theta):
    """Projected gradient and signed bound multipliers ``z`` (``grad_l + z = pg``)."""
    lo, up = _box(theta, x)
    pg = x - jnp.clip(x - grad_l, lo, up)
    return pg, pg - grad_l


def _lm_residual(problem: Problem, theta, x, lam, mu, rho):
    """The least-squares form of L_rho (module docstring): r, then the equality and the PHR
    inequality blocks."""
    s = jnp.sqrt(rho)
    return jnp.concatenate(
        [
            problem.residual(x, theta[0]),
            s * (problem.h(x, theta[0]) + lam / rho),
            s * jnp.maximum(0.0, problem.g_all(x, theta) + mu / rho),
        ]
    )


def _evaluate(problem: Problem, project: bool, x, lam_old, mu_old, rho, theta, lm=None):
    """Values at x, updated multipliers, the KKT measures and the violation V.

    ``lm = (r, J)``: the least-squares form's residual and Jacobian at x (:func:`_lm_residual`
    with the old multipliers), from the inner solve. Its gradient ``J^T r`` is then exactly
    grad f + Jh^T lam + Jg^T mu with the updated multipliers (lam + rho h = sqrt(rho) r_h, and
    max(0, mu + rho g) = sqrt(rho) r_g), and grad f is the top block's, so no derivative is
    taken again here. Otherwise the gradients come from one reverse pass.
    """
    params = theta[0]
    if lm is None:

        def pieces(x_):
            return (
                problem.objective(x_, params),
                problem.h(x_, params),
                _penalised(problem, project, x_, theta),
            )

        (f, h, g), vjp = jax.vjp(pieces, x)
        lam = lam_old + rho * h
        mu = jnp.maximum(0.0, mu_old + rho * g)
        one = jnp.ones_like(f)
        (grad_f,) = vjp((one, jnp.zeros_like(h), jnp.zeros_like(g)))
        (grad_l,) = vjp((one, lam, mu))
    else:
        r_lm, J_lm = lm
        n_r = r_lm.shape[0] - lam_old.shape[0] - mu_old.shape[0]
        r, r_h, r_g = jnp.split(r_lm, [n_r, n_r + lam_old.shape[0]])
        s = jnp.sqrt(rho)
        # h and g from the blocks; an inactive g (r_g = 0, so g <= -mu/rho) reads as -mu/rho,
        # which gives every measure below its exact value
        h, g = r_h / s - lam_old / rho, r_g / s - mu_old / rho
        f = 0.5 * jnp.sum(r * r)
        lam, mu = s * r_h, s * r_g
        grad_f, grad_l = J_lm[:n_r].T @ r, J_lm.T @ r_lm
    scale = jnp.maximum(1.0, _inf_norm(grad_f))
    violation = jnp.maximum(_inf_norm(h), jnp.max(g, initial=0.0))
    complementarity = _inf_norm(mu * g)
    if project:
        lo, up = _box(theta, x)
        pg, z = _bound_multipliers(x, grad_l, theta)
        fl, fu = jnp.isfinite(lo), jnp.isfinite(up)
        gap_l = jnp.where(fl, x - jnp.where(fl, lo, 0.0), 0.0)
        gap_u = jnp.where(fu, jnp.where(fu, up, 0.0) - x, 0.0)
        violation = jnp.maximum(violation, jnp.max(-gap_l, initial=0.0))
        violation = jnp.maximum(violation, jnp.max(-gap_u, initial=0.0))
        bound_comp = jnp.maximum(jnp.minimum(z, 0.0) * gap_l, -jnp.maximum(z, 0.0) * gap_u)
        complementarity = jnp.maximum(complementarity, _inf_norm(bound_comp))
        stationarity = _inf_norm(pg) / scale
    else:
        stationarity = _inf_norm(grad_l) / scale
    measures = dict(
        violation=violation,
        stationarity=stationarity,
        complementarity=complementarity,
        objective=f,
    )
    v = jnp.maximum(_inf_norm(h), _inf_norm(jnp.minimum(-g, mu_old / rho)))
    finite = jnp.isfinite(f) & jnp.all(jnp.isfinite(grad_l)) & jnp.all(jnp.isfinite(x))
    finite = finite & jnp.all(jnp.isfinite(lam)) & jnp.all(jnp.isfinite(mu))
    return lam, mu, scale, v, finite, measures


def _inner(problem: Problem, options: SolverOptions, project, x, lam, mu, rho, theta, tol, active):
    """Approximately minimise L_rho(., lam, mu) from x; returns (x, iterations, lm), with
    ``lm = (r, J)`` of the least-squares form at x from Levenberg-Marquardt, else None."""
    params = theta[0]
    if options.resolved_inner_solver == "lm":
        x, k, r, J = _lm.minimize_least_squares(
            lambda x_, lam_, mu_, rho_: _lm_residual(problem, theta, x_, lam_, mu_, rho_),
            x,
            (lam, mu, rho),
            maxiter=options.max_inner_steps,
            tol=tol,
            active=active,
        )
        return x, k, (r, J)

    def value(x_, lam_, mu_, rho_):
        h = problem.h(x_, params)
        g = _penalised(problem, project, x_, theta)
        return (
            problem.objective(x_, params)
            + jnp.dot(lam_, h)
            + 0.5 * rho_ * jnp.dot(h, h)
            + jnp.sum(jnp.maximum(0.0, mu_ + rho_ * g) ** 2 - mu_**2) / (2.0 * rho_)
        )

    x, k = _adapter.minimize_scalar(
        value,
        x,
        (lam, mu, rho),
        method=options.resolved_inner_solver,
        linesearch=options.resolved_linesearch(project),
        maxiter=options.max_inner_steps,
        tol=tol,
        active=active,
        bounds=_box(theta, x) if project else None,
    )
    return x, k, None


def _run(problem: Problem, options: SolverOptions, project: bool, x0, theta):
    """The outer loop; returns the final state. Not differentiable (theta is stopped)."""
    dtype = x0.dtype
    if project:
        x0 = jnp.clip(x0, *_box(theta, x0))
    tols = options.resolved(dtype)
    params = theta[0]
    m_eq = problem.h(x0, params).shape[0]
    m_in = _penalised(problem, project, x0, theta).shape[0]
    lam0 = jnp.zeros((m_eq,), dtype)
    mu0 = jnp.zeros((m_in,), dtype)
    rho0 = jnp.asarray(options.rho_init, dtype)
    rho_max = jnp.asarray(tols["rho_max"], dtype)

    if options.resolved_inner_solver == "lm":
        # only the scale |grad f| and finiteness matter at the start (every measure is
        # recomputed after the first inner solve): the objective block's Jacobian suffices
        r0, J0 = _lm.value_and_jacobian(problem.residual, x0, params)
        grad_f0 = J0.T @ r0
        scale0 = jnp.maximum(1.0, _inf_norm(grad_f0))
        finite0 = jnp.all(jnp.isfinite(grad_f0)) & jnp.all(jnp.isfinite(r0))
        finite0 = finite0 & jnp.all(jnp.isfinite(x0))
        inf = jnp.asarray(jnp.inf, dtype)
        m0 = dict(violation=inf, stationarity=inf, complementarity=inf, objective=0.5 * r0 @ r0)
    else:
        _, _, scale0, _, finite0, m0 = _evaluate(problem, project, x0, lam0, mu0, rho0, theta)
    int0 = jnp.asarray(0, jnp.int32)
    state = _State(
        x=x0,
        lam=lam0,
        mu=mu0,
        rho=rho0,
        v_prev=jnp.asarray(jnp.inf, dtype),
        scale=jnp.where(finite0, scale0, 1.0).astype(dtype),
        step=int0,
        inner_steps=int0,
        stall=int0,
        done=~finite0,
        result=jnp.where(finite0, SolveStatus.MAX_STEPS, SolveStatus.NONFINITE).astype(jnp.int32),
        violation=m0["violation"],
        stationarity=m0["stationarity"],
        complementarity=m0["complementarity"],
        objective=m0["objective"],
    )

    target = 0.5 * tols["stationarity"]

    def body(s: _State) -> _State:
        schedule = options.inner_tol_init * options.inner_tol_decay ** s.step.astype(dtype)
        tol = s.scale * jnp.maximum(target, schedule)
        x, it, lm = _inner(problem, options, project, s.x, s.lam, s.mu, s.rho, theta, tol, ~s.done)
        lam, mu, scale, v, finite, m = _evaluate(problem, project, x, s.lam, s.mu, s.rho, theta, lm)
        converged = (
            (m["violation"] <= tols["feasibility"])
            & (m["stationarity"] <= tols["stationarity"])
            & (m["complementarity"] <= tols["complementarity"])
        )
        insufficient = (v > options.violation_decrease * s.v_prev) & (
            m["violation"] > tols["feasibility"]
        )
        stall = jnp.where(insufficient & (s.rho >= rho_max), s.stall + 1, 0)
        step = s.step + 1
        result = jnp.select(
            [~finite, converged, stall >= options.stall_steps],
            [SolveStatus.NONFINITE, SolveStatus.SUCCESS, SolveStatus.INFEASIBLE],
            SolveStatus.MAX_STEPS,
        ).astype(jnp.int32)
        done = (~finite) | converged | (stall >= options.stall_steps) | (step >= options.max_steps)
        new = _State(
            x=x,
            lam=lam,
            mu=mu,
            rho=jnp.where(insufficient, jnp.minimum(s.rho * options.rho_growth, rho_max), s.rho),
            v_prev=v,
            scale=scale,
            step=step,
            inner_steps=s.inner_steps + it,
            stall=stall,
            done=done,
            result=result,
            violation=m["violation"],
            stationarity=m["stationarity"],
            complementarity=m["complementarity"],
            objective=m["objective"],
        )
        # On a NaN keep the last finite iterate and only record the stop; a member that was
        # already done (inside a vmap batch) keeps its whole state.
        keep_old = (~finite) | s.done
        merged = jax.tree.map(lambda a, b: jnp.where(keep_old, a, b), s, new)
        return merged._replace(
            done=s.done | done,
            result=jnp.where(s.done, s.result, result),
            step=jnp.where(s.done, s.step, step),
            inner_steps=jnp.where(s.done, s.inner_steps, s.inner_steps + it),
        )

    return jax.lax.while_loop(lambda s: ~s.done, body, state)


def _stacked_multipliers(problem: Problem, project: bool, s: _State, theta):
    """Multipliers of ``problem.g_all`` (general inequalities, then lower, then upper bounds)."""
    if not project:
        return s.mu
    params = theta[0]
    grad_l = jax.grad(problem.lagrangian)(s.x, s.lam, s.mu, (params, None, None))
    _, z = _bound_multipliers(s.x, grad_l, theta)
    lo, up = _box(theta, s.x)
    parts = [s.mu]
    if problem.has_lower:
        parts.append(jnp.where(s.x <= lo, jnp.maximum(0.0, -z), 0.0))
    if problem.has_upper:
        parts.append(jnp.where(s.x >= up, jnp.maximum(0.0, z), 0.0))
    return jnp.concatenate(parts)


def _solve_raw(problem: Problem, options: SolverOptions, x0, theta):
    """The solve without derivatives: the Solution and the stacked inequality multipliers."""
    project = options.resolved_bounds == "project" and (problem.has_lower or problem.has_upper)
    s = _run(problem, options, project, x0, theta)
    mu_all = _stacked_multipliers(problem, project, s, theta)
    mu_ineq, mu_bounds = problem.split_bounds(mu_all, problem.g(x0, theta[0]).shape[0], x0.shape[0])
    stats = Stats(
        outer_steps=s.step,
        inner_steps=s.inner_steps,
        violation=s.violation,
        stationarity=s.stationarity,
        complementarity=s.complementarity,
        objective=s.objective,
        rho=s.rho,
    )
    sol = Solution(
        x=s.x,
        multipliers=Multipliers(eq=s.lam, ineq=mu_ineq, bounds=mu_bounds),
        result=s.result,
        stats=stats,
    )
    return sol, mu_all


_solve_raw_jit = jit(_solve_raw, static_argnums=(0, 1))


def _tangent(problem: Problem, theta, dtheta, sol: Solution, mu_all):
    x, lam = sol.x, sol.multipliers.eq
    dx, dlam, dmu = kkt_tangent(problem, theta, dtheta, x, lam, mu_all, mu_all > 0)
    dmu_ineq, dmu_bounds = problem.split_bounds(dmu, sol.multipliers.ineq.shape[0], x.shape[0])

    def zero(leaf):
        if jnp.issubdtype(leaf.dtype, jnp.inexact):
            return jnp.zeros_like(leaf)
        return np.zeros(leaf.shape, jax.dtypes.float0)

    return Solution(
        x=dx,
        multipliers=Multipliers(eq=dlam, ineq=dmu_ineq, bounds=dmu_bounds),
        result=zero(sol.result),
        stats=jax.tree.map(zero, sol.stats),
    )


_tangent_jit = jit(_tangent, static_argnums=(0,))


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def _solve(problem: Problem, options: SolverOptions, x0, theta) -> Solution:
    return _solve_raw_jit(problem, options, x0, theta)[0]


@_solve.defjvp
def _solve_jvp(problem, options, primals, tangents):
    x0, theta = primals
    _, dtheta = tangents
    # The solve itself is not differentiated (no unrolling): it runs on the primal values, and
    # the tangent comes from the KKT system at its solution.
    sol, mu_all = _solve_raw_jit(problem, options, x0, theta)
    return sol, _tangent_jit(problem, theta, dtheta, sol, mu_all)


def _as_bound(name, value, x0):
    if value is None:
        return None
    try:
        return jnp.broadcast_to(jnp.asarray(value, x0.dtype), x0.shape)
    except ValueError as err:
        raise ValueError(f"{name} must be a scalar or have shape {x0.shape}") from err


def solve_constrained(
    fun,
    x0,
    params=None,
    *,
    eq=None,
    ineq=None,
    lower=None,
    upper=None,
    options: SolverOptions = SolverOptions(),  # noqa: B008 (frozen, hashable)
    throw: bool = False,
) -> Solution:
    """Minimise ``f(x, params)`` s.t. ``eq(x, params) = 0``, ``ineq(x, params) <= 0``, bounds.

    A PHR augmented-Lagrangian method (see the module docstring) that stops on the KKT
    conditions: ``Stats.violation <= feasibility_tol``, ``Stats.stationarity <=
    stationarity_tol`` and ``Stats.complementarity <= complementarity_tol``. Inner solver by
    default: Levenberg-Marquardt for the least-squares form (bounds in the AL); for a scalar
    objective jaxopt LBFGSB with the bounds projected, or BFGS (zoom line search) without
    bounds. Prefer the least-squares form whenever the objective is a sum of squares: it is
    much faster per batch (``benchmarks/results/solver.md``) and compiles faster.

    Args:
        fun: ``fun(x, params)``, a pure JAX function returning a scalar objective, or, with
            ``options.least_squares=True``, a residual vector ``r`` with objective ``0.5 |r|^2``.
        x0: initial point, a 1-D float array of shape ``(n,)``. Its dtype (float32 or float64)
            sets the default tolerances.
        params: any pytree passed to every function. It is traced, so new values do not
            recompile, and the solution is differentiable with respect to it.
        eq: ``eq(x, params)`` returning the equality residuals ``h`` (any shape, flattened).
        ineq: ``ineq(x, params)`` returning ``g``; the constraint is ``g <= 0``.
        lower, upper: bounds on x, scalars or ``(n,)`` arrays; ``-inf``/``inf`` entries are
            absent bounds.
        options: a :class:`SolverOptions` (static: changing it recompiles).
        throw: raise ``RuntimeError`` unless the result is SUCCESS. This needs concrete values:
            under ``jit``/``vmap`` pass ``throw=False`` and inspect ``Solution.result``, so that
            one failed start does not sink a batch.

    Returns:
        A :class:`Solution`. ``x`` and ``multipliers`` carry derivatives with respect to
        ``params``, ``lower`` and ``upper`` by implicit differentiation of the KKT system at the
        returned point (active set: inequalities with a positive multiplier), not by unrolling;
        this assumes linearly independent active constraint gradients and strict
        complementarity. Forward and reverse mode both work; differentiate a reported SUCCESS
        only. ``result`` and ``stats`` have zero tangents. Pass what you differentiate through
        ``params``: a function closing over it raises JAX's ``UnexpectedTracerError``.

    Calls with the same ``fun``/``eq``/``ineq`` objects, options, shapes and dtypes reuse the
    compiled solve. A NaN or infinity stops the solve with ``NONFINITE`` and returns the last
    finite iterate; it is never reported as SUCCESS.
    """
    x0 = jnp.asarray(x0)
    if not jnp.issubdtype(x0.dtype, jnp.floating):
        x0 = x0.astype(float)
    if x0.ndim != 1:
        raise ValueError(f"x0 must be a 1-D array, got shape {x0.shape}")
    if not isinstance(options, SolverOptions):
        raise TypeError(f"options must be a SolverOptions, got {type(options).__name__}")
    lower = _as_bound("lower", lower, x0)
    upper = _as_bound("upper", upper, x0)
    if lower is not None and upper is not None and is_concrete((lower, upper)):
        if np.any(np.asarray(lower) > np.asarray(upper)):
            raise ValueError(f"lower > upper somewhere: {np.asarray(lower)} > {np.asarray(upper)}")
    problem = Problem(
        fun=fun,
        eq=eq,
        ineq=ineq,
        least_squares=options.least_squares,
        has_lower=lower is not None,
        has_upper=upper is not None,
    )
    sol = _solve(problem, options, x0, (params, lower, upper))
    if throw:
        if not is_concrete(sol.result):
            raise ValueError(
                "throw=True needs concrete values; under jit/vmap pass throw=False and inspect "
                "Solution.result (see status_message)"
            )
        code = int(sol.result)
        if code != SolveStatus.SUCCESS:
            st = sol.stats
            raise RuntimeError(
                f"solve_constrained failed: {SolveStatus(code).name}: {status_message(code)} "
                f"(outer steps {int(st.outer_steps)}, violation {float(st.violation):.3e}, "
                f"stationarity {float(st.stationarity):.3e}, complementarity "
                f"{float(st.complementarity):.3e})"
            )
    return sol
