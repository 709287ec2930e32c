"""The contact-adapted curvature (issue 19): each module split at its contacts.

References: the exact elastic rod (smoothcurve.reference.exact_rod, shooting with SciPy) and
model.md §11's values for the built-in example's forces.
"""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve._core.jit import jit as package_jit
from smoothcurve._core.jit import quick
from smoothcurve.cli import main
from smoothcurve.contact import adapted as _adapted
from smoothcurve.contact.shapes import gaps
from smoothcurve.io.config import ConfigError, example_path, load_problem, parse_problem
from smoothcurve.model.pieces import structure
from smoothcurve.planning import plan as _planning

pytest.importorskip("scipy")
from smoothcurve.reference import exact_rod  # noqa: E402

FORCES = np.array([0.164, 51.444])  # model.md §11: the example's planted forces [N]
CENTER, RADIUS = np.array([0.223671, 0.223591]), 0.179477
# the exact rod under these forces, as tests/test_exact_rod.py finds it (model.md §11, as
# corrected 2026-12-25, prints the same to 7 digits)
ROD_TIP = np.array([0.2838626, 0.7578494, 2.7000979])  # [m, m, rad]
ROD_CONTACT = (0.2779008, 5.958296)  # s/L and force [N]


def _adapted_statics(n_modes: int):
    seg = sc.Segment(n_modes=n_modes)
    obstacles = sc.Obstacles.from_list([(tuple(CENTER), RADIUS)])
    sol = sc.solve_statics(seg, FORCES, obstacles)
    contacts = [(0, s, f, k) for s, f, k in sol.contacts]
    return seg, sol, _adapted.refine_statics(seg, FORCES[None], obstacles, sol.q, contacts)


@pytest.fixture(scope="module")
def rod():
    L = 1.0 + FORCES.sum() / 300.0
    return exact_rod(L, 1.0, 0.05 * (FORCES[1] - FORCES[0]), obstacles=[(CENTER, RADIUS)])


def test_the_reference_rod_is_the_one_of_test_exact_rod(rod):
    assert np.allclose(rod.tip_pose, ROD_TIP, atol=2e-6)
    assert len(rod.contacts) == 1
    L = 1.0 + FORCES.sum() / 300.0
    assert rod.contacts[0].s / L == pytest.approx(ROD_CONTACT[0], abs=2e-6)
    assert rod.contacts[0].force == pytest.approx(ROD_CONTACT[1], rel=1e-5)


@pytest.mark.slow
def test_adapted_statics_lands_on_the_exact_rod_where_the_global_model_misses(rod):
    seg, sol, ref = _adapted_statics(3)
    L0 = 1.0
    glob = np.linalg.norm(np.asarray(sol.tip_pose)[:2] - rod.tip_pose[:2])
    adapted = np.linalg.norm(ref.tip_pose[:2] - rod.tip_pose[:2])
    assert glob > 2e-2 * L0  # the global model: 25 mm off on this rod (model.md §11)
    assert adapted < 1e-6 * L0  # measured 8.8e-8 m (README: about 1e-7 m)
    assert ref.residual < 1e-12
    # the contact: same arc and force as the rod's (|F| along the outward normal); measured
    # 2.1e-7 in s/L and 8.5e-7 relative in the force
    L = ref.pieces.length.sum()
    assert ref.contact_sigma[0] == pytest.approx(rod.contacts[0].s / L, abs=1e-5)
    assert abs(ref.contact_force[0]) == pytest.approx(rod.contacts[0].force, rel=1e-5)
    assert ref.repulsion_ok and ref.min_gap > -1e-9


@pytest.mark.slow
def test_curvature_is_continuous_at_the_break_and_an_arc_beyond_it():
    seg, _, ref = _adapted_statics(3)
    a, ell = ref.pieces.alpha, ref.pieces.length
    n = a.shape[1]
    assert n == seg.n_modes + _adapted.PIECE_EXTRA_MODES
    left = a[0] @ np.ones(n) / ell[0]
    right = a[1] @ ((-1.0) ** np.arange(n)) / ell[1]
    assert left == pytest.approx(right, rel=1e-12)
    # beyond the last contact the moment is M_a alone: curvature M_a / EI (model.md §11)
    m_a = 0.05 * (FORCES[1] - FORCES[0])
    assert a[1, 0] / ell[1] == pytest.approx(m_a / 1.0, rel=1e-4)
    # the pieces tile the module and their lengths add up to L
    assert ref.pieces.sigma[0, 0] == 0.0 and ref.pieces.sigma[-1, 1] == 1.0
    assert ref.pieces.sigma[0, 1] == ref.pieces.sigma[1, 0]
    assert ell.sum() == pytest.approx(1.0 + FORCES.sum() / 300.0, rel=1e-13)


@pytest.mark.slow
def test_adding_modes_per_piece_converges_to_the_exact_rod(rod):
    errors = []
    for n in (1, 2, 3):  # the body's n_modes; each piece has n + PIECE_EXTRA_MODES
        _, _, ref = _adapted_statics(n)
        errors.append(np.linalg.norm(ref.tip_pose[:2] - rod.tip_pose[:2]))
    assert errors[1] < errors[0] / 5 and errors[2] < errors[1] / 5, errors


@package_jit
@quick
def _pieces_of(seg, lay, x, fmax, fcmax):
    """The piece arm and the pieces' Q of x (:func:`smoothcurve.contact.adapted._shape`), one
    program
    instead of one per eager operation."""
    _, arm, Q, _, _, _ = _adapted.configuration(seg, lay, x, fmax, fcmax)
    return arm, Q


def test_the_initial_pieces_reproduce_the_global_curvature():
    """Each piece starts with its share of the global polynomial, which is exact."""
    seg = sc.Segment()
    q = np.array([2.6, 0.8, -0.9, 1.17])
    lay, c = structure(1, (0,)), np.array([0.3])
    x = _adapted.start_vector(seg, lay, q, FORCES, c, np.array([1.0]), np.ones(1), 1.0)
    arm, Q = _pieces_of(seg, lay, x, np.ones(1), 1.0)
    Q = np.array(Q)
    Q[:, -1] = np.array([0.3, 0.7]) * q[-1]  # the global q's length
    tip = np.asarray(sc.tip_pose(arm, Q))
    assert np.allclose(tip, np.asarray(sc.tip_pose(seg, q)), atol=1e-12)


@pytest.fixture(scope="module")
def on_the_rod():
    """The built-in example (the default of ``example_path`` and of ``--example``), planned with
    the default model."""
    assert example_path() == example_path("on_the_rod")
    problem, settings = load_problem(example_path())
    assert settings["model"] == "contact-adapted"
    return problem, sc.plan(problem, jax.random.key(0), 16)


def test_the_default_plan_of_the_example_holds_on_the_exact_rod(on_the_rod):
    problem, r = on_the_rod
    assert r.status == sc.PlanStatus.SOLVED and r.model == "contact-adapted"
    assert r.verification.holds
    rod = r.verification.exact_rod
    # measured (keys 0-2 alike): the plan's forces land 5.1e-8 m from the target on the rod
    # (README: 5e-8 L0), the rod's tip 8.8e-8 m from the plan's, the forces 2.3e-6 N off
    assert rod["converged"] and rod["tip_deviation_m"] <= 1e-6 * 1.0
    assert rod["plan_difference_m"] < 1e-6
    f = np.asarray(r.forces)
    assert np.all(f >= 0.0) and np.all(f <= problem.force_max)
    np.testing.assert_allclose(f, FORCES, rtol=0, atol=1e-4)  # the planted forces
    assert r.summary().count("model: contact-adapted (2 pieces)") == 1


def test_the_starts_are_counted_in_the_adapted_model_and_hold_on_the_rod(on_the_rod):
    """Every start is solved again in the adapted model: its verdicts are the adapted model's,
    and a start it calls solved lands on the target on the exact rod (an independent solve of
    each sampled start's forces), where the global model, for the same starts, solves none."""
    problem, r = on_the_rod
    st = r.starts
    assert r.n_solved == int(np.sum(st["status"] == sc.PlanStatus.SOLVED))
    assert r.n_solved >= 0.3 * r.n_starts  # measured 15 of 16 (64 starts: 62)
    assert not np.any(st["global_status"] == sc.PlanStatus.SOLVED)  # 7.8 mm off the rod
    assert r.summary().startswith("status: solved") and (
        f"starts: {r.n_solved} of {r.n_starts} solved in the contact-adapted model" in r.summary()
    )
    target = np.asarray(problem.target)
    for i in np.flatnonzero(st["status"] == sc.PlanStatus.SOLVED)[:4]:
        F = r.adapted_starts["forces"][i].ravel()
        L = 1.0 + F.sum() / 300.0
        rod = exact_rod(L, 1.0, 0.05 * (F[1] - F[0]), obstacles=[(CENTER, RADIUS)])
        assert rod.converged and np.hypot(*(rod.tip_pose[:2] - target[:2])) < 1e-4, i
    assert r.best in np.flatnonzero(st["status"] == sc.PlanStatus.SOLVED)


# every obstacle's gap at each point (k, 2): one program, not one per eager operation
_gaps_along = package_jit(quick(jax.vmap(gaps, in_axes=(None, 0))))


def test_adapted_plan_json_carries_model_pieces_and_backbone(on_the_rod):
    _, r = on_the_rod
    d = json.loads(json.dumps(r.to_dict()))
    assert d["model"] == "contact-adapted" and d["schema"] == 2
    assert "q" not in d and "q" not in d["modules"][0]  # no global shape beside the pieces
    (module,) = d["modules"]
    pieces = module["pieces"]
    assert len(pieces) == 2 and pieces[0]["sigma"][1] == pieces[1]["sigma"][0]
    assert module["length"] == pytest.approx(sum(p["length"] for p in pieces), abs=1e-15)
    np.testing.assert_allclose(module["tip_pose"], d["tip_pose"], rtol=0, atol=1e-12)
    assert pieces[0]["sigma"][1] == pytest.approx(d["contacts"][0]["sigma"], abs=1e-12)
    backbone = np.asarray(d["backbone"][0])
    assert backbone.shape == (201, 2)
    assert np.allclose(backbone[-1], d["tip_pose"][:2], atol=1e-12)
    obstacles = sc.Obstacles.from_list([(tuple(CENTER), RADIUS)])
    g = np.asarray(_gaps_along(obstacles, backbone))
    assert g.min() > -1e-9


def test_the_global_model_cannot_plan_the_rods_target(on_the_rod):
    problem, _ = on_the_rod
    r = sc.plan(problem, jax.random.key(0), 16, model="global")
    assert r.status == sc.PlanStatus.NOT_REACHED and r.model == "global"
    assert r.position_error > 1e-3


def test_model_key_and_flag_are_checked(tmp_path):
    text = example_path("on_the_rod").read_text()
    import tomllib

    data = tomllib.loads(text)
    data["solver"]["model"] = "spline"
    with pytest.raises(ConfigError, match="solver.model"):
        parse_problem(data)
    with pytest.raises(ValueError, match="model must be one of"):
        sc.plan(load_problem(example_path("behind_obstacle"))[0], 0, 4, model="spline")
    with pytest.raises(SystemExit):
        main(["plan", "--example", "--model", "spline"])


@pytest.mark.slow
def test_an_arm_plan_holds_on_the_exact_rod():
    """Three modules: more forces than pose coordinates, so the adapted model reaches a target
    planted in the global model exactly, and the exact rod confirms it."""
    problem, _ = load_problem(example_path("three_modules"))
    r = sc.plan(problem, jax.random.key(0), 16, model="contact-adapted")
    assert r.status == sc.PlanStatus.SOLVED and r.verification.holds
    assert r.position_error < 1e-6 * 1.0 and r.heading_error < 1e-6
    (contact,) = r.contacts
    expected = sorted([0, 1, 2, contact.module])  # each module, and one more for the break
    assert r.pieces.module.tolist() == expected
    rod = r.verification.exact_rod
    length = float(np.sum(np.asarray(r.q)[:, -1]))
    assert rod["converged"] and rod["tip_deviation_m"] < 1e-5 * length
    F = np.asarray(r.forces)
    assert np.all(F >= 0.0) and np.all(F <= np.reshape(np.asarray(problem.force_max), (-1, 1)))
    d = r.to_dict()
    assert d["model"] == "contact-adapted"
    assert [len(m["pieces"]) for m in d["modules"]].count(2) == 1
    np.testing.assert_allclose(d["modules"][-1]["tip_pose"], d["tip_pose"], rtol=0, atol=1e-12)
    assert np.asarray(d["backbone"]).shape == (3, 201, 2)


def test_follower_force_is_refused_by_the_adapted_model():
    problem, _ = load_problem(example_path("behind_obstacle"))
    follower = problem.__class__(
        segment=sc.Segment(follower_force=True), target=problem.target, obstacles=problem.obstacles
    )
    with pytest.raises(ValueError, match="follower_force"):
        sc.plan(follower, 0, 4, model="contact-adapted")
    # by default a follower-force segment plans in the global model; every other, adapted
    assert _planning.check_model(None, follower) == "global"
    assert _planning.check_model(None, problem) == "contact-adapted"
    assert load_problem(example_path("behind_obstacle"))[1]["model"] == "global"


# a second target on the same obstacle: the adapted equilibrium of other forces (a contact at
# s/L 0.274 with 5.24 N, the tip (0.339, 0.777) m, heading 2.553 rad)
OTHER_FORCES = np.array([2.0, 50.0])


@pytest.mark.slow
def test_plan_batch_refines_each_problem(on_the_rod):
    """Two different problems in one batch: each result is its own problem's plan (its own
    target reached, its own planted forces found), not the other's."""
    problem, single = on_the_rod
    _, other = sc.solve_statics_adapted(problem.segment, OTHER_FORCES, problem.obstacles)
    assert len(other.contacts) == 1
    shifted = problem.__class__(
        segment=problem.segment,
        target=np.asarray(other.tip_pose),
        obstacles=problem.obstacles,
        force_max=problem.force_max,
        contact_force_max=problem.contact_force_max,
    )
    assert np.linalg.norm(np.asarray(shifted.target)[:2] - np.asarray(problem.target)[:2]) > 0.05
    batch = sc.plan_batch([problem, shifted], [0, 0], 16, model="contact-adapted")
    planted = [FORCES, OTHER_FORCES]
    for r, own, forces in zip(batch, [problem, shifted], planted, strict=True):
        assert r.problem is own
        assert r.status == sc.PlanStatus.SOLVED and r.model == "contact-adapted"
        assert r.verification.holds and r.verification.exact_rod is None
        # measured (keys 0 and 1): forces within 2.3e-6 N, tips within 3.8e-8 m of their own
        np.testing.assert_allclose(r.forces, forces, rtol=0, atol=1e-4)
        assert np.linalg.norm(np.asarray(r.tip_pose)[:2] - np.asarray(own.target)[:2]) < 1e-6
    np.testing.assert_allclose(batch[0].forces, single.forces, rtol=0, atol=1e-6)
    (k,) = batch[1].contacts
    assert k.sigma == pytest.approx(other.contacts[0][0], abs=1e-6)  # measured 1e-9


@pytest.mark.parametrize("obstacles", [[], [((3.0, 3.0), 0.2)]], ids=["none", "far"])
def test_adapted_statics_without_contact_is_the_exact_arc(obstacles):
    """No contact (no obstacle, or one out of reach): one piece per module, and the tip of the
    closed-form arc, L = L0 + (N1 + N2) / k, turn d (N2 - N1) L / EI (model.md §3)."""
    seg = sc.Segment()
    n1, n2 = 1.0, 10.0
    sol, ref = sc.solve_statics_adapted(seg, [n1, n2], obstacles)
    L = seg.L0 + (n1 + n2) / seg.k_axial
    turn = seg.d * (n2 - n1) * L / seg.EI
    arc = [L * np.sin(turn) / turn, L * (1 - np.cos(turn)) / turn, turn]
    assert ref.residual < 1e-12 and len(ref.pieces.module) == 1 and not ref.contacts
    np.testing.assert_allclose(ref.tip_pose, arc, atol=1e-12)
    np.testing.assert_allclose(sol.tip_pose, arc, atol=1e-12)


def test_a_contact_free_answer_has_no_break_but_its_contacts():
    """A target that a free arc reaches, beside a far obstacle: every contact slot is unused,
    and the answer's pieces are its modules alone (the plain splits of the slots merged and
    the plan solved again), the tip that arc's (closed form, model.md §7)."""
    seg = sc.Segment()
    F = np.array([5.0, 30.0])
    L = seg.L0 + F.sum() / seg.k_axial
    t = seg.d * (F[1] - F[0]) * L / seg.EI  # the arc's turn [rad]
    target = (L * np.sin(t) / t, L * (1 - np.cos(t)) / t, t)
    problem = sc.PlanningProblem(seg, target, [((-1.0, -1.0), 0.2)])
    r = sc.plan(problem, 0, 8)
    assert r.status == sc.PlanStatus.SOLVED and r.model == "contact-adapted"
    assert r.contacts == [] and r.pieces.module.tolist() == [0]
    assert np.linalg.norm(np.asarray(r.tip_pose)[:2] - np.asarray(target[:2])) < 1e-8
    np.testing.assert_allclose(r.forces, F, atol=1e-5)
