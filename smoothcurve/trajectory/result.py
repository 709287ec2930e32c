"""The outcome of a trajectory: its status, the forward statics along it, the summary and
the JSON."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._core.names import Model
from .._core.results import RESULTS
from ..model import body
from ..model.shape import Shape, shape_of
from ..planning.problem import PlanningProblem
from ..planning.result import PlanResult
from ..statics.describe import SCHEMA, body_json, contact_json, modules_json
from ..statics.friction import state_json

TrajectoryStatus = RESULTS  # a trajectory's name of the package's result codes


@dataclasses.dataclass(frozen=True)
class TrajectoryVerification:
    """The forward statics along a schedule (model.md §10).

    Step k >= 1 is solved from step k - 1's planned shape with step k's forces
    (:func:`solve_statics` with ``q0``). Arrays have one entry per step k = 1..K.

    Attributes:
        deviation: the largest distance [m] between the statics' backbone and the planned one
            (BACKBONE_SAMPLES points per module).
        stable: the statics solved and found a stable equilibrium.
        statics_status: the :class:`StaticsStatus` names.
        tolerance: the largest deviation allowed [m] (``Tolerances.verify_position`` x the
            arm's rest length).
        executable: every step lands on its planned shape and is stable.
        first_failure: the first failing step k (1-based like the steps), or None.
        failure: "jumped" (the statics lands elsewhere: snap-through or another branch),
            "unstable" (it stays, but the equilibrium is not stable), "statics failed", or "".
        exact_rod: the exact elastic rod at every step
            (:func:`smoothcurve.trajectory.adapted.exact_rod_steps`: ``max_tip_deviation_m``,
            ``worst_step``, ...), or None when it did not run.
    """

    deviation: np.ndarray
    stable: np.ndarray
    statics_status: list
    tolerance: float
    executable: bool
    first_failure: int | None
    failure: str
    exact_rod: dict | None = None

    @property
    def max_deviation(self) -> float:
        return float(np.max(self.deviation)) if self.deviation.size else 0.0

    @property
    def reason(self) -> str:
        if self.executable:
            return ""
        k = self.first_failure
        if self.failure == "jumped":
            return (
                f"step {k}: the forward statics from step {k - 1}'s shape lands "
                f"{self.deviation[k - 1]:.3g} m from the planned shape (beyond "
                f"{self.tolerance:.1g} m): it jumps (snap-through or another branch)"
            )
        if self.failure == "unstable":
            return f"step {k}: the planned shape is not a stable equilibrium"
        return f"step {k}: the forward statics fails ({self.statics_status[k - 1]})"

    def to_dict(self) -> dict:
        return {
            "executable": bool(self.executable),
            "first_failure": self.first_failure,
            "failure": self.failure,
            "reason": self.reason,
            "max_deviation": self.max_deviation,
            "tolerance": self.tolerance,
            "deviation": [float(v) for v in self.deviation],
            "stable": [bool(v) for v in self.stable],
            "exact_rod": self.exact_rod,
        }


@dataclasses.dataclass(frozen=True)
class TrajectoryResult:
    """The outcome of :func:`plan_trajectory`. Step 0 is the start; arrays have K + 1 rows.

    Attributes:
        problem: the :class:`PlanningProblem` (its target is the last step's).
        status: the :class:`TrajectoryStatus`: SOLVED only when the schedule is executable.
        forces: (K + 1, 2) or (K + 1, M, 2) actuator forces [N].
        q: (K + 1, n + 1) or (K + 1, M, n + 1) shapes.
        contacts: per step, a list of :class:`Contact` (module, sigma, force [N], obstacle).
        tip_pose: (K + 1, 3) tip poses [m, m, rad].
        position_error, heading_error: the last step's tip error [m], [rad].
        max_force_step: the rate limit [N per actuator per step], or None.
        verification: the :class:`TrajectoryVerification` of the schedule, or None when no
            schedule held in the model.
        plan: the :class:`PlanResult` of the target that the schedules were drawn towards
            (its ``n_starts`` says how many starts it ran: see ``plan_result`` of
            :func:`plan_trajectory`).
        starts: per start: ``status`` (TrajectoryStatus codes), ``first_failure`` (the
            failing step, 0 when none), ``smoothness`` (squared steps of q, summed).
        n_starts, n_solved: schedules (each path twice), and those holding in the model.
        n_run: schedules solved (all of them, unless ``stop_early`` skipped the rest, whose
            status is NOT_RUN).
        n_checked: schedules checked with the statics. best: the start returned.
        compile_s, solve_s, verify_s: seconds (the plan's included in compile_s and solve_s).
        model: the model that answers: "contact-adapted" (every step an equilibrium of the
            pieces split at that step's contacts, ``pieces``; ``q`` then holds each step's
            nearest global modes, for drawing) or "global".
        pieces: per step, the :class:`smoothcurve.contact.adapted.Pieces` (contact-adapted).
        model_note: why the global model answers where the adapted one was asked for.
        adapted: the schedules carried into the adapted model: ``tried`` and ``held`` (their
            every step holds there), or None.
        friction: with friction (:mod:`smoothcurve.trajectory.friction`): the frictional
            plan's ``schedule`` (waypoints [N]) and ``legs``, ``leg_steps`` (the steps of each
            leg), ``planned_steps``, the obstacles' ``friction`` coefficients, the plan's
            ``plan_status`` and the ``largest_force_step`` [N]; else None.
        equilibria: with friction, each step's
            :class:`~smoothcurve.statics.friction.FrictionalEquilibrium` (step 0 the arm at
            rest; pass one as ``previous`` to load on from it); its ``contacts`` carry each
            contact's ``friction_force`` [N], ``state`` and ``friction_used``.
    """

    problem: PlanningProblem
    status: TrajectoryStatus
    forces: np.ndarray
    q: np.ndarray
    contacts: list
    tip_pose: np.ndarray
    position_error: float
    heading_error: float
    max_force_step: float | None
    verification: TrajectoryVerification | None
    plan: PlanResult
    starts: dict
    n_starts: int
    n_solved: int
    n_checked: int
    n_run: int
    best: int
    compile_s: float
    solve_s: float
    verify_s: float
    model: Model = Model.GLOBAL
    pieces: list | None = None
    model_note: str = ""
    adapted: dict | None = None
    friction: dict | None = None
    equilibria: list | None = None

    def __post_init__(self):  # the model by its member, also where a caller gave its name
        object.__setattr__(self, "model", Model(self.model))

    @property
    def n_steps(self) -> int:
        return self.forces.shape[0] - 1

    @property
    def first_failure(self) -> int | None:
        """The first failing step of the returned schedule (None when none fails)."""
        if self.verification is not None and not self.verification.executable:
            return self.verification.first_failure
        k = int(self.starts["first_failure"][self.best])
        return k if k > 0 and self.status != TrajectoryStatus.SOLVED else None

    @property
    def message(self) -> str:
        msg = self.status.message
        if self.status == TrajectoryStatus.NOT_EXECUTABLE and self.verification is not None:
            return f"{msg}: {self.verification.reason}"
        k = self.first_failure
        return msg if k is None else f"{msg} (step {k})"

    def times(self, dwell_s: float = 1.0) -> np.ndarray:
        """The time [s] at each step, ``dwell_s`` per step (step 0 at 0 s)."""
        return np.arange(self.n_steps + 1) * float(dwell_s)

    def summary(self) -> str:
        lines = [
            f"status: {self.status.name.lower()} ({self.message})",
            f"steps: {self.n_steps}"
            + (
                ""
                if self.max_force_step is None
                else f", at most {self.max_force_step:g} N per actuator a step"
            ),
            *(
                self._friction_lines()
                if self.friction is not None
                else [
                    f"starts: {self.n_solved} of {self.n_run} solved hold in the global model "
                    f"({self.n_starts} in all), {self.n_checked} checked with the statics",
                    self._model_line(),
                ]
            ),
            f"last step tip pose: [{self.tip_pose[-1, 0]:.6f} m, {self.tip_pose[-1, 1]:.6f} m, "
            f"{self.tip_pose[-1, 2]:.6f} rad]",
            f"tip error: position {self.position_error:.3e} m, "
            f"heading {self.heading_error:.3e} rad",
        ]
        v = self.verification
        if v is not None and self.friction is not None:
            lines.append(
                "followed with the frictional statics, step by step from rest: "
                + ("executable" if v.executable else f"not executable: {v.reason}")
                + f" (last step {v.tip_difference:.1e} m from the plan's tip)"
            )
        elif v is not None:
            lines.append(
                "verified by forward statics: "
                + ("executable" if v.executable else f"not executable: {v.reason}")
                + f" (largest deviation {v.max_deviation:.1e} m)"
            )
            rod = v.exact_rod
            if rod is not None and "error" in rod:
                lines.append(f"exact elastic rod: not solved ({rod['error']})")
            elif rod is not None:
                L0 = float(body.length_scale(self.problem.segment))
                lines.append(
                    f"on an exact elastic rod every step's tip lands within "
                    f"{rod['max_tip_deviation_m']:.2e} m of the step's "
                    f"({rod['max_tip_deviation_m'] / L0:.1e} L0; worst step "
                    f"{rod['worst_step']})"
                    + ("" if rod["converged"] else " (the exact rod did not converge)")
                )
        lines.append(
            f"timing: compile {self.compile_s:.2f} s, solve {self.solve_s:.2f} s, "
            f"verify {self.verify_s:.2f} s"
        )
        return "\n".join(lines)

    def _friction_lines(self) -> list:
        """The summary's lines of a frictional trajectory: the schedule, the model, each
        step's stick/slip states (runs of equal steps merged) and the last step's contacts."""
        fr = self.friction
        legs = " -> ".join(
            "[" + ", ".join(f"{v:.4f}" for v in np.ravel(w)) + "] N" for w in fr["schedule"]
        )
        mu = ", ".join(f"{v:g}" for v in fr["friction"])
        lines = [
            f"friction: the plan's schedule from rest ({fr['plan_status']}): {legs or 'none'}",
            f"legs cut into {' + '.join(str(n) for n in fr['leg_steps']) or '0'} steps "
            f"(largest force step {fr['largest_force_step']:.4g} N)",
            f"model: {self.model} with Coulomb friction (mu = {mu})"
            + (f"; {self.model_note}" if self.model_note else ""),
        ]
        if self.equilibria is not None and len(self.equilibria) > 1:
            lines.append(f"contacts per step: {states_line(self.equilibria)}")
            where = body.is_arm(self.problem.segment)
            for c in self.equilibria[-1].contacts:
                lines.append(
                    "last step contact: "
                    + (f"module {c.module + 1}, " if where else "")
                    + f"sigma = {c.sigma:.4f}, force = {c.force:.4f} N, friction force = "
                    f"{c.friction_force:.4f} N ({c.state}, {100 * c.friction_used:.0f}% of the "
                    f"cone), obstacle {c.obstacle}"
                )
        return lines

    def _model_line(self) -> str:
        if self.model is not Model.GLOBAL:
            a = self.adapted
            return (
                f"model: {self.model} (every step; {a['held']} of {a['tried']} schedules "
                "carried over hold there)"
            )
        return "model: global" + (f" ({self.model_note})" if self.model_note else "")

    def shape(self, k: int) -> Shape:
        """Step k's shape in the answering model (:mod:`smoothcurve.model.shape`)."""
        pieces = None if self.pieces is None else self.pieces[k]
        return shape_of(self.problem.segment, self.q[k], pieces)

    def to_dict(self, dwell_s: float | None = None) -> dict:
        seg = self.problem.segment
        steps = []
        for k in range(self.n_steps + 1):
            steps.append(
                {
                    "step": k,
                    **({} if dwell_s is None else {"time_s": k * float(dwell_s)}),
                    "modules": modules_json(self.shape(k), self.forces[k]),
                    "contacts": self._contacts_json(k),
                    "tip_pose": [float(v) for v in self.tip_pose[k]],
                }
            )
        v = self.verification
        return {
            "schema": SCHEMA,
            "status": self.status.name.lower(),
            "message": self.message,
            "model": self.model,
            **({"model_note": self.model_note} if self.model_note else {}),
            **({"adapted": self.adapted} if self.adapted is not None else {}),
            **body_json(seg),
            "target": [float(v) for v in self.problem.target],
            "obstacles": self.problem.obstacles.to_json(),
            "tip_error": {"position": self.position_error, "heading": self.heading_error},
            "max_force_step": self.max_force_step,
            "starts": {
                "total": self.n_starts,
                "run": self.n_run,
                "solved": self.n_solved,
                "checked": self.n_checked,
                "status": [TrajectoryStatus(int(s)).name.lower() for s in self.starts["status"]],
            },
            "timing": {
                "compile_s": self.compile_s,
                "solve_s": self.solve_s,
                "verify_s": self.verify_s,
            },
            "verification": {
                "executable": False,
                "first_failure": self.first_failure,
                "max_deviation": None,
                "reason": "not run: no schedule holds in the model",
            }
            if v is None
            else v.to_dict(),
            **self._friction_json(),
            "steps": steps,
        }

    def _contacts_json(self, k: int) -> list:
        """Step k's contacts; with friction every contact of its equilibrium (separated ones
        too) with ``force``, ``friction_force`` [N], ``state`` and ``friction_used``."""
        seg = self.problem.segment
        if self.equilibria is None:
            return [contact_json(seg, c.s, c.force, c.obstacle) for c in self.contacts[k]]
        M = body.n_modules(seg)
        return [c.to_json(M) for c in self.equilibria[k].contacts]

    def _friction_json(self) -> dict:
        """``friction`` (the schedule, the legs' steps, mu) and the last step's
        ``friction_state`` (what ``statics --from`` loads on from), with friction."""
        if self.friction is None:
            return {}
        out = {"friction": dict(self.friction)}
        if self.equilibria:
            out["friction_state"] = state_json(self.equilibria[-1])
        return out


def contact_states(eq) -> str:
    """A step's contacts' states, base to tip, joined by "+" ("none" without contact)."""
    states = [c.state for c in eq.contacts]
    return "+".join(states) if states else "none"


def states_line(eqs) -> str:
    """Each step's contact states, runs of equal steps merged: "1-6 none, 7-20 slip"."""
    runs: list = []
    for k, e in enumerate(eqs[1:], 1):
        label = contact_states(e)
        if runs and runs[-1][2] == label:
            runs[-1][1] = k
        else:
            runs.append([k, k, label])
    return ", ".join(f"{a}" + (f"-{z}" if z > a else "") + f" {label}" for a, z, label in runs)
