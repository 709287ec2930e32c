"""Contact off: the plan is SOLVED or NOT_REACHED with a backbone that clears every obstacle on
the dense check, never PENETRATION from an arc that grazes an obstacle between check points."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import smoothcurve as sc
from smoothcurve.contact.shapes import gaps, min_gap, min_gap_jit
from smoothcurve.model import body
from smoothcurve.planning.formulation import check_panels

N_STARTS = 8
FREE = (sc.PlanStatus.SOLVED, sc.PlanStatus.NOT_REACHED)

# The checks below, each one compiled program (arrays as arguments): the package's functions
# run eagerly compile every operation they hold as a program of its own.
_tip_pose = jax.jit(body.tip_pose)


@functools.partial(jax.jit, static_argnums=3)
def _check_and_dense_gaps(seg, q, obstacles, n_panels):
    """The smallest gap at the solve's check points, and the dense (1001-point) smallest gap."""
    pts = body.grid_points(seg, q, n_panels)
    check = jax.vmap(lambda p: gaps(obstacles, p))(pts)
    return jnp.min(check), min_gap(seg, q, obstacles, 1001)[0]


def _segment_case():
    """The contact-free arc to the target passes through a small circle that sits between two
    of the 4 check points (before the witnesses: PENETRATION, 0.03 L0 deep, at every start)."""
    forces = np.array([10.0, 35.0])
    L = 1.0 + forces.sum() / 300.0
    t = 0.05 * (forces[1] - forces[0]) * L

    def arc(s):
        return [L * np.sin(t * s) / t, 2 * L * np.sin(t * s / 2) ** 2 / t]

    target = [*arc(1.0), t]
    problem = sc.PlanningProblem(sc.Segment(), target, [(arc(0.375), 0.03)], n_check=4)
    q_target = jnp.array([t, 0.0, 0.0, L])
    return problem, q_target


def _check_points_miss(problem, q):
    """Every check point of the solve clears the obstacles at q, while the dense check does not."""
    seg = problem.segment
    check, dense = _check_and_dense_gaps(seg, q, problem.obstacles, check_panels(problem))
    return float(check) > 0.0 and float(dense) < -0.01 * float(body.length_scale(seg))


@pytest.mark.slow
def test_contact_free_plan_clears_the_obstacles():
    problem, q_target = _segment_case()
    seg = problem.segment
    L0 = float(body.length_scale(seg))
    # the case can fail: the shape that reaches the target is invisible to the check points
    tip = np.asarray(_tip_pose(seg, q_target))
    np.testing.assert_allclose(tip, np.asarray(problem.target), atol=1e-12)
    assert _check_points_miss(problem, q_target)
    res = sc.plan(problem, jax.random.key(0), N_STARTS, contact=False, verify=False, model="global")
    assert res.status in FREE, res.status
    assert res.contacts == [] and not res.contact_enabled
    gap = float(min_gap_jit(seg, jnp.asarray(res.q), problem.obstacles, 1001)[0])
    assert gap >= -1e-9 * L0
    # no start penetrates either: each converged start is held off by the witness rows
    assert np.all(res.starts["status"] != sc.PlanStatus.PENETRATION)
    # the target needs the circle's room: not reached, and the tip stays clearly off it
    assert res.status == sc.PlanStatus.NOT_REACHED and res.position_error > 0.05 * L0
    # a contact-free plan is an equilibrium of its forces alone
    r = sc.equilibrium_residual(seg, jnp.asarray(res.q), jnp.asarray(res.forces))
    assert np.max(np.abs(np.asarray(r))) <= 1e-8 * float(body.moment_scale(seg))


@pytest.mark.slow
def test_when_every_arc_to_the_target_penetrates_the_answer_still_clears():
    """A planted two-post scene (the two-post suite's scenario 0): the target needs a strong
    clockwise bend, and every arc that bends so far sweeps through the small post beside the
    base. Before the fallback on a share of the forces, every start ended PENETRATION."""
    problem = sc.PlanningProblem(
        sc.Segment(),
        [-0.21263136, -0.71185231, -2.43863659],
        [
            ((0.2052999083, -0.1281550208), 0.0763483431),
            ((0.1106753330, -0.7756298178), 0.1794768384),
        ],
        n_contacts=2,
    )
    res = sc.plan(problem, jax.random.key(0), N_STARTS, contact=False, verify=False, model="global")
    assert all(sc.PlanStatus(int(s)) in FREE for s in res.starts["status"])
    assert res.status == sc.PlanStatus.NOT_REACHED
    gap = float(min_gap_jit(problem.segment, jnp.asarray(res.q), problem.obstacles, 5001)[0])
    assert gap >= -1e-9
    assert res.position_error > 0.1  # honestly not reached: the target needs the post
    assert np.max(res.forces) > 10.0  # and not simply the unpressurised rest shape
