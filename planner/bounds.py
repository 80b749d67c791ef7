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
