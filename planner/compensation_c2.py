"""Compensation (III.4) with jerk-limited connections, for ``continuity: "C2"``.

The same stretch-wise synchronisation as :mod:`planner.compensation`, with the connections
of :mod:`planner.connection_c2`: a connection now also matches the acceleration of the
pairs at both its ends, and its feasible durations (blocked intervals included) are
Ruckig's. Connection limits may be lowered per connection by the dynamic scaling (V/K,
A/K^2, J/K^3).
"""

from __future__ import annotations

import numpy as np

from . import poly
from .compensation import ConnectionTable, Timing
from .connection_c2 import MAX_PIECES, NoConnection, min_time_c2, profile_c2
from .pairs import PairSet

P_MAX = MAX_PIECES + 4  # Ruckig's seven phases and, at most, two brake and two accel phases


def pair_accelerations(pairs: PairSet):
    """Acceleration at the start and at the end of every kept pair, (n, N) each."""
    return poly.acceleration(pairs.cA, 0.0), poly.acceleration(pairs.cB, pairs.dB)


def _limits(x, n, N):
    return np.broadcast_to(np.asarray(x, float), (n - 1, N))


class _Ends:
    def __init__(self, pairs: PairSet):
        self.p = pairs
        self.a_start, self.a_end = pair_accelerations(pairs)

    def __call__(self, k, j):
        p = self.p
        return (p.p_end[k, j], p.v_end[k, j], self.a_end[k, j], p.p_start[k + 1, j], p.v_start[k + 1, j],
                self.a_start[k + 1, j])


def _duration(T, ends, V, A, J) -> float:
    return profile_c2(T, *ends, V, A, J)[2]


def _tagged(f, k, j, *args):
    """f(*args), with the (connection, joint) recorded on a NoConnection."""
    try:
        return f(*args)
    except NoConnection as exc:
        exc.where = (k, j)
        raise


def synchronise_c2(pairs: PairSet, vlim, alim, jlim, mode: str) -> Timing:
    n, N = pairs.dA.shape
    V, A, J = (_limits(x, n, N) for x in (vlim, alim, jlim))
    ends = _Ends(pairs)
    before, after = pairs.before_via(), pairs.after_via()
    cmin = np.array([[_tagged(min_time_c2, k, j, *ends(k, j), V[k, j], A[k, j], J[k, j]) for j in range(N)]
                     for k in range(n - 1)]).reshape(n - 1, N)
    own = pairs.duration.sum(0) + cmin.sum(0)
    if mode == "constrained":
        conn = np.zeros((n - 1, N))
        S = np.zeros(n - 1)
        for k in range(n - 1):
            fixed = after[k] + before[k + 1]
            s = float(np.max(fixed + cmin[k]))
            for _ in range(10 * N + 10):
                moved = False
                for j in range(N):
                    want = s - fixed[j]
                    got = _tagged(_duration, k, j, want, ends(k, j), V[k, j], A[k, j], J[k, j])
                    if got > want * (1 + 1e-12) + 1e-12:
                        s = fixed[j] + got
                        moved = True
                if not moved:
                    break
            S[k] = s
            conn[k] = np.maximum(s - fixed, cmin[k])
        via = np.concatenate([[0.0], np.cumsum(S)])
        return Timing(conn, np.tile(via, (N, 1)), np.zeros(N), float(via[-1]), own)
    T = float(own.max())
    conn = cmin.copy()
    dwell = np.zeros(N)
    for j in range(N):
        extra = T - own[j]
        if extra <= 0:
            continue
        w = cmin[:, j] / cmin[:, j].sum() if cmin[:, j].sum() > 0 else np.full(n - 1, 1.0 / (n - 1))
        left = extra
        for k in np.argsort(-w):
            want = cmin[k, j] + min(left, w[k] * extra)
            got = _tagged(_duration, k, j, want, ends(k, j), V[k, j], A[k, j], J[k, j])
            if got - cmin[k, j] <= left * (1 + 1e-12):
                conn[k, j] = got
                left -= got - cmin[k, j]
        dwell[j] = left if left > 1e-9 * max(T, 1.0) else 0.0
    seg = after[:-1] + conn + before[1:]
    via = np.concatenate([np.zeros((1, N)), np.cumsum(seg, axis=0)]).T
    return Timing(conn, via, dwell, T, own)


def build_connections_c2(pairs: PairSet, timing: Timing, vlim, alim, jlim) -> ConnectionTable:
    n, N = pairs.dA.shape
    V, A, J = (_limits(x, n, N) for x in (vlim, alim, jlim))
    ends = _Ends(pairs)
    durs = np.zeros((n - 1, N, P_MAX))
    coeffs = np.zeros((n - 1, N, P_MAX, 4))
    count = np.zeros((n - 1, N), np.int64)
    for k in range(n - 1):
        for j in range(N):
            d, c, _ = _tagged(profile_c2, k, j, timing.conn_durations[k, j], *ends(k, j), V[k, j], A[k, j], J[k, j])
            m = len(d)
            durs[k, j, :m], coeffs[k, j, :m], count[k, j] = d, c, m
    return ConnectionTable(durs, coeffs, count, np.zeros((n - 1, N), bool))
