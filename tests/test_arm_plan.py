"""Planning for arms of M modules (issue 12): the formulation's M = 1 case, the planted
three-module scenarios, the three_modules example from the command line, and the files."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve._core.jit import jit as package_jit
from smoothcurve._core.jit import quick
from smoothcurve.cli import main
from smoothcurve.io.config import ConfigError, example_path, load_problem, parse_problem
from smoothcurve.planning import formulation as _rows
from smoothcurve.planning import plan as _planning
from smoothcurve.planning import starts as _starts
from smoothcurve.testing.scenarios import planted_suite

N_STARTS = 16  # shared by every three-module plan here: one compile


@pytest.fixture(scope="module")
def three():
    problem, _ = load_problem(example_path("three_modules"))
    return problem


# The planner's own starts and formulation, each jitted once per problem type (a Segment or
# an Arm) with the problem as an argument: run eagerly, every operation compiles on its own.
# The package's jit compiles them with its options (the starts as the planner does, ``quick``).
_random_starts = package_jit(_starts._random_starts, static_argnums=(2, 3))


@package_jit
@quick
def _formulation(z, params):
    """The residual, equality and inequality rows of each start z (k, n_z)."""
    return tuple(
        jax.vmap(lambda zi, fn=fn: fn(zi, params))(z)
        for fn in (_rows.plan_residual, _rows.equalities, _rows.inequalities)
    )


@pytest.mark.slow
def test_formulation_of_a_one_module_arm_is_the_segments():
    problem = planted_suite(1, seed=3)[0].problem
    as_arm = _planning.PlanningProblem(
        sc.Arm.from_segments([problem.segment]), problem.target, problem.obstacles
    )
    z = _random_starts(problem, jax.random.key(1), 4, True)
    np.testing.assert_array_equal(_random_starts(as_arm, jax.random.key(1), 4, True), z)
    params = {"heuristics": 1.0}
    rows_segment = _formulation(z, (problem, params))
    rows_arm = _formulation(z, (as_arm, params))
    for a, b in zip(rows_segment, rows_arm, strict=True):  # residual, equalities, inequalities
        np.testing.assert_allclose(b, a, atol=1e-13)


def test_arm_starts_share_the_tip_heading_evenly_and_unevenly_with_the_same_sum():
    arm = sc.Arm.uniform(sc.Segment(L0=1 / 3, k_axial=900.0), 3)
    problem = _planning.PlanningProblem(
        arm, jnp.array([-0.4, 0.5, 3.0]), [sc.Circle((0.3, 0.4), 0.1)]
    )
    z = np.asarray(_random_starts(problem, jax.random.key(2), 400, True))
    _, _, _, _, alpha = _rows.unpack(problem, z.T)
    a1 = alpha.reshape(3, 3, -1)[:, 0, :]  # (module, start): each module's alpha_1
    share = 3.0 / 3  # target heading / M
    # every start's heading (the sum of the alpha_1) is within 3 x 0.1 of the target's
    assert np.max(np.abs(a1.sum(axis=0) - 3.0)) <= 0.3 + 1e-12
    even, odd = a1[:, 0::2], a1[:, 1::2]
    assert np.max(np.abs(even - share)) <= 0.1 + 1e-12  # equal shares, +-0.1
    spread = np.abs(odd - share).max(axis=0)
    assert np.max(spread) <= 0.1 + 2 * _starts.SHARE_SPREAD * 2 / 3 + 1e-12
    assert np.mean(spread > 0.3) > 0.5  # most uneven starts turn modules by > 0.3 rad apart


def _check_plan(result):
    """An independent check of a solved arm plan from its own numbers."""
    problem = result.problem
    arm = problem.segment
    Q, F = jnp.asarray(result.q), jnp.asarray(result.forces)
    s = [k.s for k in result.contacts]
    f = [k.force for k in result.contacts]
    r = sc.equilibrium_residual(arm, Q, F, contacts=(s, f) if s else None)
    assert np.max(np.abs(r)) < 1e-8
    assert np.max(np.abs(sc.length_residual(arm, Q, F))) < 1e-12
    tip = np.asarray(sc.tip_pose(arm, Q))
    assert np.linalg.norm(tip[:2] - np.asarray(problem.target[:2])) <= 1e-3 * float(np.sum(arm.L0))
    pts = np.asarray(sc.backbone(arm, Q, 3001))
    c, rad = np.asarray(problem.obstacles.centers), np.asarray(problem.obstacles.radii)
    gaps = np.linalg.norm(pts[:, None, :] - c[None], axis=-1) - rad
    assert gaps.min() > -1e-8
    for k in result.contacts:  # on the obstacle, pushing along its outward normal
        p = np.asarray(sc.point(arm, Q, k.s))
        n_out = (p - c[k.obstacle]) / np.linalg.norm(p - c[k.obstacle])
        assert abs(np.linalg.norm(p - c[k.obstacle]) - rad[k.obstacle]) < 1e-8
        phi = float(sc.heading(arm, Q, k.s))
        assert k.force * np.dot([np.sin(phi), -np.cos(phi)], n_out) > 0
    assert result.verification is not None and result.verification.holds


@pytest.mark.slow
def test_planted_three_module_scenarios_are_solved_and_hold():
    arm = sc.Arm.uniform(sc.Segment(L0=1 / 3, k_axial=900.0), 3)
    suite = planted_suite(3, seed=0, segment=arm)  # benchmarks/planning_suite.py --modules 3
    for i, scenario in enumerate(suite):  # has the full suite: these three are robust
        result = sc.plan(scenario.problem, i, N_STARTS, exact=False, model="global")
        assert result.status == sc.PlanStatus.SOLVED, (i, result.summary())
        _check_plan(result)


def test_three_module_example_from_the_command_line(tmp_path, capsys, three):
    out = tmp_path / "plan.json"
    plot = tmp_path / "plan.png"
    code = main(
        ["plan", "--example", "three_modules", "--starts", str(N_STARTS), "--json", str(out),
         "--plot", str(plot), "--model", "global"]
    )  # fmt: skip
    text = capsys.readouterr().out
    assert code == 0, text
    assert "module 3 forces" in text and "contact: module 2" in text
    d = json.loads(out.read_text())
    assert d["status"] == "solved" and d["model"] == "global" and "q" not in d
    assert len(d["modules"]) == 3 and len(d["arm"]["modules"]) == 3
    assert np.asarray(d["backbone"]).shape == (3, 201, 2)
    # the plan checks out from its JSON alone
    Q = np.array([m["q"] for m in d["modules"]])
    F = np.array([[m["forces"]["N_a1"], m["forces"]["N_a2"]] for m in d["modules"]])
    (k,) = d["contacts"]
    assert k["module"] == 1 and abs(k["s"] - (k["module"] + k["sigma"])) < 1e-15
    r = sc.equilibrium_residual(three.segment, Q, F, contacts=([k["s"]], [k["force"]]))
    assert np.max(np.abs(r)) < 1e-8
    np.testing.assert_allclose(sc.tip_pose(three.segment, Q), d["tip_pose"], atol=1e-12)
    np.testing.assert_allclose(d["modules"][-1]["tip_pose"], d["tip_pose"], atol=1e-12)
    np.testing.assert_allclose(
        d["backbone"][1][-1], d["modules"][1]["tip_pose"][:2], atol=1e-12
    )  # module 2 ends at its tip
    assert d["verification"]["holds"] is True
    assert plot.stat().st_size > 0


@pytest.mark.slow
def test_statics_of_an_arm_from_the_command_line(tmp_path, capsys):
    out = tmp_path / "statics.json"
    forces = ["0", "20", "0", "10", "0", "30"]
    code = main(["statics", str(example_path("three_modules")), "--forces", *forces, "--json",
                 str(out)])  # fmt: skip
    assert code == 0
    d = json.loads(out.read_text())
    arm = load_problem(example_path("three_modules"))[0].segment
    F = np.array(forces, dtype=float).reshape(3, 2)
    sol = sc.solve_statics(arm, F, load_problem(example_path("three_modules"))[0].obstacles)
    np.testing.assert_allclose(d["tip_pose"], sol.tip_pose, atol=1e-12)
    assert [m["forces"]["N_a2"] for m in d["modules"]] == [20.0, 10.0, 30.0]
    code = main(["statics", str(example_path("three_modules")), "--forces", "1", "2"])
    err = capsys.readouterr().err
    assert code == 2 and "2 numbers per module" in err and "6" in err


def _arm_config(**sections):
    base = {
        "actuators": {"force_max": 60.0},
        "target": {"pose": [0.3, 0.1, 0.5]},
    }
    base.update(sections)
    return base


SEG = {"EI": 1.0, "k_axial": 900.0, "L0": 0.3, "d": 0.05}


def test_toml_arm_forms_agree_and_mixing_is_refused():
    uniform, _ = parse_problem(_arm_config(segment=dict(SEG), arm={"modules": 3}))
    listed, _ = parse_problem(_arm_config(modules=[dict(SEG)] * 3))
    assert isinstance(uniform.segment, sc.Arm) and uniform.segment.M == 3
    for field in ("EI", "k_axial", "L0", "d"):
        np.testing.assert_array_equal(
            getattr(uniform.segment, field), getattr(listed.segment, field)
        )
    single, _ = parse_problem(_arm_config(segment=dict(SEG)))
    assert isinstance(single.segment, sc.Segment)
    with pytest.raises(ConfigError, match="segment: give the modules either"):
        parse_problem(_arm_config(segment=dict(SEG), modules=[dict(SEG)]))
    with pytest.raises(ConfigError, match=r"modules\[1\].n_modes"):
        parse_problem(_arm_config(modules=[dict(SEG), dict(SEG, n_modes=4)]))
    with pytest.raises(ConfigError, match=r"modules\[2\].EI"):
        parse_problem(_arm_config(modules=[dict(SEG), dict(SEG), dict(SEG, EI=-1.0)]))
    with pytest.raises(ConfigError, match="arm.modules"):
        parse_problem(_arm_config(segment=dict(SEG), arm={"modules": 0}))
    with pytest.raises(ConfigError, match="unreachable"):
        parse_problem(
            _arm_config(segment=dict(SEG), arm={"modules": 2}, target={"pose": [3, 0, 0]})
        )
    problem, _ = parse_problem(
        _arm_config(
            modules=[dict(SEG)] * 2,
            actuators={"pressure_max": 10.0},
            target={"pose": [0.3, 0.2, 0.5]},
        ),
        area=[1e-4, 2e-4],
    )  # one calibration per module: force_max per module
    np.testing.assert_allclose(problem.force_max, [1e-4 * 68947.57293168, 2e-4 * 68947.57293168])
