"""Checks at the public boundary: values are checked on concrete input, shapes always."""

from __future__ import annotations

import math
import numbers

import jax
import jax.numpy as jnp
import numpy as np

from .jit import device_array


def is_concrete(x) -> bool:
    """True when every leaf of x is a concrete number or array, so its values can be checked.

    Inside a trace (jit, vmap, grad) or when JAX rebuilds a pytree from placeholders (as
    ``jit(...).lower`` does), the leaves are not concrete and the checks are skipped.
    """
    return all(
        isinstance(leaf, (numbers.Number, np.ndarray, np.generic, jax.Array))
        and not isinstance(leaf, jax.core.Tracer)
        for leaf in jax.tree_util.tree_leaves(x)
    )


def array_module(*xs):
    """NumPy for concrete input, else ``jax.numpy``: a check or a conversion of concrete values
    in NumPy compiles no XLA program (each ``jnp`` operation on concrete arrays compiles one,
    again in every fresh process)."""
    return np if is_concrete(xs) else jnp


def check_finite(name: str, x) -> None:
    """Raise ValueError naming ``name`` if a concrete x holds NaN or infinity."""
    if is_concrete(x) and not np.all(np.isfinite(np.asarray(x))):
        raise ValueError(f"{name} must be finite, got {np.asarray(x)!r}")


def check_positive(name: str, value) -> None:
    """Raise ValueError naming ``name`` unless a concrete scalar is finite and > 0."""
    if not is_concrete(value):
        return
    v = float(np.asarray(value))
    if not math.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be a finite positive number, got {v!r}")


def check_q(seg, q):
    """q must be a float vector [alpha_1 .. alpha_n, L] with L > 0; returns it as an array."""
    q = device_array(q, np.float64)
    n = seg.n_modes
    if q.shape != (n + 1,):
        raise ValueError(
            f"q must have shape ({n + 1},) = [alpha_1..alpha_{n}, L] for n_modes={n}, got {q.shape}"
        )
    check_finite("q", q)
    if is_concrete(q) and float(np.asarray(q)[-1]) <= 0.0:
        raise ValueError(f"the length q[-1] = L must be > 0, got {float(np.asarray(q)[-1])!r}")
    return q


def check_sigma(sigma):
    """sigma is an arc fraction: a scalar or array in [0, 1]."""
    sigma = jnp.asarray(sigma, dtype=float)
    check_finite("sigma", sigma)
    if is_concrete(sigma):
        s = np.asarray(sigma)
        if np.any(s < 0.0) or np.any(s > 1.0):
            raise ValueError(f"sigma is an arc fraction and must lie in [0, 1], got {s!r}")
    return sigma
