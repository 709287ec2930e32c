"""Shared test helpers: a small damped Newton solve of the static residual."""

from __future__ import annotations

import concurrent.futures
import contextlib
import functools
import os

import jax
import jax.numpy as jnp
import numpy as np

from smoothcurve import heading, point
from smoothcurve.model.energy import static_residual


@functools.partial(jax.jit, static_argnames="iters")
def _newton(seg, q, scale, forces, cs, cf, ls, lf, iters):
    """``iters`` Newton steps on the residual with the loads scaled by ``scale``, and the
    residual at the answer with the full loads. One module-level program per shape (the
    segment and the loads are arguments, not captured constants), so new values reuse it."""

    def res(q):
        return static_residual(seg, q, scale * forces, cs, scale * cf, ls, scale * lf)

    def body(_, q):
        r = res(q)
        dq = jnp.linalg.solve(jax.jacfwd(res)(q), r)
        return q - dq

    q = jax.lax.fori_loop(0, iters, body, q)
    return q, static_residual(seg, q, forces, cs, cf, ls, lf)


def newton_static(seg, forces, q0, loads=None, contacts=None, steps=1, iters=60, tol=1e-13):
    """Solve equilibrium + length condition by Newton, stepping the loads in 1/steps increments."""
    cs, cf = contacts if contacts is not None else (np.zeros(0), np.zeros(0))
    ls, lf = loads if loads is not None else (np.zeros(0), np.zeros((0, 2)))
    ls, lf = np.atleast_1d(np.asarray(ls, float)), np.asarray(lf, float).reshape(-1, 2)
    cs, cf = np.atleast_1d(np.asarray(cs, float)), np.atleast_1d(np.asarray(cf, float))
    forces = np.asarray(forces, float)
    q, r = np.asarray(q0, float), None
    for k in range(1, steps + 1):
        q, r = _newton(seg, q, k / steps, forces, cs, cf, ls, lf, iters=iters)
    if r is None:  # no steps: the residual of q0 itself
        q, r = _newton(seg, q, 1.0, forces, cs, cf, ls, lf, iters=0)
    assert np.max(np.abs(np.asarray(r))) < tol, f"Newton did not converge: |r| = {r}"
    return q


def contact_is_real(problem, q, contact, tol_gap=1e-8, tol_angle=1e-6):
    """A contact force sits on its obstacle and pushes along its outward normal (numpy)."""
    seg = problem.segment
    p = np.asarray(point(seg, q, contact.sigma))
    phi = float(heading(seg, q, contact.sigma))
    c = np.asarray(problem.obstacles.centers)[contact.obstacle]
    r = float(np.asarray(problem.obstacles.radii)[contact.obstacle])
    n_out = (p - c) / np.linalg.norm(p - c)
    F = contact.force * np.array([np.sin(phi), -np.cos(phi)])
    cos_angle = np.dot(F, n_out) / np.linalg.norm(F)
    gap = np.linalg.norm(p - c) - r
    return abs(gap) <= tol_gap * float(seg.L0) and cos_angle >= np.cos(tol_angle) - 1e-15


def mappings() -> int:
    """The number of memory mappings this process holds (0 where /proc is missing)."""
    try:
        with open("/proc/self/maps", "rb") as maps:
            return sum(1 for _ in maps)
    except OSError:
        return 0


@contextlib.contextmanager
def programs_built():
    """What the block compiles, as a dict it fills: ``"xla"``, the name of each program XLA
    compiles (JAX's backend-compile events, every program of the process, the package's own and
    any other), and ``"package"``, the name of each program :mod:`smoothcurve._compile.cache`
    builds or
    loads. A behavioural check of "no compile", where a wall-clock bound would be a benchmark.

    Programs that an earlier test asked :func:`smoothcurve._compile.cache.prefetch` for (a plan that
    was not solved leaves its verification's statics building) are waited for first: their
    compile, on a background thread, is not the block's."""
    from jax import monitoring

    from smoothcurve._compile import cache as _cache

    concurrent.futures.wait(list(_cache._pending.values()))
    built = {"xla": [], "package": []}

    def on_compile(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            built["xla"].append(kwargs.get("fun_name"))

    def on_build(name, seconds, how):
        built["package"].append(name)

    monitoring.register_event_duration_secs_listener(on_compile)
    _cache.reporters.append(on_build)
    try:
        yield built
    finally:
        _cache.reporters.remove(on_build)
        monitoring.unregister_event_duration_listener(on_compile)


def user_env(**extra) -> dict:
    """This process's environment without the suite's quick-compile XLA flag (conftest.py):
    what a user's process compiles with, for a subprocess that checks it."""
    flags = os.environ.get("XLA_FLAGS", "").replace("--xla_backend_optimization_level=0", "")
    env = dict(os.environ, **extra)
    env["XLA_FLAGS"] = flags.strip()
    return env
