"""Coulomb friction in the exact rod (smoothcurve.reference.exact_rod, slip_onset) against an
independent solve and against today's frictionless results.

The independent solve is collocation (smoothcurve.reference.collocation: SciPy's solve_bvp on
the rod's first-order system, nothing of the shooting): a clamped two-module rod whose base
module's couple grows, curling it until the tip touches a tilted wall at a couple known in
closed form (the free shape is an arc and a straight piece), after which the tip is pinned
(stick) until |f_t| = mu f_n, and then slides with the force on the cone's edge.

Why two modules: with one module under a tip couple, the pinned tip's reaction points nearly
along the chord, away from the base, so any wall that the rod clears needs f_t / f_n > 2.8 to
hold the tip. With the couple in the base module only, the straight distal module is a lever
whose tip the wall holds with a nearly normal force (f_t / f_n = 0.08 at touchdown, growing).
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from smoothcurve.reference import RodSolution, exact_rod, slip_onset
from smoothcurve.reference.collocation import pinned_tip, sliding_tip

# ---- the wall case ---------------------------------------------------------------------------
LENGTHS = [0.5, 0.5]  # m: a curling base module and a straight (couple-free) tip module
EI = 1.0  # N m^2
M_TOUCH = 2.0  # N m: the base module's couple at which the free tip touches the wall
MU = 0.3
_A = M_TOUCH * LENGTHS[0]  # the base module's arc angle at touchdown [rad]
P_TOUCH = np.array(
    [
        math.sin(_A) / M_TOUCH + LENGTHS[1] * math.cos(_A),
        (1 - math.cos(_A)) / M_TOUCH + LENGTHS[1] * math.sin(_A),
    ]
)  # the free tip at M_TOUCH [m]
_ANGLE = math.radians(-70.0)  # the wall's outward normal: down and to the right
NORMAL = np.array([math.cos(_ANGLE), math.sin(_ANGLE)])
TANGENT = np.array([-NORMAL[1], NORMAL[0]])  # along the wall, with the rod's tip heading
WALL = {"type": "halfplane", "point": P_TOUCH.tolist(), "normal": NORMAL.tolist()}
COUPLES = [0.3 * k for k in range(1, 12)]  # N m, the load steps: 0.3 ... 3.3
M_FINAL = 3.5  # N m, the end of slip_onset's ramp


def _rel(a, b):
    return abs(a - b) / abs(b)


@pytest.fixture(scope="module")
def wall_steps():
    """The wall case stepped through COUPLES, each step from the previous equilibrium (the
    first is the ramp from rest)."""
    sols, prev = [], None
    for m in COUPLES:
        prev = exact_rod(LENGTHS, EI, [m, 0.0], [WALL], friction=MU, previous=prev)
        assert prev.converged, prev.message
        sols.append(prev)
    return sols


@pytest.fixture(scope="module")
def pinned():
    """The pinned rod's tip force [N] (collocation) at the sticking couples."""
    out, guess = {}, None
    for m in COUPLES:
        if M_TOUCH < m < 2.9:
            F, guess = pinned_tip(LENGTHS, EI, [m, 0.0], P_TOUCH, guess=guess)
            out[m] = (F, guess)
    return out


def test_wall_before_touchdown_no_contact(wall_steps):
    for m, sol in zip(COUPLES, wall_steps, strict=True):
        if m < M_TOUCH:
            assert sol.contacts == [] and sol.min_gap > 0


def test_wall_tip_sticks_pinned_at_touchdown(wall_steps, pinned):
    checked = 0
    for m, sol in zip(COUPLES, wall_steps, strict=True):
        if not M_TOUCH < m < 2.9:
            continue
        checked += 1
        (c,) = sol.contacts
        assert c.at_tip and c.state == "stick" and c.obstacle == 0
        np.testing.assert_allclose(c.point, P_TOUCH, atol=1e-10)  # pinned where it touched
        np.testing.assert_allclose(c.normal, NORMAL, atol=1e-15)
        np.testing.assert_allclose(c.tangent, TANGENT, atol=1e-15)
        assert abs(c.slip) < 1e-12 and abs(c.surface) < 1e-10
        assert c.anchor[1] == 1.0 and abs(c.anchor[0]) < 1e-10
        assert abs(c.friction_force) < MU * c.force
        F, _ = pinned[m]
        assert _rel(c.force, NORMAL @ F) < 1e-6
        assert _rel(c.friction_force, TANGENT @ F) < 1e-6
        assert c.friction_force > 0  # the wall holds the tip against its pull down the wall
    assert checked == 3


def test_wall_tip_slides_beyond_the_onset(wall_steps, pinned):
    guess = pinned[max(pinned)][1]
    u_prev, checked = 0.0, 0
    for m, sol in zip(COUPLES, wall_steps, strict=True):
        if m < 2.9:
            continue
        checked += 1
        (c,) = sol.contacts
        assert c.at_tip and c.state == "slip"
        assert c.friction_force == pytest.approx(MU * c.force, rel=1e-12)  # on the cone's edge
        u = TANGENT @ (c.point - P_TOUCH)  # where the tip is along the wall [m]
        assert c.surface == pytest.approx(u, abs=1e-14)
        assert c.slip < 0 and c.slip == pytest.approx(u - u_prev, abs=1e-13)
        assert c.friction_force > 0  # opposes the slip (down the wall)
        fn, u_bvp, guess = sliding_tip(LENGTHS, EI, [m, 0.0], P_TOUCH, NORMAL, TANGENT, MU, guess)
        assert _rel(c.force, fn) < 1e-6
        assert abs(u - u_bvp) < 1e-8
        u_prev = u
    assert checked == 2


def test_wall_slip_onset_matches_collocation(pinned):
    from scipy.optimize import brentq

    on = slip_onset(LENGTHS, EI, [M_FINAL, 0.0], [WALL], MU)
    assert on.converged, on.message
    m_shoot = on.load_factor * M_FINAL
    guess = [pinned[max(m for m in pinned if m < 2.9)][1]]

    def excess(m):
        F, guess[0] = pinned_tip(LENGTHS, EI, [m, 0.0], P_TOUCH, guess=guess[0])
        return (TANGENT @ F) / (NORMAL @ F) - MU

    m_bvp = brentq(excess, 2.8, 3.0, xtol=1e-12)
    assert _rel(m_shoot, m_bvp) < 1e-6
    c = on.contact
    assert c.state == "stick" and c.at_tip
    assert c.friction_force == pytest.approx(MU * c.force, rel=1e-6)
    np.testing.assert_allclose(on.solution.couples, [m_shoot, 0.0], rtol=1e-15)
    np.testing.assert_allclose(c.point, P_TOUCH, atol=1e-10)


def test_nothing_slips_below_the_onset():
    on = slip_onset(LENGTHS, EI, [2.7, 0.0], [WALL], MU, steps=5)
    assert on.converged and on.load_factor is None and on.contact is None
    assert on.solution.contacts[0].state == "stick"


def test_frictionless_wall_matches_collocation():
    sol = exact_rod(LENGTHS, EI, [2.6, 0.0], [WALL])
    assert sol.converged, sol.message
    (c,) = sol.contacts
    assert c.at_tip and c.friction_force == 0.0 and c.state == "slip"
    fn, u, _ = sliding_tip(LENGTHS, EI, [2.6, 0.0], P_TOUCH, NORMAL, TANGENT, 0.0)
    assert _rel(c.force, fn) < 1e-6
    assert abs(TANGENT @ (c.point - P_TOUCH) - u) < 1e-8


# ---- mu = 0 is today's frictionless solve ---------------------------------------------------
EX_L = 1.1720267  # m (model.md §11)
EX_MA = 0.05 * (51.444 - 0.164)  # N m
EX_OBS = [((0.223671, 0.223591), 0.179477)]
_T = 2.0
_TIP = np.array([math.sin(_T) / _T, 2 * math.sin(_T / 2) ** 2 / _T])
_AHEAD = np.array([math.cos(_T), math.sin(_T)])
_LEFT = np.array([-math.sin(_T), math.cos(_T)])
TIP_OBS = [(tuple(_TIP + 0.05 * _AHEAD - 0.03 * _LEFT), 0.07)]
# the frictionless solve before friction was added: base moment [N m], tip pose, contact
# (s [m], force [N]) and the shape's middle sample [m]
TODAY = {
    "example": (
        dict(lengths=EX_L, EI=1.0, couples=EX_MA, obstacles=EX_OBS),
        0.7405923805192927,
        [0.28386257166117157, 0.757849409929436, 2.700097862877255],
        (0.32570719539319304, 5.9582959465111625, False),
        [0.48037607505396157, 0.26301900722866395],
    ),
    "tip": (
        dict(lengths=1.0, EI=1.0, couples=_T, obstacles=TIP_OBS),
        1.8874906722288805,
        [0.47892017882502513, 0.6983236244509712, 1.960880445134893],
        (1.0, 0.17558993506235607, True),
        [0.4266994642915599, 0.22160605359148874],
    ),
}


@pytest.mark.parametrize("case", sorted(TODAY))
@pytest.mark.parametrize("friction", [None, 0.0, [0.0]])
def test_zero_friction_is_todays_solve(case, friction):
    kw, base, tip, (s, f, at_tip), mid = TODAY[case]
    sol = exact_rod(**kw) if friction is None else exact_rod(**kw, friction=friction)
    assert sol.converged
    assert sol.base_moment == pytest.approx(base, rel=1e-12)
    np.testing.assert_allclose(sol.tip_pose, tip, rtol=1e-12)
    np.testing.assert_allclose(sol.points[1000], mid, rtol=1e-12)
    (c,) = sol.contacts
    assert c.s == pytest.approx(s, rel=1e-12) and c.force == pytest.approx(f, rel=1e-12)
    assert c.at_tip == at_tip and c.friction_force == 0.0 and c[:3] == (c.s, c.force, 0)
    np.testing.assert_array_equal(sol.friction, [0.0])


# ---- a post with a rolling interior contact -------------------------------------------------
POST = [((0.45, 0.32), 0.12)]  # m
POST_MU = 2.0  # the contact's f_t / f_n runs from 1.8 down to 1.6 along the ramp


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def test_post_rolls_without_slip_and_balances():
    prev, kept, angle0 = None, [], None
    for k in range(1, 11):
        couple = 0.2 * k
        prev = exact_rod(1.0, EI, couple, POST, friction=POST_MU, previous=prev)
        assert prev.converged, prev.message
        if not prev.contacts:
            continue
        (c,) = prev.contacts
        assert not c.at_tip and c.state == "stick" and abs(c.slip) < 1e-12
        assert abs(c.friction_force) <= POST_MU * c.force
        # u along the post, from the contact point's polar angle (unwrapped from the first)
        rel = c.point - np.asarray(POST[0][0])
        angle = math.atan2(rel[1], rel[0])
        angle0 = angle if angle0 is None else angle0
        sense = np.sign(c.tangent @ np.array([-rel[1], rel[0]]))
        u = sense * POST[0][1] * math.remainder(angle - angle0, 2 * math.pi)
        kept.append((u, c.s))
        # the moment along the rod is the moment of the contact's whole force (statics)
        force = c.force * c.normal + c.friction_force * c.tangent
        m = np.full_like(prev.s, couple)
        distal = prev.s < c.s
        m[distal] += _cross(c.point - prev.points[distal], force)
        np.testing.assert_allclose(prev.moment, m, atol=1e-9)
        t = np.array([math.cos(c.heading), math.sin(c.heading)])
        assert abs(t @ c.normal) < 1e-10 and t @ c.tangent == pytest.approx(1.0, abs=1e-12)
    assert len(kept) >= 3
    du_ds = np.array([(u - kept[0][0]) - (s - kept[0][1]) for u, s in kept])
    assert np.max(np.abs(du_ds)) < 1e-10  # rolling: u - s stays constant
    assert kept[-1][1] - kept[0][1] > 1e-3  # and the contact does move along the rod


def test_obstacle_forms_agree():
    circle = exact_rod(1.0, EI, 2.0, POST)
    as_dict = exact_rod(1.0, EI, 2.0, [{"type": "circle", "center": [0.45, 0.32], "radius": 0.12}])
    as_obj = exact_rod(1.0, EI, 2.0, [SimpleNamespace(center=(0.45, 0.32), radius=0.12)])
    for sol in (as_dict, as_obj):
        np.testing.assert_array_equal(sol.points, circle.points)
    wall = exact_rod(LENGTHS, EI, [2.6, 0.0], [SimpleNamespace(point=P_TOUCH, normal=3 * NORMAL)])
    ref = exact_rod(LENGTHS, EI, [2.6, 0.0], [WALL])
    np.testing.assert_allclose(wall.points, ref.points, atol=1e-14)


def test_records_what_it_was_solved_for(wall_steps):
    sol = wall_steps[-1]
    assert isinstance(sol, RodSolution)
    np.testing.assert_array_equal(sol.lengths, LENGTHS)
    np.testing.assert_array_equal(sol.couples, [COUPLES[-1], 0.0])
    np.testing.assert_array_equal(sol.friction, [MU])
    assert sol.loads == ()


# ---- bad input ------------------------------------------------------------------------------
_ROD = dict(lengths=1.0, EI=1.0, couples=1.0, obstacles=POST)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(friction=-0.1), "friction coefficients must be >= 0"),
        (dict(friction=math.nan), "friction must be finite"),
        (dict(friction=math.inf), "friction must be finite"),
        (dict(friction=[0.1, 0.2]), "one coefficient per obstacle"),
        (dict(friction=[[0.1]]), "1-D"),
        (dict(friction="a lot"), "friction must be a number"),
        (dict(friction=0.3, steps=0), "steps must be an integer >= 1"),
        (dict(friction=0.3, steps=2.5), "steps must be an integer >= 1"),
        (dict(friction=0.3, previous="no"), "previous must be a RodSolution"),
        (dict(obstacles=[{"type": "halfplane", "point": [0, 1]}]), "needs a point and a normal"),
        (dict(obstacles=[{"type": "halfplane", "point": [0, 1], "normal": [0, 0]}]), "nonzero"),
        (dict(obstacles=[{"type": "halfplane", "point": [0, 1], "normal": [0, 1]}]), "contains"),
        (dict(obstacles=[{"type": "box"}]), "unknown type"),
        (dict(obstacles=[{"type": "circle", "center": [1, 1]}]), "needs a centre and a radius"),
        (dict(obstacles=[{"type": "halfplane", "point": [0, 1, 2], "normal": [0, -1]}]), "shape"),
    ],
)
def test_bad_input_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        exact_rod(**{**_ROD, **kwargs})


def test_bad_previous_raises():
    one = exact_rod(1.0, EI, 1.0, POST, friction=0.5, steps=2)
    with pytest.raises(ValueError, match="modules"):
        exact_rod([0.5, 0.5], EI, 1.0, POST, friction=0.5, previous=one)
    with pytest.raises(ValueError, match="obstacles"):
        exact_rod(1.0, EI, 1.0, POST + POST, friction=0.5, previous=one)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(friction=0.0), "needs friction > 0"),
        (dict(friction=0.3, rtol=0.0), "rtol"),
        (dict(friction=0.3, rtol=math.nan), "rtol"),
        (dict(friction=0.3, steps=0), "steps"),
    ],
)
def test_slip_onset_bad_input_raises(kwargs, match):
    with pytest.raises(ValueError, match=match):
        slip_onset(1.0, EI, 1.0, POST, **kwargs)


def test_a_contact_that_would_pull_when_stuck_slips_instead_of_separating():
    """The example's post with the model's lengths L = L0 + N_a / k_axial: in the step after the
    contact touches down, holding it stuck needs a pulling force; it slips instead (and lands
    where the contact-adapted model's frictional statics puts it: f_n = 0.528053 N, f_t =
    -0.158416 N, tests/test_friction.py's scene)."""
    F = np.array([0.164, 51.444])
    length = lambda f: [1.0 + f.sum() / 300.0]  # noqa: E731
    couple = lambda f: [0.05 * (f[1] - f[0])]  # noqa: E731
    post = [((0.223671, 0.223591), 0.179477)]
    first = exact_rod(length(0.5 * F), 1.0, couple(0.5 * F), post, friction=0.3, steps=10)
    sol = exact_rod(length(0.55 * F), 1.0, couple(0.55 * F), post, friction=0.3, previous=first)
    assert sol.converged, sol.message
    (c,) = sol.contacts
    assert c.state == "slip"
    assert c.force == pytest.approx(0.528053, rel=1e-5)
    assert c.friction_force == pytest.approx(-0.3 * c.force, rel=1e-12)
