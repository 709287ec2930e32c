"""Planning at scale (issue 16): sharding over devices, the resumable batch job, bad lines, and
the split and merge of a batch over hosts.

The problems are small (two modes, no obstacles, three starts) so that each program compiles
in seconds; what is tested is the batching, not the planner.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap
import time

import jax
import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve._compile.sharding import pad_rows, resolve_devices
from smoothcurve.jobs import batch as _batch
from smoothcurve.jobs.distributed import merge, part_path

SEGMENT = {"EI": 1.0, "k_axial": 300.0, "L0": 1.0, "d": 0.05, "n_modes": 2}
STARTS, CHUNK = 3, 2


def _arc_target(force: float) -> list:
    """The exact tip pose of the free module with N_a2 = force [N], N_a1 = 0 (model.md §7)."""
    L = 1.0 + force / 300.0
    t = 0.05 * force * L / 1.0
    return [L * np.sin(t) / t, L * (1.0 - np.cos(t)) / t, t]


def _problem_line(pid, force) -> dict:
    return {"id": pid, "segment": dict(SEGMENT), "target": {"pose": _arc_target(force)}}


def _write_lines(path, records) -> None:
    path.write_text("".join(r if isinstance(r, str) else json.dumps(r) + "\n" for r in records))


def _records(path) -> list:
    return [json.loads(line) for line in path.read_text().splitlines()]


def _by_id(records) -> dict:
    return {r["id"]: r for r in records if "id" in r}


FORCES = np.linspace(8.0, 40.0, 9)


@pytest.fixture(scope="module")
def problems_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("batch") / "problems.jsonl"
    _write_lines(path, [_problem_line(f"arc{i}", f) for i, f in enumerate(FORCES)])
    return path


@pytest.fixture(scope="module")
def reference(problems_file):
    """The uninterrupted run of the whole file."""
    out = problems_file.with_name("reference.jsonl")
    summary = _batch.run_batch(problems_file, out, n_starts=STARTS, chunk=CHUNK, progress=False)
    return summary, _records(out)


def _same_plans(a: dict, b: dict) -> None:
    assert a["status"] == b["status"]
    assert a["starts"]["status"] == b["starts"]["status"]
    for ma, mb in zip(a["modules"], b["modules"], strict=True):
        np.testing.assert_allclose(ma["q"], mb["q"], rtol=0, atol=1e-9)


def test_batch_plans_every_line_once_and_solves_reachable_arcs(reference):
    summary, records = reference
    assert summary.planned == len(FORCES) and summary.invalid == 0 and summary.skipped == 0
    assert summary.calls == -(-len(FORCES) // CHUNK)  # one program, the last call padded
    assert sorted(r["id"] for r in records) == sorted(f"arc{i}" for i in range(len(FORCES)))
    for r in records:
        assert r["status"] == "solved", r["message"]
        i = int(r["id"][3:])
        # measured 1.2e-7 to 5.4e-7 (growing with the force), seeds 0-3 alike
        np.testing.assert_allclose(r["tip_pose"], _arc_target(FORCES[i]), rtol=0, atol=1e-5)
        assert r["line"] == i + 1


def test_a_stopped_batch_resumes_to_the_uninterrupted_result(problems_file, reference, monkeypatch):
    out = problems_file.with_name("stopped.jsonl")
    real = _batch._plan_call
    calls = []

    def stop_on_the_third_call(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(_batch, "_plan_call", stop_on_the_third_call)
    with pytest.raises(KeyboardInterrupt):
        _batch.run_batch(problems_file, out, n_starts=STARTS, chunk=CHUNK, progress=False)
    assert len(_records(out)) == 2 * CHUNK  # the two finished calls; the one in flight is lost
    with open(out, "ab") as f:
        f.write(b'{"id": "arc7", "line": 8, "status": "sol')  # a torn line of a killed process
    monkeypatch.setattr(_batch, "_plan_call", real)
    summary = _batch.run_batch(problems_file, out, n_starts=STARTS, chunk=CHUNK, progress=False)
    assert summary.skipped == 2 * CHUNK and summary.planned == len(FORCES) - 2 * CHUNK
    records = _records(out)  # every line parses: the torn one was cut off
    ids = [r["id"] for r in records]
    assert sorted(ids) == sorted(set(ids)) and len(ids) == len(FORCES)
    expected = _by_id(reference[1])
    for pid, record in _by_id(records).items():
        _same_plans(record, expected[pid])


def test_a_killed_batch_process_resumes(problems_file, reference, tmp_path):
    out = tmp_path / "killed.jsonl"
    command = [sys.executable, "-m", "smoothcurve.cli", "batch", str(problems_file)]
    command += ["--out", str(out), "--starts", str(STARTS), "--chunk", "1"]
    proc = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 300
    killed = False
    while proc.poll() is None and time.monotonic() < deadline:
        if out.exists() and out.read_bytes().count(b"\n") >= 1:
            proc.send_signal(signal.SIGKILL)
            killed = True
            break
        time.sleep(0.005)
    proc.wait()
    # the kill landed: the process died of it, mid-batch (after its first line it takes about
    # 70 ms a line, so the 5 ms poll stops it with most of the file to do)
    assert killed, "the batch ended (or timed out) before its first line was seen"
    assert proc.returncode == -signal.SIGKILL
    whole = out.read_bytes().count(b"\n")
    assert 1 <= whole < len(FORCES)  # its output is incomplete before the resume
    done = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    skipped = int(done.stdout.split(" already done and skipped")[0].split()[-1])
    assert skipped == whole  # the killed run's whole lines were kept, a torn one cut off
    records = _records(out)
    assert sorted(r["id"] for r in records) == sorted(f"arc{i}" for i in range(len(FORCES)))
    expected = _by_id(reference[1])
    for pid, record in _by_id(records).items():
        _same_plans(record, expected[pid])


def test_bad_lines_are_reported_and_the_batch_goes_on(tmp_path):
    problems = tmp_path / "problems.jsonl"
    bad_segment = {**_problem_line("negative", 20.0), "segment": {**SEGMENT, "EI": -1.0}}
    _write_lines(
        problems,
        [
            _problem_line("good", 20.0),
            '{"id": "torn", "segment": {"EI": 1.0,\n',  # not JSON, an id to read
            "[1, 2, 3]\n",  # JSON, not an object
            "\n",  # blank lines are skipped
            bad_segment,
            {"segment": SEGMENT},  # no id
            _problem_line("good", 30.0),  # a duplicate id
            {**_problem_line("per-line-starts", 20.0), "solver": {"starts": 5}},
            '{"segment": \n',  # not JSON, no id
        ],
    )
    out = tmp_path / "results.jsonl"
    summary = _batch.run_batch(problems, out, n_starts=STARTS, chunk=CHUNK, progress=False)
    assert summary.planned == 1 and summary.invalid == 7
    records = _records(out)
    invalid = {r["line"]: r for r in records if r["status"] == "invalid"}
    assert set(invalid) == {2, 3, 5, 6, 7, 8, 9}
    assert invalid[2]["id"] == "torn" and "not valid JSON" in invalid[2]["message"]
    assert "id" not in invalid[3] and "JSON object" in invalid[3]["message"]
    assert invalid[5]["id"] == "negative" and "segment.EI" in invalid[5]["message"]
    assert "id" not in invalid[6] and "missing 'id'" in invalid[6]["message"]
    assert "id" not in invalid[7] and "duplicate id 'good'" in invalid[7]["message"]
    assert "--starts" in invalid[8]["message"]
    assert "id" not in invalid[9]
    (good,) = [r for r in records if r["status"] != "invalid"]
    assert good["id"] == "good" and good["line"] == 1 and good["status"] == "solved"
    # a rerun finds every line done, the id-less bad ones by their line numbers
    again = _batch.run_batch(problems, out, n_starts=STARTS, chunk=CHUNK, progress=False)
    assert (again.planned, again.invalid, again.skipped) == (0, 0, 8)
    assert len(_records(out)) == len(records)


def test_shares_split_the_file_and_merge_to_the_whole(problems_file, reference, tmp_path):
    out = tmp_path / "results.jsonl"
    parts = [part_path(out, i, 2) for i in range(2)]
    assert [p.name for p in parts] == ["results.host0of2.jsonl", "results.host1of2.jsonl"]
    assert part_path(out, 0, 1) == out
    for i, part in enumerate(parts):
        s = _batch.run_batch(
            problems_file, part, n_starts=STARTS, chunk=CHUNK, share=(i, 2), progress=False
        )
        assert s.planned == len(range(i, len(FORCES), 2))
        assert {r["line"] % 2 for r in _records(part)} == {(i + 1) % 2}
    with open(parts[1], "ab") as f:
        f.write(b'{"id": "arc')  # a torn last line is ignored by the merge
    assert merge(parts + parts[:1], out) == len(FORCES)  # a part given twice counts once
    records = _records(out)
    assert [r["line"] for r in records] == list(range(1, len(FORCES) + 1))
    expected = _by_id(reference[1])
    for pid, record in _by_id(records).items():
        _same_plans(record, expected[pid])


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_joined_by_jax_distributed_plan_their_shares(problems_file, reference):
    out = problems_file.with_name("distributed.jsonl")
    env = {**os.environ, "SMOOTHCURVE_COORDINATOR": f"localhost:{_free_port()}"}
    env["SMOOTHCURVE_NUM_PROCESSES"] = "2"
    command = [sys.executable, "-m", "smoothcurve.cli", "batch", str(problems_file)]
    command += ["--out", str(out), "--starts", str(STARTS), "--chunk", str(CHUNK)]
    procs = [
        subprocess.Popen(
            [*command, "--distributed"],
            env={**env, "SMOOTHCURVE_PROCESS_ID": str(i)},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(2)
    ]
    outputs = [p.communicate(timeout=600) for p in procs]
    for p, (_, stderr) in zip(procs, outputs, strict=True):
        assert p.returncode == 0, stderr
    assert "share 1 of 2" in outputs[1][1]
    parts = [part_path(out, i, 2) for i in range(2)]
    done = subprocess.run(
        [sys.executable, "-m", "smoothcurve.cli", "merge", *map(str, parts), "--out", str(out)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    expected = _by_id(reference[1])
    records = _by_id(_records(out))
    assert sorted(records) == sorted(expected)
    for pid, record in records.items():
        _same_plans(record, expected[pid])


SHARDED = textwrap.dedent(
    """
    import json, os, sys
    os.environ["XLA_FLAGS"] = "--xla_force_host_platform_device_count=4"
    import jax, numpy as np
    import smoothcurve as sc
    from smoothcurve.io.config import example_path
    assert len(jax.local_devices()) == 4
    # the cache on, as in the CLI: its compiled starts come back committed to one device, which
    # the sharded planner once refused ("incompatible devices")
    sc.enable_compilation_cache(sys.argv[1])
    example, _ = sc.load_problem(example_path("on_the_rod"))
    seg = sc.Segment(EI=1.0, k_axial=300.0, L0=1.0, d=0.05, n_modes=2)
    none = sc.Obstacles.from_list([])
    def arc(f):  # the free module's exact tip pose with N_a2 = f [N]
        L = 1.0 + f / 300.0
        t = 0.05 * f * L
        return [L * np.sin(t) / t, L * (1 - np.cos(t)) / t, t]
    targets = [arc(15.0), arc(35.0), [1.1, 0.0, 1.0]]  # the last: no arc reaches it
    problems = [sc.PlanningProblem(segment=seg, target=t, obstacles=none) for t in targets]
    def rows(results):
        return [dict(status=[int(s) for s in r.starts["status"]], q=r.starts["q"].tolist(),
                     best=r.status.name, verified=r.verification is not None) for r in results]
    key = jax.random.key(3)
    out = {}
    for devices in (1, 4):  # 3 problems x 3 starts = 9 rows, padded to 12 on 4 devices
        glob = dict(devices=devices, model="global")
        out[f"batch{devices}"] = rows(sc.plan_batch(problems, key, 3, **glob))
        out[f"plan{devices}"] = rows([sc.plan(problems[1], key, 5, **glob)])
        out[f"example{devices}"] = rows([sc.plan(example, key, 4, verify=False, **glob)])
    print(json.dumps(out))
    """
)


@pytest.mark.slow
def test_sharded_plans_equal_the_one_device_plans(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    done = subprocess.run(
        [sys.executable, "-c", SHARDED, str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    for name in ("batch", "plan", "example"):
        one, four = out[f"{name}1"], out[f"{name}4"]
        assert len(one) == len(four)
        for a, b in zip(one, four, strict=True):
            assert a["status"] == b["status"] and a["best"] == b["best"]
            assert a["verified"] == b["verified"]
            np.testing.assert_allclose(a["q"], b["q"], rtol=0, atol=1e-9)
    assert [r["best"] for r in out["batch1"]] == ["SOLVED", "SOLVED", "NOT_REACHED"]


def test_device_selection_is_checked():
    local = jax.local_devices()
    assert resolve_devices(None) == local
    assert resolve_devices(1) == local[:1]
    for bad in (0, len(local) + 1, [], [local[0], local[0]], ["cpu"]):
        with pytest.raises(ValueError):
            resolve_devices(bad)
    with pytest.raises(ValueError, match="one per problem"):
        sc.plan_batch([_free_problem()] * 2, [0], 1, verify=False, model="global")


def _free_problem():
    seg = sc.Segment(**SEGMENT)
    return sc.PlanningProblem(
        segment=seg, target=_arc_target(20.0), obstacles=sc.Obstacles.from_list([])
    )


def test_padding_repeats_the_first_row():
    tree = {"a": np.arange(6.0).reshape(3, 2), "b": np.arange(3)}
    padded, n = pad_rows(tree, 4)
    assert n == 3 and padded["a"].shape == (4, 2) and padded["b"].tolist() == [0, 1, 2, 0]
    same, n = pad_rows(tree, 3)
    assert n == 3 and same["b"].shape == (3,)


def test_batch_cli_refuses_bad_arguments(tmp_path, capsys):
    from smoothcurve.cli import main

    problems = tmp_path / "p.jsonl"
    problems.write_text("")
    assert main(["batch", str(tmp_path / "missing.jsonl"), "--out", "r.jsonl"]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["batch", str(problems), "--out", str(tmp_path / "r.jsonl"), "--starts", "0"]) == 2
    assert "--starts" in capsys.readouterr().err
    argv = ["batch", str(problems), "--out", str(tmp_path / "r.jsonl"), "--hosts", "2"]
    assert main(argv) == 2
    assert "--hosts N and --host I" in capsys.readouterr().err
    assert main([*argv, "--host", "2"]) == 2
    assert "--host must be in 0 .. 1" in capsys.readouterr().err
    assert main(["batch", str(problems), "--out", str(tmp_path / "no" / "r.jsonl")]) == 2


def test_blocks_of_starts_run_on_several_threads_and_keep_their_order(monkeypatch):
    """The CPU planner's blocks of starts run on as many threads as there are cores
    (``_solve._each_block``); each answer stays in its block's place, and a plan of many
    blocks is the same to the bit as one made block after block."""
    import threading

    from smoothcurve.planning import solve as _solve

    monkeypatch.setattr(_solve, "_cores", lambda: 3)
    seen = []

    def run(block):
        seen.append(threading.current_thread().name)
        time.sleep(0.01 * (7 - block))  # overlapping, the later ones done first
        return block * 2

    assert _solve._each_block(run, list(range(7))) == [2 * i for i in range(7)]
    assert len(set(seen)) == 3 and all(name.startswith("smoothcurve-run") for name in seen)
    problem = sc.PlanningProblem(sc.Segment(**SEGMENT), np.array([0.3, 0.8, 2.2]), [])
    threaded = sc.plan(problem, 0, 40, verify=False)  # 3 blocks of 16
    monkeypatch.setattr(_solve, "_cores", lambda: 1)
    one_by_one = sc.plan(problem, 0, 40, verify=False)
    assert threaded.status == one_by_one.status
    np.testing.assert_array_equal(threaded.q, one_by_one.q)
    np.testing.assert_array_equal(threaded.forces, one_by_one.forces)
    assert threaded.starts.keys() == one_by_one.starts.keys()
    for key, value in threaded.starts.items():
        np.testing.assert_array_equal(value, one_by_one.starts[key], err_msg=key)


def test_each_line_keeps_its_model_and_lines_of_two_models_never_share_a_call():
    base = {
        "segment": {"EI": 1.0, "k_axial": 300.0, "L0": 1.0, "d": 0.05},
        "target": {"pose": [0.5, 0.5, 1.0]},
        "obstacles": [{"center": [0.3, 0.3], "radius": 0.1}],
    }
    lines = [
        _batch.parse_line(1, json.dumps({"id": "a", **base})),
        _batch.parse_line(2, json.dumps({"id": "b", **base, "solver": {"model": "global"}})),
        _batch.parse_line(3, json.dumps({"id": "c", **base, "solver": {"model": "nope"}})),
    ]
    assert lines[0].error is None and lines[0].model is None  # the default: contact-adapted
    assert lines[1].error is None and lines[1].model == "global"
    assert "model" in lines[2].error
    seen = []

    def record(problems, keys, n_starts, devices, model=None):
        seen.append((len(problems), model))
        raise KeyboardInterrupt  # nothing is planned: only the calls' grouping is checked

    texts = [json.dumps({"id": i, **base, **({"solver": {"model": "global"}} if i % 2 else {})})
             for i in range(4)]  # fmt: skip
    real = _batch._plan_call
    _batch._plan_call = record
    try:
        with pytest.raises(KeyboardInterrupt):
            _batch._plan_lines(texts, set(), _NullWriter(), 4, 8, 0, (0, 1), None, False)
    finally:
        _batch._plan_call = real
    assert seen == [(2, None)]  # the first call holds the two default lines only


class _NullWriter:
    def write(self, record):
        pass

    def sync(self):
        pass
