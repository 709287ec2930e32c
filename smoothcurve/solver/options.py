"""Settings of the augmented-Lagrangian solver: a frozen, hashable dataclass used as static data."""

from __future__ import annotations

import dataclasses
from typing import Literal

import jax.numpy as jnp

# Defaults of the KKT tolerances by floating-point type: float64 and float32.
_TOLERANCES = {
    "float64": dict(feasibility=1e-9, stationarity=1e-6, complementarity=1e-9, rho_max=1e8),
    "float32": dict(feasibility=1e-4, stationarity=1e-3, complementarity=1e-4, rho_max=1e4),
}


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """Settings of :func:`solve_constrained`.

    Every field is a plain Python value, so the dataclass hashes by value and equal options
    reuse a compiled solve. It is static: changing a field recompiles.

    Attributes:
        least_squares: ``fun`` returns a residual vector ``r`` and the objective is
            ``0.5 |r|^2``; the augmented-Lagrangian subproblem is then itself a sum of squares.
        inner_solver: ``"auto"`` (``"lm"`` for least squares, else ``"bfgs"``), ``"bfgs"``,
            ``"lbfgs"`` or ``"lm"`` (Levenberg-Marquardt; needs ``least_squares=True``).
        linesearch: line search of BFGS/LBFGS/LBFGSB: ``"backtracking"``, ``"zoom"``,
            ``"hager-zhang"``, or ``"auto"``: zoom for BFGS and LBFGSB, hager-zhang for LBFGS.
            (From random starts, ``benchmarks/solver.py``: BFGS with backtracking fails from
            many HS006 starts, most of them diverging to NONFINITE, and from some HS039 starts;
            with zoom from none. LBFGSB with backtracking fails on every HS problem; LBFGS with
            backtracking diverges on HS039.)
        bounds: ``"constraints"`` puts the bounds into the augmented Lagrangian as inequalities;
            ``"project"`` keeps them in the inner solver (jaxopt LBFGSB whatever
            ``inner_solver`` says; scalar form only), so the iterates never leave the box;
            ``"auto"`` is ``"project"`` for the scalar form and ``"constraints"`` for least
            squares. See the docstring of ``_augmented_lagrangian`` for the comparison.
        max_steps: maximum outer (multiplier-update) steps.
        max_inner_steps: maximum iterations of each inner solve.
        feasibility_tol: bound on ``max(|h|, g+, bound violation)``. ``None``: 1e-9 in float64,
            1e-4 in float32 (the type of ``x0``).
        stationarity_tol: bound on ``|grad_x Lagrangian|_inf / max(1, |grad f|_inf)``. ``None``:
            1e-6 in float64, 1e-3 in float32. (Value-based line searches stall near 1e-7: with
            LBFGSB, some HS035 starts sit at the optimum with 3e-7.)
        complementarity_tol: bound on ``max |mu_i g_i|``. ``None``: 1e-9 / 1e-4.
        rho_init: initial penalty parameter.
        rho_growth: factor applied to rho when the violation does not drop enough.
        rho_max: cap on rho. ``None``: 1e8 in float64, 1e4 in float32.
        violation_decrease: rho grows unless the violation fell below this fraction of the
            previous one.
        stall_steps: outer steps with rho at its cap and no sufficient decrease of the violation
            after which the solve stops as ``INFEASIBLE``.
        inner_tol_init: stationarity tolerance of the first inner solve; it shrinks by
            ``inner_tol_decay`` per outer step down to the final stationarity tolerance.
        inner_tol_decay: see ``inner_tol_init``.
    """

    least_squares: bool = False
    inner_solver: Literal["auto", "bfgs", "lbfgs", "lm"] = "auto"
    linesearch: Literal["auto", "backtracking", "zoom", "hager-zhang"] = "auto"
    bounds: Literal["auto", "constraints", "project"] = "auto"
    max_steps: int = 50
    max_inner_steps: int = 100
    feasibility_tol: float | None = None
    stationarity_tol: float | None = None
    complementarity_tol: float | None = None
    rho_init: float = 10.0
    rho_growth: float = 10.0
    rho_max: float | None = None
    violation_decrease: float = 0.25
    stall_steps: int = 3
    inner_tol_init: float = 1e-3
    inner_tol_decay: float = 0.1

    def __post_init__(self):
        if self.inner_solver not in ("auto", "bfgs", "lbfgs", "lm"):
            raise ValueError(f"unknown inner_solver {self.inner_solver!r}")
        if self.linesearch not in ("auto", "backtracking", "zoom", "hager-zhang"):
            raise ValueError(f"unknown linesearch {self.linesearch!r}")
        if self.bounds not in ("auto", "constraints", "project"):
            raise ValueError(f"unknown bounds treatment {self.bounds!r}")
        if self.bounds == "project" and self.resolved_inner_solver == "lm":
            raise ValueError("bounds='project' needs a scalar inner solver (bfgs/lbfgs), not lm")
        if self.inner_solver == "lm" and not self.least_squares:
            raise ValueError("inner_solver='lm' needs least_squares=True (fun returns residuals)")
        if self.max_steps < 1 or self.max_inner_steps < 1 or self.stall_steps < 1:
            raise ValueError("max_steps, max_inner_steps and stall_steps must be >= 1")
        if not (0.0 < self.violation_decrease < 1.0) or self.rho_growth <= 1.0:
            raise ValueError("need 0 < violation_decrease < 1 and rho_growth > 1")

    @property
    def resolved_inner_solver(self) -> str:
        if self.inner_solver != "auto":
            return self.inner_solver
        return "lm" if self.least_squares else "bfgs"

    @property
    def resolved_bounds(self) -> str:
        if self.bounds != "auto":
            return self.bounds
        return "constraints" if self.resolved_inner_solver == "lm" else "project"

    def resolved_linesearch(self, projected: bool) -> str:
        if self.linesearch != "auto":
            return self.linesearch
        if projected:
            return "zoom"
        return "hager-zhang" if self.resolved_inner_solver == "lbfgs" else "zoom"

    def resolved(self, dtype) -> dict:
        """Tolerances and rho cap for a floating-point type (float32 or float64)."""
        key = "float32" if jnp.dtype(dtype) == jnp.float32 else "float64"
        d = _TOLERANCES[key]
        pick = lambda value, name: d[name] if value is None else float(value)  # noqa: E731
        return dict(
            feasibility=pick(self.feasibility_tol, "feasibility"),
            stationarity=pick(self.stationarity_tol, "stationarity"),
            complementarity=pick(self.complementarity_tol, "complementarity"),
            rho_max=pick(self.rho_max, "rho_max"),
        )
