"""Section III.4: time compensation, and the connections that carry it.

Constrained mode (III.4.1, the default): every stretch between two consecutive via-points
takes the same time S_k for all joints, so the end-effector really passes the Cartesian
via-poses. A joint's stretch is the rest of pair k after its via-point, the connection,
and the part of pair k+1 before its via-point; only the connection absorbs added time
(eq. 31 equalises quadratics; what must be equal is the stretch). S_k starts at the slowest
joint's minimum and grows past any duration some joint's connection cannot take (the
feasible durations of a connection can have a gap, see planner.connection).

Unconstrained mode (III.4.2): only the totals are equal. A faster joint's extra time is
spread over its connections in proportion to their minimum durations (the report's eq. 35
splits by h_diff, which has no meaning once the quadratic is replaced); what cannot be
placed on a connection (gaps) is spent at rest on the final via-point.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .connection import (
    Connection,
    min_time,
    min_time1,
    next_feasible,
    next_feasible1,
    next_feasible_vec,
    position_ranges_kernel,
    profile,
    profiles_kernel,
)
from .pairs import PairSet


@dataclass
class Timing:
    conn_durations: np.ndarray  # (n-1, N)
    via_times: np.ndarray  # (N, n)
    dwell: np.ndarray  # (N,) rest at the end (unconstrained mode only)
    total_time: float
    own_totals: np.ndarray  # (N,) each joint's own minimum with these pairs


def connection_limits(vlim, alim, n: int, N: int):
    """Velocity and acceleration limits of every connection, (n-1, N): the joints' limits
    (N,), or per-connection limits lowered by the dynamic scaling (section III.7)."""
    return (np.broadcast_to(np.asarray(vlim, float), (n - 1, N)),
            np.broadcast_to(np.asarray(alim, float), (n - 1, N)))


def _shortest(pairs: PairSet, vlim, alim):
    return min_time(pairs.p_end[:-1], pairs.v_end[:-1], pairs.p_start[1:], pairs.v_start[1:], vlim, alim)


def _ends(pairs: PairSet, k: int, j: int):
    return pairs.p_end[k, j], pairs.v_end[k, j], pairs.p_start[k + 1, j], pairs.v_start[k + 1, j]


def constrained(pairs: PairSet, vlim, alim) -> Timing:
    n, N = pairs.dA.shape
    before, after = pairs.before_via(), pairs.after_via()
    cmin = _shortest(pairs, vlim, alim)
    fixed = after[:-1] + before[1:]  # (n-1, N)
    ends = (pairs.p_end[:-1], pairs.v_end[:-1], pairs.p_start[1:], pairs.v_start[1:], vlim, alim)
    S = (fixed + cmin).max(axis=1)
    for _ in range(4 * N + 4):  # every joint has at most one gap per stretch
        got = next_feasible_vec(S[:, None] - fixed, *ends)
        S_new = np.maximum(S, (fixed + got).max(axis=1))
        if np.all(S_new <= S):
            break
        S = S_new
    conn = np.maximum(S[:, None] - fixed, cmin)
    via = np.concatenate([[0.0], np.cumsum(S)])
    own = pairs.duration.sum(0) + cmin.sum(0)
    return Timing(conn, np.tile(via, (N, 1)), np.zeros(N), float(via[-1]), own)


def unconstrained(pairs: PairSet, vlim, alim) -> Timing:
    n, N = pairs.dA.shape
    vlim, alim = connection_limits(vlim, alim, n, N)
    before, after = pairs.before_via(), pairs.after_via()
    cmin = _shortest(pairs, vlim, alim)
    own = pairs.duration.sum(0) + cmin.sum(0)
    T = float(own.max())
    conn = cmin.copy()
    dwell = np.zeros(N)
    for j in range(N):
        extra = T - own[j]
        if extra <= 0 or n < 2:
            continue
        w = cmin[:, j] / cmin[:, j].sum() if cmin[:, j].sum() > 0 else np.full(n - 1, 1.0 / (n - 1))
        left = extra
        for k in np.argsort(-w):
            want = cmin[k, j] + min(left, w[k] * extra)
            got = next_feasible(want, *_ends(pairs, k, j), vlim[k, j], alim[k, j])
            if got - cmin[k, j] <= left * (1 + 1e-12):
                conn[k, j] = got
                left -= got - cmin[k, j]
        if left > 1e-12 * T:
            for k in range(n - 1):
                want = conn[k, j] + left
                if next_feasible(want, *_ends(pairs, k, j), vlim[k, j], alim[k, j]) <= want * (1 + 1e-12):
                    conn[k, j] = want
                    left = 0.0
                    break
        dwell[j] = left if left > 1e-9 * max(T, 1.0) else 0.0
    seg = np.vstack([after[:-1] + conn + before[1:]])  # (n-1, N) per-joint stretch times
    via = np.concatenate([np.zeros((1, N)), np.cumsum(seg, axis=0)]).T
    return Timing(conn, via, dwell, T, own)


def synchronise(pairs: PairSet, vlim, alim, mode: str) -> Timing:
    return constrained(pairs, vlim, alim) if mode == "constrained" else unconstrained(pairs, vlim, alim)


@dataclass
class ConnectionTable:
    """All connection profiles of a plan as arrays: connection (k, j) is made of the
    first ``count[k, j]`` pieces, ``durations[k, j, p]`` long with local coefficients
    ``coeffs[k, j, p]``; ``quadratic[k, j]`` when it is the report's exact quadratic.
    ``table[k][j]`` gives it as a :class:`Connection`."""

    durations: np.ndarray  # (n-1, N, 3)
    coeffs: np.ndarray  # (n-1, N, 3, 4)
    count: np.ndarray  # (n-1, N)
    quadratic: np.ndarray  # (n-1, N) bool

    def __len__(self):
        return self.count.shape[0]

    def connection(self, k: int, j: int) -> Connection:
        c = int(self.count[k, j])
        return Connection(self.durations[k, j, :c].copy(), self.coeffs[k, j, :c].copy(),
                          "quadratic" if self.quadratic[k, j] else "ramp")

    def __getitem__(self, k: int) -> list[Connection]:
        return [self.connection(k, j) for j in range(self.count.shape[1])]


def build_connections(pairs: PairSet, timing: Timing, vlim, alim) -> ConnectionTable:
    """The connection profiles (:func:`planner.connection.profile` for every connection,
    in a compiled kernel; the rare ones that need profile's root-finding fallback are
    computed by profile itself); limits (N,) or per connection (n-1, N)."""
    n, N = pairs.dA.shape
    vlim, alim = connection_limits(vlim, alim, n, N)
    f = np.ascontiguousarray
    T = f(timing.conn_durations, float)
    ends = [f(a) for a in (pairs.p_end[:-1], pairs.v_end[:-1], pairs.p_start[1:], pairs.v_start[1:])]
    durs, coeffs = np.zeros((n - 1, N, 3)), np.zeros((n - 1, N, 4 * 3)).reshape(n - 1, N, 3, 4)
    count, kind = profiles_kernel(T, *ends, f(vlim, float), f(alim, float), durs, coeffs)
    for k, j in zip(*np.nonzero(kind < 0)):
        c = profile(T[k, j], *_ends(pairs, k, j), vlim[k, j], alim[k, j])
        m = len(c.durations)
        durs[k, j, :m], coeffs[k, j, :m], count[k, j] = c.durations, c.coeffs, m
        kind[k, j] = 1 if c.kind == "quadratic" else 0
    return ConnectionTable(durs, coeffs, count, kind == 1)


def out_of_bounds(conns: ConnectionTable, lower, upper) -> list[tuple[int, int]]:
    """(stretch, joint) of every connection that leaves the position bounds."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    lo, hi = position_ranges_kernel(conns.durations, conns.coeffs, conns.count)
    tol = 1e-12 * (1.0 + np.abs(upper - lower))
    bad = (lo < lower - tol) | (hi > upper + tol)
    return [(int(k), int(j)) for k, j in zip(*np.nonzero(bad))]


def constrained_total(pairs: PairSet, vlim, alim) -> float:
    """``constrained(pairs, vlim, alim).total_time`` with the joints' limits (N,), computed
    by a compiled kernel (the search asks for it once per iteration)."""
    return _constrained_total(pairs.dA, pairs.dB, pairs.p_start, pairs.v_start, pairs.p_end, pairs.v_end,
                              np.asarray(vlim, float), np.asarray(alim, float))


@njit(cache=True)
def _constrained_total(dA, dB, ps, vs, pe, ve, V, A):
    # Each stretch's fixed point S_k is found on its own: in :func:`constrained` a stretch
    # that has stopped moving stays put, so the per-stretch loops take the same steps.
    n, N = dA.shape
    total = 0.0
    fixed = np.empty(N)
    cmin = np.empty(N)
    for k in range(n - 1):
        S = -np.inf
        for j in range(N):
            aft = dA[k, j] + dB[k, j] if k == 0 else dB[k, j]
            bef = dA[k + 1, j] + dB[k + 1, j] if k + 1 == n - 1 else dA[k + 1, j]
            fixed[j] = aft + bef
            cmin[j] = min_time1(pe[k, j], ve[k, j], ps[k + 1, j], vs[k + 1, j], V[j], A[j])
            S = max(S, fixed[j] + cmin[j])
        for _ in range(4 * N + 4):
            S_new = S
            for j in range(N):
                got = next_feasible1(S - fixed[j], pe[k, j], ve[k, j], ps[k + 1, j], vs[k + 1, j], V[j], A[j],
                                     cmin[j])
                S_new = max(S_new, fixed[j] + got)
            if S_new <= S:
                break
            S = S_new
        total = total + S
    return total
