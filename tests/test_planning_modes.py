"""The planner at more curvature modes than the report's three (n_modes = 6 and 8).

A target is only reachable in the model that can reach it: with one contact on a fixed
obstacle the equilibria that touch it form a two-parameter family (the actuator forces, once
the contact sits at a gap minimum on the obstacle), so the reachable tip poses are a surface in
the three-dimensional pose space, and it moves with n_modes. The built-in example's target was
planted with n_modes = 3; at n_modes >= 4 every start ends at the same nearest answer, 13-15 mm
off (the exact rod, which more modes approach, misses it by 15 mm: on_the_rod.toml). So the
example scene at n_modes = 6 is planned with the target the exact rod reaches (on_the_rod.toml),
and the planted targets are planted at the n_modes they are planned with.
"""

import dataclasses

import numpy as np
import pytest
from helpers import contact_is_real

import smoothcurve as sc
from smoothcurve.io.config import load_problem
from smoothcurve.io.files import example_path
from smoothcurve.testing.scenarios import planted_suite

pytestmark = pytest.mark.slow  # the whole file is in the slow tier

N_STARTS = 64
N_PLANTED = 4  # planted targets per n_modes (the first of the 20-scenario suite, seed 0)


def _at(problem, n_modes):
    return dataclasses.replace(problem, segment=sc.Segment(n_modes=n_modes))


def _example(name):
    return load_problem(example_path(name))[0]


def _check_solved(problem, result):
    """SOLVED, and what that means recomputed from the public model functions."""
    assert result.status == sc.PlanStatus.SOLVED, result.status
    seg = problem.segment
    L0 = float(seg.L0)
    q, forces = np.asarray(result.q), np.asarray(result.forces)
    assert q.shape == (seg.n_modes + 1,)
    assert result.position_error <= 1e-3 * L0
    assert result.heading_error <= 1e-2
    tip = np.asarray(sc.tip_pose(seg, q))
    target = np.asarray(problem.target)
    assert np.hypot(*(tip[:2] - target[:2])) <= 1e-3 * L0
    assert abs(np.angle(np.exp(1j * (tip[2] - target[2])))) <= 1e-2
    assert result.contacts, "the targets are behind the obstacle: the plan must lean on it"
    contacts = ([k.sigma for k in result.contacts], [k.force for k in result.contacts])
    r = sc.equilibrium_residual(seg, q, forces, contacts=contacts)
    assert np.max(np.abs(np.asarray(r))) <= 1e-8 * float(seg.EI / seg.L0)
    assert np.all(forces >= 0) and np.all(forces <= float(problem.force_max) + 1e-12)
    pts = np.asarray(sc.backbone(seg, q, 3001))
    for c, rad in zip(
        np.asarray(problem.obstacles.centers), np.asarray(problem.obstacles.radii), strict=True
    ):
        assert (np.linalg.norm(pts - c, axis=1) - rad).min() >= -1e-9 * L0
    for k in result.contacts:
        assert contact_is_real(problem, q, k)


def test_example_scene_solves_at_six_modes():
    problem = _at(_example("on_the_rod"), 6)
    result = sc.plan(problem, 0, N_STARTS, model="global")
    _check_solved(problem, result)
    assert result.verification is not None and result.verification.holds
    assert result.n_solved >= N_STARTS // 2  # most starts, not one lucky start


def test_example_target_planted_at_three_modes_is_out_of_reach_at_six():
    """The example's own target is off the six-mode model's reachable surface: every start that
    ends on a feasible equilibrium ends at the same nearest answer, about 14 mm off, with the
    first actuator at its bound 0 (the same program as the test above: no second compile)."""
    result = sc.plan(_at(_example("behind_obstacle"), 6), 0, N_STARTS, verify=False, model="global")
    assert result.status == sc.PlanStatus.NOT_REACHED
    reached = result.starts["status"] == sc.PlanStatus.NOT_REACHED
    assert reached.sum() >= N_STARTS // 2
    err = result.starts["position_error"][reached]
    assert np.all(err > 5e-3) and np.ptp(err) < 1e-4  # one answer, far beyond the 1 mm tolerance
    assert float(result.forces[0]) <= 1e-6 * float(result.problem.force_max)


# n_modes = 6: the program of the example scene's tests above (the same PlanningProblem.key and
# start count), so it checks planted targets at a second n_modes without a compile of its own;
# n_modes = 4 (a third compile of the 64-start planner, ~45 s on 2 cores) added little to 6 and 8
@pytest.mark.parametrize("n_modes", [6, 8])
def test_planted_targets_solve(n_modes):
    suite = planted_suite(N_PLANTED, seed=0, segment=sc.Segment(n_modes=n_modes))
    for i, scenario in enumerate(suite):
        # not verified (the example's test is): the checks below are independent anyway
        result = sc.plan(scenario.problem, i, N_STARTS, verify=False, model="global")
        _check_solved(scenario.problem, result)
        assert result.n_solved >= N_STARTS // 4, (i, result.n_solved)
