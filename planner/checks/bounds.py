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

In constrained mode the joints share their via instants: :func:`synchronised_lower_bound`,
the best chain of windows of consecutive segments, each joint's velocity (C2: and
acceleration) at a junction shared by the windows on both sides (:func:`coupled_lower_bound`),
with moving ends too. Every piece is a theorem in docs/ALGORITHM.md ("Lower bound").
"""

from __future__ import annotations

import numpy as np

from ..compiled import njit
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
        # a first (last) reversal within the tolerance of a moving start (end): the extreme
        # beyond it may be the start (end) itself, where the joint moves, so it gives no
        # zero-velocity instant; the reversal is dropped (the stretch from the start runs on
        # to the next one). Found by a test: 0 -> 1e-12 -> -1 from v0 = -0.5 was bounded at
        # 3.207 s against a verified 1.625 s plan.
        while len(e) > 2 and v0 != 0.0 and abs(e[1] - e[0]) <= s:
            e = np.concatenate([e[:1], e[2:]])
        while len(e) > 2 and v1 != 0.0 and abs(e[-1] - e[-2]) <= s:
            e = np.concatenate([e[:-2], e[-1:]])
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


@njit(cache=True, inline="always")
def _turns(x, a, b, slack, e):
    """The turning values of x[a..b] (plateaus merged, a reversal counted when the path comes
    back by more than ``slack``): e[0] = x[a], e[1..m] the reversals; returns m, the sign of
    the last run (0: x holds still) and its extreme so far."""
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
    return m, sgn, ext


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
        m, sgn, ext = _turns(x, a, b, slack, e)
        if sgn == 0.0:
            continue
        m += 1
        e[m] = ext if abs(x[b] - ext) <= slack else x[b]
        # a first (last) stretch within the tolerance at a free edge: the extreme beyond its
        # reversal may be the edge itself, moving, so the next stretch starts (ends) free
        free0 = a != 0 and m >= 2 and abs(e[1] - e[0]) <= slack
        free1 = b != n - 1 and m >= 2 and abs(e[m] - e[m - 1]) <= slack
        for k in range(m):
            r0 = (a == 0) if k == 0 else False  # the plan's start: at rest with a = 0
            r1 = (b == n - 1) if k == m - 1 else False
            z0 = (not (k == 1 and free0)) if k > 0 else r0  # a zero-velocity instant at this end
            z1 = (not (k == m - 2 and free1)) if k < m - 1 else r1
            win[c] = w
            dist[c] = max(abs(e[k + 1] - e[k]) - slack, 0.0)
            kind[c] = (0 if z0 else 1) + (0 if z1 else 1)
            rest[c] = (1.0 if r0 else 0.0) + (1.0 if r1 else 0.0)
            c += 1
    return win[:c], dist[:c], kind[:c], rest[:c]


def _window_times(x, wa, wb, V, A, slack, n, J=None) -> np.ndarray:
    """For every window (wa[i], wb[i]), a lower bound on the time one joint takes from its
    pass of x[wa] to its pass of x[wb] through its values x in order (C1 limits V, A;
    docs/ALGORITHM.md, "Synchronised bound"): at the window's edges the speed is free up to V
    unless the plan starts or ends there (at rest); between the reversals inside, each
    stretch is rest to rest, except next to a first (last) stretch within ``slack`` at a free
    edge, whose reversal's extreme may be the edge itself (:func:`_window_stretches`).
    ``slack``: twice the verifier's via tolerance (stretches shortened by it, reversals
    filtered at it). With J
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


def _window_chain_bound(via: np.ndarray, vlim, alim, span: int | None = None, jlim=None) -> float:
    """A lower bound on the total time of every plan whose joints pass via-point i at one
    shared instant (constrained mode), verified within the verifier's tolerances.

    Windows (a, b) of consecutive segments take every joint at least its window time
    (:func:`_window_times`); windows that do not overlap follow each other in time, so the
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


# ---- the coupled synchronised bound: a joint's velocity shared by neighbouring windows --------


@njit(cache=True)
def _tstar(D, u, v, V, A):
    """The double integrator's minimum time from velocity u to v over the displacement D
    (connections.c1.min_time, scalar), in a form without cancellation: each of the peak's
    differences v_p - u, v_p - v as (v_p^2 - u^2) / (v_p + u) when u >= 0, the cruise's
    V^2 - u^2 as (V - u)(V + u); its rounding stays within a few ulps of the result."""
    T0 = abs(v - u) / A
    D0 = 0.5 * (u + v) * T0
    s = 1.0 if D >= D0 else -1.0
    d, ua, ub = s * D, s * u, s * v
    W = max((2.0 * A * d + ua * ua + ub * ub) / 2.0, 0.0)
    vp = np.sqrt(W)
    if vp <= V:
        ka = A * d + 0.5 * (ub - ua) * (ub + ua)  # vp^2 - ua^2
        kb = A * d + 0.5 * (ua - ub) * (ua + ub)  # vp^2 - ub^2
        ta = ka / (vp + ua) if (ua >= 0.0 and vp + ua > 0.0) else vp - ua
        tb = kb / (vp + ub) if (ub >= 0.0 and vp + ub > 0.0) else vp - ub
        T = (max(ta, 0.0) + max(tb, 0.0)) / A
    else:
        ramps = ((V - ua) * (V + ua) + (V - ub) * (V + ub)) / (2.0 * A)
        T = ((V - ua) + (V - ub)) / A + (d - ramps) / V
    return max(T, T0)


@njit(cache=True)
def _between(lo, hi, u, v, V, A):
    """min of _tstar(D, u, v) over D in [lo, hi]: at D0 clipped (T* grows away from D0)."""
    D0 = 0.5 * (u + v) * abs(v - u) / A
    return _tstar(min(max(D0, lo), hi), u, v, V, A)


@njit(cache=True)
def _to_rest(d, lo, hi, V, A):
    """Least time from a velocity in [lo, hi] (along the travel) to rest beyond a distance d:
    min over D >= d of T*(D; u, 0), which decreases in u up to min(V, sqrt(2 A d)) and
    increases beyond, so its minimum over [lo, hi] is there, clipped into it."""
    u = min(max(min(V, np.sqrt(2.0 * A * d)), lo), hi)
    return _between(d, np.inf, u, 0.0, V, A)


@njit(cache=True)
def _reach(d, u, V, A):
    """Least time to travel d >= 0 from velocity u (along the travel, |u| <= V), the end free:
    full acceleration up to V (the position never exceeds that profile's); decreasing in u."""
    if d <= 0.0:
        return 0.0
    ramp = (V - u) * (V + u) / (2.0 * A)
    if d <= ramp:
        sq = np.sqrt(u * u + 2.0 * A * d)
        return 2.0 * d / (sq + u) if u > 0.0 else (sq - u) / A  # no cancellation either way
    return (V - u) / A + (d - ramp) / V


@njit(cache=True)
def _from_rest(lo_d, hi_d, lo, hi, V, A):
    """min of T*(D; 0, v) over D in [lo_d, hi_d] (lo_d > 0) and v in [lo, hi]: with D at
    D0(v) clipped, a function of v decreasing up to min(V, sqrt(2 A lo_d)) and increasing
    beyond (docs/ALGORITHM.md), so taken there, clipped into [lo, hi]."""
    v = min(max(min(V, np.sqrt(2.0 * A * lo_d)), lo), hi)
    return _between(lo_d, hi_d, 0.0, v, V, A)


@njit(cache=True)
def _phases_scalar(w, k):
    """Scalar :func:`_phases` (units A = J = 1)."""
    ts = 2.0 * np.sqrt(w) if w <= 1.0 else w + 1.0
    tf = np.sqrt(2.0 * w) if w <= 0.5 else w + 0.5
    df = (2.0 / 3.0) * w * tf if w <= 0.5 else 0.5 * w * w + 0.5 * w - 1.0 / 24.0
    return k * ts + (2 - k) * tf, k * 0.5 * w * ts + (2 - k) * df


@njit(cache=True)
def _stretch(d, V, A, J, k):
    """Scalar :func:`stretch_time_c2` (C1 when J = inf: the rest-to-rest time)."""
    if d <= 0.0:
        return 0.0
    if not np.isfinite(J):
        return d / V + V / A if d >= V * V / A else 2.0 * np.sqrt(d / A)
    t0, x0 = A / J, A ** 3 / (J * J)
    delta, nu = d / x0, V / (A * A / J)
    t_nu, d_nu = _phases_scalar(nu, k)
    if delta >= d_nu:
        return (t_nu + (delta - d_nu) / nu) * t0
    if k == 0:
        coef, d_low, d_high, const = 4.0 * np.sqrt(2.0) / 3.0, 2.0 / 3.0, 2.0 / 3.0, 1.0 / 12.0
    elif k == 2:
        coef, d_low, d_high, const = 2.0, 2.0, 2.0, 0.0
    else:
        coef, d_low, d_high, const = 1.0 + 2.0 * np.sqrt(2.0) / 3.0, 0.5 ** 1.5 + 1.0 / 3.0, 47.0 / 24.0, 1.0 / 24.0
    if delta <= d_low:
        w = (delta / coef) ** (2.0 / 3.0)
    elif delta >= d_high:
        c = delta + const
        w = 2.0 * c / (1.0 + np.sqrt(1.0 + 4.0 * c))
    else:
        lo, hi = np.sqrt(0.5), 1.0
        for _ in range(60):
            s = 0.5 * (lo + hi)
            if s * s * s + 0.5 * s ** 4 + 0.5 * s * s - 1.0 / 24.0 < delta:
                lo = s
            else:
                hi = s
        w = lo * lo
    return _phases_scalar(w, k)[0] * t0


@njit(cache=True)
def _stretches(d, V, A, J, rest):
    """:func:`_stretch` of each distance, ``rest`` ends with a = 0 each."""
    out = np.empty(len(d))
    for i in range(len(d)):
        out[i] = _stretch(d[i], V, A, J, int(rest[i]))
    return out


@njit(cache=True)
def _brake(u, alpha, A, J):
    """(time, distance) for a velocity u >= 0 to reach 0 from the acceleration alpha (both
    along the velocity) under a >= -A and jerk >= -J: the velocity stays above the envelope
    u + integral of max(-A, alpha - J s), whose first zero and whose integral up to it these
    are; both increase with u and with alpha. J = inf: C1, u / A and u^2 / 2A."""
    if u <= 0.0:
        return 0.0, 0.0
    if not np.isfinite(J):
        return u / A, 0.5 * u * u / A
    alpha = min(max(alpha, -A), A)
    t1 = (alpha + A) / J  # the acceleration reaches -A
    v1 = u + alpha * t1 - 0.5 * J * t1 * t1
    if v1 > 0.0:
        x1 = u * t1 + 0.5 * alpha * t1 * t1 - J * t1 ** 3 / 6.0
        return t1 + v1 / A, x1 + 0.5 * v1 * v1 / A
    sq = np.sqrt(alpha * alpha + 2.0 * J * u)
    if alpha >= 0.0:
        t = (alpha + sq) / J
    elif sq - alpha > 0.0:
        t = 2.0 * u / (sq - alpha)
    else:  # u too small to register against J
        return 0.0, 0.0
    return t, u * t + 0.5 * alpha * t * t - J * t ** 3 / 6.0


@njit(cache=True)
def _rise_free_scalar(w, A, J):
    """Duration and displacement of the fastest free rise to w (R_w, docs/ALGORITHM.md)."""
    x = w * J / (A * A)
    t = np.sqrt(2.0 * x) if x <= 0.5 else x + 0.5
    D = (2.0 / 3.0) * x * t if x <= 0.5 else 0.5 * x * x + 0.5 * x - 1.0 / 24.0
    return t * A / J, D * A ** 3 / (J * J)


@njit(cache=True)
def _rise_time(gain, alpha, A, J):
    """Least time for the velocity to gain ``gain`` > 0 from the acceleration alpha, ending
    with a = 0 (a <= min(A, alpha + J s, J (tau - s))): the root of the envelope's integral;
    increasing in gain, decreasing in alpha."""
    if gain <= 0.0:
        return 0.0
    if alpha > 0.0 and 2.0 * J * gain < alpha * alpha:
        return np.sqrt(2.0 * gain / J)
    Gc = (2.0 * A * A - alpha * alpha) / (2.0 * J)
    if gain >= Gc:
        return (2.0 * A - alpha) / J + (gain - Gc) / A
    p = np.sqrt((2.0 * J * gain + alpha * alpha) / 2.0)
    return (2.0 * p - alpha) / J


@njit(cache=True)
def _peak_at_start(d, u, beta, A, J):
    """C2, the peak velocity u at the start with the acceleration -beta <= 0 there: a lower
    bound on the time to a zero-velocity instant beyond d. In reversed time the velocity
    rises from zero (a free) to u, reached with slope beta; Lemma 1's argument keeps it
    below the free rise to u' = u + beta^2 / 2J up to the point where that rise has slope
    beta (and below u): covered distance at most D_u + u (T - t_u), so T >= t_u +
    (d - D_u) / u, else T >= d / u. The envelope rises with u and beta: the time falls."""
    up = u + beta * beta / (2.0 * J)
    t_r, D_r = _rise_free_scalar(up, A, J)
    s = beta / J  # the last part of that rise, from u to u'
    t_u = t_r - s
    D_u = D_r - up * s + J * s ** 3 / 6.0
    if d >= D_u:
        return t_u + (d - D_u) / u
    # the envelope alone covers d before t_u: the root of its integral (increasing), bracketed
    # by a secant (Illinois), its lower end
    a_p = min(A, np.sqrt(2.0 * up * J))
    hold = t_r - a_p / J
    if d <= 0.5 * A * hold * hold:
        return np.sqrt(2.0 * d / A) * (1.0 - 1e-15)
    lo, hi = max(hold, 0.0), t_u
    flo = 0.5 * a_p * lo * lo - d
    fhi = 0.5 * a_p * hold * hold + a_p * hold * (hi - hold) + 0.5 * a_p * (hi - hold) ** 2 \
        - J * (hi - hold) ** 3 / 6.0 - d
    side = 0
    for _ in range(60):
        tm = (lo * fhi - hi * flo) / (fhi - flo) if fhi > flo else 0.5 * (lo + hi)
        if not (lo < tm < hi):
            tm = 0.5 * (lo + hi)
        r = tm - hold
        x = 0.5 * a_p * hold * hold + a_p * hold * r + 0.5 * a_p * r * r - J * r ** 3 / 6.0
        if x < d:
            lo, flo = tm, x - d
            if side == -1:
                fhi *= 0.5
            side = -1
        else:
            hi, fhi = tm, x - d
            if side == 1:
                flo *= 0.5
            side = 1
        if hi - lo <= 1e-13 * hi:
            break
    return lo


@njit(cache=True, inline="always")
def _rise_env(w, u1, a1, A, J):
    """(duration, loss) of the envelope E_w of every rise to the peak w > 0 (a = 0 there,
    v <= w before) from a state with v <= u1 and a <= a1 (a1 <= A): the fastest rise
    a(s) = min(A, al + J s, J (t - s)) from (min(u1, w), al), al = min(a1, sqrt(2 J g)) with
    g = w - min(u1, w) (docs/ALGORITHM.md, "Lower bound", rise from a box). The loss is the
    area between w and the rise, sum of non-negative phase terms (no cancellation)."""
    us = min(u1, w)
    g = w - us
    al = min(a1, np.sqrt(2.0 * J * g))
    p = np.sqrt(0.5 * (2.0 * J * g + al * al))
    if p <= A:
        ap, th = p, 0.0
    else:
        ap = A
        th = max((g - (2.0 * A * A - al * al) / (2.0 * J)) / A, 0.0)
    # ap - al without cancellation when al > 0: (ap^2 - al^2) / (ap + al)
    if al > 0.0 and p <= A:
        t1 = max(2.0 * J * g - al * al, 0.0) / (2.0 * (p + al)) / J
    else:
        t1 = max(ap - al, 0.0) / J
    t3 = ap / J
    r3 = ap * ap / (2.0 * J)  # w minus the velocity at the ramp-down's start
    lam = ap ** 3 / (6.0 * J * J)  # the ramp-down
    r2 = r3 + ap * th
    lam += r3 * th + 0.5 * ap * th * th  # the hold at ap
    lam += r2 * t1 + t1 * t1 * (2.0 * ap + al) / 6.0  # the ramp-up from al (2 ap + al > 0)
    return t1 + th + t3, lam


@njit(cache=True, inline="always")
def _peak_parts(w, u1, a1, u2, a2, A, J):
    """(t, lam, D surely above the true one) of both sides' envelopes at the peak w."""
    t1, l1 = _rise_env(w, u1, a1, A, J)
    t2, l2 = _rise_env(w, u2, a2, A, J)
    t, lam = t1 + t2, l1 + l2
    return t, lam, w * t - lam + 1e-12 * (w * t + lam)


@njit(cache=True)
def _peaked(d, lo, V, u1, a1, u2, a2, A, J):
    """A lower bound on the time of a motion covering at least d > 0 whose velocity peaks
    at an interior instant at some w in [lo, V] (a = 0 there), from a start with v <= u1,
    a <= a1 to an end whose reversed state has v <= u2, a <= a2: each side is below its
    envelope (:func:`_rise_env`), so T >= h(w) = max(t(w), (d + lam(w)) / w) with t, lam
    the sums of both sides' durations and losses; t increases with w, and (d + lam) / w
    decreases while D = w t - lam < d, so min h >= t(wl) for any wl with D(wl) < d (D
    taken from above, rounding allowed for), found by a bracketing secant (Illinois)."""
    if d <= 0.0:
        return 0.0
    lo = max(lo, 1e-300)
    if lo > V:
        return np.inf
    tv, lv, dv = _peak_parts(V, u1, a1, u2, a2, A, J)
    if dv < d:  # D(V) < d: (d + lam) / w decreases up to V
        return (d + lv) / V
    tl, _, dl = _peak_parts(lo, u1, a1, u2, a2, A, J)
    if not dl < d:
        return tl  # D(lo) >= d (or too close to tell): t(lo) is below every h
    wl, wh, fl, fh, th = lo, V, dl - d, dv - d, tv
    side = 0
    for _ in range(60):
        wm = (wl * fh - wh * fl) / (fh - fl) if fh > fl else 0.5 * (wl + wh)
        if not (wl < wm < wh):
            wm = 0.5 * (wl + wh)
        tm, _, dm = _peak_parts(wm, u1, a1, u2, a2, A, J)
        if dm < d:
            wl, fl, tl = wm, dm - d, tm
            if side == -1:
                fh *= 0.5
            side = -1
        else:
            wh, fh, th = wm, dm - d, tm
            if side == 1:
                fl *= 0.5
            side = 1
        if th - tl <= 1e-10 * tl or wh - wl <= 1e-15 * wh:
            break
    return tl


@njit(cache=True)
def _toward(d, ulo, uhi, alo, ahi, V, A, J, floor=-np.inf):
    """C2: a lower bound on the time from a velocity in [ulo, uhi] (0 <= ulo, towards the
    end) and an acceleration in [alo, ahi] to a zero-velocity instant beyond d. With the
    peak velocity at the start (only when alpha <= 0): :func:`_peak_at_start`. Else the
    peak w is interior (a = 0 there), at least ulo + max(alo, 0)^2 / 2J: the rise to it
    stays below the envelope from the box's corner (uhi, ahi), the fall below the free
    rise R_w reversed (Lemma 1): :func:`_peaked`. ``floor`` as in :func:`_monotone_c2`."""
    if d <= 0.0:
        return 0.0
    at_start = _peak_at_start(d, uhi, -min(alo, 0.0), A, J) if (alo <= 0.0 and uhi > 0.0) else np.inf
    lo = ulo + max(alo, 0.0) ** 2 / (2.0 * J)  # with alpha > 0 the peak is above u + alpha^2 / 2J
    if lo > V or at_start <= floor:
        return at_start
    return min(at_start, _peaked(d, lo, V, uhi, ahi, 0.0, A, A, J))


@njit(cache=True)
def _to_zero(d, ulo, uhi, alo, ahi, V, A, J, rr):
    """A lower bound on the time from a velocity in [ulo, uhi] and an acceleration in
    [alo, ahi] (along the travel) to a zero-velocity instant beyond the distance d: the C1
    time (:func:`_to_rest`); moving towards it the braking time and (C2) :func:`_toward`;
    moving away the time to stop plus the stretch from rest over d and the distance
    the stop took (its C1 or C2 bound). A box with both signs: the smaller of its halves."""
    if ulo < 0.0 < uhi:
        return min(_to_zero(d, ulo, 0.0, alo, ahi, V, A, J, rr), _to_zero(d, 0.0, uhi, alo, ahi, V, A, J, rr))
    t = _to_rest(d, ulo, uhi, V, A)
    if ulo >= 0.0:
        t = max(t, _brake(ulo, alo, A, J)[0])
        if np.isfinite(J):
            t = max(t, _toward(d, ulo, uhi, alo, ahi, V, A, J, t))
    else:
        tb, xb = _brake(-uhi, -ahi, A, J)
        t = max(t, tb + _stretch(d + xb, V, A, J, 0))
    return t


@njit(cache=True)
def _monotone_time(Dlo, Dhi, Dt, alo, ahi, ar, blo, bhi, br, V, A):
    """A lower bound on the time of a window without an interior reversal, from a velocity in
    [alo, ahi] to one in [blo, bhi] (both along the travel), over a displacement in
    [Dlo, Dhi] and a travel of at least Dt. ``ar`` (``br``) >= 0: that end's interval is
    [-ar, ar] about rest (then the rest formula applies, less its Lipschitz slack 2 ar / A);
    -1: not about rest."""
    t = max(_reach(Dt, ahi, V, A), _reach(Dt, bhi, V, A), max(0.0, blo - ahi, alo - bhi) / A)
    if Dlo > 0.0:
        if ar >= 0.0:
            t = max(t, _from_rest(Dlo, Dhi, blo, bhi, V, A) - 2.0 * ar / A)
        if br >= 0.0:  # in reversed time the end is a start and the start's velocity an end's
            t = max(t, _from_rest(Dlo, Dhi, alo, ahi, V, A) - 2.0 * br / A)
    return t


@njit(cache=True)
def _peak_at_end(D, u, beta, x1, g1, A, J):
    """C2: a lower bound on the time of a motion covering D > 0 whose velocity peaks at
    its start at u (the largest of the box) with the acceleration -beta <= 0 there. In
    reversed time the velocity rises from the end's state (at most x1, slope at most g1)
    to u, reached with slope beta and staying <= u; continued by a ramp-down of the slope
    from beta at -J it peaks at u' = u + beta^2 / 2J, so (Lemma 3, docs/ALGORITHM.md) it
    stays below min(u, E), E the rise envelope from the corner (min(x1, u), g1) to u'
    (:func:`_rise_env`); that rises with u and beta. When beta is at most E's top
    acceleration and E >= 0 (its corner's velocity and slope >= 0), E passes u with slope
    beta on its ramp-down at t_u = t_E - beta / J, the integral of min(u, E) over [0, T]
    grows with T and is D_u + u (T - t_u) past t_u, D_u = u' t_u - lam_E + beta^3 / 6J^2:
    T >= t_u + (D - D_u) / u when D >= D_u; else T >= D / u (min(u, E) <= u)."""
    if u <= 0.0:
        return np.inf
    up = u + beta * beta / (2.0 * J)
    xs = min(x1, u)
    g = up - xs
    al = min(g1, np.sqrt(2.0 * J * g))
    ap = min(A, np.sqrt(0.5 * (2.0 * J * g + al * al)))
    if beta > ap or xs < 0.0 or al < 0.0:  # (E may dip below 0: its integral not monotone in T)
        return D / u
    t_e, lam = _rise_env(up, xs, g1, A, J)
    s = beta / J
    t_u = t_e - s
    D_u = up * t_u - lam + J * s ** 3 / 6.0
    D_u += 1e-13 * (up * t_u + lam)  # taken from above: rounding only lowers the result
    if D_u <= D:
        return t_u + (D - D_u) / u
    return D / u


@njit(cache=True)
def _monotone_c2(D, u0, u1, q0, q1, w0, w1, r0, r1, V, A, J, floor=-np.inf):
    """C2: a lower bound on the time of a window without an interior reversal covering the
    displacement D > 0, from a velocity in [u0, u1] and an acceleration in [q0, q1] (along
    the travel) to a velocity in [w0, w1] with, in reversed time, an acceleration in
    [r0, r1]. Its velocity peaks somewhere: at the start (only if a <= 0 there:
    :func:`_peak_at_end`), at the end likewise in reversed time, or at an interior instant
    at a w of at least both ends' u + max(a, 0)^2 / 2J, where :func:`_peaked` bounds it.
    ``floor``: a bound the caller has; when an end's case is below it, that case is
    returned alone (the caller takes the larger)."""
    t = np.inf
    if q0 <= 0.0:
        t = _peak_at_end(D, u1, -q0, w1, r1, A, J)
    if r0 <= 0.0:  # in reversed time the end is a start
        t = min(t, _peak_at_end(D, w1, -r0, u1, q1, A, J))
    if t <= floor:  # the smallest case cannot lift the floor: the interior peak not needed
        return t
    lo = max(u0 + max(q0, 0.0) ** 2 / (2.0 * J), w0 + max(r0, 0.0) ** 2 / (2.0 * J))
    return min(t, _peaked(D, lo, V, u1, q1, w1, r1, A, J))


@njit(cache=True)
def _window_shape(x, wa, wb, slack, n, closed_start, closed_end):
    """Per window (a, b) of one joint's values: the number m of its monotone stretches, the
    first and last stretch (distance shortened by slack, direction), the displacement along
    the first stretch's direction; and the stretches between zero-velocity instants
    (window, distance, ends with a = 0), a closed plan end (at rest) counted among them."""
    nw = len(wa)
    m_ = np.zeros(nw, np.int64)
    dF = np.zeros(nw)
    sF = np.ones(nw)
    dL = np.zeros(nw)
    sL = np.ones(nw)
    Dc = np.zeros(nw)
    cap = 0
    for w in range(nw):
        cap += wb[w] - wa[w] + 1
    win = np.zeros(cap, np.int64)
    dist = np.zeros(cap)
    rest = np.zeros(cap)
    e = np.empty(n + 1)
    c = 0
    for w in range(nw):
        a, b = wa[w], wb[w]
        m, sgn, ext = _turns(x, a, b, slack, e)
        m += 1
        e[m] = ext if (sgn != 0.0 and abs(x[b] - ext) <= slack) else x[b]
        m_[w] = m
        dF[w] = max(abs(e[1] - e[0]) - slack, 0.0)
        sF[w] = 1.0 if e[1] >= e[0] else -1.0
        dL[w] = max(abs(e[m] - e[m - 1]) - slack, 0.0)
        sL[w] = 1.0 if e[m] >= e[m - 1] else -1.0
        Dc[w] = sF[w] * (x[b] - x[a])
        cs = closed_start and a == 0
        ce = closed_end and b == n - 1
        for k in range(m):
            inner = (0 < k < m - 1) or (k == 0 and cs and (m > 1 or ce)) or (k == m - 1 and ce and (m > 1 or cs))
            if not inner:
                continue
            win[c] = w
            dist[c] = max(abs(e[k + 1] - e[k]) - slack, 0.0)
            rest[c] = (1.0 if (k == 0 and cs) else 0.0) + (1.0 if (k == m - 1 and ce) else 0.0)
            c += 1
    return m_, dF, sF, dL, sL, Dc, win[:c], dist[:c], rest[:c]


@njit(cache=True)
def _wtime(m, mid, dF, sF, dL, sL, Dc, slack, rrF, rrL, rr1, so, eo,
           avlo, avhi, aalo, aahi, ar, bvlo, bvhi, balo, bahi, br, V, A, J):
    """One joint's window time with its velocity and acceleration at via a in the boxes
    [avlo, avhi] x [aalo, aahi] and at via b in [bvlo, bvhi] x [balo, bahi]. An end not
    open (``so``, ``eo``) is a plan end at rest, its stretch counted in ``mid``."""
    if m >= 2:
        # a first (last) reversal within the tolerance of an open window edge: the extreme
        # that gives the zero-velocity instant may be the edge itself, moving (then neither the
        # edge piece nor the rest there holds): nothing is claimed
        if (so and dF <= 0.0) or (eo and dL <= 0.0):
            return 0.0
        t = mid
        if so:  # along the first stretch
            if sF > 0:
                t += _to_zero(dF, avlo, avhi, aalo, aahi, V, A, J, rrF)
            else:
                t += _to_zero(dF, -avhi, -avlo, -aahi, -aalo, V, A, J, rrF)
        if eo:  # in reversed time, along the last stretch: velocity sL v, acceleration -sL a
            if sL > 0:
                t += _to_zero(dL, bvlo, bvhi, -bahi, -balo, V, A, J, rrL)
            else:
                t += _to_zero(dL, -bvhi, -bvlo, balo, bahi, V, A, J, rrL)
        return t
    if not (so or eo):
        return mid
    if sF > 0:  # along the travel: the start's velocity and acceleration, the end's velocity
        u0, u1, q0, q1, w0, w1, r0, r1 = avlo, avhi, aalo, aahi, bvlo, bvhi, -bahi, -balo
    else:
        u0, u1, q0, q1, w0, w1, r0, r1 = -avhi, -avlo, -aahi, -aalo, -bvhi, -bvlo, balo, bahi
    t = _monotone_time(Dc - slack, Dc + slack, dF, u0, u1, ar, w0, w1, br, V, A)
    if np.isfinite(J) and Dc - slack > 0.0:  # C2: the velocity's peak, interior or at an end
        t = max(t, _monotone_c2(Dc - slack, u0, u1, q0, q1, w0, w1, r0, r1, V, A, J, t))
    # moving away at one end: stop first, then the travel (to the other end: at rest when it
    # is a closed plan end, else free), when the other end lies strictly ahead (with the
    # displacement within the tolerance of 0 the window can take no time at all: both ends
    # in one state); moving towards a closed end at rest: brake
    ahead = Dc - slack > 0.0
    if so and u1 <= 0.0 and ahead:
        tb, xb = _brake(-u1, -q1, A, J)
        t = max(t, tb + (_reach(dF + xb, 0.0, V, A) if eo else _stretch(dF + xb, V, A, J, 1)))
    if eo and w1 <= 0.0 and ahead:
        tb, xb = _brake(-w1, -r1, A, J)
        t = max(t, tb + (_reach(dF + xb, 0.0, V, A) if so else _stretch(dF + xb, V, A, J, 1)))
    if so and not eo and u0 >= 0.0:
        t = max(t, _brake(u0, q0, A, J)[0])
    if eo and not so and w0 >= 0.0:
        t = max(t, _brake(w0, r0, A, J)[0])
    return t


@njit(cache=True)
def _coupled_chain(n, K, wa, wb, m, mid, dF, sF, dL, sL, Dc, slack, rrF, rrL, rr1, V, A, J,
                   kvlo, kvhi, kalo, kahi, moving, sb, eb):
    """The longest chain of windows with one joint's velocity and acceleration at each
    junction shared by the windows on both sides of it: L[c, j, k], a lower bound on via
    c's instant when joint j passes it in box k (kvlo..kvhi x kalo..kahi), by dynamic
    programming over the windows sorted by their ends (docs/ALGORITHM.md, "Coupled
    windows"). ``sb``, ``eb`` (N, 5): the boxes of the plan's start and end states and their
    rest radius (-1: not about rest). Returns via n-1's bound."""
    N = len(V)
    L = np.zeros((n, N, K))
    Lf = np.zeros(n)
    nw = len(wa)
    Wdef = np.zeros(N)
    Wa = np.zeros((N, K))
    Wb = np.zeros((N, K))
    Ws = np.zeros((N, K))
    pre = np.zeros((N, K))
    suf = np.zeros((N, K))
    w = 0
    for b in range(1, n):
        Lf[b] = Lf[b - 1]
        if b < n - 1:
            for j in range(N):
                for k in range(K):
                    L[b, j, k] = Lf[b - 1]
        while w < nw and wb[w] == b:
            a = wa[w]
            so = moving or a > 0
            eo = moving or b < n - 1
            for i in range(N):
                if a == 0:
                    p0, p1, p2, p3, p4 = sb[i, 0], sb[i, 1], sb[i, 2], sb[i, 3], sb[i, 4]
                else:
                    p0, p1, p2, p3, p4 = -V[i], V[i], -A[i], A[i], -1.0
                if b == n - 1:
                    q0, q1, q2, q3, q4 = eb[i, 0], eb[i, 1], eb[i, 2], eb[i, 3], eb[i, 4]
                else:
                    q0, q1, q2, q3, q4 = -V[i], V[i], -A[i], A[i], -1.0
                mi, md, df, sf, dl, sl, dc, sk = m[i, w], mid[i, w], dF[i, w], sF[i, w], dL[i, w], sL[i, w], \
                    Dc[i, w], slack[i]
                f0, f1, f2 = rrF[i, w], rrL[i, w], rr1[i, w]
                Wdef[i] = _wtime(mi, md, df, sf, dl, sl, dc, sk, f0, f1, f2, so, eo,
                                 p0, p1, p2, p3, p4, q0, q1, q2, q3, q4, V[i], A[i], J[i])
                for k in range(K):
                    if a > 0:
                        Wa[i, k] = _wtime(mi, md, df, sf, dl, sl, dc, sk, f0, f1, f2, so, eo,
                                          kvlo[i, k], kvhi[i, k], kalo[i, k], kahi[i, k], -1.0,
                                          q0, q1, q2, q3, q4, V[i], A[i], J[i])
                    if b < n - 1:
                        Wb[i, k] = _wtime(mi, md, df, sf, dl, sl, dc, sk, f0, f1, f2, so, eo,
                                          p0, p1, p2, p3, p4,
                                          kvlo[i, k], kvhi[i, k], kalo[i, k], kahi[i, k], -1.0, V[i], A[i], J[i])
            # the three slowest joints at default ends: the rest of a max with one or two excluded
            i1 = i2 = i3 = -1
            for i in range(N):
                if i1 < 0 or Wdef[i] > Wdef[i1]:
                    i1, i2, i3 = i, i1, i2
                elif i2 < 0 or Wdef[i] > Wdef[i2]:
                    i2, i3 = i, i2
                elif i3 < 0 or Wdef[i] > Wdef[i3]:
                    i3 = i
            # min over kp of L[a, jp, kp] + max(c, Wa[jp, kp]) for any c: with kp sorted by Wa,
            # those with Wa <= c give c + the least L, the others the least L + Wa (suffix)
            if a > 0:
                for jp in range(N):
                    order = np.argsort(Wa[jp])
                    for q in range(K):
                        Ws[jp, q] = Wa[jp, order[q]]
                        pre[jp, q] = L[a, jp, order[q]] if q == 0 else min(pre[jp, q - 1], L[a, jp, order[q]])
                    for q in range(K - 1, -1, -1):
                        v = L[a, jp, order[q]] + Wa[jp, order[q]]
                        suf[jp, q] = v if q == K - 1 else min(suf[jp, q + 1], v)
            for j in range(N if b < n - 1 else 1):
                for k in range(K if b < n - 1 else 1):
                    best = -np.inf
                    for jp in range(N if a > 0 else 1):
                        r = 0.0
                        for i in (i1, i2, i3):
                            if i >= 0 and not (b < n - 1 and i == j) and not (a > 0 and i == jp):
                                r = Wdef[i]
                                break
                        if a > 0:
                            # jp == j, m >= 2: the edges add up, max(r, Wa + e) = max(r - e, Wa) + e;
                            # jp == j, m = 1: each end's box alone, max(r, Wa, Wb) (a relaxation)
                            add = b < n - 1 and jp == j and m[j, w] >= 2
                            shift = Wb[j, k] - Wdef[j] if add else 0.0
                            c = r - shift if add else (max(r, Wb[j, k]) if b < n - 1 else r)
                            q = np.searchsorted(Ws[jp], c, side="right")  # Ws[jp, :q] <= c
                            worst = np.inf
                            if q > 0:
                                worst = c + pre[jp, q - 1]
                            if q < K:
                                worst = min(worst, suf[jp, q])
                            worst += shift
                        else:
                            worst = r if b == n - 1 else max(r, Wb[j, k])
                        if worst > best:
                            best = worst
                    if b < n - 1:
                        if best > L[b, j, k]:
                            L[b, j, k] = best
                    elif best > Lf[b]:
                        Lf[b] = best
            w += 1
        if b < n - 1:
            for j in range(N):
                lo = np.inf
                for k in range(K):
                    lo = min(lo, L[b, j, k])
                Lf[b] = max(Lf[b], lo)
            for j in range(N):
                for k in range(K):
                    L[b, j, k] = max(L[b, j, k], Lf[b])
    return Lf[n - 1]


def _default_grid(n: int, c2: bool) -> tuple[int, int]:
    """(velocity, acceleration) intervals per joint: fine for short programs, coarse for long
    ones, so that the bound stays a small part of the plan's compute (any grid is valid)."""
    if n <= 10:
        return (128, 3) if c2 else (24, 1)  # C2: 48 x 3 gave 15.302 s on the report's case, 128 x 3 15.362 s
    if n <= 24:
        return (16, 3) if c2 else (16, 1)
    return (8, 1) if n <= 64 else (4, 1)


def _boxes(V, A, Kv: int, Ka: int):
    """(N, Kv Ka) boxes of the velocity and acceleration grid: Kv equal velocity intervals over
    [-V, V] (Kv even: 0 is a break point) times Ka equal acceleration intervals over [-A, A]."""
    V, A = np.asarray(V, float), np.asarray(A, float)
    gv, ga = np.linspace(-1.0, 1.0, Kv + 1), np.linspace(-1.0, 1.0, Ka + 1)
    iv, ia = np.repeat(np.arange(Kv), Ka), np.tile(np.arange(Ka), Kv)
    return (V[:, None] * gv[iv][None, :], V[:, None] * gv[iv + 1][None, :],
            A[:, None] * ga[ia][None, :], A[:, None] * ga[ia + 1][None, :])


def coupled_lower_bound(via: np.ndarray, vlim, alim, jlim=None, start=None, end=None, excursion=None,
                        span: int | None = None, grid: tuple[int, int] | None = None) -> float:
    """The synchronised bound with each junction's velocity (C2: and acceleration) shared by
    the windows on both sides: for every plan whose joints pass via-point i at one shared
    instant (constrained mode), from the start state ``start`` = (velocity, acceleration),
    (N,) each, to ``end`` (None: at rest), verified within the verifier's tolerances.
    docs/ALGORITHM.md, "Lower bound", coupled windows. ``grid``: (velocity, acceleration)
    intervals per joint (default: :func:`_default_grid`; any grid is valid)."""
    from .verify import JUMP_RTOL

    via = np.asarray(via, float)
    n, N = via.shape
    if n < 2:
        return 0.0
    V, A = np.asarray(vlim, float), np.asarray(alim, float)
    c2 = jlim is not None
    J = np.asarray(jlim, float) if c2 else np.full(N, np.inf)
    moving = start is not None or end is not None
    zero = np.zeros(N)
    v0, a0 = (zero, zero) if start is None else (np.asarray(start[0], float), np.asarray(start[1], float))
    v1, a1 = (zero, zero) if end is None else (np.asarray(end[0], float), np.asarray(end[1], float))
    slack = 2.0 * position_tolerance(via, excursion)
    if span is None:
        span = n if n <= 24 else 8
    if grid is None:
        grid = _default_grid(n, c2)
    Kv, Ka = grid
    wins = np.array(windows(n, [_turning_rows(via[:, j]) for j in range(N)], span), np.int64)
    wins = wins[np.argsort(wins[:, 1], kind="stable")]
    wa, wb = np.ascontiguousarray(wins[:, 0]), np.ascontiguousarray(wins[:, 1])
    nw = len(wins)
    m = np.zeros((N, nw), np.int64)
    mid, dF, sF, dL, sL, Dc, rrF, rrL, rr1 = (np.zeros((N, nw)) for _ in range(9))

    for j in range(N):
        mj, dF[j], sF[j], dL[j], sL[j], Dc[j], win, dist, rest = _window_shape(
            np.ascontiguousarray(via[:, j]), wa, wb, float(slack[j]), n, not moving, not moving)
        m[j] = mj
        mid[j] = np.bincount(win, weights=_stretches(dist, V[j], A[j], J[j], rest), minlength=nw)
    # the boundary states a verified plan can have: within the verifier's jump tolerance, and
    # 2e-9 |v| (4e-9 |a|) for the slow-down of its limit tolerance; at rest exactly rest, as
    # the per-joint bounds take it
    def box(v, a):
        dv = JUMP_RTOL * V + 2e-9 * np.abs(v)
        da = JUMP_RTOL * A + 4e-9 * np.abs(a)
        lo_a, hi_a = (np.maximum(a - da, -A), np.minimum(a + da, A)) if c2 else (-A, A)
        return np.stack([np.maximum(v - dv, -V), np.minimum(v + dv, V), lo_a * np.ones(N), hi_a * np.ones(N),
                         np.where(v == 0.0, dv, -1.0)], axis=1)

    if moving:
        sb, eb = box(v0, a0), box(v1, a1)
    else:
        sb = eb = np.stack([zero, zero, zero, zero, zero], axis=1)
    kvlo, kvhi, kalo, kahi = _boxes(V, A, Kv, Ka)
    best = _coupled_chain(n, Kv * Ka, wa, wb, m, mid, dF, sF, dL, sL, Dc, slack, rrF, rrL, rr1, V, A, J,
                          kvlo, kvhi, kalo, kahi, moving, sb, eb)
    return float(best) * (1.0 - MARGIN) * (1.0 - 1e-12)


def synchronised_lower_bound(via: np.ndarray, vlim, alim, span: int | None = None, jlim=None, start=None,
                             end=None, excursion=None, grid: tuple[int, int] | None = None) -> float:
    """A lower bound on the total time of every plan whose joints pass via-point i at one
    shared instant (constrained mode), from the start state ``start`` = (velocity,
    acceleration) to ``end`` (None: at rest), verified within the verifier's tolerances;
    with ``jlim`` for C2 plans. The best of the window chain (free speeds at the windows'
    edges, :func:`_window_chain_bound`, at rest only) and the coupled windows
    (:func:`coupled_lower_bound`); both theorems (docs/ALGORITHM.md, "Lower bound")."""
    try:
        coupled = coupled_lower_bound(via, vlim, alim, jlim, start, end, excursion, span, grid)
    except ArithmeticError:  # limits beyond the float range of a piece: the window chain still holds
        coupled = 0.0
    if start is not None or end is not None:
        return coupled
    return max(coupled, _window_chain_bound(via, vlim, alim, span, jlim))
