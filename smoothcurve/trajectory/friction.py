"""Trajectories with Coulomb friction, in the contact-adapted model (docs/trajectories.md).

With friction an equilibrium depends on how it was loaded, so a frictional plan
(:func:`smoothcurve.plan`, :mod:`smoothcurve.planning.friction`) is already a schedule: waypoints
of actuator forces, followed from rest in straight legs. A trajectory cuts those legs into steps
and follows them:

1. the plan of the target gives the waypoints W_1 .. W_L [N] (``PlanResult.friction``);
2. the first leg, from rest to W_1, is cut into ``n_steps`` equal steps, or more where the rate
   limit needs them (|N_k - N_{k-1}| <= ``max_force_step`` for every actuator); every later leg
   takes steps of at most that size (at least one step a leg);
3. the steps are followed from rest with the frictional statics, one load step each: step k is
   :func:`smoothcurve.statics.friction.solve_frictional` of step k's forces from step k - 1's
   equilibrium (its contacts' stick states and material points), which finds the stick/slip
   pattern, the releases and the touchdowns afresh. Every step is then a frictional equilibrium
   reached from the one before, by construction.

The trajectory is executable when every step solves and the last step lands within the plan
tolerances (``Tolerances.position`` L0, ``Tolerances.heading``) of the target and within
``Tolerances.verify_position`` L0 of the plan's planned tip. A step whose statics fails stops the
schedule there (the result holds the steps up to it).

Lengths in m, forces in N, angles in rad.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .._core.names import Model
from .._core.results import RESULTS
from .._core.tolerances import Tolerances
from ..model import body
from ..planning.friction import contacts_of, pose_error
from ..planning.result import PlanResult
from ..statics.friction import solve_frictional
from .adapted import pieces_deviation
from .result import TrajectoryResult

RATE_SLACK = 1e-9  # relative: a step's force change within this above the rate keeps it


@dataclasses.dataclass(frozen=True)
class FrictionalVerification:
    """A frictional schedule followed from rest with the frictional statics, step by step.

    Arrays and lists have one entry per step k = 1..K (the steps followed: up to the first
    failing one).

    Attributes:
        statics_status: each step's :class:`RESULTS` name (the frictional statics').
        statics_reason: why a step's statics failed ("" where it solved).
        states: each step's contacts' states ("stick", "slip" or "separated"), base to tip.
        friction_used: each step's contacts' |f_t| / (mu f_n).
        tip_difference: |the last step's tip - the plan's planned tip| [m].
        deviation: the largest distance [m] between the last step's backbone and the plan's.
        tolerance: the largest tip difference allowed [m] (``Tolerances.verify_position`` x
            the arm's rest length).
        position_error, heading_error: the last step's tip error from the target [m], [rad].
        reached: the last step is within the plan tolerances of the target.
        executable: every step solved, the last reaches the target and lands on the plan.
        first_failure: the first failing step k (1-based like the steps), or None.
        failure: "statics failed", "not reached" (the last step misses the target), "jumped"
            (it lands elsewhere than the plan's equilibrium) or "".
        exact_rod: None (the exact rod is not applied along a frictional schedule).
    """

    statics_status: list
    statics_reason: list
    states: list
    friction_used: list
    tip_difference: float
    deviation: float
    tolerance: float
    position_error: float
    heading_error: float
    reached: bool
    executable: bool
    first_failure: int | None
    failure: str
    exact_rod: dict | None = None

    @property
    def max_deviation(self) -> float:
        return float(self.deviation)

    @property
    def reason(self) -> str:
        if self.executable:
            return ""
        k = self.first_failure
        if self.failure == "statics failed":
            why = self.statics_reason[k - 1]
            return (
                f"step {k}: the frictional statics from step {k - 1} ends "
                f"{self.statics_status[k - 1]}" + (f" ({why})" if why else "")
            )
        if self.failure == "not reached":
            return (
                f"step {k}: the followed schedule ends {self.position_error:.3g} m, "
                f"{self.heading_error:.3g} rad from the target (beyond the plan tolerances)"
            )
        return (
            f"step {k}: the followed schedule lands {self.tip_difference:.3g} m from the plan's "
            f"planned tip (beyond {self.tolerance:.1g} m): it reaches another equilibrium"
        )

    def to_dict(self) -> dict:
        return {
            "executable": bool(self.executable),
            "first_failure": self.first_failure,
            "failure": self.failure,
            "reason": self.reason,
            "followed": "every step from the previous one, with the frictional statics",
            "max_deviation": self.max_deviation,
            "tip_difference": self.tip_difference,
            "tolerance": self.tolerance,
            "reached": bool(self.reached),
            "statics_status": list(self.statics_status),
            "states": [list(s) for s in self.states],
            "friction_used": [[float(v) for v in u] for u in self.friction_used],
            "exact_rod": self.exact_rod,
        }


def cut_schedule(schedule, n_steps: int, rate: float | None):
    """The steps of a frictional schedule (module docstring, step 2).

    Args:
        schedule: (L, M, 2) waypoints [N], followed from rest in straight legs.
        n_steps: the least number of steps of the first leg, >= 1.
        rate: the largest change of an actuator force a step [N], or None.

    Returns:
        (forces (K + 1, M, 2) [N], row 0 rest; leg_steps: the steps of each leg).
    """
    schedule = np.asarray(schedule, dtype=np.float64)
    rows, leg_steps, size = [np.zeros_like(schedule[0])], [], None
    for w in schedule:
        start = rows[-1]
        span = float(np.max(np.abs(w - start)))
        if size is None:  # the first leg sets the step size of the others
            n = max(n_steps, _count(span, rate))
            size = span / n if span > 0.0 else (rate or np.inf)
        else:
            n = max(1, _count(span, size), _count(span, rate))
        rows.extend(start + (w - start) * (i / n) for i in range(1, n + 1))
        rows[-1] = w.copy()  # the waypoint itself, not a rounded sum
        leg_steps.append(n)
    return np.stack(rows), leg_steps


def _count(span: float, size: float | None) -> int:
    """The fewest steps of at most ``size`` that cover ``span`` (1 without a size)."""
    if size is None or not np.isfinite(size) or span <= 0.0:
        return 1
    return max(1, int(np.ceil(span / size * (1.0 - RATE_SLACK))))


def follow_steps(problem, forces) -> list:
    """The frictional equilibria of a schedule's steps (``forces`` (K + 1, M, 2) [N], row 0
    rest): step 0 the arm at rest, each step k >= 1 one load step of
    :func:`solve_frictional` from step k - 1's equilibrium; the list stops at the first step
    whose statics fails (that step included)."""
    b, obstacles = problem.segment, problem.obstacles
    eqs = [solve_frictional(b, forces[0], obstacles, steps=1)]
    if not eqs[0].status.successful:
        return eqs
    for F in forces[1:]:
        eqs.append(solve_frictional(b, F, obstacles, previous=eqs[-1]))
        if not eqs[-1].status.successful:
            break
    return eqs


def verify_steps(problem, eqs, plan_result: PlanResult, tolerances: Tolerances):
    """The verdict of the followed steps ``eqs`` (step 0 rest; module docstring)."""
    b = problem.segment
    L0 = float(body.length_scale(b))
    followed = eqs[1:]
    names = [e.status.name.lower() for e in followed]
    reasons = [e.reason for e in followed]
    states = [[c.state for c in e.contacts] for e in followed]
    used = [[c.friction_used for c in e.contacts] for e in followed]
    last = eqs[-1]
    pos, head = pose_error(last.tip_pose, problem.target)
    tip_diff, _ = pose_error(last.tip_pose, plan_result.tip_pose)
    planned = plan_result.pieces
    dev = pieces_deviation(b, last.pieces, planned) if planned is not None else tip_diff
    reached = pos <= tolerances.position * L0 and head <= tolerances.heading
    tol_m = tolerances.verify_position * L0
    K = len(followed)
    if not last.status.successful:
        failure, first = "statics failed", K
    elif not reached:
        failure, first = "not reached", K
    elif tip_diff > tol_m:
        failure, first = "jumped", K
    else:
        failure, first = "", None
    return FrictionalVerification(
        statics_status=names,
        statics_reason=reasons,
        states=states,
        friction_used=used,
        tip_difference=tip_diff,
        deviation=dev,
        tolerance=tol_m,
        position_error=pos,
        heading_error=head,
        reached=bool(reached),
        executable=first is None,
        first_failure=first,
        failure=failure,
    )


def frictional_trajectory(
    problem,
    plan_result: PlanResult,
    n_steps: int,
    rate: float | None,
    tolerances: Tolerances,
) -> TrajectoryResult:
    """The trajectory of a frictional plan (module docstring): its schedule cut into steps
    and followed from rest with the frictional statics, judged by :func:`verify_steps`.

    Args:
        problem: the :class:`PlanningProblem` (contact-adapted, an obstacle with friction).
        plan_result: the frictional :class:`PlanResult` of the target (its ``friction``
            schedule); a plan without a schedule gives a result of step 0 alone.
        n_steps: the least number of steps of the first leg, >= 1.
        rate: the actuator rate [N per actuator per step], or None.
        tolerances: the plan tolerances (the target) and ``verify_position`` (the plan's tip).
    """
    b = problem.segment
    M = body.n_modules(b)
    shape = body.force_shape(b)
    plan_note = (
        ""
        if plan_result.status == RESULTS.SOLVED
        else f"the frictional plan is {plan_result.status.name.lower()}: {plan_result.message}"
    )
    t0 = time.perf_counter()
    if plan_result.friction:
        schedule = np.reshape(np.asarray(plan_result.friction["schedule"], float), (-1, M, 2))
        steps, leg_steps = cut_schedule(schedule, n_steps, rate)
    else:  # no schedule to follow: step 0 alone
        schedule, steps, leg_steps = [], np.zeros((1, M, 2)), []
    eqs = follow_steps(problem, steps)
    if not eqs[0].status.successful:
        raise ValueError(
            f"the arm at rest (straight, no pressure) is not an equilibrium among the obstacles "
            f"({eqs[0].status.name.lower()}: {eqs[0].reason}): a frictional trajectory starts "
            "there"
        )
    forces = steps[: len(eqs)].reshape((len(eqs), *shape))
    follow_s = time.perf_counter() - t0
    K = len(eqs) - 1
    q = np.stack([e.pieces.global_q(b) for e in eqs])
    tips = np.stack([np.asarray(e.tip_pose, dtype=float) for e in eqs])
    pos, head = pose_error(tips[-1], problem.target)
    if K == 0:
        verification = None
        status = RESULTS(int(plan_result.status))
        if status == RESULTS.SOLVED:  # a solved plan without a schedule has nothing to follow
            status = RESULTS.NOT_REACHED
        first = 0
    else:
        verification = verify_steps(problem, eqs, plan_result, tolerances)
        if verification.executable:
            status = RESULTS.SOLVED
        elif verification.failure == "not reached":
            status = RESULTS.NOT_REACHED
        else:
            status = RESULTS.NOT_EXECUTABLE
        first = verification.first_failure or 0
    change = np.abs(np.diff(forces.reshape(K + 1, -1), axis=0))
    smooth = float(np.sum(np.diff(q.reshape(K + 1, -1), axis=0) ** 2))
    starts = dict(
        status=np.asarray([int(status)]),
        first_failure=np.asarray([first]),
        smoothness=np.asarray([smooth]),
        model_ok=np.asarray([status == RESULTS.SOLVED]),
        step_status=np.asarray([[int(e.status) for e in eqs[1:]]], dtype=int),
    )
    friction = {
        "schedule": [np.asarray(w).tolist() for w in schedule],
        "legs": len(schedule),
        "leg_steps": leg_steps,
        "planned_steps": int(sum(leg_steps)),
        "friction": [float(v) for v in np.asarray(problem.obstacles.friction)],
        "plan_status": plan_result.status.name.lower(),
        "largest_force_step": float(change.max()) if change.size else 0.0,
    }
    return TrajectoryResult(
        problem=problem,
        status=status,
        forces=forces,
        q=q,
        contacts=[contacts_of(e) for e in eqs],
        tip_pose=tips,
        position_error=pos,
        heading_error=head,
        max_force_step=rate,
        verification=verification,
        plan=plan_result,
        starts=starts,
        n_starts=1,
        n_solved=int(status == RESULTS.SOLVED),
        n_checked=1 if K else 0,
        n_run=1,
        best=0,
        compile_s=plan_result.compile_s,
        solve_s=plan_result.solve_s,
        verify_s=plan_result.verify_s + follow_s,
        model=Model.CONTACT_ADAPTED,
        pieces=[e.pieces for e in eqs],
        model_note=plan_note,
        friction=friction,
        equilibria=eqs,
    )
