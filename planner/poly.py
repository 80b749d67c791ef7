"""Cubic pieces in local time, c0 + c1 s + c2 s^2 + c3 s^3: their values and exact ranges.

The one place where a piece's extrema are computed, for the planner's steps and for the
checks alike: a position's at the roots of the velocity, a velocity's at its vertex, an
acceleration's at the ends, a jerk constant. Coefficient arrays have the four coefficients
on the last axis. :func:`range_of` is vectorised (numpy); :func:`position_range_scalar` is the
same computation for one piece inside compiled kernels (numba), and a test keeps them equal.
"""

from __future__ import annotations

import numpy as np

from .compiled import njit


def value(c, s):
    return c[..., 0] + s * (c[..., 1] + s * (c[..., 2] + s * c[..., 3]))


def velocity(c, s):
    return c[..., 1] + s * (2.0 * c[..., 2] + 3.0 * s * c[..., 3])


def acceleration(c, s):
    return 2.0 * c[..., 2] + 6.0 * s * c[..., 3]


def jerk(c):
    return 6.0 * c[..., 3]


@njit(cache=True)
def evaluate_pieces(b, c, t, order, out):
    """One joint's pieces (breaks b, coefficients c) at the times t into ``out``: the piece
    of np.searchsorted(b, t, "right") - 1 (clipped to the pieces) and planner.poly's
    formulas above in local time, with their operations (the same values bit for bit)."""
    idx = np.searchsorted(b, t, side="right") - 1
    last = c.shape[0] - 1
    for i in range(t.shape[0]):
        p = idx[i]
        p = 0 if p < 0 else (last if p > last else p)
        s = t[i] - b[p]
        if order == 0:
            out[i] = c[p, 0] + s * (c[p, 1] + s * (c[p, 2] + s * c[p, 3]))
        elif order == 1:
            out[i] = c[p, 1] + s * (2.0 * c[p, 2] + 3.0 * s * c[p, 3])
        elif order == 2:
            out[i] = 2.0 * c[p, 2] + 6.0 * s * c[p, 3]
        else:
            out[i] = 6.0 * c[p, 3]


def derivative(c, s, d: int):
    """The d-th derivative (0: position ... 3: jerk) of the pieces c at local times s."""
    if d == 0:
        return value(c, s)
    if d == 1:
        return velocity(c, s)
    if d == 2:
        return acceleration(c, s)
    return jerk(c) + 0.0 * np.asarray(s)


def rebase(c, s0):
    """Coefficients of p(s0 + s)."""
    out = np.empty_like(c)
    out[..., 0] = value(c, s0)
    out[..., 1] = velocity(c, s0)
    out[..., 2] = 0.5 * acceleration(c, s0)
    out[..., 3] = c[..., 3]
    return out


def time_scale(c, K):
    """Coefficients of p(s / K): the same path traversed K times slower (eqs. 18-27)."""
    K = np.asarray(K, dtype=float)[..., None]
    return c / K ** np.arange(4)


def velocity_vertex(c):
    """Local time where the velocity (a quadratic) has its extremum; NaN where c3 = 0."""
    c2, c3 = c[..., 2], c[..., 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(c3 != 0.0, -c2 / (3.0 * c3), np.nan)


def _critical_times(c, d: int) -> list:
    """Where the d-th derivative of each piece can have an interior extremum: the roots of
    the (d+1)-th (NaN where there is none)."""
    c1, c2, c3 = c[..., 1], c[..., 2], c[..., 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        if d == 0:  # roots of the velocity, 3 c3 s^2 + 2 c2 s + c1
            a, b = 3.0 * c3, 2.0 * c2
            disc = b * b - 4.0 * a * c1
            sq = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
            quad = a != 0.0
            return [np.where(quad, (-b + sq) / (2.0 * a), np.where(b != 0.0, -c1 / b, np.nan)),
                    np.where(quad, (-b - sq) / (2.0 * a), np.nan)]
        if d == 1:  # the velocity's vertex
            return [velocity_vertex(c)]
    return []  # the acceleration is linear, the jerk constant: their extrema are at the ends


def range_of(c, lo, hi, d: int = 0):
    """Exact (min, max) of the d-th derivative of each piece over local times [lo, hi]."""
    vals = [derivative(c, lo, d), derivative(c, hi, d)]
    for ts in _critical_times(c, d):
        inside = (ts > lo) & (ts < hi)
        vals.append(np.where(inside, derivative(c, np.where(inside, ts, lo), d), vals[0]))
    stack = np.stack(vals)
    return stack.min(axis=0), stack.max(axis=0)


def position_range(c, lo, hi):
    """Exact (min, max) of the position on [lo, hi]."""
    return range_of(c, lo, hi, 0)


def max_abs_velocity(c, lo, hi):
    """Largest |velocity| on [lo, hi] (exact: ends and the interior vertex)."""
    vmin, vmax = range_of(c, lo, hi, 1)
    return np.maximum(np.abs(vmin), np.abs(vmax))


@njit(cache=True)
def position_range_scalar(c0, c1, c2, c3, lo, hi):
    """:func:`position_range` of one piece, for compiled kernels: (min, max)."""
    v_lo = c0 + lo * (c1 + lo * (c2 + lo * c3))
    v_hi = c0 + hi * (c1 + hi * (c2 + hi * c3))
    a, b = min(v_lo, v_hi), max(v_lo, v_hi)
    qa, qb = 3.0 * c3, 2.0 * c2
    r1, r2 = np.nan, np.nan
    if qa != 0.0:
        disc = qb * qb - 4.0 * qa * c1
        if disc >= 0.0:
            sq = np.sqrt(disc)
            r1, r2 = (-qb + sq) / (2.0 * qa), (-qb - sq) / (2.0 * qa)
    elif qb != 0.0:
        r1 = -c1 / qb
    for r in (r1, r2):
        if r > lo and r < hi:
            x = c0 + r * (c1 + r * (c2 + r * c3))
            a, b = min(a, x), max(b, x)
    return a, b
