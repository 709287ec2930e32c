"""The model against closed forms and an independent elastica: arcs, dead loads, bad input."""

import functools
import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import newton_static
from numpy.polynomial import legendre as npleg
from scipy.integrate import quad

import smoothcurve as sc
from smoothcurve.model.basis import heading_basis, legendre
from smoothcurve.model.kinematics import _grid_points, _grid_points_plain
from smoothcurve.reference import ELASTICA_TABLE, elastica_tip

# jitted (one small program each) rather than eager, where each jnp operation compiles one
_heading_basis = jax.jit(heading_basis, static_argnums=0)
_legendre = jax.jit(legendre, static_argnums=0)
_heading_basis_derivative = jax.jit(jax.jacfwd(heading_basis, argnums=1), static_argnums=0)


def test_basis_matches_report_and_orthogonality():
    s = np.linspace(0, 1, 7)
    b = np.asarray(_heading_basis(3, s))
    np.testing.assert_allclose(b[0], s, atol=1e-15)
    np.testing.assert_allclose(b[1], s**2 - s, atol=1e-15)
    np.testing.assert_allclose(b[2], 2 * s**3 - 3 * s**2 + s, atol=1e-15)
    # b_k(1) = 0 for k >= 2, for any n
    np.testing.assert_allclose(np.asarray(_heading_basis(8, 1.0))[1:], 0.0, atol=1e-14)
    # orthogonality of the shifted Legendre polynomials: int P~_j P~_k = delta_jk / (2k+1)
    x, w = np.polynomial.legendre.leggauss(20)
    t, w = (x + 1) / 2, w / 2
    p = np.asarray(_legendre(6, t))
    np.testing.assert_allclose((p * w) @ p.T, np.diag(1 / (2 * np.arange(6) + 1)), atol=1e-14)
    # b_k is the integral of P~_{k-1}: its derivative by autodiff is P~_{k-1}
    db = _heading_basis_derivative(6, 0.37)
    np.testing.assert_allclose(db, np.asarray(_legendre(6, 0.37)), atol=1e-13)


def _numpy_heading(alpha):
    """phi(sigma) = sum_k alpha_k b_k(sigma) in NumPy, b_k the integral of P~_{k-1} from 0
    (numpy's Legendre series, independent of smoothcurve.model.basis): a cheap scipy callback."""
    b = [npleg.Legendre.basis(k, domain=[0.0, 1.0]).integ(lbnd=0.0) for k in range(len(alpha))]
    series = sum((a * bk for a, bk in zip(alpha, b, strict=True)), npleg.Legendre([0.0], [0, 1]))
    return lambda s: float(series(s))


@pytest.mark.parametrize("n_modes", [1, 2, 3, 4, 5, 6])
def test_quadrature_accuracy_rule(n_modes):
    """Default node count: positions within 1e-12 L of adaptive quadrature for |alpha_k| <= 2 pi."""
    rng = np.random.default_rng(n_modes)
    seg = sc.Segment(n_modes=n_modes)
    corners = [np.array(c) * 2 * np.pi for c in itertools.product([-1, 1], repeat=n_modes)]
    configs = corners[:8] + [rng.uniform(-2 * np.pi, 2 * np.pi, n_modes) for _ in range(6)]
    for alpha in configs:
        L = rng.uniform(0.3, 2.0)
        q = np.append(alpha, L)
        phi = _numpy_heading(alpha)
        for sigma in (1.0, 0.71, 0.2):
            kw = dict(epsabs=1e-14, epsrel=1e-13, limit=400)
            ref = L * np.array(
                [
                    quad(lambda s, phi=phi: np.cos(phi(s)), 0, sigma, **kw)[0],
                    quad(lambda s, phi=phi: np.sin(phi(s)), 0, sigma, **kw)[0],
                ]
            )
            np.testing.assert_allclose(sc.point(seg, q, sigma), ref, rtol=0, atol=1e-12 * L)


_grid = jax.jit(_grid_points, static_argnums=(0, 2))


@functools.partial(jax.jit, static_argnums=(0, 2))
def _grid_derivatives(seg, q, n_panels):
    """jacfwd, jacrev and hessian of the summed grid points, each (hand-written rule, plain
    autodiff through the quadrature), in one compiled call."""
    out = []
    for diff in (jax.jacfwd, jax.jacrev, jax.hessian):
        mine = diff(lambda q: _grid_points(seg, q, n_panels).sum(axis=0))(q)
        plain = diff(lambda q: _grid_points_plain(seg, q, n_panels).sum(axis=0))(q)
        out.append((mine, plain))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("n_modes", [1, 3, 6])
def test_grid_points_match_the_full_rule(n_modes):
    """Composite panels + cumulative sum (check points, dense check) agree with point()."""
    rng = np.random.default_rng(10 + n_modes)
    seg = sc.Segment(n_modes=n_modes)
    corners = [np.array(c) * 2 * np.pi for c in itertools.product([-1, 1], repeat=n_modes)]
    configs = corners[:8] + [rng.uniform(-2 * np.pi, 2 * np.pi, n_modes) for _ in range(30)]
    for n_panels in (1, 7, 20, 1000):
        for alpha in configs:
            q = np.append(alpha, rng.uniform(0.3, 2.0))
            ref = np.asarray(sc.backbone(seg, q, n_panels + 1))  # one full rule a point
            np.testing.assert_allclose(_grid(seg, q, n_panels), ref, rtol=0, atol=1e-12 * q[-1])
    # its hand-written derivative (from the moments) against autodiff through the quadrature
    q = np.append(configs[-1], 1.3)
    for mine, plain in _grid_derivatives(seg, q, 7):
        np.testing.assert_allclose(mine, plain, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("t", [0.3, 1.7, np.pi, 4.0, 5.5, -3.6, 1e-9])
def test_pure_tip_moment_is_exact_arc(t):
    seg = sc.Segment(EI=2.0, k_axial=300.0, L0=0.8, d=0.05)
    # N_a2 - N_a1 = M/d with N_a1 = 0 also extends the arm: L = L0 + N_a/k_axial
    # choose forces so that M L / EI = t at the resulting length
    # M = t EI / L and L = L0 + |M|/(d k) -> solve the scalar quadratic for L
    a, b, c = 1.0, -seg.L0, -abs(t) * seg.EI / (seg.d * seg.k_axial)
    L = (-b + np.sqrt(b * b - 4 * a * c)) / 2
    M = t * seg.EI / L
    forces = [0.0, M / seg.d] if M >= 0 else [-M / seg.d, 0.0]
    q0 = [0.1 * np.sign(t), 0.3, -0.2, seg.L0]
    q = np.asarray(newton_static(seg, forces, q0))
    np.testing.assert_allclose(q[1:3], 0.0, atol=1e-12)
    np.testing.assert_allclose(q[0], t, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(q[3], L, rtol=1e-13)
    tip = np.asarray(sc.tip_pose(seg, q))
    exact = [L * np.sin(t) / t, 2 * L * np.sin(t / 2) ** 2 / t, t]  # cancellation-free
    np.testing.assert_allclose(tip, exact, rtol=0, atol=1e-12)
    # curvature is constant along the arc: M / EI
    np.testing.assert_allclose(sc.curvature(seg, q, np.linspace(0, 1, 5)), M / seg.EI, rtol=1e-12)


def _dead_load_tip_error(n_modes, alpha):
    seg = sc.Segment(EI=1.0, k_axial=1e3, L0=1.0, n_modes=n_modes)
    q0 = np.zeros(n_modes + 1)
    q0[-1] = 1.0
    q = newton_static(seg, [0.0, 0.0], q0, loads=([1.0], [[0.0, -alpha]]), steps=8)
    x, y, h = elastica_tip(alpha)
    tip = np.asarray(sc.tip_pose(seg, q))
    return np.hypot(tip[0] - x, tip[1] - y), tip, (x, y, h)


def test_elastica_reference_matches_published_table():
    for alpha, (dx, dy, angle) in ELASTICA_TABLE.items():
        x, y, h = elastica_tip(alpha)
        assert abs((1 - x) - dx) < 6e-6 and abs(-y - dy) < 6e-6
        assert abs(np.degrees(-h) - angle) < 6e-4


# model.md §7: tip error of the inextensible 3-mode model, a fraction of L
@pytest.mark.parametrize("alpha,level", [(1.0, 8e-7), (2.0, 1e-5), (5.0, 2e-4), (10.0, 1e-3)])
def test_dead_tip_load_three_modes_error_levels(alpha, level):
    err, tip, ref = _dead_load_tip_error(3, alpha)
    assert level / 4 < err < 2.5 * level, f"alpha={alpha}: error {err:.3g} vs expected ~{level:g}"
    # and the published table to its printed precision, where the model is that accurate
    dx, dy, angle = ELASTICA_TABLE[alpha]
    if alpha <= 2:
        assert abs((1 - tip[0]) - dx) < 3e-5 and abs(-tip[1] - dy) < 3e-5


@pytest.mark.slow
def test_dead_tip_load_error_falls_with_modes():
    errors = [_dead_load_tip_error(n, 10.0)[0] for n in (1, 2, 3, 4, 5, 6)]
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False)), errors
    assert errors[3] < 5e-5  # n = 4: about 2e-5 (model.md §7)
    assert errors[5] < 1e-5
    err_cc, *_ = _dead_load_tip_error(1, 1.0)
    assert 3e-2 < err_cc < 1.5e-1  # constant curvature: 7e-2 at alpha = 1


def test_equilibrium_residual_pieces():
    """Each term of the residual against an independent formula."""
    seg = sc.Segment(EI=1.3, k_axial=200.0, L0=1.0, d=0.04)
    q = np.array([0.8, -0.4, 0.3, 1.05])  # NumPy: its shifts below compile no programs
    forces = np.array([3.0, 7.0])
    bare = sc.equilibrium_residual(seg, q, forces)
    expected = -seg.EI / float(q[-1]) * np.array([1, 1 / 3, 1 / 5]) * np.asarray(q[:3])
    expected[0] += seg.d * (7.0 - 3.0)
    np.testing.assert_allclose(bare, expected, rtol=1e-14)
    # a contact force f at c: J^T f n, with J by finite differences of point()
    c, f = 0.6, 2.5
    with_contact = sc.equilibrium_residual(seg, q, forces, contacts=([c], [f]))
    phi = float(sc.heading(seg, q, c))
    n = np.array([np.sin(phi), -np.cos(phi)])
    h = 1e-6
    J = np.stack(
        [
            (sc.point(seg, q + h * e, c) - sc.point(seg, q - h * e, c)) / (2 * h)
            for e in np.eye(4)[:3]
        ],
        axis=1,
    )
    np.testing.assert_allclose(with_contact - bare, J.T @ (f * n), rtol=1e-7, atol=1e-9)
    # ... and with J by forward-mode autodiff (the residual uses the closed-form moments)
    J_ad = np.asarray(sc.point_jacobian(seg, q, c))[:, :3]
    np.testing.assert_allclose(with_contact - bare, J_ad.T @ (f * n), rtol=1e-13, atol=1e-15)
    # a dead load equals a contact force with the same vector
    as_load = sc.equilibrium_residual(seg, q, forces, loads=([c], [f * n]))
    np.testing.assert_allclose(as_load, with_contact, rtol=1e-13, atol=1e-14)
    # the follower variant adds N_a J_tip^T t_tip
    fol = seg.replace(follower_force=True)
    t = np.array([np.cos(q[0]), np.sin(q[0])])
    as_tip_load = sc.equilibrium_residual(seg, q, forces, loads=([1.0], [10.0 * t]))
    np.testing.assert_allclose(sc.equilibrium_residual(fol, q, forces), as_tip_load, rtol=1e-13)
    np.testing.assert_allclose(sc.length_residual(seg, q, forces), 1.05 - 1.0 - 10.0 / 200.0)


def test_potential_energy_and_residual_agree():
    """-dV/dalpha is the elastic part of the residual (same physics, two code paths)."""
    seg = sc.Segment(n_modes=5)
    q = np.array([1.1, -0.5, 0.7, 0.2, -0.3, 0.9])
    dV = jax.jit(jax.grad(lambda q: sc.potential_energy(seg, q)))(q)
    np.testing.assert_allclose(sc.equilibrium_residual(seg, q, [0.0, 0.0]), -dV[:-1], rtol=1e-14)
    V = float(sc.potential_energy(seg, q))
    manual = 1.0 / (2 * 0.9) * np.sum(np.array([1.1, -0.5, 0.7, 0.2, -0.3]) ** 2 / [1, 3, 5, 7, 9])
    np.testing.assert_allclose(V, manual + 150.0 * 0.1**2, rtol=1e-14)


def test_backbone_endpoints_and_spacing():
    seg = sc.Segment()
    q = np.array([2.0, 0.5, -0.4, 1.2])
    pts = sc.backbone(seg, q, 201)
    assert pts.shape == (201, 2) and pts.dtype == jnp.float64
    pts = np.asarray(pts)
    np.testing.assert_allclose(pts[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(pts[-1], np.asarray(sc.tip_pose(seg, q))[:2], atol=1e-14)
    # equal arc length spacing: chord lengths ~ L/200 (curvature is small on that scale)
    chords = np.linalg.norm(np.diff(np.asarray(pts), axis=0), axis=1)
    np.testing.assert_allclose(chords, 1.2 / 200, rtol=2e-4)
    assert sc.heading(seg, q, 1.0) == pytest.approx(2.0, abs=1e-14)


def test_eager_jit_vmap_agree_and_shapes():
    seg = sc.Segment(n_modes=4)
    qs = np.random.default_rng(1).uniform(-3, 3, (5, 5))
    qs[:, -1] = 1.1
    eager = np.stack([np.asarray(sc.tip_pose(seg, q)) for q in qs])
    from smoothcurve.model.kinematics import _point_jacobian, tip_pose_unchecked

    batched = jax.jit(jax.vmap(lambda q: tip_pose_unchecked(seg, q)))(qs)
    np.testing.assert_allclose(batched, eager, rtol=1e-14, atol=1e-15)
    jac = jax.vmap(lambda q: _point_jacobian(seg, q, 0.3))(qs)
    assert jac.shape == (5, 2, 5) and jac.dtype == jnp.float64
    np.testing.assert_allclose(np.asarray(jac)[2], sc.point_jacobian(seg, qs[2], 0.3), rtol=1e-14)
    assert sc.tip_jacobian(seg, qs[0]).shape == (3, 5)
    # a jitted user function over the public API gives the same values
    np.testing.assert_allclose(jax.jit(lambda q: sc.tip_pose(seg, q))(qs[0]), eager[0], rtol=1e-14)


def test_new_parameter_values_do_not_recompile():
    from smoothcurve.model.kinematics import tip_pose_unchecked_jit

    q = jnp.array([1.0, 0.2, 0.1, 1.0])
    sc.tip_pose(sc.Segment(EI=1.0), q)
    size = tip_pose_unchecked_jit._cache_size()
    sc.tip_pose(sc.Segment(EI=5.0, L0=2.0, d=0.1), q)
    assert tip_pose_unchecked_jit._cache_size() == size


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"EI": 0.0}, "EI"),
        ({"EI": -1.0}, "EI"),
        ({"k_axial": float("nan")}, "k_axial"),
        ({"L0": -0.5}, "L0"),
        ({"d": float("inf")}, "d"),
        ({"n_modes": 0}, "n_modes"),
        ({"n_modes": 2.5}, "n_modes"),
        ({"n_nodes": 0}, "n_nodes"),
    ],
)
def test_segment_rejects_bad_values(kwargs, field):
    with pytest.raises(ValueError, match=field):
        sc.Segment(**kwargs)


def test_bad_input_raises_clearly():
    seg = sc.Segment()
    q = jnp.array([1.0, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="shape"):
        sc.tip_pose(seg, q[:3])
    with pytest.raises(ValueError, match="L must be > 0"):
        sc.tip_pose(seg, q.at[-1].set(-1.0))
    with pytest.raises(ValueError, match="finite"):
        sc.tip_pose(seg, q.at[1].set(jnp.nan))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        sc.point(seg, q, 1.2)
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        sc.heading(seg, q, jnp.array([0.1, -0.1]))
    with pytest.raises(ValueError, match="forces"):
        sc.equilibrium_residual(seg, q, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="contacts"):
        sc.equilibrium_residual(seg, q, [1.0, 2.0], contacts=([0.1, 0.2], [1.0]))
    with pytest.raises(ValueError, match="loads"):
        sc.equilibrium_residual(seg, q, [1.0, 2.0], loads=([0.1, 0.2], [[1.0, 0.0]]))
    with pytest.raises(ValueError, match="n >= 2"):
        sc.backbone(seg, q, 1)
