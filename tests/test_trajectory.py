"""Quasi-static trajectories (issue 14, model.md §10): every check here is computed by the test
itself (the forward statics, the equilibrium residual, a dense gap sample), not read from the
planner's own assessment.

Both scenes use one segment, one circular obstacle, 16 starts and 12 steps, so that they share
every compiled program (the plan, the steps, the statics)."""

import dataclasses
import json

import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve.trajectory.executability import check_executable, naive_ramp

SEG = sc.Segment()
STEPS, STARTS, RATE = 12, 16, 6.0  # steps, starts, N per actuator per step
# Planted behind an obstacle: a small circle just above the straight arm's line, beyond its
# rest tip. The target is where the arm ends when it first extends under the circle (both
# forces to 40 N in 8 steps) and then bends up against it (N_a2 to 52 N in 4): it presses on
# the circle from below near its tip. The straight ramp to the same forces bends up too early
# and passes above the circle (checked below, with the statics).
BEHIND = sc.Obstacles.from_list([sc.Circle((1.25, 0.09), 0.08)])
BEHIND_TARGET = (1.30251847, 0.01955517, 0.2255305)  # from that schedule's statics
# Free space: the target of an arc (N_a1, N_a2) = (5, 30) N; the circle is far away.
FAR = sc.Obstacles.from_list([sc.Circle((-1.0, -1.0), 0.2)])
FREE_FORCES = np.array([5.0, 30.0])


def _backbone(q):
    return np.asarray(sc.backbone(SEG, q, 401))


def _deviation(q_a, q_b) -> float:
    return float(np.max(np.linalg.norm(_backbone(q_a) - _backbone(q_b), axis=1)))


@pytest.fixture(scope="module")
def behind():
    """The global model's schedule (its steps are checked with the global statics)."""
    problem = sc.PlanningProblem(SEG, BEHIND_TARGET, BEHIND)
    kw = dict(max_force_step=RATE, model="global")
    return problem, sc.plan_trajectory(problem, 0, STARTS, STEPS, **kw)


@pytest.fixture(scope="module")
def behind_adapted():
    """The default: every step in the contact-adapted model."""
    problem = sc.PlanningProblem(SEG, BEHIND_TARGET, BEHIND)
    return problem, sc.plan_trajectory(problem, 0, STARTS, STEPS, max_force_step=RATE)


@pytest.fixture(scope="module")
def free():
    # among FAR (far from the arc: the same equilibrium), so that it shares the one-obstacle
    # statics program of every other statics here instead of compiling one without obstacles
    sol = sc.solve_statics(SEG, FREE_FORCES, FAR)
    assert sol.status == sc.StaticsStatus.SOLVED and sol.contacts == []
    tip = sc.tip_pose(SEG, sol.q)
    problem = sc.PlanningProblem(SEG, np.asarray(tip), FAR)
    return problem, sc.plan_trajectory(problem, 1, STARTS, STEPS, max_force_step=RATE)


@pytest.mark.slow
def test_free_space_is_executable_and_ends_at_the_shape_plan(free):
    problem, result = free
    assert result.status == sc.TrajectoryStatus.SOLVED, result.message
    assert result.verification.executable
    # the last step is the shape plan of the target: the contact-free arc of the same tip pose,
    # whose forces are unique (tip heading and length fix N_a2 - N_a1 and N_a1 + N_a2)
    np.testing.assert_allclose(result.forces[-1], FREE_FORCES, atol=1e-2)
    np.testing.assert_allclose(result.forces[-1], result.plan.forces, atol=1e-2)
    assert _deviation(result.q[-1], result.plan.q) < 1e-4
    assert result.contacts[-1] == []
    tip = np.asarray(sc.tip_pose(SEG, result.q[-1]))
    assert np.linalg.norm(tip[:2] - np.asarray(problem.target[:2])) < 1e-3 * SEG.L0
    np.testing.assert_array_equal(result.forces[0], [0.0, 0.0])  # step 0: rest


@pytest.fixture(scope="module")
def ramp(behind):
    problem, result = behind
    return naive_ramp(problem, result.plan, STEPS)


@pytest.mark.slow
def test_behind_obstacle_naive_ramp_fails(behind, ramp):
    _, result = behind
    final = result.plan.forces
    q = None
    for k in range(1, STEPS + 1):  # the arm under the ramp, step by step
        sol = sc.solve_statics(SEG, final * k / STEPS, BEHIND, q0=q)
        q = np.asarray(sol.q)
    # the ramped arm lands far from the planned shape (it passes above the circle, free)
    assert _deviation(q, result.plan.q) > 0.1
    assert sol.contacts == []
    assert not ramp.executable and ramp.final_deviation > 0.1
    np.testing.assert_allclose(ramp.q[-1], q, atol=1e-9)


def test_behind_obstacle_schedule_is_executable_step_by_step(behind):
    _, result = behind
    assert result.status == sc.TrajectoryStatus.SOLVED, result.message
    L0 = float(SEG.L0)
    for k in range(1, STEPS + 1):
        sol = sc.solve_statics(SEG, result.forces[k], BEHIND, q0=result.q[k - 1])
        assert sol.status == sc.StaticsStatus.SOLVED, (k, sol.reason)
        assert sol.stable, (k, sol.reason)
        assert _deviation(sol.q, result.q[k]) <= 1e-6 * L0, k
    # the schedule leans on the circle at the end, as the target needs
    assert result.contacts[-1] and result.contacts[-1][0].force != 0.0


def test_rate_equilibrium_penetration_and_complementarity(behind):
    problem, result = behind
    F, Q = result.forces, result.q
    assert np.all(np.abs(np.diff(F, axis=0)) <= RATE * (1 + 1e-9))
    assert np.all(F >= 0.0) and np.all(F <= problem.force_max + 1e-9)
    center, radius = np.array([1.25, 0.09]), 0.08
    for k in range(1, STEPS + 1):
        contacts = result.contacts[k]
        s = np.array([c.sigma for c in contacts])
        f = np.array([c.force for c in contacts])
        r = np.asarray(sc.equilibrium_residual(SEG, Q[k], F[k], contacts=(s, f)))
        assert np.max(np.abs(r)) < 1e-7 * SEG.EI / SEG.L0, k
        L = Q[k][-1]
        assert abs(L - SEG.L0 - F[k].sum() / SEG.k_axial) < 1e-12  # the length condition
        gap = np.linalg.norm(_backbone(Q[k]) - center, axis=1) - radius
        assert gap.min() > -1e-8 * SEG.L0, k  # non-penetration, dense
        for c in contacts:
            p = np.asarray(sc.point(SEG, Q[k], c.sigma))
            phi = float(sc.heading(SEG, Q[k], c.sigma))
            n_out = (p - center) / np.linalg.norm(p - center)
            g = np.linalg.norm(p - center) - radius
            force = c.force * np.array([np.sin(phi), -np.cos(phi)])
            assert abs(g) < 1e-7 * SEG.L0, k  # complementarity: a force only at a touch
            assert force @ n_out > 0.0, k  # repulsion
    tip = np.asarray(sc.tip_pose(SEG, Q[-1]))
    assert np.linalg.norm(tip[:2] - np.asarray(BEHIND_TARGET[:2])) < 1e-3 * SEG.L0


def test_adapted_schedule_holds_step_by_step_on_the_adapted_statics_and_the_rod(
    behind_adapted, behind
):
    """The default trajectory: every step an equilibrium of the contact-adapted model. The
    test's own adapted statics follows it from each step to the next, and the exact elastic rod
    (an independent shooting solve) under each step's forces lands on each step's tip."""
    from smoothcurve.model.pieces import points
    from smoothcurve.reference import exact_rod

    problem, result = behind_adapted
    assert result.status == sc.TrajectoryStatus.SOLVED, result.message
    assert result.model == "contact-adapted" and len(result.pieces) == STEPS + 1
    L0 = float(SEG.L0)
    assert np.all(np.abs(np.diff(result.forces, axis=0)) <= RATE * (1 + 1e-9))
    rod = None  # the exact rod follows the schedule too, each step from the one before
    for k in range(1, STEPS + 1):
        sol, ref = sc.solve_statics_adapted(SEG, result.forces[k], BEHIND, q0=result.q[k - 1])
        assert sol.status == sc.StaticsStatus.SOLVED and sol.stable, (k, sol.reason)
        assert ref.residual < 1e-10, k
        d = points(SEG, ref.pieces, 41) - points(SEG, result.pieces[k], 41)
        assert np.max(np.linalg.norm(d, axis=-1)) <= 1e-6 * L0, k
        for t in np.linspace(0.0, 1.0, 9)[1:]:  # in sub-steps, as the real rod moves
            f = result.forces[k - 1] + t * (result.forces[k] - result.forces[k - 1])
            L = SEG.L0 + f.sum() / SEG.k_axial
            couple = SEG.d * (f[1] - f[0])
            rod = exact_rod(L, SEG.EI, couple, [((1.25, 0.09), 0.08)], guess=rod)
            assert rod.converged, k
        assert np.linalg.norm(rod.tip_pose[:2] - result.tip_pose[k][:2]) < 1e-4 * L0, k
    rod = result.verification.exact_rod
    assert rod["converged"] and rod["max_tip_deviation_m"] < 1e-4 * L0
    assert 1 <= rod["worst_step"] <= STEPS
    assert rod["max_tip_deviation_m"] == max(rod["tip_deviation_m"])
    tip = result.tip_pose[-1]  # the target was planted in the global model: the adapted
    # model's nearest tip is within the plan's tolerance, not exactly on it
    assert np.linalg.norm(tip[:2] - np.asarray(BEHIND_TARGET[:2])) < 1e-4 * L0
    assert result.contacts[-1] and result.contacts[-1][0].force > 0.0
    # the same scene in the global model: the answers differ by the model's error only
    _, other = behind
    assert other.model == "global" and other.pieces is None
    assert np.max(np.abs(result.forces[-1] - other.forces[-1])) < 5.0


def test_adapted_json_describes_every_step_in_the_adapted_model(behind_adapted):
    _, result = behind_adapted
    d = json.loads(json.dumps(result.to_dict()))
    assert d["schema"] == 2 and d["model"] == "contact-adapted"
    for k, step in enumerate(d["steps"]):
        (module,) = step["modules"]
        assert "q" not in module and module["pieces"], k
        n_contacts = len(step["contacts"])
        assert len(module["pieces"]) == n_contacts + 1, k  # split at each contact
        np.testing.assert_allclose(module["tip_pose"], step["tip_pose"], rtol=0, atol=1e-12)
        length = sum(p["length"] for p in module["pieces"])
        assert module["length"] == pytest.approx(length, abs=1e-14)
    rod = d["verification"]["exact_rod"]
    assert rod["worst_step"] >= 1 and rod["max_tip_deviation_m"] < 1e-4


def test_check_executable_catches_a_jump(behind, ramp):
    problem, result = behind
    # step K - 1 replaced by the ramp's end: the arm above the circle with the final forces.
    # From step K - 2 the statics does not go there (it stays below the circle): a jump.
    forces, q = result.forces.copy(), result.q.copy()
    forces[-2], q[-2] = ramp.forces[-1], ramp.q[-1]
    v = check_executable(problem, forces, q)
    assert not v.executable and v.first_failure == STEPS - 1 and v.failure == "jumped"
    assert v.deviation[STEPS - 2] > 0.1


def test_bad_input(free):
    problem, result = free
    with pytest.raises(ValueError, match="n_steps"):
        sc.plan_trajectory(problem, 0, 4, 0)
    with pytest.raises(ValueError, match="max_force_step"):
        sc.plan_trajectory(problem, 0, 4, 4, max_force_step=-1.0)
    sol = sc.solve_statics(SEG, FREE_FORCES, FAR)
    moved = dataclasses.replace(sol, q=np.asarray(sol.q) + np.array([0.0, 0.3, 0.0, 0.0]))
    with pytest.raises(ValueError, match="not a stable equilibrium"):
        sc.plan_trajectory(problem, 0, 4, 4, start=moved)
    with pytest.raises(TypeError, match="start"):
        sc.plan_trajectory(problem, 0, 4, 4, start="rest")
    blocked = sc.PlanningProblem(SEG, BEHIND_TARGET, [sc.Circle((0.5, 0.0), 0.1)])
    with pytest.raises(ValueError, match="at rest"):
        sc.plan_trajectory(blocked, 0, 4, 4)


def test_json_keys(behind):
    _, result = behind
    d = result.to_dict()
    for key in ("status", "target", "tip_error", "starts", "timing", "verification", "steps"):
        assert key in d
    assert set(d["starts"]) >= {"total", "solved"}
    assert set(d["timing"]) >= {"compile_s", "solve_s"}
    assert set(d["verification"]) >= {"executable", "first_failure", "max_deviation"}
    assert len(d["steps"]) == STEPS + 1
    step = d["steps"][-1]
    assert set(step) >= {"modules", "contacts", "tip_pose"}
    assert set(step["modules"][0]) >= {"q", "forces", "tip_pose"}
    assert set(step["modules"][0]["forces"]) == {"N_a1", "N_a2"}
    assert d["steps"][0]["modules"][0]["forces"] == {"N_a1": 0.0, "N_a2": 0.0}


BEHIND_TOML = """
[segment]
EI = 1.0
k_axial = 300.0
L0 = 1.0
d = 0.05

[target]
pose = [1.30251847, 0.01955517, 0.2255305]

[[obstacles]]
center = [1.25, 0.09]
radius = 0.08

[trajectory]
steps = 12
max_force_step = 6.0
start = "rest"
"""


def test_cli_json_and_csv(tmp_path, behind, capsys):
    from smoothcurve.cli import main

    path = tmp_path / "p.toml"
    path.write_text(BEHIND_TOML)
    out, csv = tmp_path / "t.json", tmp_path / "s.csv"
    png, gif = tmp_path / "t.png", tmp_path / "t.gif"
    code = main(["trajectory", str(path), "--starts", str(STARTS), "--json", str(out),
                 "--csv", str(csv), "--plot", str(png), "--animate", str(gif)])  # fmt: skip
    assert code == 0, capsys.readouterr().err
    assert png.read_bytes()[:4] == b"\x89PNG" and gif.read_bytes()[:3] == b"GIF"
    text = capsys.readouterr().out
    assert "model: contact-adapted" in text and "worst step" in text
    d = json.loads(out.read_text())
    assert d["status"] == "solved" and len(d["steps"]) == STEPS + 1
    assert set(d["verification"]) >= {"executable", "first_failure", "max_deviation"}
    lines = csv.read_text().splitlines()
    assert lines[0].split(",") == [
        "step", "time_s", "N_a1_1", "N_a2_1", "tip_x_m", "tip_y_m", "tip_heading_rad",
    ]  # fmt: skip
    assert len(lines) == STEPS + 2
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    np.testing.assert_allclose(rows[:, 1], np.arange(STEPS + 1) * 1.0)  # 1 s a step
    forces = [[s["modules"][0]["forces"][n] for n in ("N_a1", "N_a2")] for s in d["steps"]]
    np.testing.assert_allclose(rows[:, 2:4], forces, rtol=1e-8)
    np.testing.assert_allclose(rows[-1, 4:6], BEHIND_TARGET[:2], atol=1e-3)


@pytest.mark.parametrize(
    "argv_extra, toml_extra, needle",
    [
        (["--steps", "0"], "", "--steps"),
        ([], "[trajectory]\nmax_force_step = -1.0\n", "max_force_step"),
        ([], '[trajectory]\nstart = "elsewhere"\n', "start"),
        ([], "[trajectory]\nmax_pressure_step = 2.0\n", "calibration"),
    ],
)
def test_cli_bad_input_exits_2(tmp_path, capsys, argv_extra, toml_extra, needle):
    from smoothcurve.cli import main

    text = BEHIND_TOML.split("[trajectory]")[0] + toml_extra
    path = tmp_path / "p.toml"
    path.write_text(text)
    assert main(["trajectory", str(path), *argv_extra]) == 2
    assert needle in capsys.readouterr().err


@pytest.mark.slow
def test_cli_pressures_and_dwell_with_a_calibration(tmp_path, behind, capsys):
    from pathlib import Path

    from smoothcurve import actuators
    from smoothcurve.cli import main
    from smoothcurve.io.config import pressure_to_pa

    cal = actuators.calibrate(Path(actuators.__file__).parents[1] / "examples" / "calibration")
    cal_path = tmp_path / "cal.json"
    actuators.save_calibration(cal, cal_path)
    area, tau = float(cal.value("area")), float(cal.value("tau"))
    step_psi = RATE / (area * pressure_to_pa(1.0, "psi"))  # the same rate, in psi
    text = BEHIND_TOML.replace("max_force_step = 6.0", f"max_pressure_step = {step_psi!r}")
    path, csv = tmp_path / "p.toml", tmp_path / "s.csv"
    path.write_text(text)
    argv = ["trajectory", str(path), "--starts", str(STARTS), "--csv", str(csv)]
    assert main([*argv, "--calibration", str(cal_path)]) == 0, capsys.readouterr().err
    lines = csv.read_text().splitlines()
    cols = lines[0].split(",")
    assert cols[:6] == ["step", "time_s", "N_a1_1", "N_a2_1", "P1_1", "P2_1"]
    rows = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    np.testing.assert_allclose(rows[:, 1], np.arange(STEPS + 1) * 5.0 * tau, rtol=1e-6)
    np.testing.assert_allclose(rows[:, 4:6], rows[:, 2:4] / area / pressure_to_pa(1.0, "psi"))
    assert np.all(np.abs(np.diff(rows[:, 2:4], axis=0)) <= RATE * (1 + 1e-6))


@pytest.mark.slow
def test_a_planted_trajectory_is_reached_by_its_witness_and_only_with_contact():
    """The reachable suite's targets: the test's own statics loop follows the witness step by
    step (rate, stability, landing on its shapes), the last shape's tip is the target, it
    presses on the circle, and no contact-free arc (closed form) comes near its pose."""
    from smoothcurve.testing.scenarios import planted_trajectories

    p = planted_trajectories(1, seed=0, n_steps=STEPS, max_force_step=RATE)[0]
    assert np.all(p.forces[0] == 0.0) and len(p.forces) == STEPS + 1
    assert np.max(np.abs(np.diff(p.forces, axis=0))) <= RATE * (1 + 1e-12)
    sol = None
    for k in range(1, STEPS + 1):
        sol = sc.solve_statics(SEG, p.forces[k], p.problem.obstacles, q0=p.q[k - 1])
        assert sol.status == sc.StaticsStatus.SOLVED and sol.stable, k
        assert _deviation(sol.q, p.q[k]) < 1e-6 * SEG.L0, k
    np.testing.assert_allclose(sol.tip_pose, p.problem.target, atol=1e-9)
    assert len(sol.contacts) == 1 and abs(sol.contacts[0][1]) >= 0.5
    # every contact-free arc of forces in [0, 60]^2 N: angle t = d (N2 - N1) L / EI
    n1, n2 = np.meshgrid(np.linspace(0, 60, 301), np.linspace(0, 60, 301))
    L = SEG.L0 + (n1 + n2) / SEG.k_axial
    t = np.where(n1 == n2, 1e-12, SEG.d * (n2 - n1) * L / SEG.EI)
    x, y = L * np.sin(t) / t, L * (1 - np.cos(t)) / t
    tx, ty, th = p.problem.target
    dist = np.sqrt((x - tx) ** 2 + (y - ty) ** 2 + np.angle(np.exp(1j * (t - th))) ** 2)
    assert dist.min() >= 0.05 - 1e-3


@pytest.fixture(scope="module")
def planted_behind():
    from smoothcurve.testing.scenarios import planted_trajectories

    kw = dict(n_steps=STEPS, max_force_step=RATE, scene="behind", ramp_misses=True)
    return planted_trajectories(1, seed=0, **kw)[0]


@pytest.mark.slow
def test_a_planted_behind_scene_is_missed_by_the_ramp_and_planned(planted_behind):
    """The "behind" suite: the witness extends, then bends into a circle beside the straight
    arm's line; the test's own statics follows it to the target, the straight ramp of the same
    last forces lands elsewhere, and the planner's schedule is executable step by step."""
    p = planted_behind
    obstacles = p.problem.obstacles
    assert obstacles.count == 1
    center, radius = np.asarray(obstacles.centers[0]), float(obstacles.radii[0])
    assert abs(center[1]) > radius  # beside the straight arm's line, clear of it
    last = p.forces[-1]
    via = p.forces[np.flatnonzero(np.ptp(p.forces, axis=1) == 0)[-1]]  # the last equal pair
    assert via[0] > 0 and np.argmax(last - via) == (0 if center[1] < 0 else 1)  # bends to it
    q = p.q[0]
    for k in range(1, STEPS + 1):  # the witness
        sol = sc.solve_statics(SEG, p.forces[k], p.problem.obstacles, q0=q)
        assert sol.status == sc.StaticsStatus.SOLVED and sol.stable, k
        q = np.asarray(sol.q)
    np.testing.assert_allclose(sol.tip_pose, p.problem.target, atol=1e-9)
    assert len(sol.contacts) == 1
    q = p.q[0]
    for k in range(1, STEPS + 1):  # the straight ramp
        q = np.asarray(sc.solve_statics(SEG, last * k / STEPS, p.problem.obstacles, q0=q).q)
    assert _deviation(q, p.q[-1]) > 1e-3 * SEG.L0
    kw = dict(max_force_step=RATE, model="global")
    result = sc.plan_trajectory(p.problem, 0, STARTS, STEPS, **kw)
    assert result.status == sc.TrajectoryStatus.SOLVED, result.message
    for k in range(1, STEPS + 1):
        sol = sc.solve_statics(SEG, result.forces[k], p.problem.obstacles, q0=result.q[k - 1])
        assert sol.status == sc.StaticsStatus.SOLVED and sol.stable, (k, sol.reason)
        assert _deviation(sol.q, result.q[k]) <= 1e-6 * float(SEG.L0), k
    tip = np.asarray(sc.tip_pose(SEG, result.q[-1]))
    assert np.linalg.norm(tip[:2] - np.asarray(p.problem.target[:2])) < 1e-3 * SEG.L0


def test_a_planted_trajectory_refuses_an_unknown_scene():
    from smoothcurve.testing.scenarios import planted_trajectory

    with pytest.raises(ValueError, match="scene must be 'across' or 'behind'"):
        planted_trajectory(np.random.default_rng(0), SEG, scene="beside")


def test_stopping_early_skips_only_the_groups_after_an_executable_schedule(free):
    from smoothcurve.trajectory import schedule as _trajectory

    problem, _ = free  # its first group holds an executable schedule: the rest is skipped
    full = sc.plan_trajectory(problem, 0, STARTS, STEPS, max_force_step=RATE, stop_early=False)
    assert full.n_run == full.n_starts == 2 * STARTS
    assert not np.any(full.starts["status"] == sc.TrajectoryStatus.NOT_RUN)
    early = sc.plan_trajectory(problem, 0, STARTS, STEPS, max_force_step=RATE)
    assert early.status == sc.TrajectoryStatus.SOLVED, early.message
    status = early.starts["status"]
    groups = list(_trajectory._groups(2 * STARTS, _trajectory.CPU_GROUP))  # the tests run on CPU
    ends = [hi for _, hi in groups]
    assert early.n_run in ends and 0 < early.n_run < early.n_starts == 2 * STARTS
    assert np.all(status[early.n_run :] == sc.TrajectoryStatus.NOT_RUN)
    assert not np.any(status[: early.n_run] == sc.TrajectoryStatus.NOT_RUN)
    assert early.n_solved <= full.n_solved and early.best < early.n_run
    n_groups = ends.index(early.n_run) + 1
    assert early.n_checked <= _trajectory.VERIFY_TRIES * n_groups  # per group
    # the schedules run are those of the full run: the same paths from the same plan
    n = early.n_run
    np.testing.assert_array_equal(early.starts["model_ok"][:n], full.starts["model_ok"][:n])
    for k in range(1, STEPS + 1):  # the returned schedule, followed by the test's own statics
        sol = sc.solve_statics(SEG, early.forces[k], FAR, q0=early.q[k - 1])
        assert sol.status == sc.StaticsStatus.SOLVED and sol.stable, (k, sol.reason)
        assert _deviation(sol.q, early.q[k]) <= 1e-6 * float(SEG.L0), k
    d = early.to_dict()
    assert d["starts"]["run"] == early.n_run and d["starts"]["total"] == 2 * STARTS
    assert d["starts"]["status"].count("not_run") == 2 * STARTS - early.n_run


@pytest.mark.slow
def test_a_preview_plan_of_one_block_is_kept_only_when_its_ramp_is_executable(free, behind):
    """Beyond one block of starts on the CPU, a plan of START_BLOCK starts comes first, with the
    straight ramp to its cheapest shape. In free space that ramp is executable and the full plan
    never runs; behind the obstacle it is not (the ramp passes above the circle), and the full
    plan runs with every start."""
    from smoothcurve.planning.solve import START_BLOCK
    from smoothcurve.trajectory.schedule import CPU_GROUP

    n = 2 * START_BLOCK
    (p_free, _), (p_behind, _) = free, behind
    quick = sc.plan_trajectory(p_free, 1, n, STEPS, max_force_step=RATE)
    assert quick.status == sc.TrajectoryStatus.SOLVED, quick.message
    assert quick.plan.n_starts == START_BLOCK and quick.n_run == CPU_GROUP
    assert quick.n_starts == 2 * n
    np.testing.assert_allclose(quick.forces[-1], FREE_FORCES, atol=1e-2)
    slow = sc.plan_trajectory(p_behind, 0, n, STEPS, max_force_step=RATE, model="global")
    assert slow.status == sc.TrajectoryStatus.SOLVED, slow.message
    assert slow.plan.n_starts == n and slow.n_run > CPU_GROUP
    for k in range(1, STEPS + 1):
        sol = sc.solve_statics(SEG, slow.forces[k], BEHIND, q0=slow.q[k - 1])
        assert sol.status == sc.StaticsStatus.SOLVED and sol.stable, (k, sol.reason)
        assert _deviation(sol.q, slow.q[k]) <= 1e-6 * float(SEG.L0), k


def test_schedule_groups_start_at_one_block_and_double():
    from smoothcurve.trajectory.schedule import _groups

    assert list(_groups(128, 16)) == [(0, 16), (16, 48), (48, 112), (112, 128)]
    assert list(_groups(10, 16)) == [(0, 10)]
    assert list(_groups(40, 40)) == [(0, 40)]  # stop_early=False: one group of all
    bounds = list(_groups(1000, 8))
    assert bounds[0][0] == 0 and bounds[-1][1] == 1000
    assert all(a[1] == b[0] for a, b in zip(bounds[:-1], bounds[1:], strict=True))  # contiguous
