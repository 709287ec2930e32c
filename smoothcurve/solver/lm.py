"""Levenberg-Marquardt for small dense least-squares problems: the augmented Lagrangian's
inner solver (least-squares form) and the calibration fits.

The damping follows Madsen & Nielsen's algorithm 6.18 ("Introduction to Optimization and Data
Fitting"), as jaxopt's ``LevenbergMarquardt`` does, with the same constants. It is written
here so that the residual and its Jacobian are evaluated once per iteration, at the trial
point, together (a forward-mode Jacobian whose primal is the residual). jaxopt's ``update``
evaluates the residual twice and the Jacobian once at every trial, and ``init_state`` both
again; each evaluation is a whole pass through the model in the compiled program, so with
jaxopt's solver the planner's program would be far larger and take far longer to trace and
compile (``benchmarks/planner_program.py`` measures the planner's program).

The first pass of the loop evaluates the start itself (a zero step that is always accepted),
so that the compiled loop holds the only evaluation. The loop stops when the inf-norm of the
gradient ``J^T r`` is at most ``tol``, after ``maxiter`` steps, at a non-finite iterate, or
at once when ``active`` is false (a converged member of a ``vmap`` batch).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import jax.scipy as jsp

DAMPING = 1e-6  # initial damping, relative to max diag(J^T J) at the start
DAMPING_MAX = 2.0**32
INCREASE_MAX = 2.0**32


class _State(NamedTuple):
    x: jax.Array
    r: jax.Array  # residual at x
    J: jax.Array  # its Jacobian at x
    loss: jax.Array  # 0.5 |r|^2
    damping: jax.Array
    increase: jax.Array
    k: jax.Array  # steps taken (the first evaluation is not one)
    fresh: jax.Array  # x not yet evaluated


def value_and_jacobian(residual_fn: Callable, x, *args):
    """``(r, dr/dx)`` of ``residual_fn(x, *args)``: one forward-mode pass, the primal shared."""

    def both(x_):
        r = jnp.ravel(residual_fn(x_, *args))
        return r, r

    J, r = jax.jacfwd(both, has_aux=True)(x)
    return r, J


def _inf_norm(v):
    return jnp.max(jnp.abs(v), initial=0.0)


def minimize_least_squares(residual_fn: Callable, x0, args: tuple, *, maxiter: int, tol, active):
    """Minimise ``0.5 |residual_fn(x, *args)|^2`` from ``x0``.

    Returns ``(x, steps, r, J)``: the last accepted point, the number of steps, and the residual
    and its Jacobian there (reused by the caller, so the program need not evaluate them again).
    """
    dtype = jnp.result_type(x0)
    n = x0.shape[0]
    m = jax.eval_shape(lambda x_: jnp.ravel(residual_fn(x_, *args)), x0).shape[0]
    one = jnp.ones((), dtype)
    state = _State(
        x=x0,
        r=jnp.zeros((m,), dtype),
        J=jnp.zeros((m, n), dtype),
        loss=jnp.asarray(jnp.inf, dtype),
        damping=one,
        increase=2.0 * one,
        k=jnp.asarray(0, jnp.int32),
        fresh=jnp.asarray(True),
    )

    def cond(s: _State):
        gnorm = _inf_norm(s.J.T @ s.r)
        finite = jnp.all(jnp.isfinite(s.x)) & jnp.isfinite(gnorm)
        return active & (s.fresh | ((s.k < maxiter) & (gnorm > tol) & finite))

    def body(s: _State) -> _State:
        g = s.J.T @ s.r
        A = s.J.T @ s.J + s.damping * jnp.eye(n, dtype=dtype)
        delta = -jsp.linalg.solve(A, g, assume_a="pos")
        delta = jnp.where(s.fresh, 0.0, delta)
        trial = s.x + delta
        r, J = value_and_jacobian(residual_fn, trial, *args)
        loss = 0.5 * jnp.sum(r * r)
        gain = (s.loss - loss) / (0.5 * jnp.dot(delta, s.damping * delta - g))
        accept = s.fresh | (gain > 0.0)  # a NaN trial is rejected
        first = DAMPING * jnp.max(jnp.diag(J.T @ J))
        shrink = s.damping * jnp.maximum(1.0 / 3.0, 1.0 - (2.0 * gain - 1.0) ** 3)
        grow = jnp.minimum(s.damping * s.increase, DAMPING_MAX)
        damping = jnp.where(s.fresh, first, jnp.where(accept, shrink, grow))
        pick = lambda new, old: jnp.where(accept, new, old)  # noqa: E731
        return _State(
            x=pick(trial, s.x),
            r=pick(r, s.r),
            J=pick(J, s.J),
            loss=pick(loss, s.loss),
            damping=damping.astype(dtype),
            increase=jnp.where(accept, 2.0, jnp.minimum(2.0 * s.increase, INCREASE_MAX)).astype(
                dtype
            ),
            k=s.k + jnp.where(s.fresh, 0, 1).astype(jnp.int32),
            fresh=jnp.asarray(False),
        )

    s = jax.lax.while_loop(cond, body, state)
    return s.x, s.k, s.r, s.J
