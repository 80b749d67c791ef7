"""Pair selection for ``continuity: "C2"`` (beyond the report).

The search of section III.6 judges pairs by the time of their acceleration-limited
connections. With jerk-limited connections the best pairs differ: a pair that enters and
leaves at full acceleration costs a jerk ramp on both sides. So in C2 mode the pairs are
chosen again, pair by pair and joint by joint, among a few candidates (the pair the search
kept, the pair of the first fit, the stop pair, both slowed by 1.5, 2 and 3, and "flying"
pairs that pass their via-point at a third or two thirds of V with zero acceleration),
by the synchronised time of the two stretches the pair belongs to with Ruckig's
connections, the joint's own at its next feasible duration (the same measure as the constrained search, eqs. 42-45 replaced as in
docs/ALGORITHM.md), in unconstrained mode by the joint's own time. Sweeps repeat while a
sweep gains.
"""

from __future__ import annotations

import numpy as np

from .. import poly
from ..connections.c2 import min_time, profile
from ..connections.table import NoConnection
from .pairs import PairSet

SLOWDOWNS = (1.5, 2.0, 3.0)
FLYING = (1.0 / 3.0, 2.0 / 3.0)  # fractions of V (chosen on random problems, not the report's case)
MAX_SWEEPS = 10


def _slowed(pairs: PairSet, K: float) -> PairSet:
    return PairSet(poly.time_scale(pairs.cA, K), pairs.dA * K, poly.time_scale(pairs.cB, K), pairs.dB * K,
                   pairs.p_start, pairs.v_start / K, pairs.p_end, pairs.v_end / K, pairs.pmin, pairs.pmax,
                   pairs.vanished, pairs.stop)


def flying_pairs(via: np.ndarray, vlim, fraction: float) -> PairSet:
    """Pairs whose both intervals vanished, passing their via-point at fraction * V in the
    direction of motion with zero acceleration (at rest at reversals and at both ends): the
    state a jerk-limited connection joins most easily."""
    via = np.asarray(via, float)
    n, N = via.shape
    s = np.zeros((n, N))
    if n > 2:
        before, after = np.sign(via[1:-1] - via[:-2]), np.sign(via[2:] - via[1:-1])
        s[1:-1] = np.where(before == after, after, 0.0)
    v = fraction * np.asarray(vlim, float)[None, :] * s
    c = np.zeros((n, N, 4))
    c[..., 0], c[..., 1] = via, v
    z = np.zeros((n, N))
    return PairSet(c, z, c.copy(), z.copy(), via.copy(), v, via.copy(), v.copy(), via.copy(), via.copy(),
                   np.full((n, N), 2), np.zeros((n, N), bool))


class _Pair:
    """One pair of one joint: its end states and its time before and after the via-point."""

    __slots__ = ("ps", "vs", "as_", "pe", "ve", "ae", "before", "after", "src", "idx")

    def __init__(self, ps: PairSet, k: int, j: int, n: int, src: int):
        self.ps, self.vs, self.pe, self.ve = ps.p_start[k, j], ps.v_start[k, j], ps.p_end[k, j], ps.v_end[k, j]
        self.as_ = float(poly.acceleration(ps.cA[k, j], 0.0))
        self.ae = float(poly.acceleration(ps.cB[k, j], ps.dB[k, j]))
        d = ps.dA[k, j] + ps.dB[k, j]
        self.before = 0.0 if k == 0 else (d if k == n - 1 else ps.dA[k, j])
        self.after = d if k == 0 else (0.0 if k == n - 1 else ps.dB[k, j])
        self.src, self.idx = src, (k, j)


def select_pairs(start: PairSet, candidates: list[PairSet], vlim, alim, jlim, mode: str,
                    extra: list[PairSet] = ()) -> PairSet:
    """Choose every (pair, joint) among ``candidates`` and their slowed copies and ``extra``
    (PairSets, (n, N) each), beginning with ``start``."""
    n, N = start.dA.shape
    sets = [start] + list(candidates) + [_slowed(c, K) for c in candidates for K in SLOWDOWNS] + list(extra)
    opts = [[[_Pair(s, k, j, n, i) for i, s in enumerate(sets)] for j in range(N)] for k in range(n)]
    cur = [[opts[k][j][0] for j in range(N)] for k in range(n)]

    def conn(a: _Pair, b: _Pair, j: int) -> float:
        try:
            return min_time(a.pe, a.ve, a.ae, b.ps, b.vs, b.as_, vlim[j], alim[j], jlim[j])
        except NoConnection:  # a state that cannot be braked within the limits
            return np.inf

    def stretch(k: int, j: int, a: _Pair, b: _Pair) -> float:
        return a.after + conn(a, b, j) + b.before

    def synced(k: int, j: int, a: _Pair, b: _Pair, others: float) -> float:
        """Stretch k's duration for all joints if joint j's pairs are a and b: at least the
        others' and joint j's shortest, and past any blocked interval of j's connection."""
        fixed = a.after + b.before
        t = conn(a, b, j)
        if not np.isfinite(t):
            return np.inf
        want = max(others, fixed + t) - fixed
        if want > t * (1 + 1e-12):
            try:
                want = profile(want, a.pe, a.ve, a.ae, b.ps, b.vs, b.as_, vlim[j], alim[j], jlim[j])[2]
            except NoConnection:  # Ruckig found no profile of that duration
                return np.inf
        return max(others, fixed + want)

    st = np.array([[stretch(k, j, cur[k][j], cur[k + 1][j]) for j in range(N)] for k in range(n - 1)])
    for _ in range(MAX_SWEEPS):
        gained = False
        for k in range(n):
            for j in range(N):
                def cost(c: _Pair) -> tuple[float, float | None, float | None]:
                    sp = stretch(k - 1, j, cur[k - 1][j], c) if k > 0 else None
                    sn = stretch(k, j, c, cur[k + 1][j]) if k < n - 1 else None
                    if mode == "unconstrained":
                        return (sp or 0.0) + (sn or 0.0), sp, sn
                    total = 0.0
                    if sp is not None:
                        total += synced(k - 1, j, cur[k - 1][j], c, np.delete(st[k - 1], j).max() if N > 1 else 0.0)
                    if sn is not None:
                        total += synced(k, j, c, cur[k + 1][j], np.delete(st[k], j).max() if N > 1 else 0.0)
                    return total, sp, sn

                base, _, _ = cost(cur[k][j])
                best = None
                for c in opts[k][j]:
                    if c is cur[k][j]:
                        continue
                    v, sp, sn = cost(c)
                    if np.isfinite(v) and v < base - 1e-9 * (1 + base) and (best is None or v < best[0]):
                        best = (v, c, sp, sn)
                if best is not None:
                    _, c, sp, sn = best
                    cur[k][j] = c
                    if sp is not None:
                        st[k - 1, j] = sp
                    if sn is not None:
                        st[k, j] = sn
                    gained = True
        if not gained:
            break
    src = np.array([[cur[k][j].src for j in range(N)] for k in range(n)])
    out = sets[0]
    for i in range(1, len(sets)):
        out = out.select(src == i, sets[i])
    return out
