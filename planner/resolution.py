"""Limits that a plan can be represented at: the planner's own, never above the user's.

A trajectory's pieces sit between absolute break times, so a piece's duration is known to
a few ulps of the total time T only. Evaluated at its stored duration a piece ends off its
intended state by (its derivative) x (that error): the velocity by |a| dt, the acceleration
by |j| dt, the position by |v| dt, with dt = ULPS * ulp(T). The verifier judges every
junction relative to the limit it guards (a velocity jump against V, an acceleration jump
against A, a position jump against the joint's range of motion), so where the ratios of the
limits are extreme (A T / V of 1e8 and beyond: V = 1e-6, A = 1e6 over hours) a plan at the
user's limits could not be written down without jumps the verifier must catch. The planner
then plans with limits lowered just enough that rounding moves a junction by at most
RESOLUTION of the limit (docs/ALGORITHM.md, "Floating point at the junctions"):

    A' = min(A, RESOLUTION V / dt),  J' = min(J, RESOLUTION A' / dt),
    V' = min(V, RESOLUTION R / dt)   (R: the joint's range of motion; a joint that never
                                      moves keeps V)

Each lowered limit costs at most about dt / RESOLUTION = 1.8e-6 T x ULPS/8 per use (a ramp's
duration), negligible beside T, and binds only at those extreme ratios; the lower bound and
the verification keep the user's limits.
"""

from __future__ import annotations

import numpy as np

from .bounds import rest_to_rest_time

RESOLUTION = 1e-9  # fraction of a limit that rounding of the break times may move a junction by
ULPS = 8  # ulps of the total time a piece's duration may be off by (sums of breaks, snapping)


def representable(V, A, J, R, T: float):
    """The limits (V', A', J') of the module docstring for a plan of total time T."""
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
