"""The wire models of ``POST /plan`` (docs: the API contract, version 1).

One definition, used by the command line, the server and the tests. A request is
validated completely here (shapes, finite numbers, positive limits, via-points inside the
position bounds, known robot and options); every error names its field. Capabilities that
are not built yet are refused, never ignored.
"""

from __future__ import annotations

import math
from typing import Annotated, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, Strict, ValidationInfo, field_validator, model_validator

from .dynamic_scaling import DynamicsReport
from .errors import InvalidProblem
from .plan import JointReport, plan, problem_dynamics
from .problem import Limits, Problem, SearchOptions
from .refine import RefineReport
from .robots import get_robot, puma_dh, robot_names
from .verify import Verification

# Numbers are strict: a string ("0.1") or a boolean where a number belongs is a bug of the
# caller's and a 422 naming the field, never coerced (integers are numbers and accepted).
Finite = Annotated[float, Strict(), Field(allow_inf_nan=False)]
Positive = Annotated[float, Strict(), Field(gt=0, allow_inf_nan=False)]
Flag = Annotated[bool, Strict()]
THETA_DIV_DEG = 10.0  # the report's first search step (section III.6), whatever the request's units

PUMA_EXAMPLE = {
    "robot": "puma600",
    "units": "deg",
    "via_points": [list(row) for row in puma_dh.TABLE1_VIA_DEG],
    "intervals": None,
    "limits": {
        "velocity": list(puma_dh.TABLE2_VELOCITY_DEG),
        "acceleration": list(puma_dh.TABLE2_ACCELERATION_DEG),
        "jerk": list(puma_dh.TABLE2_JERK_DEG),
        "torque": list(puma_dh.TABLE2_TORQUE_NM),
    },
    "mode": "constrained",
    "continuity": "C1",
    "search": {"enabled": True, "theta_div": 10, "tol": 0.01},
    "sample_rate": 100,
}

MAX_VIA_POINTS = 5000
MAX_SAMPLES = 100_000  # samples per response (total_time * sample_rate)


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
        """The problem in radians and SI units."""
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
        return Problem(
            via_points=via,
            limits=Limits(np.asarray(lim.velocity) * f, np.asarray(lim.acceleration) * f,
                          np.asarray(lim.jerk) * f, lower, upper, torque),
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


# ---- response -----------------------------------------------------------------------


class Piece(BaseModel):
    kind: str = Field(description="role of the piece: cubic, quadratic, connection, dwell, or refined (a step of "
                                  "the refinement's constant-acceleration or constant-jerk pieces)")
    t0: float
    t1: float
    coeffs: list[float] = Field(description="value(t) = sum_k coeffs[k] (t - t0)^k, request units")


class Samples(BaseModel):
    t: list[float]
    position: list[list[float]]
    velocity: list[list[float]]
    acceleration: list[list[float]]
    jerk: list[list[float]]
    torque: list[list[float]] | None = None


class TimeFromStart(BaseModel):
    sec: int
    nanosec: int


class TrajectoryPoint(BaseModel):
    positions: list[float]
    velocities: list[float]
    accelerations: list[float]
    effort: list[float] = Field(default_factory=list)
    time_from_start: TimeFromStart


class JointTrajectory(BaseModel):
    joint_names: list[str]
    points: list[TrajectoryPoint]


class Report(BaseModel):
    """The report beside every plan. Its parts are the planner's own report types (one
    definition each: a field added there appears here and in the OpenAPI document)."""

    per_joint: list[JointReport]
    checks: Verification
    compute_ms: float
    lower_bound: float = Field(description="rigorous lower bound on the total time (s): v+a in C1, jerk-aware in C2")
    lower_bound_per_joint: list[float]
    gap: float = Field(description="total_time / lower_bound")
    assumed_intervals: list[float]
    dynamics: DynamicsReport | None = None
    refine: RefineReport | None = None


class PlanResponse(BaseModel):
    total_time: float
    units: Literal["rad", "deg"]
    mode: Literal["constrained", "unconstrained"]
    continuity: str = "C1"
    joint_names: list[str]
    via_times: list[list[float]]
    pieces: list[list[Piece]]
    samples: Samples | None = None
    joint_trajectory: JointTrajectory | None = None
    report: Report


def _clean(a) -> list:
    """Floats for JSON; never NaN (a NaN here is a bug and raises)."""
    arr = np.asarray(a, float)
    if not np.isfinite(arr).all():
        raise ArithmeticError("non-finite number in a plan")
    return arr.tolist()


def build_response(req: PlanRequest, plan, max_samples: int = MAX_SAMPLES) -> PlanResponse:
    """The response of the contract for a plan. The number of samples (total time times
    ``sample_rate``) is known only once the plan is made; past ``max_samples`` the request
    is refused naming ``sample_rate``, since a long plan sampled finely fills the memory."""
    f = 1.0 / req.unit_factor
    traj = plan.trajectory
    total = traj.total_time
    if req.sample_rate > 0 and total * req.sample_rate > max_samples:
        raise InvalidProblem(
            f"{total:.6g} s at {req.sample_rate:g} Hz would be {total * req.sample_rate:.3g} samples, over the "
            f"limit of {max_samples}; lower sample_rate (0 for none: the pieces are the exact trajectory)",
            field="sample_rate")
    pieces = []
    for b, c, k in zip(traj.breaks, traj.coeffs, traj.kinds):
        pieces.append([Piece(kind=k[p], t0=float(b[p]), t1=float(b[p + 1]), coeffs=_clean(c[p] * f))
                       for p in range(len(c))])
    samples = jt = None
    if req.sample_rate > 0:
        s = traj.sample(req.sample_rate)
        tau = None
        if plan.problem.dynamics:
            tau = problem_dynamics(plan.problem).torques(s["position"], s["velocity"], s["acceleration"])
        samples = Samples(t=_clean(s["t"]), torque=None if tau is None else _clean(tau),
                          **{k: _clean(s[k] * f) for k in ("position", "velocity", "acceleration", "jerk")})
        pts = []
        for i, t in enumerate(s["t"]):
            ns = int(round(float(t) * 1e9))
            pts.append(TrajectoryPoint(positions=s["position"][i].tolist(), velocities=s["velocity"][i].tolist(),
                                       accelerations=s["acceleration"][i].tolist(),
                                       effort=[] if tau is None else tau[i].tolist(),
                                       time_from_start=TimeFromStart(sec=ns // 1_000_000_000,
                                                                     nanosec=ns % 1_000_000_000)))
        jt = JointTrajectory(joint_names=list(traj.joint_names), points=pts)
    v = plan.verification
    for x in (v.max_ratio.velocity, v.max_ratio.acceleration, v.max_ratio.jerk, v.max_ratio.torque or []):
        _clean(x)
    checks = v.in_units(f)
    report = Report(per_joint=plan.per_joint, checks=checks, compute_ms=plan.compute_ms, lower_bound=plan.lower_bound,
                    lower_bound_per_joint=_clean(plan.lower_bound_per_joint), gap=plan.gap,
                    assumed_intervals=_clean(plan.intervals), dynamics=plan.dynamics, refine=plan.refine)
    return PlanResponse(total_time=traj.total_time, units=req.units, mode=req.mode, continuity=req.continuity,
                        joint_names=list(traj.joint_names), via_times=_clean(traj.via_times), pieces=pieces,
                        samples=samples, joint_trajectory=jt, report=report)


def plan_request(req: PlanRequest, max_samples: int = MAX_SAMPLES) -> PlanResponse:
    """Validate, plan and serialise: the whole ``POST /plan``."""
    return build_response(req, plan(req.to_problem()), max_samples)
