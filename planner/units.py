"""The units and numbers the planner works in; the user's own numbers judge the plan.

1. The last bits of the input (:func:`rounded_input`): every number rounded to a grid far
   coarser than its last bits, so rad and deg plan alike.
2. Units of order one (:class:`Scales`): a kinematic problem (no dynamics: the positions are
   not a robot's angles) is the same problem in any unit of position per joint and of time;
   with p' = p / s_j and t' = t / tau the limits become V tau / s, A tau^2 / s, J tau^3 / s,
   and a plan of the scaled problem maps back to one of the original with the same shape.
   Both scales are powers of two (exact both ways) and 1 for ordinary problems: a joint's
   range of motion within [2^-6, 2^6], an estimated plan time within [2^-4, 2^10] s. The
   planner's steps carry a few absolute tolerances that suit moves of radians over seconds.
3. Limits a plan can be written with (:func:`representable`): lowered where pieces between
   absolute break times could not hold the user's (extreme ratios such as A T / V of 1e8).

docs/ALGORITHM.md gives each its reason ("The last bits of the input", "Units of a kinematic
problem", "Limits a plan can be written with").
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .checks.bounds import rest_to_rest_time
from .problem import Problem
from .tolerances import excursion
from .trajectory import Trajectory

RANGE_KEPT = (2.0 ** -6, 2.0 ** 6)  # a joint's range of motion in which its positions stay as they are
TIME_KEPT = (2.0 ** -4, 2.0 ** 10)  # s: an estimated plan time in which the time stays as it is


def _pow2(x: float) -> float:
    return float(2.0 ** np.round(np.log2(x)))


OFFSET_FROM = 2.0 ** 6  # a joint whose positions lie this many ranges of motion from zero is planned from an offset


@dataclass(frozen=True)
class Scales:
    """p' = (p - offset_j) / s_j and t' = t / tau (module docstring, 2)."""

    position: np.ndarray  # (N,) s_j, powers of two
    time: float  # tau, a power of two
    offset: np.ndarray | None = None  # (N,) o_j: the first via-point of a joint far from zero

    @property
    def identity(self) -> bool:
        return (self.time == 1.0 and bool(np.all(self.position == 1.0))
                and (self.offset is None or not np.any(self.offset)))

    @classmethod
    def of(cls, problem: Problem, time_estimate: float) -> Scales:
        if problem.dynamics:
            return cls(np.ones(problem.N), 1.0)
        via = problem.via_points
        ex = excursion(problem)  # a moving boundary state carries a joint beyond its via range
        R = np.ptp(via, axis=0) + (0.0 if ex is None else ex)
        s = np.array([_pow2(r) if r > 0 and not (RANGE_KEPT[0] <= r <= RANGE_KEPT[1]) else 1.0 for r in R])
        T = float(time_estimate)
        tau = _pow2(T) if np.isfinite(T) and T > 0 and not (TIME_KEPT[0] <= T <= TIME_KEPT[1]) else 1.0
        # A joint far from zero (a continuous joint after many turns, an axis at 1e6 mm) is
        # planned relative to its first via-point: the positions keep their resolution
        # (p - o is exact when o and p are that close, Sterbenz) and the connections' closed
        # forms do not difference large numbers.
        far = np.abs(via).max(axis=0) > OFFSET_FROM * np.maximum(R, np.finfo(float).tiny)
        return cls(s, tau, np.where(far, via[0], 0.0))

    def problem(self, p: Problem) -> Problem:
        """The problem in the scaled units."""
        s, tau = self.position, self.time
        o = np.zeros(p.N) if self.offset is None else self.offset
        lim = p.limits
        limits = replace(lim, velocity=lim.velocity * tau / s, acceleration=lim.acceleration * tau ** 2 / s,
                         jerk=lim.jerk * tau ** 3 / s, lower=(lim.lower - o) / s, upper=(lim.upper - o) / s)
        theta = np.broadcast_to(np.asarray(p.search.theta_div, float), (p.N,)) / s
        search = replace(p.search, theta_div=theta, tol=p.search.tol / tau)
        via = (p.via_points - o) / s
        via = np.clip(via, limits.lower, limits.upper)  # a via-point on a bound stays on it after the offset
        states = {f"{end}_{kind}": getattr(p, f"{end}_{kind}") * (tau ** k / s)
                  for end in ("start", "end") for kind, k in (("velocity", 1), ("acceleration", 2))}
        return replace(p, via_points=via, limits=limits, search=search,
                       intervals=None if p.intervals is None else p.intervals / tau, **states)

    def trajectory(self, traj: Trajectory) -> Trajectory:
        """A trajectory of the scaled problem in the original units."""
        s, tau = self.position, self.time
        o = np.zeros(len(s)) if self.offset is None else self.offset
        k = tau ** -np.arange(4.0)
        coeffs = []
        for j, c in enumerate(traj.coeffs):
            c = np.asarray(c) * (s[j] * k)
            c[:, 0] += o[j]
            coeffs.append(c)
        return Trajectory([np.asarray(b) * tau for b in traj.breaks], coeffs, [list(x) for x in traj.kinds],
                          np.asarray(traj.via_times) * tau, list(traj.joint_names))


# ---- the last bits of the input -----------------------------------------------------------
# The same problem typed in degrees and in radians reaches the planner differing in the last
# bit or two of every number (x * 180/pi * pi/180 is not x), and the planner's choices (the
# search's, the C2 pair selection's) are discrete: a near tie decided by the last bit moved a
# plan by 0.1 %. So the planner works with its inputs rounded to grids far coarser than
# that and far finer than anything a plan depends on: positions to 2^-36 of the joint's range
# of motion (a via-point moves by at most 7e-12 of the range; the verifier allows 1e-9),
# limits down to 36 bits (never above the user's: at most 1.5e-11 lower), times, steps and
# bounds (inward) likewise. The verification and the bounds use the user's numbers.
POSITION_BITS = 36
VALUE_BITS = 36


def _floor_bits(x, bits: int, up: bool = False) -> np.ndarray:
    """x rounded down (or up) to ``bits`` significant bits; 0 and infinities unchanged."""
    x = np.asarray(x, float)
    m, e = np.frexp(x)
    f = np.ceil if up else np.floor
    out = np.ldexp(f(m * 2.0 ** bits) / 2.0 ** bits, e)
    return np.where(np.isfinite(x), out, x)


def _nearest_bits(x, bits: int) -> np.ndarray:
    x = np.asarray(x, float)
    m, e = np.frexp(x)
    return np.where(np.isfinite(x), np.ldexp(np.round(m * 2.0 ** bits) / 2.0 ** bits, e), x)


def rounded_input(p: Problem) -> Problem:
    """``p`` with its numbers on the grids above (module comment)."""
    via = p.via_points
    R = np.ptp(via, axis=0)
    step = np.where(R > 0, 2.0 ** (np.floor(np.log2(np.where(R > 0, R, 1.0))) - POSITION_BITS), 0.0)
    lim = p.limits

    def on_grid(x, rnd):
        with np.errstate(invalid="ignore"):
            return np.where(step > 0, rnd(x / np.where(step > 0, step, 1.0)) * step, x)

    lower = np.where(np.isfinite(lim.lower), on_grid(lim.lower, np.ceil), lim.lower)
    upper = np.where(np.isfinite(lim.upper), on_grid(lim.upper, np.floor), lim.upper)
    via2 = np.clip(on_grid(via, np.round), lower, upper)
    limits = replace(lim, velocity=_floor_bits(lim.velocity, VALUE_BITS),
                     acceleration=_floor_bits(lim.acceleration, VALUE_BITS), jerk=_floor_bits(lim.jerk, VALUE_BITS),
                     lower=lower, upper=upper,
                     torque=None if lim.torque is None else _floor_bits(lim.torque, VALUE_BITS))
    theta = _nearest_bits(p.search.theta_div, VALUE_BITS)
    search = replace(p.search, theta_div=float(theta) if theta.ndim == 0 else theta,
                     tol=float(_nearest_bits(p.search.tol, VALUE_BITS)))
    return replace(p, via_points=via2, limits=limits, search=search,
                   intervals=None if p.intervals is None else _nearest_bits(p.intervals, VALUE_BITS))


# ---- limits a plan can be written with ---------------------------------------------------
# Limits that a plan can be represented at: the planner's own, never above the user's.
#
# A trajectory's pieces sit between absolute break times, so a piece's duration is known to
# a few ulps of the total time T only. Evaluated at its stored duration a piece ends off its
# intended state by (its derivative) x (that error): the velocity by |a| dt, the acceleration
# by |j| dt, the position by |v| dt, with dt = ULPS * ulp(T). The verifier judges every
# junction relative to the limit it guards (a velocity jump against V, an acceleration jump
# against A, a position jump against the joint's range of motion), so where the ratios of the
# limits are extreme (A T / V of 1e8 and beyond: V = 1e-6, A = 1e6 over hours) a plan at the
# user's limits could not be written down without jumps the verifier must catch. The planner
# then plans with limits lowered just enough that rounding moves a junction by at most
# RESOLUTION of the limit (docs/ALGORITHM.md, "Floating point at the junctions"):
#
#     A' = min(A, RESOLUTION V / dt),  J' = min(J, RESOLUTION A' / dt),
#     V' = min(V, RESOLUTION R / dt)   (R: the joint's range of motion; a joint that never
#                                       moves keeps V)
#
# Each lowered limit costs at most about dt / RESOLUTION = 1.8e-6 T x ULPS/8 per use (a ramp's
# duration), negligible beside T, and binds only at those extreme ratios; the lower bound and
# the verification keep the user's limits.
RESOLUTION = 1e-9  # fraction of a limit that rounding of the break times may move a junction by
ULPS = 8  # ulps of the total time a piece's duration may be off by (sums of breaks, snapping)


def representable(V, A, J, R, T: float):
    """The limits (V', A', J') of the comment above for a plan of total time T."""
    V, A, J, R = (np.asarray(x, float) for x in (V, A, J, R))
    dt = ULPS * np.spacing(max(float(T), 1.0))
    A2 = np.minimum(A, RESOLUTION * V / dt)
    J2 = np.minimum(J, RESOLUTION * A2 / dt)
    V2 = np.where(R > 0, np.minimum(V, RESOLUTION * R / dt), V)
    return V2, A2, J2


def stop_and_go_time(via, V, A, J) -> float:
    """An estimate of a plan's time from above: every joint stopping at every via-point,
    all joints synchronised on the slowest. A stretch of length d takes at most
    rest_to_rest(d, V, a) + a/J for any a <= A (the acceleration ramps to a and back at
    the jerk limit on both sides of a trapezoid at a); a = min(A, sqrt(V J), cbrt(d J^2))
    keeps the ramps from dominating a short move."""
    d = np.abs(np.diff(np.asarray(via, float), axis=0))
    V, A, J = (np.asarray(x, float) for x in (V, A, J))
    a = np.minimum(A, np.minimum(np.sqrt(V * J), np.cbrt(d * J * J)))
    a = np.where(a > 0, a, A)
    t = np.where(d > 0, rest_to_rest_time(d, V, a) + a / J, 0.0)
    return float(t.max(axis=1).sum())
