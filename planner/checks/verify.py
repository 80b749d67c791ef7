"""An independent check of a trajectory against a problem.

It reads nothing but the trajectory's pieces and the problem: no planner internals. Every
quantity is evaluated exactly on every piece (a cubic's position extrema at the roots of
its velocity, velocity extrema at the vertex, acceleration at the piece ends, jerk
constant), so nothing between samples can hide.

Checked: finite coefficients; coverage of [0, T] without gaps or overlaps for every joint;
C0 and C1 continuity at every junction; the start and end states (rest unless the problem
gives them); |v|, |a| and |jerk| within
limits (jerk inside every piece: the acceleration may jump where pieces meet, as the
report's section IV allows; the jumps are measured and reported); in C2 mode, no
acceleration jump and zero acceleration at the start and the end; via-points passed at the
claimed instants (in constrained mode, the same instants for all joints); position bounds.

Every tolerance is a fraction of the limit or the range it guards (the constants below),
never an absolute figure: the same problem in other units, or with all its limits and
positions scaled alike, gets the same verdict.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass

from .. import poly
from ..problem import Problem
from ..tolerances import POS_RTOL, POS_ULPS, excursion, position_tolerance
from ..trajectory import Trajectory

# Floats carry about 16 digits (eps = 2.2e-16). Each tolerance sits orders of magnitude
# above what the rounding of honest pieces leaves and below anything physically meaningful.

# |v|, |a|, |jerk| and |torque| may reach (1 + LIMIT_RTOL) x their limit. The extrema are
# evaluated exactly per piece and a piece never runs past its own duration (the builder
# rounds its end down), so only the rounding of the coefficients and of the evaluation, a
# few eps relative, is left: 1e-9 leaves 4.5e6 eps for it and is no physical excess.
LIMIT_RTOL = 1e-9

# A velocity jump at a junction and |v| at the start and at the end (rest) may be at most
# JUMP_RTOL x V of the joint; in C2 mode an acceleration jump and |a| at the start and at
# the end (C2 plans start and end at rest with zero acceleration; the C2 lower bound
# assumes it) at most JUMP_RTOL x A. Why 1e-7: a jump of 1e-6 of the limit is a defect and
# is always caught, with a factor 10 to spare; and it is far above rounding. Breaks are
# absolute times, so a junction at t is placed to an ulp of t (eps t), across which a
# derivative bounded by L (A for v, J for a) moves by L eps t: a plan's junctions are
# representable at this tolerance while A T / V (J T / A in C2) stays below
# JUMP_RTOL / eps = 4.5e8. A plan beyond that must lower its own acceleration (jerk); the
# verifier does not widen its tolerance for it.
JUMP_RTOL = 1e-7

# Positions (jumps, via-point misses, position bounds): planner.tolerances, shared with the
# planner's own bounds checks and the lower bounds.

# Times (the pieces' coverage of [0, T], the via instants' order, the first via-point at
# t = 0 and, in constrained mode, the last at T) are compared to TIME_RTOL x T. Breaks and
# via instants are sums of durations, exact to a few ulps of T (eps T each): 1e-12 leaves
# 4500 ulps for them.
TIME_RTOL = 1e-12


@dataclass
class Ratios:
    """max |x| / limit per joint over the whole plan: 1.0 is at the limit."""

    velocity: list[float] = Field(default_factory=list)
    acceleration: list[float] = Field(default_factory=list)
    jerk: list[float] = Field(default_factory=list)
    torque: list[float] | None = Field(None, description="at the torque rate, with the dynamics only")

    def __getitem__(self, name: str) -> list[float]:
        value = getattr(self, name)
        if value is None:
            raise KeyError(name)
        return value

    def __contains__(self, name: str) -> bool:
        return getattr(self, name, None) is not None


@dataclass
class Verification:
    """The verifier's word on a plan (``report.checks``): every quantity from the exact pieces."""

    ok: bool = Field(description="true when every check passed: the plan stays within every limit on [0, T]")
    violations: list[str] = Field(default_factory=list, description="each failed check, naming the joint and the time")
    max_ratio: Ratios = Field(default_factory=Ratios, description="max |value| / limit per joint (1.0: at the limit)")
    max_via_error: float = Field(0.0, description="largest miss of a via-point (position units)")
    max_position_jump: float = Field(0.0, description="largest position jump at a junction (position units)")
    max_velocity_jump: float = Field(0.0, description="largest velocity jump at a junction (position units / s)")
    max_acceleration_jump: list[float] = Field(default_factory=list, description="per joint, largest acceleration "
                                               "jump at a junction (position units / s^2; 0 in C2 up to rounding)")
    shared_via_instants: bool = Field(True, description="every joint passes via-point i at the same instant")
    position_range: list[tuple[float, float]] = Field(default_factory=list,
                                                      description="per joint, the exact [min, max] of its position")

    def in_units(self, f) -> Verification:
        """The same verdict with its positions (and their derivatives) multiplied by f (1/f:
        radians to the request's units), one factor for all joints or one per joint. The
        per-joint fields take their joint's factor; the largest jump and via-point error over
        all joints take the common factor, and stay in SI units (rad, m) when the factors
        differ (a prismatic joint in a request in degrees)."""
        fj = np.broadcast_to(np.asarray(f, float), (len(self.position_range),)) if self.position_range else None
        if fj is None:
            common = float(np.asarray(f, float).flat[0])
        else:
            common = float(fj[0]) if np.all(fj == fj[0]) else 1.0
        per = fj if fj is not None else np.full(len(self.max_acceleration_jump), common)
        return replace(self, max_via_error=self.max_via_error * common,
                       max_position_jump=self.max_position_jump * common,
                       max_velocity_jump=self.max_velocity_jump * common,
                       max_acceleration_jump=[float(x * k) for x, k in zip(self.max_acceleration_jump, per)],
                       position_range=[(float(lo * k), float(hi * k)) for (lo, hi), k in zip(self.position_range, per)])


def _ulp(x) -> float:
    """The spacing of floats at |x| (the resolution of a position of that size)."""
    return float(np.spacing(abs(float(x))))


def _state(x, j: int) -> float:
    """Joint j's boundary value (0: at rest, and for a problem without boundary states)."""
    return 0.0 if x is None else float(x[j])


def _where(b, k) -> str:
    return f"t = {b[k]:.6g}"


def _of_range(x: float, R: float) -> str:
    return f" ({x / R:.3g} x its range)" if R > 0 else ""


def verify(traj: Trajectory, problem: Problem) -> Verification:
    lim = problem.limits
    N, n = problem.N, problem.n
    viol: list[str] = []
    names = problem.joint_names
    if traj.n_joints != N:
        return Verification(False, [f"trajectory has {traj.n_joints} joints, problem {N}"])
    T = traj.total_time
    t_tol = TIME_RTOL * T
    via = np.asarray(problem.via_points, float)
    ex = excursion(problem)  # how far moving boundary states carry the joints (None at rest)
    R = via.max(axis=0) - via.min(axis=0) + (0.0 if ex is None else ex)  # range of motion per joint
    p_tol = position_tolerance(via, ex)
    c2 = problem.continuity == "C2"
    ratios = {"velocity": [], "acceleration": [], "jerk": []}
    acc_jump, pos_jump, vel_jump = [], 0.0, 0.0
    prange = []
    for j in range(N):
        b, c = np.asarray(traj.breaks[j], float), np.asarray(traj.coeffs[j], float)
        who = names[j]
        V, A, J = lim.velocity[j], lim.acceleration[j], lim.jerk[j]
        if c.ndim != 2 or c.shape[1] != 4 or len(b) != len(c) + 1 or len(c) == 0:
            viol.append(f"{who}: malformed pieces")
            for k in ratios:
                ratios[k].append(float("inf"))
            acc_jump.append(float("inf"))
            prange.append((float("nan"), float("nan")))
            continue
        if not (np.isfinite(b).all() and np.isfinite(c).all()):
            viol.append(f"{who}: non-finite breaks or coefficients")
        dur = np.diff(b)
        if abs(b[0]) > 0 or abs(b[-1] - T) > t_tol:
            viol.append(f"{who}: pieces cover [{b[0]}, {b[-1]}], not [0, {T}]")
        if (dur < 0).any():
            k = int(np.flatnonzero(dur < 0)[0])
            viol.append(f"{who}: piece {k} has negative duration at {_where(b, k)}")
        # continuity at junctions
        if len(c) > 1:
            dp = np.abs(poly.derivative(c[:-1], dur[:-1], 0) - c[1:, 0])
            dv = np.abs(poly.derivative(c[:-1], dur[:-1], 1) - poly.derivative(c[1:], 0.0, 1))
            da = np.abs(poly.derivative(c[:-1], dur[:-1], 2) - poly.derivative(c[1:], 0.0, 2))
            pos_jump, vel_jump = max(pos_jump, float(dp.max())), max(vel_jump, float(dv.max()))
            if not dp.max() <= p_tol[j]:
                k = 1 + int(np.argmax(dp))
                viol.append(f"{who}: position jumps by {dp.max():.3g}{_of_range(dp.max(), R[j])} at {_where(b, k)}")
            if not dv.max() <= JUMP_RTOL * V:
                k = 1 + int(np.argmax(dv))
                viol.append(f"{who}: velocity jumps by {dv.max():.3g} ({dv.max() / V:.3g} x its limit) at "
                            f"{_where(b, k)}")
            acc_jump.append(float(da.max()))
            if c2 and not da.max() <= JUMP_RTOL * A:
                k = 1 + int(np.argmax(da))
                viol.append(f"{who}: C2: acceleration jumps by {da.max():.3g} ({da.max() / A:.3g} x its limit) "
                            f"at {_where(b, k)}")
        else:
            acc_jump.append(0.0)
        # the boundary states: the problem's (rest unless given; C2: the acceleration too)
        v0, v1 = poly.derivative(c[0], 0.0, 1), poly.derivative(c[-1], dur[-1], 1)
        want_v = (_state(problem.start_velocity, j), _state(problem.end_velocity, j))
        for v, w, t in ((v0, want_v[0], 0.0), (v1, want_v[1], b[-1])):
            if not abs(v - w) <= JUMP_RTOL * V and w == 0.0:
                viol.append(f"{who}: not at rest at t = {t:.6g} (v = {v:.3g}, {abs(v) / V:.3g} x its limit)")
            elif not abs(v - w) <= JUMP_RTOL * V:
                viol.append(f"{who}: not at its boundary velocity {w:.6g} at t = {t:.6g} (v = {v:.3g}, off by "
                            f"{abs(v - w) / V:.3g} x its limit)")
        if c2:
            a0, a1 = poly.derivative(c[0], 0.0, 2), poly.derivative(c[-1], dur[-1], 2)
            want_a = (_state(problem.start_acceleration, j), _state(problem.end_acceleration, j))
            for a, w, t in ((a0, want_a[0], 0.0), (a1, want_a[1], b[-1])):
                if not abs(a - w) <= JUMP_RTOL * A and w == 0.0:
                    viol.append(f"{who}: C2: acceleration {a:.3g} ({abs(a) / A:.3g} x its limit) at t = {t:.6g}, "
                                f"not zero at the start or the end")
                elif not abs(a - w) <= JUMP_RTOL * A:
                    viol.append(f"{who}: C2: acceleration {a:.3g} at t = {t:.6g} is off its boundary value {w:.3g} "
                                f"by {abs(a - w) / A:.3g} x its limit")
        # limits, exact per piece
        for k, d, L in (("velocity", 1, V), ("acceleration", 2, A), ("jerk", 3, J)):
            lo, hi = poly.range_of(c, 0.0, dur, d)
            peak = np.maximum(np.abs(lo), np.abs(hi))
            r = float(np.max(peak) / L)
            ratios[k].append(r)
            if not r <= 1 + LIMIT_RTOL:
                p = int(np.argmax(peak))
                viol.append(f"{who}: |{k}| reaches {r:.6f} x its limit on [{b[p]:.6g}, {b[p + 1]:.6g}]")
        lo, hi = poly.range_of(c, 0.0, dur, 0)
        pmin, pmax = float(lo.min()), float(hi.max())
        prange.append((pmin, pmax))
        for bound, reached, side, p in ((lim.lower[j], pmin, -1.0, int(np.argmin(lo))),
                                        (lim.upper[j], pmax, 1.0, int(np.argmax(hi)))):
            if not np.isfinite(bound):
                continue
            tol = POS_RTOL * R[j] + POS_ULPS * max(_ulp(bound), _ulp(np.abs(via[:, j]).max()))
            if not side * (reached - bound) <= tol:
                viol.append(f"{who}: position range [{pmin:.6g}, {pmax:.6g}] leaves the bounds "
                            f"[{lim.lower[j]:.6g}, {lim.upper[j]:.6g}] on [{b[p]:.6g}, {b[p + 1]:.6g}]")
    # via-points
    vt = np.asarray(traj.via_times, float)
    via_err = 0.0
    shared = True
    if vt.shape != (N, n):
        viol.append(f"via_times has shape {list(vt.shape)}, expected {[N, n]}")
    else:
        if (np.diff(vt, axis=1) < -t_tol).any():
            viol.append("via_times are not in order")
        if not np.abs(vt[:, 0]).max() <= t_tol:
            viol.append("the first via-point is not passed at t = 0")
        if problem.mode == "constrained" and not np.abs(vt[:, -1] - T).max() <= t_tol:
            viol.append("constrained mode: the last via-point is not passed at the end")
        shared = bool(np.all(vt == vt[0]))
        if problem.mode == "constrained" and not shared:
            viol.append("constrained mode: the joints do not pass the via-points at shared instants")
        for j in range(N):
            b, c = np.asarray(traj.breaks[j], float), np.asarray(traj.coeffs[j], float)
            if c.ndim != 2 or c.shape[1:] != (4,) or len(b) != len(c) + 1 or len(c) == 0:
                continue
            idx = np.clip(np.searchsorted(b, vt[j], side="right") - 1, 0, len(c) - 1)
            pos = poly.derivative(c[idx], vt[j] - b[idx], 0)
            err = np.abs(pos - via[:, j])
            via_err = max(via_err, float(err.max()))
            if not err.max() <= p_tol[j]:
                i = int(np.argmax(err))
                viol.append(f"{names[j]}: misses via-point {i} by {err[i]:.3g}{_of_range(err[i], R[j])} at "
                            f"t = {vt[j, i]:.6g}")
    if problem.dynamics:
        ratios["torque"] = _torque_ratios(traj, problem, viol)
    return Verification(not viol, viol, Ratios(**ratios), via_err, pos_jump, vel_jump, acc_jump, shared, prange)


def _torque_ratios(traj: Trajectory, problem: Problem, viol: list[str]) -> list[float]:
    """|tau| / tau_lim per joint, with tau from Pinocchio's RNEA on the pieces sampled at
    ``problem.torque_rate`` (the last sample at the total time)."""
    from ..dynamics import joint_torques
    from ..robots import load_model

    model = load_model(problem.robot, problem.payload)
    t = traj.sample_times(problem.torque_rate)
    tau = joint_torques(model, model.createData(), *(traj.evaluate(t, k) for k in range(3)))
    r = np.abs(tau).max(axis=0) / problem.limits.torque
    for j in np.flatnonzero(r > 1 + LIMIT_RTOL):
        viol.append(f"{problem.joint_names[j]}: |torque| reaches {r[j]:.6f} x its limit")
    return [float(x) for x in r]
