"""Hock-Schittkowski test problems with their published optima, shared by tests and benchmarks.

Reference: W. Hock and K. Schittkowski, "Test Examples for Nonlinear Programming Codes",
Lecture Notes in Economics and Mathematical Systems 187, Springer, 1981.

Each problem is written once, with indexing and arithmetic only, so the same expressions build
the JAX functions for ``solve_constrained`` and CasADi expressions for IPOPT. Conventions: every
function takes ``(x, params)``; ``eqs`` lists the ``h_i`` with ``h = 0``; ``ineqs`` lists the
``g_i`` with ``g <= 0`` (HS writes ``c(x) >= 0``, so ``g = -c``); ``residuals``, where given,
satisfies ``0.5 |r|^2 == objective``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable

import jax.numpy as jnp
import numpy as np


@dataclasses.dataclass(frozen=True)
class HSProblem:
    name: str
    objective: Callable
    x0: tuple
    f_star: float
    x_star: tuple | None = None
    eqs: Callable | None = None
    ineqs: Callable | None = None
    lower: tuple | None = None
    upper: tuple | None = None
    residuals: Callable | None = None
    params: tuple | None = None

    @property
    def n(self) -> int:
        return len(self.x0)

    # JAX versions, built once per problem so that repeated solves reuse their compilation.
    @functools.cached_property
    def fun(self):
        return lambda x, p: self.objective(x, p)

    @functools.cached_property
    def residual(self):
        if self.residuals is None:
            return None
        return lambda x, p: jnp.stack(self.residuals(x, p))

    @functools.cached_property
    def eq(self):
        if self.eqs is None:
            return None
        return lambda x, p: jnp.stack(self.eqs(x, p))

    @functools.cached_property
    def ineq(self):
        if self.ineqs is None:
            return None
        return lambda x, p: jnp.stack(self.ineqs(x, p))

    @property
    def jax_params(self):
        return None if self.params is None else jnp.asarray(self.params, float)

    def kwargs(self) -> dict:
        """Keyword arguments of ``solve_constrained`` for the constraints and bounds."""
        lo = None if self.lower is None else np.asarray(self.lower, float)
        up = None if self.upper is None else np.asarray(self.upper, float)
        return dict(eq=self.eq, ineq=self.ineq, lower=lo, upper=up)

    def bounds(self):
        """``(lower, upper)`` as float arrays with -inf/inf where absent."""
        lo = np.full(self.n, -np.inf) if self.lower is None else np.asarray(self.lower, float)
        up = np.full(self.n, np.inf) if self.upper is None else np.asarray(self.upper, float)
        return lo, up

    def violation(self, x) -> float:
        """max(|h|, g+, bound violation) at x, in float64 NumPy."""
        x = np.asarray(x, float)
        p = None if self.params is None else np.asarray(self.params, float)
        v = [0.0]
        if self.eqs is not None:
            v += [abs(float(h)) for h in self.eqs(x, p)]
        if self.ineqs is not None:
            v += [float(g) for g in self.ineqs(x, p)]
        lo, up = self.bounds()
        v += list(lo - x) + list(x - up)
        return max(v)

    def value(self, x) -> float:
        p = None if self.params is None else np.asarray(self.params, float)
        return float(self.objective(np.asarray(x, float), p))

    def random_starts(self, count: int, seed: int = 0) -> np.ndarray:
        """Uniform starts in the box, clipped to +-(|x0| + 3) where a bound is absent."""
        lo, up = self.bounds()
        span = np.abs(np.asarray(self.x0)) + 3.0
        lo, up = np.maximum(lo, -span), np.minimum(up, span)
        return np.random.default_rng(seed).uniform(lo, up, size=(count, self.n))


_S2 = math.sqrt(2.0)

HS001 = HSProblem(
    name="HS001",
    objective=lambda x, p: 100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2,
    residuals=lambda x, p: [_S2 * 10.0 * (x[1] - x[0] ** 2), _S2 * (1.0 - x[0])],
    x0=(-2.0, 1.0),
    f_star=0.0,
    x_star=(1.0, 1.0),
    lower=(-np.inf, -1.5),
)

HS004 = HSProblem(
    name="HS004",
    objective=lambda x, p: (x[0] + 1.0) ** 3 / 3.0 + x[1],
    x0=(1.125, 0.125),
    f_star=8.0 / 3.0,
    x_star=(1.0, 0.0),
    lower=(1.0, 0.0),
)

HS006 = HSProblem(
    name="HS006",
    objective=lambda x, p: (1.0 - x[0]) ** 2,
    residuals=lambda x, p: [_S2 * (1.0 - x[0])],
    eqs=lambda x, p: [10.0 * (x[1] - x[0] ** 2)],
    x0=(-1.2, 1.0),
    f_star=0.0,
    x_star=(1.0, 1.0),
)

HS035 = HSProblem(
    name="HS035",
    objective=lambda x, p: (
        9.0
        - 8.0 * x[0]
        - 6.0 * x[1]
        - 4.0 * x[2]
        + 2.0 * x[0] ** 2
        + 2.0 * x[1] ** 2
        + x[2] ** 2
        + 2.0 * x[0] * x[1]
        + 2.0 * x[0] * x[2]
    ),
    ineqs=lambda x, p: [x[0] + x[1] + 2.0 * x[2] - 3.0],
    x0=(0.5, 0.5, 0.5),
    f_star=1.0 / 9.0,
    x_star=(4.0 / 3.0, 7.0 / 9.0, 4.0 / 9.0),
    lower=(0.0, 0.0, 0.0),
)


def _hs038(x, p):
    return (
        100.0 * (x[1] - x[0] ** 2) ** 2
        + (1.0 - x[0]) ** 2
        + 90.0 * (x[3] - x[2] ** 2) ** 2
        + (1.0 - x[2]) ** 2
        + 10.1 * ((x[1] - 1.0) ** 2 + (x[3] - 1.0) ** 2)
        + 19.8 * (x[1] - 1.0) * (x[3] - 1.0)
    )


def _hs038_residuals(x, p):
    # 10.1 (a^2 + b^2) + 19.8 a b = 9.9 (a + b)^2 + 0.2 a^2 + 0.2 b^2
    a, b = x[1] - 1.0, x[3] - 1.0
    r = [
        10.0 * (x[1] - x[0] ** 2),
        1.0 - x[0],
        math.sqrt(90.0) * (x[3] - x[2] ** 2),
        1.0 - x[2],
        math.sqrt(9.9) * (a + b),
        math.sqrt(0.2) * a,
        math.sqrt(0.2) * b,
    ]
    return [_S2 * ri for ri in r]


HS038 = HSProblem(
    name="HS038",
    objective=_hs038,
    residuals=_hs038_residuals,
    x0=(-3.0, -1.0, -3.0, -1.0),
    f_star=0.0,
    x_star=(1.0, 1.0, 1.0, 1.0),
    lower=(-10.0,) * 4,
    upper=(10.0,) * 4,
)

HS039 = HSProblem(
    name="HS039",
    objective=lambda x, p: -x[0],
    eqs=lambda x, p: [x[1] - x[0] ** 3 - x[2] ** 2, x[0] ** 2 - x[1] - x[3] ** 2],
    x0=(2.0, 2.0, 2.0, 2.0),
    f_star=-1.0,
    x_star=(1.0, 1.0, 0.0, 0.0),
)

HS043 = HSProblem(
    name="HS043",
    objective=lambda x, p: (
        x[0] ** 2
        + x[1] ** 2
        + 2.0 * x[2] ** 2
        + x[3] ** 2
        - 5.0 * x[0]
        - 5.0 * x[1]
        - 21.0 * x[2]
        + 7.0 * x[3]
    ),
    ineqs=lambda x, p: [
        -(8.0 - x[0] ** 2 - x[1] ** 2 - x[2] ** 2 - x[3] ** 2 - x[0] + x[1] - x[2] + x[3]),
        -(10.0 - x[0] ** 2 - 2.0 * x[1] ** 2 - x[2] ** 2 - 2.0 * x[3] ** 2 + x[0] + x[3]),
        -(5.0 - 2.0 * x[0] ** 2 - x[1] ** 2 - x[2] ** 2 - 2.0 * x[0] + x[1] + x[3]),
    ],
    x0=(0.0, 0.0, 0.0, 0.0),
    f_star=-44.0,
    x_star=(0.0, 1.0, 2.0, -1.0),
)

# HS071 with its constants as parameters p = (40, 25, 1): sum x_i^2 = p0, prod x_i >= p1, and
# p2 weighting the x3 term, so the same problem also serves the gradient tests.
HS071 = HSProblem(
    name="HS071",
    objective=lambda x, p: x[0] * x[3] * (x[0] + x[1] + x[2]) + p[2] * x[2],
    eqs=lambda x, p: [x[0] ** 2 + x[1] ** 2 + x[2] ** 2 + x[3] ** 2 - p[0]],
    ineqs=lambda x, p: [p[1] - x[0] * x[1] * x[2] * x[3]],
    x0=(1.0, 5.0, 5.0, 1.0),
    f_star=17.0140173,
    x_star=(1.0, 4.7429994, 3.8211503, 1.3794082),
    lower=(1.0,) * 4,
    upper=(5.0,) * 4,
    params=(40.0, 25.0, 1.0),
)

ALL = (HS001, HS004, HS006, HS035, HS038, HS039, HS043, HS071)
LEAST_SQUARES = tuple(p for p in ALL if p.residuals is not None)
