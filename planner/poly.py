"""Small vectorised helpers for cubic polynomials in local time, c0 + c1 s + c2 s^2 + c3 s^3.

Coefficient arrays have the four coefficients on the last axis.
"""

from __future__ import annotations

import numpy as np


def value(c, s):
    return c[..., 0] + s * (c[..., 1] + s * (c[..., 2] + s * c[..., 3]))


def velocity(c, s):
    return c[..., 1] + s * (2.0 * c[..., 2] + 3.0 * s * c[..., 3])


def acceleration(c, s):
    return 2.0 * c[..., 2] + 6.0 * s * c[..., 3]


def jerk(c):
    return 6.0 * c[..., 3]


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


def max_abs_velocity(c, lo, hi):
    """Largest |velocity| on [lo, hi] (exact: ends and the interior vertex)."""
    tv = velocity_vertex(c)
    inside = (tv > lo) & (tv < hi)
    m = np.maximum(np.abs(velocity(c, lo)), np.abs(velocity(c, hi)))
    vv = np.abs(velocity(c, np.where(inside, tv, lo)))
    return np.where(inside, np.maximum(m, vv), m)


def position_range(c, lo, hi):
    """Exact (min, max) of the position on [lo, hi]: ends and the roots of the velocity."""
    c1, c2, c3 = c[..., 1], c[..., 2], c[..., 3]
    a, b, cc = 3.0 * c3, 2.0 * c2, c1
    vals = [value(c, lo), value(c, hi)]
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = b * b - 4.0 * a * cc
        sq = np.sqrt(np.maximum(disc, 0.0))
        quad = a != 0.0
        r1 = np.where(quad, (-b + sq) / (2.0 * a), np.where(b != 0.0, -cc / b, np.nan))
        r2 = np.where(quad, (-b - sq) / (2.0 * a), np.nan)
        r1 = np.where(quad & (disc < 0), np.nan, r1)
        r2 = np.where(quad & (disc < 0), np.nan, r2)
    for r in (r1, r2):
        inside = (r > lo) & (r < hi)
        vals.append(np.where(inside, value(c, np.where(inside, r, lo)), vals[0]))
    stack = np.stack(vals)
    return stack.min(axis=0), stack.max(axis=0)
