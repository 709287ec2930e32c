"""What a constrained solve returns: a result code, the solution, its multipliers and statistics."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import jax

from .._core.results import RESULTS, status_message  # noqa: F401 (re-exported)

if TYPE_CHECKING:  # annotations only: importing jaxtyping would slow every CLI run
    from jaxtyping import Array, Float, Int


SolveStatus = RESULTS  # the constrained solver's name of the package's result codes


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Multipliers:
    """Lagrange multipliers at the returned point.

    The Lagrangian is ``f + eq . h + ineq . g + bounds . x`` (up to a constant), so at a KKT
    point ``grad f + Jh^T eq + Jg^T ineq + bounds = 0`` with ``ineq >= 0``. ``bounds`` is signed:
    positive where the upper bound is active, negative where the lower bound is active.
    """

    eq: Float[Array, " m_eq"]
    ineq: Float[Array, " m_ineq"]
    bounds: Float[Array, " n"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Stats:
    """Statistics of a solve, measured at the returned point.

    ``violation`` is ``max(max|h|, max g+, max bound violation)``; ``stationarity`` is the
    inf-norm of the Lagrangian gradient divided by ``max(1, |grad f|_inf)``; ``complementarity``
    is ``max |ineq_i * g_i|`` over inequalities and active bounds; ``objective`` is ``f(x)`` (for
    the least-squares form ``0.5 |r(x)|^2``); ``rho`` is the final penalty parameter.
    """

    outer_steps: Int[Array, ""]
    inner_steps: Int[Array, ""]
    violation: Float[Array, ""]
    stationarity: Float[Array, ""]
    complementarity: Float[Array, ""]
    objective: Float[Array, ""]
    rho: Float[Array, ""]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class Solution:
    """Result of :func:`solve_constrained`; a pytree, so it passes through ``jit`` and ``vmap``.

    ``x`` and ``multipliers`` are differentiable with respect to ``params`` and the bounds
    (implicitly, through the KKT conditions); ``result`` and ``stats`` are not.
    """

    x: Float[Array, " n"]
    multipliers: Multipliers
    result: Int[Array, ""]
    stats: Stats

    @property
    def success(self):
        """Boolean (array): ``result == SUCCESS``."""
        return self.result == SolveStatus.SUCCESS

    def message(self) -> str:
        """Readable message for an unbatched, concrete result."""
        return status_message(self.result)
