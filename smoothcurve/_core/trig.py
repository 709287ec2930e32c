"""sin and cos of float64 arrays together, from one shared range reduction (fdlibm).

XLA's float64 sin and cos on a CPU are two separate, slow evaluations; this plain arithmetic
vectorizes and fuses with its neighbours: it is several times faster
(``benchmarks/kinematics.py``), and the planner's batch is markedly faster for it.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

# pi/2 in three parts of 33, 33 and 53 bits (fdlibm's __ieee754_rem_pio2), so that k * part is
# exact for |k| < 2^20 and the reduced argument is accurate to about 1e-16 absolute.
_PIO2_1 = 1.57079632673412561417e00
_PIO2_2 = 6.07710050630396597660e-11
_PIO2_2T = 2.02226624879595063154e-21
_SINCOS_LIMIT = 2.0**49
# fdlibm's __kernel_sin / __kernel_cos minimax coefficients on [-pi/4, pi/4].
_SIN = (
    -1.66666666666666324348e-01,
    8.33333333332248946124e-03,
    -1.98412698298579493134e-04,
    2.75573137070700676789e-06,
    -2.50507602534068634195e-08,
    1.58969099521155010221e-10,
)
_COS = (
    4.16666666666666019037e-02,
    -1.38888888888741095749e-03,
    2.48015872894767294178e-05,
    -2.75573143513906633035e-07,
    2.08757232129817482790e-09,
    -1.13596475577881948265e-11,
)


def _horner(z, coefficients):
    acc = coefficients[-1]
    for c in coefficients[-2::-1]:
        acc = c + z * acc
    return acc


@jax.custom_jvp
def sincos(x):
    """(sin x, cos x) from one shared range reduction, within 2 ulp of libm for |x| <= 1e6.

    XLA's own float64 sin and cos on a CPU are two separate evaluations and several times
    slower than this plain arithmetic (``benchmarks/kinematics.py``), which XLA vectorizes and
    fuses into its neighbours. Up to |x| = 2^49 (5.6e14 rad) it stays within
    1e-15 of libm (measured); beyond that, far outside any meaningful heading and the
    quadrature's own range, the three-part reduction breaks down and the result is NaN.
    """
    k = jnp.round(x * (2.0 / np.pi))
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_2T
    z = r * r
    sin_r = r + r * z * _horner(z, _SIN)
    cos_r = (1.0 - 0.5 * z) + z * z * _horner(z, _COS)
    quadrant = k.astype(jnp.int64)
    odd = (quadrant & 1) == 1
    s = jnp.where(odd, cos_r, sin_r)
    c = jnp.where(odd, sin_r, cos_r)
    s = jnp.where((quadrant & 2) == 2, -s, s)
    c = jnp.where(((quadrant + 1) & 2) == 2, -c, c)
    # NaN out of range, as a division by 1 or NaN of both results stacked: XLA duplicates cheap
    # elementwise work into every consumer's fusion (several copies of each sincos in the arm's
    # planner), but not a division, so the pair is computed once and read by its consumers.
    # The planner's and the verifying statics' programs are then smaller and their machine
    # code loads faster, for a slightly slower solve.
    scale = jnp.where(jnp.abs(x) < _SINCOS_LIMIT, 1.0, jnp.nan)
    both = jnp.stack([s, c]) / scale
    return both[0], both[1]


@sincos.defjvp
def _sincos_jvp(primals, tangents):
    (x,), (dx,) = primals, tangents
    s, c = sincos(x)
    return (s, c), (c * dx, -s * dx)


sincos = jax.jit(sincos)  # traced once per shape (see smoothcurve.model.kinematics)
