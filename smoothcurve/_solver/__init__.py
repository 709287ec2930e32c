"""The constrained solver: a PHR augmented Lagrangian with implicit differentiation."""

from ._augmented_lagrangian import solve_constrained as solve_constrained
from ._options import SolverOptions as SolverOptions
from ._solution import RESULTS as RESULTS
from ._solution import Multipliers as Multipliers
from ._solution import Solution as Solution
from ._solution import SolveStatus as SolveStatus
from ._solution import Stats as Stats
from ._solution import status_message as status_message
