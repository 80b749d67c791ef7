"""The wire models of ``POST /plan``: one definition, used by the command line, the server
and the tests.

- :mod:`~planner.wire.request`: ``PlanRequest``, validated completely, every error naming
  its field; ``to_problem()`` in radians and SI;
- :mod:`~planner.wire.response`: ``PlanResponse`` (its report made of the planner's own
  report types), ``build_response`` and ``plan_request`` (validate, plan, serialise);
- :mod:`~planner.wire.examples`: the report's PUMA 600 case as a request.
"""

from .examples import PUMA_EXAMPLE
from .request import MAX_SAMPLES, MAX_VIA_POINTS, THETA_DIV_DEG, LimitsModel, PlanRequest, PositionLimits, SearchModel
from .response import JointTrajectory, Piece, PlanResponse, Report, Samples, build_response, plan_request

__all__ = ["MAX_SAMPLES", "MAX_VIA_POINTS", "PUMA_EXAMPLE", "THETA_DIV_DEG", "JointTrajectory", "LimitsModel", "Piece",
           "PlanRequest", "PlanResponse", "PositionLimits", "Report", "Samples", "SearchModel", "build_response",
           "plan_request"]
