"""The wire models of ``POST /plan``: one definition, used by the command line, the server
and the tests.

- :mod:`~planner.wire.request`: ``PlanRequest``, validated completely, every error naming
  its field; ``to_problem()`` in radians and SI;
- :mod:`~planner.wire.response`: ``PlanResponse`` (its report made of the planner's own
  report types), ``build_response`` and ``plan_request`` (validate, plan, serialise);
- :mod:`~planner.wire.formats`: the outputs a controller takes: the CSV of a response and
  its ROS 2 ``JointTrajectory`` message;
- :mod:`~planner.wire.examples`: the report's PUMA 600 case as a request.
"""

from .examples import PUMA_EXAMPLE
from .formats import CSV_UNITS, csv_columns, ros2_message, trajectory_csv, trajectory_of
from .request import (
    MAX_SAMPLES,
    MAX_VIA_POINTS,
    THETA_DIV_DEG,
    HeaderModel,
    LimitsModel,
    PlanRequest,
    PositionLimits,
    ScalingModel,
    SearchModel,
    TimingModel,
)
from .response import Header, JointTrajectory, Piece, PlanResponse, Report, Samples, TimingReport, build_response, plan_request

__all__ = ["CSV_UNITS", "MAX_SAMPLES", "MAX_VIA_POINTS", "PUMA_EXAMPLE", "THETA_DIV_DEG", "Header", "HeaderModel",
           "JointTrajectory", "LimitsModel", "Piece", "PlanRequest", "PlanResponse", "PositionLimits", "Report",
           "Samples", "ScalingModel", "SearchModel", "TimingModel", "TimingReport", "build_response", "csv_columns",
           "plan_request", "ros2_message", "trajectory_csv", "trajectory_of"]
