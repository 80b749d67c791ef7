"""The response of ``POST /plan`` and the whole request-to-response path.

The report's parts are the planner's own report types (one definition each): a field added
to one appears in the response and in the OpenAPI document with no other edit.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, Field

from ..checks.verify import Verification
from ..dynamics.scaling import DynamicsReport
from ..errors import InvalidProblem
from ..plan import JointReport, plan, problem_dynamics
from ..refine import RefineReport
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
                    lower_bound_synchronised=plan.lower_bound_synchronised,
                    assumed_intervals=_clean(plan.intervals), dynamics=plan.dynamics, refine=plan.refine)
    return PlanResponse(total_time=traj.total_time, units=req.units, mode=req.mode, continuity=req.continuity,
                        joint_names=list(traj.joint_names), via_times=_clean(traj.via_times), pieces=pieces,
                        samples=samples, joint_trajectory=jt, report=report)


def plan_request(req: PlanRequest, max_samples: int = MAX_SAMPLES) -> PlanResponse:
    """Validate, plan and serialise: the whole ``POST /plan``."""
    return build_response(req, plan(req.to_problem()), max_samples)
