"""Issue 18: every bad input refused up front, atomic output, interrupts, bounded memory."""

import os
import signal
import subprocess
import sys
import time

import jax
import numpy as np
import pytest
from helpers import programs_built

import smoothcurve as sc
from smoothcurve.cli import main
from smoothcurve.io.config import example_path, load_problem
from smoothcurve.io.files import atomic_path, check_writable, write_text
from smoothcurve.planning.solve import chunked_vmap

N_STARTS = 16  # the example's compile is shared with tests/test_planning.py


def _refused_before_any_compile(built):
    """Nothing was compiled but the input checks of the problem file (the obstacles' gap at
    the base and at the target: ``gaps``, built by smoothcurve._compile.cache): no planner, no
    statics.
    (A behavioural check; how fast a refusal is belongs in the benchmarks.)"""
    assert set(built["package"]) <= {"gaps"}, built
    assert len(built["xla"]) <= len(built["package"]), built


def _one_line_error(capsys, *needles):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("error: ") and "Traceback" not in err[0]
    for needle in needles:
        assert needle in err[0], (needle, err[0])


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["plan", "--example", "--json", "/nonexistent/x.json"], "/nonexistent"),
        (["plan", "--example", "--plot", "/nonexistent/sub/p.png"], "--plot"),
        (["plan", "--example", "--json", "."], "is a folder"),
        (
            [
                "statics",
                str(example_path("behind_obstacle")),
                "--forces",
                "1",
                "2",
                "--json",
                "/no/x.json",
            ],
            "/no",
        ),
        (["calibrate", "smoothcurve/examples/calibration", "--plot", "/no/x.png"], "/no"),
        (["plan", "--example", "--calibration", "/nonexistent.json"], "/nonexistent.json"),
        (["plan", "--example", "--starts", "0"], "--starts"),
        (["plan"], "--example"),
        (["plan", "--example", "--starts", "many"], "--starts"),
        (["statics", str(example_path("behind_obstacle")), "--forces", "-1", "2"], ">= 0"),
    ],
)
def test_bad_arguments_exit_2_at_once_with_one_line(argv, needle, capsys):
    with programs_built() as built:
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse's own errors exit directly
            code = exc.code
    assert code == 2
    _refused_before_any_compile(built)
    _one_line_error(capsys, needle)


def test_unreadable_problem_file_is_named(tmp_path, capsys):
    bad = tmp_path / "latin1.toml"
    bad.write_bytes(b"\xff\xfe[segment]\nEI = 1.0\n")
    with programs_built() as built:
        assert main(["plan", str(bad), "--json", str(tmp_path / "out.json")]) == 2
    _refused_before_any_compile(built)
    _one_line_error(capsys, str(bad))
    assert not (tmp_path / "out.json").exists()
    folder = tmp_path / "adir.toml"
    folder.mkdir()
    assert main(["plan", str(folder)]) == 2
    _one_line_error(capsys, str(folder))


def test_target_inside_an_obstacle_is_refused_up_front(tmp_path, capsys):
    text = (
        example_path("behind_obstacle")
        .read_text()
        .replace("pose = [0.309408, 0.748798, 2.672624]", "pose = [0.22, 0.22, 0.0]")
    )
    path = tmp_path / "inside.toml"
    path.write_text(text)
    with programs_built() as built:
        assert main(["plan", str(path)]) == 2
    _refused_before_any_compile(built)
    _one_line_error(capsys, "inside obstacle 0")


def test_outputs_are_atomic(tmp_path):
    target = tmp_path / "r.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half of a new fi")
        raise RuntimeError("interrupted while writing")
    assert target.read_text() == "old"  # untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]  # no temporary left
    write_text(target, "new")
    assert target.read_text() == "new" and sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    check_writable(tmp_path / "fresh.json", "--json")  # a new file in an existing folder is fine


def _umask():
    mask = os.umask(0)
    os.umask(mask)
    return mask


@pytest.mark.parametrize("sig, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_interrupted_solve_exits_cleanly_and_writes_nothing(tmp_path, sig, code):
    out = tmp_path / "plan.json"
    # a cold cache and no shipped programs, so the signal lands in the trace and compile (with
    # the shipped machine code a run may be past its compile within the second it waits)
    env = dict(
        os.environ, SMOOTHCURVE_CACHE_DIR=str(tmp_path / "cache"), SMOOTHCURVE_NO_SHIPPED="1"
    )
    proc = subprocess.Popen(
        [sys.executable, "-m", "smoothcurve.cli", "plan", "--example", "--starts", "8"]
        + ["--json", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
        cwd=tmp_path,
        text=True,
    )
    line = proc.stderr.readline()  # "planning ...": parsing done, the compile begins
    assert line.startswith("planning"), line
    time.sleep(1.0)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == code, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name != "cache"] == []


def test_chunked_vmap_matches_vmap():
    xs = (np.arange(23.0), np.arange(46.0).reshape(23, 2))

    def fn(pair):
        a, b = pair
        return {"s": a * b.sum(), "v": b * a}

    full = jax.vmap(fn)(xs)
    for chunk in (1, 5, 23, 64):
        part = jax.jit(lambda x, c=chunk: chunked_vmap(fn, x, c))(xs)
        for k in full:
            np.testing.assert_array_equal(np.asarray(part[k]), np.asarray(full[k]))


@pytest.mark.slow
def test_chunked_plan_matches_unchunked():
    problem, _ = load_problem(example_path("behind_obstacle"))
    key = jax.random.key(0)
    whole = sc.plan(problem, key, N_STARTS, verify=False, model="global")
    parts = sc.plan(
        problem, key, N_STARTS, verify=False, chunk=6, model="global"
    )  # 3 chunks, 2 padded
    np.testing.assert_array_equal(parts.starts["status"], whole.starts["status"])
    np.testing.assert_allclose(parts.starts["q"], whole.starts["q"], atol=1e-9)
    np.testing.assert_allclose(parts.starts["forces"], whole.starts["forces"], atol=1e-9)
    with pytest.raises(ValueError, match="chunk"):
        sc.plan(problem, key, N_STARTS, chunk=0, model="global")


def test_public_namespace_holds_only_the_packages_names():
    assert not hasattr(sc, "jax")
    for name in sc.__all__:
        obj = getattr(sc, name)
        module = getattr(obj, "__module__", None) or getattr(obj, "__name__", "")
        assert module.startswith("smoothcurve"), (name, module)
    assert {"plan", "solve_statics", "Segment", "Tolerances"} <= set(sc.__all__)


def test_help_answers(capsys):
    with pytest.raises(SystemExit) as caught:
        main(["plan", "--help"])
    assert caught.value.code == 0
    assert "exit codes" in capsys.readouterr().out


def test_an_interrupt_swallowed_on_the_way_still_stops_the_run(monkeypatch, tmp_path):
    """JAX's tracing has bare ``except:`` clauses; a Ctrl-C that lands in one must still stop the
    run before it writes anything (the CLI keeps the signal and raises it again)."""
    from smoothcurve import cli

    def swallowing(args):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(1.0)
        except BaseException:  # what a bare except: does
            pass
        cli._write_json(args.json, {"q": [0.0]})
        return 0

    monkeypatch.setattr(cli, "_cmd_plan", swallowing)
    out = tmp_path / "plan.json"
    assert cli.main(["plan", "--example", "--json", str(out)]) == cli.EXIT_INTERRUPTED
    assert not out.exists()


def test_an_interrupt_inside_a_gc_callback_stops_the_run_without_a_traceback(
    monkeypatch, tmp_path, capsys
):
    """A signal that lands in a garbage-collection callback (JAX registers one) or a finalizer
    cannot propagate: Python would print "Exception ignored ... Traceback". The CLI keeps the
    interrupt, prints nothing of the kind, and stops before writing anything."""
    import gc

    from smoothcurve import cli

    class Finalized:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)  # the handler raises inside __del__
            time.sleep(0.5)

    def interrupted_in_a_finalizer(args):
        Finalized()
        gc.collect()
        cli._write_json(args.json, {"q": [0.0]})
        return 0

    monkeypatch.setattr(cli, "_cmd_plan", interrupted_in_a_finalizer)
    out = tmp_path / "plan.json"
    assert cli.main(["plan", "--example", "--json", str(out)]) == cli.EXIT_TERMINATED
    assert not out.exists()
    err = capsys.readouterr().err
    assert "Traceback" not in err and "Exception ignored" not in err
    assert err.strip().splitlines() == ["terminated (SIGTERM): stopped, no partial output left"]
