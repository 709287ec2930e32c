"""smoothcurve: the contact-implicit Smooth Curvature Model for soft continuum robots, in JAX.

Importing smoothcurve switches JAX to float64 (``jax_enable_x64``): the physics and its
tolerances assume it.
"""

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from . import actuators as actuators  # noqa: E402
from . import analytic as analytic  # noqa: E402
from ._arm import Arm as Arm  # noqa: E402
from ._cache import enable_compilation_cache as enable_compilation_cache  # noqa: E402
from ._chain import backbone as backbone  # noqa: E402
from ._chain import curvature as curvature  # noqa: E402
from ._chain import equilibrium_residual as equilibrium_residual  # noqa: E402
from ._chain import heading as heading  # noqa: E402
from ._chain import length_residual as length_residual  # noqa: E402
from ._chain import point as point  # noqa: E402
from ._chain import point_jacobian as point_jacobian  # noqa: E402
from ._chain import potential_energy as potential_energy  # noqa: E402
from ._chain import tip_jacobian as tip_jacobian  # noqa: E402
from ._chain import tip_pose as tip_pose  # noqa: E402
from ._config import load_problem as load_problem  # noqa: E402
from ._obstacles import Obstacles as Obstacles  # noqa: E402
from ._planning import plan as plan  # noqa: E402
from ._planning import plan_batch as plan_batch  # noqa: E402
from ._problem import PlanningProblem as PlanningProblem  # noqa: E402
from ._problem import PlanStatus as PlanStatus  # noqa: E402
from ._problem import Weights as Weights  # noqa: E402
from ._results import PlanResult as PlanResult  # noqa: E402
from ._segment import Segment as Segment  # noqa: E402
from ._solver import RESULTS as RESULTS  # noqa: E402
from ._solver import Multipliers as Multipliers  # noqa: E402
from ._solver import Solution as Solution  # noqa: E402
from ._solver import SolverOptions as SolverOptions  # noqa: E402
from ._solver import SolveStatus as SolveStatus  # noqa: E402
from ._solver import Stats as Stats  # noqa: E402
from ._solver import solve_constrained as solve_constrained  # noqa: E402
from ._solver import status_message as status_message  # noqa: E402
from ._statics import StaticsSolution as StaticsSolution  # noqa: E402
from ._statics import StaticsStatus as StaticsStatus  # noqa: E402
from ._statics import solve_statics as solve_statics  # noqa: E402
from ._statics import solve_statics_batch as solve_statics_batch  # noqa: E402
from ._tolerances import Tolerances as Tolerances  # noqa: E402
from ._verify import Verification as Verification  # noqa: E402
from ._verify import verify as verify  # noqa: E402
from ._verify import verify_many as verify_many  # noqa: E402

__version__ = "0.1.0"

__all__ = sorted(name for name in dir() if not name.startswith("_"))
