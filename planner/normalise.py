"""Kinematic problems planned in units where their numbers are of order one.

The planner's steps (the spline, the connections' closed forms and root finding, Ruckig)
carry a few absolute tolerances that suit moves of radians over seconds. A kinematic
problem (no dynamics: the positions are not a robot's angles) is the same problem in any
units of position per joint and of time: with p' = p / s_j and t' = t / tau, the limits
become V' = V tau / s, A' = A tau^2 / s, J' = J tau^3 / s, and a plan of the scaled problem
maps back to a plan of the original one with the same shape (docs/ALGORITHM.md, "Units").
Both scales are powers of two, so the scaling and its inverse are exact in floating point,
and they are 1 (nothing changes) for the ranges ordinary problems have: a joint's range of
motion within [2^-6, 2^6] and an estimated plan time within [2^-4, 2^10] s.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .problem import Problem, SearchOptions
from .trajectory import Trajectory

RANGE_KEPT = (2.0 ** -6, 2.0 ** 6)  # a joint's range of motion in which its positions stay as they are
TIME_KEPT = (2.0 ** -4, 2.0 ** 10)  # s: an estimated plan time in which the time stays as it is


def _pow2(x: float) -> float:
    return float(2.0 ** np.round(np.log2(x)))


@dataclass(frozen=True)
class Scales:
    position: np.ndarray  # (N,) s_j, powers of two
    time: float  # tau, a power of two

    @property
    def identity(self) -> bool:
        return self.time == 1.0 and bool(np.all(self.position == 1.0))

    @classmethod
    def of(cls, problem: Problem, time_estimate: float) -> Scales:
        if problem.dynamics:
            return cls(np.ones(problem.N), 1.0)
        R = np.ptp(problem.via_points, axis=0)
        s = np.array([_pow2(r) if r > 0 and not (RANGE_KEPT[0] <= r <= RANGE_KEPT[1]) else 1.0 for r in R])
        T = float(time_estimate)
        tau = _pow2(T) if np.isfinite(T) and T > 0 and not (TIME_KEPT[0] <= T <= TIME_KEPT[1]) else 1.0
        return cls(s, tau)

    def problem(self, p: Problem) -> Problem:
        """The problem in the scaled units."""
        s, tau = self.position, self.time
        lim = p.limits
        limits = replace(lim, velocity=lim.velocity * tau / s, acceleration=lim.acceleration * tau ** 2 / s,
                         jerk=lim.jerk * tau ** 3 / s, lower=lim.lower / s, upper=lim.upper / s)
        theta = np.broadcast_to(np.asarray(p.search.theta_div, float), (p.N,)) / s
        search = SearchOptions(p.search.enabled, theta, p.search.tol / tau)
        return replace(p, via_points=p.via_points / s, limits=limits, search=search,
                       intervals=None if p.intervals is None else p.intervals / tau)

    def trajectory(self, traj: Trajectory) -> Trajectory:
        """A trajectory of the scaled problem in the original units."""
        s, tau = self.position, self.time
        k = tau ** -np.arange(4.0)
        return Trajectory([np.asarray(b) * tau for b in traj.breaks],
                          [np.asarray(c) * (s[j] * k) for j, c in enumerate(traj.coeffs)],
                          [list(x) for x in traj.kinds], np.asarray(traj.via_times) * tau, list(traj.joint_names))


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
    search = SearchOptions(p.search.enabled, float(theta) if theta.ndim == 0 else theta,
                           float(_nearest_bits(p.search.tol, VALUE_BITS)))
    return replace(p, via_points=via2, limits=limits, search=search,
                   intervals=None if p.intervals is None else _nearest_bits(p.intervals, VALUE_BITS))
