"""Arms of M modules (issue 12, model.md §8): closed forms, the one-module case, the chain rule,
the exact rod under a dead tip load and in contact, and the arm's statics and planner."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve._core.jit import jit as package_jit
from smoothcurve._core.jit import quick
from smoothcurve.model import chain as _chain
from smoothcurve.reference import exact_rod


def _random_arm(rng, M, n_modes=3):
    segs = [
        sc.Segment(
            EI=rng.uniform(0.5, 2.0),
            k_axial=rng.uniform(200, 400),
            L0=rng.uniform(0.2, 0.5),
            d=rng.uniform(0.03, 0.06),
            n_modes=n_modes,
        )
        for _ in range(M)
    ]
    return sc.Arm.from_segments(segs)


def _arcs(arm, forces):
    """Each module's closed-form arc: (L (M,), t (M,)) and the composed tip pose (exact)."""
    EI, k, L0, d = (np.asarray(getattr(arm, f)) for f in ("EI", "k_axial", "L0", "d"))
    L = L0 + forces.sum(axis=1) / k
    t = d * (forces[:, 1] - forces[:, 0]) * L / EI
    tip, theta = 0j, 0.0
    for Lj, tj in zip(L, t, strict=True):
        tip += np.exp(1j * theta) * Lj * (np.sin(tj) + 1j * (1 - np.cos(tj))) / tj
        theta += tj
    return L, t, np.array([tip.real, tip.imag, theta])


@pytest.mark.parametrize("M", [1, 2, 3, 4])
def test_unloaded_modules_are_arcs_and_compose(M):
    rng = np.random.default_rng(M)
    arm = _random_arm(rng, M)
    for _ in range(3):
        forces = rng.uniform(0.0, 40.0, (M, 2))
        L, t, tip = _arcs(arm, forces)
        Q = np.zeros((M, 4))
        Q[:, 0], Q[:, -1] = t, L
        assert np.max(np.abs(sc.equilibrium_residual(arm, Q, forces))) < 1e-13
        assert np.max(np.abs(sc.length_residual(arm, Q, forces))) < 1e-14
        np.testing.assert_allclose(sc.tip_pose(arm, Q), tip, atol=1e-12)
        if M == 2:  # the statics finds the same arcs from the straight arm (one compile)
            sol = sc.solve_statics(arm, forces)
            assert sol.status == sc.StaticsStatus.SOLVED and sol.stable
            np.testing.assert_allclose(sol.tip_pose, tip, atol=1e-12)


@pytest.mark.slow
def test_identical_modules_with_equal_moments_form_one_arc():
    seg = sc.Segment(L0=0.25)
    arm = sc.Arm.uniform(seg, 4)
    forces = np.tile([5.0, 25.0], (4, 1))
    sol = sc.solve_statics(arm, forces)
    whole = sc.Segment(L0=1.0, k_axial=seg.k_axial / 4)  # four springs in series
    one = sc.solve_statics(whole, forces[0])
    np.testing.assert_allclose(sol.tip_pose, one.tip_pose, atol=1e-12)
    s = np.linspace(0.0, 4.0, 41)
    kappa = sc.curvature(arm, sol.q, s)
    np.testing.assert_allclose(kappa, kappa[0], rtol=1e-12)


def test_one_module_arm_agrees_with_the_segment():
    rng = np.random.default_rng(7)
    seg = sc.Segment(EI=1.3, k_axial=250.0, L0=0.8, d=0.045)
    arm = sc.Arm.from_segments([seg])
    q = np.r_[rng.uniform(-2, 2, 3), 0.85]
    Q = q[None]
    forces = np.array([3.0, 17.0])
    contacts = (np.array([0.4, 0.7]), np.array([2.0, -1.5]))
    loads = (np.array([0.9]), np.array([[0.3, -1.2]]))
    for s in (0.0, 0.37, 1.0):
        np.testing.assert_allclose(sc.point(arm, Q, s), sc.point(seg, q, s), atol=1e-14)
        np.testing.assert_allclose(sc.heading(arm, Q, s), sc.heading(seg, q, s), atol=1e-14)
        np.testing.assert_allclose(
            sc.point_jacobian(arm, Q, s), sc.point_jacobian(seg, q, s), atol=1e-14
        )
    np.testing.assert_allclose(sc.tip_pose(arm, Q), sc.tip_pose(seg, q), atol=1e-14)
    np.testing.assert_allclose(sc.tip_jacobian(arm, Q), sc.tip_jacobian(seg, q), atol=1e-14)
    np.testing.assert_allclose(sc.potential_energy(arm, Q), sc.potential_energy(seg, q), 1e-14)
    np.testing.assert_allclose(
        sc.equilibrium_residual(arm, Q, forces[None], contacts, loads)[0],
        sc.equilibrium_residual(seg, q, forces, contacts, loads),
        atol=1e-13,
    )
    a = sc.solve_statics(arm, forces[None])
    b = sc.solve_statics(seg, forces)
    assert a.status == b.status == sc.StaticsStatus.SOLVED
    np.testing.assert_allclose(a.q[0], b.q, atol=1e-12)
    np.testing.assert_allclose(a.tip_pose, b.tip_pose, atol=1e-12)


@package_jit
@quick
def _point_jacobian_autodiff(arm, x, s):
    """dP(s)/dQ by forward-mode autodiff of the chain's point kernel, Q flattened to x:
    one program per arm shape (not the eager jacfwd's program per operation)."""
    return jax.jacfwd(lambda x: _chain._point(arm, x.reshape(arm.M, -1), s))(x)


@pytest.mark.parametrize("M", [2, 3])
def test_chain_jacobian_matches_autodiff_finite_differences_and_rigid_body(M):
    rng = np.random.default_rng(10 + M)
    arm = _random_arm(rng, M, n_modes=4)
    Q = np.column_stack([rng.uniform(-2, 2, (M, 4)), np.asarray(arm.L0) * 1.05])
    for s in (0.2, M - 0.6, float(M)):
        J = np.asarray(sc.point_jacobian(arm, Q, s))
        J_ad = np.asarray(_point_jacobian_autodiff(arm, jnp.asarray(Q.ravel()), s))
        np.testing.assert_allclose(J, J_ad, atol=1e-13)
        h = 1e-6
        fd = np.column_stack(
            [
                (
                    np.asarray(sc.point(arm, (Q.ravel() + h * e).reshape(M, 5), s))
                    - np.asarray(sc.point(arm, (Q.ravel() - h * e).reshape(M, 5), s))
                )
                / (2 * h)
                for e in np.eye(M * 5)
            ]
        )
        np.testing.assert_allclose(J, fd, atol=1e-8)
        # rigid body: a module nearer the base than s moves P like its tip moves and turns
        P = np.asarray(sc.point(arm, Q, s))
        j_s = min(int(s), M - 1)
        for j in range(j_s):
            tip_j = np.asarray(sc.point(arm, Q, float(j + 1)))
            J_tip = np.asarray(sc.point_jacobian(arm, Q, float(j + 1)))[:, j * 5 : (j + 1) * 5]
            swing = np.outer([-(P - tip_j)[1], (P - tip_j)[0]], np.eye(5)[0])
            np.testing.assert_allclose(J[:, j * 5 : (j + 1) * 5], J_tip + swing, atol=1e-13)
        assert np.all(J[:, (j_s + 1) * 5 :] == 0.0)  # distal modules do not move P


@package_jit
@quick
def _tip_load_shape(arm, F):
    """The model's equilibrium under a dead tip load F [N], actuators off (so L = L0): Newton
    on the bending rows, the load stepped up in 10 increments."""
    M, n = arm.M, arm.n_modes
    L = arm.L0

    def res(a, t):
        Q = jnp.concatenate([a.reshape(M, n), L[:, None]], axis=1)
        ends = jnp.array([float(M)])
        return _chain._equilibrium_residual(
            arm, Q, jnp.zeros((M, 2)), jnp.zeros(0), jnp.zeros(0), ends, t * F[None]
        ).ravel()

    def step(a, t):
        def newton(_, a):
            return a - jnp.linalg.solve(jax.jacfwd(res)(a, t), res(a, t))

        # 12 Newton steps as a loop, not unrolled: one step's program instead of twelve
        return jax.lax.fori_loop(0, 12, newton, a), None

    a, _ = jax.lax.scan(step, jnp.zeros(M * n), jnp.linspace(0.1, 1.0, 10))
    Q = jnp.concatenate([a.reshape(M, n), L[:, None]], axis=1)
    return _chain._tip_pose(arm, Q), jnp.max(jnp.abs(res(a, 1.0)))


def _tip_load_error(M, load, length=1.0, EI=1.0):
    arm = sc.Arm.uniform(sc.Segment(EI=EI, L0=length / M), M)
    F = np.array([0.0, -load * EI / length**2])
    tip, residual = _tip_load_shape(arm, jnp.asarray(F))
    assert float(residual) < 1e-12
    rod = exact_rod([length / M] * M, [EI] * M, [0.0] * M, loads=[(length, F)])
    return float(np.linalg.norm(np.asarray(tip)[:2] - rod.tip_pose[:2])) / length


@pytest.mark.parametrize("load,bound", [(1.0, 1e-7), (10.0, 1e-5)])
def test_dead_tip_load_on_three_modules_matches_the_exact_rod(load, bound):
    assert _tip_load_error(3, load) <= bound


def test_dead_tip_load_error_falls_from_one_to_three_modules():
    errors = [_tip_load_error(M, 5.0) for M in (1, 2, 3)]
    assert errors[2] < errors[1] < errors[0]


@pytest.mark.slow
def test_arm_statics_in_contact_matches_the_exact_rod():
    """A three-module arm pressed against a circle at its middle module: the model's contact
    equilibrium against the exact rod with piecewise couples."""
    arm = sc.Arm.uniform(sc.Segment(EI=0.8, L0=1 / 3, d=0.04), 3)
    forces = np.array([[0.0, 20.0], [0.0, 10.0], [0.0, 30.0]])
    # the free shape: each module its closed-form arc, which is the statics' free solution
    # (test_unloaded_modules_are_arcs_and_compose); no second statics program to compile
    L_free, t_free, _ = _arcs(arm, forces)
    free_q = np.zeros((3, 4))
    free_q[:, 0], free_q[:, -1] = t_free, L_free
    p = np.asarray(sc.point(arm, free_q, 1.5))
    th = float(sc.heading(arm, free_q, 1.5))
    center = p + 0.09 * np.array([-np.sin(th), np.cos(th)])  # 1 cm into the free shape
    sol = sc.solve_statics(arm, forces, [(center, 0.1)], q0=free_q)
    assert sol.status == sc.StaticsStatus.SOLVED and sol.stable
    assert len(sol.contacts) == 1 and 1.0 < sol.contacts[0][0] < 2.0
    L = np.asarray(sol.q)[:, -1]
    rod = exact_rod(list(L), [0.8] * 3, list(0.04 * (forces[:, 1] - forces[:, 0])), [(center, 0.1)])
    assert rod.converged and len(rod.contacts) == 1
    assert np.linalg.norm(sol.tip_pose[:2] - rod.tip_pose[:2]) < 5e-5  # the model's error
    np.testing.assert_allclose(sol.contacts[0][1], rod.contacts[0].force, rtol=2e-3)
    r = sc.equilibrium_residual(
        arm, sol.q, forces, contacts=([sol.contacts[0][0]], [sol.contacts[0][1]])
    )
    assert np.max(np.abs(r)) < 1e-10


def test_arm_validation_names_the_module_and_field():
    seg = sc.Segment()
    with pytest.raises(ValueError, match="module 2: EI"):
        sc.Arm.from_segments([seg, seg.replace(EI=1.0)]).replace(EI=jnp.array([1.0, -1.0]))
    with pytest.raises(ValueError, match="module 2: n_modes"):
        sc.Arm.from_segments([seg, sc.Segment(n_modes=4)])
    with pytest.raises(ValueError, match="follower_force"):
        sc.Arm.uniform(sc.Segment(follower_force=True), 2)
    with pytest.raises(ValueError, match="M >= 1"):
        sc.Arm.uniform(seg, 0)
    arm = sc.Arm.uniform(seg, 2)
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        sc.tip_pose(arm, np.zeros(4))
    with pytest.raises(ValueError, match=r"\[0, 2\]"):
        sc.point(arm, np.tile([0, 0, 0, 1.0], (2, 1)), 2.5)
    with pytest.raises(ValueError, match="module 2: the length"):
        sc.tip_pose(arm, np.array([[0, 0, 0, 1.0], [0, 0, 0, -1.0]]))
    with pytest.raises(ValueError, match=r"\(2, 2\)"):
        sc.solve_statics(arm, [1.0, 2.0])
    assert arm.locate(1.25) == (1, 0.25)
    assert arm.locate(2.0) == (1, 1.0)


def test_gradient_check_of_an_arm():
    rng = np.random.default_rng(5)
    arm = _random_arm(rng, 3)
    Q = np.column_stack([rng.uniform(-2, 2, (3, 3)), np.asarray(arm.L0) * 1.1])
    report = sc.analytic.gradient_check(arm, Q, 1.7, forces=rng.uniform(0, 30, (3, 2)))
    assert set(report) == {"point_jacobian", "tip_jacobian", "dlagrangian_dq", "equilibrium"}
    for name, d in report.items():
        assert d["analytic_vs_autodiff"] < 1e-12 * max(1.0, d["scale"]), name
        assert d["analytic_vs_fd"] < 1e-7 * max(1.0, d["scale"]), name


def test_arm_statics_from_its_answer_ends_stage_one_in_a_few_rounds():
    """Started near a contact equilibrium of the three-module example (its plan's forces, and
    its shape in global modes), stage 1 of the statics goes round a cycle (the trust box and
    the contact's witness hopping to and fro) and ends it there, rather than at its round
    limit; the contact Newton then finishes on an equilibrium, which it keeps when started
    there."""
    from smoothcurve.io.config import example_path, load_problem
    from smoothcurve.statics import kernel as _kernel
    from smoothcurve.statics.solve import check_inputs

    problem = load_problem(example_path("three_modules"))[0]
    forces = np.array([[19.73042737669286, 26.3490837247578],
                       [21.37440355652466, 19.711883446183457],
                       [36.97659080154359, 23.179483133212944]])  # fmt: skip
    q = np.array([[-1.8067273502581214, -0.10054785543099451, 0.3304342405595222,
                   0.3845324567793896],
                  [-0.75121409514355, 0.9611545975319274, -0.0843650856022198, 0.378984430003009],
                  [-0.27606155501937685, 0.0, 0.0, 0.40017308214972946]])  # fmt: skip
    arm, obstacles = problem.segment, problem.obstacles
    args = check_inputs(arm, forces, obstacles, None, q, 40)
    out = _kernel._statics_jit(arm, *args, 40)
    assert int(out["rounds"]) < 20 < _kernel.MAX_ROUNDS
    sol = sc.solve_statics(arm, forces, obstacles, q0=q)
    assert sol.status == sc.StaticsStatus.SOLVED and len(sol.contacts) == 1
    again = sc.solve_statics(arm, forces, obstacles, q0=sol.q)  # from the equilibrium itself
    np.testing.assert_allclose(np.asarray(again.q), np.asarray(sol.q), rtol=0, atol=1e-10)
    r = sc.equilibrium_residual(
        arm, sol.q, forces, contacts=([sol.contacts[0][0]], [sol.contacts[0][1]])
    )
    assert np.max(np.abs(r)) < 1e-10
