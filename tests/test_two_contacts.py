"""Walls, boxes and several contacts (issue 13): planted scenarios held by the statics, and the
wall-and-post example planned with two contacts at once."""

import jax.numpy as jnp
import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve.io.config import load_problem
from smoothcurve.testing.scenarios import planted_suite


@pytest.mark.parametrize(
    "kinds", [("wall",), ("box",), ("circle", "circle"), ("wall", "circle")], ids="-".join
)
@pytest.mark.slow
def test_planted_scenarios_of_every_kind_are_held_by_the_statics(kinds):
    """Each planted equilibrium, its forces applied among its obstacles from its own shape, is
    held stably with one contact per obstacle at the planted arc and force."""
    for s in planted_suite(3, seed=1, kinds=kinds):
        p = s.problem
        assert p.n_contacts == len(kinds)
        assert [o["type"] for o in p.obstacles.to_json()] == [
            {"wall": "halfplane"}.get(k, k) for k in kinds
        ]
        sol = sc.solve_statics(p.segment, s.forces, p.obstacles, q0=s.q)
        assert sol.status == sc.StaticsStatus.SOLVED, sol.reason
        assert sol.stable
        np.testing.assert_allclose(np.asarray(sol.tip_pose), np.asarray(p.target), atol=1e-9)
        got = sorted(sol.contacts, key=lambda c: c[0])
        assert [c[2] for c in got] == list(range(len(kinds)))
        np.testing.assert_allclose([c[0] for c in got], s.contact_sigma, atol=1e-7)
        np.testing.assert_allclose([c[1] for c in got], s.contact_force, rtol=1e-6)


@pytest.mark.slow
def test_the_wall_and_post_example_is_planned_with_two_contacts():
    problem, settings = load_problem("smoothcurve/examples/wall_and_post.toml")
    assert problem.n_contacts == 2
    r = sc.plan(problem, settings["seed"], settings["starts"], model="global")
    assert r.status == sc.PlanStatus.SOLVED, r.summary()
    assert r.verification is not None and r.verification.holds
    assert sorted(c.obstacle for c in r.contacts) == [0, 1]  # the wall and the post
    assert all(abs(c.force) > 0.1 for c in r.contacts)
    assert r.position_error <= 1e-3 * float(problem.segment.L0)
    # the planted forces are the answer: N_a1 = 0, N_a2 = 20 N
    np.testing.assert_allclose(r.forces, [0.0, 20.0], atol=1e-3)
    out = r.to_dict()
    assert [o["type"] for o in out["obstacles"]] == ["halfplane", "circle"]
    # the contact points sit on their obstacles and the backbone clears both
    for c in r.contacts:
        p = jnp.asarray(sc.point(problem.segment, r.q, c.sigma))
        gap = sc.signed_distance(
            [sc.HalfPlane(**{k: v for k, v in out["obstacles"][0].items() if k != "type"}),
             sc.Circle((0.6594, 0.4363), 0.1)][c.obstacle],
            p,
        )  # fmt: skip
        assert abs(float(gap)) < 1e-7


@pytest.mark.slow
def test_two_contacts_get_the_longer_budget_and_one_contact_keeps_its_own():
    from smoothcurve.planning import solve as _solve

    one = planted_suite(1, seed=1, kinds=("wall",))[0].problem
    two = planted_suite(1, seed=1, kinds=("wall", "circle"))[0].problem
    assert _solve._default_options(None, True, one) == _solve.PLAN_OPTIONS
    got = _solve._default_options(None, True, two)
    assert (got.max_steps, got.max_inner_steps) == (8, 10)
    assert got.rho_init == _solve.PLAN_OPTIONS.rho_init  # only the step counts differ
    assert _solve._default_options(None, False, two) == _solve.FREE_PLAN_OPTIONS
