"""plan_jacobian (issue 17): a solved plan's first-order prediction holds to second order."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve.contact.shapes import Obstacles
from smoothcurve.io.config import example_path, load_problem
from smoothcurve.model import body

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
    with pytest.raises(ValueError, match="start is for contact-adapted plans"):
        sc.plan_jacobian(solved, "target", start="plan")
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


# --- contact-adapted plans (issue 46): the Jacobian against finite differences of re-plans ---

ADAPTED_STEP = 1e-6  # central-difference step, relative to each parameter's scale
ADAPTED_RTOL = 1e-5
# a derivative below this, in scaled units (below), is "none": the tip of a plan stays on its
# target when an obstacle or a module moves, up to the proximal term (~1e-7 L0 per L0), which
# central differences of float64 re-plans resolve only to ~1e-3 of itself
ADAPTED_FLOOR = 1e-3
CHECKED = ("forces", "tip_pose", "contact_sigma", "contact_force")


@pytest.fixture(scope="module", params=["on_the_rod", "three_modules"])
def adapted(request):
    """A contact-adapted plan, its Jacobians, and re-plans of perturbed problems from the
    global start the plan was solved from: the planner's own refinement of that start
    (``refine_starts``, the start in every row so that its compiled program serves)."""
    from smoothcurve.contact import adapted as _adapted

    problem, _ = load_problem(example_path(request.param))
    result = sc.plan(problem, jax.random.key(0), 16, verify=False)
    assert result.model == "contact-adapted" and result.status == sc.PlanStatus.SOLVED
    assert len(result.contacts) == 1
    keys = ("forces", "q", "contact_sigma", "contact_force", "contact_active", "contact_obstacle")
    k, n = result.best, result.n_starts
    start = {key: np.repeat(np.asarray(result.starts[key])[k : k + 1], n, axis=0) for key in keys}

    def replan(p):
        ref = _adapted.refined_of(_adapted.refine_starts(p, start), 0)
        assert ref.residual < 1e-12 and ref.in_bounds
        return {
            "forces": ref.forces if body.is_arm(p.segment) else ref.forces[0],
            "tip_pose": ref.tip_pose,
            "contact_sigma": ref.contact_sigma,
            "contact_force": ref.contact_force,
        }

    base = replan(problem)
    np.testing.assert_allclose(base["forces"], result.forces, rtol=0, atol=1e-9)
    jacobians = {wrt: sc.plan_jacobian(result, wrt) for wrt in ("target", "obstacles", "segment")}
    return result, jacobians, replan


def _perturbed(problem, wrt, i, step):
    """``problem`` with parameter i of ``wrt`` (plan_jacobian's order) moved by ``step``."""
    import dataclasses

    if wrt == "target":
        target = np.array(problem.target, float)
        target[i] += step
        return dataclasses.replace(problem, target=target)
    if wrt == "obstacles":
        obs = problem.obstacles
        centers, radii = np.array(obs.centers, float), np.array(obs.radii, float)
        if i % 3 < 2:
            centers[i // 3, i % 3] += step
        else:
            radii[i // 3] += step
        obstacles = dataclasses.replace(obs, centers=jnp.asarray(centers), radii=jnp.asarray(radii))
        return dataclasses.replace(problem, obstacles=obstacles)
    seg = problem.segment
    name = ("EI", "k_axial", "L0", "d")[i % 4]
    value = np.array(getattr(seg, name), float)
    if value.ndim:
        value[i // 4] += step
    else:
        value = float(value) + step
    return dataclasses.replace(problem, segment=seg.replace(**{name: value}))


def _scales(problem, wrt):
    """Each parameter's scale (its step is ADAPTED_STEP of it) and each output's: lengths in
    L0 (the body's), forces in their bounds, a module's EI, k_axial, L0, d in their values."""
    L0 = float(body.length_scale(problem.segment))
    if wrt == "target":
        params = np.array([L0, L0, 1.0])
    elif wrt == "obstacles":
        params = np.full(3 * problem.obstacles.count, L0)
    else:
        seg = problem.segment
        names = ("EI", "k_axial", "L0", "d")
        params = np.stack([np.ravel(np.asarray(getattr(seg, k), float)) for k in names], 1)
        params = params.ravel()
    outputs = {
        "forces": float(np.max(problem.force_max)),
        "tip_pose": np.array([L0, L0, 1.0])[:, None],
        "contact_sigma": 1.0,
        "contact_force": float(problem.contact_force_max),
    }
    return params, outputs


def _adapted_errors(result, jac, replan, wrt):
    """Per output, max |J - central difference| / max(max |J|, ADAPTED_FLOOR), both scaled
    (:func:`_scales`), and the scaled largest |J|."""
    problem = result.problem
    params, outputs = _scales(problem, wrt)
    columns = []
    for i, scale in enumerate(params):
        h = ADAPTED_STEP * scale
        plus, minus = (replan(_perturbed(problem, wrt, i, s)) for s in (h, -h))
        columns.append({k: (plus[k] - minus[k]) / (2 * h) for k in CHECKED})
    errors = {}
    for k in CHECKED:
        fd = np.stack([c[k] for c in columns], axis=-1) * params / outputs[k]
        J = np.asarray(jac[k]) * params / outputs[k]
        size = float(np.max(np.abs(J)))
        errors[k] = (float(np.max(np.abs(J - fd))) / max(size, ADAPTED_FLOOR), size)
    return errors


@pytest.mark.parametrize("wrt", ["target", "obstacles", "segment"])
def test_adapted_plan_jacobian_follows_replans(adapted, wrt):
    """The implicit derivative of the contact-adapted plan agrees with central differences of
    re-plans (refine_plan from the plan's global start, perturbed problem) to 1e-5 relative."""
    result, jacobians, replan = adapted
    errors = _adapted_errors(result, jacobians[wrt], replan, wrt)
    print(wrt, {k: f"{e:.1e} (|J| {s:.1e})" for k, (e, s) in errors.items()})
    for k, (err, _) in errors.items():
        assert err < ADAPTED_RTOL, (k, err)
    assert errors["forces"][1] > ADAPTED_FLOOR  # the forces always answer


def test_adapted_plan_jacobian_shapes_and_keys(adapted):
    result, jacobians, _ = adapted
    arm = body.is_arm(result.problem.segment)
    P, n = result.pieces.alpha.shape
    for wrt, k in (("target", 3), ("obstacles", 3), ("segment", 4 * (3 if arm else 1))):
        jac = jacobians[wrt]
        assert "q" not in jac  # no global q in the contact-adapted model
        assert jac["forces"].shape == ((3, 2, k) if arm else (2, k))
        assert jac["tip_pose"].shape == (3, k)
        assert jac["contact_sigma"].shape == jac["contact_force"].shape == (1, k)
        assert jac["pieces_alpha"].shape == (P, n, k)
        assert jac["pieces_length"].shape == (P, k)
        assert jac["pieces_sigma"].shape == (P, 2, k)
    if not arm:  # one module: its tips form a surface, the target's step is projected on it
        T = jacobians["target"]["tip_pose"]
        assert np.linalg.matrix_rank(T, tol=1e-3) == 2
    else:  # an arm follows the target in every direction
        np.testing.assert_allclose(jacobians["target"]["tip_pose"], np.eye(3), atol=1e-4)


def test_adapted_arm_jacobian_from_the_plan_follows_warm_replans(adapted):
    """start="plan": the derivative of re-plans warm from the plan itself (a Replanner's,
    ``resolve``). An arm is redundant, so the start the proximal term pulls towards moves
    its derivative at first order: each start's Jacobian follows its own re-plans only."""
    from smoothcurve.contact import adapted as _adapted

    result, jacobians, _ = adapted
    problem = result.problem
    if not body.is_arm(problem.segment):
        pytest.skip("one module: its two forces leave no redundancy for the start to choose")
    runs, k = result.adapted_starts, result.best
    M = problem.segment.M
    fmax = np.broadcast_to(np.asarray(problem.force_max, float), (M,))
    fcmax = np.asarray(problem.contact_force_max, float)
    weights = np.asarray(problem.weights.Q, float)
    modules, x, idx = _adapted.layout(runs["modules"][k]), runs["x"][k], runs["obstacle"][k]

    def forces(target):
        y, res, in_bounds = _adapted.resolve(
            problem.segment, modules, x, problem.obstacles, idx, target, weights, fmax, fcmax
        )
        assert res < 1e-12 and in_bounds
        return y[: 2 * M].reshape(M, 2) * fmax[:, None]

    L0 = float(body.length_scale(problem.segment))
    scale = np.array([L0, L0, 1.0])
    fd = []
    for i in range(3):
        step = np.zeros(3)
        step[i] = ADAPTED_STEP * scale[i]
        target = np.asarray(problem.target)
        fd.append((forces(target + step) - forces(target - step)) / (2 * step[i]))
    fd = np.stack(fd, axis=-1) * scale
    warm = sc.plan_jacobian(result, "target", start="plan")["forces"] * scale
    cold = jacobians["target"]["forces"] * scale
    size = np.max(np.abs(fd))
    assert np.max(np.abs(warm - fd)) / size < ADAPTED_RTOL
    assert np.max(np.abs(cold - fd)) / size > 100 * ADAPTED_RTOL  # the start matters here


def test_adapted_bad_requests_are_refused(adapted):
    result, _, _ = adapted
    with pytest.raises(ValueError, match="start must be one of"):
        sc.plan_jacobian(result, "target", start="nearest")
    import dataclasses

    warm = dataclasses.replace(result, adapted_starts=None)  # as a Replanner's warm answer
    with pytest.raises(ValueError, match="holds no global start"):
        sc.plan_jacobian(warm, "target", start="global")
    far = dict(result.adapted_starts)
    far["x"] = np.array(far["x"])
    far["x"][result.best, 0] += 1e-3  # an actuator force off the plan
    with pytest.raises(ValueError, match="not a converged plan"):
        sc.plan_jacobian(dataclasses.replace(result, adapted_starts=far), "target")
