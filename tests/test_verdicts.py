"""Issue 20: "solved" means physically right, at any scale.

Each test builds its case from closed forms or the public model functions, and judges the answer
independently of the planner's own bookkeeping.
"""

import dataclasses
import json
from collections import namedtuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import contact_is_real, newton_static

import smoothcurve as sc
from smoothcurve.contact.shapes import min_gap_jit
from smoothcurve.io.config import ConfigError, example_path, load_problem, parse_problem
from smoothcurve.planning.assess import assess_candidate
from smoothcurve.planning.result import _summarise_as

N_STARTS = 16  # shares the compile of tests/test_planning.py (same problem shape)
Stats = namedtuple("Stats", "objective outer_steps")
SolLike = namedtuple("SolLike", "x stats result")
# compiled once for the file (a jax.jit made per call would be a new program each time)
_assess_jit = jax.jit(assess_candidate, static_argnums=2)


def _candidate(problem, forces, q, sigma, force, tolerances=None, assess=None):
    """The planner's verdict on a given (forces [N], q, one contact (sigma, f [N])), judged with
    ``tolerances`` (default: ``Tolerances()``) by ``assess`` (default: the planner's own)."""
    n = problem.segment.n_modes
    z = np.concatenate(
        [
            np.asarray(forces) / float(problem.force_max),
            [force / float(problem.contact_force_max)],
            [sigma],
            [0.0],
            np.asarray(q)[:n],
        ]
    )
    sol = SolLike(jnp.asarray(z), Stats(jnp.asarray(0.0), jnp.asarray(0)), jnp.asarray(0))
    tol = sc.Tolerances() if tolerances is None else tolerances
    out = (_assess_jit if assess is None else assess)(problem, sol, tol)
    return sc.PlanStatus(int(out["status"])), out


@pytest.fixture(scope="module")
def example_plan():
    """The built-in example planned with N_STARTS starts from key 0 (verified): several tests
    below judge this one plan, which they each computed identically."""
    problem, _ = load_problem(example_path("behind_obstacle"))
    return problem, sc.plan(problem, jax.random.key(0), N_STARTS, model="global")


@pytest.fixture(scope="module")
def floating():
    """Case 1 of the issue: forces 10/30 N plus a fake 3 N force at sigma = 0.5, and the only
    obstacle (r = 0.5 m) with its surface 1.5 m away along the tangent there."""
    seg = sc.Segment()
    forces = np.array([10.0, 30.0])
    L = 1.0 + forces.sum() / 300.0
    q = newton_static(seg, forces, [0.05 * 20 * L, 0, 0, L], contacts=([0.5], [3.0]))
    p = np.asarray(sc.point(seg, q, 0.5))
    phi = float(sc.heading(seg, q, 0.5))
    centre = p + 2.0 * np.array([np.cos(phi), np.sin(phi)])
    problem = sc.PlanningProblem(seg, np.asarray(sc.tip_pose(seg, q)), [(tuple(centre), 0.5)])
    return problem, forces, q


def test_a_force_with_no_contact_is_judged_invalid(floating):
    problem, forces, q = floating
    status, out = _candidate(problem, forces, q, 0.5, 3.0)
    # the candidate is a perfect model equilibrium at the target...
    assert float(out["equilibrium_residual"]) < 1e-12 and float(out["position_error"]) < 1e-12
    # ...whose force floats 1.5 L0 off the obstacle, so it is not a contact
    assert abs(float(out["contact_gap"][0]) - 1.5) < 1e-9
    assert status == sc.PlanStatus.CONTACT_INVALID


def _lambda_only_judge(problem, q, c, f_N, tol):
    """The old contact check, which the previous test must catch: repulsion lambda = F . n_out
    >= 0 and complementarity |gap lambda| small, with no gap, angle or local-minimum rule."""
    from smoothcurve.contact.shapes import nearest
    from smoothcurve.model import body as _body

    seg = problem.segment
    active = jnp.abs(f_N) > tol.contact_force * problem.contact_force_max

    def one(ci, fi):
        g, n_out, j = nearest(problem.obstacles, _body.point(seg, q, ci))
        phi = _body.heading(seg, q, ci)
        lam = fi * jnp.dot(jnp.array([jnp.sin(phi), -jnp.cos(phi)]), n_out)
        ok = (lam >= -1e-12) & (jnp.abs(g * lam) <= 1e-8 * _body.length_scale(seg))
        return ok, g, jnp.zeros(()), j

    ok, g, angle, j = jax.vmap(one)(c, f_N)
    return active, ok | ~active, g, angle, j


def test_a_lambda_only_check_would_accept_the_floating_force(floating, monkeypatch):
    """The mutation the previous test must catch, run: with the planner's contact judge
    replaced by a lambda-only one, the same candidate is SOLVED (lambda = 0 here: the force is
    normal to the backbone, n_out along its tangent), so the previous test fails on it."""
    from smoothcurve.planning import assess as assess_module

    problem, forces, q = floating
    real, _ = _candidate(problem, forces, q, 0.5, 3.0)
    assert real == sc.PlanStatus.CONTACT_INVALID
    monkeypatch.setattr(assess_module, "_judge_contacts", _lambda_only_judge)
    # a new function, so that no cached trace of the real judge is reused
    mutated = jax.jit(lambda p, s, t: assess_module.assess_candidate(p, s, t), static_argnums=2)
    status, out = _candidate(problem, forces, q, 0.5, 3.0, assess=mutated)
    assert abs(float(out["contact_gap"][0]) - 1.5) < 1e-9  # the same floating force...
    assert status == sc.PlanStatus.SOLVED  # ...accepted by the lambda-only check


# --- one test per contact-verdict rule (issue 44) -------------------------------------------
# Each candidate below is a perfect model equilibrium at its own target (the tip of q) with no
# penetration, and fails exactly one rule of _assess._judge_contacts: the verdict must be
# CONTACT_INVALID itself, not merely "not solved". Without its rule, each is SOLVED (checked
# by mutating _judge_contacts in a copy of the package, issue 44).


def _tangent(phi):
    return np.array([np.cos(phi), np.sin(phi)])


def _backbone_normal(phi):
    """The direction of a contact force f > 0 at heading phi (model.md §4)."""
    return np.array([np.sin(phi), -np.cos(phi)])


@pytest.fixture(scope="module")
def tip_contact():
    """Forces 10/30 N and a 3 N contact force at the tip (sigma = 1), in equilibrium."""
    seg = sc.Segment()
    forces = np.array([10.0, 30.0])
    L = 1.0 + forces.sum() / 300.0
    q = newton_static(seg, forces, [0.05 * 20 * L, 0, 0, L], contacts=([1.0], [3.0]))
    return seg, forces, q


def _one_circle(seg, q, centre, radius):
    return sc.PlanningProblem(seg, np.asarray(sc.tip_pose(seg, q)), [(tuple(centre), radius)])


def _perfect_but_for_the_contact(out):
    assert float(out["equilibrium_residual"]) < 1e-12 and float(out["position_error"]) < 1e-12
    assert bool(out["contact_active"][0])


def test_a_force_off_the_obstacles_normal_is_contact_invalid(tip_contact):
    """Angle rule: a circle just ahead of the tip, along its tangent. The tip touches it (gap 0)
    at a local minimum of the gap (the backbone runs away from it behind the tip; ahead, the
    sides are clipped to the tip), but the force is normal to the backbone: 90 deg to n_out."""
    seg, forces, q = tip_contact
    p, phi = np.asarray(sc.point(seg, q, 1.0)), float(sc.heading(seg, q, 1.0))
    radius = 0.1
    problem = _one_circle(seg, q, p + radius * _tangent(phi), radius)
    status, out = _candidate(problem, forces, q, 1.0, 3.0)
    _perfect_but_for_the_contact(out)
    assert abs(float(out["contact_gap"][0])) < 1e-12 and float(out["min_gap"]) > -1e-12
    assert abs(float(out["contact_angle"][0]) - np.pi / 2) < 1e-9
    assert status == sc.PlanStatus.CONTACT_INVALID


def test_a_force_just_off_its_obstacle_is_contact_invalid(floating):
    """Gap rule: a circle (r = 0.1 m, less than the backbone's radius of curvature there, so
    the gap has a local minimum) on the side the 3 N force pushes away from, tangent to the
    backbone at the force's arc but 1e-6 L0 off it: n_out is along the force (angle 0), and
    1e-6 L0 is 100 times the gap tolerance."""
    problem0, forces, q = floating
    seg = problem0.segment
    p, phi = np.asarray(sc.point(seg, q, 0.5)), float(sc.heading(seg, q, 0.5))
    radius, gap = 0.1, 1e-6 * float(seg.L0)
    # n_out = (p - centre) / |p - centre| must be sign(f) * normal for the force to push along it
    problem = _one_circle(seg, q, p - (radius + gap) * np.sign(3.0) * _backbone_normal(phi), radius)
    status, out = _candidate(problem, forces, q, 0.5, 3.0)
    _perfect_but_for_the_contact(out)
    assert abs(float(out["contact_gap"][0]) - gap) < 1e-12
    assert float(out["contact_angle"][0]) < 1e-9
    assert float(out["min_gap"]) > 0.99 * gap  # nowhere closer: no penetration
    assert status == sc.PlanStatus.CONTACT_INVALID


def test_a_contact_at_a_local_maximum_of_the_gap_is_contact_invalid(tip_contact):
    """Local-minimum rule: a circle on the force's far side, tangent to the backbone at the tip
    (gap 0, n_out along the force), whose radius exceeds the backbone's radius of curvature
    there: the backbone curves into it, so the gap is a local maximum at the contact.

    Such a contact has the obstacle's surface just inside the backbone next to it: it
    necessarily penetrates nearby (here about 6e-4 L0, over the last ~10% of the arc), and the
    default penetration check (1e-9 L0, run before the contact rules) would call it
    PENETRATION first. With the penetration tolerance loosened past that depth, only the
    local-minimum rule can catch it."""
    seg, forces, q = tip_contact
    p, phi = np.asarray(sc.point(seg, q, 1.0)), float(sc.heading(seg, q, 1.0))
    kappa = float(jax.grad(lambda s: sc.heading(seg, q, s))(1.0)) / float(q[-1])
    assert kappa > 0.5  # the tip bends towards the circle's side
    radius = 1.0 / (kappa - 0.2)  # 0.2 / m less curved than the backbone at the tip
    problem = _one_circle(seg, q, p - radius * np.sign(3.0) * _backbone_normal(phi), radius)
    loose = sc.Tolerances(penetration=2e-3)
    status, out = _candidate(problem, forces, q, 1.0, 3.0, tolerances=loose)
    _perfect_but_for_the_contact(out)
    assert abs(float(out["contact_gap"][0])) < 1e-12 and float(out["contact_angle"][0]) < 1e-9
    assert -1e-3 < float(out["min_gap"]) < -1e-4  # the penetration the loose tolerance allows
    assert status == sc.PlanStatus.CONTACT_INVALID
    # with the default tolerances the penetration check answers first
    assert _candidate(problem, forces, q, 1.0, 3.0)[0] == sc.PlanStatus.PENETRATION


def test_a_force_off_the_normal_is_judged_invalid(example_plan):
    """A real contact, with the force's arc moved along the backbone: the gap there is still
    small, but the backbone is no longer tangent, so the force is off the obstacle's normal."""
    problem, res = example_plan
    (k,) = res.contacts
    good, _ = _candidate(problem, res.forces, res.q, k.sigma, k.force)
    assert good == sc.PlanStatus.SOLVED
    for shift in (1e-4, -1e-4):
        bad, out = _candidate(problem, res.forces, res.q, k.sigma + shift, k.force)
        assert float(out["contact_angle"][0]) > 1e-5
        assert bad in (sc.PlanStatus.CONTACT_INVALID, sc.PlanStatus.NOT_IN_EQUILIBRIUM)


def test_floating_force_target_is_never_solved(floating):
    """The target needs the fake 3 N force: no start may be solved, and each must say why
    (NOT_REACHED: a true contact-free equilibrium, its force released, short of the target)."""
    problem, _, _ = floating
    seg = problem.segment
    res = sc.plan(problem, jax.random.key(0), N_STARTS, model="global")
    assert res.status == sc.PlanStatus.NOT_REACHED and res.position_error > 1e-2
    status = res.starts["status"]
    np.testing.assert_array_equal(status, np.full(N_STARTS, int(sc.PlanStatus.NOT_REACHED)))
    # each start's answer, checked independently of the planner's bookkeeping (all 16 run)
    assert not np.any(res.starts["contact_active"])  # no force left floating
    np.testing.assert_array_equal(res.starts["contact_force"], 0.0)
    target = np.asarray(problem.target)
    for q, forces in zip(res.starts["q"], res.starts["forces"], strict=True):
        r = sc.equilibrium_residual(seg, jnp.asarray(q), jnp.asarray(forces))
        assert np.max(np.abs(np.asarray(r))) < 1e-8 * float(seg.EI / seg.L0)
        np.testing.assert_allclose(q[1:3], 0.0, atol=1e-8)  # contact-free: an arc
        tip = np.asarray(sc.tip_pose(seg, jnp.asarray(q)))
        assert np.hypot(*(tip[:2] - target[:2])) > 1e-2 * float(seg.L0)  # it measured 0.044


def _perturbed_plan(res, factor=1.02):
    """The same plan with every start's forces scaled: a model solution that does not hold."""
    starts = dict(res.starts)
    starts["forces"] = starts["forces"] * factor
    return _summarise_as(dataclasses.replace(res, starts=starts), res.best)


def test_a_plan_that_fails_verification_is_not_solved(example_plan, monkeypatch, tmp_path, capsys):
    from smoothcurve.cli import main
    from smoothcurve.planning import plan as _planning

    _, good = example_plan
    assert good.status == sc.PlanStatus.SOLVED and good.verification.holds
    bad = _planning._verified([_perturbed_plan(good)], sc.Tolerances())[0]
    assert bad.status == sc.PlanStatus.VERIFICATION_FAILED
    assert not bad.verification.holds and "from the planned tip" in bad.verification.reason
    d = bad.to_dict()
    assert d["status"] == "verification_failed"
    assert d["verification"]["holds"] is False and d["verification"]["reason"]
    assert good.to_dict()["verification"]["holds"] is True

    # the CLI never exits 0 on it, and never prints "solved"
    monkeypatch.setattr(_planning, "plan", lambda *a, **k: bad)
    out = tmp_path / "r.json"
    assert main(["plan", "--example", "--starts", "4", "--json", str(out)]) == 3
    text = capsys.readouterr().out
    assert "status: verification_failed" in text and "does not hold" in text
    assert json.loads(out.read_text())["status"] == "verification_failed"


@pytest.mark.slow
def test_plan_batch_verifies_by_default():
    problem, _ = load_problem(example_path("behind_obstacle"))
    (res,) = sc.plan_batch([problem], jax.random.key(0), N_STARTS, model="global")
    assert res.verification is not None and res.verification.holds
    (unverified,) = sc.plan_batch(
        [problem], jax.random.key(0), N_STARTS, verify=False, model="global"
    )
    assert unverified.verification is None
    assert unverified.to_dict()["verification"] == {
        "holds": None,
        "reason": unverified.verification_note,
    }
    assert "not run" in unverified.summary()
    # verify_many gives what verify gives, one plan at a time
    v1 = sc.verify(res)
    (v2,) = sc.verify_many([res])
    assert v1.holds == v2.holds and abs(v1.position_difference - v2.position_difference) < 1e-12


# --- the exact non-penetration check -------------------------------------------------------


def test_small_obstacles_are_refused():
    seg = sc.Segment()
    with pytest.raises(ValueError, match="below L0/500"):
        sc.PlanningProblem(seg, [0.3, 0.7, 2.6], [((0.3, 0.4), 4e-4)])
    with pytest.raises(ValueError, match="below L0/500"):
        sc.solve_statics(seg, [0.0, 10.0], [((0.3, 0.4), 4e-4)])
    cfg = {
        "segment": {"EI": 1.0, "k_axial": 300.0, "L0": 1.0, "d": 0.05},
        "target": {"pose": [0.3, 0.75, 2.67]},
        "obstacles": [{"center": [0.22, 0.22], "radius": 4e-4}],
    }
    with pytest.raises(ConfigError, match="obstacle 0: radius"):
        parse_problem(cfg)
    # the rule scales with the arm: the same circle is fine on a 1 mm arm
    micro = sc.Segment(EI=1e-10, k_axial=30.0, L0=1e-3, d=5e-5)
    sc.PlanningProblem(micro, [3e-4, 7e-4, 2.6], [((3e-4, 1e-4), 4e-5)], force_max=6e-3)


def test_exact_check_finds_penetration_between_samples():
    """A circle that dips 1e-6 m into the backbone midway between two of the 1001 samples."""
    seg = sc.Segment()
    q = jnp.array([1.4, 0.6, -0.3, 1.1])
    radius, depth = 3e-3, 1e-6
    s_mid = 500.5 / 1000
    p = np.asarray(sc.point(seg, q, s_mid))
    phi = float(sc.heading(seg, q, s_mid))
    left = np.array([-np.sin(phi), np.cos(phi)])
    centre = p + (radius - depth) * left
    obs = sc.Obstacles.from_list([(tuple(centre), radius)])
    # the samples alone see no penetration...
    pts = np.asarray(sc.backbone(seg, q, 1001))
    assert (np.linalg.norm(pts - centre, axis=1) - radius).min() > 1e-5
    # ...an independent fine sampling (200,001 points) sees it, and so does the exact check
    fine = np.asarray(sc.backbone(seg, q, 200_001))
    truth = (np.linalg.norm(fine - centre, axis=1) - radius).min()
    assert truth < -0.9 * depth
    g, s, k = min_gap_jit(seg, q, obs, 1001)
    assert abs(float(g) - truth) < 1e-10 and abs(float(s) - s_mid) < 1e-4 and int(k) == 0


def test_exact_check_on_the_example_plan_matches_fine_sampling(example_plan):
    problem, res = example_plan
    fine = np.asarray(sc.backbone(problem.segment, res.q, 200_001))
    c, r = np.asarray(problem.obstacles.centers[0]), float(problem.obstacles.radii[0])
    truth = (np.linalg.norm(fine - c, axis=1) - r).min()
    g, _, _ = min_gap_jit(problem.segment, jnp.asarray(res.q), problem.obstacles, 1001)
    assert abs(float(g) - truth) < 1e-10
    assert float(g) >= -1e-9 * float(problem.segment.L0)


# --- scale-free verdicts -------------------------------------------------------------------


def _scaled_example(a, b):
    """The example with lengths x a and forces x b (EI x a^2 b, k_axial x b / a)."""
    base, _ = load_problem(example_path("behind_obstacle"))
    seg = sc.Segment(EI=a * a * b, k_axial=300.0 * b / a, L0=a, d=0.05 * a)
    target = np.asarray(base.target) * np.array([a, a, 1.0])
    centre = tuple(np.asarray(base.obstacles.centers[0]) * a)
    radius = float(base.obstacles.radii[0]) * a
    return sc.PlanningProblem(
        seg, target, [(centre, radius)], force_max=60.0 * b, contact_force_max=20.0 * b
    )


@pytest.fixture(scope="module")
def unscaled_plan():
    """The reference of both scalings below (each computed it identically)."""
    return sc.plan(_scaled_example(1.0, 1.0), jax.random.key(0), N_STARTS, model="global")


@pytest.mark.parametrize("a, b", [(1e-3, 1e-4), (10.0, 1e3)])
def test_scaled_examples_are_solved_and_a_2_percent_change_is_rejected(unscaled_plan, a, b):
    reference = unscaled_plan
    problem = _scaled_example(a, b)
    res = sc.plan(problem, jax.random.key(0), N_STARTS, model="global")
    assert res.status == sc.PlanStatus.SOLVED and res.verification.holds
    assert res.n_solved == reference.n_solved
    np.testing.assert_array_equal(res.starts["status"], reference.starts["status"])
    # the same plan in scaled units
    np.testing.assert_allclose(res.forces / b, reference.forces, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(res.q[:-1], reference.q[:-1], atol=1e-6)
    np.testing.assert_allclose(res.q[-1] / a, reference.q[-1], rtol=1e-9)
    (k,) = res.contacts
    assert contact_is_real(problem, res.q, k)
    # a 2% change of the actuation is rejected by the planner's check and by the statics
    forces = np.asarray(res.forces) * np.array([1.0, 1.02])
    status, out = _candidate(problem, forces, res.q, k.sigma, k.force)
    assert status != sc.PlanStatus.SOLVED
    v = sc.verify(dataclasses.replace(res, forces=forces))
    assert not v.holds and v.position_difference > 1e-3 * a
    # the statics of the plan's forces is the reference's, scaled
    sol = sc.solve_statics(problem.segment, res.forces, problem.obstacles, q0=res.q)
    ref = sc.solve_statics(reference.problem.segment, reference.forces, reference.problem.obstacles,
                           q0=reference.q)  # fmt: skip
    assert sol.status == ref.status == sc.StaticsStatus.SOLVED and sol.stable
    np.testing.assert_allclose(sol.tip_pose[:2] / a, ref.tip_pose[:2], atol=1e-6)
    np.testing.assert_allclose(sol.contacts[0][1] / b, ref.contacts[0][1], rtol=1e-5)


def test_plan_reports_its_forces_on_the_exact_rod(example_plan):
    """The example's plan on the exact elastic rod (issue 19's measurement): the n = 3 model
    misses by about 27 mm there, and the rod's contact sits near the planned one. The rod is
    checked independently in tests/test_exact_rod.py; here, that the plan carries its numbers."""
    from smoothcurve.reference import exact_rod

    problem, res = example_plan
    rod = res.verification.exact_rod
    assert rod is not None and rod["converged"]
    n1, n2 = res.forces
    direct = exact_rod(res.q[-1], 1.0, 0.05 * (n2 - n1), [((0.223671, 0.223591), 0.179477)])
    d = direct.tip_pose - np.asarray(problem.target)
    assert abs(rod["tip_deviation_m"] - np.hypot(d[0], d[1])) < 1e-12
    assert 0.02 < rod["tip_deviation_m"] < 0.035  # the model error the issue measured: 27 mm
    assert abs(rod["contacts"][0]["sigma"] - res.contacts[0].sigma) < 0.02
    assert "on an exact elastic rod the tip lands" in res.summary()
    assert res.to_dict()["verification"]["exact_rod"]["tip_deviation_m"] == rod["tip_deviation_m"]
    assert sc.verify(res).exact_rod is None  # verify() runs it only when asked
