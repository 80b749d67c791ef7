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
