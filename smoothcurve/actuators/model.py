"""Pneumatic extension actuators and bending modules: the units of pressure, the
:class:`Actuator` (piston, spring and damper; its step response and simulation), the
relaxation test's closed form and the :class:`Module`. The model is described in
:mod:`smoothcurve.actuators`."""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from .._core.jit import jit
from ..model.segment import Segment

jax.config.update("jax_enable_x64", True)

PA_PER_PSI = 6894.757293168


# --- units ------------------------------------------------------------------------------------


def psi_to_pa(p):
    """Pressure in psi -> Pa (1 psi = 6894.757293168 Pa)."""
    return p * PA_PER_PSI


def pa_to_psi(p):
    """Pressure in Pa -> psi."""
    return p / PA_PER_PSI


def kpa_to_pa(p):
    """Pressure in kPa -> Pa."""
    return p * 1e3


def pa_to_kpa(p):
    """Pressure in Pa -> kPa."""
    return p / 1e3


def _check_positive_finite(name, value):
    v = float(value)
    if not math.isfinite(v) or v <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value!r}")


# --- actuator ---------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Actuator:
    """A linear piston with a parallel spring–damper (report eq. 3).

    Attributes:
        area: piston area A [m^2].
        k: spring stiffness [N/m].
        c: damping [N s/m].
    """

    area: float
    k: float
    c: float

    def __post_init__(self):
        for name in ("area", "k", "c"):
            _check_positive_finite(f"Actuator.{name}", getattr(self, name))

    @property
    def time_constant(self) -> float:
        """tau = c / k [s]."""
        return self.c / self.k

    def force(self, pressure_pa, extension_m, velocity=0.0):
        """Net force on the top plate, P A - k z - c dz/dt [N]."""
        return pressure_pa * self.area - self.k * extension_m - self.c * velocity

    def blocked_force(self, pressure_pa):
        """Force at z = 0, dz/dt = 0: P A [N]."""
        return pressure_pa * self.area

    def free_extension(self, pressure_pa):
        """Static extension with no load: P A / k [m]."""
        return pressure_pa * self.area / self.k

    def step_response(self, pressure_pa, t):
        """Closed-form z(t) [m] after a pressure step at t = 0 from rest: (PA/k)(1 - e^{-t/tau})."""
        t = jnp.asarray(t, dtype=float)
        return self.free_extension(pressure_pa) * -jnp.expm1(-t / self.time_constant)

    def simulate(self, t, pressure_pa, z0=0.0, substeps: int = 8):
        """Integrate c dz/dt = P(t) A - k z with fixed-step RK4 (``lax.scan``).

        Args:
            t: increasing sample times [s], shape (n,).
            pressure_pa: pressure [Pa] at those times (linear in between), shape (n,) or scalar.
            z0: extension at t[0] [m].
            substeps: RK4 steps per sample interval.

        Returns:
            z [m] at the times t, shape (n,).
        """
        t = jnp.asarray(t, dtype=float)
        p = jnp.broadcast_to(jnp.asarray(pressure_pa, dtype=float), t.shape)
        return _simulate(self.area, self.k, self.c, t, p, jnp.asarray(z0, float), substeps)


def _rhs(area, k, c, z, p):
    return (p * area - k * z) / c


def _simulate_impl(area, k, c, t, p, z0, substeps):
    def interval(z, seg):
        t0, t1, p0, p1 = seg
        h = (t1 - t0) / substeps

        def pressure(s):  # s in [0, 1] across the interval
            return p0 + (p1 - p0) * s

        def step(z, i):
            s0 = i / substeps
            ds = 1.0 / substeps
            k1 = _rhs(area, k, c, z, pressure(s0))
            k2 = _rhs(area, k, c, z + 0.5 * h * k1, pressure(s0 + 0.5 * ds))
            k3 = _rhs(area, k, c, z + 0.5 * h * k2, pressure(s0 + 0.5 * ds))
            k4 = _rhs(area, k, c, z + h * k3, pressure(s0 + ds))
            return z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4), None

        z, _ = jax.lax.scan(step, z, jnp.arange(substeps, dtype=float))
        return z, z

    _, zs = jax.lax.scan(interval, z0, (t[:-1], t[1:], p[:-1], p[1:]))
    return jnp.concatenate([z0[None], zs])


_simulate = jit(_simulate_impl, static_argnums=6)


def relaxation_force(t, f0, f_inf, tau):
    """Closed-form relaxation after a held step extension: F_inf + (F0 - F_inf) e^{-t/tau} [N]."""
    return f_inf + (f0 - f_inf) * jnp.exp(-jnp.asarray(t, dtype=float) / tau)


# --- bending module -----------------------------------------------------------------------------


def _arc_tip(theta, L):
    """Tip (x, z) of a circular arc of length L and tip angle theta (smooth through 0)."""
    x = L * jnp.sinc(theta / jnp.pi)
    z = L * 0.5 * theta * jnp.sinc(theta / (2 * jnp.pi)) ** 2
    return x, z


def _module_tip(p1, p2, area, EI, k_axial, L0, d):
    n1, n2 = p1 * area, p2 * area
    L = L0 + (n1 + n2) / k_axial
    theta = d * (n2 - n1) * L / EI
    x, z = _arc_tip(theta, L)
    return x, z, theta


@dataclasses.dataclass(frozen=True)
class Module:
    """A bending module: two identical actuators at moment arm ``segment.d`` on a segment.

    Static assumption: each actuator is a blocked force source N_ai = P_i A; the axial
    spring at equilibrium is ``segment.k_axial`` (the actuator's own k is not added again).
    Actuator 2 bends towards +theta (M_a = d (N_a2 - N_a1)).
    """

    segment: Segment
    actuator: Actuator

    def forces_from_pressures(self, p1_pa, p2_pa):
        """(N_a1, N_a2) = (P1 A, P2 A) [N]."""
        return self.actuator.blocked_force(p1_pa), self.actuator.blocked_force(p2_pa)

    def pressures_from_forces(self, n1, n2):
        """(P1, P2) = (N_a1 / A, N_a2 / A) [Pa]."""
        return n1 / self.actuator.area, n2 / self.actuator.area

    def length_from_pressures(self, p1_pa, p2_pa):
        """Backbone length L = L0 + A (P1 + P2) / k_axial [m]."""
        s = self.segment
        return s.L0 + self.actuator.area * (p1_pa + p2_pa) / s.k_axial

    def tip_pose_from_pressures(self, p1_pa, p2_pa):
        """No-load tip pose [x, z, theta] (m, m, rad), stacked on the last axis."""
        s = self.segment
        p1 = jnp.asarray(p1_pa, dtype=float)
        p2 = jnp.asarray(p2_pa, dtype=float)
        x, z, th = _module_tip(p1, p2, self.actuator.area, s.EI, s.k_axial, s.L0, s.d)
        return jnp.stack(jnp.broadcast_arrays(x, z, th), axis=-1)
