"""The constrained problem as functions of x, its KKT conditions, and implicit differentiation.

The problem is ``min f(x, p)  s.t.  h(x, p) = 0,  g(x, p) <= 0,  lower <= x <= upper``. Bounds
are stacked under the general inequalities as ``lower - x <= 0`` and ``x - upper <= 0``;
infinite bounds become the constant -1 (never active, multiplier 0), so no infinity enters the
arithmetic.

The KKT conditions, with multipliers ``lam`` (equalities) and ``mu >= 0`` (inequalities), are

    grad f + Jh^T lam + Jg^T mu = 0,   h = 0,   g <= 0,   mu_i g_i = 0.

Near a solution with linearly independent active gradients and strict complementarity, fixing
the active set ``A = {i : mu_i > 0}`` turns them into the smooth square system

    F(z, theta) = [grad_x L;  h;  g_A;  mu_(not A)] = 0,    z = (x, lam, mu),

whose implicit-function derivative ``dz = -(dF/dz)^-1 dF/dtheta dtheta`` is
:func:`kkt_tangent` (a dense solve: the problems have tens of unknowns).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class Problem:
    """The user's functions; hashable (functions by identity), so it can be a static argument.

    ``theta`` below is ``(params, lower, upper)``: everything the solution depends on
    differentiably. ``lower``/``upper`` are None when absent, else arrays shaped like x with
    -inf/+inf for missing entries.
    """

    fun: Callable
    eq: Callable | None
    ineq: Callable | None
    least_squares: bool
    has_lower: bool
    has_upper: bool

    def residual(self, x, params):
        return jnp.ravel(self.fun(x, params))

    def objective(self, x, params):
        if self.least_squares:
            r = self.residual(x, params)
            return 0.5 * jnp.sum(r * r)
        f = jnp.asarray(self.fun(x, params))
        if f.shape != ():
            raise ValueError(
                f"fun must return a scalar (got shape {f.shape}); for a residual vector set "
                "SolverOptions(least_squares=True)"
            )
        return f

    def h(self, x, params):
        if self.eq is None:
            return jnp.zeros((0,), x.dtype)
        return jnp.ravel(self.eq(x, params)).astype(x.dtype)

    def g(self, x, params):
        if self.ineq is None:
            return jnp.zeros((0,), x.dtype)
        return jnp.ravel(self.ineq(x, params)).astype(x.dtype)

    def g_all(self, x, theta):
        """General inequalities, then ``lower - x``, then ``x - upper`` (those present)."""
        params, lower, upper = theta
        parts = [self.g(x, params)]
        if lower is not None:
            fin = jnp.isfinite(lower)
            parts.append(jnp.where(fin, jnp.where(fin, lower, 0.0) - x, -1.0))
        if upper is not None:
            fin = jnp.isfinite(upper)
            parts.append(jnp.where(fin, x - jnp.where(fin, upper, 0.0), -1.0))
        return jnp.concatenate(parts)

    def lagrangian(self, x, lam, mu, theta):
        params = theta[0]
        return (
            self.objective(x, params)
            + jnp.dot(lam, self.h(x, params))
            + jnp.dot(mu, self.g_all(x, theta))
        )

    def split_bounds(self, mu, m_ineq: int, n: int):
        """``(mu_ineq, signed bound multipliers)`` from the stacked inequality multipliers."""
        rest = mu[m_ineq:]
        bounds = jnp.zeros((n,), mu.dtype)
        if self.has_lower:
            bounds = bounds - rest[:n]
            rest = rest[n:]
        if self.has_upper:
            bounds = bounds + rest[:n]
        return mu[:m_ineq], bounds


def kkt_residual(problem: Problem, z, theta, active, n: int, m_eq: int):
    """``F(z, theta)`` of the module docstring, for a fixed active set."""
    x, lam, mu = z[:n], z[n : n + m_eq], z[n + m_eq :]
    params = theta[0]
    grad = jax.grad(problem.lagrangian)(x, lam, mu, theta)
    return jnp.concatenate(
        [grad, problem.h(x, params), jnp.where(active, problem.g_all(x, theta), mu)]
    )


def kkt_tangent(problem: Problem, theta, dtheta, x, lam, mu, active):
    """Tangent ``(dx, dlam, dmu)`` of the solution along ``dtheta`` (implicit function theorem).

    Linear in ``dtheta``, so it serves forward mode directly and reverse mode by transposition.
    ``active`` marks the inequalities of ``problem.g_all`` held at equality.
    """
    n, m_eq = x.shape[0], lam.shape[0]
    z = jnp.concatenate([x, lam, mu])
    F = lambda z_, t_: kkt_residual(problem, z_, t_, active, n, m_eq)  # noqa: E731
    K = jax.jacfwd(F, argnums=0)(z, theta)
    _, dF = jax.jvp(lambda t_: F(z, t_), (theta,), (dtheta,))
    dz = -jnp.linalg.solve(K, dF)
    return dz[:n], dz[n : n + m_eq], dz[n + m_eq :]
