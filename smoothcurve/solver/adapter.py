"""The one place that uses jaxopt: inner unconstrained minimisation for the augmented Lagrangian.

jaxopt is archived upstream, so everything it does for the package goes through the function
below (the scalar form's BFGS, LBFGS and LBFGSB; Levenberg-Marquardt is the package's own,
``_lm.py``); replacing it means rewriting this file only. Solver objects are built inside the
traced function on every call: they hash by identity, so storing one would pin a compile.

It drives jaxopt's ``init_state``/``update`` from its own ``lax.while_loop`` rather
than calling ``run``: the loop also stops when ``active`` is false (a converged member of a
``vmap`` batch then costs no inner iterations), when the iterate stops being finite, or when a
line search fails.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

import jax
import jax.numpy as jnp


def _jaxopt():
    # Import lazily and quietly: importing smoothcurve must not emit jaxopt's DeprecationWarning.
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="JAXopt is no longer maintained")
        import jaxopt
    return jaxopt


def _drive(solver, x0, args, stationarity, *, maxiter: int, tol, active, extra=()):
    """Iterate ``solver.update`` until ``stationarity(x, state) <= tol`` (or a stop condition)."""
    state = solver.init_state(x0, *extra, *args)

    def cond(carry):
        x, s, k = carry
        gnorm = stationarity(x, s)
        finite = jnp.all(jnp.isfinite(x)) & jnp.isfinite(gnorm)
        failed = jnp.asarray(getattr(s, "failed_linesearch", False))
        return active & (k < maxiter) & (gnorm > tol) & finite & ~failed

    def body(carry):
        x, s, k = carry
        x_new, s_new = solver.update(x, s, *extra, *args)
        # jaxopt mixes in float64 constants when x64 is on; keep the state's types from init
        # (float32 problems would otherwise change the loop carry's type).
        s_new = jax.tree.map(lambda new, old: jnp.asarray(new, jnp.result_type(old)), s_new, s)
        return jnp.asarray(x_new, x.dtype), s_new, k + 1

    x, _, k = jax.lax.while_loop(cond, body, (x0, state, jnp.asarray(0, jnp.int32)))
    return x, k


def _inf_norm(v):
    return jnp.max(jnp.abs(v), initial=0.0)


def minimize_scalar(
    value_fn: Callable,
    x0,
    args: tuple,
    *,
    method: str,
    linesearch: str,
    maxiter: int,
    tol,
    active,
    bounds=None,
):
    """Minimise ``value_fn(x, *args)`` (a scalar) with jaxopt BFGS or LBFGS.

    With ``bounds=(lower, upper)`` (arrays like x, +-inf allowed) jaxopt's projected LBFGSB is
    used whatever ``method`` says. Returns ``(x, iterations)``; stops when the inf-norm of the
    (projected) gradient is <= tol.
    """
    jaxopt = _jaxopt()
    if bounds is not None:
        lo, up = bounds
        solver = jaxopt.LBFGSB(fun=value_fn, maxiter=maxiter, tol=0.0, linesearch=linesearch)

        def projected(x, s):
            return _inf_norm(x - jnp.clip(x - s.grad, lo, up))

        x0 = jnp.clip(x0, lo, up)
        return _drive(
            solver, x0, args, projected, maxiter=maxiter, tol=tol, active=active, extra=(bounds,)
        )
    cls = {"bfgs": jaxopt.BFGS, "lbfgs": jaxopt.LBFGS}[method]
    solver = cls(fun=value_fn, maxiter=maxiter, tol=0.0, linesearch=linesearch, jit=True)
    return _drive(
        solver, x0, args, lambda x, s: _inf_norm(s.grad), maxiter=maxiter, tol=tol, active=active
    )
