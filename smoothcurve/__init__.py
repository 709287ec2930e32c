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
    "analytic": ("model.analytic", None),
    "Arm": ("model.arm", "Arm"),
    "enable_compilation_cache": ("_compile.cache", "enable_compilation_cache"),
    "clear_programs": ("_compile.cache", "clear_programs"),
    "backbone": ("model.chain", "backbone"),
    "curvature": ("model.chain", "curvature"),
    "equilibrium_residual": ("model.chain", "equilibrium_residual"),
    "heading": ("model.chain", "heading"),
    "length_residual": ("model.chain", "length_residual"),
    "point": ("model.chain", "point"),
    "point_jacobian": ("model.chain", "point_jacobian"),
    "potential_energy": ("model.chain", "potential_energy"),
    "tip_jacobian": ("model.chain", "tip_jacobian"),
    "tip_pose": ("model.chain", "tip_pose"),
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
    "plan_jacobian": ("planning.sensitivity", "plan_jacobian"),
    "Segment": ("model.segment", "Segment"),
    "RESULTS": ("_core.results", "RESULTS"),
    "Multipliers": ("solver", "Multipliers"),
    "Solution": ("solver", "Solution"),
    "SolverOptions": ("solver", "SolverOptions"),
    "SolveStatus": ("solver", "SolveStatus"),
    "Stats": ("solver", "Stats"),
    "solve_constrained": ("solver", "solve_constrained"),
    "status_message": ("solver", "status_message"),
    "StaticsSolution": ("statics.solve", "StaticsSolution"),
    "compliance": ("statics.solve", "compliance"),
    "StaticsStatus": ("statics.solve", "StaticsStatus"),
    "solve_statics": ("statics.solve", "solve_statics"),
    "solve_statics_batch": ("statics.solve", "solve_statics_batch"),
    "solve_statics_adapted": ("statics.adapted", "solve_statics_adapted"),
    "Tolerances": ("_core.tolerances", "Tolerances"),
    "plan_trajectory": ("trajectory.schedule", "plan_trajectory"),
    "TrajectoryResult": ("trajectory.schedule", "TrajectoryResult"),
    "TrajectoryStatus": ("trajectory.schedule", "TrajectoryStatus"),
    "naive_ramp": ("trajectory.executability", "naive_ramp"),
    "check_executable": ("trajectory.schedule", "check_executable"),
    "Verification": ("planning.verify", "Verification"),
    "verify": ("planning.verify", "verify"),
    "verify_many": ("planning.verify", "verify_many"),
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
