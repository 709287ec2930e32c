"""The constrained solver: a PHR augmented Lagrangian with implicit differentiation."""

from .augmented_lagrangian import solve_constrained as solve_constrained
from .options import SolverOptions as SolverOptions
from .solution import RESULTS as RESULTS
from .solution import Multipliers as Multipliers
from .solution import Solution as Solution
from .solution import SolveStatus as SolveStatus
from .solution import Stats as Stats
from .solution import status_message as status_message
