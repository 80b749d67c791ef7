"""ocqs planner: minimum-time joint trajectories with Optimum Cubic-Quadratic Splines.

The small public API::

    from planner import Problem, Limits, SearchOptions, plan, verify
    result = plan(Problem(via_points, Limits(...)))
    result.trajectory.evaluate(t, order)   # exact pieces
    result.verification.ok                  # independent check

Radians and SI units inside; see :mod:`planner.schema` for the wire format with units.
"""

from .errors import InfeasibleProblem, InvalidProblem, PlannerError
from .plan import Plan, plan
from .problem import Limits, Problem, SearchOptions
from .trajectory import Trajectory
from .verify import Verification, verify

__all__ = ["InfeasibleProblem", "InvalidProblem", "Limits", "Plan", "PlannerError", "Problem", "SearchOptions",
           "Trajectory", "Verification", "plan", "verify"]
