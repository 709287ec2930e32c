"""plan_jacobian (issue 17): a solved plan's first-order prediction holds to second order."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve.contact.shapes import Obstacles
from smoothcurve.io.config import example_path, load_problem

pytestmark = pytest.mark.slow  # the whole file is in the slow tier


@pytest.fixture(scope="module")
def solved():
    problem, _ = load_problem(example_path("behind_obstacle"))
    result = sc.plan(problem, jax.random.key(0), 16, verify=False, model="global")
    assert result.status == sc.PlanStatus.SOLVED and len(result.contacts) == 1
    return result


@pytest.fixture(scope="module")
def jacobians(solved):
    return {wrt: sc.plan_jacobian(solved, wrt) for wrt in ("target", "obstacles", "segment")}


@jax.jit
def _residuals(seg, center, radius, forces, q, s, f):
    """The equilibrium, length, gap and tangency residuals and the tip pose of (forces, q) with
    one contact (s, f) on the circle (center, radius), in one compiled program for every test
    here (run eagerly, each of their operations compiled a program of its own)."""
    r = sc.equilibrium_residual(seg, q, forces, contacts=(jnp.atleast_1d(s), jnp.atleast_1d(f)))
    length = q[-1] - seg.L0 - jnp.sum(forces) / seg.k_axial

    def gap(t):
        return jnp.linalg.norm(sc.point(seg, q, t) - center) - radius

    return jnp.max(jnp.abs(r)), length, gap(s), jax.grad(gap)(s), sc.tip_pose(seg, q)


def _violation(seg, obstacles, target, forces, q, s, f):
    """How far a predicted plan is from an equilibrium on its obstacle whose tip is at
    ``target``: (max |equilibrium, length, gap, tangency residual|, |tip - target|)."""
    as_float = lambda v: jnp.asarray(v, dtype=float)  # noqa: E731  (one signature for all)
    seg = jax.tree.map(as_float, seg)
    circle = (np.asarray(obstacles.centers)[0], np.asarray(obstacles.radii)[0])
    args = map(as_float, (*circle, forces, q, s, f))
    r_max, length, gap, tangency, tip = _residuals(seg, *args)
    physics = max(float(r_max), abs(float(length)), abs(float(gap)))
    physics = max(physics, abs(float(tangency)))
    return physics, float(np.linalg.norm(np.asarray(tip) - np.asarray(target)))


def _predicted(solved, jac, delta):
    (contact,) = solved.contacts
    return (
        np.asarray(solved.forces) + jac["forces"] @ delta,
        np.asarray(solved.q) + jac["q"] @ delta,
        contact.s + float(jac["contact_sigma"][0] @ delta),
        contact.force + float(jac["contact_force"][0] @ delta),
    )


def test_shapes_of_the_derivatives(jacobians):
    assert jacobians["target"]["forces"].shape == (2, 3)
    assert jacobians["target"]["q"].shape == (4, 3)
    assert jacobians["target"]["contact_sigma"].shape == (1, 3)
    assert jacobians["obstacles"]["contact_force"].shape == (1, 3)
    assert jacobians["segment"]["q"].shape == (4, 4)


def test_a_moved_target_is_reached_to_second_order(solved, jacobians):
    """One module reaches a surface of tip poses with its contact held: the tip follows the
    target's step projected on it (T is a projection), to second order in the step."""
    T = jacobians["target"]["tip_pose"]
    assert np.max(np.abs(T @ T - T)) < 1e-3  # a projection, up to the force-effort weight R
    assert np.linalg.matrix_rank(T, tol=1e-3) == 2
    seg, obs = solved.problem.segment, solved.problem.obstacles
    direction = T @ np.array([0.6, -0.5, 0.3])
    errors = []
    for h in (2e-3, 1e-3):
        delta = h * direction / np.linalg.norm(direction)
        # the plan's own tip misses its target by the weight R's share (~3e-6): the tip must
        # move by delta
        target = np.asarray(solved.tip_pose) + delta
        pred = _predicted(solved, jacobians["target"], delta)
        errors.append(_violation(seg, obs, target, *pred))
    for (p1, t1), (p2, t2) in zip(errors[:-1], errors[1:], strict=True):
        assert p2 < 1e-5 and t2 < 1e-5
        assert p1 / p2 > 3.0 and t1 / t2 > 3.0  # second order: halving h quarters them
    plain = _violation(seg, obs, np.asarray(solved.tip_pose) + delta, *_predicted(
        solved, {k: 0 * v for k, v in jacobians["target"].items()}, delta))  # fmt: skip
    assert plain[1] > 50 * errors[-1][1]  # without the derivative the tip misses by O(h)


@pytest.mark.parametrize("wrt", ["obstacles", "segment"])
def test_moved_obstacle_or_module_keeps_the_equilibrium_to_second_order(solved, jacobians, wrt):
    problem = solved.problem
    seg, obs = problem.segment, problem.obstacles
    base = (
        np.array([*np.asarray(obs.centers[0]), float(obs.radii[0])])
        if wrt == "obstacles"
        else np.array([seg.EI, seg.k_axial, seg.L0, seg.d])
    )
    step = np.array([0.5, -0.7, 0.4]) if wrt == "obstacles" else np.array([0.5, -0.7, 0.3, 0.2])
    violations = []
    for h in (2e-3, 1e-3):
        delta = h * step * np.abs(base)
        p = base + delta
        if wrt == "obstacles":
            seg_d, obs_d = seg, Obstacles(jnp.asarray([p[:2]]), jnp.asarray([p[2]]))
        else:
            seg_d, obs_d = sc.Segment(EI=p[0], k_axial=p[1], L0=p[2], d=p[3]), obs
        pred = _predicted(solved, jacobians[wrt], delta)
        violations.append(_violation(seg_d, obs_d, problem.target, *pred)[0])
    assert violations[1] < 1e-5 and violations[0] / violations[1] > 3.0


def test_bad_requests_are_refused(solved):
    with pytest.raises(ValueError, match="wrt must be one of"):
        sc.plan_jacobian(solved, "weights")
    import dataclasses

    bent = dataclasses.replace(solved, forces=np.asarray(solved.forces) * 1.01)
    with pytest.raises(ValueError, match="not an equilibrium"):
        sc.plan_jacobian(bent, "target")
    unsolved = dataclasses.replace(solved, status=sc.PlanStatus.NOT_REACHED)
    with pytest.raises(ValueError, match="needs a solved plan"):
        sc.plan_jacobian(unsolved, "target")


def test_an_arm_follows_a_moved_target_in_every_direction_to_second_order():
    """Three modules (six actuators) reach a neighbourhood of the target: the tip follows any
    small step of the target, and the predicted plan stays an equilibrium on its contact."""
    problem, _ = load_problem(example_path("three_modules"))
    result = sc.plan(problem, jax.random.key(0), 16, verify=False, model="global")
    assert result.status == sc.PlanStatus.SOLVED and len(result.contacts) == 1
    jac = sc.plan_jacobian(result, "target")
    assert jac["forces"].shape == (3, 2, 3) and jac["q"].shape == (3, 4, 3)
    np.testing.assert_allclose(jac["tip_pose"], np.eye(3), atol=1e-3)
    arm = problem.segment
    step = np.array([0.6, -0.5, 0.3]) / np.linalg.norm([0.6, -0.5, 0.3])
    out = []
    for h in (2e-3, 1e-3):
        delta = h * step
        forces = np.asarray(result.forces) + jac["forces"] @ delta
        Q = np.asarray(result.q) + jac["q"] @ delta
        s = np.array([c.s for c in result.contacts]) + jac["contact_sigma"] @ delta
        f = np.array([c.force for c in result.contacts]) + jac["contact_force"] @ delta
        r = np.asarray(sc.equilibrium_residual(arm, Q, forces, contacts=(s, f)))
        tip = np.asarray(sc.tip_pose(arm, Q))
        out.append((np.max(np.abs(r)), np.linalg.norm(tip - np.asarray(result.tip_pose) - delta)))
    (r1, t1), (r2, t2) = out
    assert r2 < 1e-4 and t2 < 1e-5
    assert r1 / r2 > 3.0 and t1 / t2 > 3.0
