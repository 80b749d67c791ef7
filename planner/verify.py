"""An independent check of a trajectory against a problem.

It reads nothing but the trajectory's pieces and the problem: no planner internals. Every
quantity is evaluated exactly on every piece (a cubic's position extrema at the roots of
its velocity, velocity extrema at the vertex, acceleration at the piece ends, jerk
constant), so nothing between samples can hide.

Checked: finite coefficients; coverage of [0, T] without gaps or overlaps for every joint;
C0 and C1 continuity at every junction; start and end at rest; |v|, |a| and |jerk| within
limits (jerk inside every piece: the acceleration may jump where pieces meet, as the
report's section IV allows; the jumps are measured and reported); via-points passed at the
claimed instants (in constrained mode, the same instants for all joints); position bounds.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .problem import Problem
from .trajectory import Trajectory

LIMIT_RTOL = 1e-9  # a value within 1 + 1e-9 of its limit passes (rounding of the pieces)
VIA_TOL = 1e-9  # rad (or the problem's units of position)
CONT_TOL = 1e-9


@dataclass
class Verification:
    ok: bool
    violations: list[str] = field(default_factory=list)
    max_ratio: dict[str, list[float]] = field(default_factory=dict)
    max_via_error: float = 0.0
    max_position_jump: float = 0.0
    max_velocity_jump: float = 0.0
    max_acceleration_jump: list[float] = field(default_factory=list)  # per joint, rad/s^2
    shared_via_instants: bool = True
    position_range: list[tuple[float, float]] = field(default_factory=list)

    def to_dict(self) -> dict:
        return {
            "ok": self.ok,
            "violations": list(self.violations),
            "max_ratio": {k: [float(x) for x in v] for k, v in self.max_ratio.items()},
            "max_via_error": float(self.max_via_error),
            "max_position_jump": float(self.max_position_jump),
            "max_velocity_jump": float(self.max_velocity_jump),
            "max_acceleration_jump": [float(x) for x in self.max_acceleration_jump],
            "shared_via_instants": bool(self.shared_via_instants),
        }


def _val(c, s, d):
    """d-th derivative of the local cubic(s) c at s."""
    c0, c1, c2, c3 = c[..., 0], c[..., 1], c[..., 2], c[..., 3]
    if d == 0:
        return c0 + s * (c1 + s * (c2 + s * c3))
    if d == 1:
        return c1 + s * (2 * c2 + 3 * s * c3)
    if d == 2:
        return 2 * c2 + 6 * s * c3
    return 6 * c3 + 0 * s


def _extrema_times(c, dur, d):
    """Interior critical points of the d-th derivative of each piece (roots of d+1-th)."""
    c1, c2, c3 = c[:, 1], c[:, 2], c[:, 3]
    if d == 0:  # roots of 3 c3 s^2 + 2 c2 s + c1
        a, b, q = 3 * c3, 2 * c2, c1
        ts = []
        with np.errstate(divide="ignore", invalid="ignore"):
            disc = b * b - 4 * a * q
            sq = np.sqrt(np.where(disc >= 0, disc, np.nan))
            ts.append(np.where(a != 0, (-b + sq) / (2 * a), np.where(b != 0, -q / b, np.nan)))
            ts.append(np.where(a != 0, (-b - sq) / (2 * a), np.nan))
        return ts
    if d == 1:  # root of 6 c3 s + 2 c2
        with np.errstate(divide="ignore", invalid="ignore"):
            return [np.where(c3 != 0, -c2 / (3 * c3), np.nan)]
    return []


def _range(c, dur, d):
    """Exact (min, max) over each piece of the d-th derivative."""
    vals = [_val(c, 0.0, d), _val(c, dur, d)]
    for ts in _extrema_times(c, dur, d):
        inside = (ts > 0) & (ts < dur)
        vals.append(np.where(inside, _val(c, np.where(inside, ts, 0.0), d), vals[0]))
    st = np.stack(vals)
    return st.min(0), st.max(0)


def verify(traj: Trajectory, problem: Problem) -> Verification:
    lim = problem.limits
    N, n = problem.N, problem.n
    viol: list[str] = []
    names = problem.joint_names
    if traj.n_joints != N:
        return Verification(False, [f"trajectory has {traj.n_joints} joints, problem {N}"])
    T = traj.total_time
    # Breaks are absolute times: a piece's duration is known to a few ulps of T only, so a
    # quantity whose derivative is bounded by L can be off by L * dt at a junction.
    dt = 8.0 * np.spacing(max(T, 1.0))
    ratios = {"velocity": [], "acceleration": [], "jerk": []}
    acc_jump, pos_jump, vel_jump = [], 0.0, 0.0
    prange = []
    for j in range(N):
        b, c = np.asarray(traj.breaks[j], float), np.asarray(traj.coeffs[j], float)
        who = names[j]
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
        if abs(b[0]) > 0 or abs(b[-1] - T) > 1e-12 * max(T, 1.0):
            viol.append(f"{who}: pieces cover [{b[0]}, {b[-1]}], not [0, {T}]")
        if (dur < 0).any():
            viol.append(f"{who}: piece {int(np.flatnonzero(dur < 0)[0])} has negative duration")
        # continuity at junctions
        if len(c) > 1:
            dp = np.abs(_val(c[:-1], dur[:-1], 0) - c[1:, 0])
            dv = np.abs(_val(c[:-1], dur[:-1], 1) - _val(c[1:], 0.0, 1))
            da = np.abs(_val(c[:-1], dur[:-1], 2) - _val(c[1:], 0.0, 2))
            pos_jump, vel_jump = max(pos_jump, dp.max()), max(vel_jump, dv.max())
            if dp.max() > CONT_TOL * (1 + np.abs(c[:, 0]).max()) + lim.velocity[j] * dt:
                viol.append(f"{who}: position jumps by {dp.max():.3g} at t = {b[1 + int(np.argmax(dp))]:.6g}")
            if dv.max() > CONT_TOL * (1 + lim.velocity[j]) + lim.acceleration[j] * dt:
                viol.append(f"{who}: velocity jumps by {dv.max():.3g} at t = {b[1 + int(np.argmax(dv))]:.6g}")
            acc_jump.append(float(da.max()))
            if problem.continuity == "C2" and da.max() > CONT_TOL * (1 + lim.acceleration[j]) + lim.jerk[j] * dt:
                viol.append(f"{who}: C2: acceleration jumps by {da.max():.3g} at t = {b[1 + int(np.argmax(da))]:.6g}")
        else:
            acc_jump.append(0.0)
        # rest at both ends
        v0, v1 = _val(c[0], 0.0, 1), _val(c[-1], dur[-1], 1)
        if max(abs(v0), abs(v1)) > CONT_TOL * (1 + lim.velocity[j]) + lim.acceleration[j] * dt:
            viol.append(f"{who}: not at rest at the start or the end (v = {v0:.3g}, {v1:.3g})")
        # limits, exact per piece
        slack = {"velocity": lim.acceleration[j] * dt, "acceleration": lim.jerk[j] * dt, "jerk": 0.0}
        for k, d, L in (("velocity", 1, lim.velocity[j]), ("acceleration", 2, lim.acceleration[j]),
                        ("jerk", 3, lim.jerk[j])):
            lo, hi = _range(c, dur, d)
            r = float(np.max(np.maximum(np.abs(lo), np.abs(hi))) / L)
            ratios[k].append(r)
            if r > 1 + LIMIT_RTOL + slack[k] / L:
                viol.append(f"{who}: |{k}| reaches {r:.6f} x its limit")
        lo, hi = _range(c, dur, 0)
        pmin, pmax = float(lo.min()), float(hi.max())
        prange.append((pmin, pmax))
        ptol = 1e-12 * (1 + abs(lim.upper[j] - lim.lower[j])) if np.isfinite(lim.upper[j] - lim.lower[j]) else 0.0
        if pmin < lim.lower[j] - ptol or pmax > lim.upper[j] + ptol:
            viol.append(f"{who}: position range [{pmin:.6g}, {pmax:.6g}] leaves the bounds")
    # via-points
    vt = np.asarray(traj.via_times, float)
    via_err = 0.0
    shared = True
    if vt.shape != (N, n):
        viol.append(f"via_times has shape {list(vt.shape)}, expected {[N, n]}")
    else:
        if (np.diff(vt, axis=1) < -1e-12).any():
            viol.append("via_times are not in order")
        if np.abs(vt[:, 0]).max() > 1e-12:
            viol.append("the first via-point is not passed at t = 0")
        if problem.mode == "constrained" and np.abs(vt[:, -1] - T).max() > 1e-9 * max(T, 1.0):
            viol.append("constrained mode: the last via-point is not passed at the end")
        shared = bool(np.all(vt == vt[0]))
        if problem.mode == "constrained" and not shared:
            viol.append("constrained mode: the joints do not pass the via-points at shared instants")
        for j in range(N):
            b, c = np.asarray(traj.breaks[j], float), np.asarray(traj.coeffs[j], float)
            if len(c) == 0:
                continue
            idx = np.clip(np.searchsorted(b, vt[j], side="right") - 1, 0, len(c) - 1)
            pos = _val(c[idx], vt[j] - b[idx], 0)
            err = np.abs(pos - problem.via_points[:, j])
            via_err = max(via_err, float(err.max()))
            if err.max() > VIA_TOL:
                i = int(np.argmax(err))
                viol.append(f"{names[j]}: misses via-point {i} by {err[i]:.3g}")
    if problem.dynamics:
        ratios["torque"] = _torque_ratios(traj, problem, viol)
    return Verification(not viol, viol, ratios, via_err, pos_jump, vel_jump, acc_jump, shared, prange)


def _torque_ratios(traj: Trajectory, problem: Problem, viol: list[str]) -> list[float]:
    """|tau| / tau_lim per joint, with tau from Pinocchio's RNEA on the pieces sampled at
    ``problem.torque_rate`` (the last sample at the total time)."""
    from .dynamics import joint_torques
    from .robots import load_model

    model = load_model(problem.robot, problem.payload)
    t = traj.sample_times(problem.torque_rate)
    tau = joint_torques(model, model.createData(), *(traj.evaluate(t, k) for k in range(3)))
    r = np.abs(tau).max(axis=0) / problem.limits.torque
    for j in np.flatnonzero(r > 1 + LIMIT_RTOL):
        viol.append(f"{problem.joint_names[j]}: |torque| reaches {r[j]:.6f} x its limit")
    return [float(x) for x in r]
