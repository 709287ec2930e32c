"""The cache of compiled programs (issue 15): a repeat process loads instead of tracing, a corrupt
file is rebuilt, and the loaded program gives the traced program's results bit for bit."""

import contextlib
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from helpers import mappings, user_env

SCRIPT = """
import json, sys
import jax, numpy as np
import smoothcurve as sc
from smoothcurve._compile import cache as _cache
from smoothcurve.io.config import example_path
from smoothcurve.planning.solve import _timed_starts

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
    return {**dict.fromkeys(("traced", "loaded", "rebuilt"), 0), **counts}


def test_repeat_process_loads_and_a_corrupt_file_is_rebuilt(tmp_path):
    plain, z_plain = _run("none")
    assert plain == _stats(traced=1)
    first, z_traced = _run(tmp_path)
    np.testing.assert_array_equal(z_traced, z_plain)  # the exported program = the traced one
    assert first == _stats(traced=1)
    files = list((tmp_path / "programs").glob("*.bin"))
    assert len(files) == 2  # the starts, and the problem's check of its target (a gap)
    # JAX's entries were read and written under its file lock, so processes sharing the folder
    # never read one half-written (an abort inside XLA, seen with pytest's workers)
    assert (tmp_path / ".lockfile").exists()
    assert list(tmp_path.glob("*-atime"))

    second, z_loaded = _run(tmp_path)
    assert second == _stats(loaded=1)  # no tracing in a fresh process
    np.testing.assert_array_equal(z_loaded, z_traced)

    for file in files:
        blob = bytearray(file.read_bytes())
        blob[len(blob) // 2] ^= 0xFF  # one flipped byte: the checksum no longer matches
        file.write_bytes(bytes(blob))
    third, z_rebuilt = _run(tmp_path)
    assert third == _stats(traced=1, rebuilt=1)
    np.testing.assert_array_equal(z_rebuilt, z_traced)

    for file in files:
        file.write_bytes(b"not a program")  # truncated or foreign: rebuilt as well
    fourth, _ = _run(tmp_path)
    assert fourth == _stats(traced=1, rebuilt=1)
    fifth, z_again = _run(tmp_path)  # and the rebuilt file is good again
    assert fifth == _stats(loaded=1)
    np.testing.assert_array_equal(z_again, z_traced)


@pytest.mark.slow
def test_warmup_stores_the_programs_a_first_plan_then_loads(tmp_path):
    """``smoothcurve warmup`` plans the example once into the cache; a later first ``plan`` of
    it, in a fresh process, traces no program and plans the same, to the bit."""
    # the options users get, not the suite's quick ones (conftest.py)
    env = user_env(SMOOTHCURVE_CACHE_DIR=str(tmp_path / "cache"))
    cli = [sys.executable, "-m", "smoothcurve.cli"]
    args = ["--example", "behind_obstacle", "--starts", "4"]
    warm = subprocess.run([*cli, "warmup", *args], capture_output=True, text=True, env=env)
    assert warm.returncode == 0, warm.stderr
    assert "_plan_batch: traced and compiled" in warm.stderr, warm.stderr
    stored = list((tmp_path / "cache" / "programs").glob("*.bin"))
    assert stored

    def plan(name, env=env):
        out = subprocess.run(
            [*cli, "plan", *args, "--model", "global", "--json", str(tmp_path / name)],
            capture_output=True,
            text=True,
            env=env,
        )
        assert out.returncode in (0, 1), out.stderr
        result = json.loads((tmp_path / name).read_text())
        result.pop("timing")
        return out.stderr, result

    log, first = plan("first.json")
    assert f"programs: {len(stored)} loaded from the cache, 0 traced" in log, log
    _, again = plan("again.json")
    assert again == first
    # the suite's quick compile plans the same, up to rounding
    _, quick = plan("quick.json", dict(env, XLA_FLAGS=os.environ["XLA_FLAGS"]))
    assert quick["status"] == first["status"]
    np.testing.assert_allclose(quick["tip_pose"], first["tip_pose"], rtol=0, atol=1e-9)
    np.testing.assert_allclose(quick["modules"][0]["q"], first["modules"][0]["q"], atol=1e-8)


def test_warmup_refuses_bad_input_before_it_compiles(tmp_path, capsys):
    from smoothcurve.cli import main

    assert main(["warmup", "--example", "nope"]) == 2
    assert "unknown example 'nope'" in capsys.readouterr().err
    assert main(["warmup", str(tmp_path / "missing.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["warmup", "--starts", "0"]) == 2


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
    from smoothcurve._compile import cache as _cache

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

    from smoothcurve._compile import cache as _cache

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
    from smoothcurve._compile import cache as _cache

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

    from smoothcurve._core.jit import COMPILER_OPTIONS, jit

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

    from smoothcurve._core import jit as _jit
    from smoothcurve._core.jit import jit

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


@pytest.mark.slow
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
    assert names.count("jit_statics_kernel") == 1
    J = jax.jacfwd(tip)(p)
    assert names.count("jit_statics_kernel") == 1, names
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

    from smoothcurve._compile import cache as _cache
    from smoothcurve._core import jit as _jit
    from smoothcurve._core.jit import COMPILER_OPTIONS, QUICK_OPTIONS, compiler_options, jit, quick
    from smoothcurve.contact import adapted as _adapted
    from smoothcurve.planning import sensitivity as _sensitivity
    from smoothcurve.planning import solve as _solve
    from smoothcurve.planning import starts as _starts
    from smoothcurve.planning import verify as _verify
    from smoothcurve.statics import compliance as _compliance
    from smoothcurve.statics import derivatives as _derivatives
    from smoothcurve.statics import kernel as _kernel
    from smoothcurve.trajectory import executability as _executability

    # the options as users get them (the suite itself compiles everything quick: conftest.py)
    monkeypatch.setattr(_jit, "QUICK_EVERYWHERE", False)

    def declared(fn):
        return compiler_options(getattr(fn, "__wrapped__", fn))

    assert QUICK_OPTIONS["xla_backend_optimization_level"] == 0
    assert "xla_backend_optimization_level" not in COMPILER_OPTIONS
    for fn in (
        _starts._random_starts,
        _adapted.solve_kernel,
        _adapted.evaluate,
        _executability._follow_map,
    ):
        assert compiler_options(fn) == QUICK_OPTIONS, fn.__name__
    assert declared(_verify._statics_many_jit) == QUICK_OPTIONS
    # straight-line derivatives and checks run once per call: plan_jacobian, the statics'
    # implicit tangents and compliance, a trajectory's forward statics along its steps
    for once in (
        _sensitivity._jacobian_jit,
        _derivatives._implicit_tangents_jit,
        _compliance._compliance_jit,
    ):
        assert declared(once) == QUICK_OPTIONS, once.__name__
    # a forward statics solve keeps the full optimisation: in contact a solve runs about three
    # times as long without it (benchmarks/statics_compile.py), and users call it in loops
    for fn in (_kernel._statics_jit, _kernel._statics_batch_jit, _kernel._statics_map_jit):
        assert declared(fn) == COMPILER_OPTIONS, fn.__name__
    assert declared(_solve._plan_batch) == COMPILER_OPTIONS
    assert declared(_solve._plan_batch_jit) == COMPILER_OPTIONS
    # SMOOTHCURVE_QUICK_COMPILE=1: every program quick
    monkeypatch.setattr(_jit, "QUICK_EVERYWHERE", True)
    assert compiler_options(_solve._plan_batch) == QUICK_OPTIONS
    monkeypatch.setattr(_jit, "QUICK_EVERYWHERE", False)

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


EXIT_DURING_PREFETCH = """
import time
import jax, jax.numpy as jnp
from smoothcurve._compile import cache as _cache

def _slow_to_compile(x):  # about a second of XLA on 2 cores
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
    from jax import monitoring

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

    from smoothcurve._core.jit import device_array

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


def test_prng_key_is_jax_random_key_without_a_compiled_program():
    """Issue 15: ``jax.random.key(seed)`` compiles two small programs in a fresh process (and
    sets up MLIR for them); the package's keys of integer seeds come from ``prng_key``, which
    gives the same key (impl and data, so the same draws) and neither traces nor compiles."""
    import jax

    from smoothcurve._core.jit import prng_key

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


@pytest.mark.slow
def test_the_prefetched_planner_is_the_program_the_plan_runs(monkeypatch):
    """``plan`` asks the background for its planner before the starts exist
    (``_prefetch_planner``, from the problem's shape alone); that must be the very program
    ``_run`` then asks for, so the planner is built once per shape, not once more beside it.
    So must the refinement of every start in the adapted model, which the background builds for
    the starts' and the contacts' number alone (``_adapted.prefetch_starts``), an arm's too: the
    arm's contact lies beyond its first module, not where a fixed layout would put it."""
    import threading

    import jax

    import smoothcurve as sc
    from smoothcurve._compile import cache as _cache
    from smoothcurve.io.config import example_path
    from smoothcurve.planning import plan as _planning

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
        refine = [main for fn, main in built if fn == "_refine_many"]
        assert refine == [False], (name, built)  # built once, in the background
        assert "_solve_kernel" not in names, (name, built)  # no start is refined one by one
        assert result.n_starts == 16 and result.model == "contact-adapted"
        modules = [k.module for k in result.contacts]  # the arm's away from its first module
        assert len(modules) == 1 and (modules[0] == 0) == (name == "on_the_rod"), (name, modules)


def test_a_program_is_named_by_the_xla_flags_too(monkeypatch):
    """Flags that change XLA's code (``XLA_FLAGS``) change a program's name, so a program
    compiled (or shipped) under other flags is never loaded in their place."""
    from smoothcurve._compile import cache as _cache

    key = ("_offset_square", "[('shift', 0.25)]", "PyTreeDef((*,))", (((4,), "float64"),))
    monkeypatch.delenv("XLA_FLAGS", raising=False)
    plain = _cache._signature(key)
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_enable_fast_math=true")
    assert _cache._signature(key) != plain
    monkeypatch.delenv("XLA_FLAGS")
    assert _cache._signature(key) == plain
