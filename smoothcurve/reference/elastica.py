"""The elastica of model.md §7: the tip of a cantilever under a dead tip load, from Bisshopp
& Drucker's table (:data:`ELASTICA_TABLE`) and by shooting with SciPy's DOP853
(:func:`elastica_tip`). Sharing no code with the model; see :mod:`smoothcurve.reference`."""

from __future__ import annotations

import functools

import numpy as np

# model.md §7 (Bisshopp & Drucker 1945): alpha = P L^2 / EI -> (dx/L, dy/L, tip angle [deg])
ELASTICA_TABLE = {
    0.5: (0.01592, 0.16214, 14.011),
    1.0: (0.05643, 0.30172, 26.434),
    2.0: (0.16064, 0.49346, 44.791),
    3.0: (0.25442, 0.60325, 56.495),
    5.0: (0.38763, 0.71379, 69.635),
    10.0: (0.55500, 0.81061, 81.949),
}


def _scipy():
    try:
        from scipy.integrate import solve_ivp
        from scipy.optimize import brentq
    except ImportError as err:  # pragma: no cover - scipy is in the [dev] extra
        raise ImportError("smoothcurve.reference needs SciPy: pip install scipy") from err
    return solve_ivp, brentq


def _shoot(alpha: float, kappa0: float):
    solve_ivp, _ = _scipy()

    # theta: the downward tangent angle; EI theta'' = -P cos theta on s in [0, 1] (scaled by L)
    def rhs(s, y):
        theta, dtheta, x, ydown = y
        return [dtheta, -alpha * np.cos(theta), np.cos(theta), np.sin(theta)]

    sol = solve_ivp(
        rhs, (0.0, 1.0), [0.0, kappa0, 0.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-14
    )
    return sol.y[:, -1]


@functools.cache
def elastica_tip(alpha: float) -> tuple[float, float, float]:
    """Exact tip of an inextensible cantilever (L = 1) under a dead tip load pointing down.

    Args:
        alpha: the load P L^2 / EI (dimensionless), >= 0.

    Returns:
        (x, y, heading): tip position as a fraction of L and tip heading [rad], in the model's
        frame (base at the origin along +x), so y < 0 and heading < 0 for alpha > 0.
    """
    _, brentq = _scipy()
    alpha = float(alpha)
    if not np.isfinite(alpha) or alpha < 0:
        raise ValueError(f"alpha = P L^2 / EI must be finite and >= 0, got {alpha!r}")
    if alpha == 0.0:
        return 1.0, 0.0, 0.0
    kappa0 = brentq(lambda k: _shoot(alpha, k)[1], 0.0, alpha + 1e-9, xtol=1e-15, rtol=1e-15)
    theta, _, x, ydown = _shoot(alpha, kappa0)
    return float(x), float(-ydown), float(-theta)
