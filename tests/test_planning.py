"""The planner on planted scenarios, checked independently of its own bookkeeping."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import contact_is_real, programs_built

import smoothcurve as sc
from smoothcurve._compile.cache import _memory as _compiled
from smoothcurve.io.config import ConfigError, example_path, load_problem, parse_problem
from smoothcurve.planning.plan import _summarise_as
from smoothcurve.testing.scenarios import arc_pose_distance, planted_suite

N_STARTS = 16  # every test here shares one compile per contact mode (notebook 03 too)


@pytest.fixture(scope="module")
def example():
    problem, _ = load_problem(example_path("behind_obstacle"))
    return problem


@pytest.fixture(scope="module")
def example_plan(example):
    return sc.plan(example, jax.random.key(0), N_STARTS, model="global")


def _independent_check(problem, result):
    """Recompute what 'solved' means from the public model functions, in the problem's units."""
    seg = problem.segment
    q = jnp.asarray(result.q)
    forces = jnp.asarray(result.forces)
    sig = [k.sigma for k in result.contacts]
    f = [k.force for k in result.contacts]
    contacts = (sig, f) if sig else None
    r = sc.equilibrium_residual(seg, q, forces, contacts=contacts)
    assert np.max(np.abs(np.asarray(r))) <= 1e-8 * float(seg.EI / seg.L0)
    assert abs(float(sc.length_residual(seg, q, forces))) <= 1e-12
    tip = np.asarray(sc.tip_pose(seg, q))
    target = np.asarray(problem.target)
    assert np.hypot(*(tip[:2] - target[:2])) <= 1e-3 * float(seg.L0)
    assert abs(np.angle(np.exp(1j * (tip[2] - target[2])))) <= 1e-2
    pts = np.asarray(sc.backbone(seg, q, 3001))
    for c, rad in zip(
        np.asarray(problem.obstacles.centers), np.asarray(problem.obstacles.radii), strict=True
    ):
        gap = np.linalg.norm(pts - c, axis=1) - rad
        assert gap.min() >= -1e-9 * float(seg.L0)
    assert np.all(np.asarray(result.forces) >= 0)
    assert np.all(np.asarray(result.forces) <= float(problem.force_max) + 1e-12)
    for k in result.contacts:
        # the force sits on its obstacle and pushes along the outward normal (not merely with
        # a positive normal component)
        assert contact_is_real(problem, q, k)


def test_example_is_solved_with_contact(example, example_plan):
    res = example_plan
    assert res.status == sc.PlanStatus.SOLVED
    # starts solved of 16, keys 0-5: 14, 14, 15, 16, 16, 15 (this is key 0)
    assert 12 <= res.n_solved <= N_STARTS
    assert len(res.contacts) >= 1
    _independent_check(example, res)
    # every start the planner calls solved passes the same independent check
    solved = np.flatnonzero(res.starts["status"] == 0)
    assert solved.size == res.n_solved
    for i in solved:
        _independent_check(example, _summarise_as(res, int(i)))
    assert res.starts["status"].shape == (N_STARTS,)
    assert res.compile_s >= 0 and res.solve_s > 0
    # the forward statics of the plan's forces returns to the planned shape, stably
    v = res.verification
    assert v is not None and v.statics.status == sc.StaticsStatus.SOLVED
    assert v.position_difference < 1e-6 and v.stable and v.holds and v.reason == ""


@pytest.mark.slow
def test_example_needs_contact(example):
    # no contact-free arc comes near the target (the scenario is planted that way)...
    assert arc_pose_distance(example.segment, float(example.force_max), example.target) > 0.05
    # ...so the contact-free planner cannot solve it, and says so with its closest feasible plan
    res = sc.plan(example, jax.random.key(0), N_STARTS, contact=False, model="global")
    assert res.n_solved == 0 and res.contacts == []
    assert res.status in (sc.PlanStatus.NOT_REACHED, sc.PlanStatus.PENETRATION)
    assert res.position_error > 1e-2
    # contact-free equilibria are arcs: alpha_2 = alpha_3 = 0 and the residual holds
    q = jnp.asarray(res.q)
    r = sc.equilibrium_residual(example.segment, q, jnp.asarray(res.forces))
    assert np.max(np.abs(np.asarray(r))) < 1e-8
    np.testing.assert_allclose(res.q[1:3], 0.0, atol=1e-8)
    if res.status == sc.PlanStatus.PENETRATION:  # no start cleared the dense check
        assert np.all(res.starts["status"] != sc.PlanStatus.NOT_REACHED)


def test_same_key_same_result_and_no_recompile(example, example_plan):
    again = sc.plan(example, jax.random.key(0), N_STARTS, model="global")
    np.testing.assert_array_equal(again.q, example_plan.q)
    np.testing.assert_array_equal(again.starts["status"], example_plan.starts["status"])
    size = len(_compiled)
    other = planted_suite(1, seed=5)[0].problem
    assert other.key == example.key
    with programs_built() as built:
        res = sc.plan(other, jax.random.key(1), N_STARTS, model="global")
    assert len(_compiled) == size  # the same compiled batch served a new problem...
    assert built == {"xla": [], "package": []}  # ...and nothing at all was compiled or loaded
    assert res.status == sc.PlanStatus.SOLVED
    _independent_check(other, res)


def test_json_result_keys(example_plan):
    d = json.loads(json.dumps(example_plan.to_dict()))
    for key in (
        "status",
        "segment",
        "forces",
        "q",
        "contacts",
        "tip_pose",
        "target",
        "tip_error",
        "starts",
        "timing",
        "verification",
    ):
        assert key in d
    assert d["status"] == "solved" and d["verification"]["holds"] is True
    assert set(d["forces"]) == {"N_a1", "N_a2"}
    assert d["starts"]["total"] == N_STARTS and d["starts"]["solved"] == example_plan.n_solved
    assert {"sigma", "force", "obstacle"} <= set(d["contacts"][0])
    assert len(d["q"]) == 4


def _base_config():
    return {
        "segment": {"EI": 1.0, "k_axial": 300.0, "L0": 1.0, "d": 0.05},
        "target": {"pose": [0.3, 0.75, 2.67]},
        "obstacles": [{"center": [0.22, 0.22], "radius": 0.18}],
    }


@pytest.mark.parametrize(
    "mutate,match",
    [
        (lambda c: c["segment"].pop("EI"), "segment.EI: missing"),
        (lambda c: c["segment"].update(EI=-1.0), "segment.EI"),
        (lambda c: c["segment"].update(stiffness=1.0), "segment.stiffness: unknown"),
        (lambda c: c.update(extra={}), "extra: unknown section"),
        (lambda c: c.pop("target"), "target: missing"),
        (lambda c: c["target"].update(pose=[1.0, "a", 0.0]), r"target.pose\[1\]"),
        (lambda c: c["target"].update(pose=[float("nan"), 0.0, 0.0]), r"target.pose\[0\]"),
        (lambda c: c["obstacles"][0].update(radius=-0.1), r"obstacles\[0\].radius"),
        (lambda c: c["obstacles"][0].pop("center"), r"obstacles\[0\].center: missing"),
        (lambda c: c.update(actuators={"force_max": 0.0}), "actuators.force_max"),
        (lambda c: c.update(contact={"points": 0}), "contact.points"),
        (lambda c: c.update(solver={"starts": 0}), "solver.starts"),
        (lambda c: c["obstacles"][0].update(center=[0.0, 0.0]), "contains the base"),
        (lambda c: c["target"].update(pose=[3.0, 0.0, 0.0]), "unreachable"),
        (lambda c: c["segment"].update(n_modes=0), "n_modes"),
    ],
)
def test_config_errors_name_the_key(mutate, match):
    cfg = _base_config()
    mutate(cfg)
    with pytest.raises(ConfigError, match=match):
        parse_problem(cfg)


def test_config_defaults_and_file_errors(tmp_path):
    problem, settings = parse_problem(_base_config())
    assert float(problem.force_max) == 60.0 and float(problem.contact_force_max) == 20.0
    assert problem.n_contacts == 1 and problem.n_check == 20 and problem.segment.n_modes == 3
    assert settings == {"starts": 64, "seed": 0, "model": None, "units": "psi"}  # None: default
    bad = tmp_path / "bad.toml"
    bad.write_text("[segment\nEI = 1")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_problem(bad)
    with pytest.raises(ConfigError, match="no such file"):
        load_problem(tmp_path / "missing.toml")


def test_bad_problem_input():
    seg = sc.Segment()
    obs = [((0.5, 0.3), 0.1)]
    with pytest.raises(ValueError, match="target"):
        sc.PlanningProblem(seg, [np.nan, 0.2, 0.0], obs)
    with pytest.raises(ValueError, match="radius"):
        sc.PlanningProblem(seg, [0.5, 0.2, 0.0], [((0.5, 0.3), -0.1)])
    with pytest.raises(ValueError, match="contains the base"):
        sc.PlanningProblem(seg, [0.5, 0.2, 0.0], [((0.05, 0.0), 0.1)])
    with pytest.raises(ValueError, match="force_max"):
        sc.PlanningProblem(seg, [0.5, 0.2, 0.0], obs, force_max=0.0)
    with pytest.raises(ValueError, match="unreachable"):
        sc.PlanningProblem(seg, [1.5, 0.0, 0.0], obs)
    problem = sc.PlanningProblem(seg, [0.5, 0.2, 0.0], obs)
    with pytest.raises(ValueError, match="n_starts"):
        sc.plan(problem, 0, 0, model="global")
    with pytest.raises(ValueError, match="n_points >= 2"):
        sc.plan(problem, 0, N_STARTS, tolerances=sc.Tolerances(dense_points=1), model="global")
    with pytest.raises(ValueError, match="Tolerances.equilibrium"):
        sc.Tolerances(equilibrium=float("nan"))


def test_cli_plan_writes_json_and_plot(tmp_path, capsys):
    from smoothcurve.cli import main

    out, png = tmp_path / "r.json", tmp_path / "r.png"
    code = main(
        [
            "plan",
            str(example_path("behind_obstacle")),
            "--starts",
            str(N_STARTS),
            "--json",
            str(out),
            "--plot",
            str(png),
        ]
    )
    assert code == 0
    d = json.loads(out.read_text())
    assert d["status"] == "solved" and d["starts"]["total"] == N_STARTS
    assert png.stat().st_size > 10_000
    assert "status: solved" in capsys.readouterr().out
    bad = tmp_path / "bad.toml"
    bad.write_text(
        "[segment]\nEI = 1.0\nk_axial = 300.0\nL0 = 1.0\nd = 0.05\nbogus = 1\n"
        "[target]\npose = [0.5, 0.2, 0.0]\n"
    )
    assert main(["plan", str(bad)]) == 2
    assert "segment.bogus: unknown key" in capsys.readouterr().err


def test_free_space_target_is_an_arc():
    """No obstacles: the plan is the contact-free arc of the forces that reach the target."""
    seg = sc.Segment()
    forces = np.array([10.0, 35.0])
    L = 1.0 + forces.sum() / 300.0
    t = 0.05 * (forces[1] - forces[0]) * L
    target = [L * np.sin(t) / t, 2 * L * np.sin(t / 2) ** 2 / t, t]
    res = sc.plan(sc.PlanningProblem(seg, target, []), jax.random.key(3), N_STARTS, model="global")
    assert res.status == sc.PlanStatus.SOLVED and res.contacts == []
    assert res.position_error < 1e-3 and res.heading_error < 1e-2
    # the arc condition and the length fix the forces up to the tiny cost of R u^2
    np.testing.assert_allclose(res.q[1:3], 0.0, atol=1e-8)
    np.testing.assert_allclose(res.forces[1] - res.forces[0], forces[1] - forces[0], rtol=1e-2)


@pytest.mark.slow
def test_plan_batch_matches_plan_one_at_a_time(example):
    """One nested-vmap call over problems gives each problem the result of its own plan()."""
    problems = [example] + [s.problem for s in planted_suite(2, seed=5)]
    key = jax.random.key(7)
    batch = sc.plan_batch(problems, key, N_STARTS, model="global")
    assert len(batch) == len(problems)
    for i, (problem, res) in enumerate(zip(problems, batch, strict=True)):
        single = sc.plan(
            problem, jax.random.fold_in(key, i), N_STARTS, verify=False, model="global"
        )
        np.testing.assert_array_equal(res.starts["status"], single.starts["status"])
        np.testing.assert_allclose(res.starts["q"], single.starts["q"], atol=1e-6)
        assert res.problem is problem
        if res.status == sc.PlanStatus.SOLVED:
            _independent_check(problem, res)
    assert sum(r.status == sc.PlanStatus.SOLVED for r in batch) >= 1


def test_plan_batch_rejects_mixed_shapes(example):
    free = sc.PlanningProblem(sc.Segment(), [0.5, 0.5, 1.0], [])
    with pytest.raises(ValueError, match="one static shape"):
        sc.plan_batch([example, free], 0, N_STARTS, model="global")
    with pytest.raises(ValueError, match="non-empty"):
        sc.plan_batch([], 0, N_STARTS, model="global")
    with pytest.raises(ValueError, match="n_starts"):
        sc.plan_batch([example], 0, 0, model="global")


@pytest.mark.slow
def test_reaching_starts_touch_the_obstacle_at_the_target(example):
    """The seeded starts: tip at the target, contact at a gap minimum, forces within bounds."""
    from smoothcurve.planning.formulation import to_physical, variable_bounds
    from smoothcurve.planning.starts import _random_starts, _reaching_start

    # each compiled once (run eagerly, each of their operations compiled a program of its own)
    starts = jax.jit(_random_starts, static_argnums=(2, 3))
    moved = jax.jit(jax.vmap(_reaching_start, in_axes=(None, 0)))
    physical = jax.jit(to_physical)
    bounds = jax.jit(variable_bounds, static_argnums=1)
    seg = example.segment
    z0 = starts(example, jax.random.key(3), 32, True)
    zs, ok = moved(example, z0)
    assert 0.3 < float(np.mean(ok)) <= 1.0, "most random starts can be moved"
    lower, upper = (np.asarray(b) for b in bounds(example, True, 1.0))
    centre = np.asarray(example.obstacles.centers[0])
    radius = float(example.obstacles.radii[0])
    unclipped = 0
    for z, good, z_random in zip(np.asarray(zs), np.asarray(ok), np.asarray(z0), strict=True):
        if not good:
            np.testing.assert_array_equal(z, z_random)  # a failed move keeps the random start
            continue
        assert np.all(z >= lower - 1e-15) and np.all(z <= upper + 1e-15)
        forces, q, cs, _ = physical(example, jnp.asarray(z))
        tip = np.asarray(sc.tip_pose(seg, q))
        assert tip[2] == float(z_random[-seg.n_modes])  # alpha_1 (the tip heading) is kept
        if not np.all((z[:2] > 0) & (z[:2] < 1)):
            continue  # clipped forces change L, and so the shape: the rest holds before clipping
        unclipped += 1
        assert np.hypot(*(tip[:2] - np.asarray(example.target[:2]))) <= 1e-6
        # the contact sits where the backbone comes closest to the obstacle (locally)
        sig = np.linspace(0.0, 1.0, 401)
        gap = np.linalg.norm(np.asarray(sc.backbone(seg, q, 401)) - centre, axis=1) - radius
        gap_c = np.linalg.norm(np.asarray(sc.point(seg, q, float(cs[0]))) - centre) - radius
        assert gap[np.abs(sig - float(cs[0])) <= 0.02].min() >= gap_c - 1e-4
    assert unclipped >= 3, "some starts need no clipping"
