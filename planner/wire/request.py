"""The request of ``POST /plan`` (the API contract, version 1 and the version 2 additions).

A request is validated completely here (shapes, finite numbers, positive limits, via-points
inside the position bounds, known robot and options); every error names its field.
Numbers are strict: a string or a boolean where a number belongs is refused. Capabilities
that are not built yet are refused, never ignored. :meth:`PlanRequest.to_problem` gives the
problem in radians and SI units.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationInfo, field_validator, model_validator

from ..errors import InvalidProblem
from ..problem import Limits, Problem, SearchOptions
from ..robots import get_robot, robot_names
from .examples import PUMA_EXAMPLE

Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
Flag = Annotated[bool, Strict()]
THETA_DIV_DEG = 10.0  # the report's first search step (section III.6), whatever the request's units

MAX_VIA_POINTS = 5000
MAX_SAMPLES = 100_000  # samples per response (total_time * sample_rate)
MAX_DURATION = 1e6  # s: timing.min_duration


class PositionLimits(BaseModel):
    model_config = ConfigDict(extra="forbid")
    lower: list[Finite]
    upper: list[Finite]


class LimitsModel(BaseModel):
    model_config = ConfigDict(extra="forbid")
    position: PositionLimits | None = None
    velocity: list[Positive]
    acceleration: list[Positive]
    jerk: list[Positive]
    torque: list[Positive] | None = None


class SearchModel(BaseModel):
    model_config = ConfigDict(extra="forbid")
    enabled: Flag = True
    theta_div: Positive | None = Field(None, description="first search step, in the request's units (deg or "
                                                          "rad); default 10 degrees whatever the units")
    tol: Positive = Field(0.01, description="stop once a phase improves the time by less than this (s)")


Factor = Annotated[float, Strict(), Field(gt=0, le=1, allow_inf_nan=False)]


class ScalingModel(BaseModel):
    """MoveIt's scaling factors: the planner gets the request's limits times these."""

    model_config = ConfigDict(extra="forbid")
    velocity: Factor = Field(1.0, description="factor in (0, 1] on limits.velocity")
    acceleration: Factor = Field(1.0, description="factor in (0, 1] on limits.acceleration")
    jerk: Factor = Field(1.0, description="factor in (0, 1] on limits.jerk")


class TimingModel(BaseModel):
    """The plan slowed down uniformly (t -> c t, c >= 1: the same path and via-points)."""

    model_config = ConfigDict(extra="forbid")
    min_duration: Annotated[float, Strict(), Field(ge=0, le=MAX_DURATION, allow_inf_nan=False)] | None = Field(
        None, description="the total time is at least this (s)")
    duration_quantum: Annotated[float, Strict(), Field(ge=1e-9, le=3600, allow_inf_nan=False)] | None = Field(
        None, description="the total time is a whole multiple of this (s), and so is every sample time (the "
                          "sample period is the multiple of it nearest 1 / sample_rate)")


class StampModel(BaseModel):
    """``builtin_interfaces/msg/Time``."""

    model_config = ConfigDict(extra="forbid")
    sec: Annotated[int, Strict(), Field(ge=-(2 ** 31), lt=2 ** 31)] = 0
    nanosec: Annotated[int, Strict(), Field(ge=0, lt=1_000_000_000)] = 0


class HeaderModel(BaseModel):
    """``std_msgs/msg/Header`` of ``joint_trajectory``."""

    model_config = ConfigDict(extra="forbid")
    frame_id: str = Field("", max_length=256)
    stamp: StampModel = Field(default_factory=StampModel)


class PlanRequest(BaseModel):
    """A planning request. Angles in ``units`` (deg or rad), times in s, torque in N m."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [PUMA_EXAMPLE]})

    robot: str | None = Field("puma600", description="a name from GET /robots, or null: no robot (any number of "
                                                      "joints, kinematic only, no position bounds unless given)")
    units: Literal["rad", "deg"] = "rad"
    via_points: list[list[Finite]] = Field(..., max_length=MAX_VIA_POINTS)
    intervals: list[Positive] | None = None
    limits: LimitsModel
    mode: Literal["constrained", "unconstrained"] = "constrained"
    continuity: Literal["C1", "C2"] = "C1"
    refine: Flag = Field(False, description="improve the OCQS plan towards the time-optimal one under the same "
                                             "limits and continuity (an IPOPT transcription; slower)")
    search: SearchModel = Field(default_factory=SearchModel)
    dynamics: Flag | None = Field(None, description="torque check and dynamic scaling with the robot's model "
                                                     "(section III.7); default: on with a robot, off without")
    payload: Flag = Field(False, description="use the report's '6 (loaded)' link data (PUMA 600)")
    sample_rate: Annotated[float, Strict(), Field(ge=0, le=10000, allow_inf_nan=False)] = 100.0
    scaling: ScalingModel = Field(default_factory=ScalingModel, description="MoveIt's velocity, acceleration "
                                  "and jerk scaling factors, each in (0, 1]: the planner gets the limits times them; "
                                  "report.checks.max_ratio is against the request's own limits")
    timing: TimingModel = Field(default_factory=TimingModel, description="a minimum total time and a time quantum; "
                                "the plan is slowed down uniformly to meet them and verified again")
    trajectory_points: Literal["samples", "via_points"] = Field(
        "samples", description="the points of joint_trajectory: the samples at sample_rate, or one per via-point "
                               "with its exact state (constrained mode only)")
    header: HeaderModel = Field(default_factory=HeaderModel, description="joint_trajectory's header (stamp 0 and "
                                "frame_id empty by default)")

    @field_validator("robot")
    @classmethod
    def _known_robot(cls, v: str | None) -> str | None:
        if v is not None and v not in robot_names():
            raise ValueError(f"unknown robot {v!r}; known robots: {', '.join(robot_names())}")
        return v

    @field_validator("via_points")
    @classmethod
    def _via_shape(cls, v: list[list[float]], info: ValidationInfo):
        if len(v) < 2:
            raise ValueError("needs at least 2 via-points (rows)")
        robot = info.data.get("robot")
        N = get_robot(robot).n_joints if robot else len(v[0])
        for i, row in enumerate(v):
            if len(row) != N:
                raise ValueError(f"row {i} has {len(row)} values; robot {robot!r} has {N} joints")
        return v

    @field_validator("intervals")
    @classmethod
    def _intervals_len(cls, v, info: ValidationInfo):
        via = info.data.get("via_points")
        if v is not None and via is not None and len(v) != len(via) - 1:
            raise ValueError(f"needs n-1 = {len(via) - 1} values, got {len(v)}")
        return v

    @field_validator("limits")
    @classmethod
    def _limits_len(cls, v: LimitsModel, info: ValidationInfo):
        robot = info.data.get("robot")
        if not robot:
            return v
        N = get_robot(robot).n_joints
        for name in ("velocity", "acceleration", "jerk", "torque"):
            vals = getattr(v, name)
            if vals is not None and len(vals) != N:
                raise ValueError(f"{name}: needs {N} values (one per joint), got {len(vals)}")
        if v.position is not None:
            for name in ("lower", "upper"):
                if len(getattr(v.position, name)) != N:
                    raise ValueError(f"position.{name}: needs {N} values, got {len(getattr(v.position, name))}")
            bad = [j for j in range(N) if v.position.lower[j] >= v.position.upper[j]]
            if bad:
                raise ValueError(f"position: joint {bad[0]}: lower bound must be below the upper bound")
        return v

    @field_validator("payload")
    @classmethod
    def _payload_robot(cls, v, info: ValidationInfo):
        if v and info.data.get("robot") not in (None, "puma600"):
            raise ValueError("the payload variant exists for the PUMA 600 only")
        return v

    @model_validator(mode="after")
    def _inside_bounds(self):
        if self.trajectory_points == "via_points" and self.mode != "constrained":
            raise InvalidProblem("one point per via-point needs constrained mode (unconstrained, the joints pass "
                                 "via-point i at different instants)", field="trajectory_points")
        if self.robot is None and self.dynamics:
            raise InvalidProblem("the dynamics need a robot model; with robot null the plan is kinematic",
                                 field="dynamics")
        lower, upper = self.position_bounds_rad()
        via = np.asarray(self.via_points, float) * self.unit_factor
        tol = 1e-12 * (1.0 + np.abs(via))
        out = (via < lower - tol) | (via > upper + tol)
        if out.any():
            i, j = (int(x) for x in np.argwhere(out)[0])
            lo, hi = lower[j] / self.unit_factor, upper[j] / self.unit_factor
            raise InvalidProblem(f"via_points[{i}][{j}] = {self.via_points[i][j]} lies outside the position "
                                 f"bounds [{lo:.6g}, {hi:.6g}] {self.units}", field="via_points")
        return self

    @property
    def unit_factor(self) -> float:
        return math.pi / 180.0 if self.units == "deg" else 1.0

    @property
    def n_joints(self) -> int:
        return len(self.via_points[0])

    @property
    def use_dynamics(self) -> bool:
        return self.robot is not None if self.dynamics is None else self.dynamics

    def position_bounds_rad(self):
        if self.limits.position is None:
            if self.robot is None:
                return np.full(self.n_joints, -np.inf), np.full(self.n_joints, np.inf)
            info = get_robot(self.robot)
            return info.lower.copy(), info.upper.copy()
        f = self.unit_factor
        return np.asarray(self.limits.position.lower) * f, np.asarray(self.limits.position.upper) * f

    def to_problem(self) -> Problem:
        """The problem in radians and SI units, its velocity, acceleration and jerk limits
        multiplied by ``scaling``."""
        f = self.unit_factor
        lower, upper = self.position_bounds_rad()
        lim = self.limits
        # Clip via-points that sit on a bound up to rounding of the unit conversion.
        via = np.clip(np.asarray(self.via_points, float) * f, lower, upper)
        if self.robot is None:
            names = [f"joint{j + 1}" for j in range(self.n_joints)]
            torque = None if lim.torque is None else np.asarray(lim.torque, float)
        else:
            info = get_robot(self.robot)
            names = list(info.joint_names)
            torque = np.asarray(lim.torque, float) if lim.torque is not None else info.effort.copy()
        sc = self.scaling
        return Problem(
            via_points=via,
            limits=Limits(np.asarray(lim.velocity) * (f * sc.velocity), np.asarray(lim.acceleration) * (f * sc.acceleration),
                          np.asarray(lim.jerk) * (f * sc.jerk), lower, upper, torque),
            intervals=None if self.intervals is None else np.asarray(self.intervals, float),
            mode=self.mode,
            continuity=self.continuity,
            search=SearchOptions(self.search.enabled, math.radians(THETA_DIV_DEG) if self.search.theta_div is None
                                 else self.search.theta_div * f, self.search.tol),
            joint_names=names,
            robot=self.robot,
            dynamics=self.use_dynamics,
            payload=self.payload,
            refine=self.refine,
        )
