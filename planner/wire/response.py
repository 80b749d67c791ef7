"""The response of ``POST /plan`` and the whole request-to-response path.

The report's parts are the planner's own report types (one definition each): a field added
to one appears in the response and in the OpenAPI document with no other edit.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from ..checks.verify import Verification, verify
from ..dynamics.scaling import DynamicsReport
from ..errors import InvalidProblem
from ..plan import JointReport, plan, problem_dynamics
from ..refine import RefineReport, dilate
from ..trajectory import Trajectory
from .request import MAX_SAMPLES, PlanRequest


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
    """``builtin_interfaces/msg/Duration``."""

    sec: int
    nanosec: int


class Stamp(BaseModel):
    """``builtin_interfaces/msg/Time``."""

    sec: int = 0
    nanosec: int = 0


class Header(BaseModel):
    """``std_msgs/msg/Header``."""

    stamp: Stamp = Field(default_factory=Stamp)
    frame_id: str = ""


class TrajectoryPoint(BaseModel):
    """``trajectory_msgs/msg/JointTrajectoryPoint``: radians and SI."""

    positions: list[float]
    velocities: list[float]
    accelerations: list[float]
    effort: list[float] = Field(default_factory=list, description="N m, when the dynamics ran; empty otherwise")
    time_from_start: TimeFromStart


class JointTrajectory(BaseModel):
    """A whole ROS 2 ``trajectory_msgs/msg/JointTrajectory``, radians and SI."""

    header: Header = Field(default_factory=Header)
    joint_names: list[str]
    points: list[TrajectoryPoint]


class TimingReport(BaseModel):
    """The uniform slow-down of ``timing`` (t -> c t), or from a moving start the hold at the
    end (a slow-down would change the start state)."""

    planned_time: float = Field(description="the plan's total time before the slow-down (s)")
    dilation: float = Field(description="c >= 1: velocities divided by c, accelerations by c^2, jerks by c^3")
    duration_quantum: float | None = None
    dwell: float = Field(0.0, description="seconds the plan holds its last via-point at rest to meet the timing "
                                          "(from a moving start state, which a slow-down would change)")


class Report(BaseModel):
    """The report beside every plan. Its parts are the planner's own report types (one
    definition each: a field added there appears here and in the OpenAPI document)."""

    per_joint: list[JointReport]
    checks: Verification
    compute_ms: float
    lower_bound: float = Field(description="rigorous lower bound on the total time (s): the best of the per-joint "
                                           "bounds (v+a in C1, jerk-aware in C2) and, in constrained mode, the "
                                           "synchronised bound")
    lower_bound_per_joint: list[float] = Field(description="per joint, the time it needs on its own (s)")
    lower_bound_synchronised: float | None = Field(None, description="constrained mode: a bound that knows the "
                                                   "joints share their via instants (s); null in unconstrained mode")
    gap: float = Field(description="total_time / lower_bound")
    assumed_intervals: list[float]
    dynamics: DynamicsReport | None = None
    refine: RefineReport | None = None
    timing: TimingReport | None = Field(None, description="with timing in the request: the slow-down applied "
                                        "(per_joint keeps the planner's own times, before it)")
    notes: list[str] = Field(default_factory=list, description="what the planner did beyond the report's "
                             "construction and why: a fallback taken (stopping at every via-point, the report's "
                             "construction for a plan the verifier refused)")


class PlanResponse(BaseModel):
    total_time: float
    units: Literal["rad", "deg"]
    mode: Literal["constrained", "unconstrained"]
    continuity: str = "C1"
    joint_names: list[str]
    joint_kinds: list[Literal["revolute", "continuous", "prismatic"]] | None = Field(
        None, description="per joint: a prismatic joint's positions are in m whatever units says (revolute for "
                          "every joint without a robot)")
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


def _duration(t: float) -> TimeFromStart:
    ns = int(round(float(t) * 1e9))
    return TimeFromStart.model_construct(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _snap_end(traj: Trajectory, T: float) -> Trajectory:
    """The last break of every joint (and the last via instant) set to T where the dilation
    left it within rounding of T: the total time is then exactly T."""
    near = lambda x: abs(x - T) <= 1e-12 * T  # noqa: E731
    breaks = []
    for b in traj.breaks:
        b = np.array(b, float)
        if near(b[-1]):
            b[-1] = T
        breaks.append(b)
    via = np.array(traj.via_times, float)
    via[:, -1] = np.where(np.abs(via[:, -1] - T) <= 1e-12 * T, T, via[:, -1])
    return Trajectory(breaks, traj.coeffs, traj.kinds, via, traj.joint_names)


def timed(req: PlanRequest, result):
    """The plan slowed down uniformly (t -> c t, c >= 1) to meet ``req.timing``: total time
    at least ``min_duration`` and a whole multiple of ``duration_quantum``; the path and
    the via-points stay, velocities are divided by c, accelerations by c^2, jerks by c^3.
    The slowed plan is verified again; returns (plan, TimingReport or None)."""
    tm = req.timing
    if tm.min_duration is None and tm.duration_quantum is None:
        return result, None
    t0 = time.perf_counter()
    T0 = result.total_time
    target = max(T0, tm.min_duration or 0.0)
    q = tm.duration_quantum
    if q is not None:
        k = max(1, math.ceil(target / q * (1 - 1e-12)))  # a target a rounding above k q is k q
        target = k * q
    c = max(1.0, target / T0)  # 1: T0 is already within rounding of the target
    dwell = 0.0
    if c == 1.0:
        traj = result.trajectory
    elif result.problem.moving_ends:
        # t -> c t would divide the boundary states by c: the plan holds its last via-point
        # instead (at rest there: a moving end state is refused with a timing)
        traj, dwell, c = _held(result.trajectory, target), target - T0, 1.0
    else:
        traj = _snap_end(dilate(result.trajectory, c), target)
    check = verify(traj, result.problem)
    ms = result.compute_ms + (time.perf_counter() - t0) * 1e3
    return replace(result, trajectory=traj, verification=check, compute_ms=ms), TimingReport(
        planned_time=T0, dilation=c, duration_quantum=q, dwell=dwell)


def _held(traj: Trajectory, T: float) -> Trajectory:
    """``traj`` with every joint holding its last position at rest until T (> its end)."""
    breaks, coeffs, kinds = [], [], []
    for b, cf, k in zip(traj.breaks, traj.coeffs, traj.kinds):
        b, cf = np.asarray(b, float), np.asarray(cf, float)
        last = cf[-1]
        end = float(np.polyval(last[::-1], b[-1] - b[-2]))
        breaks.append(np.append(b, T))
        coeffs.append(np.vstack([cf, [end, 0.0, 0.0, 0.0]]))
        kinds.append(list(k) + ["dwell"])
    via = np.array(traj.via_times, float)
    via[:, -1] = T  # the last via-point is held, so it is passed at the end too
    return Trajectory(breaks, coeffs, kinds, via, traj.joint_names)


def sample_rate_of(rate: float, quantum: float | None) -> float:
    """The rate the samples are taken at: ``rate``, or with a quantum q one sample every m q,
    m the whole number of quanta nearest 1 / rate (at least one)."""
    if rate <= 0 or quantum is None:
        return rate
    return 1.0 / (max(1, round(1.0 / (rate * quantum))) * quantum)


def sample_times(T: float, rate: float, quantum: float | None = None) -> np.ndarray:
    """The sample instants: k / rate and T; with a quantum q, k m q (see
    :func:`sample_rate_of`) and T (itself a multiple of q)."""
    if rate <= 0:
        return np.zeros(0)
    if quantum is None:
        k = int(np.floor(T * rate + 1e-9))
        t = np.arange(k + 1) / rate
    else:
        m = max(1, round(1.0 / (rate * quantum)))
        k = int(np.floor(T / (m * quantum) + 1e-9))
        t = np.arange(k + 1) * (m * quantum)
    return t if abs(t[-1] - T) <= 1e-12 * max(T, 1.0) else np.append(t, T)


def _ratios_of_request(v: Verification, req: PlanRequest) -> Verification:
    """max_ratio against the request's own limits: the planner's (scaled) ratios times the
    scaling factor."""
    sc = req.scaling
    if sc.velocity == sc.acceleration == sc.jerk == 1.0:
        return v
    r = v.max_ratio
    return replace(v, max_ratio=replace(r, velocity=[x * sc.velocity for x in r.velocity],
                                        acceleration=[x * sc.acceleration for x in r.acceleration],
                                        jerk=[x * sc.jerk for x in r.jerk]))


def _points(traj: Trajectory, t: np.ndarray, problem) -> tuple[list[TrajectoryPoint], dict]:
    state = {name: traj.evaluate(t, k) if t.size else np.zeros((0, traj.n_joints))
             for k, name in enumerate(("position", "velocity", "acceleration", "jerk"))}
    tau = None
    if problem.dynamics and t.size:
        tau = problem_dynamics(problem).torques(state["position"], state["velocity"], state["acceleration"])
    # Built without validation (model_construct): a point per sample, every value a float
    # checked finite once for the whole array (validating 1,400 points took 40 % of a request)
    pos, vel, acc = (_clean(state[k]) for k in ("position", "velocity", "acceleration"))
    eff = [[] for _ in t] if tau is None else _clean(tau)
    pts = [TrajectoryPoint.model_construct(positions=p, velocities=v, accelerations=a, effort=e,
                                           time_from_start=_duration(ti))
           for p, v, a, e, ti in zip(pos, vel, acc, eff, t.tolist())]
    return pts, {"t": t, "torque": tau, **state}


def build_response(req: PlanRequest, plan, max_samples: int = MAX_SAMPLES) -> PlanResponse:
    """The response of the contract for a plan, after the request's ``timing`` (a uniform
    slow-down, verified again). The number of samples (total time times ``sample_rate``) is
    known only once the plan is made; past ``max_samples`` the request is refused naming
    ``sample_rate``, since a long plan sampled finely fills the memory."""
    plan, timing = timed(req, plan)
    f = 1.0 / req.unit_factors  # per joint: a prismatic joint stays in m
    traj = plan.trajectory
    total = traj.total_time
    q = req.timing.duration_quantum
    rate = sample_rate_of(req.sample_rate, q)
    if rate > 0 and total * rate > max_samples:
        raise InvalidProblem(
            f"{total:.6g} s at {rate:g} Hz would be {total * rate:.3g} samples, over the "
            f"limit of {max_samples}; lower sample_rate (0 for none: the pieces are the exact trajectory)",
            field="sample_rate")
    pieces = []
    for b, c, k, fj in zip(traj.breaks, traj.coeffs, traj.kinds, f):
        cs, bs = _clean(np.asarray(c) * fj), _clean(b)
        pieces.append([Piece.model_construct(kind=str(k[p]), t0=bs[p], t1=bs[p + 1], coeffs=cs[p])
                       for p in range(len(cs))])
    samples = jt = None
    header = Header(stamp=Stamp(**req.header.stamp.model_dump()), frame_id=req.header.frame_id)
    names = list(traj.joint_names)
    if req.sample_rate > 0:
        pts, s = _points(traj, sample_times(total, req.sample_rate, q), plan.problem)
        tau = s["torque"]
        samples = Samples(t=_clean(s["t"]), torque=None if tau is None else _clean(tau),
                          **{k: _clean(s[k] * f) for k in ("position", "velocity", "acceleration", "jerk")})
        jt = JointTrajectory(header=header, joint_names=names, points=pts)
    if req.trajectory_points == "via_points":
        t = np.asarray(traj.via_times, float)[0]
        t = t[np.concatenate([[True], np.diff(t) > 0])]  # a repeated via-point: one point (times must increase)
        jt = JointTrajectory(header=header, joint_names=names, points=_points(traj, t, plan.problem)[0])
    v = plan.verification
    for x in (v.max_ratio.velocity, v.max_ratio.acceleration, v.max_ratio.jerk, v.max_ratio.torque or []):
        _clean(x)
    checks = _ratios_of_request(v, req).in_units(f)
    report = Report(per_joint=plan.per_joint, checks=checks, compute_ms=plan.compute_ms, lower_bound=plan.lower_bound,
                    lower_bound_per_joint=_clean(plan.lower_bound_per_joint), gap=plan.gap,
                    lower_bound_synchronised=plan.lower_bound_synchronised,
                    assumed_intervals=_clean(plan.intervals), dynamics=plan.dynamics, refine=plan.refine,
                    timing=timing, notes=list(plan.notes))
    return PlanResponse(total_time=traj.total_time, units=req.units, mode=req.mode, continuity=req.continuity,
                        joint_names=names, joint_kinds=list(req.robot_info.kinds) if req.robot_info is not None
                        else ["revolute"] * len(names), via_times=_clean(traj.via_times), pieces=pieces,
                        samples=samples, joint_trajectory=jt, report=report)


def plan_request(req: PlanRequest, max_samples: int = MAX_SAMPLES) -> PlanResponse:
    """Validate, plan and serialise: the whole ``POST /plan`` (the request's ``timing``
    applied in :func:`build_response`)."""
    return build_response(req, plan(req.to_problem()), max_samples)
