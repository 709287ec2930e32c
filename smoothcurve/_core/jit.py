"""``jax.jit`` with the XLA options the package compiles its programs with.

The package's programs are many small loops over a few dozen unknowns, and XLA's CPU compile
of them, not their run, is what a one-off user waits for. The options below shorten that
compile at the same run time (``benchmarks/planner_program.py`` and
``benchmarks/statics_compile.py`` measure them):

- ``xla_cpu_use_fusion_emitters = False``: each fusion is emitted with XLA's loop emitters
  rather than its fusion emitters, which compile the package's programs faster and run them
  as fast. A user's own jit of a package function (``jax.jit(jax.vmap(...))``) compiles
  without it and agrees with the package's program to 1e-12 (``tests/test_solver.py``).

Not used: ``xla_disable_hlo_passes = "while-loop-invariant-code-motion"``. Its gain in compile
time is small and uneven, and with it a user's ``jax.jit(jax.vmap(...))`` of the augmented
Lagrangian takes another outer step than the package's own program and ends 3e-7 away.

Programs that run for milliseconds once per plan (its random starts, the contact-adapted
refinement and its check, and the verification's forward statics) are marked :func:`quick`:
they also compile with ``xla_backend_optimization_level = 0``, XLA's backend optimisation off.
Their compile is most of their cost, and it shrinks far more than their short run grows, so a
first ``smoothcurve plan --example`` spends less time in XLA. The planner itself keeps the full
optimisation: without it, its run takes several times as long.

The options are compile options of each program (part of JAX's cache key), not process-wide
flags, so a user's own programs keep XLA's defaults; other backends ignore them.
"""

from __future__ import annotations

import functools
import os

import jax
import numpy as np
from jax._src import core
from jax._src.interpreters import ad, batching

COMPILER_OPTIONS = {
    "xla_cpu_use_fusion_emitters": False,
}
QUICK_OPTIONS = {**COMPILER_OPTIONS, "xla_backend_optimization_level": 0}
# SMOOTHCURVE_QUICK_COMPILE=1 compiles every package program with QUICK_OPTIONS: the shortest
# compile, the planner's run several times longer, the same values up to rounding (LLVM then
# fuses no multiply-add). The test suite runs so (tests/conftest.py), since compiling is most
# of its time; the command line and the library default to the options above.
QUICK_EVERYWHERE = os.environ.get("SMOOTHCURVE_QUICK_COMPILE", "") not in ("", "0")


def quick(fun):
    """Mark ``fun`` as a program that runs for milliseconds: the package compiles it with
    :data:`QUICK_OPTIONS` (its :func:`jit` and :func:`smoothcurve._compile.cache.compiled`)."""
    fun.compiler_options = QUICK_OPTIONS
    return fun


def compiler_options(fun) -> dict:
    """The XLA options the package compiles ``fun`` with: :data:`QUICK_OPTIONS` for a
    :func:`quick` function (and every function under ``SMOOTHCURVE_QUICK_COMPILE=1``), else
    :data:`COMPILER_OPTIONS`."""
    if QUICK_EVERYWHERE:
        return QUICK_OPTIONS
    return getattr(fun, "compiler_options", COMPILER_OPTIONS)


_FORWARDING = (batching.BatchTrace, ad.JVPTrace, ad.LinearizeTrace)


def _program_kind(args) -> str:
    """How a jitted call with ``args`` runs: ``"top"``, a program of its own (which may carry
    compile options); ``"eval"``, the same, called as at the top level; or ``"nested"``, staged
    into an enclosing trace.

    ``vmap``, ``jvp`` and the first pass of ``grad`` (``linearize``) hand a call whose
    arguments are none of their tracers to the trace below them, so where no ``jit`` encloses
    them such a call is the top-level program (``"eval"``: called as at the top level, it is
    the very program a plain call compiled, from JAX's in-memory cache; called through the
    traces, JAX compiles it again). ``vmap`` and ``jvp`` turn a call on their tracers into a
    batched or differentiated program of its own (``"top"``). This keeps a package function
    under ``jax.jacfwd`` or ``jax.vmap`` of a user's un-jitted code (the primal solve of
    :func:`smoothcurve.solve_statics`, say) from compiling a second program, without the
    package's options and with a longer XLA compile."""
    if core.trace_state_clean():
        return "top"
    traced = any(isinstance(leaf, core.Tracer) for leaf in jax.tree_util.tree_leaves(args))
    forwarding = (batching.BatchTrace, ad.JVPTrace) if traced else _FORWARDING
    trace = core.trace_ctx.trace
    while trace is not core.eval_trace:
        if not isinstance(trace, forwarding):  # jit, export and linearize's tangents stage
            return "nested"
        trace = trace.parent_trace
    if core.trace_ctx.axis_env is not core.top_axis_env:  # a named axis: collectives may use it
        return "nested"
    return "top" if traced else "eval"


class _Jitted:
    """A jitted function that compiles with its options (:func:`compiler_options`) wherever
    it runs as a program of its own (:func:`_program_kind`). JAX accepts compile options on
    top-level programs only, so where an enclosing trace stages it (a jit, or the tangents of
    a grad) it is the plain ``jax.jit`` of the same function, which the outer program inlines.
    ``lower``, ``trace`` and the rest are the top-level program's."""

    def __init__(self, fun, kwargs):
        self.compiler_options = compiler_options(fun)
        self._top = jax.jit(fun, compiler_options=self.compiler_options, **kwargs)
        self._nested = jax.jit(fun, **kwargs)
        functools.update_wrapper(self, fun)

    def __call__(self, *args, **kwargs):
        kind = _program_kind((args, kwargs))
        if kind == "eval":
            with core.set_current_trace(core.eval_trace):
                return self._top(*args, **kwargs)
        return (self._top if kind == "top" else self._nested)(*args, **kwargs)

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
    ``jnp.asarray`` of a NumPy array or list compiles a small program for each shape, in every
    fresh process (repeat runs included); ``jax.device_put`` compiles none. A JAX array
    of that dtype is returned as it is; Python scalars keep their weak type as in ``jnp``."""
    if any(isinstance(leaf, core.Tracer) for leaf in jax.tree_util.tree_leaves(x)):
        return jax.numpy.asarray(x, dtype=dtype)  # inside a trace: what jnp does
    if isinstance(x, jax.Array) and (dtype is None or x.dtype == dtype):
        return x
    if dtype is None and isinstance(x, (bool, int, float, complex)):
        return jax.device_put(x)
    return jax.device_put(np.asarray(x, dtype=dtype))


def prng_key(seed):
    """``jax.random.key(seed)`` for an integer seed, without a compiled program: in a fresh
    process ``jax.random.key`` compiles two small programs, and most of their cost is setting
    up MLIR, which a run that loads its programs (a repeat ``plan --example``) needs for
    nothing else. With x64 and the default ``threefry2x32`` the key's data is the seed's 64
    bits as two uint32 words (high, low), exactly as ``jax.random.key`` makes them; anything
    else (a key, a traced seed, x64 off, another PRNG) goes to ``jax.random.key``."""
    plain = isinstance(seed, (int, np.integer)) and not isinstance(seed, (bool, np.bool_))
    if (
        plain
        and -(2**63) <= int(seed) < 2**63
        and jax.config.jax_enable_x64
        and jax.config.jax_default_prng_impl == "threefry2x32"
    ):
        bits = int(seed) & 0xFFFFFFFFFFFFFFFF
        data = np.array([bits >> 32, bits & 0xFFFFFFFF], dtype=np.uint32)
        return jax.random.wrap_key_data(jax.device_put(data), impl="threefry2x32")
    return jax.random.key(seed)
