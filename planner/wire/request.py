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
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, Strict, ValidationInfo, field_validator, model_validator

from .. import refine as refinement
from ..errors import InvalidProblem
from ..problem import Limits, Problem, SearchOptions
from ..robots import RobotInfo, get_robot, robot_from_urdf
from ..robots.model import Payload
from ..robots.urdf import MAX_URDF_CHARS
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
    """Per joint, in the request's units (a prismatic joint in m whatever ``units``). A limit
    left out is the robot's (its URDF, its ``joint_limits``); one given may tighten the
    robot's, never loosen it."""

    model_config = ConfigDict(extra="forbid")
    position: PositionLimits | None = None
    velocity: list[Positive] | None = None
    acceleration: list[Positive] | None = None
    jerk: list[Positive] | None = None
    torque: list[Positive] | None = None


class UrdfRobotModel(BaseModel):
    """A robot given by its URDF (the text itself) and, optionally, MoveIt's joint limits."""

    model_config = ConfigDict(extra="forbid")
    urdf: str = Field(..., max_length=MAX_URDF_CHARS, description="the URDF's XML text (no DTD, no entities)")
    name: str | None = Field(None, max_length=128, description="a name to show (default: the URDF's robot name)")
    joints: list[Annotated[str, Field(max_length=256)]] | None = Field(
        None, description="the planned joints in the chain's order (default: every non-fixed, non-mimic joint)")
    joint_limits: dict | None = Field(None, description="MoveIt's joint_limits.yaml as JSON: per joint "
                                      "has_/max_velocity, has_/max_acceleration, has_/max_jerk, "
                                      "has_position_limits, min_/max_position (SI units)")
    _info: RobotInfo | None = PrivateAttr(None)  # parsed once per request (its validators all ask)


class StateModel(BaseModel):
    """A joint state at the first or the last via-point, in the request's units (per joint)."""

    model_config = ConfigDict(extra="forbid")
    velocity: list[Finite] | None = Field(None, description="per joint (default zeros)")
    acceleration: list[Finite] | None = Field(None, description="per joint (default zeros); in C1 the acceleration "
                                              "may jump at t = 0 and T as anywhere pieces meet, so only C2 honours it")


class PayloadModel(BaseModel):
    """A rigid payload fixed to a frame of the robot (default: its flange)."""

    model_config = ConfigDict(extra="forbid")
    mass: Annotated[float, Strict(), Field(ge=0, le=1e4, allow_inf_nan=False)] = Field(..., description="kg")
    com: Annotated[list[Finite], Field(min_length=3, max_length=3)] = Field(
        [0.0, 0.0, 0.0], description="centre of mass in the frame (m)")
    inertia: Annotated[list[Finite], Field(min_length=6, max_length=6)] = Field(
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0], description="about the centre of mass: ixx, iyy, izz, ixy, ixz, iyz (kg m^2)")
    frame: str | None = Field(None, max_length=256, description="the frame it is fixed to (default: the flange)")

    def payload(self) -> Payload:
        return Payload(float(self.mass), tuple(self.com), tuple(self.inertia), self.frame)


class SearchModel(BaseModel):
    model_config = ConfigDict(extra="forbid")
    enabled: Flag = True
    theta_div: Positive | None = Field(None, description="first search step, in the request's units (deg or "
                                                          "rad); default 10 degrees whatever the units")
    tol: Positive = Field(0.01, description="stop once a phase improves the time by less than this (s)")
    spline_states: Flag = Field(True, description="beyond the report: the states of splines along the search's "
                                                  "timing are candidates of the plan too; false: the report's "
                                                  "construction alone (its published figures)")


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

    robot: str | UrdfRobotModel | None = Field(
        "puma600", description="a name from GET /robots; or {urdf, joints, joint_limits}: a robot given by its URDF; "
                               "or null: no robot (any number of joints, kinematic only, no position bounds unless "
                               "given)")
    units: Literal["rad", "deg"] = "rad"
    via_points: list[list[Finite]] = Field(..., max_length=MAX_VIA_POINTS)
    intervals: list[Positive] | None = None
    limits: LimitsModel = Field(default_factory=LimitsModel, description="per joint; each may be left out where "
                                "the robot gives it")
    mode: Literal["constrained", "unconstrained"] = "constrained"
    continuity: Literal["C1", "C2"] = "C1"
    refine: Flag = Field(False, description="improve the OCQS plan towards the time-optimal one under the same "
                                             "limits and continuity (an IPOPT transcription; slower)")
    search: SearchModel = Field(default_factory=SearchModel)
    dynamics: Flag | None = Field(None, description="torque check and dynamic scaling with the robot's model "
                                                     "(section III.7); default: on with a robot, off without")
    dynamics_method: Literal["joint", "report"] = Field(
        "joint", description="section III.7's dynamic scaling: 'joint' slows only the joint whose own inertia breaks "
                             "its torque limit where it can (never slower than 'report'); 'report': the report's "
                             "III.7, every joint's pair or connection scaled by K*")
    payload: Flag | PayloadModel = Field(False, description="true: the report's '6 (loaded)' link data (PUMA 600); "
                                                             "or {mass, com, inertia, frame}: a payload on any robot")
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
    start_state: StateModel | None = Field(None, description="velocity and acceleration at the first via-point "
                                           "(a robot already moving); default at rest")
    end_state: StateModel | None = Field(None, description="velocity and acceleration at the last via-point; default "
                                         "at rest")
    # The robot as validation resolved it (a registered name is resolved once, where the
    # caller's key is known, and planned in a worker thread later).
    _robot: RobotInfo | None = PrivateAttr(None)

    @field_validator("robot")
    @classmethod
    def _known_robot(cls, v):
        if isinstance(v, str) and v.startswith("urdf:"):
            raise ValueError("a robot is named by its name, or given by {urdf: ...}")
        _robot_info(v)  # refused here, naming the robot's field, when unknown or invalid
        return v

    @field_validator("via_points")
    @classmethod
    def _via_shape(cls, v: list[list[float]], info: ValidationInfo):
        if len(v) < 2:
            raise ValueError("needs at least 2 via-points (rows)")
        robot = _robot_info(info.data.get("robot")) if "robot" in info.data else None
        N = robot.n_joints if robot else len(v[0])
        for i, row in enumerate(v):
            if len(row) != N:
                who = f"robot {robot.name!r} has {N} joints" if robot else f"row 0 has {N}"
                raise ValueError(f"row {i} has {len(row)} values; {who}")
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
        robot = _robot_info(info.data.get("robot")) if "robot" in info.data else None
        via = info.data.get("via_points")
        N = robot.n_joints if robot else (len(via[0]) if via else None)
        if N is None:
            return v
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
        robot = info.data.get("robot")
        if v is True and robot not in (None, "puma600"):
            raise ValueError("the report's loaded link exists for the PUMA 600 only; give {mass, com, inertia, "
                             "frame} for another robot's payload")
        if isinstance(v, PayloadModel) and robot is None:
            raise ValueError("a payload needs a robot (with robot null the plan is kinematic)")
        return v

    @model_validator(mode="after")
    def _inside_bounds(self):
        if self.trajectory_points == "via_points" and self.mode != "constrained":
            raise InvalidProblem("one point per via-point needs constrained mode (unconstrained, the joints pass "
                                 "via-point i at different instants)", field="trajectory_points")
        if self.refine and not refinement.available():  # refused here too: a worker process plans it later
            raise InvalidProblem(refinement.MISSING, field="refine")
        self._robot = info = _robot_info(self.robot)
        if self.robot is None and self.dynamics:
            raise InvalidProblem("the dynamics need a robot model; with robot null the plan is kinematic",
                                 field="dynamics")
        if info is not None and self.dynamics and not info.has_dynamics:
            raise InvalidProblem(f"robot {info.name!r} has no inertial data (its URDF's links carry no <inertial> "
                                 f"with a mass): it plans kinematically, with dynamics false", field="dynamics")
        if isinstance(self.payload, PayloadModel) and not self.use_dynamics:
            raise InvalidProblem("a payload matters to the dynamics only: set dynamics true, or leave the payload out",
                                 field="payload")
        self.resolved_limits()  # every limit given by someone, none looser than the robot's
        for end in ("start_state", "end_state"):
            state = getattr(self, end)
            for kind in ("velocity", "acceleration"):
                x = None if state is None else getattr(state, kind)
                if x is not None and len(x) != self.n_joints:
                    raise InvalidProblem(f"needs {self.n_joints} values (one per joint), got {len(x)}",
                                         field=f"{end}.{kind}")
        timing = self.timing.min_duration is not None or self.timing.duration_quantum is not None
        moving_end = self.end_state is not None and any(
            any(x or []) for x in (self.end_state.velocity, self.end_state.acceleration))
        if timing and moving_end:
            raise InvalidProblem("a timing needs the plan to end at rest: a uniform slow-down would change the end "
                                 "state and a hold at the end would stop it; leave timing out or end at rest",
                                 field="timing")
        lower, upper = self.position_bounds_rad()
        f = self.unit_factors
        via = np.asarray(self.via_points, float) * f
        tol = 1e-12 * (1.0 + np.abs(via))
        out = (via < lower - tol) | (via > upper + tol)
        if out.any():
            i, j = (int(x) for x in np.argwhere(out)[0])
            lo, hi = lower[j] / f[j], upper[j] / f[j]
            unit = "m" if self.linear[j] else self.units
            raise InvalidProblem(f"via_points[{i}][{j}] = {self.via_points[i][j]} lies outside the position "
                                 f"bounds [{lo:.6g}, {hi:.6g}] {unit}", field="via_points")
        return self

    @property
    def robot_info(self) -> RobotInfo | None:
        return self._robot if self._robot is not None else _robot_info(self.robot)

    @property
    def robot_key(self) -> str | None:
        """The registry's key of the robot (its name, or the ``urdf:...`` key of a URDF robot)."""
        info = self.robot_info
        return None if info is None else info.key

    @property
    def robot_name(self) -> str | None:
        info = self.robot_info
        return None if info is None else info.name

    @property
    def linear(self) -> np.ndarray:
        """Per joint, True for a prismatic joint (metres whatever ``units``)."""
        info = self.robot_info
        return np.zeros(self.n_joints, bool) if info is None else info.linear

    @property
    def unit_factors(self) -> np.ndarray:
        """Per joint, SI per request unit: pi/180 for an angle in deg, 1 for rad and for metres."""
        return np.where(self.linear, 1.0, self.unit_factor)

    def resolved_limits(self) -> dict[str, np.ndarray]:
        """Velocity, acceleration and jerk limits in SI units (before ``scaling``): the
        request's where it gives them, else the robot's; a request's limit looser than the
        robot's, or a limit nobody gives, is refused naming it."""
        info = self.robot_info
        f = self.unit_factors
        out = {}
        for kind in ("velocity", "acceleration", "jerk"):
            given = getattr(self.limits, kind)
            robot = info.limit(kind) if info is not None else np.full(self.n_joints, np.nan)
            if given is None:
                missing = np.flatnonzero(np.isnan(robot))
                if len(missing):
                    j = int(missing[0])
                    who = f"joint {self._joint_name(j)!r} of robot {info.name!r}" if info is not None else "a request"
                    more = " (or robot.joint_limits: max_" + kind + ")" if info is not None and not info.builtin else ""
                    raise InvalidProblem(f"needed: {who} has no {kind} limit; give limits.{kind}{more}",
                                         field=f"limits.{kind}")
                out[kind] = robot.copy()
                continue
            value = np.asarray(given, float) * f
            looser = np.flatnonzero(value > robot * (1.0 + 1e-12))  # nan (no robot limit) compares False
            if len(looser):
                j = int(looser[0])
                raise InvalidProblem(f"joint {self._joint_name(j)!r}: {given[j]:g} is above robot {info.name!r}'s "
                                     f"limit {robot[j] / f[j]:g}; a request may tighten a robot's limit, never "
                                     f"loosen it", field=f"limits.{kind}")
            out[kind] = value
        return out

    def _joint_name(self, j: int) -> str:
        info = self.robot_info
        return info.joint_names[j] if info is not None else f"joint{j + 1}"

    @property
    def unit_factor(self) -> float:
        return math.pi / 180.0 if self.units == "deg" else 1.0

    @property
    def n_joints(self) -> int:
        return len(self.via_points[0])

    @property
    def use_dynamics(self) -> bool:
        if self.dynamics is not None:
            return self.dynamics
        info = self.robot_info
        return info is not None and info.has_dynamics

    def position_bounds_rad(self):
        """Position bounds in SI units (rad, m): the request's where it gives them (within the
        robot's), else the robot's."""
        info = self.robot_info
        if info is None:
            robot_lo, robot_hi = np.full(self.n_joints, -np.inf), np.full(self.n_joints, np.inf)
        else:
            robot_lo, robot_hi = info.lower.copy(), info.upper.copy()
        if self.limits.position is None:
            return robot_lo, robot_hi
        f = self.unit_factors
        lo, hi = np.asarray(self.limits.position.lower) * f, np.asarray(self.limits.position.upper) * f
        for name, v, wider in (("lower", lo, lo < robot_lo - 1e-12 * (1 + np.abs(robot_lo))),
                               ("upper", hi, hi > robot_hi + 1e-12 * (1 + np.abs(robot_hi)))):
            if wider.any():
                j = int(np.flatnonzero(wider)[0])
                raise InvalidProblem(f"joint {self._joint_name(j)!r}: {v[j] / f[j]:.6g} is outside robot "
                                     f"{info.name!r}'s range [{robot_lo[j] / f[j]:.6g}, {robot_hi[j] / f[j]:.6g}]; "
                                     f"a request may tighten a robot's limit, never loosen it",
                                     field=f"limits.position.{name}")
        return np.maximum(lo, robot_lo), np.minimum(hi, robot_hi)

    def to_problem(self) -> Problem:
        """The problem in radians and SI units, its velocity, acceleration and jerk limits
        multiplied by ``scaling``."""
        f = self.unit_factors
        lower, upper = self.position_bounds_rad()
        lim = self.limits
        # Clip via-points that sit on a bound up to rounding of the unit conversion.
        via = np.clip(np.asarray(self.via_points, float) * f, lower, upper)
        info = self.robot_info
        if info is None:
            names = [f"joint{j + 1}" for j in range(self.n_joints)]
            torque = None if lim.torque is None else np.asarray(lim.torque, float)
        else:
            names = list(info.joint_names)
            torque = np.asarray(lim.torque, float) if lim.torque is not None else info.effort.copy()
            if lim.torque is not None:
                looser = np.flatnonzero(torque > info.effort * (1.0 + 1e-12))
                if len(looser):
                    j = int(looser[0])
                    raise InvalidProblem(f"joint {names[j]!r}: {torque[j]:g} is above robot {info.name!r}'s effort "
                                         f"limit {info.effort[j]:g}; a request may tighten a robot's limit, never "
                                         f"loosen it", field="limits.torque")
        dynamics = self.use_dynamics
        if dynamics and torque is not None and np.isnan(torque).any():
            j = int(np.flatnonzero(np.isnan(torque))[0])
            raise InvalidProblem(f"needed: joint {names[j]!r} has no effort limit in the robot's URDF; give "
                                 f"limits.torque (or plan with dynamics false)", field="limits.torque")
        v = self.resolved_limits()
        sc = self.scaling
        payload = self.payload.payload() if isinstance(self.payload, PayloadModel) else self.payload
        theta = math.radians(THETA_DIV_DEG) if self.search.theta_div is None else self.search.theta_div * f
        if self.search.theta_div is None and self.linear.any():
            # 10 degrees of an angle; for a prismatic joint the same fraction of its range, or 1 cm
            span = upper - lower
            theta = np.where(self.linear, np.where(np.isfinite(span), span / 36.0, 0.01), theta)
        return Problem(
            via_points=via,
            limits=Limits(v["velocity"] * sc.velocity, v["acceleration"] * sc.acceleration, v["jerk"] * sc.jerk,
                          lower, upper, torque),
            intervals=None if self.intervals is None else np.asarray(self.intervals, float),
            mode=self.mode,
            continuity=self.continuity,
            search=SearchOptions(self.search.enabled, theta, self.search.tol, self.search.spline_states),
            joint_names=names,
            robot=None if info is None else info.key,
            dynamics=dynamics,
            dynamics_method=self.dynamics_method,
            payload=payload,
            refine=self.refine,
            **self._states(),
        )

    def _states(self) -> dict:
        """The boundary states in SI units (None: at rest)."""
        out = {}
        for end in ("start", "end"):
            state = getattr(self, f"{end}_state")
            for kind in ("velocity", "acceleration"):
                x = None if state is None else getattr(state, kind)
                out[f"{end}_{kind}"] = None if x is None else np.asarray(x, float) * self.unit_factors
        return out


def _robot_info(robot) -> RobotInfo | None:
    """The robot of a request's ``robot`` value (None without a robot)."""
    if robot is None:
        return None
    if isinstance(robot, UrdfRobotModel):
        if robot._info is None:
            robot._info = robot_from_urdf(robot.urdf, robot.name, robot.joints, robot.joint_limits)
        return robot._info
    return get_robot(robot)
