"""ocqs planner: minimum-time joint trajectories with Optimum Cubic-Quadratic Splines.

The small public API::

    from planner import Problem, Limits, SearchOptions, plan, verify
    result = plan(Problem(via_points, Limits(...)))
    result.trajectory.evaluate(t, order)   # exact pieces
    result.verification.ok                  # independent check

Radians and SI units inside; :mod:`planner.wire` is the request and response of
``POST /plan`` with their units. The library imports neither the service nor the viewer.

Table of contents, in the order a request flows through it (docs/ARCHITECTURE.md):

- :mod:`~planner.problem`: the problem, validated (eqs. 1-8); :mod:`~planner.errors`;
- :mod:`~planner.plan`: the pipeline, top to bottom; C1 or C2 chosen once (``CONTINUITY``);
- :mod:`~planner.units`: the units and numbers the planner works in;
- :mod:`~planner.ocqs`: the report's steps: layout (III.1), pairs (III.2-III.3),
  search (III.6), the C2 pair selection, compensation (III.4);
- :mod:`~planner.connections`: the connections between pairs, ``c1`` and ``c2``;
- :mod:`~planner.dynamics`: torques (Pinocchio) and section III.7;
- :mod:`~planner.refine`: the optimal refinement (the optional ``refine`` extra);
- :mod:`~planner.trajectory`, :mod:`~planner.poly`: the pieces and their exact extrema;
- :mod:`~planner.checks`: the verifier and the lower bounds;
- :mod:`~planner.wire`: the request and response models; :mod:`~planner.cli`: ``python -m planner``;
- :mod:`~planner.robots`: the robot registry, the report's PUMA data, URDFs.
"""

from .checks.verify import Verification, verify
from .errors import InfeasibleProblem, InternalError, InvalidProblem, PlannerError
from .plan import Plan, plan
from .problem import Limits, Problem, SearchOptions
from .trajectory import Trajectory

__all__ = ["InfeasibleProblem", "InternalError", "InvalidProblem", "Limits", "Plan", "PlannerError", "Problem",
           "SearchOptions", "Trajectory", "Verification", "plan", "verify"]
