"""Trajectories with Coulomb friction (docs/trajectories.md, "With friction"): the frictional
plan's schedule cut into steps within the rate limit and followed from rest with the
frictional statics.

The checks are the test's own: it follows the steps itself with ``solve_statics(previous=)``
(and in one load path from rest), checks the friction law at every contact and the backbone
against the circle on a dense sample. The fast tests aim the trajectory at a plan made here from
the frictional statics of the example's forces (the scene of smoothcurve/examples/on_the_rod.toml
with mu = 0.3), so that they need no multi-start plan; the slow ones run the planner and the CLI.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib

import numpy as np
import pytest

import smoothcurve as sc
import smoothcurve.trajectory.friction as traj_friction
from smoothcurve.cli import main
from smoothcurve.io.config import example_path, parse_problem
from smoothcurve.model import pieces
from smoothcurve.planning.result import PlanResult
from smoothcurve.statics.friction import FrictionalEquilibrium
from smoothcurve.trajectory import schedule as traj_schedule
from smoothcurve.trajectory.friction import cut_schedule

FORCES = np.array([0.164, 51.444])  # model.md §11: the example's forces [N]
CENTER, RADIUS = np.array([0.223671, 0.223591]), 0.179477
MU = 0.3
STEPS, RATE = 12, 3.0  # the first leg's least steps; N per actuator per step
# Loaded onto the post (the contact slips as it loads), then N_a1 eased off: to 0.1 N the
# contact sticks (the friction force turns within the cone), to 0 N it slips back.
UNLOADING = np.array([FORCES, [0.1, FORCES[1]], [0.0, FORCES[1]]])
EXAMPLE = tomllib.loads(example_path("on_the_rod").read_text())


def _problem(mu: float, target=None):
    problem, _ = parse_problem(EXAMPLE)
    obstacles = sc.Obstacles.from_list([sc.Circle(tuple(CENTER), RADIUS, friction=mu)])
    target = problem.target if target is None else tuple(float(v) for v in target)
    return dataclasses.replace(problem, obstacles=obstacles, target=target)


def _plan_of(problem, schedule, status=sc.PlanStatus.SOLVED) -> PlanResult:
    """A frictional plan of ``schedule`` ((L, 2) waypoints [N]): its planned equilibrium is the
    schedule followed from rest with the frictional statics (the first leg in the statics'
    default steps, each next in one), as :func:`smoothcurve.plan` would return it."""
    seg, obstacles = problem.segment, problem.obstacles
    eq = sc.solve_statics(seg, schedule[0], obstacles)
    for w in schedule[1:]:
        eq = sc.solve_statics(seg, w, obstacles, previous=eq, steps=10)
    assert eq.status == sc.PlanStatus.SOLVED, eq.reason
    d = eq.tip_pose - np.asarray(problem.target)
    return PlanResult(
        problem=problem, status=status, best=0, forces=eq.forces[0], q=None, contacts=[],
        tip_pose=eq.tip_pose, position_error=float(np.hypot(d[0], d[1])),
        heading_error=float(abs(d[2])), n_starts=1, n_solved=1, starts={}, compile_s=0.0,
        solve_s=0.0, contact_enabled=True, model=sc.Model.CONTACT_ADAPTED, pieces=eq.pieces,
        friction={"schedule": [np.asarray(w).tolist() for w in schedule], "legs": len(schedule),
                  "friction": [MU]},
    )  # fmt: skip


@pytest.fixture(scope="module")
def one_leg():
    """The example's forces from rest in one leg, aimed at where they take the arm."""
    end = sc.solve_statics(_problem(MU).segment, FORCES, _problem(MU).obstacles)
    problem = _problem(MU, target=end.tip_pose)
    plan = _plan_of(problem, [FORCES])
    return problem, sc.plan_trajectory(problem, 0, 1, STEPS, max_force_step=RATE, plan_result=plan)


@pytest.fixture(scope="module")
def unloading():
    """The three legs of UNLOADING, aimed at where they take the arm."""
    schedule = UNLOADING
    first = _problem(MU)
    probe = _plan_of(dataclasses.replace(first, target=(0.0, 0.0, 0.0)), schedule)
    problem = _problem(MU, target=probe.tip_pose)
    plan = _plan_of(problem, schedule)
    return problem, sc.plan_trajectory(problem, 0, 1, STEPS, max_force_step=RATE, plan_result=plan)


def _own_chain(problem, result) -> list:
    """The test's own following of the result's forces: step k from step k - 1's equilibrium
    of this chain, one frictional solve a step."""
    seg, obstacles = problem.segment, problem.obstacles
    chain = [sc.solve_statics(seg, result.forces[0], obstacles, steps=1)]
    for F in result.forces[1:]:
        chain.append(sc.solve_statics(seg, F, obstacles, previous=chain[-1]))
    return chain


def _check_law(eq):
    """Coulomb's law at every touching contact, and no penetration on a dense backbone."""
    for c in eq.active:
        assert c.normal_force > 0.0
        assert abs(c.friction_force) <= MU * c.normal_force * (1 + 1e-9) + 1e-12
        if c.state == "slip":
            assert abs(c.friction_force) == pytest.approx(MU * c.normal_force, rel=1e-9)
    pts = pieces.points(_problem(MU).segment, eq.pieces, 2001).reshape(-1, 2)
    gap = np.linalg.norm(pts - CENTER, axis=1) - RADIUS
    assert gap.min() > -1e-8


@pytest.mark.parametrize("name", ["one_leg", "unloading"])
def test_every_step_is_a_frictional_equilibrium_reached_from_the_previous(name, request):
    problem, result = request.getfixturevalue(name)
    assert result.status == sc.TrajectoryStatus.SOLVED, result.message
    assert result.friction is not None and len(result.equilibria) == result.n_steps + 1
    chain = _own_chain(problem, result)
    for k, (mine, theirs) in enumerate(zip(chain, result.equilibria, strict=True)):
        assert mine.status == sc.PlanStatus.SOLVED, (k, mine.reason)
        np.testing.assert_allclose(result.tip_pose[k], mine.tip_pose, rtol=0, atol=1e-12)
        assert [c.state for c in theirs.contacts] == [c.state for c in mine.contacts], k
        for a, b in zip(theirs.contacts, mine.contacts, strict=True):
            assert abs(a.friction_force - b.friction_force) < 1e-9
            assert abs(a.force - b.force) < 1e-9
        _check_law(mine)
    assert result.verification.executable and result.verification.tip_difference < 1e-9


def test_one_leg_lands_where_one_load_path_from_rest_does(one_leg):
    problem, result = one_leg
    K = result.n_steps
    ramp = sc.solve_statics(problem.segment, FORCES, problem.obstacles, steps=K)
    np.testing.assert_allclose(result.tip_pose[-1], ramp.tip_pose, rtol=0, atol=1e-10)
    assert result.position_error < 1e-10


def test_the_steps_keep_the_rate_limit_and_the_first_legs_least_steps(one_leg, unloading):
    for _, result in (one_leg, unloading):
        F = np.asarray(result.forces).reshape(result.n_steps + 1, -1)
        np.testing.assert_array_equal(F[0], 0.0)
        assert np.abs(np.diff(F, axis=0)).max() <= RATE * (1 + 1e-12)
    n1 = int(np.ceil(FORCES.max() / RATE))  # 18: more than STEPS
    assert one_leg[1].friction["leg_steps"] == [n1] and one_leg[1].n_steps == n1
    assert unloading[1].friction["leg_steps"] == [n1, 1, 1]
    # a later leg takes steps no larger than the first leg's
    size = FORCES.max() / n1
    _, legs = cut_schedule(np.array([[FORCES], [0.8 * FORCES]]), STEPS, RATE)
    assert legs == [n1, int(np.ceil(0.2 * FORCES.max() / size))] == [n1, 4]
    # without a rate the first leg takes the steps asked for, a waypoint lands exactly
    steps, legs = cut_schedule(np.array([[FORCES], [0.8 * FORCES]]), STEPS, None)
    assert legs[0] == STEPS and steps.shape == (1 + sum(legs), 1, 2)
    np.testing.assert_array_equal(steps[STEPS, 0], FORCES)


def test_each_steps_contact_states_are_reported(one_leg, unloading):
    for _, result in (one_leg, unloading):
        v = result.verification
        assert len(v.states) == result.n_steps
        for k in range(1, result.n_steps + 1):
            eq = result.equilibria[k]
            assert v.states[k - 1] == [c.state for c in eq.contacts]
            assert [c.state for c in result.contacts[k]] == [c.state for c in eq.active]
    states = [s[0] if s else "none" for s in unloading[1].verification.states]
    n1 = unloading[1].friction["leg_steps"][0]
    # loading: free, then slipping over the post; unloading: it sticks, then slips back
    assert states[0] == "none" and states[n1 - 1] == "slip"
    assert states[n1:] == ["stick", "slip"]
    held, stuck, back = (e.contacts[0] for e in unloading[1].equilibria[n1:])
    assert held.friction_force < 0.0 < back.friction_force  # towards the base, then the tip
    assert abs(stuck.friction_force) < MU * stuck.normal_force
    summary = unloading[1].summary()
    assert "contacts per step: 1-" in summary and " slip, " in summary and " stick" in summary
    assert "followed with the frictional statics" in summary


def test_the_json_carries_each_steps_forces_and_states(unloading):
    problem, result = unloading
    out = json.loads(json.dumps(result.to_dict(dwell_s=0.5)))
    assert out["model"] == "contact-adapted" and out["status"] == "solved"
    assert out["friction"]["leg_steps"] == result.friction["leg_steps"]
    assert len(out["steps"]) == result.n_steps + 1
    for k, step in enumerate(out["steps"]):
        eq = result.equilibria[k]
        assert len(step["contacts"]) == len(eq.contacts)
        for c, ref in zip(step["contacts"], eq.contacts, strict=True):
            assert {"force", "friction_force", "state", "friction_used"} <= c.keys()
            assert (c["force"], c["friction_force"], c["state"]) == (
                ref.force, ref.friction_force, ref.state,
            )  # fmt: skip
    assert out["verification"]["states"][-2:] == [["stick"], ["slip"]]
    # the last step's friction_state loads on from where the trajectory ends
    end = FrictionalEquilibrium.from_json(out, problem.segment, problem.obstacles)
    again = sc.solve_statics(problem.segment, result.forces[-1], problem.obstacles, previous=end)
    np.testing.assert_allclose(again.tip_pose, result.tip_pose[-1], rtol=0, atol=1e-10)


def test_failures_are_reported_not_raised(one_leg, monkeypatch):
    problem, result = one_leg
    plan = result.plan
    # the plan's tip elsewhere than where the schedule lands: not executable, at the last step
    off = dataclasses.replace(plan, tip_pose=plan.tip_pose + np.array([1e-3, 0.0, 0.0]))
    r = sc.plan_trajectory(problem, 0, 1, STEPS, max_force_step=RATE, plan_result=off)
    assert r.status == sc.TrajectoryStatus.NOT_EXECUTABLE
    assert r.verification.failure == "jumped" and f"step {r.n_steps}" in r.message
    # a target the schedule misses: not reached
    far = dataclasses.replace(problem, target=tuple(problem.target[:2]) + (0.0,))
    r = sc.plan_trajectory(far, 0, 1, STEPS, max_force_step=RATE, plan_result=plan)
    assert r.status == sc.TrajectoryStatus.NOT_REACHED and "step" in r.message
    # no frictional plan: the trajectory says so
    none = dataclasses.replace(plan, status=sc.PlanStatus.NOT_REACHED, friction=None)
    r = sc.plan_trajectory(problem, 0, 1, STEPS, plan_result=none)
    assert r.status == sc.TrajectoryStatus.NOT_REACHED and r.n_steps == 0
    assert "not_reached" in r.summary() and r.to_dict()["verification"]["executable"] is False
    # a step whose statics fails stops the schedule there, with that step's status
    real = traj_friction.solve_frictional
    calls = []

    def failing(*args, **kw):
        eq = real(*args, **kw)
        calls.append(1)
        if len(calls) == 4:  # step 3 (step 0 is the rest)
            return dataclasses.replace(eq, status=sc.PlanStatus.NOT_CONVERGED, reason="broken")
        return eq

    monkeypatch.setattr(traj_friction, "solve_frictional", failing)
    r = sc.plan_trajectory(problem, 0, 1, STEPS, max_force_step=RATE, plan_result=plan)
    assert r.status == sc.TrajectoryStatus.NOT_EXECUTABLE and r.n_steps == 3
    assert r.verification.first_failure == 3 and r.verification.failure == "statics failed"
    assert "step 3" in r.message and "not_converged (broken)" in r.message


def test_friction_input_is_checked(one_leg):
    problem, result = one_leg
    with pytest.raises(ValueError, match="from rest"):
        sc.plan_trajectory(problem, 0, 1, STEPS, start=result.plan, plan_result=result.plan)
    with pytest.raises(NotImplementedError, match="exact rod"):
        sc.plan_trajectory(problem, 0, 1, STEPS, plan_result=result.plan, exact=True)


def test_without_friction_the_frictionless_planner_answers(monkeypatch):
    """mu = 0 takes the existing path (its results are those of test_trajectory.py); mu > 0
    does not enter it."""

    class Reached(Exception):
        pass

    def stop(*args, **kw):
        raise Reached

    monkeypatch.setattr(traj_schedule, "_start_state", stop)
    monkeypatch.setattr(traj_schedule, "frictional_trajectory", lambda *a, **k: "friction")
    with pytest.raises(Reached):
        sc.plan_trajectory(_problem(0.0), 0, 1, STEPS)
    assert sc.plan_trajectory(_problem(MU), 0, 1, STEPS, plan_result=_stub_plan()) == "friction"


def _stub_plan():
    problem = _problem(MU)
    return PlanResult(
        problem=problem, status=sc.PlanStatus.SOLVED, best=0, forces=FORCES, q=None,
        contacts=[], tip_pose=np.zeros(3), position_error=0.0, heading_error=0.0, n_starts=1,
        n_solved=1, starts={}, compile_s=0.0, solve_s=0.0, contact_enabled=True,
        model=sc.Model.CONTACT_ADAPTED,
    )  # fmt: skip


@pytest.mark.slow
def test_plot_and_animation_colour_the_contacts_by_state(unloading, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt

    from smoothcurve.plotting import animate_trajectory, plot_trajectory

    _, result = unloading
    ax = plot_trajectory(result)
    labels = ax.get_legend_handles_labels()[1]
    assert "contact: stick (green)" in labels and "contact: slip (red)" in labels
    target = tuple(result.problem.target[:2])
    dots = [ln for ln in ax.lines if ln.get_marker() == "o" and len(ln.get_xdata()) == 1
            and (ln.get_xdata()[0], ln.get_ydata()[0]) != target]  # fmt: skip
    colours = {mcolors.to_hex(ln.get_color()) for ln in dots}
    assert {mcolors.to_hex("tab:green"), mcolors.to_hex("tab:red")} <= colours
    n_active = sum(len(e.active) for e in result.equilibria)
    assert len(dots) == n_active
    plt.close("all")
    path = animate_trajectory(result, tmp_path / "t.gif", fps=20, n_points=41)
    assert (tmp_path / "t.gif").stat().st_size > 0 and path == tmp_path / "t.gif"


@pytest.mark.slow
def test_the_planner_and_the_cli_plan_and_follow_with_friction(tmp_path, capsys):
    """The example with mu = 0.3 end to end: the frictional plan, its schedule followed, and
    the CLI's summary, JSON, plot and animation."""
    problem = _problem(MU)
    result = sc.plan_trajectory(problem, 0, 16, STEPS, max_force_step=RATE)
    assert result.status == sc.TrajectoryStatus.SOLVED, result.message
    assert result.plan.status == sc.PlanStatus.SOLVED and result.plan.friction
    chain = _own_chain(problem, result)
    np.testing.assert_allclose(result.tip_pose[-1], chain[-1].tip_pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.tip_pose[-1], result.plan.tip_pose, rtol=0, atol=1e-9)
    text = (
        example_path("on_the_rod").read_text().replace("points = 1", "points = 1\nfriction = 0.3")
    )
    toml = tmp_path / "p.toml"
    toml.write_text(text + "\n[trajectory]\nsteps = 12\nmax_force_step = 3.0\n")
    out = tmp_path / "t.json"
    files = ["--json", str(out), "--plot", str(tmp_path / "t.png"),
             "--animate", str(tmp_path / "t.gif")]  # fmt: skip
    code = main(["trajectory", str(toml), "--starts", "16", *files])
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "contacts per step: 1-" in printed and "slip" in printed
    data = json.loads(out.read_text())
    assert data["friction"]["friction"] == [MU]
    assert all("state" in c for step in data["steps"] for c in step["contacts"])
    assert (tmp_path / "t.png").exists() and (tmp_path / "t.gif").exists()
