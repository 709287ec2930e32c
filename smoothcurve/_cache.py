"""Compiled programs kept across processes, so that a repeat run (CLI, notebook, script) neither
traces nor lowers the planner and the statics again.

Two layers share one folder (:func:`enable_compilation_cache`):

- JAX's persistent compilation cache (XLA executables keyed by their HLO), for every jitted call;
- ``programs/``: the package's own cache of the lowered programs of the calls that go through
  :func:`compiled` (the planner, its starts and the verification statics), serialized with
  ``jax.export``. A hit skips tracing and lowering, which the XLA cache cannot (issue 15: 10 s
  of a 16 s repeat run), and XLA's cache then supplies the executable. Each file is named by a
  hash of everything that shapes the program (the package's version and source, the JAX and
  jaxlib versions, the backend and device, x64, ``XLA_FLAGS``, the function, its static
  arguments and the shapes and dtypes of its inputs), so a stale file is never looked up; a
  file whose checksum or deserialization fails is rebuilt.

A third source comes with the package: ``_programs/``, the exported programs of the built-in
examples (``smoothcurve plan --example`` and ``--example three_modules``), built by ``python -m
smoothcurve._shipped`` from the package's own source and named the same way. So a first run of
an example, with an empty cache, traces nothing either; a package whose source differs from
the one they were built from (an edited checkout) never finds them, and
``SMOOTHCURVE_NO_SHIPPED=1`` ignores them.

A third layer sits above these: ``programs/*.exe``, the compiled machine code of each such
program (``jax.experimental.serialize_executable``), for this machine's CPU, written when the
program was compiled in this process. A repeat run loads it and so skips even the lowering
of the stored program (0.4-0.7 s of Python a program, which the planner, the refinement and
the verification's statics each paid on the main and the background threads). An executable
that XLA loaded from its own cache serializes without its kernels, so a program compiled
from XLA's cache (a cache folder from before this layer, or an executable evicted since) is
not written; it stays on the exported layer. A corrupt or unreadable file is rebuilt from
the layers below. The package's shipped machine code (``_programs/*.exe.xz``, LZMA) is
copied there, plain, when it is first loaded, so a repeat run skips its decompression.
"""

from __future__ import annotations

import atexit
import concurrent.futures
import dataclasses
import functools
import gc
import hashlib
import json
import lzma
import os
import pickle
import platform
import queue
import tempfile
import threading
import time
from pathlib import Path

import jax
import jaxlib
from jax._src.export._export import _module_to_bytecode
from jax._src.interpreters import mlir
from jax._src.lax import linalg as lax_linalg
from jax._src.lib import _jax
from jax._src.lib.mlir import passmanager
from jax.experimental import serialize_executable

from ._jit import compiler_options, device_array

_MAGIC = b"smoothcurve-program-1\n"
CACHE_MAX_BYTES = 4 * 2**30  # JAX's cache evicts its least recently used entries beyond this
PROGRAMS_MAX_BYTES = 2**30  # and programs/ its least recently used executables beyond this
# XLA programs that compile in at least this long [s] are stored: the verification's and the
# output's small programs too (a repeat `smoothcurve plan --example`: 6-7.5 s at 0.03, 8-8.5 s
# at 0.1, 10 s at 0.5), but not the tiny ones of single eager operations
MIN_COMPILE_S = 0.03
_memory: dict = {}  # program key -> compiled program, for this process
_pending: dict = {}  # program key -> future of a program that prefetch() is building
_lock = threading.Lock()
_queue: queue.SimpleQueue = queue.SimpleQueue()  # prefetch()'s jobs, in the order asked
WORKERS = 2  # background threads that build them, started on first use: the planner in one,
# the programs of its answer in the other, while the caller makes the starts
_workers: list = []
# prefetch()'s jobs that load machine code instead (local or shipped), in the order asked, on
# background threads of their own, so that a load never waits behind a compile
_load_queue: queue.SimpleQueue = queue.SimpleQueue()
_loaders: list = []
_LAPACK = ("set up LAPACK",)  # the key in _pending of that job (see prefetch)
# counts, for tests and the CLI: programs "loaded" (exported) and "executables" (their machine
# code, nothing lowered) from the cache folder, "shipped" (exported) and "shipped_code" (machine
# code) from the package
stats = {
    "traced": 0,
    "loaded": 0,
    "executables": 0,
    "shipped": 0,
    "shipped_code": 0,
    "rebuilt": 0,
}
SHIPPED = Path(__file__).parent / "_programs"  # the built-in examples' programs (docstring)
# seconds spent building programs in this process, for the CLI's account of a run: "trace" is
# tracing and lowering (or loading a stored program instead), "xla" the XLA compile (or
# loading the executable from XLA's cache)
seconds = {"trace": 0.0, "xla": 0.0}


def enable_compilation_cache(path=None) -> Path:
    """Turn on JAX's persistent compilation cache and the package's cache of compiled programs,
    and return their folder.

    The folder is ``path``, else ``$SMOOTHCURVE_CACHE_DIR``, else ``~/.cache/smoothcurve/jax``.
    XLA programs that took at least ``MIN_COMPILE_S`` (0.03 s) to compile are stored; a later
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
    """Give each JAX entry written without eviction (an older smoothcurve) its access-time file,
    dated by its modification time: JAX's eviction reads one for every entry, and without it
    every later write fails."""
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
    for path in sorted(Path(__file__).parent.rglob("*.py")):
        h.update(path.read_bytes())
    return h.hexdigest()


# Read when the package is imported, with the code this process runs: a file edited while the
# process runs must not give that process's programs the edited code's name.
_source_digest = _digest_source()


def _source() -> str:
    """A hash of the package's own source files: an edited checkout never loads old programs."""
    return _source_digest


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
    from . import __version__

    device = jax.devices()[0]
    parts = (
        __version__,
        _source(),
        jax.__version__,
        jaxlib.__version__,
        device.platform,
        getattr(device, "device_kind", ""),
        jax.config.jax_enable_x64,
        os.environ.get("XLA_FLAGS", ""),  # flags that change XLA's code change the program
        repr(program_key),
    )
    return hashlib.sha256(repr(parts).encode()).hexdigest()


def _read(path: Path) -> bytes:
    """The body of a file that :func:`_write` wrote, its checksum checked."""
    return _unwrap(path.read_bytes())


def _unwrap(blob: bytes) -> bytes:
    """The body of a blob that :func:`_write` wrote, its checksum checked."""
    head = len(_MAGIC) + 64
    if not blob.startswith(_MAGIC) or len(blob) <= head:
        raise ValueError("not a smoothcurve program")
    digest, body = blob[len(_MAGIC) : head].decode(), blob[head:]
    if hashlib.sha256(body).hexdigest() != digest:
        raise ValueError("checksum mismatch")
    return body


def _write(path: Path, body: bytes) -> None:
    blob = _MAGIC + hashlib.sha256(body).hexdigest().encode() + body
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(blob)
        os.replace(tmp, path)  # atomic: a concurrent reader sees the old file or the new one
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _load(path: Path):
    return jax.export.deserialize(bytearray(_read(path)))


def _without_locations(exported):
    """``exported`` with its program's source locations stripped (MLIR's ``strip-debuginfo``),
    or ``exported`` itself where that fails.

    Every operation of a lowered program carries a location: the name stack of the JAX
    functions it came from and its source line. XLA keeps them as each instruction's metadata,
    and the optimized HLO travels inside the compiled executable, so a repeat run parses all
    of it when it loads the machine code. The computation is the same; profiles and dumps of
    these programs lose the operations' names."""
    try:
        with mlir.make_ir_context():
            module = _jax.mlir.deserialize_portable_artifact(exported.mlir_module_serialized)
            passmanager.PassManager.parse("builtin.module(strip-debuginfo)").run(module.operation)
            body = _module_to_bytecode(module)
    except Exception:  # an MLIR without the pass, or a changed private API: keep them
        return exported
    return dataclasses.replace(exported, mlir_module_serialized=body)


def _store(path: Path, exported) -> None:
    _write(path, bytes(exported.serialize()))


@functools.cache
def _cpu_flags() -> tuple[str, ...]:
    """This machine's CPU feature flags (Linux's ``/proc/cpuinfo``), sorted; empty elsewhere."""
    try:
        with open("/proc/cpuinfo") as f:
            line = next((line for line in f if line.startswith(("flags", "Features"))), "")
    except OSError:
        line = ""
    return tuple(sorted(set(line.partition(":")[2].split())))


# Flags of /proc/cpuinfo that name no instruction a compiler emits in a user program: the
# hypervisor, timers, topology, interrupt controllers, paging and protection modes of the kernel,
# and the mitigations of speculative execution. Hosts of one CPU model differ in these (the
# hypervisor and microcode decide them), and their code runs the same, so the comparison of
# machines leaves them out. So are instructions that a compiler emits only where the source
# names them (an intrinsic): random numbers (rdrand, rdseed), time stamps and processor ids
# (rdtscp, rdpid), cache-line flushes (clflush, clflushopt, clwb, clzero), the OS's state saving
# (the xsave family, xgetbv1), fsgsbase, monitor and mwaitx; instructions only the kernel may run
# (wbnoinvd, invpcid, xsaves); and erms and fsrm, which only make the old rep movsb fast. XLA's
# code names none of them, and hosts differ in them too: Linux hides rdseed on AMD Zen 5 (an
# erratum), and hypervisors hide wbnoinvd and rdtscp. Every other flag counts: one unknown to
# this list is kept, so a new instruction set is never assumed present (and misalignsse, a mode
# that compiled SSE code may rely on, counts too).
_NOT_INSTRUCTIONS = frozenset(
    """
    acpi amd_ppin amd_ssbd amd_stibp aperfmperf apic arat arch_capabilities arch_perfmon
    avic bts cmp_legacy constant_tsc cpb cpuid cpuid_fault cr8_legacy de decodeassists ds_cpl
    dtes64 dtherm epb ept ept_ad est extapic extd_apicid flexpriority flush_l1d flushbyasid
    fxsr_opt hw_pstate ht hwp hwp_act_window hwp_epp hwp_notify hwp_pkg_req hypervisor ibpb
    ibrs ibrs_enhanced ibs ida intel_ppin intel_pt invpcid_single irperf lbrv mca md_clear mce
    msr mtrr nodeid_msr nonstop_tsc nopl npt nrip_save nx osvw overflow_recov
    pae pat pausefilter pbe pcid pdcm pdpe1gb perfctr_core perfctr_llc perfctr_nb pfthreshold
    pge pln proc_feedback pse pse36 pti pts rapl rep_good skinit smap smep
    split_lock_detect ss ssbd stibp succor svm svm_lock tce tm tm2 topoext tpr_shadow
    tsc_adjust tsc_deadline_timer tsc_known_freq tsc_reliable tsc_scale umip v_spec_ctrl
    v_vmsave_vmload vgif virt_ssbd vme vmcb_clean vmmcall vmx vnmi vpid wdt x2apic xtopology
    xtpr
    clflush clflushopt clwb clzero erms fsgsbase fsrm invpcid monitor mwaitx rdpid rdrand rdseed
    rdtscp wbnoinvd xgetbv1 xsave xsavec xsaveerptr xsaveopt xsaves
    """.split()
)


def _instruction_flags(flags) -> frozenset:
    """The flags among ``flags`` that may name instructions in compiled code (all but
    :data:`_NOT_INSTRUCTIONS`)."""
    return frozenset(flags) - _NOT_INSTRUCTIONS


@functools.cache
def _machine() -> str:
    """A short name of this machine's CPU (architecture and, on Linux, the flags of its
    instruction sets): a compiled executable runs only on a CPU with the instructions it uses."""
    flags = sorted(_instruction_flags(_cpu_flags()))
    return hashlib.sha256(f"{platform.machine()} {tuple(flags)}".encode()).hexdigest()[:16]


def machine_info() -> dict:
    """The CPU that this process compiles for, as the shipped programs' manifest records it."""
    return {"architecture": platform.machine(), "cpu_flags": list(_cpu_flags())}


@functools.cache
def _runs_shipped_code() -> bool:
    """Whether the package's shipped machine code may run here: it was compiled on a machine of
    this architecture whose every instruction-set flag this one has too (so it uses no
    instruction this CPU lacks; flags of the hypervisor, timers and mitigations, which differ
    between hosts of one CPU model, do not count), by the same jax and jaxlib (their versions
    are in each program's name)."""
    try:
        built_on = json.loads((SHIPPED / "MANIFEST.json").read_text())["machine"]
        flags = set(built_on["cpu_flags"])
    except Exception:  # absent, unreadable or from before machine code was shipped
        return False
    here = machine_info()
    return (
        bool(flags)
        and built_on["architecture"] == here["architecture"]
        and _instruction_flags(flags) <= set(here["cpu_flags"])
    )


def _load_executable(path: Path):
    """A compiled program from :func:`_store_executable`'s file."""
    return _executable_from(_read(path))


def _executable_from(body: bytes):
    """A compiled program from the body of :func:`_store_executable`'s file. Where the program
    calls LAPACK (its custom calls are named ``lapack_*``), LAPACK's entry points are set up
    too, as lowering would have: that imports SciPy's LAPACK (0.2-0.4 s, once a process),
    which a program without LAPACK, such as the starts, does not wait for."""
    payload, in_tree, out_tree = pickle.loads(body)
    device = jax.local_devices()[:1]  # the device a program of its own runs on
    executable = serialize_executable.deserialize_and_load(
        payload, in_tree, out_tree, execution_devices=device
    )
    if jax.default_backend() == "cpu" and b"lapack_" in payload:
        lax_linalg.initialize_lapack()
    return executable


def _store_executable(path: Path, executable) -> None:
    try:
        _store_body(path, pickle.dumps(serialize_executable.serialize(executable)))
    except Exception:  # a program that cannot be serialized
        pass


def _store_body(path: Path, body: bytes) -> None:
    """Write the body of an executable's file (:func:`_executable_from` reads it)."""
    try:
        _write(path, body)
        _evict(path.parent, PROGRAMS_MAX_BYTES)
    except Exception:  # a read-only or full disk
        pass


def _evict(folder: Path, max_bytes: int) -> None:
    """Remove the least recently used executables (by modification time, which a load
    renews) until those of ``folder`` take at most ``max_bytes``: a sweep over many problem
    shapes (0.3-3 MB each) does not fill the disk."""
    entries = []
    for exe in folder.glob("*.exe"):
        try:
            info = exe.stat()
        except OSError:  # removed meanwhile by another process
            continue
        entries.append((info.st_mtime_ns, info.st_size, exe))
    total = sum(size for _, size, _ in entries)
    for _, size, exe in sorted(entries):
        if total <= max_bytes:
            break
        exe.unlink(missing_ok=True)
        total -= size


def _touch(path: Path) -> None:
    try:
        os.utime(path)  # recently used: evicted last
    except OSError:
        pass


class _Hits(threading.local):
    count = 0  # this thread's hits of XLA's persistent cache


_hits = _Hits()


def _count_hits(event: str, **_) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _hits.count += 1


jax.monitoring.register_event_listener(_count_hits)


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
    """``fn(*args, **static)``, run by :func:`compiled`'s program: for the small programs that
    a plan runs once (its checks and its output), which a plain jit traces again in every
    process and compiles in every first one, while this loads them (and the package ships them
    for its examples)."""
    return compiled(fn, args, static)(*args)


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
    from smoothcurve import _sharding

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
    overlap the caller's other work (XLA's CPU compile of one program keeps the cores only
    partly busy). ``args`` may hold ``jax.ShapeDtypeStruct`` leaves: only shapes and dtypes
    count. Nothing happens when the program is built or being built."""
    leaves, treedef = jax.tree_util.tree_flatten(args)
    if any(_is_key(x) for x in leaves):
        return
    flat = [x if isinstance(x, jax.ShapeDtypeStruct) else device_array(x) for x in leaves]
    impls = [None] * len(flat)
    program_key = _program_key(fn, static, flat, treedef, impls)
    loads = _machine_code_of(program_key) is not None
    jobs, workers = (_load_queue, _loaders) if loads else (_queue, _workers)
    with _lock:
        if program_key in _memory or program_key in _pending:
            return
        if loads and _LAPACK not in _pending and jax.default_backend() == "cpu":
            # set up LAPACK on one loader while the other loads the first program (which
            # sets it up after its load otherwise)
            _pending[_LAPACK] = concurrent.futures.Future()
            jobs.put((_pending[_LAPACK], None))
        future = _pending[program_key] = concurrent.futures.Future()
        jobs.put((future, (fn, static, treedef, impls, flat, program_key)))
        if len(workers) < min(WORKERS, len(_pending)):  # daemons: a process never waits at
            # exit for a program unused
            name = "smoothcurve-load" if loads else "smoothcurve-jit"
            worker = threading.Thread(target=_serve, args=(jobs,), name=name)
            worker.daemon = True
            worker.start()
            workers.append(worker)


def _serve(jobs):
    while True:
        future, job = jobs.get()
        if future.set_running_or_notify_cancel():
            try:
                future.set_result(lax_linalg.initialize_lapack() if job is None else _build(*job))
            except BaseException as err:  # handed to the caller, who builds it again
                future.set_exception(err)


@atexit.register
def _settle_at_exit() -> None:
    """At interpreter exit: cancel the programs that :func:`prefetch` has not started, and
    wait for the one it is building. A daemon thread that is still inside XLA when the
    interpreter finalises is killed there, and the process aborts ("terminate called ...
    FATAL: exception not rethrown", exit code 134): a plan whose target is not reached never
    asks for its prefetched verification, and ended so."""
    with _lock:
        futures = list(_pending.values())
    for future in futures:
        future.cancel()
    concurrent.futures.wait(futures)


def _result_or_none(future):
    """A prefetched program, or None when its build failed (the caller then builds it and
    sees the error itself)."""
    try:
        return future.result()
    except Exception:
        return None


def _local_code(signature: str) -> Path | None:
    """The cache folder's file of this machine's code of the program of that signature (it may
    not exist), or None: no cache, or several processes (under ``jax.distributed`` the programs
    span them)."""
    folder = _folder()
    if folder is None or jax.process_count() != 1:
        return None
    return folder / f"{signature}-{_machine()}.exe"


def _shipped_code(signature: str) -> Path | None:
    """The package's own file of the machine code of the program of that signature, or None
    (absent, not for this CPU, several processes, or turned off by ``SMOOTHCURVE_NO_SHIPPED``
    or ``SMOOTHCURVE_NO_SHIPPED_CODE``)."""
    path = SHIPPED / f"{signature}.exe.xz"
    off = os.environ.get("SMOOTHCURVE_NO_SHIPPED") or os.environ.get("SMOOTHCURVE_NO_SHIPPED_CODE")
    if off or jax.process_count() != 1 or not _runs_shipped_code() or not path.exists():
        return None
    return path


def _machine_code_of(program_key) -> Path | None:
    """The file that :func:`_build` will load the program's machine code from, if any."""
    signature = _signature(program_key)
    local = _local_code(signature)
    return local if local is not None and local.exists() else _shipped_code(signature)


def _shipped(name: str):
    """The package's own exported program of that file name, or None (absent, turned off by
    ``SMOOTHCURVE_NO_SHIPPED``, or unreadable: then the caller builds it as usual)."""
    path = SHIPPED / name
    if os.environ.get("SMOOTHCURVE_NO_SHIPPED") or not path.exists():
        return None
    try:
        exported = _load(path)
    except Exception:
        return None
    stats["shipped"] += 1
    return exported


def _build(fn, static, treedef, impls, flat, program_key):
    t0 = time.perf_counter()
    folder = _folder()
    signature = _signature(program_key)
    machine_code = _local_code(signature)
    if machine_code is not None and machine_code.exists():
        try:
            executable = _load_executable(machine_code)
        except Exception:  # corrupt, truncated or from an incompatible build: rebuild it
            stats["rebuilt"] += 1
            machine_code.unlink(missing_ok=True)  # (rewritten below, unless XLA's cache has it)
        else:
            _touch(machine_code)
            stats["executables"] += 1
            seconds["xla"] += time.perf_counter() - t0
            return executable
    if (shipped_code := _shipped_code(signature)) is not None:
        try:
            body = _unwrap(lzma.decompress(shipped_code.read_bytes()))
            executable = _executable_from(body)
        except Exception:  # unreadable: passed over, never trusted
            pass
        else:
            stats["shipped_code"] += 1
            if machine_code is not None:  # a plain copy: later runs skip the decompression
                _store_body(machine_code, body)
            seconds["xla"] += time.perf_counter() - t0
            return executable
    program = _flat_program(fn, static, treedef, impls)
    name = f"{signature}.bin"
    exported = _shipped(name)
    if exported is None and folder is None:  # no cache: the plain trace, lower and compile
        stats["traced"] += 1
        lowered = program.lower(*flat)
    else:
        path = None if folder is None else folder / name
        if exported is None and path.exists():
            try:
                exported = _load(path)
                stats["loaded"] += 1
            except Exception:  # corrupt, truncated or from an incompatible build: rebuild it
                stats["rebuilt"] += 1
        if exported is None:
            stats["traced"] += 1
            try:
                exported = _without_locations(
                    jax.export.export(program)(
                        *[jax.ShapeDtypeStruct(x.shape, x.dtype) for x in flat]
                    )
                )
                _store(path, exported)
            except Exception:  # a program jax.export cannot write, or a read-only or full
                # disk: only the next run pays for it, with a trace
                pass
        lowered = (program if exported is None else jax.jit(exported.call)).lower(*flat)
    t1 = time.perf_counter()
    hits = _hits.count
    executable = lowered.compile(compiler_options=compiler_options(fn))
    if machine_code is not None and _hits.count == hits:  # compiled here, not XLA's cache
        _store_executable(machine_code, executable)
    seconds["trace"] += t1 - t0
    seconds["xla"] += time.perf_counter() - t1
    return executable
