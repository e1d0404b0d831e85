"""traffic_opt: minimum-time / minimum-jerk coordination of AGV fleets on fixed lanes."""

from .errors import InfeasibleError, ProblemError, SolverError, TrafficOptError
from .problem import Conflict, Geometry, PathGeometry, Problem, Vehicle, load_problem
from .schedule import Schedule, Status

__version__ = "0.1.0"
