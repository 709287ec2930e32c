"""Independent references: the exact cantilever elastica by shooting (SciPy, not JAX)."""

from __future__ import annotations

import functools

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

# model.md §7 (Bisshopp & Drucker 1945): alpha = P L^2 / EI -> (dx/L, dy/L, tip angle deg)
ELASTICA_TABLE = {
    0.5: (0.01592, 0.16214, 14.011),
    1.0: (0.05643, 0.30172, 26.434),
    2.0: (0.16064, 0.49346, 44.791),
    3.0: (0.25442, 0.60325, 56.495),
    5.0: (0.38763, 0.71379, 69.635),
    10.0: (0.55500, 0.81061, 81.949),
}


def _shoot(alpha: float, kappa0: float):
    # theta is the downward tangent angle; EI theta'' = -P cos theta on s in [0, 1] (scaled by L).
    def rhs(s, y):
        theta, dtheta, x, ydown = y
        return [dtheta, -alpha * np.cos(theta), np.cos(theta), np.sin(theta)]

    return solve_ivp(
        rhs, (0.0, 1.0), [0.0, kappa0, 0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-14
    ).y[:, -1]


@functools.cache
def elastica_tip(alpha: float) -> tuple[float, float, float]:
    """Exact tip of a cantilever (L = 1) under a dead tip load alpha = P L^2/EI pointing down.

    Returns (x, y, heading) with y < 0 and heading < 0 in the model's frame (base along +x).
    """
    kappa0 = brentq(lambda k: _shoot(alpha, k)[1], 0.0, alpha * 1.0 + 1e-9, xtol=1e-15, rtol=1e-15)
    theta, _, x, ydown = _shoot(alpha, kappa0)
    return x, -ydown, -theta
