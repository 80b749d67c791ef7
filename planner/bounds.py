"""Rigorous lower bounds on the total time, reported with every plan.

Per joint, the via sequence is split at its reversals into monotone stretches. A C1
trajectory through the via values in order, starting and ending at rest, has an instant
of zero velocity beyond each reversal value, in order (take the extreme of the position
between the previous such instant and the next reversal's via time: it is interior, so the
velocity vanishes there). Between two such instants the joint moves from rest to rest over
at least the stretch's length, which takes at least the rest-to-rest time under |v| <= V,
|a| <= A (closed form below). The sum over stretches bounds the joint; the maximum over
joints bounds any trajectory through these via-points, in either mode.
"""

from __future__ import annotations

import numpy as np


def rest_to_rest_time(d, V, A):
    """Minimum time to move a distance d from rest to rest (trapezoid or triangle)."""
    d = np.abs(np.asarray(d, float))
    return np.where(d >= V * V / A, d / V + V / A, 2.0 * np.sqrt(d / A))


def turning_values(x: np.ndarray) -> np.ndarray:
    """The start, the reversal values and the end of a sequence (plateaus merged)."""
    x = np.asarray(x, float)
    keep = np.concatenate([[True], np.diff(x) != 0])
    x = x[keep]
    if len(x) <= 2:
        return x
    d = np.sign(np.diff(x))
    turn = np.flatnonzero(d[1:] != d[:-1]) + 1
    return np.concatenate([[x[0]], x[turn], [x[-1]]])


def va_lower_bound(via: np.ndarray, vlim, alim) -> np.ndarray:
    """Per-joint lower bound (N,) under velocity and acceleration limits."""
    via = np.asarray(via, float)
    out = np.zeros(via.shape[1])
    for j in range(via.shape[1]):
        e = turning_values(via[:, j])
        out[j] = float(rest_to_rest_time(np.diff(e), vlim[j], alim[j]).sum())
    return out


def vaj_lower_bound(via: np.ndarray, vlim, alim, jlim) -> np.ndarray:
    """Per-joint lower bound (N,) under velocity, acceleration and jerk limits (C2 mode).

    The same monotone stretches as :func:`va_lower_bound`, each from rest to rest, but the
    acceleration at a reversal is free except for its sign: at a maximum of the position it
    is <= 0, at a minimum >= 0 (the start and the end are at rest with zero acceleration).
    Each stretch's time-optimal jerk-limited profile (Ruckig) is minimised over those
    accelerations: a grid of 11 values per end (those from which the velocity limit cannot
    be kept under the jerk limit excluded), the extremes (+-A, the joint already
    decelerating into the reversal and accelerating out of it) included, then a bounded
    Nelder-Mead polish from the three best grid points (the minimum can lie between grid
    points: a test found a stretch 0.6 % below its grid minimum). The stretches do not
    interact, since one acceleration at a reversal suits both its stretches. Setting the
    reversal accelerations to zero instead would not give a lower bound. The minimisation
    is numerical: a local polish, not a proof of the global minimum (docs/ALGORITHM.md).
    """
    from .connection_c2 import NoConnection, min_time_c2

    def t_opt(*args):
        try:
            return min_time_c2(*args)
        except NoConnection:  # that acceleration at rest cannot be held within |v| <= V
            return np.inf

    via = np.asarray(via, float)
    grid = np.linspace(0.0, 1.0, 11)
    out = np.zeros(via.shape[1])
    for j in range(via.shape[1]):
        e = turning_values(via[:, j])
        V, A, J = float(vlim[j]), float(alim[j]), float(jlim[j])
        for i in range(len(e) - 1):
            d = np.sign(e[i + 1] - e[i])
            free0, free1 = i > 0, i < len(e) - 2  # the start and the end are at rest, a = 0

            def f(x, e0=e[i], e1=e[i + 1], d=d, free0=free0, free1=free1):
                x = np.clip(x, 0.0, 1.0)
                f0 = x[0] if free0 else 0.0
                f1 = x[-1] if free1 else 0.0
                return t_opt(e0, 0.0, f0 * d * A, e1, 0.0, -f1 * d * A, V, A, J)

            dims = int(free0) + int(free1)
            out[j] += _minimise(f, dims, grid)
    return out


def _minimise(f, dims: int, grid) -> float:
    """min of f over [0, 1]^dims: the grid's best, polished by bounded Nelder-Mead from
    its three best points."""
    if dims == 0:
        return float(f(np.zeros(1)))
    from scipy.optimize import minimize

    pts = np.array(np.meshgrid(*[grid] * dims, indexing="ij")).reshape(dims, -1).T
    vals = np.array([f(p) for p in pts])
    best = float(vals.min())
    for k in np.argsort(vals)[:3]:
        if not np.isfinite(vals[k]):
            break
        r = minimize(f, pts[k], method="Nelder-Mead", bounds=[(0.0, 1.0)] * dims,
                     options={"xatol": 1e-6, "fatol": 1e-9, "initial_simplex": _simplex(pts[k], 0.05)})
        best = min(best, float(r.fun))
    return best


def _simplex(x0, step):
    """A start simplex inside [0, 1]^n around x0."""
    n = len(x0)
    s = [np.array(x0, float)]
    for i in range(n):
        p = np.array(x0, float)
        p[i] = p[i] + step if p[i] + step <= 1.0 else p[i] - step
        s.append(p)
    return np.array(s)
