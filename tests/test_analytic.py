"""The closed-form derivatives in smoothcurve.model.analytic against autodiff, finite differences of
the functions they differentiate, a pure arc's derivatives by hand, the report's Leibniz form
(integrated independently by scipy) and the report's n = 3 formulas."""

from __future__ import annotations

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import user_env
from jax.test_util import check_grads
from numpy.polynomial import legendre as npleg
from scipy.integrate import quad

import smoothcurve as sc
from smoothcurve.model import analytic as an
from smoothcurve.model.energy import _potential_energy
from smoothcurve.model.kinematics import (
    _point_jacobian,
    _tip_jacobian,
    heading_unchecked,
    point_unchecked,
    tip_pose_unchecked,
)

SIGMAS = np.array([0.0, 0.13, 0.5, 0.77, 1.0])
SEG_PARAMS = dict(EI=0.7, k_axial=250.0, L0=0.8)


def random_q(n_modes, count, seed):
    """count configurations with |alpha_k| <= 2 pi and L in [0.3, 2] m, plus two edge cases."""
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(-2 * np.pi, 2 * np.pi, (count, n_modes))
    corner = np.where(np.arange(n_modes) % 2 == 0, 2 * np.pi, -2 * np.pi)
    alpha = np.vstack([alpha, np.zeros(n_modes), corner])
    L = np.concatenate([rng.uniform(0.3, 2.0, count), [0.8, 1.7]])
    return np.column_stack([alpha, L])


# --- the shared sin/cos ----------------------------------------------------------------------


SINCOS_CHECK = """
import jax, numpy as np
jax.config.update("jax_enable_x64", True)
from smoothcurve.model import analytic as an
rng = np.random.default_rng(0)
near_multiples = np.arange(-4000, 4001) * (np.pi / 2) + rng.uniform(-1e-9, 1e-9, 8001)
for x in (rng.uniform(-10, 10, 10**5), rng.uniform(-1e6, 1e6, 10**5), near_multiples):
    s, c = jax.jit(an.sincos)(x)
    # libm is correctly rounded here; the fdlibm kernels stay within 2 ulp of 1.
    np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=4.5e-16)
    np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=4.5e-16)
# Up to 2^49 the three-part reduction still holds to about 1e-15.
x = rng.uniform(-(2.0**49), 2.0**49, 10**4)
s, c = jax.jit(an.sincos)(x)
np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=2e-15)
np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=2e-15)
print("ok")
"""


def test_sincos_matches_libm():
    # to the last bits as users compile it: in a process without the suite's quick-compile flag
    # (without multiply-add fusion the kernels round a little differently)
    out = subprocess.run([sys.executable, "-c", SINCOS_CHECK], capture_output=True, text=True,
                         env=user_env())  # fmt: skip
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-3000:]
    # Where the reduction cannot hold, it says so.
    s, c = jax.jit(an.sincos)(np.array([1e20, -1e300]))
    assert np.all(np.isnan(s)) and np.all(np.isnan(c))
    # Its custom JVP is (cos, -sin) (jitted: one program each, not one per operation).
    x = np.float64(0.7)
    ds = jax.jit(jax.grad(lambda x: an.sincos(x)[0]))(x)
    dc = jax.jit(jax.grad(lambda x: an.sincos(x)[1]))(x)
    assert ds == pytest.approx(np.cos(0.7), abs=2.3e-16)
    assert dc == pytest.approx(-np.sin(0.7), abs=2.3e-16)


# --- analytic vs autodiff --------------------------------------------------------------------


@jax.jit
def _grid(seg, qs, sigmas):
    """Closed forms and autodiff on a (configuration, sigma) grid in one compiled call."""

    def per_point(q, sigma):
        s = sigma * q[-1]
        return {
            "dphi_dalpha": (
                an._dheading_dalpha(seg, q, sigma),
                jax.grad(heading_unchecked, argnums=1)(seg, q, sigma)[:-1],
            ),
            "dphi_dL_fixed_s": (
                an._dheading_dL(seg, q, sigma),
                jax.grad(lambda q: heading_unchecked(seg, q, s / q[-1]))(q)[-1],
            ),
            "dphi_dL_fixed_sigma": (0.0, jax.grad(heading_unchecked, argnums=1)(seg, q, sigma)[-1]),
            "point_jacobian": (
                an._point_jacobian_analytic(seg, q, sigma),
                _point_jacobian(seg, q, sigma),
            ),
            "dpoint_dalpha": (
                an._dpoint_dalpha(seg, q, sigma),
                _point_jacobian(seg, q, sigma)[:, :-1],
            ),
            "dpoint_dL": (an._dpoint_dL(seg, q, sigma), point_unchecked(seg, q, sigma) / q[-1]),
        }

    def per_q(q):
        pose, jac = an._tip_pose_and_jacobian(seg, q)
        lag = lambda q: -_potential_energy(seg, q)  # noqa: E731
        return {
            "tip_jacobian": (an._tip_jacobian_analytic(seg, q), _tip_jacobian(seg, q)),
            "fused_pose": (pose, tip_pose_unchecked(seg, q)),
            "fused_jacobian": (jac, _tip_jacobian(seg, q)),
            "dlagrangian_dq": (an._dlagrangian_dq(seg, q), jax.grad(lag)(q)),
            "lagrangian_hessian": (an._lagrangian_hessian(seg, q), jax.hessian(lag)(q)),
        }

    points = jax.vmap(lambda q: jax.vmap(lambda s: per_point(q, s))(sigmas))(qs)
    return points, jax.vmap(per_q)(qs)


@pytest.mark.slow
@pytest.mark.parametrize("n_modes", [1, 2, 3, 4, 5, 6])
def test_analytic_matches_autodiff(n_modes):
    seg = sc.Segment(n_modes=n_modes, **SEG_PARAMS)
    points, configs = _grid(seg, random_q(n_modes, 6, n_modes), SIGMAS)
    for name, (analytic, autodiff) in {**points, **configs}.items():
        analytic = np.broadcast_to(analytic, np.shape(autodiff))
        np.testing.assert_allclose(analytic, autodiff, rtol=0, atol=1e-10, err_msg=name)


def test_public_functions_match_kernels_and_autodiff():
    seg = sc.Segment(**SEG_PARAMS)
    q = random_q(3, 1, 7)[0]
    for sigma in (0.0, 0.4, 1.0):
        jac = an.point_jacobian(seg, q, sigma)
        np.testing.assert_allclose(jac, sc.point_jacobian(seg, q, sigma), rtol=0, atol=1e-12)
    np.testing.assert_allclose(an.tip_jacobian(seg, q), sc.tip_jacobian(seg, q), atol=1e-12)
    pose, _ = an.tip_pose_and_jacobian(seg, q)
    np.testing.assert_allclose(pose, sc.tip_pose(seg, q), rtol=0, atol=1e-12)
    sigmas = np.linspace(0.0, 1.0, 7)
    assert an.dheading_dalpha(seg, q, sigmas).shape == (3, 7)
    assert an.dheading_dL(seg, q, sigmas).shape == (7,)


# --- the public derivatives against the functions they differentiate ------------------------

# Central differences of sc.point, sc.tip_pose and sc.heading with h_i = 1e-6 max(1, |q_i|):
# truncation h^2 |f'''|/6 and rounding ~eps |f|/h each stay below about 1e-10 here (measured
# up to 1.6e-10 over random q with |alpha_k| <= 2 pi and L in [0.3, 2]; the heading at fixed s,
# whose f''' ~ |alpha| sigma^3 / L^3, is the largest). Tolerance 1e-8 max(1, |derivative|): a
# wrong formula errs by the order of the derivative itself.
FD_STEP = 1e-6


def _central_differences(f, q, h=FD_STEP):
    """df/dq by central differences, one column per q_i (the last axis)."""
    cols = []
    for i in range(q.size):
        e = np.zeros_like(q)
        e[i] = h * max(1.0, abs(q[i]))
        cols.append((np.asarray(f(q + e)) - np.asarray(f(q - e))) / (2 * e[i]))
    return np.stack(cols, axis=-1)


def _assert_fd_close(got, fd, what):
    got = np.asarray(got)
    tol = 1e-8 * max(1.0, float(np.max(np.abs(got))))
    np.testing.assert_allclose(got, fd, rtol=0, atol=tol, err_msg=what)


def test_public_derivatives_match_finite_differences_of_basic_functions():
    seg = sc.Segment(**SEG_PARAMS)
    for q in random_q(3, 2, 7):  # two random, straight, the corner (|alpha_k| = 2 pi)
        for sigma in (0.0, 0.4, 0.9, 1.0):
            fd = _central_differences(lambda q, c=sigma: sc.point(seg, q, c), q)
            _assert_fd_close(an.dpoint_dalpha(seg, q, sigma), fd[:, :-1], f"dP/da {q} {sigma}")
            _assert_fd_close(an.dpoint_dL(seg, q, sigma), fd[:, -1], f"dP/dL {q} {sigma}")
            _assert_fd_close(an.point_jacobian(seg, q, sigma), fd, f"dP/dq {q} {sigma}")
        fd = _central_differences(lambda q: sc.tip_pose(seg, q), q)
        _assert_fd_close(an.tip_pose_and_jacobian(seg, q)[1], fd, f"fused tip Jacobian {q}")
        _assert_fd_close(an.tip_jacobian(seg, q), fd, f"tip Jacobian {q}")
        # dphi/dL at fixed arc length s = sigma L: perturb L and evaluate at s / L (sigma < 1,
        # so that s / (L - h) stays in [0, 1]).
        for sigma in (0.0, 0.13, 0.5, 0.9):
            s = sigma * q[-1]
            fd = _central_differences(lambda q, s=s: sc.heading(seg, q, s / q[-1]), q)
            _assert_fd_close(an.dheading_dL(seg, q, sigma), fd[-1], f"dphi/dL|s {q} {sigma}")
            fd = _central_differences(lambda q, c=sigma: sc.heading(seg, q, c), q)
            _assert_fd_close(an.dheading_dalpha(seg, q, sigma), fd[:-1], f"dphi/da {q} {sigma}")


# The report's n = 3 heading basis (model.md section 1), written out by hand.
_REPORT_B = [
    np.polynomial.Polynomial([0.0, 1.0]),  # sigma
    np.polynomial.Polynomial([0.0, -1.0, 1.0]),  # sigma^2 - sigma
    np.polynomial.Polynomial([0.0, 1.0, -3.0, 2.0]),  # 2 sigma^3 - 3 sigma^2 + sigma
]


def _poly_exp_integral(poly, a, sigma):
    """int_0^sigma poly(t) e^{i a t} dt in closed form for a != 0. By parts, an antiderivative
    is e^{i a t} sum_j (-1)^j poly^(j)(t) / (i a)^(j + 1)."""

    def antiderivative(t):
        derivs = [poly.deriv(j) for j in range(poly.degree() + 1)]
        total = sum((-1) ** j * d(t) / (1j * a) ** (j + 1) for j, d in enumerate(derivs))
        return np.exp(1j * a * t) * total

    return antiderivative(sigma) - antiderivative(0.0)


@pytest.mark.parametrize("a, L", [(1.3, 0.8), (-4.1, 1.7)])
def test_public_derivatives_match_pure_arc_closed_forms(a, L):
    """q = [a, 0, 0, L] is an arc: P(sigma) = (L sin(a sigma)/a, L (1 - cos(a sigma))/a) and
    phi = a sigma. By hand, dP/dalpha_k = L int_0^sigma [-sin, cos](a t) b_k(t) dt, so

        dP/dalpha_1 = L (sigma cos(a sigma)/a - sin(a sigma)/a^2,
                         sigma sin(a sigma)/a - (1 - cos(a sigma))/a^2),

    dP/dL = P/L, dphi/dL|_s = -a s/L^2 = -a sigma/L, and the tip heading's row is e_1."""
    seg = sc.Segment(**SEG_PARAMS)
    q = np.array([a, 0.0, 0.0, L])
    for sigma in (0.0, 0.37, 0.8, 1.0):
        sn, cs = np.sin(a * sigma), np.cos(a * sigma)
        point = np.array([L * sn / a, L * (1 - cs) / a])
        d_a1 = L * np.array([sigma * cs / a - sn / a**2, sigma * sn / a - (1 - cs) / a**2])
        # alpha_2 and alpha_3 by the same integral with b_2, b_3 (alpha_1's checks the helper).
        ints = [_poly_exp_integral(b, a, sigma) for b in _REPORT_B]
        d_alpha = L * np.array([[-i.imag for i in ints], [i.real for i in ints]])
        np.testing.assert_allclose(d_alpha[:, 0], d_a1, rtol=0, atol=1e-14)
        jac = np.column_stack([d_alpha, point / L])
        np.testing.assert_allclose(sc.point(seg, q, sigma), point, rtol=0, atol=1e-13)
        np.testing.assert_allclose(an.dpoint_dalpha(seg, q, sigma), d_alpha, rtol=0, atol=1e-12)
        np.testing.assert_allclose(an.dpoint_dL(seg, q, sigma), point / L, rtol=0, atol=1e-12)
        np.testing.assert_allclose(an.point_jacobian(seg, q, sigma), jac, rtol=0, atol=1e-12)
        np.testing.assert_allclose(sc.heading(seg, q, sigma), a * sigma, rtol=0, atol=1e-14)
        assert float(an.dheading_dL(seg, q, sigma)) == pytest.approx(-a * sigma / L, abs=1e-14)
    # sigma = 1: the tip
    tip_jac = np.vstack([jac, [1.0, 0.0, 0.0, 0.0]])
    pose, fused = an.tip_pose_and_jacobian(seg, q)
    np.testing.assert_allclose(pose, [*point, a], rtol=0, atol=1e-13)
    np.testing.assert_allclose(fused, tip_jac, rtol=0, atol=1e-12)
    np.testing.assert_allclose(an.tip_jacobian(seg, q), tip_jac, rtol=0, atol=1e-12)


def test_hessian_is_symmetric_and_matches_jax_hessian():
    for n_modes in (1, 3, 5):
        seg = sc.Segment(n_modes=n_modes, **SEG_PARAMS)
        qs = random_q(n_modes, 3, 100 + n_modes)
        ref = jax.jit(jax.vmap(jax.hessian(lambda q, seg=seg: -sc.potential_energy(seg, q))))(qs)
        for q, expected in zip(qs, np.asarray(ref), strict=True):
            h = np.asarray(an.lagrangian_hessian(seg, q))
            np.testing.assert_array_equal(h, h.T)
            np.testing.assert_allclose(h, expected, rtol=1e-13, atol=1e-10)


def test_vmap_and_jit_agree_with_single_calls():
    seg = sc.Segment(n_modes=4)
    qs = random_q(4, 5, 3)
    batch = jax.jit(jax.vmap(an._tip_pose_and_jacobian, in_axes=(None, 0)))(seg, qs)
    last = jax.jit(jax.vmap(an._tip_pose_and_jacobian, in_axes=(None, 1), out_axes=-1))(seg, qs.T)
    batch, last = jax.tree.map(np.asarray, (batch, last))  # NumPy: its slices compile nothing
    traced = jax.jit(lambda q: an.tip_pose_and_jacobian(seg, q))
    for i, q in enumerate(qs):
        pose, jac = an.tip_pose_and_jacobian(seg, q)
        for got_pose, got_jac in [
            (batch[0][i], batch[1][i]),
            (last[0][:, i], last[1][:, :, i]),
            traced(q),
        ]:
            np.testing.assert_allclose(got_pose, pose, rtol=0, atol=1e-15)
            np.testing.assert_allclose(got_jac, jac, rtol=0, atol=1e-15)


# --- against finite differences --------------------------------------------------------------

# Finite-difference tolerances, relative to max(1, |closed form|). Central differences with
# h = 1e-6 max(1, |q_i|) err by h^2 |f'''|/6 + eps |f|/h: measured up to 2e-10 over random q
# with |alpha_k| <= 2 pi and L in [0.3, 2], so 1e-8 leaves a factor of 50. The Hessian's
# second differences of V (h = 1e-4) are truncation-bound where L is small, since
# d^4 V/dL^4 ~ 12 EI sum alpha^2/((2k-1) L^5): measured up to 2e-7, tolerance 2e-6. The
# equilibrium residual nearly cancels, so its finite-difference error scales with the bending
# moments in it, not with the residual: measured up to 5e-9, tolerance 1e-7. A wrong formula
# errs by the order of the quantity itself.
FD_RTOL = {"lagrangian_hessian": 2e-6, "equilibrium": 1e-7}


# The report's Appendix C follower force rides along for n = 3 (a static field, so one compile).
FOLLOWER_SEG = sc.Segment(follower_force=True, **SEG_PARAMS)


@pytest.mark.parametrize(
    "seg", [sc.Segment(n_modes=1, **SEG_PARAMS), FOLLOWER_SEG, sc.Segment(n_modes=6, **SEG_PARAMS)]
)
@pytest.mark.slow
def test_analytic_and_autodiff_match_finite_differences(seg):
    qs = random_q(seg.n_modes, 2, 10 + seg.n_modes)  # two random, straight, the corner
    for q, sigma in zip(qs, (0.63, 1.0, 0.5, 0.13), strict=True):
        report = an.gradient_check(seg, q, sigma=sigma, forces=[0.4, 1.5])
        assert set(report) == {
            "heading",
            "point_jacobian",
            "tip_jacobian",
            "dlagrangian_dq",
            "lagrangian_hessian",
            "equilibrium",
        }
        for name, gaps in report.items():
            scale = max(1.0, gaps["scale"])
            tol = FD_RTOL.get(name, 1e-8) * scale
            assert gaps["analytic_vs_autodiff"] <= 1e-12 * scale, (name, gaps)
            assert gaps["analytic_vs_fd"] <= tol, (name, gaps)
            assert gaps["autodiff_vs_fd"] <= tol, (name, gaps)
    if seg.follower_force:
        # The follower term N_a J_tip^T t that the check covered is far from negligible.
        tangent = np.array([np.cos(q[0]), np.sin(q[0])])
        follower = (0.4 + 1.5) * np.asarray(an.tip_jacobian(seg, q))[:2, :-1].T @ tangent
        assert np.max(np.abs(follower)) > 0.1


def _flip_l_column(f):
    return lambda seg, q, *a: jnp.asarray(f(seg, q, *a)).at[..., -1].multiply(-1.0)


def _report_hessian(seg, q):
    """The report's Appendix C Hessian for n = 3, typos included (EI/(4L^3), alpha_2/(2L^2))."""
    h = np.array(an._lagrangian_hessian(seg, jnp.asarray(q)))
    a1, a2, a3, L = q
    h[3, 3] = -seg.EI / (4 * L**3) * (a1**2 + a2**2 / 3 + a3**2 / 5) - seg.k_axial
    h[1, 3] = h[3, 1] = seg.EI * a2 / (2 * L**2)
    return h


@pytest.mark.parametrize(
    "name, wrong",
    [
        ("dlagrangian_dq", lambda f: lambda seg, q: -f(seg, q)),
        ("point_jacobian", _flip_l_column),
        ("tip_jacobian", _flip_l_column),
        ("lagrangian_hessian", lambda f: _report_hessian),
        ("dheading_dL", lambda f: lambda seg, q, s: -f(seg, q, s)),
    ],
)
def test_gradient_check_catches_a_wrong_derivative(monkeypatch, name, wrong):
    seg = FOLLOWER_SEG
    q = np.array([1.3, -0.9, 0.6, 0.95])
    healthy = an.gradient_check(seg, q, sigma=0.6)
    monkeypatch.setattr(an, name, wrong(getattr(an, name)))
    broken = an.gradient_check(seg, q, sigma=0.6)
    key = "heading" if name == "dheading_dL" else name
    assert healthy[key]["analytic_vs_autodiff"] < 1e-12
    gaps = broken[key]
    # Caught: far above both rounding and the finite-difference noise, which stays small.
    assert gaps["analytic_vs_autodiff"] > 1e-3 * gaps["scale"]
    assert gaps["analytic_vs_fd"] > 1e-3 * gaps["scale"]
    assert gaps["analytic_vs_fd"] > 1e4 * gaps["autodiff_vs_fd"]
    for other in set(broken) - {key}:
        assert broken[other]["analytic_vs_autodiff"] < 1e-12, other


# --- jax.test_util.check_grads ----------------------------------------------------------------


def test_check_grads():
    seg = sc.Segment(**SEG_PARAMS)
    q = jnp.asarray(random_q(3, 1, 23)[0])

    # jit keeps this affordable: check_grads then compiles each transform once.
    @jax.jit
    def kinematics_and_energy(q):
        return sc.point(seg, q, 0.37), sc.tip_pose(seg, q), sc.potential_energy(seg, q)

    check_grads(kinematics_and_energy, (q,), order=2, modes=("fwd", "rev"))

    # The closed forms are differentiable too: the shared sin/cos has its own JVP.
    @jax.jit
    def closed_forms(q):
        return (
            an.point_jacobian(seg, q, 0.37),
            an.tip_pose_and_jacobian(seg, q),
            an.dlagrangian_dq(seg, q),
        )

    check_grads(closed_forms, (q,), order=1, modes=("fwd", "rev"))


# --- the report's Leibniz form, integrated independently --------------------------------------


def _shifted_legendre(k):
    """P~_k as a numpy Legendre series in sigma (independent of smoothcurve.model.basis)."""
    return npleg.Legendre.basis(k, domain=[0.0, 1.0])


def _reference_curve(alpha, L):
    """phi(s) and dphi/dL|_s, built from numpy's Legendre series."""
    basis = [_shifted_legendre(k - 1).integ(lbnd=0.0) for k in range(1, len(alpha) + 1)]
    legendre = [_shifted_legendre(k - 1) for k in range(1, len(alpha) + 1)]

    def phi(s):
        return sum(a * b(s / L) for a, b in zip(alpha, basis, strict=True))

    def dphi_dL(s):
        # d/dL of b_k(s/L) = -(s/L^2) P~_{k-1}(s/L).
        return -s / L**2 * sum(a * p(s / L) for a, p in zip(alpha, legendre, strict=True))

    return phi, dphi_dL, basis


def _integral(f, a, b):
    value, error = quad(f, a, b, epsabs=1e-13, epsrel=0.0, limit=200)
    assert error < 1e-12
    return value


def _leibniz_dpoint_dL(phi, dphi_dL, c, L):
    """The report's eqs. 4-5: c [cos, sin] phi(cL) + int_0^{cL} [-sin phi, cos phi] dphi/dL ds."""
    s_c = c * L
    x = c * np.cos(phi(s_c)) + _integral(lambda s: -np.sin(phi(s)) * dphi_dL(s), 0.0, s_c)
    y = c * np.sin(phi(s_c)) + _integral(lambda s: np.cos(phi(s)) * dphi_dL(s), 0.0, s_c)
    return np.array([x, y])


def _exact_dpoint_dalpha(phi, basis, c, L):
    """L int_0^c [-sin phi, cos phi](sigma L) b_k(sigma) dsigma, shape (2, n)."""
    rows = []
    for trig in (lambda x: -np.sin(x), np.cos):
        rows.append(
            [L * _integral(lambda t, b=b, g=trig: g(phi(t * L)) * b(t), 0.0, c) for b in basis]
        )
    return np.array(rows)


@pytest.mark.parametrize("n_modes", [1, 3, 4])
def test_dpoint_dL_equals_report_leibniz_form(n_modes):
    seg = sc.Segment(n_modes=n_modes)
    for q in random_q(n_modes, 2, 30 + n_modes):
        alpha, L = q[:-1], q[-1]
        phi, dphi_dL, basis = _reference_curve(alpha, L)
        for c in (0.3, 0.8, 1.0):
            # The Gauss–Legendre rule is within 1e-12 L of the exact integral (default nodes).
            leibniz = _leibniz_dpoint_dL(phi, dphi_dL, c, L)
            np.testing.assert_allclose(an.dpoint_dL(seg, q, c), leibniz, rtol=0, atol=1e-11)
            exact = _exact_dpoint_dalpha(phi, basis, c, L)
            np.testing.assert_allclose(an.dpoint_dalpha(seg, q, c), exact, rtol=0, atol=1e-11)


# --- the report's n = 3 formulas, corrected ---------------------------------------------------


def test_report_n3_formulas():
    seg = sc.Segment(**SEG_PARAMS)
    EI, k, L0 = seg.EI, seg.k_axial, seg.L0
    a1, a2, a3, L = q = np.array([1.1, -0.7, 0.45, 0.9])
    for sigma in (0.2, 0.55, 0.9):
        s = sigma * L
        report_b = [s / L, s**2 / L**2 - s / L, 2 * s**3 / L**3 - 3 * s**2 / L**2 + s / L]
        np.testing.assert_allclose(an.dheading_dalpha(seg, q, sigma), report_b, atol=1e-15)
        # The report's total dphi/dL (C.3) is right.
        report_dphi_dL = (
            -s / L**2 * (a1 - a2 + a3) - 2 * s**2 / L**3 * (a2 - 3 * a3) - 6 * s**3 / L**4 * a3
        )
        assert float(an.dheading_dL(seg, q, sigma)) == pytest.approx(report_dphi_dL, abs=1e-14)
        # Its d^2phi/(dalpha_3 dL) is not: the middle term is 6 s^2/L^3, not 2 s^2/L^3.
        mixed = jax.grad(an.dheading_dL, argnums=1)(seg, jnp.asarray(q), sigma)
        assert float(mixed[2]) == pytest.approx(
            -s / L**2 + 6 * s**2 / L**3 - 6 * s**3 / L**4, abs=1e-13
        )
        assert abs(float(mixed[2]) - (-s / L**2 + 2 * s**2 / L**3 - 6 * s**3 / L**4)) > 1e-2
    bend = a1**2 + a2**2 / 3 + a3**2 / 5
    grad = an.dlagrangian_dq(seg, q)
    np.testing.assert_allclose(
        grad,
        [
            -EI * a1 / L,
            -EI * a2 / (3 * L),
            -EI * a3 / (5 * L),
            EI / (2 * L**2) * bend + k * (L0 - L),
        ],
        rtol=1e-14,
    )
    h = an.lagrangian_hessian(seg, q)
    np.testing.assert_allclose(np.diag(h)[:3], [-EI / L, -EI / (3 * L), -EI / (5 * L)], rtol=1e-14)
    np.testing.assert_allclose(
        h[3, :3], [EI * a1 / L**2, EI * a2 / (3 * L**2), EI * a3 / (5 * L**2)]
    )
    assert float(h[3, 3]) == pytest.approx(-EI / L**3 * bend - k, rel=1e-14)
    assert abs(float(h[3, 3]) - (-EI / (4 * L**3) * bend - k)) > 0.1


# --- input checks -------------------------------------------------------------------------------


def test_bad_input_raises():
    seg = sc.Segment()
    q = np.array([0.5, 0.1, 0.0, 1.0])
    with pytest.raises(ValueError, match="shape"):
        an.tip_pose_and_jacobian(seg, q[:3])
    with pytest.raises(ValueError, match="L must be > 0"):
        an.dlagrangian_dq(seg, np.array([0.5, 0.1, 0.0, -1.0]))
    with pytest.raises(ValueError, match="finite"):
        an.lagrangian_hessian(seg, np.array([np.nan, 0.1, 0.0, 1.0]))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        an.dheading_dalpha(seg, q, 1.5)
    with pytest.raises(ValueError, match="scalar sigma"):
        an.point_jacobian(seg, q, np.array([0.2, 0.4]))
    with pytest.raises(ValueError, match="scalar sigma"):
        an.gradient_check(seg, q, sigma=[0.2, 0.4])
    with pytest.raises(ValueError, match="forces"):
        an.gradient_check(seg, q, forces=[1.0])
    with pytest.raises(ValueError, match="step"):
        an.gradient_check(seg, q, step=0.0)
