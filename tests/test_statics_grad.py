"""Differentiable statics (issue 17): implicit derivatives of solve_statics against central
finite differences of re-solved statics, check_grads, vmap, and the tip compliance."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

import smoothcurve as sc
from smoothcurve.contact.shapes import Obstacles

SEG = sc.Segment()
FORCES = jnp.array([0.164, 51.444])  # the built-in example: leans on its obstacle
OBSTACLE = Obstacles(jnp.array([[0.223671, 0.223591]]), jnp.array([0.179477]))
FREE_FORCES = jnp.array([2.0, 30.0])
FAR = Obstacles(jnp.array([[2.0, -2.0]]), jnp.array([0.3]))  # never touched


def _outputs(sol):
    """The differentiable outputs compared: the tip pose, q and the contact force."""
    return jnp.concatenate([sol.tip_pose, jnp.ravel(sol.q), sol.contact_force])


def _central(fn, x, h):
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = h
        cols.append((np.asarray(fn(x + e)) - np.asarray(fn(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


def _close(jac, fd, rel=1e-6):
    scale = max(np.max(np.abs(fd)), 1e-12)
    np.testing.assert_allclose(jac, fd, rtol=0, atol=rel * scale)


@pytest.fixture(scope="module")
def leaning():
    sol = sc.solve_statics(SEG, FORCES, OBSTACLE)
    assert sol.status == sc.StaticsStatus.SOLVED and len(sol.contacts) == 1
    assert not sol.near_active_set_change
    return sol


def _resolve(forces=FORCES, obstacles=OBSTACLE, seg=SEG, loads=None, q0=None):
    return sc.solve_statics(seg, forces, obstacles, loads=loads, q0=q0)


@pytest.mark.slow
@pytest.mark.parametrize("contact", [True, False])
def test_force_jacobians_match_finite_differences(contact, leaning):
    forces, obs = (FORCES, OBSTACLE) if contact else (FREE_FORCES, FAR)
    q0 = leaning.q if contact else None

    def out(F):
        sol = _resolve(forces=F, obstacles=obs, q0=q0)
        return _outputs(sol)

    fd = _central(lambda F: out(jnp.asarray(F)), forces, 1e-5)
    fwd = np.asarray(jax.jacfwd(out)(forces))
    rev = np.asarray(jax.jacrev(out)(forces))
    _close(fwd, fd)
    _close(rev, fd)
    assert np.max(np.abs(fd)) > 1e-3  # the outputs do move


@pytest.mark.slow
def test_obstacle_jacobians_match_finite_differences(leaning):
    def out(p):  # p = [cx, cy, r]
        obs = Obstacles(p[None, :2], p[2:])
        return _outputs(_resolve(obstacles=obs, q0=leaning.q))

    p0 = jnp.array([0.223671, 0.223591, 0.179477])
    fd = _central(lambda p: out(jnp.asarray(p)), p0, 1e-6)
    _close(np.asarray(jax.jacfwd(out)(p0)), fd)
    _close(np.asarray(jax.jacrev(out)(p0)), fd)


@pytest.mark.slow
def test_jacobians_for_a_box_match_finite_differences_in_both_modes():
    """The polygon kernel (a box's face) in forward and reverse mode: its largest edge-line
    distance is picked by index, since jnp.max's derivative rule gave NaN in reverse mode."""
    box = sc.Obstacles.from_list([sc.Box((0.45, 0.3), (0.2, 0.3), angle=0.2, rounding=0.01)])
    sol = sc.solve_statics(SEG, FORCES, box)
    assert sol.status == sc.StaticsStatus.SOLVED and len(sol.contacts) == 1

    def out(p):  # p = [cx, cy, rounding]
        obs = dataclasses.replace(box, centers=p[None, :2], radii=p[2:])
        return _outputs(_resolve(obstacles=obs, q0=sol.q))

    p0 = jnp.array([0.45, 0.3, 0.01])
    fd = _central(lambda p: out(jnp.asarray(p)), p0, 1e-6)
    _close(np.asarray(jax.jacfwd(out)(p0)), fd)
    _close(np.asarray(jax.jacrev(out)(p0)), fd)
    assert np.max(np.abs(fd)) > 1e-2  # the box moves the shape


@pytest.mark.slow
@pytest.mark.parametrize("contact", [True, False])
def test_module_parameter_jacobians_match_finite_differences(contact, leaning):
    forces, obs = (FORCES, OBSTACLE) if contact else (FREE_FORCES, FAR)

    def out(v):  # v = [EI, k_axial, L0, d]
        seg = sc.Segment(EI=v[0], k_axial=v[1], L0=v[2], d=v[3])
        return _outputs(_resolve(forces=forces, obstacles=obs, seg=seg, q0=leaning.q))

    v0 = jnp.array([1.0, 300.0, 1.0, 0.05])
    fd = np.stack([_central(lambda v: out(jnp.asarray(v)), v0, 1e-6 * float(x))[:, i]
                   for i, x in enumerate(np.asarray(v0))], axis=1)  # fmt: skip
    _close(np.asarray(jax.jacfwd(out)(v0)), fd)
    _close(np.asarray(jax.jacrev(out)(v0)), fd)


@pytest.mark.slow
def test_load_gradient_matches_finite_differences(leaning):
    def tip_x(P):  # a dead load P [N] at sigma = 0.8, straight down
        sol = _resolve(loads=(jnp.array([0.8]), jnp.array([[0.0, -P]])), q0=leaning.q)
        return sol.tip_pose[0]

    g = float(jax.grad(tip_x)(0.5))
    fd = (float(tip_x(0.5 + 1e-5)) - float(tip_x(0.5 - 1e-5))) / 2e-5
    assert abs(g - fd) <= 1e-6 * abs(fd) and abs(fd) > 1e-3


@pytest.mark.slow
def test_check_grads_both_modes(leaning):
    def tip(F):
        return _resolve(forces=F, q0=leaning.q).tip_pose

    check_grads(tip, (FORCES,), order=1, modes=["fwd", "rev"], eps=1e-4, atol=1e-5, rtol=1e-5)


@pytest.mark.slow
def test_vmap_of_gradients_equals_a_loop(leaning):
    def heading(F):
        return _resolve(forces=F, q0=leaning.q).tip_pose[2]

    batch = FORCES + jnp.array([[0.0, 0.0], [0.1, -0.2], [0.0, 0.3]])
    looped = np.stack([np.asarray(jax.grad(heading)(f)) for f in batch])
    mapped = np.asarray(jax.vmap(jax.grad(heading))(batch))
    np.testing.assert_allclose(mapped, looped, rtol=0, atol=1e-10)


@pytest.mark.slow
def test_jit_returns_the_solution_and_traced_values_are_not_refused(leaning):
    sol = jax.jit(lambda F: _resolve(forces=F, q0=leaning.q))(FORCES)
    assert int(sol.status_code) == 0
    np.testing.assert_allclose(np.asarray(sol.tip_pose), leaning.tip_pose, atol=1e-10)
    # a negative force is refused when concrete, but only reported when traced
    with pytest.raises(ValueError, match=">= 0"):
        _resolve(forces=jnp.array([-1.0, 10.0]))
    with pytest.raises(TypeError, match="concrete"):
        jax.jit(lambda F: _resolve(forces=F).reason)(FORCES)


@pytest.mark.slow
def test_traced_stiffness_gradient_of_a_free_arc_is_the_closed_form():
    """Free arc: heading t = M_a L / EI, so dt/dEI = -t / EI (with L fixed by the forces)."""
    F = FREE_FORCES

    def heading(EI):
        return sc.solve_statics(sc.Segment(EI=EI), F).tip_pose[2]

    L = 1.0 + float(F.sum()) / 300.0
    t = 0.05 * float(F[1] - F[0]) * L / 2.0
    assert abs(float(heading(2.0)) - t) < 1e-10
    assert abs(float(jax.grad(heading)(2.0)) + t / 2.0) < 1e-9


@pytest.mark.slow
def test_near_active_set_change_is_flagged():
    """A circle placed to just graze the free arc: touched with (almost) no force."""
    sol = sc.solve_statics(SEG, FREE_FORCES)
    L = float(sol.q[-1])
    t = float(sol.tip_pose[2])
    R = L / t  # the arc's radius, centred at (0, R)
    r = 0.1
    mid = np.array([R * np.sin(t / 2), R - R * np.cos(t / 2)])
    outward = (mid - np.array([0.0, R])) / R  # away from the arc's centre
    for gap, near in ((1e-8, True), (1e-2, False)):
        centre = mid + outward * (r + gap)
        grazed = sc.solve_statics(SEG, FREE_FORCES, [(centre, r)])
        assert grazed.status == sc.StaticsStatus.SOLVED
        assert bool(grazed.near_active_set_change) is near


# --- compliance -------------------------------------------------------------------------------


def _fd_compliance(seg, forces, obstacles, q0, h=1e-5):
    """Central differences of re-solved statics: a tip force (Fx, Fy) as a dead load at the tip,
    a tip moment as an actuator couple (N_a2 - N_a1 changed, N_a1 + N_a2 kept: one module)."""
    cols = []
    for i in range(3):
        tips = []
        for sgn in (1.0, -1.0):
            load = np.zeros(2)
            F = np.asarray(forces, dtype=float).copy()
            if i < 2:
                load[i] = sgn * h
            else:
                F += sgn * h / (2 * seg.d) * np.array([-1.0, 1.0])
            sol = sc.solve_statics(seg, F, obstacles, loads=([1.0], [load]), q0=q0)
            tips.append(np.asarray(sol.tip_pose))
        cols.append((tips[0] - tips[1]) / (2 * h))
    return np.stack(cols, axis=1)


def test_compliance_of_a_free_arc_matches_the_closed_form_moment_column():
    sol = sc.solve_statics(SEG, FREE_FORCES)
    C = sc.compliance(SEG, sol.q, FREE_FORCES, model="global")
    L, t = float(sol.q[-1]), float(sol.tip_pose[2])
    # an arc under a tip moment stays an arc: heading t = M L / EI, tip (L sin t/t, L(1-cos t)/t)
    dt = L / SEG.EI
    dx = L * (t * np.cos(t) - np.sin(t)) / t**2 * dt
    dy = L * (t * np.sin(t) - (1 - np.cos(t))) / t**2 * dt
    np.testing.assert_allclose(C[:, 2], [dx, dy, dt], rtol=1e-9, atol=1e-12)
    fd = _fd_compliance(SEG, FREE_FORCES, (), sol.q)
    _close(C, fd)


@pytest.mark.slow
def test_compliance_in_contact_matches_finite_differences_and_is_stiffer(leaning):
    C = sc.compliance(SEG, leaning.q, FORCES, OBSTACLE, model="global")
    fd = _fd_compliance(SEG, FORCES, OBSTACLE, leaning.q)
    _close(C, fd)
    free = sc.solve_statics(SEG, FORCES)  # the same forces with the obstacle taken away
    assert np.linalg.norm(C) < np.linalg.norm(sc.compliance(SEG, free.q, FORCES, model="global"))
    # conservative loads, contacts held: the compliance of work-conjugate pairs is symmetric
    np.testing.assert_allclose(C, C.T, rtol=0, atol=1e-9 * np.abs(C).max())


@pytest.mark.slow
def test_compliance_of_an_arm_matches_finite_differences_of_tip_forces():
    arm = sc.Arm.uniform(sc.Segment(L0=1.0 / 3, k_axial=900.0), 3)
    forces = np.array([[0.0, 10.0], [5.0, 0.0], [0.0, 20.0]])
    sol = sc.solve_statics(arm, forces)
    C = sc.compliance(arm, sol.q, forces, model="global")
    h = 1e-5
    for i in range(2):
        load = np.zeros(2)
        load[i] = h
        up = sc.solve_statics(arm, forces, loads=([3.0], [load]), q0=sol.q).tip_pose
        down = sc.solve_statics(arm, forces, loads=([3.0], [-load]), q0=sol.q).tip_pose
        _close(C[:, i], (np.asarray(up) - np.asarray(down)) / (2 * h))


@pytest.mark.parametrize("model", ["global", "contact-adapted"])
def test_compliance_of_the_straight_rod_is_the_cantilevers(model):
    # no actuation: the rod is straight, and a clamped inextensible cantilever of length L
    # deflects by F L^3/(3 EI) and M L^2/(2 EI), and turns by F L^2/(2 EI) and M L/EI
    zero = jnp.zeros(2)
    sol = sc.solve_statics(SEG, zero)
    L, EI = float(sol.q[-1]), float(SEG.EI)
    expected = np.array(
        [[0.0, 0.0, 0.0], [0.0, L**3 / (3 * EI), L**2 / (2 * EI)], [0.0, L**2 / (2 * EI), L / EI]]
    )
    C = sc.compliance(SEG, sol.q, zero, model=model)
    np.testing.assert_allclose(C, expected, rtol=0, atol=1e-12 * np.abs(expected).max())


@pytest.mark.slow
def test_adapted_compliance_in_contact_is_the_exact_rods(leaning):
    """The default (contact-adapted) compliance of the example leaning on its obstacle against
    central differences of the exact rod under a dead tip force; the global model's is off by
    several per cent there."""
    from smoothcurve.reference import exact_rod

    C = sc.compliance(SEG, leaning.q, FORCES, OBSTACLE)
    L = float(leaning.q[-1])
    couple = float(SEG.d) * float(FORCES[1] - FORCES[0])
    circle = [(np.asarray(OBSTACLE.centers[0]), float(OBSTACLE.radii[0]))]
    base = exact_rod(L, float(SEG.EI), couple, obstacles=circle)
    h, cols = 1e-3, []
    for i in range(2):
        tips = []
        for sgn in (1.0, -1.0):
            load = np.zeros(2)
            load[i] = sgn * h
            rod = exact_rod(L, float(SEG.EI), couple, circle, loads=[(L, load)], guess=base)
            tips.append(np.asarray(rod.tip_pose))
        cols.append((tips[0] - tips[1]) / (2 * h))
    fd = np.stack(cols, axis=1)
    scale = np.abs(fd).max()
    np.testing.assert_allclose(C[:, :2], fd, rtol=0, atol=2e-5 * scale)  # measured 3.2e-6
    C_global = sc.compliance(SEG, leaning.q, FORCES, OBSTACLE, model="global")
    assert np.abs(C_global[:, :2] - fd).max() > 1e-2 * scale  # measured 4.5e-2
    np.testing.assert_allclose(C, C.T, rtol=0, atol=1e-5 * np.abs(C).max())  # measured 8.5e-7


def test_adapted_compliance_refuses_loads():
    sol = sc.solve_statics(SEG, FREE_FORCES)
    with pytest.raises(ValueError, match="model='global'"):
        sc.compliance(SEG, sol.q, FREE_FORCES, loads=([1.0], [[0.0, 0.1]]))


def test_compliance_refuses_a_shape_that_is_not_an_equilibrium():
    sol = sc.solve_statics(SEG, FREE_FORCES)
    with pytest.raises(ValueError, match="not an equilibrium"):
        sc.compliance(SEG, np.asarray(sol.q) + np.array([0.3, 0.0, 0.0, 0.0]), FREE_FORCES)
