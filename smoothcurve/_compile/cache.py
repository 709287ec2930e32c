"""Compiled programs kept across processes, so that a repeat run (CLI, notebook, script) neither
traces nor lowers the planner and the statics again.

Two layers share one folder (:func:`enable_compilation_cache`):

- JAX's persistent compilation cache (XLA executables keyed by their HLO), for every jitted call;
- ``programs/``: the lowered programs of the calls that go through :func:`compiled` (the
  planner, its starts and the verification statics), serialized with ``jax.export``. A hit
  skips tracing and lowering, which XLA's cache cannot, and XLA's cache then supplies the
  executable. Each file is named by a hash of everything that shapes the program (the
  package's version and source, the JAX and jaxlib versions, the backend and device, x64,
  ``XLA_FLAGS``, the function, its static arguments and the shapes and dtypes of its inputs),
  so a stale file is never looked up, and a file whose checksum or deserialization fails is
  rebuilt.

Nothing compiled comes with the package: the first run of a problem shape fills the folder, and
``smoothcurve warmup`` fills it ahead of time.
"""

from __future__ import annotations

import atexit
import concurrent.futures
import gc
import hashlib
import os
import queue
import tempfile
import threading
import time
from pathlib import Path

import jax
import jaxlib

from .._core.jit import compiler_options, device_array

_MAGIC = b"smoothcurve-program-1\n"
CACHE_MAX_BYTES = 4 * 2**30  # JAX's cache evicts its least recently used entries beyond this
# XLA programs that compile in at least this long [s] are stored: the verification's and the
# output's small programs too, but not the tiny ones of single eager operations
MIN_COMPILE_S = 0.03
WORKERS = 2  # background threads that build prefetched programs, started on first use

_memory: dict = {}  # program key -> compiled program, for this process
_pending: dict = {}  # program key -> future of a program that prefetch() is building
_lock = threading.Lock()
_queue: queue.SimpleQueue = queue.SimpleQueue()  # prefetch()'s jobs, in the order asked
_workers: list = []
# counts, for tests and the CLI: programs "loaded" from ``programs/``, "traced" (and lowered),
# and "rebuilt" (a stored file that could not be read)
stats = {"traced": 0, "loaded": 0, "rebuilt": 0}
# seconds spent building programs in this process: "trace" is tracing and lowering (or loading
# a stored program instead), "xla" the XLA compile (or loading it from XLA's cache)
seconds = {"trace": 0.0, "xla": 0.0}
# called with (function name, seconds, how) after each program is built (smoothcurve warmup)
reporters: list = []


def enable_compilation_cache(path=None) -> Path:
    """Turn on JAX's persistent compilation cache and the package's cache of exported programs,
    and return their folder.

    The folder is ``path``, else ``$SMOOTHCURVE_CACHE_DIR``, else ``~/.cache/smoothcurve/jax``.
    XLA programs that took at least ``MIN_COMPILE_S`` [s] to compile are stored; a later
    process with the same JAX version, flags and shapes loads them. The planner's and the
    verification's whole programs are stored under ``programs/``. Processes may share the
    folder: JAX's entries are read and written under a file lock, and the least recently used
    ones are evicted beyond ``CACHE_MAX_BYTES``. Call it before the first plan of a session.
    """
    default = Path.home() / ".cache" / "smoothcurve" / "jax"
    cache = Path(path if path is not None else os.environ.get("SMOOTHCURVE_CACHE_DIR", default))
    cache.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(cache))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", MIN_COMPILE_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    # A positive size turns on JAX's file lock around every read and write of its cache.
    # Without it an entry is written in place, and another process that reads it half-written
    # (two CLI runs, a notebook beside a script, pytest's workers) aborts inside XLA.
    jax.config.update("jax_compilation_cache_max_size", CACHE_MAX_BYTES)
    _stamp_unstamped(cache)
    return cache


def _stamp_unstamped(cache: Path) -> None:
    """Give each JAX entry written without eviction its access-time file, dated by its
    modification time: JAX's eviction reads one for every entry, and without it every later
    write fails."""
    for entry in cache.glob("*-cache"):
        stamp = entry.with_name(entry.name.removesuffix("-cache") + "-atime")
        try:
            if not stamp.exists():
                stamp.write_bytes(entry.stat().st_mtime_ns.to_bytes(8, "little"))
        except OSError:  # read-only, or removed meanwhile: JAX reports its own failure
            pass


def _folder() -> Path | None:
    """``programs/`` of the enabled cache, or None when no cache is enabled."""
    root = jax.config.jax_compilation_cache_dir
    return Path(root) / "programs" if root else None


def _digest_source() -> str:
    h = hashlib.sha256()
    for path in sorted(Path(__file__).parents[1].rglob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()


# Read when the package is imported, with the code this process runs: a file edited while the
# process runs must not give that process's programs the edited code's name.
_source_digest = _digest_source()


def _is_key(leaf) -> bool:
    return jax.dtypes.issubdtype(getattr(leaf, "dtype", None), jax.dtypes.prng_key)


def _flat_inputs(args):
    """(leaves as arrays, treedef, key impls): typed PRNG keys travel as their raw data, which
    ``jax.export`` serializes, and are wrapped again inside the program."""
    leaves, treedef = jax.tree_util.tree_flatten(args)
    impls = [jax.random.key_impl(x) if _is_key(x) else None for x in leaves]
    flat = [
        jax.random.key_data(x) if impl is not None else device_array(x)
        for x, impl in zip(leaves, impls, strict=True)
    ]
    return flat, treedef, impls


def _signature(program_key) -> str:
    """The file name of a program: a hash of everything that shapes it (module docstring)."""
    from .. import __version__

    device = jax.devices()[0]
    parts = (
        __version__,
        _source_digest,
        jax.__version__,
        jaxlib.__version__,
        device.platform,
        getattr(device, "device_kind", ""),
        jax.config.jax_enable_x64,
        os.environ.get("XLA_FLAGS", ""),  # flags that change XLA's code change the program
        repr(program_key),
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def _write(path: Path, body: bytes) -> None:
    """Write ``body`` behind a header and its checksum, atomically."""
    blob = _MAGIC + hashlib.sha256(body).hexdigest().encode() + body
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)  # a concurrent reader sees the old file or the new one
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _read(path: Path) -> bytes:
    """The body of a file that :func:`_write` wrote, its checksum checked."""
    blob = path.read_bytes()
    head = len(_MAGIC) + 64
    if not blob.startswith(_MAGIC) or len(blob) <= head:
        raise ValueError("not a smoothcurve program")
    digest, body = blob[len(_MAGIC) : head].decode(), blob[head:]
    if hashlib.sha256(body).hexdigest() != digest:
        raise ValueError("checksum mismatch")
    return body


def _load(path: Path):
    return jax.export.deserialize(bytearray(_read(path)))


def _rewrap(leaves, impls):
    return [
        jax.random.wrap_key_data(x, impl=impl) if impl is not None else x
        for x, impl in zip(leaves, impls, strict=True)
    ]


def _flat_program(fn, static, treedef, impls):
    """``fn(*args, **static)`` as a jitted function of the flat leaves."""

    def program(*leaves):
        return fn(*jax.tree_util.tree_unflatten(treedef, _rewrap(leaves, impls)), **static)

    return jax.jit(program)


def _program_key(fn, static, flat, treedef, impls):
    shapes = tuple((tuple(x.shape), str(x.dtype)) for x in flat)
    program_key = (fn.__name__, repr(sorted(static.items())), str(treedef), shapes)
    return program_key + (tuple(map(str, impls)),)


def compiled(fn, args, static: dict):
    """A compiled ``fn(*args, **static)`` for the shapes of ``args``, kept in memory and, when
    the cache is enabled, on disk (see the module docstring). Returns a callable of ``args``.

    The program is named by ``fn``'s name, the static arguments and the inputs' tree structure
    (static pytree fields included), shapes and dtypes. A program that :func:`prefetch` is
    building is waited for, not built twice.
    """
    flat, treedef, impls = _flat_inputs(args)
    program_key = _program_key(fn, static, flat, treedef, impls)
    with _lock:
        program = _memory.get(program_key)
        pending = _pending.pop(program_key, None) if program is None else None
    if program is None:
        program = None if pending is None else _result_or_none(pending)
        if program is None:
            program = _build(fn, static, treedef, impls, flat, program_key)
        with _lock:
            _memory[program_key] = program

    def call(*call_args):
        return program(*_flat_inputs(call_args)[0])

    return call


def call(fn, *args, **static):
    """``fn(*args, **static)``, run by :func:`compiled`'s program: for the small programs that a
    plan runs once (its checks and its output), which a plain jit traces again in every
    process."""
    return compiled(fn, args, static)(*args)


def executable(fn, args, static: dict):
    """The compiled program of :func:`compiled` itself, a callable of the flat leaves of
    ``args`` (``jax.tree_util.tree_leaves`` order), for a caller that runs it many times: the
    leaves go in as they are, NumPy arrays included, where :func:`compiled`'s callable puts each
    on the device first (about 50 us an array on the CPU, more than a small program's run).
    Not for arguments that hold typed PRNG keys."""
    compiled(fn, args, static)
    flat, treedef, impls = _flat_inputs(args)
    with _lock:
        return _memory[_program_key(fn, static, flat, treedef, impls)]


def clear_programs() -> None:
    """Free the compiled programs this process holds: the package's (planners, verification,
    sharded batches) and JAX's own caches. The disk cache stays, so a later plan loads its
    program from there instead of compiling it again.

    Every compiled program keeps its machine code mapped in the process; a process that
    compiles thousands of distinct programs (a test session, a sweep over many sizes) can reach
    the system's limit on memory mappings (``vm.max_map_count``), where XLA aborts. Calling
    this between independent parts of such a run keeps the count bounded. Programs that
    :func:`prefetch` is still building are kept.
    """
    from . import sharding as _sharding

    with _lock:
        _memory.clear()
        for key in [k for k, future in _pending.items() if future.done()]:
            del _pending[key]
        _sharding._programs.clear()
    jax.clear_caches()
    gc.collect()


def prefetch(fn, args, static: dict) -> None:
    """Start building the program that ``compiled(fn, args, static)`` will ask for, on one of
    ``WORKERS`` background threads (in the order asked), so that its tracing and XLA compile
    overlap the caller's other work. ``args`` may hold ``jax.ShapeDtypeStruct`` leaves: only
    shapes and dtypes count. Nothing happens when the program is built or being built."""
    leaves, treedef = jax.tree_util.tree_flatten(args)
    if any(_is_key(x) for x in leaves):
        return
    flat = [x if isinstance(x, jax.ShapeDtypeStruct) else device_array(x) for x in leaves]
    impls = [None] * len(flat)
    program_key = _program_key(fn, static, flat, treedef, impls)
    with _lock:
        if program_key in _memory or program_key in _pending:
            return
        future = _pending[program_key] = concurrent.futures.Future()
        _queue.put((future, (fn, static, treedef, impls, flat, program_key)))
        if len(_workers) < min(WORKERS, len(_pending)):  # daemons: a process never waits at
            # exit for a program unused
            worker = threading.Thread(target=_serve, name="smoothcurve-jit", daemon=True)
            worker.start()
            _workers.append(worker)


def _serve():
    while True:
        future, job = _queue.get()
        if future.set_running_or_notify_cancel():
            try:
                future.set_result(_build(*job))
            except BaseException as err:  # handed to the caller, who builds it again
                future.set_exception(err)


@atexit.register
def _settle_at_exit() -> None:
    """At interpreter exit: cancel the programs that :func:`prefetch` has not started, and wait
    for the one it is building. A daemon thread that is still inside XLA when the interpreter
    finalises is killed there, and the process aborts (exit code 134): a plan whose target is
    not reached never asks for its prefetched verification."""
    with _lock:
        futures = list(_pending.values())
    for future in futures:
        future.cancel()
    concurrent.futures.wait(futures)


def _result_or_none(future):
    """A prefetched program, or None when its build failed (the caller then builds it and sees
    the error itself)."""
    try:
        return future.result()
    except Exception:
        return None


def _exported(program, flat, path: Path):
    """(the program's ``jax.export`` form, "loaded" or "traced"): loaded from ``path``, else
    traced and stored there. The form is None where ``jax.export`` cannot write it (the caller
    then lowers the plain program)."""
    if path.exists():
        try:
            exported = _load(path)
        except Exception:  # corrupt, truncated or from an incompatible build: rebuild it
            stats["rebuilt"] += 1
        else:
            stats["loaded"] += 1
            return exported, "loaded"
    stats["traced"] += 1
    try:
        exported = jax.export.export(program)(
            *[jax.ShapeDtypeStruct(x.shape, x.dtype) for x in flat]
        )
        _write(path, bytes(exported.serialize()))
    except Exception:  # a program jax.export cannot write, or a read-only or full disk
        return None, "traced"
    return exported, "traced"


def _build(fn, static, treedef, impls, flat, program_key):
    t0 = time.perf_counter()
    folder = _folder()
    program = _flat_program(fn, static, treedef, impls)
    if folder is None:  # no cache: the plain trace, lower and compile
        stats["traced"] += 1
        exported, how = None, "traced"
    else:
        exported, how = _exported(program, flat, folder / f"{_signature(program_key)}.bin")
    lowered = (program if exported is None else jax.jit(exported.call)).lower(*flat)
    t1 = time.perf_counter()
    executable = lowered.compile(compiler_options=compiler_options(fn))
    t2 = time.perf_counter()
    seconds["trace"] += t1 - t0
    seconds["xla"] += t2 - t1
    for report in reporters:
        report(fn.__name__, t2 - t0, how)
    return executable
