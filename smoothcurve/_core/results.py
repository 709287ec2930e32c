"""One result code for every solve: the constrained solver, the forward statics, a plan and a
trajectory, with a readable message each.

Each layer uses the members that can happen there (a solver never returns NOT_REACHED, a plan
never MAX_STEPS), and a code means the same thing everywhere, so a start's code passes from one
layer to the next unchanged. Arrays of codes (one a start, one a step) hold the integer values;
``RESULTS(code).message`` reads one. ``SolveStatus``, ``StaticsStatus``, ``PlanStatus`` and
``TrajectoryStatus`` are other names of this one enumeration.
"""

from __future__ import annotations

import enum

import numpy as np


class RESULTS(enum.IntEnum):
    """The result codes of the package (module docstring); ``.message`` explains one."""

    SOLVED = 0
    MAX_STEPS = 1
    INFEASIBLE = 2
    NONFINITE = 3
    NOT_CONVERGED = 4
    PENETRATION = 5
    CONTACT_INVALID = 6
    NOT_REACHED = 7
    NOT_IN_EQUILIBRIUM = 8
    VERIFICATION_FAILED = 9
    NOT_EXECUTABLE = 10
    RATE_LIMIT = 11
    NOT_RUN = 12
    SUCCESS = 0  # the constrained solver's name for SOLVED

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @property
    def successful(self) -> bool:
        return self is RESULTS.SOLVED


_MESSAGES = {
    RESULTS.SOLVED: "solved: every condition holds within its tolerance",
    RESULTS.MAX_STEPS: "the maximum number of outer (multiplier) steps was reached before the "
    "KKT tolerances were met",
    RESULTS.INFEASIBLE: "stalled: the constraint violation stopped decreasing with the penalty "
    "at its cap; the problem is probably (locally) infeasible",
    RESULTS.NONFINITE: "a NaN or infinity appeared in the solve (the objective, the "
    "constraints, their gradients or the iterate); the last finite iterate is returned",
    RESULTS.NOT_CONVERGED: "the equilibrium/contact Newton did not converge (residual above "
    "tolerance); a contact at the tip end, or a poor initial guess, can cause this",
    RESULTS.PENETRATION: "the backbone penetrates an obstacle on the dense check (statics: a "
    "contact between check points was missed; raise n_check)",
    RESULTS.CONTACT_INVALID: "a contact force does not sit on its obstacle, pulls, or acts off "
    "the obstacle's normal (it must touch, be tangent and push along the outward normal)",
    RESULTS.NOT_REACHED: "feasible equilibria, but the tip (of a trajectory: at its last step) "
    "misses the target beyond tolerance",
    RESULTS.NOT_IN_EQUILIBRIUM: "equilibrium residual above tolerance",
    RESULTS.VERIFICATION_FAILED: "the model's plan reaches the target, but its forces, applied "
    "alone in the forward statics, do not hold that shape (see the verification's reason)",
    RESULTS.NOT_EXECUTABLE: "the schedule holds in the model, but the forward statics does not "
    "follow it (see the verification's first failing step)",
    RESULTS.RATE_LIMIT: "a step changes an actuator force by more than max_force_step",
    RESULTS.NOT_RUN: "not solved: an earlier group of schedules held an executable one, so this "
    "start was not needed",
}


def status_message(code) -> str:
    """Readable message for a result code (an int, a 0-d array or a :class:`RESULTS`)."""
    code = int(np.asarray(code))
    try:
        return RESULTS(code).message
    except ValueError:
        return f"unknown result code {code}"
