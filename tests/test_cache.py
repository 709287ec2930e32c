"""The cache of compiled programs (issue 15): a repeat process loads instead of tracing, a corrupt
file is rebuilt, and the loaded program gives the traced program's results bit for bit."""

import contextlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import mappings

SCRIPT = """
import json, sys
import jax, numpy as np
import smoothcurve as sc
from smoothcurve import _cache
from smoothcurve._config import example_path
from smoothcurve._planning import _timed_starts

if sys.argv[1] != "none":  # "none": no cache, the plain trace, lower and compile
    sc.enable_compilation_cache(sys.argv[1])
problem, _ = sc.load_problem(example_path("behind_obstacle"))
before = dict(_cache.stats)  # (the problem's checks run programs of their own)
(z,), _, _ = _timed_starts([problem], [jax.random.key(3)], 8, True)
stats = {k: v - before[k] for k, v in _cache.stats.items()}
print(json.dumps({"stats": stats, "z": np.asarray(z).tolist()}))
"""


def _run(cache_dir):
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, str(cache_dir)],
        capture_output=True,
        text=True,
        check=True,
    )
    result = json.loads(out.stdout.strip().splitlines()[-1])
    return result["stats"], np.asarray(result["z"])


def _stats(**counts):
    zero = ("traced", "loaded", "executables", "shipped", "shipped_code", "rebuilt")
    return {**dict.fromkeys(zero, 0), **counts}


def test_repeat_process_loads_and_a_corrupt_file_is_rebuilt(tmp_path):
    plain, z_plain = _run("none")
    assert plain == _stats(traced=1)
    first, z_traced = _run(tmp_path)
    np.testing.assert_array_equal(z_traced, z_plain)  # the exported program = the traced one
    assert first == _stats(traced=1)
    files = list((tmp_path / "programs").glob("*.bin"))
    assert len(files) == 1
    # its machine code, compiled in this process (not from XLA's cache), is kept beside it (as
    # are plain copies of the shipped machine code of the problem's checks, which it loaded)
    exes = list((tmp_path / "programs").glob("*.exe"))
    [machine_code] = [exe for exe in exes if exe.name.startswith(files[0].stem)]
    repeat, z_compiled = _run(tmp_path)
    assert repeat == _stats(executables=1)  # neither traced nor lowered
    np.testing.assert_array_equal(z_compiled, z_traced)
    blob = bytearray(machine_code.read_bytes())
    blob[len(blob) // 2] ^= 0xFF
    machine_code.write_bytes(bytes(blob))
    corrupt, z_exported = _run(tmp_path)  # a corrupt executable: the exported program instead
    assert corrupt == _stats(loaded=1, rebuilt=1)
    np.testing.assert_array_equal(z_exported, z_traced)
    machine_code.unlink(missing_ok=True)  # from here on the layers below, without executables
    # JAX's entries were read and written under its file lock, so processes sharing the folder
    # never read one half-written (an abort inside XLA, seen with pytest's workers)
    assert (tmp_path / ".lockfile").exists()
    assert list(tmp_path.glob("*-atime"))

    second, z_loaded = _run(tmp_path)
    # no tracing in a fresh process
    assert second == _stats(loaded=1)
    np.testing.assert_array_equal(z_loaded, z_traced)

    blob = bytearray(files[0].read_bytes())
    blob[len(blob) // 2] ^= 0xFF  # one flipped byte: the checksum no longer matches
    files[0].write_bytes(bytes(blob))
    for exe in (tmp_path / "programs").glob("*.exe"):
        exe.unlink()
    third, z_rebuilt = _run(tmp_path)
    assert third == _stats(traced=1, rebuilt=1)
    np.testing.assert_array_equal(z_rebuilt, z_traced)

    files[0].write_bytes(b"not a program")  # truncated or foreign: rebuilt as well
    for exe in (tmp_path / "programs").glob("*.exe"):
        exe.unlink()
    fourth, _ = _run(tmp_path)
    assert fourth == _stats(traced=1, rebuilt=1)
    for exe in (tmp_path / "programs").glob("*.exe"):
        exe.unlink()
    fifth, z_again = _run(tmp_path)  # and the rebuilt file is good again
    assert fifth == _stats(loaded=1)
    np.testing.assert_array_equal(z_again, z_traced)


LAZY = """
import sys
import smoothcurve
import smoothcurve.cli as cli
try:
    cli.main(["--help"])
except SystemExit:
    pass
try:
    cli.main(["plan", "--example", "--json", "/nonexistent-folder/x.json"])
except SystemExit:
    pass
print("jax" in sys.modules)
import smoothcurve as sc
print(sc.tip_pose(sc.Segment(), [1.0, 0.0, 0.0, 1.0]).dtype)
"""


def test_import_help_and_a_refused_argument_do_not_import_jax():
    """Issue 15: ``import smoothcurve``, ``--help`` and a bad output path answer without JAX;
    the first public name that needs it imports it, in float64."""
    out = subprocess.run([sys.executable, "-c", LAZY], capture_output=True, text=True, check=True)
    lines = out.stdout.strip().splitlines()
    assert lines[-2] == "False", out.stdout + out.stderr
    assert lines[-1] == "float64"


def test_entries_of_an_older_cache_get_the_access_time_that_eviction_reads(tmp_path):
    """A cache folder written before eviction was on has no ``-atime`` files; JAX's eviction
    reads one for every entry, so without them every later write would fail."""
    from smoothcurve import _cache

    old = tmp_path / "jit_f-abc-cache"
    old.write_bytes(b"x" * 10)
    kept = tmp_path / "jit_g-def-atime"
    kept.write_bytes((7).to_bytes(8, "little"))
    (tmp_path / "jit_g-def-cache").write_bytes(b"y")
    _cache._stamp_unstamped(tmp_path)
    stamp = tmp_path / "jit_f-abc-atime"
    assert int.from_bytes(stamp.read_bytes(), "little") == old.stat().st_mtime_ns
    assert int.from_bytes(kept.read_bytes(), "little") == 7  # an existing stamp is kept


def test_a_prefetched_program_is_built_once_in_the_background_and_used():
    import jax
    import jax.numpy as jnp

    from smoothcurve import _cache

    def scaled_sum(x, y, *, scale):
        return scale * jnp.sum(x * y)

    x, y = jnp.arange(3.0), jnp.full(3, 2.0)
    shape = jax.ShapeDtypeStruct((3,), jnp.float64)
    before = sum(_cache.stats.values())
    _cache.prefetch(scaled_sum, (shape, y), {"scale": 0.5})
    _cache.prefetch(scaled_sum, (shape, shape), {"scale": 0.5})  # the same program: a no-op
    assert len([k for k in _cache._pending if k[0] == "scaled_sum"]) <= 1
    out = _cache.compiled(scaled_sum, (x, y), {"scale": 0.5})(x, y)
    assert float(out) == 3.0  # 0.5 * (0 + 2 + 4)
    assert sum(_cache.stats.values()) == before + 1  # built (or loaded) once
    assert not [k for k in _cache._pending if k[0] == "scaled_sum"]
    other = _cache.compiled(scaled_sum, (x, y), {"scale": 1.0})(x, y)  # not prefetched: built
    assert float(other) == 6.0 and sum(_cache.stats.values()) == before + 2


def test_clear_programs_frees_the_mappings_of_compiled_code_and_programs_still_run():
    import jax
    import jax.numpy as jnp

    import smoothcurve as sc
    from smoothcurve import _cache

    def shifted(x, *, shift):
        return jnp.sin(x) + shift

    sc.clear_programs()
    start = mappings()
    x = jnp.arange(3.0)
    for shift in range(60):  # 60 distinct programs, each with its own machine code
        _cache.compiled(shifted, (x,), {"shift": float(shift)})(x)
    grown = mappings()
    sc.clear_programs()
    assert not _cache._memory
    freed = mappings()
    if start:  # Linux: each executable held at least one mapping, and clearing gave them back
        assert grown - start >= 60 and freed - start < (grown - start) / 4
    again = _cache.compiled(shifted, (x,), {"shift": 2.0})(x)  # rebuilt (or loaded from disk)
    np.testing.assert_allclose(np.asarray(again), np.sin(np.arange(3.0)) + 2.0, rtol=1e-15)
    assert jax.numpy.asarray(again).dtype == jnp.float64


def test_package_jit_compiles_with_its_options_at_the_top_level_and_plain_inside_a_trace():
    """JAX refuses compile options on a nested jit: the package's ``jit`` runs its own options
    only at the top level and is an ordinary jit inside jit, vmap and grad, with equal values."""
    import jax
    import jax.numpy as jnp

    from smoothcurve._jit import COMPILER_OPTIONS, jit

    def f(x, p):
        return jnp.sin(x) * p + jnp.sum(jnp.cos(x) ** 2)

    fast = jit(f, static_argnames="p")
    x = jnp.linspace(0.0, 1.0, 5)
    top = fast(x, p=2.0)
    np.testing.assert_allclose(top, jax.jit(f, static_argnames="p")(x, p=2.0), rtol=1e-15)
    np.testing.assert_allclose(jax.jit(lambda y: fast(y, p=2.0))(x), top, rtol=1e-15)
    rows = jnp.stack([x, 2.0 * x])
    np.testing.assert_allclose(
        jax.vmap(lambda y: fast(y, p=2.0))(rows), jnp.stack([f(r, 2.0) for r in rows]), rtol=1e-15
    )
    g = jax.grad(lambda y: jnp.sum(fast(y, p=2.0)))(x)
    # d/dx_j of sum_i (p sin x_i + sum_k cos^2 x_k) = p cos x_j - n sin 2x_j
    np.testing.assert_allclose(g, 2.0 * jnp.cos(x) - x.size * jnp.sin(2.0 * x), rtol=1e-13)
    assert fast.__name__ == "f"
    # the top-level program carries the options (lower and compile reach it too)
    assert fast.lower(x, p=2.0).compile(compiler_options=COMPILER_OPTIONS) is not None
    assert COMPILER_OPTIONS["xla_cpu_use_fusion_emitters"] is False


def _compiled_names(monkeypatch):
    """A list that fills with the module name of each program XLA compiles (or reads from a
    cache) from now on."""
    from jax._src import compiler

    names, compile_ = [], compiler.compile_or_get_cached

    def spy(backend, computation, *args, **kwargs):
        names.append(str(computation.operation.attributes["sym_name"]).strip('"'))
        return compile_(backend, computation, *args, **kwargs)

    monkeypatch.setattr(compiler, "compile_or_get_cached", spy)
    return names


def test_a_package_program_called_under_vmap_or_jacfwd_is_the_top_level_program(monkeypatch):
    """Under vmap and jacfwd (not jit), a package jit whose arguments are none of their tracers
    is the program a plain call compiled: no second compile; on their tracers it is one batched
    (or differentiated) program; under jit it is staged (and JAX takes no options there). The
    values are those of plain JAX in every case."""
    import jax
    import jax.numpy as jnp

    from smoothcurve import _jit
    from smoothcurve._jit import jit

    def _kind_probe(x, c):
        return jnp.sin(x) * c + jnp.cos(c * x)

    f = jit(_kind_probe)
    c, x0 = jnp.asarray(2.0), jnp.asarray(0.3)
    kinds, kind_of = [], _jit._program_kind
    monkeypatch.setattr(_jit, "_program_kind", lambda a: kinds.append(kind_of(a)) or kinds[-1])
    names = _compiled_names(monkeypatch)

    def g(x):
        return f(x0, c) * x + f(x, c)

    def plain(x, c=2.0):
        return np.sin(x) * c + np.cos(c * x)

    dg = plain(0.3) + 2.0 * np.cos(1.0) - 2.0 * np.sin(2.0)  # d/dx of g at x = 1
    xs = np.linspace(0.0, 1.0, 3)
    f(x0, c)
    del names[:]
    # on concrete arguments only: the plain call's program, compiled once above
    np.testing.assert_allclose(jax.jacfwd(lambda x: f(x0, c) * x)(1.0), plain(0.3), rtol=1e-15)
    np.testing.assert_allclose(jax.vmap(lambda x: f(x0, c) * x)(xs), plain(0.3) * xs, rtol=1e-15)
    assert "jit__kind_probe" not in names, names
    assert kinds == ["top", "eval", "eval"]
    del kinds[:]
    np.testing.assert_allclose(jax.jacfwd(g)(1.0), dg, rtol=1e-14)
    np.testing.assert_allclose(jax.grad(g)(1.0), dg, rtol=1e-14)
    batched = jax.vmap(g)(jnp.asarray(xs))
    np.testing.assert_allclose(batched, plain(0.3) * xs + plain(xs), rtol=1e-14)
    np.testing.assert_allclose(jax.jit(g)(1.0), plain(0.3) + plain(1.0), rtol=1e-14)
    assert kinds == ["eval", "top"] + ["eval", "nested"] + ["eval", "top"] + ["nested"] * 2


def test_statics_under_jacfwd_reuses_its_compiled_kernel(monkeypatch):
    """``jax.jacfwd`` of an un-jitted function of ``solve_statics`` (a fit's Jacobian) runs the
    kernel that the plain solve compiled, and its Jacobian matches central differences."""
    import jax
    import jax.numpy as jnp

    import smoothcurve as sc

    forces = jnp.asarray([0.164, 51.444])

    def tip(p):  # a free arc under a dead tip load (no obstacle: a small kernel)
        seg = sc.Segment(EI=jnp.exp(p[0]), d=jnp.exp(p[1]))
        return sc.solve_statics(seg, forces, loads=([1.0], [[0.0, -1.0]])).tip_pose

    p = jnp.log(jnp.asarray([1.1, 0.045]))
    names = _compiled_names(monkeypatch)
    base = tip(p)
    assert names.count("jit__statics_kernel") == 1
    J = jax.jacfwd(tip)(p)
    assert names.count("jit__statics_kernel") == 1, names
    h = 1e-6
    fd = np.stack(
        [(tip(p.at[k].add(h)) - tip(p.at[k].add(-h))) / (2 * h) for k in range(2)], axis=1
    )
    assert np.all(np.isfinite(base))
    np.testing.assert_allclose(J, fd, rtol=1e-5, atol=1e-8)


def test_quick_programs_compile_without_backend_optimisation_and_the_planner_with_it(
    monkeypatch,
):
    """The programs that run for milliseconds (starts, refinement, verification) compile with
    XLA's backend optimisation off, through the cache and at the top level, to the same values;
    the planner and the forward statics keep it."""
    import jax
    import jax.numpy as jnp

    from smoothcurve import (
        _adapted,
        _cache,
        _planning,
        _sensitivity,
        _statics,
        _trajectory,
        _verify,
    )
    from smoothcurve._jit import COMPILER_OPTIONS, QUICK_OPTIONS, compiler_options, jit, quick

    assert QUICK_OPTIONS["xla_backend_optimization_level"] == 0
    assert "xla_backend_optimization_level" not in COMPILER_OPTIONS
    for fn in (_planning._random_starts, _adapted._solve_kernel, _adapted._evaluate):
        assert compiler_options(fn) == QUICK_OPTIONS, fn.__name__
    assert _verify._statics_many_jit.compiler_options == QUICK_OPTIONS
    # straight-line derivatives and checks run once per call: plan_jacobian, the statics'
    # implicit tangents and compliance, a trajectory's forward statics along its steps
    for once in (
        _sensitivity._jacobian_jit,
        _statics._implicit_tangents_jit,
        _statics._compliance_jit,
        _trajectory._follow_map_jit,
    ):
        assert once.compiler_options == QUICK_OPTIONS, once.__name__
    # a forward statics solve keeps the full optimisation: in contact a solve runs about three
    # times as long without it (benchmarks/statics_compile.py), and users call it in loops
    for fn in (_statics._statics_jit, _statics._statics_batch_jit, _statics._statics_map_jit):
        assert fn.compiler_options == COMPILER_OPTIONS, fn.__name__
    assert compiler_options(_planning._plan_batch) == COMPILER_OPTIONS
    assert _planning._plan_batch_jit.compiler_options == COMPILER_OPTIONS

    seen = []
    compile_ = jax.stages.Lowered.compile

    def spy(self, compiler_options=None, **kwargs):
        seen.append(compiler_options)
        return compile_(self, compiler_options=compiler_options, **kwargs)

    monkeypatch.setattr(jax.stages.Lowered, "compile", spy)

    def _quick_probe_square(x):
        return jnp.tanh(x) ** 2 + jnp.sum(x)

    def _full_probe_square(x):
        return jnp.tanh(x) ** 2 + jnp.sum(x)

    x = jnp.linspace(-1.0, 1.0, 7)
    expected = np.tanh(np.asarray(x)) ** 2 + float(np.sum(np.asarray(x)))
    quick_out = _cache.compiled(quick(_quick_probe_square), (x,), {})(x)
    assert seen[-1] == QUICK_OPTIONS
    full_out = _cache.compiled(_full_probe_square, (x,), {})(x)
    assert seen[-1] == COMPILER_OPTIONS
    np.testing.assert_allclose(quick_out, expected, rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(full_out, expected, rtol=1e-14, atol=1e-15)
    top = jit(quick(lambda y: jnp.tanh(y) ** 2 + jnp.sum(y)))
    assert top.compiler_options == QUICK_OPTIONS
    np.testing.assert_allclose(top(x), expected, rtol=1e-14, atol=1e-15)


def _offset_square(x, *, shift):
    return (x + shift) ** 2


def test_a_shipped_program_is_loaded_first_and_a_bad_or_refused_one_is_passed_over(
    tmp_path, monkeypatch
):
    """The package's own programs (``_programs/``) are looked up before the cache folder; an
    unreadable one, or any with ``SMOOTHCURVE_NO_SHIPPED`` set, is passed over, never trusted."""
    import shutil

    import jax.numpy as jnp

    from smoothcurve import _cache

    shipped = tmp_path / "shipped"
    shipped.mkdir()
    monkeypatch.setattr(_cache, "SHIPPED", shipped)
    monkeypatch.delenv("SMOOTHCURVE_NO_SHIPPED", raising=False)
    x, static = jnp.arange(4.0), {"shift": 0.25}
    expected = np.asarray((x + 0.25) ** 2)
    flat, treedef, impls = _cache._flat_inputs((x,))
    name = _cache._signature(_cache._program_key(_offset_square, static, flat, treedef, impls))

    def run(machine_code=False):
        """The counts of one build; without ``machine_code`` the compiled executable the cache
        folder may hold (looked up before every exported program) is removed first."""
        if not machine_code:
            for exe in _cache._folder().glob(f"{name}-*.exe"):
                exe.unlink()
        _cache.clear_programs()
        before = dict(_cache.stats)
        out = _cache.compiled(_offset_square, (x,), static)(x)
        np.testing.assert_array_equal(np.asarray(out), expected)
        return {k: v - before[k] for k, v in _cache.stats.items()}

    counts = _stats
    first = run()
    assert first["traced"] + first["loaded"] == 1 and first["shipped"] == 0
    shutil.copyfile(_cache._folder() / f"{name}.bin", shipped / f"{name}.bin")
    assert run() == counts(shipped=1)
    assert run(machine_code=True) in (counts(executables=1), counts(shipped=1))
    monkeypatch.setenv("SMOOTHCURVE_NO_SHIPPED", "1")
    assert run() == counts(loaded=1)
    monkeypatch.delenv("SMOOTHCURVE_NO_SHIPPED")
    (shipped / f"{name}.bin").write_bytes(b"not a program")
    assert run() == counts(loaded=1)


def test_shipped_machine_code_runs_only_on_a_cpu_with_every_instruction_set_it_was_built_for(
    tmp_path, monkeypatch
):
    """The package's machine code (``<signature>.exe.xz``) is loaded before any exported
    program, but only where this CPU has every instruction-set flag of the machine that
    compiled it (the manifest's; flags that name no instruction do not count), and never when
    unreadable or turned off; the others are passed over."""
    import lzma

    import jax.numpy as jnp
    import pytest

    from smoothcurve import _cache

    shipped = tmp_path / "shipped"
    shipped.mkdir()
    monkeypatch.setattr(_cache, "SHIPPED", shipped)
    monkeypatch.delenv("SMOOTHCURVE_NO_SHIPPED", raising=False)
    monkeypatch.delenv("SMOOTHCURVE_NO_SHIPPED_CODE", raising=False)
    x, static = jnp.arange(5.0), {"shift": -0.5}
    expected = np.asarray((x - 0.5) ** 2)
    flat, treedef, impls = _cache._flat_inputs((x,))
    name = _cache._signature(_cache._program_key(_offset_square, static, flat, treedef, impls))

    def run(manifest_flags=None, fresh=True):
        """The counts of one build, the cache folder's executables removed first (``fresh``)."""
        for exe in _cache._folder().glob(f"{name}-*.exe") if fresh else ():
            exe.unlink()
        if manifest_flags is not None:
            machine = {**_cache.machine_info(), "cpu_flags": manifest_flags}
            (shipped / "MANIFEST.json").write_text(json.dumps({"machine": machine}))
        _cache._runs_shipped_code.cache_clear()
        _cache.clear_programs()
        before = dict(_cache.stats)
        out = _cache.compiled(_offset_square, (x,), static)(x)
        np.testing.assert_array_equal(np.asarray(out), expected)
        return {k: v - before[k] for k, v in _cache.stats.items()}

    try:
        assert run()["shipped_code"] == 0  # compiles here, and writes this machine's code
        exes = list(_cache._folder().glob(f"{name}-*.exe"))
        if not exes:  # a cache folder kept from an earlier run (SMOOTHCURVE_CACHE_DIR set)
            pytest.skip("XLA's cache supplied the program: no machine code was written")
        (exe,) = exes
        code = exe.read_bytes()
        (shipped / f"{name}.exe.xz").write_bytes(lzma.compress(code))
        here = list(_cache.machine_info()["cpu_flags"])
        if here:  # Linux: a machine with these flags compiled it, one with more may run it
            assert run(manifest_flags=here[1:]) == _stats(shipped_code=1)
            # copied to the cache folder, plain: the next build loads it from there
            assert exe.read_bytes() == code
            assert run(fresh=False) == _stats(executables=1)
            assert run(manifest_flags=[*here, "not-a-cpu-flag"])["shipped_code"] == 0
            # a host that differs only in a flag naming no instruction (the hypervisor's, a
            # timer's, a mitigation's) runs it; a missing instruction set does not
            other = sorted(_cache._NOT_INSTRUCTIONS - set(here))[0]
            assert run(manifest_flags=[*here, other]) == _stats(shipped_code=1)
            # nor one that lacks instructions only an intrinsic or the kernel uses: an AMD
            # Zen 5 host whose Linux hides rdseed, a guest without wbnoinvd
            hidden = sorted({"rdseed", "wbnoinvd"} - set(here))
            if hidden:
                assert run(manifest_flags=[*here, *hidden]) == _stats(shipped_code=1)
            isa = sorted({"avx512f", "avx2", "sse2"} - set(here)) or ["not-a-cpu-flag"]
            assert run(manifest_flags=[*here, isa[0]])["shipped_code"] == 0
        assert run(manifest_flags=[])["shipped_code"] == 0  # flags unknown: never trusted
        if here:
            run(manifest_flags=here)
            monkeypatch.setenv("SMOOTHCURVE_NO_SHIPPED_CODE", "1")
            assert run()["shipped_code"] == 0
            monkeypatch.delenv("SMOOTHCURVE_NO_SHIPPED_CODE")
            assert run() == _stats(shipped_code=1)
            (shipped / f"{name}.exe.xz").write_bytes(lzma.compress(code[:-100]))  # truncated
            assert run()["shipped_code"] == 0
    finally:
        _cache._runs_shipped_code.cache_clear()


def test_prefetched_machine_code_is_loaded_on_threads_of_its_own_not_behind_compiles(
    monkeypatch,
):
    """A prefetched program whose machine code is on disk goes to the loading threads (one of
    which first sets up LAPACK), so it never waits in the queue behind programs that compile;
    those go to the compiling threads."""
    import threading

    import jax
    import jax.numpy as jnp
    import pytest

    from smoothcurve import _cache

    x, static = jnp.arange(6.0), {"shift": 1.5}
    flat, treedef, impls = _cache._flat_inputs((x,))
    key = _cache._program_key(_offset_square, static, flat, treedef, impls)
    _cache.compiled(_offset_square, (x,), static)  # compiled here: its machine code is written
    if _cache._machine_code_of(key) is None:
        pytest.skip("XLA's cache supplied the program: no machine code was written")
    _cache.clear_programs()
    built = []
    build = _cache._build

    def recorded(fn, *args):
        built.append((fn.__name__, threading.current_thread().name))
        return build(fn, *args)

    monkeypatch.setattr(_cache, "_build", recorded)
    for n in (70, 71):  # two programs that compile, asked first
        _cache.prefetch(_slow_to_compile, (jax.ShapeDtypeStruct((n,), jnp.float64),), {})
    _cache.prefetch(_offset_square, (x,), static)
    out = _cache.compiled(_offset_square, (x,), static)(x)
    np.testing.assert_array_equal(np.asarray(out), np.asarray((x + 1.5) ** 2))
    for n in (70, 71):
        _cache.compiled(_slow_to_compile, (jnp.zeros(n),), {})
    assert sorted(built) == [
        ("_offset_square", "smoothcurve-load"),
        ("_slow_to_compile", "smoothcurve-jit"),
        ("_slow_to_compile", "smoothcurve-jit"),
    ]


def _slow_to_compile(x):  # about a second of XLA on 2 cores
    import jax.numpy as jnp

    for i in range(50):
        x = jnp.sin(x * (1.0 + 1e-3 * i)) + jnp.roll(x, 1) * 1e-3
    return x


def test_shipped_programs_are_built_from_this_source():
    """The programs in ``smoothcurve/_programs/`` are named by the package's source hash: after
    an edit none is found, and a first ``plan --example`` traces again. Rebuild them with
    ``python -m smoothcurve._shipped``."""
    import pytest

    from smoothcurve import _cache, _shipped

    info = json.loads((_cache.SHIPPED / "MANIFEST.json").read_text())
    now = _shipped.manifest()
    if (info["jax"], info["jaxlib"]) != (now["jax"], now["jaxlib"]):
        pytest.skip(f"built with jax {info['jax']}, this is {now['jax']}: they are not used")
    assert info["source"] == now["source"], "stale: run python -m smoothcurve._shipped"
    assert sorted(info["examples"]) == sorted(_shipped.EXAMPLES)
    assert sorted(info["machine_code"]) == sorted(_shipped.EXAMPLES)
    assert info["machine"]["architecture"] and info["machine"]["cpu_flags"]
    for name, files in info["examples"].items():
        assert files and all((_cache.SHIPPED / f).is_file() for f in files)
        code = info["machine_code"][name]  # each exported program's code, and nothing else
        assert sorted(f.removesuffix(".exe.xz") for f in code) == [f[:-4] for f in files]
        assert all((_cache.SHIPPED / f).is_file() for f in code)


def test_a_first_plan_of_the_example_with_an_empty_cache_traces_nothing(tmp_path):
    """Issue 15: the default example's programs come with the package, so a first run loads
    every one of them (the CLI says how many it loaded, and from where) and traces none: their
    machine code where this CPU may run it, else their exported programs, which it compiles.
    The shipped machine code plans exactly what this machine's own compile of them plans."""
    from smoothcurve import _cache

    env = dict(os.environ, SMOOTHCURVE_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("SMOOTHCURVE_NO_SHIPPED", None)
    env.pop("SMOOTHCURVE_NO_SHIPPED_CODE", None)
    cmd = [sys.executable, "-m", "smoothcurve.cli", "plan", "--example"]

    def plan(name, **more_env):
        out = subprocess.run(
            [*cmd, "--json", str(tmp_path / name)],
            capture_output=True,
            text=True,
            env={**env, **more_env},
        )
        assert out.returncode == 0, out.stdout + out.stderr
        result = json.loads((tmp_path / name).read_text())
        assert result.pop("timing")
        return out.stderr, result

    n = len(json.loads((_cache.SHIPPED / "MANIFEST.json").read_text())["examples"]["on_the_rod"])
    code = n if _cache._runs_shipped_code() else 0
    log, first = plan("plan.json")
    line = "programs: 0 compiled and 0 exported loaded from the cache, {} compiled and {} exported"
    assert line.format(code, n - code) + " from the package, 0 traced and compiled" in log, log
    assert first["status"] == "solved"
    # a repeat run loads each program's machine code from the cache: the shipped code, copied
    # there plain by the first run, or what the first run compiled here for this CPU; nothing
    # is lowered, and the plan is the same to the bit
    log, repeat = plan("again.json")
    line = f"programs: {n} compiled and 0 exported loaded from the cache, 0 compiled and 0"
    assert line in log, log
    assert repeat == first
    # the shipped exported programs, compiled here (in a cache of their own), plan the same
    log, compiled_here = plan(
        "compiled.json",
        SMOOTHCURVE_NO_SHIPPED_CODE="1",
        SMOOTHCURVE_CACHE_DIR=str(tmp_path / "compiled-here"),
    )
    if code:
        assert f"0 compiled and {n} exported from the package, 0 traced" in log, log
    assert compiled_here == first


EXIT_DURING_PREFETCH = """
import time
import jax, jax.numpy as jnp
from smoothcurve import _cache

def _slow_to_compile(x):  # about a second of XLA on 2 cores
    import jax.numpy as jnp

    for i in range(50):
        x = jnp.sin(x * (1.0 + 1e-3 * i)) + jnp.roll(x, 1) * 1e-3
    return x

_cache.prefetch(_slow_to_compile, (jax.ShapeDtypeStruct((64,), jnp.float64),), {})
_cache.prefetch(_slow_to_compile, (jax.ShapeDtypeStruct((65,), jnp.float64),), {})
time.sleep(0.5)  # its trace is done: the first is in XLA
print("done")
"""


def test_a_process_that_exits_while_a_program_is_prefetched_exits_cleanly():
    """A run that never asks for its prefetched program (a plan whose target is not reached
    skips its verification) exits while the background thread is inside XLA: the exit waits
    for that build and cancels the queued one instead of aborting the process (134)."""
    out = subprocess.run(
        [sys.executable, "-c", EXIT_DURING_PREFETCH], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "done"
    assert "terminate called" not in out.stderr


@contextlib.contextmanager
def _compile_events():
    """The JAX trace, lowering and compile events of the block, as a list it fills."""
    from jax._src import monitoring

    events = []

    def listener(event, duration, **kwargs):
        if event.startswith("/jax/core/compile/"):
            events.append(event)

    monitoring.register_event_duration_secs_listener(listener)
    try:
        yield events
    finally:
        monitoring.unregister_event_duration_listener(listener)


def test_device_array_is_jnp_asarray_without_a_compiled_program():
    """Issue 15: ``jnp.asarray`` of a NumPy array or list compiles (and a repeat run loads) a
    small XLA program per shape; the package's concrete inputs go through ``device_array``,
    which gives the same array (dtype, weak type, values) and neither traces nor compiles."""
    import jax.numpy as jnp

    from smoothcurve._jit import device_array

    cases = [
        (1.5, None),
        (7, None),
        (True, None),
        (np.float64(0.25), None),
        (np.int32(3), None),
        (np.linspace(0.0, 1.0, 13).reshape(13, 1) + 0.5, None),
        (np.arange(11, dtype=np.int32), None),
        ([[1.0, 2.0, 3.0]] * 3, None),
        ([4, 5, 6, 7, 8, 9, 10], None),
        ([1, 2, 3, 4, 5], np.float64),
        (np.ones(17, np.float32), np.float64),
        (np.ones(19, bool), None),
    ]
    with _compile_events() as events:
        for x, dtype in cases:
            got = device_array(x, dtype)
            assert events == [], (x, events)
            want = jnp.asarray(x, dtype=dtype)
            events.clear()
            assert (got.dtype, got.weak_type, got.shape) == (want.dtype, want.weak_type, want.shape)
            np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
        same = jnp.arange(3.0)
        events.clear()
        assert device_array(same) is same and events == []


def _located(x, n):  # a program of its own for test_stored_programs_carry_no_source_locations
    import jax.numpy as jnp

    return jnp.cumsum(jnp.sin(x) * n) + jnp.linalg.solve(jnp.eye(x.size) + jnp.outer(x, x), x)


def test_stored_programs_carry_no_source_locations():
    """The exported programs in the cache folder (and so the HLO inside their machine code)
    keep no source locations: no name stack, no file or line, only ``loc(unknown)``. Their
    results are the plain jit's of the same function, to the bit."""
    import jax
    import jax.numpy as jnp

    from smoothcurve import _cache

    x = jnp.linspace(0.1, 0.9, 7)
    got = _cache.call(_located, x, n=3)
    signature = _cache._signature(
        _cache._program_key(_located, {"n": 3}, *_cache._flat_inputs((x,)))
    )
    stored = _cache._load(_cache._folder() / f"{signature}.bin")
    text = stored.mlir_module()
    assert "stablehlo.sine" in text and "loc(unknown)" in text
    assert 'loc("' not in text and "test_cache.py" not in text and "_located" not in text
    np.testing.assert_array_equal(got, jax.jit(_located, static_argnums=1)(x, 3))


def test_prng_key_is_jax_random_key_without_a_compiled_program():
    """Issue 15: ``jax.random.key(seed)`` compiles two small programs in a fresh process (and
    sets up MLIR for them); the package's keys of integer seeds come from ``prng_key``, which
    gives the same key (impl and data, so the same draws) and neither traces nor compiles."""
    import jax

    from smoothcurve._jit import prng_key

    seeds = [0, 1, 7, 2**31, 2**32 + 3, 2**40 + 12345, 2**63 - 1, -1, -5, -(2**63), np.int64(9)]
    with _compile_events() as events:
        for seed in seeds:
            events.clear()
            got = prng_key(seed)
            assert events == [], (seed, events)
            want = jax.random.key(seed)
            assert jax.random.key_impl(got) == jax.random.key_impl(want)
            assert got.shape == want.shape == ()
            np.testing.assert_array_equal(jax.random.key_data(got), jax.random.key_data(want))
    np.testing.assert_array_equal(
        jax.random.uniform(prng_key(3), (4,)), jax.random.uniform(jax.random.key(3), (4,))
    )
    # anything but an int64-range integer seed is jax.random.key's
    np.testing.assert_array_equal(
        jax.random.key_data(prng_key(np.uint64(2**64 - 1))),
        jax.random.key_data(jax.random.key(np.uint64(2**64 - 1))),
    )
    with pytest.raises(TypeError):
        prng_key(jax.random.key(5))


def test_the_prefetched_planner_is_the_program_the_plan_runs(monkeypatch):
    """``plan`` asks the background for its planner before the starts exist
    (``_prefetch_planner``, from the problem's shape alone); that must be the very program
    ``_run`` then asks for, so the planner is built once per shape, not once more beside it.
    So must the refinement's kernels, which the background builds for the contacts' number
    alone (``_adapted.prefetch``), an arm's too: the arm's contact lies beyond its first module,
    not where the prefetched layout puts it."""
    import threading

    import jax

    import smoothcurve as sc
    from smoothcurve import _cache, _planning
    from smoothcurve._config import example_path

    built = []
    build = _cache._build

    def counting(fn, *args):
        built.append((fn.__name__, threading.current_thread() is threading.main_thread()))
        return build(fn, *args)

    monkeypatch.setattr(_cache, "_build", counting)
    for name in ("on_the_rod", "three_modules"):
        problem, _ = sc.load_problem(example_path(name))
        _cache.clear_programs()
        built.clear()
        result = _planning.plan(problem, jax.random.key(0), 16, verify=False)
        names = [fn for fn, _ in built]
        assert names.count("_plan_batch") == 1, (name, built)
        kernels = [main for fn, main in built if fn in ("_solve_kernel", "_evaluate")]
        assert names.count("_solve_kernel") == names.count("_evaluate") == 1, (name, built)
        assert kernels == [False, False], (name, built)  # each built once, in the background
        assert result.n_starts == 16 and result.model == "contact-adapted"
        modules = [k.module for k in result.contacts]  # the arm's away from its first module
        assert len(modules) == 1 and (modules[0] == 0) == (name == "on_the_rod"), (name, modules)


def test_the_least_recently_used_executables_are_evicted_beyond_the_cap(tmp_path):
    """programs/ keeps at most PROGRAMS_MAX_BYTES of machine code: the oldest go first, a load
    renews one, and the exported programs (.bin) are not touched."""
    from smoothcurve import _cache

    for i, name in enumerate(["a", "b", "c", "d"]):
        exe = tmp_path / f"{name}-cpu.exe"
        exe.write_bytes(b"x" * 100)
        os.utime(exe, ns=(10**18 + i * 10**9, 10**18 + i * 10**9))  # a oldest, d newest
    (tmp_path / "a.bin").write_bytes(b"y" * 1000)
    _cache._touch(tmp_path / "a-cpu.exe")  # used just now
    _cache._evict(tmp_path, 250)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-cpu.exe", "a.bin", "d-cpu.exe"]
    _cache._evict(tmp_path, 1000)  # under the cap: nothing goes
    assert len(list(tmp_path.glob("*.exe"))) == 2


def test_a_program_is_named_by_the_xla_flags_too(monkeypatch):
    """Flags that change XLA's code (``XLA_FLAGS``) change a program's name, so a program
    compiled (or shipped) under other flags is never loaded in their place."""
    from smoothcurve import _cache

    key = ("_offset_square", "[('shift', 0.25)]", "PyTreeDef((*,))", (((4,), "float64"),))
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    plain = _cache._signature(key)
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=true")
    assert _cache._signature(key) != plain
    monkeypatch.delenv("XLA_FLAGS")
    assert _cache._signature(key) == plain
