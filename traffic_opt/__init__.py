"""traffic_opt: minimum-time / minimum-jerk coordination of AGV fleets on fixed lanes."""

from .api import plan, smooth, solve
from .errors import InfeasibleError, ProblemError, SolverError, TrafficOptError
from .plan import Plan, load_plan
from .problem import Conflict, Geometry, PathGeometry, Problem, Vehicle, load_problem
from .schedule import Schedule, Status
from .verify import Report, Violation, verify

__version__ = "0.1.0"

__all__ = [
    "Conflict",
    "Geometry",
    "InfeasibleError",
    "PathGeometry",
    "Plan",
    "Problem",
    "ProblemError",
    "Report",
    "Schedule",
    "SolverError",
    "Status",
    "TrafficOptError",
    "Vehicle",
    "Violation",
    "load_plan",
    "load_problem",
    "plan",
    "smooth",
    "solve",
    "verify",
]
