"""The exact rod (smoothcurve.reference.exact_rod) against closed forms and published numbers.

Closed forms: a pure couple bends each module into an arc (model.md §7, §8); a rod's bending
moment is the moment of the loads distal to a section (statics); the Bisshopp & Drucker
elastica table (model.md §7); the reference values of model.md §11.
"""

import math
import sys

import numpy as np
import pytest

from smoothcurve.reference import ELASTICA_TABLE, RodSolution, exact_rod

# model.md §11, the built-in example's forces
EX_L = 1.1720267  # m
EX_EI = 1.0  # N m^2
EX_MA = 0.05 * (51.444 - 0.164)  # N m (= 2.564)
EX_OBS = [((0.223671, 0.223591), 0.179477)]
# the spec's exact-rod values (as corrected 2026-12-25): base moment [N m], s_c / L, force [N],
# tip x [m], tip y [m], tip heading [rad]
EX_SPEC = (0.7405924, 0.2779008, 5.958296, 0.2838626, 0.7578494, 2.7000978)


def _arc(length, kappa, theta0=0.0):
    """Tip offset of an arc of curvature kappa starting at heading theta0 (cancellation-free)."""
    t = kappa * length
    if t == 0:
        local = np.array([length, 0.0])
    else:
        local = np.array([length * math.sin(t) / t, 2 * length * math.sin(t / 2) ** 2 / t])
    c, s = math.cos(theta0), math.sin(theta0)
    return np.array([[c, -s], [s, c]]) @ local


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def _statics_moment(sol, lengths, couples, loads=()):
    """m(s) at the samples from statics: the module's couple + sum over the distal forces of
    (p_i - p(s)) x F_i, with the solution's contact points and forces and the given loads."""
    bounds = np.concatenate([[0.0], np.cumsum(np.atleast_1d(lengths))])
    j = np.clip(np.searchsorted(bounds, sol.s, side="right") - 1, 0, len(bounds) - 2)
    m = np.asarray(np.atleast_1d(couples), dtype=float)[j].copy()
    forces = [(c.s, c.point, c.force * c.normal) for c in sol.contacts]
    for s, force in loads:
        p = np.array([np.interp(s, sol.s, sol.points[:, 0]), np.interp(s, sol.s, sol.points[:, 1])])
        forces.append((s, p, np.asarray(force, dtype=float)))
    for s_i, p_i, f_i in forces:
        distal = sol.s < s_i
        m[distal] += _cross(p_i - sol.points[distal], f_i)
    return m


def _assert_complementarity(sol, obstacles, lengths):
    L = float(np.sum(lengths))
    assert sol.converged, sol.message
    assert sol.residual < 1e-11
    for c in sol.contacts:
        centre, r = np.asarray(obstacles[c.obstacle][0]), obstacles[c.obstacle][1]
        rel = c.point - centre
        assert abs(np.hypot(*rel) - r) < 1e-10  # gap = 0
        np.testing.assert_allclose(c.normal, rel / np.hypot(*rel), atol=1e-12)  # outward
        t = np.array([math.cos(c.heading), math.sin(c.heading)])
        if c.at_tip:
            assert c.s == pytest.approx(L, abs=1e-15)
            assert t @ c.normal <= 1e-10  # the rod comes in toward the obstacle at its end
        else:
            assert abs(t @ c.normal) < 1e-10  # tangency
        assert c.force >= 0  # pushes
        # the contact point is where the rod is (interpolated samples, not the solver's state)
        near = np.argmin(np.abs(sol.s - c.s))
        assert np.hypot(*(sol.points[near] - c.point)) <= 1.01 * L / (len(sol.s) - 1)
    # no penetration: the solver's dense check and the samples', computed here
    assert sol.min_gap >= -1e-9
    for centre, r in obstacles:
        gap = np.hypot(*(sol.points - np.asarray(centre)).T) - r
        assert gap.min() >= -1e-9
        assert sol.min_gap <= gap.min() + 1e-15


# ---- 1. pure couples: arcs ------------------------------------------------------------------


@pytest.mark.parametrize("t", [0.3, 1.7, np.pi, 4.0, 5.5, -3.6, 1e-9])
def test_pure_couple_is_an_exact_arc(t):
    L, EI = 0.8, 2.0
    M = t * EI / L
    sol = exact_rod(L, EI, M, n_samples=101)
    assert sol.converged and sol.contacts == [] and sol.min_gap == math.inf
    exact = [L * math.sin(t) / t, 2 * L * math.sin(t / 2) ** 2 / t, t]
    np.testing.assert_allclose(sol.tip_pose, exact, rtol=1e-10, atol=1e-14)
    assert sol.base_moment == pytest.approx(M, rel=1e-12)
    # every sample lies on the arc: heading kappa s, constant moment
    kappa = M / EI
    np.testing.assert_allclose(sol.heading, kappa * sol.s, rtol=1e-10, atol=1e-14)
    np.testing.assert_allclose(sol.moment, M, rtol=1e-12)
    ref = np.array([_arc(s, kappa) for s in sol.s])
    np.testing.assert_allclose(sol.points, ref, rtol=0, atol=1e-10 * L)


def test_positive_couple_bends_counter_clockwise():
    sol = exact_rod(1.0, 1.0, 1.0)
    assert sol.tip_pose[1] > 0 and sol.tip_pose[2] > 0
    sol = exact_rod(1.0, 1.0, -1.0)
    assert sol.tip_pose[1] < 0 and sol.tip_pose[2] < 0


def test_modules_compose_arcs():
    lengths, EI, couples = [0.3, 0.5, 0.45], [2.0, 1.0, 0.5], [1.1, -0.7, 0.9]
    sol = exact_rod(lengths, EI, couples, n_samples=601)
    assert sol.converged
    # by hand: module j is an arc of angle M_j L_j / EI_j from the previous module's tip pose
    p, theta = np.zeros(2), 0.0
    for L, ei, m in zip(lengths, EI, couples, strict=True):
        p = p + _arc(L, m / ei, theta)
        theta += m * L / ei
    np.testing.assert_allclose(sol.tip_pose, [*p, theta], rtol=1e-10, atol=1e-12)
    # the moment is each module's own couple on its span (the actuators are internal)
    assert sol.base_moment == pytest.approx(couples[0], rel=1e-12)
    bounds = np.cumsum([0.0, *lengths])
    for j in range(3):
        inside = (sol.s > bounds[j] + 1e-9) & (sol.s < bounds[j + 1] - 1e-9)
        np.testing.assert_allclose(sol.moment[inside], couples[j], rtol=1e-12)
        # heading: continuous, slope M_j / EI_j
        h0 = sum(c * L / e for c, L, e in zip(couples[:j], lengths[:j], EI[:j], strict=True))
        expected = h0 + couples[j] / EI[j] * (sol.s[inside] - bounds[j])
        np.testing.assert_allclose(sol.heading[inside], expected, rtol=1e-10, atol=1e-12)


# ---- 2. dead tip load: the published elastica -----------------------------------------------


@pytest.mark.parametrize("alpha", sorted(ELASTICA_TABLE))
def test_dead_tip_load_matches_bisshopp_drucker(alpha):
    dx, dy, angle = ELASTICA_TABLE[alpha]
    # one module, and the same rod split into two modules of equal EI (the joint is invisible)
    for lengths, EI, couples in ((1.0, 1.0, 0.0), ([0.35, 0.65], [1.0, 1.0], [0.0, 0.0])):
        sol = exact_rod(lengths, EI, couples, loads=[(1.0, [0.0, -alpha])], n_samples=11)
        assert sol.converged, sol.message
        x, y, h = sol.tip_pose
        assert abs((1 - x) - dx) < 6e-6 and abs(-y - dy) < 6e-6
        assert abs(np.degrees(-h) - angle) < 6e-4
        # statics: the base moment is the load's moment about the clamp, -P x_tip
        assert sol.base_moment == pytest.approx(-alpha * x, rel=1e-10)


def test_dead_load_moment_is_statics_along_the_rod():
    lengths, EI, couples = [0.4, 0.6], [1.5, 0.8], [0.3, -0.4]
    loads = [(0.7, [0.5, -2.0]), (1.0, [-0.3, -1.0])]
    sol = exact_rod(lengths, EI, couples, loads=loads, n_samples=4001)
    assert sol.converged
    assert sol.moment[0] == pytest.approx(sol.base_moment, abs=1e-13)
    np.testing.assert_allclose(sol.moment, _statics_moment(sol, lengths, couples, loads), atol=1e-8)
    # curvature (finite differences of the heading) = m / EI, inside each module
    ds = sol.s[1] - sol.s[0]
    kappa = np.gradient(sol.heading, ds)
    ei = np.where(sol.s < 0.4, 1.5, 0.8)
    inside = (np.abs(sol.s - 0.4) > 2 * ds) & (np.abs(sol.s - 0.7) > 2 * ds)
    inside[[0, -1]] = False
    np.testing.assert_allclose(kappa[inside], (sol.moment / ei)[inside], atol=1e-6)


def test_dop853_integrator_agrees():
    """The Taylor pieces against SciPy's DOP853 (an independent integrator), with contact."""
    a = exact_rod(EX_L, EX_EI, EX_MA, obstacles=EX_OBS)
    b = exact_rod(EX_L, EX_EI, EX_MA, obstacles=EX_OBS, method="dop853")
    assert a.converged and b.converged
    np.testing.assert_allclose(a.tip_pose, b.tip_pose, atol=1e-10)
    assert a.contacts[0].force == pytest.approx(b.contacts[0].force, rel=1e-9)
    x, y, h = exact_rod(1.0, 1.0, 0.0, loads=[(1.0, [0.0, -10.0])], method="dop853").tip_pose
    assert abs((1 - x) - 0.55500) < 6e-6 and abs(-y - 0.81061) < 6e-6


# ---- 3. model.md §11 ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def example():
    return exact_rod(EX_L, EX_EI, EX_MA, obstacles=EX_OBS, n_samples=4001)


def test_example_is_an_equilibrium_with_one_contact(example):
    sol = example
    _assert_complementarity(sol, EX_OBS, EX_L)
    assert len(sol.contacts) == 1
    c = sol.contacts[0]
    assert c.obstacle == 0 and not c.at_tip and c.force > 0
    force = c.force * c.normal
    # global moment balance about the clamp: m(0) = M_a + p_c x F
    assert sol.base_moment == pytest.approx(EX_MA + _cross(c.point, force), abs=1e-10)
    # along the rod: m(s) = M_a + (p_c - p(s)) x F before the contact
    np.testing.assert_allclose(sol.moment, _statics_moment(sol, EX_L, EX_MA), atol=1e-9)
    # beyond the contact: an arc of curvature M_a / EI from the contact pose (constant moment)
    beyond = sol.s > c.s
    kappa = EX_MA / EX_EI
    np.testing.assert_allclose(sol.moment[beyond], EX_MA, rtol=1e-12)
    np.testing.assert_allclose(
        sol.heading[beyond], c.heading + kappa * (sol.s[beyond] - c.s), rtol=0, atol=1e-10
    )
    ref = np.array([c.point + _arc(s - c.s, kappa, c.heading) for s in sol.s[beyond]])
    np.testing.assert_allclose(sol.points[beyond], ref, rtol=0, atol=1e-10)
    tip = c.point + _arc(EX_L - c.s, kappa, c.heading)
    np.testing.assert_allclose(sol.tip_pose[:2], tip, atol=1e-10)


def test_example_matches_spec_to_its_printed_digits(example):
    """model.md §11's corrected values, to about their printed digits (7 significant)."""
    m0, sigma, force, x, y, h = EX_SPEC
    (c,) = example.contacts
    got = [example.base_moment, c.s / EX_L, c.force, *example.tip_pose]
    np.testing.assert_allclose(got, [m0, sigma, force, x, y, h], rtol=5e-7, atol=0)


def test_spec_values_pass_their_own_moment_balance():
    """model.md §11's numbers alone, no solver (closed forms): its contact (tangent, an arc of
    curvature M_a / EI beyond it) reaches its tip, and its base moment is M_a + p_c x F. The
    first version of §11 failed the balance by 0.021 N m."""
    m0, sigma, force, x, y, h = EX_SPEC
    s_c = sigma * EX_L
    theta_c = h - EX_MA / EX_EI * (EX_L - s_c)  # an arc beyond the contact
    (cx, cy), r = EX_OBS[0]
    normal = np.array([math.sin(theta_c), -math.cos(theta_c)])  # tangent, obstacle on the left
    p_c = np.array([cx, cy]) + r * normal
    np.testing.assert_allclose(p_c + _arc(EX_L - s_c, EX_MA / EX_EI, theta_c), [x, y], atol=1e-6)
    balance = EX_MA + _cross(p_c, force * normal)
    assert balance == pytest.approx(m0, abs=1e-6)


# ---- 4. complementarity ---------------------------------------------------------------------


def test_two_contacts_and_statics():
    kappa = 3.0

    def inner(s, depth, r):  # a circle on the concave side, penetrating the free arc by depth
        p = _arc(s, kappa)
        n = np.array([-math.sin(kappa * s), math.cos(kappa * s)])
        return (p + (r - depth) * n, r)

    obstacles = [inner(0.3, 0.01, 0.05), inner(0.8, 0.03, 0.05)]
    sol = exact_rod(1.0, 1.0, kappa, obstacles=obstacles, n_samples=2001)
    _assert_complementarity(sol, obstacles, 1.0)
    assert [c.obstacle for c in sol.contacts] == [0, 1]
    np.testing.assert_allclose(sol.moment, _statics_moment(sol, 1.0, kappa), atol=1e-9)
    # moment balance about the clamp
    balance = kappa + sum(_cross(c.point, c.force * c.normal) for c in sol.contacts)
    assert sol.base_moment == pytest.approx(balance, abs=1e-10)


def test_contact_at_the_free_end():
    t = 2.0  # the free arc's tip pokes into a circle ahead of it
    tip = _arc(1.0, t)
    ahead, left = np.array([math.cos(t), math.sin(t)]), np.array([-math.sin(t), math.cos(t)])
    obstacles = [(tip + 0.05 * ahead - 0.03 * left, 0.07)]
    sol = exact_rod(1.0, 1.0, t, obstacles=obstacles)
    _assert_complementarity(sol, obstacles, 1.0)
    assert len(sol.contacts) == 1 and sol.contacts[0].at_tip
    np.testing.assert_allclose(sol.tip_pose[:2], sol.contacts[0].point, atol=1e-14)
    np.testing.assert_allclose(sol.moment, _statics_moment(sol, 1.0, t), atol=1e-9)


def test_contact_with_a_dead_load_and_modules():
    lengths, EI, couples = [0.5, 0.5], [1.0, 0.7], [0.5, -0.5]
    loads = [(0.7, [0.3, -2.0]), (1.0, [0.0, -1.0])]
    obstacles = [((0.5, -0.35), 0.2), ((0.9, -0.5), 0.1)]
    sol = exact_rod(lengths, EI, couples, obstacles=obstacles, loads=loads)
    _assert_complementarity(sol, obstacles, 1.0)
    assert len(sol.contacts) >= 1
    np.testing.assert_allclose(sol.moment, _statics_moment(sol, lengths, couples, loads), atol=1e-8)
    # a warm start from the solution lands on it
    again = exact_rod(lengths, EI, couples, obstacles=obstacles, loads=loads, guess=sol)
    np.testing.assert_allclose(again.tip_pose, sol.tip_pose, atol=1e-12)


def test_far_obstacle_gives_the_free_arc():
    L, EI, M = 1.0, 1.0, 2.0
    centre, r = np.array([2.0, 1.0]), 0.5
    sol = exact_rod(L, EI, M, obstacles=[(centre, r)])
    assert sol.converged and sol.contacts == []
    exact = [L * math.sin(M) / M, 2 * L * math.sin(M / 2) ** 2 / M, M]
    np.testing.assert_allclose(sol.tip_pose, exact, rtol=1e-12)
    # min gap, closed form: the arc lies on the circle about (0, 1/kappa) of radius 1/kappa
    R = EI / M
    o = np.array([0.0, R])
    ang = math.atan2(centre[1] - o[1], centre[0] - o[0]) + math.pi / 2  # the arc's parameter
    assert 0 < ang < M  # the nearest point of the circle lies on the arc
    assert sol.min_gap == pytest.approx(np.hypot(*(centre - o)) - R - r, abs=1e-12)


def test_obstacle_on_the_outer_side_pushes_back():
    """A circle penetrated from the convex side of the arc: the rod curls more, not less."""
    t = 1.5
    p = _arc(0.6, t)
    outward = -np.array([-math.sin(0.6 * t), math.cos(0.6 * t)])
    obstacles = [(p + 0.1 * outward, 0.11)]
    sol = exact_rod(1.0, 1.0, t, obstacles=obstacles)
    _assert_complementarity(sol, obstacles, 1.0)
    assert len(sol.contacts) == 1
    assert sol.base_moment > t  # the contact force adds to the couple at the base
    assert sol.tip_pose[2] > t


# ---- 5. input validation --------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(lengths=0.0), "lengths must be > 0"),
        (dict(lengths=-1.0), "lengths must be > 0"),
        (dict(lengths=math.nan), "lengths must be finite"),
        (dict(lengths=[]), "lengths must not be empty"),
        (dict(lengths=[[1.0]]), "1-D"),
        (dict(lengths="a"), "lengths must be a number"),
        (dict(EI=0.0), "EI must be > 0"),
        (dict(EI=-2.0), "EI must be > 0"),
        (dict(EI=math.inf), "EI must be finite"),
        (dict(couples=math.nan), "couples must be finite"),
        (dict(lengths=[0.5, 0.5], EI=[1.0, 1.0, 1.0], couples=0.0), "one entry per module"),
        (dict(obstacles=[((0.1, 0.0), 0.2)]), "contains"),
        (dict(obstacles=[((0.2, 0.0), 0.2)]), "contains"),
        (dict(obstacles=[((1.0, 2.0, 3.0), 0.1)]), "shape"),
        (dict(obstacles=[((1.0, 1.0), -0.1)]), "radius must be > 0"),
        (dict(obstacles=[((1.0, 1.0), math.nan)]), "finite"),
        (dict(obstacles=[(1.0, 1.0, 0.1)]), "obstacle 0 must be"),
        (dict(loads=[(2.0, [0.0, -1.0])]), "on the rod"),
        (dict(loads=[(-0.1, [0.0, -1.0])]), "on the rod"),
        (dict(loads=[(0.5, [0.0, -1.0, 0.0])]), "shape"),
        (dict(loads=[(0.5, [math.nan, 1.0])]), "finite"),
        (dict(n_samples=1), "n_samples"),
        (dict(n_samples=2.5), "n_samples"),
        (dict(method="rk4"), "method"),
        (dict(guess="warm"), "guess"),
    ],
)
def test_bad_input_raises(kwargs, match):
    args = dict(lengths=1.0, EI=1.0, couples=1.0) | kwargs
    with pytest.raises(ValueError, match=match):
        exact_rod(**args)


def test_returns_documented_shapes():
    sol = exact_rod([0.5, 0.5], 1.0, [1.0, 2.0], n_samples=7)
    assert isinstance(sol, RodSolution)
    assert sol.s.shape == (7,) and sol.points.shape == (7, 2) and sol.heading.shape == (7,)
    assert sol.moment.shape == (7,) and sol.tip_pose.shape == (3,)
    assert sol.s[0] == 0.0 and sol.s[-1] == pytest.approx(1.0)


def _minpack_only(monkeypatch):
    """Make the shooting's Newton fast path give up at once, so that every root is SciPy's."""
    import smoothcurve.reference.rod as ref  # _root reads _newton from its module

    monkeypatch.setattr(ref, "_newton", lambda fun, z0, *args: (np.asarray(z0), math.inf))


@pytest.mark.parametrize("case", ["example", "two contacts", "loads and modules"])
def test_newton_fast_path_lands_where_minpack_does(case, monkeypatch):
    """The shooting's own quasi-Newton (the path a CLI check takes) and SciPy's MINPACK (its
    fallback) solve the same equations: the same contacts, tips within 1e-12 L."""
    kappa = 3.0
    inner = [
        (_arc(s, kappa) + (0.05 - d) * np.array([-math.sin(kappa * s), math.cos(kappa * s)]), 0.05)
        for s, d in [(0.3, 0.01), (0.8, 0.03)]
    ]
    args = {
        "example": dict(lengths=EX_L, EI=EX_EI, couples=EX_MA, obstacles=EX_OBS),
        "two contacts": dict(lengths=1.0, EI=1.0, couples=kappa, obstacles=inner),
        "loads and modules": dict(
            lengths=[0.5, 0.5],
            EI=[1.0, 0.7],
            couples=[0.5, -0.5],
            obstacles=[((0.5, -0.35), 0.2), ((0.9, -0.5), 0.1)],
            loads=[(0.7, [0.3, -2.0]), (1.0, [0.0, -1.0])],
        ),
    }[case]
    fast = exact_rod(**args)
    _minpack_only(monkeypatch)
    slow = exact_rod(**args)
    assert fast.converged and slow.converged
    assert [(c.obstacle, c.at_tip) for c in fast.contacts] == [
        (c.obstacle, c.at_tip) for c in slow.contacts
    ]
    length = float(np.sum(args["lengths"]))
    np.testing.assert_allclose(fast.tip_pose[:2], slow.tip_pose[:2], atol=1e-12 * length)
    np.testing.assert_allclose(fast.tip_pose[2], slow.tip_pose[2], atol=1e-12)
    np.testing.assert_allclose(
        [c.force for c in fast.contacts], [c.force for c in slow.contacts], rtol=1e-9
    )
    assert fast.residual <= 1e-11 and fast.min_gap >= -1e-9 * length


def test_refined_minimum_of_a_parabola_and_of_a_monotone_gap():
    from smoothcurve.reference.solve import _refined_minimum

    a = 0.3141592653589793
    x, f = _refined_minimum(lambda v: (v - a) ** 2, 0.3, 0.33, 1e-13)
    assert x == pytest.approx(a, abs=1e-13) and f <= 1e-26
    # above an offset the value is flat to rounding within sqrt(eps) of the minimum
    x, f = _refined_minimum(lambda v: (v - a) ** 2 + 2.5, 0.3, 0.33, 1e-13)
    assert x == pytest.approx(a, abs=1e-7) and f == 2.5
    x, f = _refined_minimum(lambda v: 1.0 - v, 0.9, 1.0, 1e-13)  # smallest at the bracket's end
    assert x == 1.0 and f == 0.0


def test_the_example_with_a_warm_start_needs_no_scipy_optimize(monkeypatch):
    """The check of a plan (warm from its contacts) solves with the Newton fast path alone, so
    a one-off CLI run does not import SciPy's optimize package (0.2-0.4 s)."""
    a = dict(lengths=EX_L, EI=EX_EI, couples=EX_MA, obstacles=EX_OBS)
    sol = exact_rod(**a)
    monkeypatch.setitem(sys.modules, "scipy.optimize", None)  # importing it raises ImportError
    again = exact_rod(**a, guess=sol)
    assert again.converged, again.message
    np.testing.assert_allclose(again.tip_pose, sol.tip_pose, atol=1e-12)
