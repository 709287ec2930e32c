"""Pneumatic extension actuators, bending modules, and their calibration from bench data.

Model (report §5.2, eq. 3). Each actuator is a piston of area A [m^2] with a spring k [N/m]
and a damper c [N s/m] in parallel (Kelvin–Voigt); the force balance on its top plate is

    P A - k z - c dz/dt = 0,

first order in the extension z. A pressure step P from rest gives the closed form
z(t) = (P A / k) (1 - exp(-t / tau)) with the time constant tau = c / k.
:meth:`Actuator.simulate` integrates the same ODE for any sampled pressure history (fixed-step
RK4 under ``lax.scan``; the pressure is linear between samples).

Relaxation test ("force after a step extension"). The extension is stepped to z0 and held,
and the measured force decays as F(t) = F_inf + (F0 - F_inf) exp(-t / tau) (a standard linear
solid: a Maxwell arm, spring in series with the damper, in parallel with the main spring).
We fit F0, F_inf and tau, and *assume* that tau is the piston's own time constant c / k of
eq. (3), so c = k tau (k from the free-extension test). :func:`relaxation_force` is the
closed form.

Bending module. Two actuators at moment arm d drive a :class:`~smoothcurve.Segment`. At static
equilibrium the actuators are taken as blocked force sources, N_ai = P_i A, and the axial
spring is the segment's k_axial (it lumps both actuator springs and the backbone), so
M_a = d (N_a2 - N_a1), N_a = N_a1 + N_a2, L = L0 + N_a / k_axial, and with no external load
the shape is a circular arc of tip angle theta = M_a L / EI with the tip at
x = L sin(theta) / theta (along the base axis) and z = L (1 - cos theta) / theta (lateral;
the package's ``tip_pose`` y). Hence L - L0 = A (P1 + P2) / k_axial exactly, and theta
is linear in P2 - P1 at fixed P1 + P2.

Calibration files (one per bench test, in one directory; comma separated, a header line with
the column names in any order, extra columns ignored, lines starting with ``#`` skipped;
pressures are gauge pressures in psi and must be >= 0):

    blocked_force.csv     pressure_psi, force_N              -> A      (F = P A)
    free_extension.csv    pressure_psi, extension_m          -> k      (z = P A / k)
    relaxation.csv        time_s, force_N                    -> tau, c (c = k tau)
    module_tip.csv        p1_psi, p2_psi, x_m, z_m, theta_rad -> EI, k_axial, L0
    module_geometry.csv   d_m                                (one row: the measured moment arm)

Only d / EI enters the no-load tip, so d is measured (calipers) and EI = d / (d / EI) is
fitted with d taken as exact. Each data file needs at least 3 rows. Fits are least squares
(linear for A and k; jaxopt Levenberg–Marquardt through ``smoothcurve.solver.adapter`` for
the others); 1-sigma uncertainties come from cov = s^2 (J^T W J)^-1 at the optimum with
s^2 = r^T W r / (n - p). The module fit weights x, z and theta by their own residual scatter
(two passes).
"""

from .calibration import FILES as FILES
from .calibration import UNITS as UNITS
from .calibration import CalibrationResult as CalibrationResult
from .calibration import Fit as Fit
from .calibration import calibrate as calibrate
from .calibration import fit_blocked_force as fit_blocked_force
from .calibration import fit_free_extension as fit_free_extension
from .calibration import fit_module_tip as fit_module_tip
from .calibration import fit_relaxation as fit_relaxation
from .calibration import load_calibration as load_calibration
from .calibration import plot_calibration as plot_calibration
from .calibration import read_csv as read_csv
from .calibration import save_calibration as save_calibration
from .model import PA_PER_PSI as PA_PER_PSI
from .model import Actuator as Actuator
from .model import Module as Module
from .model import kpa_to_pa as kpa_to_pa
from .model import pa_to_kpa as pa_to_kpa
from .model import pa_to_psi as pa_to_psi
from .model import psi_to_pa as psi_to_pa
from .model import relaxation_force as relaxation_force

__all__ = [
    "PA_PER_PSI",
    "Actuator",
    "CalibrationResult",
    "Module",
    "calibrate",
    "fit_blocked_force",
    "fit_free_extension",
    "fit_module_tip",
    "fit_relaxation",
    "kpa_to_pa",
    "load_calibration",
    "pa_to_kpa",
    "pa_to_psi",
    "plot_calibration",
    "psi_to_pa",
    "read_csv",
    "relaxation_force",
    "save_calibration",
]
