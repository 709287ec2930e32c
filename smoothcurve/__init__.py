"""smoothcurve: the contact-implicit Smooth Curvature Model for soft continuum robots, in JAX.

Importing smoothcurve switches JAX to float64 (``jax_enable_x64``): the physics and its
tolerances assume it. The public names are imported on first use, so that ``import smoothcurve``
(and the command line's ``--help`` and its refusals of bad arguments) do not wait for JAX.
"""

import importlib as _importlib
import os as _os
import sys as _sys
from typing import TYPE_CHECKING

if "jax" in _sys.modules:
    _sys.modules["jax"].config.update("jax_enable_x64", True)
else:  # read by JAX when it is first imported
    _os.environ["JAX_ENABLE_X64"] = "1"

__version__ = "0.1.0"

# public name -> (module, attribute); a module of its own when the attribute is None
_EXPORTS = {
    "actuators": ("actuators", None),
    "analytic": ("model.analytic", None),
    "Arm": ("model.arm", "Arm"),
    "Model": ("_core.names", "Model"),
    "enable_compilation_cache": ("_compile.cache", "enable_compilation_cache"),
    "clear_programs": ("_compile.cache", "clear_programs"),
    "backbone": ("model.functions", "backbone"),
    "curvature": ("model.functions", "curvature"),
    "equilibrium_residual": ("model.functions", "equilibrium_residual"),
    "heading": ("model.functions", "heading"),
    "length_residual": ("model.functions", "length_residual"),
    "point": ("model.functions", "point"),
    "point_jacobian": ("model.functions", "point_jacobian"),
    "potential_energy": ("model.functions", "potential_energy"),
    "tip_jacobian": ("model.functions", "tip_jacobian"),
    "tip_pose": ("model.functions", "tip_pose"),
    "load_problem": ("io.config", "load_problem"),
    "Obstacles": ("contact.shapes", "Obstacles"),
    "Circle": ("contact.shapes", "Circle"),
    "HalfPlane": ("contact.shapes", "HalfPlane"),
    "Box": ("contact.shapes", "Box"),
    "Polygon": ("contact.shapes", "Polygon"),
    "Capsule": ("contact.shapes", "Capsule"),
    "signed_distance": ("contact.shapes", "signed_distance"),
    "outward_normal": ("contact.shapes", "outward_normal"),
    "plan": ("planning.plan", "plan"),
    "plan_batch": ("planning.plan", "plan_batch"),
    "PlanningProblem": ("planning.problem", "PlanningProblem"),
    "PlanStatus": ("planning.problem", "PlanStatus"),
    "Weights": ("planning.problem", "Weights"),
    "PlanResult": ("planning.result", "PlanResult"),
    "Replanner": ("planning.replan", "Replanner"),
    "plan_jacobian": ("planning.sensitivity", "plan_jacobian"),
    "Segment": ("model.segment", "Segment"),
    "RESULTS": ("_core.results", "RESULTS"),
    "Multipliers": ("solver.solution", "Multipliers"),
    "Solution": ("solver.solution", "Solution"),
    "SolverOptions": ("solver.options", "SolverOptions"),
    "SolveStatus": ("solver", "SolveStatus"),
    "Stats": ("solver.solution", "Stats"),
    "solve_constrained": ("solver.augmented_lagrangian", "solve_constrained"),
    "status_message": ("_core.results", "status_message"),
    "StaticsSolution": ("statics.solve", "StaticsSolution"),
    "compliance": ("statics.compliance", "compliance"),
    "StaticsStatus": ("statics.solve", "StaticsStatus"),
    "solve_statics": ("statics.solve", "solve_statics"),
    "solve_statics_batch": ("statics.solve", "solve_statics_batch"),
    "solve_statics_adapted": ("statics.adapted", "solve_statics_adapted"),
    "FrictionalEquilibrium": ("statics.friction", "FrictionalEquilibrium"),
    "slip_onset": ("statics.friction", "slip_onset"),
    "Tolerances": ("_core.tolerances", "Tolerances"),
    "plan_trajectory": ("trajectory.schedule", "plan_trajectory"),
    "TrajectoryResult": ("trajectory.result", "TrajectoryResult"),
    "TrajectoryStatus": ("trajectory.schedule", "TrajectoryStatus"),
    "naive_ramp": ("trajectory.executability", "naive_ramp"),
    "check_executable": ("trajectory.executability", "check_executable"),
    "Verification": ("planning.verify", "Verification"),
    "verify": ("planning.verify", "verify"),
    "verify_many": ("planning.verify", "verify_many"),
}
if TYPE_CHECKING:  # the same names, for static tools and IDEs (tests/test_layers.py)
    from . import actuators as actuators
    from ._compile.cache import clear_programs as clear_programs
    from ._compile.cache import enable_compilation_cache as enable_compilation_cache
    from ._core.names import Model as Model
    from ._core.results import RESULTS as RESULTS
    from ._core.results import status_message as status_message
    from ._core.tolerances import Tolerances as Tolerances
    from .contact.shapes import Box as Box
    from .contact.shapes import Capsule as Capsule
    from .contact.shapes import Circle as Circle
    from .contact.shapes import HalfPlane as HalfPlane
    from .contact.shapes import Obstacles as Obstacles
    from .contact.shapes import Polygon as Polygon
    from .contact.shapes import outward_normal as outward_normal
    from .contact.shapes import signed_distance as signed_distance
    from .io.config import load_problem as load_problem
    from .model import analytic as analytic
    from .model.arm import Arm as Arm
    from .model.functions import backbone as backbone
    from .model.functions import curvature as curvature
    from .model.functions import equilibrium_residual as equilibrium_residual
    from .model.functions import heading as heading
    from .model.functions import length_residual as length_residual
    from .model.functions import point as point
    from .model.functions import point_jacobian as point_jacobian
    from .model.functions import potential_energy as potential_energy
    from .model.functions import tip_jacobian as tip_jacobian
    from .model.functions import tip_pose as tip_pose
    from .model.segment import Segment as Segment
    from .planning.plan import plan as plan
    from .planning.plan import plan_batch as plan_batch
    from .planning.problem import PlanningProblem as PlanningProblem
    from .planning.problem import PlanStatus as PlanStatus
    from .planning.problem import Weights as Weights
    from .planning.replan import Replanner as Replanner
    from .planning.result import PlanResult as PlanResult
    from .planning.sensitivity import plan_jacobian as plan_jacobian
    from .planning.verify import Verification as Verification
    from .planning.verify import verify as verify
    from .planning.verify import verify_many as verify_many
    from .solver import SolveStatus as SolveStatus
    from .solver.augmented_lagrangian import solve_constrained as solve_constrained
    from .solver.options import SolverOptions as SolverOptions
    from .solver.solution import Multipliers as Multipliers
    from .solver.solution import Solution as Solution
    from .solver.solution import Stats as Stats
    from .statics.adapted import solve_statics_adapted as solve_statics_adapted
    from .statics.compliance import compliance as compliance
    from .statics.friction import FrictionalEquilibrium as FrictionalEquilibrium
    from .statics.friction import slip_onset as slip_onset
    from .statics.solve import StaticsSolution as StaticsSolution
    from .statics.solve import StaticsStatus as StaticsStatus
    from .statics.solve import solve_statics as solve_statics
    from .statics.solve import solve_statics_batch as solve_statics_batch
    from .trajectory.executability import check_executable as check_executable
    from .trajectory.executability import naive_ramp as naive_ramp
    from .trajectory.result import TrajectoryResult as TrajectoryResult
    from .trajectory.schedule import TrajectoryStatus as TrajectoryStatus
    from .trajectory.schedule import plan_trajectory as plan_trajectory
__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'smoothcurve' has no attribute {name!r}")
    module, attribute = _EXPORTS[name]
    value = _importlib.import_module(f".{module}", __name__)
    if attribute is not None:
        value = getattr(value, attribute)
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
