"""How far a plan may be from a position, one definition for the verifier and the planner.

The verifier (planner.checks.verify) judges positions with :func:`position_tolerance`; the
lower bounds (planner.checks.bounds) allow for it; and the planner's own bounds checks
(the pairs' kernel, the connections' check) use :func:`bounds_tolerance`, half of it or
less, so that what the planner keeps the verifier passes.
"""

from __future__ import annotations

import numpy as np

# Positions (jumps at junctions, via-point misses, position bounds) are judged against the
# joint's range of motion R = max - min of its via values: POS_RTOL x R, plus the float
# resolution of the positions themselves, POS_ULPS ulps of the joint's largest |via value|
# (and of the bound, for a bound check). So a joint at 1e6 rad moving 1e-3 rad is judged
# by its rounding (16 ulps of 1e6 = 1.9e-9 rad = 1.9e-6 R) and not by an absolute figure,
# a joint over 1e6 rad is not judged to 1e-9 rad, and a joint that holds still by the ulps
# term only. Why 1e-9: a miss or a jump of 1e-9 of the range is below any encoder, and
# what rounding leaves, |v| eps t across a junction placed to an ulp of t, stays below it
# while |v| t / R < 4.5e6. Why 16 ulps: evaluating a cubic rounds its value by an ulp or
# two, re-expressing a piece from another time origin (the builder's anchoring) by a few
# more, on both sides of a junction.
POS_RTOL = 1e-9
POS_ULPS = 16


def position_tolerance(via, excursion=None) -> np.ndarray:
    """Per joint, how far a verified plan may miss a via-point or pass a bound: POS_RTOL of
    the joint's range of motion plus POS_ULPS ulps of its largest |via value|. The range is
    the via-points' plus ``excursion`` (N,): how far the problem's boundary states carry a
    joint beyond them (v^2 / 2A at each moving end; a joint whose via values are all equal
    still moves when it starts moving)."""
    via = np.asarray(via, float)
    extra = 0.0 if excursion is None else np.asarray(excursion, float)
    return POS_RTOL * (np.ptp(via, axis=0) + extra) + POS_ULPS * np.spacing(np.abs(via).max(axis=0) + extra)


def state_excursion(v, a, A, J) -> np.ndarray:
    """The order of how far a state (v, a) carries a joint while the limits bring it to rest:
    the velocity it reaches, w = |v| + a^2 / 2J, braked at A (w^2 / 2A), plus what the
    acceleration adds meanwhile (|v| |a| / J + |a|^3 / J^2)."""
    v, a = np.abs(np.asarray(v, float)), np.abs(np.asarray(a, float))
    w = v + a * a / (2.0 * J)
    return w * w / (2.0 * A) + v * a / J + a ** 3 / (J * J)


def excursion(problem) -> np.ndarray | None:
    """How far a problem's boundary states carry its joints (:func:`state_excursion` at
    each end), or None at rest."""
    if not problem.moving_ends:
        return None
    lim = problem.limits
    return (state_excursion(problem.start_velocity, problem.start_acceleration, lim.acceleration, lim.jerk)
            + state_excursion(problem.end_velocity, problem.end_acceleration, lim.acceleration, lim.jerk))


def bounds_tolerance(via, lower, upper) -> np.ndarray:
    """Per joint, how far the planner lets a pair or a connection pass a position bound:
    1e-12 of the span of the bounds, and never more than half the verifier's tolerance."""
    span = np.asarray(upper, float) - np.asarray(lower, float)
    with np.errstate(invalid="ignore"):
        tol = np.where(np.isfinite(span), 1e-12 * (1.0 + np.abs(span)), np.inf)
    if via is not None:
        tol = np.minimum(tol, 0.5 * position_tolerance(via))
    return np.where(np.isfinite(tol), tol, 0.0)
