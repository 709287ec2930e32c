"""smoothcurve: the contact-implicit Smooth Curvature Model for soft continuum robots, in JAX.

Importing smoothcurve switches JAX to float64 (``jax_enable_x64``): the physics and its
tolerances assume it. The public names are imported on first use, so that ``import smoothcurve``
(and the command line's ``--help`` and its refusals of bad arguments) do not wait for JAX.
"""

import importlib as _importlib
import os as _os
import sys as _sys

if "jax" in _sys.modules:
    _sys.modules["jax"].config.update("jax_enable_x64", True)
else:  # read by JAX when it is first imported
    _os.environ["JAX_ENABLE_X64"] = "1"

__version__ = "0.1.0"

# public name -> (module, attribute); a module of its own when the attribute is None
_EXPORTS = {
    "actuators": ("actuators", None),
    "analytic": ("analytic", None),
    "Arm": ("_arm", "Arm"),
    "enable_compilation_cache": ("_cache", "enable_compilation_cache"),
    "clear_programs": ("_cache", "clear_programs"),
    "backbone": ("_chain", "backbone"),
    "curvature": ("_chain", "curvature"),
    "equilibrium_residual": ("_chain", "equilibrium_residual"),
    "heading": ("_chain", "heading"),
    "length_residual": ("_chain", "length_residual"),
    "point": ("_chain", "point"),
    "point_jacobian": ("_chain", "point_jacobian"),
    "potential_energy": ("_chain", "potential_energy"),
    "tip_jacobian": ("_chain", "tip_jacobian"),
    "tip_pose": ("_chain", "tip_pose"),
    "load_problem": ("_config", "load_problem"),
    "Obstacles": ("_obstacles", "Obstacles"),
    "Circle": ("_obstacles", "Circle"),
    "HalfPlane": ("_obstacles", "HalfPlane"),
    "Box": ("_obstacles", "Box"),
    "Polygon": ("_obstacles", "Polygon"),
    "Capsule": ("_obstacles", "Capsule"),
    "signed_distance": ("_obstacles", "signed_distance"),
    "outward_normal": ("_obstacles", "outward_normal"),
    "plan": ("_planning", "plan"),
    "plan_batch": ("_planning", "plan_batch"),
    "PlanningProblem": ("_problem", "PlanningProblem"),
    "PlanStatus": ("_problem", "PlanStatus"),
    "Weights": ("_problem", "Weights"),
    "PlanResult": ("_results", "PlanResult"),
    "plan_jacobian": ("_sensitivity", "plan_jacobian"),
    "Segment": ("_segment", "Segment"),
    "RESULTS": ("_solver", "RESULTS"),
    "Multipliers": ("_solver", "Multipliers"),
    "Solution": ("_solver", "Solution"),
    "SolverOptions": ("_solver", "SolverOptions"),
    "SolveStatus": ("_solver", "SolveStatus"),
    "Stats": ("_solver", "Stats"),
    "solve_constrained": ("_solver", "solve_constrained"),
    "status_message": ("_solver", "status_message"),
    "StaticsSolution": ("_statics", "StaticsSolution"),
    "compliance": ("_statics", "compliance"),
    "StaticsStatus": ("_statics", "StaticsStatus"),
    "solve_statics": ("_statics", "solve_statics"),
    "solve_statics_batch": ("_statics", "solve_statics_batch"),
    "solve_statics_adapted": ("_adapted", "solve_statics_adapted"),
    "Tolerances": ("_tolerances", "Tolerances"),
    "plan_trajectory": ("_trajectory", "plan_trajectory"),
    "TrajectoryResult": ("_trajectory", "TrajectoryResult"),
    "TrajectoryStatus": ("_trajectory", "TrajectoryStatus"),
    "naive_ramp": ("_trajectory", "naive_ramp"),
    "check_executable": ("_trajectory", "check_executable"),
    "Verification": ("_verify", "Verification"),
    "verify": ("_verify", "verify"),
    "verify_many": ("_verify", "verify_many"),
}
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
