"""Response models of the service beyond the contract's ``PlanRequest`` / ``PlanResponse``.

The wire models of ``POST /plan`` are defined once, in :mod:`planner.wire`; the server adds
only the ``id`` under which it keeps a plan (an extra field, allowed by the contract) and the
models of its other routes and of its errors.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field

from planner.wire import PlanResponse


class PlanResult(PlanResponse):
    """The contract's response, plus the id under which the server keeps the plan."""

    id: str | None = Field(None, description="id of the kept plan: GET /plans/{id}; also in the X-Plan-Id header")


class RobotOut(BaseModel):
    name: str
    description: str
    n_joints: int
    joint_names: list[str]
    lower_rad: list[float] = Field(description="position lower bounds (rad)")
    upper_rad: list[float] = Field(description="position upper bounds (rad)")
    lower_deg: list[float] = Field(description="position lower bounds (deg)")
    upper_deg: list[float] = Field(description="position upper bounds (deg)")
    effort: list[float] = Field(description="torque limits (N m)")


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    viewer_port: int | None = Field(description="port of the browser viewer, null when it is off")
    plans_stored: int
    plans_running: int = Field(description="plans being computed now (timed-out ones included until they end)")
    plans_waiting: int = Field(description="requests waiting for a planning thread")


class PlanSummary(BaseModel):
    id: str
    created: float = Field(description="Unix time the plan was made")
    robot: str | None = Field(description="the robot's name; null for a plan without a robot")
    mode: str
    n_via_points: int
    total_time: float
    ok: bool = Field(description="report.checks.ok")
    compute_ms: float


class PlanList(BaseModel):
    plans: list[PlanSummary] = Field(description="kept plans, newest first")
    capacity: int


class ErrorMessage(BaseModel):
    detail: str


class ValidationErrorItem(BaseModel):
    loc: list[str | int] = Field(description="where the offending value is: ['body', field, ...]")
    msg: str
    type: str
    input: Any | None = None
    ctx: dict[str, Any] | None = None


class ValidationErrors(BaseModel):
    detail: list[ValidationErrorItem]
