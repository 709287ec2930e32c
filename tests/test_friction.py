"""Coulomb friction in the contact-adapted statics (docs/friction.md): the law at each contact,
the load path, and mu = 0 against the frictionless model.

References: the frictionless contact-adapted statics (mu = 0 must reproduce it), the law's own
conditions (a slipping contact's f_t = -mu f_n sign(delta), a sticking one's delta = 0 inside
the cone), finite differences of the forward statics (the implicit tip Jacobian) and a JSON
round trip through the CLI.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve.cli import main
from smoothcurve.contact import adapted as _adapted
from smoothcurve.io.config import ConfigError, example_path, parse_problem
from smoothcurve.statics.describe import frictional_json
from smoothcurve.statics.friction import FrictionalEquilibrium, solve_frictional

FORCES = np.array([0.164, 51.444])  # model.md §11: the example's forces [N]
CENTER, RADIUS = (0.223671, 0.223591), 0.179477
MU = 0.3
SEG = sc.Segment(EI=1.0, k_axial=300.0, L0=1.0, d=0.05, n_modes=3)
EXAMPLE = tomllib.loads(example_path("on_the_rod").read_text())


def _post(mu):
    return [sc.Circle(CENTER, RADIUS, friction=mu)]


@pytest.fixture(scope="module")
def loaded():
    """The example's forces ramped from rest onto the post with mu = 0.3."""
    return sc.solve_statics(SEG, FORCES, _post(MU))


def test_without_friction_the_load_path_lands_on_the_frictionless_equilibrium():
    """The frictionless contact-adapted statics (its own kernel, started from the load path's
    answer projected onto the global modes) stays where the load path with mu = 0 ends."""
    obstacles = sc.Obstacles.from_list(_post(0.0))
    eq = solve_frictional(SEG, FORCES, obstacles)
    (c,) = eq.contacts
    start = _adapted.Refined(eq.forces, eq.pieces, *([np.zeros(0)] * 4), eq.tip_pose, 0.0,
                             True, 0.0).global_q(SEG)  # fmt: skip
    ref = _adapted.refine_statics(SEG, FORCES[None], obstacles, start,
                                  [(0, c.sigma, c.force, 0)])  # fmt: skip
    assert ref.residual < 1e-12
    assert eq.status == sc.PlanStatus.SOLVED
    np.testing.assert_allclose(eq.tip_pose, ref.tip_pose, rtol=0, atol=1e-10)
    assert c.friction_force == 0.0 and c.state == "slip"
    assert abs(c.sigma - ref.contact_sigma[0]) < 1e-10
    assert abs(c.force - ref.contact_force[0]) < 1e-9


def test_a_contact_that_slides_as_it_loads_slips_at_the_cones_edge_against_its_slip(loaded):
    assert loaded.status == sc.PlanStatus.SOLVED, loaded.reason
    (c,) = loaded.contacts
    assert c.state == "slip" and c.normal_force > 1.0
    assert c.slip > 0.0  # the material point slides towards the tip over the last step
    assert c.friction_force == pytest.approx(-MU * c.normal_force, rel=1e-12)
    assert c.friction_used == pytest.approx(1.0, rel=1e-12)
    # friction changes where the arm rests, by more than the model's resolution
    free = solve_frictional(SEG, FORCES, sc.Obstacles.from_list(_post(0.0)))
    assert np.linalg.norm(loaded.tip_pose[:2] - free.tip_pose[:2]) > 1e-4


def test_unloading_first_sticks_then_slips_back(loaded):
    """Path dependence: from the loaded state a small unloading sticks (the friction force
    turns within the cone, the material point stays), a larger one slips backwards; neither
    equals the ramp from rest to the same forces."""
    stuck = sc.solve_statics(SEG, FORCES * 0.9995, _post(MU), previous=loaded)
    (c,) = stuck.contacts
    assert stuck.status == sc.PlanStatus.SOLVED
    assert c.state == "stick" and abs(c.slip) < 1e-12
    assert abs(c.friction_force) < MU * c.normal_force
    assert c.friction_force > loaded.contacts[0].friction_force
    back = sc.solve_statics(SEG, FORCES * 0.98, _post(MU), previous=stuck)
    (c,) = back.contacts
    assert c.state == "slip" and c.slip < 0.0
    assert c.friction_force == pytest.approx(MU * c.normal_force, rel=1e-12)
    fresh = sc.solve_statics(SEG, FORCES * 0.98, _post(MU))
    assert fresh.contacts[0].friction_force < 0.0
    assert np.linalg.norm(fresh.tip_pose[:2] - back.tip_pose[:2]) > 1e-3


@pytest.mark.slow
def test_the_tip_jacobian_within_a_pattern_matches_finite_differences(loaded):
    F = FORCES * 0.99
    base = sc.solve_statics(SEG, F, _post(MU), previous=loaded)
    J = base.tip_jacobian(SEG, _post(MU))
    h = 1e-6
    for i in range(2):
        dF = np.zeros(2)
        dF[i] = h
        up = sc.solve_statics(SEG, F + dF, _post(MU), previous=loaded)
        down = sc.solve_statics(SEG, F - dF, _post(MU), previous=loaded)
        assert up.contacts[0].state == down.contacts[0].state == base.contacts[0].state
        np.testing.assert_allclose(J[:, i], (up.tip_pose - down.tip_pose) / (2 * h), atol=1e-7)


def test_a_released_contact_is_reported_separated(loaded):
    eq = sc.solve_statics(SEG, FORCES * 0.3, _post(MU), previous=loaded)
    assert eq.status == sc.PlanStatus.SOLVED
    assert [c.state for c in eq.contacts] == ["separated"]
    assert eq.contacts[0].force == eq.contacts[0].friction_force == 0.0
    assert eq.min_gap > 0.0


def test_the_json_carries_the_law_and_loads_on_from_where_it_was(loaded, tmp_path):
    data = json.loads(json.dumps(frictional_json(SEG, loaded)))
    (c,) = data["contacts"]
    assert {"force", "friction_force", "state", "friction_used"} <= set(c)
    again = FrictionalEquilibrium.from_json(data, SEG, _post(MU))
    a = sc.solve_statics(SEG, FORCES * 0.99, _post(MU), previous=loaded)
    b = sc.solve_statics(SEG, FORCES * 0.99, _post(MU), previous=again)
    np.testing.assert_array_equal(a.tip_pose, b.tip_pose)
    with pytest.raises(ValueError, match="friction_state"):
        FrictionalEquilibrium.from_json({"status": "solved"}, SEG, _post(MU))


@pytest.mark.slow
def test_statics_cli_loads_on_from_its_own_json(tmp_path, capsys):
    text = (
        example_path("on_the_rod").read_text().replace("points = 1", "points = 1\nfriction = 0.3")
    )
    problem = tmp_path / "friction.toml"
    problem.write_text(text)
    first, second = tmp_path / "first.json", tmp_path / "second.json"
    args = ["statics", str(problem), "--forces", *map(str, FORCES)]
    assert main([*args, "--json", str(first)]) == 0
    assert json.loads(first.read_text())["contacts"][0]["state"] == "slip"
    smaller = ["statics", str(problem), "--forces", *map(str, FORCES * 0.9995)]
    assert main([*smaller, "--from", str(first), "--json", str(second)]) == 0
    out = json.loads(second.read_text())
    assert out["contacts"][0]["state"] == "stick"
    assert "stick" in capsys.readouterr().out


def test_friction_input_is_checked():
    with pytest.raises(ValueError, match="friction"):
        sc.Obstacles.from_list([sc.Circle(CENTER, RADIUS, friction=-0.1)])
    with pytest.raises(ValueError, match="friction"):
        sc.Obstacles.from_list([{"center": CENTER, "radius": RADIUS, "friction": float("nan")}])
    with pytest.raises(ConfigError, match="friction"):
        parse_problem({**EXAMPLE, "contact": {"friction": -1.0}})
    with pytest.raises(TypeError, match="FrictionalEquilibrium"):
        sc.solve_statics(SEG, FORCES, _post(MU), previous={"x": []})
    with pytest.raises(ValueError, match="loads"):
        sc.solve_statics(SEG, FORCES, _post(MU), loads=([0.5], [[0.0, -1.0]]))
    with pytest.raises(ValueError, match="actuator forces must be >= 0"):
        sc.solve_statics(SEG, [-1.0, 2.0], _post(MU))
    problem, _ = parse_problem(
        {**EXAMPLE, "obstacles": [{**EXAMPLE["obstacles"][0], "friction": 0.7}, {
            "type": "halfplane", "point": [0.0, -1.0], "normal": [0.0, 1.0]}],
         "contact": {"friction": 0.2}}
    )  # fmt: skip
    np.testing.assert_array_equal(np.asarray(problem.obstacles.friction), [0.7, 0.2])
    mixed = sc.Obstacles.from_list(
        [sc.Circle(CENTER, RADIUS), {"type": "halfplane", "point": [0, -1], "normal": [0, 1]}],
        friction=0.4,
    )
    np.testing.assert_array_equal(np.asarray(mixed.friction), [0.4, 0.4])
    assert mixed.to_json()[1]["friction"] == 0.4


# --- a tip on a wall: the exact rod's wall case (tests/test_exact_rod_friction.py) ----------

WALL_TOUCH = 2.0  # N m: the base module's couple at which the free tip touches the wall
_A = WALL_TOUCH * 0.5
WALL_POINT = [np.sin(_A) / WALL_TOUCH + 0.5 * np.cos(_A), (1 - np.cos(_A)) / WALL_TOUCH
              + 0.5 * np.sin(_A)]  # fmt: skip
WALL_NORMAL = [np.cos(np.radians(-70.0)), np.sin(np.radians(-70.0))]
D = 0.05  # m: the moment arm, so the base couple is D N_a2
# a stiff axial spring: the modules keep their 0.5 m (to 4e-11 m), as the inextensible rod does
ARM = sc.Arm.uniform(sc.Segment(EI=1.0, k_axial=1e12, L0=0.5, d=D, n_modes=3), 2)


def _wall(mu):
    return [{"type": "halfplane", "point": WALL_POINT, "normal": WALL_NORMAL, "friction": mu}]


def _couple(m):
    return np.array([[0.0, m / D], [0.0, 0.0]])


def test_a_tip_on_a_wall_sticks_pinned_then_slips_where_the_exact_rod_does():
    from smoothcurve.reference import exact_rod
    from smoothcurve.reference import slip_onset as rod_onset
    from smoothcurve.statics.friction import slip_onset

    before = sc.solve_statics(ARM, _couple(2.3), _wall(0.3), steps=6)
    (c,) = before.contacts
    assert c.at_tip and c.state == "stick"
    stuck = sc.solve_statics(ARM, _couple(2.6), _wall(0.3), previous=before)
    (c,) = stuck.contacts
    assert c.state == "stick" and abs(c.friction_force) < 0.3 * c.normal_force
    np.testing.assert_allclose(stuck.tip_pose[:2], before.tip_pose[:2], atol=1e-12)  # pinned
    rod = exact_rod([0.5, 0.5], 1.0, [2.6, 0.0], _wall(0.0), friction=0.3)
    (r,) = rod.contacts
    assert r.state == "stick"
    assert c.normal_force == pytest.approx(r.force, rel=1e-6)  # measured 1.4e-9
    assert c.friction_force == pytest.approx(r.friction_force, rel=1e-6)  # 3e-8
    ours = slip_onset(ARM, _couple(3.5), _wall(0.3))
    theirs = rod_onset([0.5, 0.5], 1.0, [3.5, 0.0], _wall(0.0), 0.3)
    assert ours.contact.at_tip
    assert ours.load_factor == pytest.approx(theirs.load_factor, rel=1e-6)  # measured 2.6e-8
    slid = sc.solve_statics(ARM, _couple(3.3), _wall(0.3), previous=stuck)
    (c,) = slid.contacts
    assert c.state == "slip" and c.friction_force == pytest.approx(0.3 * c.normal_force)
    assert c.slip < 0.0  # against the friction force
    (c,) = solve_frictional(ARM, _couple(3.3), _wall(0.0), steps=4).contacts
    assert c.state == "slip" and c.friction_force == 0.0


@pytest.mark.slow
def test_a_frictional_plan_is_a_schedule_the_statics_follows_from_rest(loaded):
    """The target is where the example's forces, ramped onto the post with friction, rest: the
    plan's schedule, followed from rest, lands there; its contacts carry their friction."""
    problem = sc.PlanningProblem(segment=SEG, target=loaded.tip_pose, obstacles=_post(MU))
    result = sc.plan(problem, 0, 16)
    assert result.status == sc.PlanStatus.SOLVED, result.summary()
    assert result.position_error < 1e-6
    assert result.verification.holds
    from smoothcurve.planning.friction import follow

    reached = follow(problem, np.asarray(result.friction["schedule"]))[-1]
    assert np.linalg.norm(reached.tip_pose[:2] - loaded.tip_pose[:2]) < 1e-6
    (c,) = result.contacts
    assert c.state == "slip" and c.friction_force == pytest.approx(-MU * c.force, rel=1e-9)
    out = result.to_dict()
    assert out["contacts"][0]["state"] == "slip" and "schedule" in out["friction"]
