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
from numba import njit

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




def _min_time_between(lo, hi, va, vb, V, A):
    """The shortest time from velocity va to vb under |v| <= V, |a| <= A over any
    displacement D in [lo, hi] (lo may be -inf, hi inf): the double integrator's minimum
    time T*(D) is smallest at D0, the single ramp's displacement (va + vb) |vb - va| / 2A,
    and grows away from it on both sides, so the minimum over an interval is at D0 clipped
    into it (docs/ALGORITHM.md, "Lower bound", moving ends)."""
    from ..connections.c1 import min_time

    D0 = 0.5 * (va + vb) * abs(vb - va) / A
    D = min(max(D0, lo), hi)
    return float(min_time(0.0, va, D, vb, V, A))


def va_lower_bound_moving(via: np.ndarray, vlim, alim, v_start, v_end, excursion=None) -> np.ndarray:
    """:func:`va_lower_bound` for a plan that starts with velocity v_start and ends with
    v_end (N,) each: the first stretch from the start state to rest at the first reversal
    (or to the end state when there is none), the last from rest to the end state, each at
    least the double integrator's minimum time over the displacements a verified plan can
    have; the stretches between reversals rest to rest as before. A verified plan's boundary
    velocity is off by up to JUMP_RTOL V: a ramp of tau = delta / A to the exact state, which
    moves at most V tau, is added to it, so the bound is lowered by tau and the displacement
    widened by V tau (the proof in docs/ALGORITHM.md). ``excursion``: the problem's, for
    the verifier's via tolerance (planner.tolerances.excursion)."""
    from .verify import JUMP_RTOL

    via = np.asarray(via, float)
    # the verifier's via tolerance for a problem with these boundary velocities
    slack = 2.0 * position_tolerance(via, excursion)
    out = np.zeros(via.shape[1])
    for j in range(via.shape[1]):
        V, A = float(vlim[j]), float(alim[j])
        v0, v1 = float(v_start[j]), float(v_end[j])
        tau0 = (JUMP_RTOL * V + 2e-9 * abs(v0)) / A
        tau1 = (JUMP_RTOL * V + 2e-9 * abs(v1)) / A
        e = turning_values(via[:, j], slack[j])
        if len(e) < 2:
            e = np.array([via[0, j], via[-1, j]])
        s = slack[j]
        if len(e) == 2:  # one monotone move, or none: start state to end state
            D = e[1] - e[0]
            w = s + V * (tau0 + tau1)
            out[j] = max(_min_time_between(D - w, D + w, v0, v1, V, A) - tau0 - tau1, 0.0)
            continue
        first, last = e[1] - e[0], e[-1] - e[-2]
        # the first stretch goes at least |first| - s its way and ends at rest (beyond the reversal)
        if first >= 0:
            t0 = _min_time_between(first - s - V * tau0, np.inf, v0, 0.0, V, A)
        else:
            t0 = _min_time_between(-np.inf, first + s + V * tau0, v0, 0.0, V, A)
        if last >= 0:
            t1 = _min_time_between(last - s - V * tau1, np.inf, 0.0, v1, V, A)
        else:
            t1 = _min_time_between(-np.inf, last + s + V * tau1, 0.0, v1, V, A)
        d = np.maximum(np.abs(np.diff(e[1:-1])) - s, 0.0)
        middle = float(rest_to_rest_time(d, V, A).sum()) if len(d) else 0.0
        out[j] = max(t0 - tau0, 0.0) + middle + max(t1 - tau1, 0.0)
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


# ---- the synchronised bound (constrained mode) ------------------------------------------------


def edge_time(d, V, A):
    """Least time to travel d (>= 0) from any speed |v| <= V to rest under |a| <= A: brake
    from sqrt(2 A d) if that is below V, else cruise at V first."""
    d = np.maximum(np.asarray(d, float), 0.0)
    return np.where(d <= V * V / (2.0 * A), np.sqrt(2.0 * d / A), d / V + V / (2.0 * A))


def window_time(x, V, A, start_rest: bool, end_rest: bool, slack: float) -> float:
    """A lower bound on the time one joint takes from its pass of x[0] to its pass of x[-1]
    through the values x in order (C1 limits V, A; docs/ALGORITHM.md, "Synchronised bound"):
    at the window's edges the speed is free up to V unless the plan starts or ends there (at
    rest); between the reversals inside, each stretch is rest to rest. ``slack``: twice the
    verifier's via tolerance (stretches shortened by it, reversals filtered at it)."""
    e = turning_values(x, slack)
    d = np.maximum(np.abs(np.diff(e)) - slack, 0.0)
    m = len(d)
    if m == 0:
        return 0.0
    if m == 1:
        if start_rest and end_rest:
            return float(rest_to_rest_time(d[0], V, A))
        if start_rest or end_rest:
            return float(edge_time(d[0], V, A))
        return float(d[0] / V)
    first = rest_to_rest_time(d[0], V, A) if start_rest else edge_time(d[0], V, A)
    last = rest_to_rest_time(d[-1], V, A) if end_rest else edge_time(d[-1], V, A)
    return float(first + last + rest_to_rest_time(d[1:-1], V, A).sum())


def windows(n: int, turning_rows, span: int = 12) -> list[tuple[int, int]]:
    """The windows (a, b) of via indices the synchronised bound uses: every window of at most
    ``span`` segments (all of them when n is small), the windows between a joint's turning
    via-points three reversals apart at most, and the whole program."""
    out = set()
    for a in range(n - 1):
        for b in range(a + 1, min(n, a + span + 1)):
            out.add((a, b))
    for rows in turning_rows:
        for i in range(len(rows)):
            for k in range(i + 1, min(len(rows), i + 4)):
                if rows[k] > rows[i]:
                    out.add((int(rows[i]), int(rows[k])))
    out.add((0, n - 1))
    return sorted(out)


def _turning_rows(x) -> np.ndarray:
    """Indices of the start, the reversals (the last row of a plateau at one) and the end."""
    x = np.asarray(x, float)
    n = len(x)
    idx = [0]
    s_prev = 0.0
    for i in range(1, n):
        s = np.sign(x[i] - x[i - 1])
        if s == 0.0:
            continue
        if s_prev != 0.0 and s != s_prev:
            idx.append(i - 1)
        s_prev = s
    idx.append(n - 1)
    return np.array(sorted(set(idx)))


@njit(cache=True)
def _rr(d, V, A):
    return d / V + V / A if d >= V * V / A else 2.0 * np.sqrt(d / A)


@njit(cache=True)
def _edge(d, V, A):
    return np.sqrt(2.0 * d / A) if d <= V * V / (2.0 * A) else d / V + V / (2.0 * A)


@njit(cache=True)
def _window_stretches(x, wa, wb, slack, n):
    """The stretches of every window (a, b) of one joint's values: (window, distance, kind,
    ends at a plan's end) with kind 0: zero velocity at both ends, 1: a free speed at one,
    2: at both (a window without an interior reversal); the distances shortened by slack."""
    cap = 0
    for w in range(len(wa)):
        cap += wb[w] - wa[w] + 1
    win = np.zeros(cap, np.int64)
    dist = np.zeros(cap)
    kind = np.zeros(cap, np.int64)
    rest = np.zeros(cap)
    e = np.empty(n + 1)
    c = 0
    for w in range(len(wa)):
        a, b = wa[w], wb[w]
        m = 0
        e[0] = x[a]
        ext = x[a]
        sgn = 0.0
        for i in range(a + 1, b + 1):
            v = x[i]
            if v == x[i - 1]:
                continue
            if sgn == 0.0:
                sgn = 1.0 if v > x[a] else -1.0
                ext = v
            elif (v - ext) * sgn > 0.0:
                ext = v
            elif (ext - v) * sgn > slack:
                m += 1
                e[m] = ext
                sgn = -sgn
                ext = v
        if sgn == 0.0:
            continue
        m += 1
        e[m] = ext if abs(x[b] - ext) <= slack else x[b]
        for k in range(m):
            r0 = (a == 0) if k == 0 else False  # the plan's start: at rest with a = 0
            r1 = (b == n - 1) if k == m - 1 else False
            z0 = True if k > 0 else r0  # a zero-velocity instant at this end
            z1 = True if k < m - 1 else r1
            win[c] = w
            dist[c] = max(abs(e[k + 1] - e[k]) - slack, 0.0)
            kind[c] = (0 if z0 else 1) + (0 if z1 else 1)
            rest[c] = (1.0 if r0 else 0.0) + (1.0 if r1 else 0.0)
            c += 1
    return win[:c], dist[:c], kind[:c], rest[:c]


def _window_times(x, wa, wb, V, A, slack, n, J=None) -> np.ndarray:
    """:func:`window_time` of one joint's values x for every window (wa[i], wb[i]); with J
    (C2) a stretch between two zero-velocity instants takes :func:`stretch_time_c2` (the
    acceleration zero at the plan's start and end, free at reversals), while a stretch with
    a free speed at an edge keeps its C1 time (edge_time, d / V), which C2's limits only
    make longer."""
    win, d, kind, rest = _window_stretches(x, wa, wb, slack, n)
    inner = rest_to_rest_time(d, V, A) if J is None else stretch_time_c2(d, V, A, J, rest)
    t = np.where(kind == 0, inner, np.where(kind == 1, edge_time(d, V, A), d / V))
    return np.bincount(win, weights=t, minlength=len(wa))


@njit(cache=True)
def _longest_chain(n, wa, wb, wt):
    """best[b] = the largest sum of window times over chains of disjoint windows ending by
    via b (windows sorted by their end)."""
    best = np.zeros(n)
    w = 0
    for b in range(1, n):
        best[b] = best[b - 1]
        while w < len(wb) and wb[w] == b:
            best[b] = max(best[b], best[wa[w]] + wt[w])
            w += 1
    return best[n - 1]


def synchronised_lower_bound(via: np.ndarray, vlim, alim, span: int | None = None, jlim=None) -> float:
    """A lower bound on the total time of every plan whose joints pass via-point i at one
    shared instant (constrained mode), verified within the verifier's tolerances.

    Windows (a, b) of consecutive segments take every joint at least its window time
    (:func:`window_time`); windows that do not overlap follow each other in time, so the
    total is at least the largest sum of window times over a chain of disjoint windows, of
    any joints. That is the least sum of segment durations under all the window constraints
    (a longest path in their DAG: the constraints are differences of the via instants), so
    no solver is needed and nothing is left to certify (docs/ALGORITHM.md, "Synchronised
    bound"). With ``jlim`` (C2 plans) the stretches between zero-velocity instants take
    their jerk-aware time."""
    via = np.asarray(via, float)
    n, N = via.shape
    if n < 2:
        return 0.0
    slack = 2.0 * position_tolerance(via)
    if span is None:  # every window of a short program; a few segments and reversals of a long one
        span = n if n <= 24 else 8
    wins = np.array(windows(n, [_turning_rows(via[:, j]) for j in range(N)], span), np.int64)
    wt = np.zeros(len(wins))
    for j in range(N):
        x = np.ascontiguousarray(via[:, j])
        w = _window_times(x, wins[:, 0], wins[:, 1], float(vlim[j]), float(alim[j]), float(slack[j]), n,
                          None if jlim is None else float(jlim[j]))
        wt = np.maximum(wt, w)  # of one window, the slowest joint binds
    order = np.argsort(wins[:, 1], kind="stable")
    best = _longest_chain(n, wins[order, 0], wins[order, 1], wt[order])
    return float(best) * (1.0 - MARGIN) * (1.0 - 1e-12)
