"""The result codes of the forward statics, with readable messages."""

from __future__ import annotations

import enum


class StaticsStatus(enum.IntEnum):
    """Outcome of :func:`solve_statics`."""

    SOLVED = 0
    NOT_CONVERGED = 1
    PENETRATION = 2
    CONTACT_INVALID = 3
    NONFINITE = 4

    @property
    def message(self) -> str:
        return _MESSAGES[self]


_MESSAGES = {
    StaticsStatus.SOLVED: "solved: equilibrium, non-penetration and repulsion hold",
    StaticsStatus.NOT_CONVERGED: "the equilibrium/contact Newton did not converge (residual "
    "above tolerance); a contact at the tip end, or a poor initial guess, can cause this",
    StaticsStatus.PENETRATION: "the backbone penetrates an obstacle on the dense check "
    "(a contact between check points was missed; raise n_check)",
    StaticsStatus.CONTACT_INVALID: "a contact force pulls the backbone towards its obstacle "
    "(repulsion violated: wrong active set)",
    StaticsStatus.NONFINITE: "the solve produced NaN or infinity",
}
