"""The curvature basis: shifted Legendre polynomials and their integrals, and Gauss–Legendre rules.

Everything here is dimensionless: sigma is the arc fraction s/L in [0, 1].
"""

from __future__ import annotations

import functools

import jax.numpy as jnp
import numpy as np


def legendre(n: int, sigma):
    """Shifted Legendre polynomials P~_0 .. P~_{n-1} at sigma (shape ``(n,) + sigma.shape``).

    Uses Bonnet's recurrence on x = 2 sigma - 1, so it is exact for any n and stable on [0, 1].
    """
    x = 2.0 * jnp.asarray(sigma) - 1.0
    vals = [jnp.ones_like(x)]
    if n > 1:
        vals.append(x)
    for k in range(1, n - 1):
        vals.append(((2 * k + 1) * x * vals[k] - k * vals[k - 1]) / (k + 1))
    return jnp.stack(vals[:n])


def heading_basis(n: int, sigma):
    """b_k(sigma) = integral of P~_{k-1} over [0, sigma], k = 1..n (shape ``(n,) + sigma.shape``).

    Closed form: b_1 = sigma and, for k >= 2, b_k = (P~_k - P~_{k-2}) / (2 (2k - 1)), which is
    zero at sigma = 0 and sigma = 1. For n = 3 this is the report's sigma, sigma^2 - sigma and
    2 sigma^3 - 3 sigma^2 + sigma.
    """
    sigma = jnp.asarray(sigma)
    p = legendre(n + 1, sigma)
    rows = [sigma]
    for k in range(2, n + 1):
        rows.append((p[k] - p[k - 2]) / (2.0 * (2 * k - 1)))
    return jnp.stack(rows)


def bending_weights(n: int) -> np.ndarray:
    """1 / (2k - 1), k = 1..n: the integral of P~_{k-1}^2, which weights alpha_k^2 in V_b."""
    return 1.0 / (2.0 * np.arange(1, n + 1) - 1.0)


@functools.cache
def gauss_legendre01(m: int) -> tuple[np.ndarray, np.ndarray]:
    """m-point Gauss–Legendre nodes and weights on [0, 1] (float64 numpy arrays)."""
    x, w = np.polynomial.legendre.leggauss(m)
    return 0.5 * (x + 1.0), 0.5 * w


def default_nodes(n_modes: int) -> int:
    """The quadrature node count that keeps positions within 1e-12 L for |alpha_k| <= 2 pi.

    The integrand cos/sin(phi) oscillates with a phase rate |phi'(sigma)| <= sum |alpha_k|
    <= 2 pi n_modes. Gauss–Legendre with m nodes resolves it to 1e-12 once m exceeds about
    half the total phase plus a margin. Against adaptive quadrature (random and all-corner
    configurations, sigma = 1 and 0.63), the smallest m reaching 1e-13 L is 10, 14, 18, 22,
    24, 30 for n_modes = 1..6; the rule m = 8 + 4 n_modes keeps two nodes
    of margin above each (checked in tests/test_model.py).
    """
    return 8 + 4 * n_modes
