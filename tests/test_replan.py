"""Warm-started replanning (sc.Replanner, issue 48): warm answers against cold plans and the
exact elastic rod, fallbacks, contacts that leave and appear, no recompile, the CLI."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from helpers import programs_built

import smoothcurve as sc
from smoothcurve.cli import main
from smoothcurve.io.config import example_path, load_problem
from smoothcurve.model.pieces import points as pieces_points
from smoothcurve.planning.verify import exact_rod_check

N_STARTS = 16  # the example's planner compile is shared with tests/test_planning.py
PROBLEM = load_problem(example_path("on_the_rod"))[0]
L0 = 1.0
FORCES = np.array([0.164, 51.444])  # the example's planted forces [N] (model.md §11)


def _rod_tips(forces_path):
    """The exact rod's tip under each (N_a1, N_a2) [N] of a path, each warm from the last."""
    reference = pytest.importorskip("smoothcurve.reference")
    seg, obstacles = PROBLEM.segment, PROBLEM.obstacles
    circles = [(np.asarray(obstacles.centers)[0], float(np.asarray(obstacles.radii)[0]))]
    tips, rod = [], None
    for F in forces_path:
        L = float(seg.L0) + float(np.sum(F)) / float(seg.k_axial)
        couple = float(seg.d) * (F[1] - F[0])
        rod = reference.exact_rod(L, float(seg.EI), couple, circles, guess=rod)
        assert rod.converged
        tips.append(rod.tip_pose)
    return tips


@pytest.fixture(scope="module")
def path():
    """Targets along exact-rod equilibria of smoothly varied forces, the first the example's."""
    steps = np.linspace(0.0, 1.0, 5)[:, None]
    return _rod_tips(FORCES + steps * np.array([0.8, -2.0]))


@pytest.fixture(scope="module")
def replanner(path):
    rp = sc.Replanner(PROBLEM, n_starts=N_STARTS)
    first = rp.plan(target=path[0])
    assert first.status == sc.PlanStatus.SOLVED and first.warm is False
    assert rp.reason == "the first plan"
    return rp


def _independent_checks(result):
    """A SOLVED answer checked without the replanner's own verdicts: the tip on the target,
    every dense backbone point outside every obstacle, and the planned tip on the exact rod."""
    problem = result.problem
    d = np.asarray(result.tip_pose) - np.asarray(problem.target)
    assert np.hypot(d[0], d[1]) <= 1e-3 * L0
    if result.pieces is None:  # a contact-free plan of the global model: its arcs are exact
        pts = np.asarray(sc.backbone(problem.segment, result.q, 4001))
    else:
        pts = pieces_points(problem.segment, result.pieces, 4001).reshape(-1, 2)
    centers, radii = np.asarray(problem.obstacles.centers), np.asarray(problem.obstacles.radii)
    g = np.linalg.norm(pts[:, None, :] - centers[None], axis=-1) - radii  # circles only
    assert g.min() >= -1e-9 * L0
    assert all(c.force >= 0.0 for c in result.contacts)  # the example leans, never pulls
    if result.contacts:
        rod = exact_rod_check(result)
        assert rod["converged"] and rod["plan_difference_m"] <= 1e-4 * L0


def test_warm_answers_are_cold_plans_of_the_same_target(replanner, path):
    warm = replanner.plan(target=path[2])
    assert warm.warm is True and warm.status == sc.PlanStatus.SOLVED
    assert warm.n_starts == 0 and warm.verification.holds
    cold = sc.plan(dataclasses.replace(PROBLEM, target=path[2]), 0, N_STARTS)
    assert cold.status == sc.PlanStatus.SOLVED
    # one segment: two forces for three tip coordinates, so the answer is isolated
    assert np.allclose(warm.forces, cold.forces, atol=1e-6 * 60.0)
    assert np.allclose(warm.tip_pose, cold.tip_pose, atol=1e-8)
    assert [c.obstacle for c in warm.contacts] == [c.obstacle for c in cold.contacts]
    assert warm.contacts[0].sigma == pytest.approx(cold.contacts[0].sigma, abs=1e-7)
    assert warm.contacts[0].force == pytest.approx(cold.contacts[0].force, abs=1e-5)
    assert np.allclose(warm.pieces.alpha, cold.pieces.alpha, atol=1e-6)
    out = json.loads(json.dumps(warm.to_dict()))
    assert out["warm"] is True and {"solve_s", "verify_s"} <= set(out["timing"])


def test_warm_answers_hold_on_the_exact_rod(replanner, path):
    for target in path[1:]:
        result = replanner.plan(target=target)
        assert result.warm is True and result.status == sc.PlanStatus.SOLVED
        rod = exact_rod_check(result)
        assert rod["converged"]
        assert rod["tip_deviation_m"] <= 1e-4 * L0  # the forces reach the target on the rod


def test_a_second_target_compiles_nothing(replanner, path):
    replanner.plan(target=path[3])
    with programs_built() as built:
        result = replanner.plan(target=path[4])
    assert result.warm is True and result.status == sc.PlanStatus.SOLVED
    assert built == {"xla": [], "package": []}


def _free_target(N_a2: float = 20.0):
    """The tip of the contact-free arc of forces (0, N_a2) [N] (a constant couple bends the
    segment into an exact arc), which passes beside the obstacle."""
    seg = PROBLEM.segment
    kappa = float(seg.d) * N_a2 / float(seg.EI)
    L = float(seg.L0) + N_a2 / float(seg.k_axial)
    s = np.linspace(0.0, L, 201)
    arc = np.stack([np.sin(kappa * s), 1.0 - np.cos(kappa * s)], axis=1) / kappa
    center, radius = np.asarray(PROBLEM.obstacles.centers)[0], float(PROBLEM.obstacles.radii[0])
    assert np.min(np.linalg.norm(arc - center, axis=1)) > radius + 0.005  # clear of it
    return np.array([arc[-1, 0], arc[-1, 1], kappa * L])


def test_a_contact_that_must_leave_is_dropped_and_a_jump_back_plans_cold(replanner, path):
    replanner.plan(target=path[0])
    free = replanner.plan(target=_free_target())  # the contact would pull: dropped, warm
    assert free.warm is True and free.status == sc.PlanStatus.SOLVED and free.contacts == []
    assert free.verification.holds
    _independent_checks(free)
    back = replanner.plan(target=path[0])  # a jump that needs the contact again
    assert back.warm is False and replanner.reason.startswith("the warm solve failed")
    assert back.status == sc.PlanStatus.SOLVED and back.n_starts == N_STARTS
    assert len(back.contacts) == 1
    _independent_checks(back)
    again = replanner.plan(target=path[1])  # and from there on warm again
    assert again.warm is True and again.status == sc.PlanStatus.SOLVED


def test_obstacles_that_move_off_or_into_the_arm_are_never_trusted(replanner, path):
    leaning = replanner.plan(target=path[0])
    center = np.asarray(PROBLEM.obstacles.centers)[0]
    (contact,) = leaning.contacts
    n_out = np.asarray(sc.point(PROBLEM.segment, leaning.q, contact.sigma)) - center
    # the obstacle drifts 3 mm off the arm: the target is no longer reached on its branch
    result = replanner.plan(obstacles=[center - 3e-3 * n_out / np.linalg.norm(n_out)])
    assert result.warm is False and replanner.reason.startswith("the warm solve failed")
    if result.status == sc.PlanStatus.SOLVED:
        _independent_checks(result)
    # an obstacle moved into the arm bent away from it: the warm answer would penetrate it
    free = replanner.plan(obstacles=[center], target=_free_target())
    assert free.status == sc.PlanStatus.SOLVED and free.contacts == []
    p = np.asarray(sc.point(PROBLEM.segment, free.q, 0.5))
    inside = sc.Obstacles.from_list([(tuple(p + np.array([0.03, 0.0])), 0.05)])
    moved = replanner.plan(obstacles=inside)
    assert moved.warm is False and "penetrates" in replanner.reason
    if moved.status == sc.PlanStatus.SOLVED:
        _independent_checks(moved)


def test_moved_obstacles_take_centres_shapes_or_lists():
    rp = sc.Replanner(PROBLEM)
    center = np.asarray(PROBLEM.obstacles.centers)
    assert np.allclose(rp._obstacles(center + 0.01).centers, center + 0.01)
    assert rp._obstacles([((0.2, 0.2), 0.1)]).count == 1
    with pytest.raises(ValueError, match="2 centres for 1 obstacles"):
        rp._obstacles(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="model must be one of"):
        sc.Replanner(PROBLEM, model="spline")


def test_the_cli_replans_a_csv_and_skips_a_bad_row(path, tmp_path, capsys):
    rows = ["x_m,y_m,heading_rad"] + [",".join(f"{v:.10g}" for v in t) for t in path[:3]]
    rows.insert(2, "0.28,0.76,not-a-number")
    (tmp_path / "t.csv").write_text("\n".join(rows) + "\n")
    center = np.asarray(PROBLEM.obstacles.centers)[0]
    obstacles = ["obstacle,x_m,y_m"] + [f"0,{center[0]},{center[1]}"] * 4
    (tmp_path / "o.csv").write_text("\n".join(obstacles) + "\n")
    out = tmp_path / "plans.jsonl"
    args = ["replan", str(example_path("on_the_rod")), "--targets", str(tmp_path / "t.csv")]
    args += ["--obstacles", str(tmp_path / "o.csv"), "--out", str(out), "--starts", str(N_STARTS)]
    code = main(args)
    assert code == 1  # a row was bad
    err = capsys.readouterr().err
    assert "t.csv line 3: heading_rad is not a number" in err
    lines = [json.loads(line) for line in out.read_text().splitlines()]
    assert [d.get("line") for d in lines[:-1]] == [2, 3, 4, 5]
    assert lines[1]["status"] == "invalid"
    planned = [lines[0], lines[2], lines[3]]
    assert [d["status"] for d in planned] == ["solved"] * 3
    assert [d["warm"] for d in planned] == [False, True, True]
    assert {"solve_s", "verify_s"} <= set(planned[1]["timing"])
    summary = lines[-1]["summary"]
    assert summary["planned"] == 3 and summary["invalid"] == 1
    assert summary["solved_fraction"] == 1.0 and summary["warm_fraction"] == pytest.approx(2 / 3)


@pytest.mark.slow
def test_an_arm_replans_warm_along_its_equilibria():
    problem = load_problem(example_path("three_modules"))[0]
    rp = sc.Replanner(problem, n_starts=N_STARTS)
    first = rp.plan()
    assert first.status == sc.PlanStatus.SOLVED and first.warm is False
    F0 = np.reshape(np.asarray(first.forces), (3, 2))
    for step in (0.5, 1.0, 1.5):  # [N] on every actuator, the same branch (from the plan's q)
        F = F0 + step * np.array([[1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]])
        _, held = sc.solve_statics_adapted(problem.segment, F, problem.obstacles, q0=first.q)
        result = rp.plan(target=held.tip_pose)
        assert result.warm is True and result.status == sc.PlanStatus.SOLVED
        assert result.verification.holds and len(result.contacts) == 1
        rod = exact_rod_check(result)
        assert rod["converged"] and rod["tip_deviation_m"] <= 1e-4 * float(
            np.sum(problem.segment.L0)
        )
