"""``jax.jit`` with the XLA options the package compiles its programs with.

The package's programs are many small loops over a few dozen unknowns, and XLA's CPU compile
of them, not their run, is what a one-off user waits for. One option cuts it at the same run
time; measured on the built-in example's planner (2-core AMD EPYC, jax 0.10.2, 64 starts, each
in a fresh process without a cache, ``benchmarks/planner_program.py``):

- ``xla_cpu_use_fusion_emitters = False``: each fusion is emitted with XLA's older loop
  emitters instead of its newer fusion emitters. XLA 8.3-10.4 s -> 5.9-6.9 s; the run
  0.14-0.27 s either way. A user's own jit of a package function (``jax.jit(jax.vmap(...))``)
  compiles without it and agrees with the package's program to 1e-12
  (``tests/test_solver.py``).

Not kept: ``xla_disable_hlo_passes = "while-loop-invariant-code-motion"`` (that pass is 1.1 s
of XLA's HLO passes on the planner). It gained little and unevenly (first runs of ``plan
--example`` 36-45 s against 43-47 s, alternating), and a user's ``jax.jit(jax.vmap(...))`` of
the augmented Lagrangian then took another outer step than the package's own program and
ended 3e-7 away.

Programs that run for milliseconds once per plan (its random starts, the contact-adapted
refinement and its check, and the verification's forward statics) are marked :func:`quick`:
they also compile with ``xla_backend_optimization_level = 0``, XLA's backend optimisation off.
Measured on a first ``smoothcurve plan --example`` without shipped programs (same session, one
run each): XLA of the starts 0.94 -> 0.32 s, of the refinement 4.5 -> 2.8 s, of the
verification's statics 6.7 -> 2.7 s (alone: 3.4 -> 2.4 s, its run 2.8 -> 9 ms); CPU time of the
whole run 37.7 -> 30.8 s; the refinement's run in a repeat run 0.14-0.25 s either way. The
planner itself keeps the full optimisation: without it, its run takes three times as long.

The options are compile options of each program (part of JAX's cache key), not process-wide
flags, so a user's own programs keep XLA's defaults; other backends ignore them.
"""

from __future__ import annotations

import functools

import jax
import numpy as np
from jax._src import core

COMPILER_OPTIONS = {
    "xla_cpu_use_fusion_emitters": False,
}
QUICK_OPTIONS = {**COMPILER_OPTIONS, "xla_backend_optimization_level": 0}


def quick(fun):
    """Mark ``fun`` as a program that runs for milliseconds: the package compiles it with
    :data:`QUICK_OPTIONS` (its :func:`jit` and :func:`smoothcurve._cache.compiled`)."""
    fun.compiler_options = QUICK_OPTIONS
    return fun


def compiler_options(fun) -> dict:
    """The XLA options the package compiles ``fun`` with: :data:`QUICK_OPTIONS` for a
    :func:`quick` function, else :data:`COMPILER_OPTIONS`."""
    return getattr(fun, "compiler_options", COMPILER_OPTIONS)


class _Jitted:
    """A jitted function that compiles with its options (:func:`compiler_options`) when it is
    called at the top level. JAX accepts compile options on top-level programs only, so inside
    another trace (a jit, vmap or grad that calls it) it is the plain ``jax.jit`` of the same
    function, which the outer program inlines. ``lower``, ``trace`` and the rest are the
    top-level program's."""

    def __init__(self, fun, kwargs):
        self.compiler_options = compiler_options(fun)
        self._top = jax.jit(fun, compiler_options=self.compiler_options, **kwargs)
        self._nested = jax.jit(fun, **kwargs)
        functools.update_wrapper(self, fun)

    def __call__(self, *args, **kwargs):
        program = self._top if core.trace_state_clean() else self._nested
        return program(*args, **kwargs)

    def __getattr__(self, name):
        return getattr(self._top, name)


def jit(fun=None, **kwargs):
    """``jax.jit(fun, **kwargs)`` compiled with the package's options (see :class:`_Jitted`);
    usable as a decorator, bare or with arguments (``@jit``, ``@jit(static_argnames=...)``)."""
    if fun is None:
        return functools.partial(jit, **kwargs)
    return _Jitted(fun, kwargs)


def device_array(x, dtype=None):
    """``jnp.asarray(x, dtype)``, for a concrete ``x`` without a compiled program: in jax 0.10
    ``jnp.asarray`` of a NumPy array or list compiles a small program for each shape (10-60 ms
    in a fresh process, repeat runs included), ``jax.device_put`` compiles none. A JAX array
    of that dtype is returned as it is; Python scalars keep their weak type as in ``jnp``."""
    if any(isinstance(leaf, core.Tracer) for leaf in jax.tree_util.tree_leaves(x)):
        return jax.numpy.asarray(x, dtype=dtype)  # inside a trace: what jnp does
    if isinstance(x, jax.Array) and (dtype is None or x.dtype == dtype):
        return x
    if dtype is None and isinstance(x, (bool, int, float, complex)):
        return jax.device_put(x)
    return jax.device_put(np.asarray(x, dtype=dtype))
