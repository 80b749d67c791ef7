"""Response models of the service beyond the contract's ``PlanRequest`` / ``PlanResponse``.

The wire models of ``POST /plan`` are defined once, in :mod:`planner.wire`; the server adds
only the ``id`` under which it keeps a plan (an extra field, allowed by the contract) and the
models of its other routes and of its errors.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from planner.wire import PlanResponse


class PlanResult(PlanResponse):
    """The contract's response, plus the id under which the server keeps the plan."""

    id: str | None = Field(None, description="id of the kept plan: GET /plans/{id}; also in the X-Plan-Id header")


class RobotOut(BaseModel):
    name: str
    description: str
    n_joints: int
    joint_names: list[str]
    joint_kinds: list[Literal["revolute", "continuous", "prismatic"]] = Field(
        description="per joint; a prismatic joint's positions are in m (never converted to degrees)")
    lower_rad: list[float | None] = Field(description="position lower bounds (rad; m for a prismatic joint); "
                                                      "null: none (a continuous joint)")
    upper_rad: list[float | None] = Field(description="position upper bounds (rad; m for a prismatic joint)")
    lower_deg: list[float | None] = Field(description="position lower bounds (deg; m for a prismatic joint)")
    upper_deg: list[float | None] = Field(description="position upper bounds (deg; m for a prismatic joint)")
    effort: list[float | None] = Field(description="torque limits (N m; N for a prismatic joint); null: none given")
    velocity: list[float | None] = Field(description="the robot's velocity limits (rad/s or m/s); null: the request "
                                                     "must give it")
    acceleration: list[float | None] = Field(description="the robot's acceleration limits (rad/s^2 or m/s^2)")
    jerk: list[float | None] = Field(description="the robot's jerk limits (rad/s^3 or m/s^3)")
    has_dynamics: bool = Field(description="inertial data: torques can be checked")
    builtin: bool = Field(description="built in (cannot be removed)")


class RobotIn(BaseModel):
    """``POST /robots``: a robot by its URDF, registered under a name for the caller's key."""

    model_config = ConfigDict(extra="forbid")
    name: str = Field(..., max_length=64, description="letters, digits, '_', '.', '-'; starting with a letter")
    urdf: str = Field(..., description="the URDF's XML text (no DTD, no entities)")
    joints: list[str] | None = Field(None, description="the planned joints in the chain's order (default: every "
                                                       "non-fixed, non-mimic joint)")
    joint_limits: dict | None = Field(None, description="MoveIt's joint_limits.yaml as JSON")
    description: str | None = Field(None, max_length=500)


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
