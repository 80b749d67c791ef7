"""Rigorous lower bounds on the total time, reported with every plan.

Per joint, the via sequence is split at its reversals into monotone stretches. A trajectory
through the via values in order, starting and ending at rest, has an instant of zero
velocity beyond each reversal value, in order (take the extreme of the position between the
previous such instant and the next reversal's via time: it is interior, so the velocity
vanishes there). Between two such instants the joint travels at least the stretch's length
and starts and ends at zero velocity. C1 (|v| <= V, |a| <= A): that takes at least the
rest-to-rest time (closed form below). C2 (also |jerk| <= J, the acceleration continuous,
zero at the plan's start and end): at least :func:`stretch_time_c2`, the exact minimum
time of such a stretch, proved in docs/ALGORITHM.md ("Lower bound"). The sum over stretches
bounds the joint; the maximum over joints bounds any trajectory through these via-points,
in either mode.
"""

from __future__ import annotations

import numpy as np

from ..tolerances import position_tolerance

# Both bounds hold for every plan the verifier passes, not only for exact ones. Its limit
# tolerance: a bound's result is lowered by MARGIN (relative): 1e-12 against rounding (a
# thousand times that of the closed forms, which a test checks against 50-digit arithmetic)
# and the verifier's 1e-9: a trajectory within (1 + e) times the limits, slowed by 1 + e,
# is within them, so it takes at least 1 / (1 + e) times the bound. Its via tolerance p
# (planner.tolerances.position_tolerance): a verified plan passes values within p of the
# via-points, whose monotone stretches between reversals are at least d - 2p long (more
# reversals only add stretches, and splitting a stretch never shortens its time, the
# rest-to-rest time being concave in d and 0 at 0), so every stretch enters at d - 2p.
MARGIN = 1e-9 + 1e-12


def rest_to_rest_time(d, V, A):
    """Minimum time to move a distance d from rest to rest (trapezoid or triangle)."""
    d = np.abs(np.asarray(d, float))
    return np.where(d >= V * V / A, d / V + V / A, 2.0 * np.sqrt(d / A))


def turning_values(x: np.ndarray, depth: float = 0.0) -> np.ndarray:
    """The start, the reversal values and the end of a sequence (plateaus merged).

    With ``depth`` > 0 a reversal counts only when the sequence turns back by more than
    ``depth`` from its extreme (a zigzag filter): a plan that may pass each value within
    depth / 2 of it can skip a shallower one, so the bounds must not count it. The last
    extreme stands for the end when the sequence turns back by less than that after it."""
    x = np.asarray(x, float)
    keep = np.concatenate([[True], np.diff(x) != 0])
    x = x[keep]
    if len(x) <= 2:
        return x
    if depth <= 0.0:
        d = np.sign(np.diff(x))
        turn = np.flatnonzero(d[1:] != d[:-1]) + 1
        return np.concatenate([[x[0]], x[turn], [x[-1]]])
    out, ext, sgn = [x[0]], x[0], 0.0
    for v in x[1:]:
        if sgn == 0.0:
            sgn, ext = (1.0 if v > x[0] else -1.0), v
        elif (v - ext) * sgn > 0.0:
            ext = v
        elif (ext - v) * sgn > depth:
            out.append(ext)
            sgn, ext = -sgn, v
    out.append(ext if abs(x[-1] - ext) <= depth else x[-1])
    return np.asarray(out)


def va_lower_bound(via: np.ndarray, vlim, alim) -> np.ndarray:
    """Per-joint lower bound (N,) under velocity and acceleration limits, for every plan the
    verifier passes (stretches shortened by its via tolerance, the sum lowered by MARGIN)."""
    via = np.asarray(via, float)
    slack = 2.0 * position_tolerance(via)
    out = np.zeros(via.shape[1])
    for j in range(via.shape[1]):
        e = turning_values(via[:, j], slack[j])
        d = np.maximum(np.abs(np.diff(e)) - slack[j], 0.0)
        out[j] = float(rest_to_rest_time(d, vlim[j], alim[j]).sum())
    return out * (1.0 - MARGIN)




def _rise_from_rest(w):
    """Duration and displacement of the fastest rise from rest (v = a = 0) to v = w with
    a = 0, in units A = J = 1: a ramps up at J, holds A, ramps down at J (S-curve)."""
    t = np.where(w <= 1.0, 2.0 * np.sqrt(w), w + 1.0)
    return t, 0.5 * w * t  # point-symmetric about its midpoint: covers w t / 2


def _rise_free(w):
    """The same from v = 0 with the acceleration free (it starts at min(A, sqrt(2 w J)) and
    ramps down at J, holding A first when w > A^2 / 2J), units A = J = 1."""
    tri = w <= 0.5
    t = np.where(tri, np.sqrt(2.0 * w), w + 0.5)
    return t, np.where(tri, (2.0 / 3.0) * w * t, 0.5 * w * w + 0.5 * w - 1.0 / 24.0)


def _phases(w, k):
    """Total duration and displacement of the two phases of a stretch with peak velocity w
    and no cruise, k of its two ends with a = 0 (the others free), units A = J = 1."""
    ts, ds = _rise_from_rest(w)
    tf, df = _rise_free(w)
    return k * ts + (2 - k) * tf, k * ds + (2 - k) * df


def _peak(delta, k):
    """The peak velocity w at which the two phases cover exactly delta (units A = J = 1):
    the inverse of ``_phases(w, k)[1]``, which increases with w. Closed form, except with
    one end at rest and one free for w in (1/2, 1): there a bisection, whose lower end is
    returned (a peak not above the true one, so a time not above the true one)."""
    delta, k = np.broadcast_arrays(np.asarray(delta, float), k)
    w = np.empty(delta.shape)
    # both ends free: (4/3) sqrt(2) w^1.5 up to w = 1/2 (delta = 2/3), then w^2 + w - 1/12
    # both at rest: 2 w^1.5 up to w = 1 (delta = 2), then w^2 + w
    # one of each: (1 + 2 sqrt(2) / 3) w^1.5 up to w = 1/2, a mixed piece up to w = 1
    # (delta = 47/24), then w^2 + w - 1/24
    coef = np.select([k == 0, k == 2], [4.0 * np.sqrt(2.0) / 3.0, 2.0], 1.0 + 2.0 * np.sqrt(2.0) / 3.0)
    d_low = np.select([k == 0, k == 2], [2.0 / 3.0, 2.0], 0.5 ** 1.5 + 1.0 / 3.0)
    d_high = np.select([k == 0, k == 2], [2.0 / 3.0, 2.0], 47.0 / 24.0)
    const = np.select([k == 0, k == 2], [1.0 / 12.0, 0.0], 1.0 / 24.0)
    low, high = delta <= d_low, delta >= d_high
    w[low] = (delta[low] / coef[low]) ** (2.0 / 3.0)
    c = delta[high] + const[high]
    w[high] = 2.0 * c / (1.0 + np.sqrt(1.0 + 4.0 * c))  # the root of w^2 + w - c, no cancellation
    mid = ~(low | high)
    if mid.any():  # s = sqrt(w) in [1/sqrt(2), 1]: s^3 + s^4 / 2 + s^2 / 2 - 1/24 = delta
        dm = delta[mid]
        lo, hi = np.full(dm.shape, np.sqrt(0.5)), np.ones(dm.shape)
        for _ in range(60):
            s = 0.5 * (lo + hi)
            below = s * s * s + 0.5 * s ** 4 + 0.5 * s * s - 1.0 / 24.0 < dm
            lo, hi = np.where(below, s, lo), np.where(below, hi, s)
        w[mid] = lo * lo
    return w


def stretch_time_c2(d, V, A, J, rest_ends):
    """Minimum time (s) of a stretch: travel at least d, from zero velocity to zero velocity,
    under |v| <= V, |a| <= A, |jerk| <= J, with the acceleration zero at ``rest_ends`` (0, 1
    or 2) of its two ends and free at the others. Exact, closed form (docs/ALGORITHM.md):
    with w the peak velocity, the stretch takes at least the fastest rise to w at each end
    plus a cruise at w for the rest; the minimum over w is at the w whose rises alone cover
    d, or at V with a cruise. Vectorised over all arguments."""
    d, V, A, J, k = np.broadcast_arrays(*(np.asarray(x, float) for x in (d, V, A, J, rest_ends)))
    t0, v0, x0 = A / J, A * A / J, A ** 3 / (J * J)  # units of time, velocity and distance
    delta, nu = np.abs(d) / x0, V / v0
    t_nu, d_nu = _phases(nu, k)
    cruise = delta >= d_nu
    w = _peak(np.where(cruise, 0.0, delta), k)
    t_w = _phases(w, k)[0]
    tau = np.where(cruise, t_nu + (delta - d_nu) / nu, t_w)
    return np.where(delta > 0, tau * t0, 0.0)


def vaj_lower_bound(via: np.ndarray, vlim, alim, jlim) -> np.ndarray:
    """Per-joint lower bound (N,) under velocity, acceleration and jerk limits (C2 mode).

    The same monotone stretches as :func:`va_lower_bound`; each takes at least
    :func:`stretch_time_c2` with the acceleration zero at the plan's start and end and free
    at every reversal (its sign there dropped). A theorem, in closed form: no search, no
    optimiser. The sum is lowered by ``MARGIN``, against rounding and so that it holds for
    every plan within the verifier's limit tolerance.
    """
    via = np.asarray(via, float)
    slack = 2.0 * position_tolerance(via)
    N = via.shape[1]
    d, k, joint = [], [], []
    for j in range(N):
        e = turning_values(via[:, j], slack[j])
        m = len(e) - 1
        if m < 1:
            continue
        d.append(np.maximum(np.abs(np.diff(e)) - slack[j], 0.0))
        r = np.zeros(m)
        r[0] += 1.0  # the start: a = 0
        r[-1] += 1.0  # the end: a = 0
        k.append(r)
        joint.append(np.full(m, j))
    out = np.zeros(N)
    if not d:
        return out
    joint = np.concatenate(joint)
    V, A, J = (np.asarray(x, float)[joint] for x in (vlim, alim, jlim))
    t = stretch_time_c2(np.concatenate(d), V, A, J, np.concatenate(k))
    out += np.bincount(joint, weights=t, minlength=N)
    return out * (1.0 - MARGIN)
