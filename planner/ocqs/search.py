"""Section III.6: the search over the outer knots of every pair.

New trajectories are made by shifting the outer knots of the pairs (never the via-points),
refitting the one global spline (III.1), contracting and scaling (III.2-III.3); a pair of
the new fit replaces the kept one when it shortens the trajectory. Phases use the steps
theta_div, theta_div/10, theta_div/100 ... and stop once a phase improves the joint's
total by less than ``tol``.

Departures from the report, with reasons in docs/ALGORITHM.md ("The search"):
- each end-point is varied on its own: a new trajectory shifts both outer knots of every
  pair in the same direction (+-u*step) or in opposite directions (+-u*step apart), so
  four searched paths per increment u; each pair keeps its own accepted offset, and a new
  phase starts from it (the report's "start position theta_add^{u_i}");
- the acceptance test (eqs. 42-45) uses the exact connection times on both sides of the
  pair with the kept neighbours (connection before + pair + connection after), so the
  joint's total never increases; pairs are updated even-then-odd so that neighbours are
  fixed while a pair is judged;
- the stop pair (at rest on the via-point) is always a candidate.

All joints are searched at once (columns of one spline solve) with their own phases.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..compiled import njit
from ..connections.c1 import _constrained_total, constrained_total, min_time, min_time_scalar, next_feasible_scalar
from ..tolerances import bounds_tolerance
from .layout import ClampedSpline, _solve_kernel, knot_positions, knot_times
from .pairs import EXPONENTS, PairSet, build_pair_rows, pair_coeffs, pair_rows_kernel, stop_pairs

N_DIRECTIONS = 4  # (same, +), (same, -), (apart, +), (apart, -)
MAX_PHASES = 8
MAX_ROUNDS = 4
PATIENCE = 3


@dataclass
class SearchStats:
    phases: np.ndarray  # (N,) search phases per joint
    paths: np.ndarray  # (N,) searched paths per joint
    initial_total: np.ndarray  # (N,) each joint's own time with the initial fit
    final_total: np.ndarray  # (N,) after the search


class Fitter:
    """The layout of one problem: knot times, base knots, limits, one spline matrix."""

    def __init__(self, via, intervals, vlim, alim, jlim, lower, upper, start=None, end=None):
        self.via = np.asarray(via, float)
        self.n, self.N = self.via.shape
        self.t = knot_times(intervals)
        self.h = np.diff(self.t)
        self.spline = ClampedSpline(self.t)
        self.base = knot_positions(self.via)
        self.vlim, self.alim, self.jlim = (np.asarray(x, float) for x in (vlim, alim, jlim))
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.bounds_tol = bounds_tolerance(self.via, self.lower, self.upper)  # within the verifier's
        n = self.n
        self.left = 3 * np.arange(n)  # left outer knot of pair k (k >= 1)
        self.right = 3 * np.arange(n) + 2  # right outer knot of pair k (k <= n-2)
        # A moving start or end: the first or last pair is the boundary state (no duration),
        # for the joints whose state is not rest; the others keep the fitted pairs.
        self.start, self.end = start, end
        self.stops = stop_pairs(self.via, start, end)
        self.moving = np.zeros((self.n, self.N), bool)
        for row, state in ((0, start), (self.n - 1, end)):
            if state is not None:
                self.moving[row] = (np.asarray(state[0]) != 0) | (np.asarray(state[1]) != 0)
        st = self.stops
        self.stop6 = np.stack([st.dA, st.dB, st.p_start, st.v_start, st.p_end, st.v_end])

    def fit(self, o_same: np.ndarray, o_apart: np.ndarray, cols: np.ndarray, rows=None, need=None) -> PairSet:
        """Pairs of the spline whose pair k has its outer knots shifted by the offsets.

        ``o_same``/``o_apart`` are (n, K), ``cols`` (K,) the joint of every column; only
        the pairs in ``rows`` are contracted and scaled (all by default), and with ``need``
        (len(rows), K) only those entries. Pairs that leave the position bounds are
        replaced by stop pairs (in the kernel of build_pairs).
        """
        lo, hi = self.lower[cols], self.upper[cols]
        th = _shifted_knots(self.base, np.asarray(cols, np.int64), np.ascontiguousarray(o_same, float),
                            np.ascontiguousarray(o_apart, float), lo, hi)
        th, M = self.spline.solve(th, overwrite=True, ends=self._spline_ends(cols))
        rows = np.arange(self.n) if rows is None else np.asarray(rows, np.int64)
        pc = pair_coeffs(th, M, self.h, rows)
        pairs, _ = build_pair_rows(pc, self.h, rows, self.n, self.vlim[cols], self.alim[cols], self.jlim[cols], lo,
                                   hi, self.via[:, cols], need, self.bounds_tol[cols])
        moving = self.moving[rows][:, cols]
        if moving.any():
            st = self.stops
            boundary = PairSet(*(getattr(st, f.name)[rows][:, cols] for f in fields(PairSet)))
            pairs = pairs.select(moving, boundary)
        return pairs

    def _spline_ends(self, cols):
        """The layout spline's end conditions for the columns ``cols``: a moving start or
        end clamps the spline to its state (Appendix A presets them; rest is the report's
        special case), so the pairs after a moving start lie along its motion."""
        if not self.moving.any():
            return None
        z = np.zeros(len(cols))
        out = []
        for state in (self.start, self.end):
            for x in (state if state is not None else (None, None)):
                out.append(z if x is None else np.ascontiguousarray(np.asarray(x, float)[cols]))
        return tuple(out)

    def connection_times(self, pairs: PairSet, cols) -> np.ndarray:
        """Shortest connection between consecutive pairs, (n-1, K)."""
        return min_time(pairs.p_end[:-1], pairs.v_end[:-1], pairs.p_start[1:], pairs.v_start[1:],
                        self.vlim[cols], self.alim[cols])

    def totals(self, pairs: PairSet, cols) -> np.ndarray:
        return pairs.duration.sum(axis=0) + self.connection_times(pairs, cols).sum(axis=0)


def run_search(fitter: Fitter, enabled: bool, theta_div: float, tol: float, mode: str = "constrained"):
    """Initial fit, then (when enabled) the phased search (:func:`_search_kernel`, compiled).
    Returns the kept pairs (n, N) and the per-joint statistics."""
    n, N = fitter.n, fitter.N
    cols = np.arange(N)
    zeros = np.zeros((n, N))
    kept = fitter.fit(zeros, zeros, cols)  # fresh arrays: the search updates them in place
    initial = fitter.totals(kept, cols)
    progress = initial.copy() if mode == "unconstrained" else \
        np.full(N, constrained_total(kept, fitter.vlim, fitter.alim))
    phases = np.zeros(N, np.int64)
    paths = np.ones(N, np.int64)  # the initial fit is the first path
    if not enabled or n < 2:
        return kept, SearchStats(phases, paths, initial, initial.copy())

    # The first phase may go as far as the joint's range (the report): the span of its bounds,
    # but never further than four times its range of motion plus a step, so that bounds the
    # motion never comes near plan like no bounds (+-1e9 had planned 28 % slower than none).
    reach = 4.0 * np.ptp(fitter.via, axis=0) + theta_div
    span = np.minimum(np.where(np.isfinite(fitter.upper - fitter.lower), fitter.upper - fitter.lower, np.inf), reach)
    theta_div = np.broadcast_to(np.asarray(theta_div, float), (N,)).copy()  # one step per joint
    ends = fitter._spline_ends(cols)
    ends = (zeros[0],) * 4 if ends is None else ends
    spline = fitter.spline
    _search_kernel(*(getattr(kept, f.name) for f in fields(PairSet)),
                   *(getattr(fitter.stops, f.name) for f in fields(PairSet)), fitter.moving, fitter.base, spline.h,
                   spline._ends, *spline._lu, *ends, fitter.vlim, fitter.alim, fitter.jlim, fitter.lower,
                   fitter.upper, fitter.via, fitter.bounds_tol, theta_div, span, float(tol), progress,
                   mode != "unconstrained", phases, paths, EXPONENTS)
    return kept, SearchStats(phases, paths, initial, fitter.totals(kept, cols))


@njit(cache=True)
def _search_kernel(cA, dA, cB, dB, ps, vs, pe, ve, pmin, pmax, vanished, stop,
                   s_cA, s_dA, s_cB, s_dB, s_ps, s_vs, s_pe, s_ve, s_pmin, s_pmax, s_vanished, s_stop,
                   moving, base, h, ends6, swap, fact, dd, du, dl, v0, a0, v1, a1, vlim, alim, jlim, lower, upper,
                   via, ptol, theta_div, span, tol, progress, constrained, phases, paths, exponents):
    """The phased search of section III.6 on the kept pairs (``cA`` ... ``stop``, the fields
    of a PairSet (n, N), updated in place); ``s_...`` are the stop pairs (with a moving
    end's state in its row, ``moving`` where it is kept), the next arguments the Fitter's
    layout, spline factors, spline end states, limits and bounds; ``progress`` the initial
    totals. ``phases`` and ``paths`` are counted in place.

    Every iteration shifts the outer knots of every live pair of every active joint in the
    four directions (same +-, apart +-) by u * step, refits the spline as
    :meth:`Fitter.fit` does (the shifted knots, the spline solve, the pairs' contraction and
    scaling, a moving end's pair kept), and :func:`_accept_kernel` judges the candidates and
    the stop pair. A pair no candidate improved for PATIENCE iterations rests until the next
    phase; a joint's phase ends when no pair was exchanged or u passed its range (eq. 47),
    its search when a phase after the first gains less than ``tol`` (or after MAX_PHASES);
    a new round starts from theta_div while the previous one gained at least ``tol``
    (MAX_ROUNDS at most)."""
    n, N = dA.shape
    C = N_DIRECTIONS + 1
    signs = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])  # (same, apart) per direction
    o_same, o_apart = np.zeros((n, N)), np.zeros((n, N))
    base_same, base_apart = o_same.copy(), o_apart.copy()
    step = theta_div.copy()
    u = np.ones(N)
    active = np.ones(N, np.bool_)
    live = np.ones((n, N), np.bool_)
    idle = np.zeros((n, N), np.int64)
    total = progress.copy()
    phase_start = total.copy()
    stop6 = np.empty((6, n, N))
    stop6[0], stop6[1], stop6[2], stop6[3], stop6[4], stop6[5] = s_dA, s_dB, s_ps, s_vs, s_pe, s_ve
    any_moving = moving.any()
    rounds, round_start = 1, total.max()
    for _ in range(100000):
        if not active.any():
            # A new round from theta_div while the previous one still gained (the
            # accepted pairs changed the neighbourhood every pair is judged in).
            if rounds >= MAX_ROUNDS or round_start - total.max() < tol:
                break
            rounds, round_start = rounds + 1, total.max()
            active[:] = True
            step[:] = theta_div
            u[:] = 1.0
            live[:] = True
            idle[:] = 0
            base_same, base_apart = o_same.copy(), o_apart.copy()
            phase_start = total.copy()
        d = u * step
        # the pairs with a live entry of an active joint, and the columns of the active
        # joints' candidates (candidate c of joint j in column c * N + j)
        rowmask = np.zeros(n, np.bool_)
        for k in range(n):
            for j in range(N):
                if live[k, j] and active[j]:
                    rowmask[k] = True
        rows = np.flatnonzero(rowmask)
        R = rows.shape[0]
        fcols = np.flatnonzero(np.array([active[x % N] for x in range(N_DIRECTIONS * N)]))
        Kc = fcols.shape[0]
        cols = fcols % N
        o_s, o_a = np.empty((n, Kc)), np.empty((n, Kc))
        need = np.empty((R, Kc), np.bool_)
        lo, hi, cV, cAl, cJ, ct = np.empty(Kc), np.empty(Kc), np.empty(Kc), np.empty(Kc), np.empty(Kc), np.empty(Kc)
        e0, e1, e2, e3 = np.empty(Kc), np.empty(Kc), np.empty(Kc), np.empty(Kc)
        cvia = np.empty((n, Kc))
        for i in range(Kc):
            c, j = fcols[i] // N, cols[i]
            lo[i], hi[i], cV[i], cAl[i], cJ[i], ct[i] = lower[j], upper[j], vlim[j], alim[j], jlim[j], ptol[j]
            e0[i], e1[i], e2[i], e3[i] = v0[j], a0[j], v1[j], a1[j]
            for k in range(n):
                o_s[k, i] = base_same[k, j] + signs[c, 0] * d[j]
                o_a[k, i] = base_apart[k, j] + signs[c, 1] * d[j]
                cvia[k, i] = via[k, j]
            for r in range(R):
                need[r, i] = live[rows[r], j]
        # the fit (Fitter.fit)
        th = _shifted_knots(base, cols, o_s, o_a, lo, hi)
        M = _solve_kernel(th, h, ends6, swap, fact, dd, du, dl, e0, e1, e2, e3)
        pc = pair_coeffs(th, M, h, rows)
        f_cA, f_dA, f_cB, f_dB, f_ps, f_vs, f_pe, f_ve, f_pmin, f_pmax, f_van, f_stop, _ = pair_rows_kernel(
            pc, h, rows, n, cV, cAl, cJ, lo, hi, ct, cvia, True, need, exponents)
        if any_moving:  # a moving start's or end's pair is its state
            for r in range(R):
                k = rows[r]
                for i in range(Kc):
                    j = cols[i]
                    if moving[k, j]:
                        f_cA[r, i], f_dA[r, i], f_cB[r, i], f_dB[r, i] = s_cA[k, j], s_dA[k, j], s_cB[k, j], s_dB[k, j]
                        f_ps[r, i], f_vs[r, i], f_pe[r, i], f_ve[r, i] = s_ps[k, j], s_vs[k, j], s_pe[k, j], s_ve[k, j]
                        f_pmin[r, i], f_pmax[r, i] = s_pmin[k, j], s_pmax[k, j]
                        f_van[r, i], f_stop[r, i] = s_vanished[k, j], s_stop[k, j]
        # the judgement: the candidates, then the stop pair (candidate C - 1), kept pair C
        where = np.full(n, -1, np.int64)
        for r in range(R):
            where[rows[r]] = r
        cand = np.zeros((6, R, C * N))
        for r in range(R):
            for i in range(Kc):
                x = fcols[i]
                cand[0, r, x], cand[1, r, x], cand[2, r, x] = f_dA[r, i], f_dB[r, i], f_ps[r, i]
                cand[3, r, x], cand[4, r, x], cand[5, r, x] = f_vs[r, i], f_pe[r, i], f_ve[r, i]
            for f in range(6):
                for j in range(N):
                    cand[f, r, (C - 1) * N + j] = stop6[f, rows[r], j]
        choice, improvable = _accept_kernel(dA, dB, ps, vs, pe, ve, cand, where, rows, C, active, live, vlim, alim,
                                            constrained)
        pos = np.full(C * N, -1, np.int64)
        for i in range(Kc):
            pos[fcols[i]] = i
        for k in range(n):
            for j in range(N):
                c = choice[k, j]
                if c >= 0 and c < C - 1:  # (the kernel took the durations and end states)
                    r, i = where[k], pos[c * N + j]
                    cA[k, j], cB[k, j] = f_cA[r, i], f_cB[r, i]
                    pmin[k, j], pmax[k, j], vanished[k, j], stop[k, j] = f_pmin[r, i], f_pmax[r, i], f_van[r, i], \
                        f_stop[r, i]
                elif c == C - 1:
                    cA[k, j], cB[k, j] = s_cA[k, j], s_cB[k, j]
                    pmin[k, j], pmax[k, j], vanished[k, j], stop[k, j] = s_pmin[k, j], s_pmax[k, j], \
                        s_vanished[k, j], s_stop[k, j]
        # the phases
        for k in range(n):
            for j in range(N):
                idle[k, j] = 0 if improvable[k, j] else idle[k, j] + 1
                live[k, j] = live[k, j] and idle[k, j] < PATIENCE
                c = choice[k, j]
                if c >= 0 and c < N_DIRECTIONS:
                    o_same[k, j] = base_same[k, j] + signs[c, 0] * d[j]
                    o_apart[k, j] = base_apart[k, j] + signs[c, 1] * d[j]
        synced = _constrained_total(dA, dB, ps, vs, pe, ve, vlim, alim) if constrained else 0.0
        for j in range(N):
            if not active[j]:
                continue
            paths[j] += N_DIRECTIONS
            exchanged, alive = False, False
            for k in range(n):
                exchanged = exchanged or choice[k, j] >= 0
                alive = alive or live[k, j]
            exchanged = exchanged and alive
            if constrained:
                total[j] = synced
            else:  # the joint's own time: its pairs, then its connections (Fitter.totals)
                durs, conns = np.empty(n), np.empty(n - 1)
                for k in range(n):
                    durs[k] = dA[k, j] + dB[k, j]
                for k in range(n - 1):
                    conns[k] = min_time_scalar(pe[k, j], ve[k, j], ps[k + 1, j], vs[k + 1, j], vlim[j], alim[j])
                total[j] = _axis0_sum(durs, N) + _axis0_sum(conns, N)
            if exchanged:
                u[j] += 1.0
            # The first phase of a round may go as far as the joint's range; a later phase
            # refines between two increments of the one before (eq. 47), so 10 steps of it.
            u_max = span[j] / step[j] if step[j] >= theta_div[j] else 10.0
            if exchanged and not u[j] > u_max:
                continue
            phases[j] += 1
            gain = phase_start[j] - total[j]
            if (phases[j] >= 2 and gain < tol) or phases[j] >= MAX_PHASES:
                active[j] = False
                continue
            step[j] /= 10.0
            u[j] = 1.0
            for k in range(n):
                live[k, j] = True
                idle[k, j] = 0
                base_same[k, j], base_apart[k, j] = o_same[k, j], o_apart[k, j]
            phase_start[j] = total[j]


@njit(cache=True)
def _axis0_sum(x, N):
    """A column x of an (len(x), N) array summed as numpy's sum(axis=0) sums it: in order
    when N > 1 (the rows are added one by one), pairwise for a single column (numpy then
    reduces along the contiguous axis: :func:`_pairwise_sum`)."""
    if N == 1:
        return _pairwise_sum(x, 0, x.shape[0])
    r = 0.0
    for v in x:
        r += v
    return r


@njit(cache=True)
def _pairwise_sum(a, lo, n):
    """numpy's pairwise summation of a[lo:lo + n] (its pairwise_sum for doubles): a block
    of up to 128 as :func:`_pairwise_block`, a longer run as the sum of its two halves
    (the first a multiple of 8), each summed so. Without recursion (numba's cache cannot
    load a recursive function): the halves are walked depth first on a stack."""
    if n <= 128:
        return _pairwise_block(a, lo, n)
    los, ns, stage, left = np.empty(64, np.int64), np.empty(64, np.int64), np.zeros(64, np.int64), np.empty(64)
    top, los[0], ns[0] = 0, lo, n
    while True:
        if ns[top] > 128:  # split: the left half first (stage 1: its sum pending)
            h = ns[top] // 2
            h -= h % 8
            stage[top] = 1
            top += 1
            los[top], ns[top], stage[top] = los[top - 1], h, 0
            continue
        r = _pairwise_block(a, los[top], ns[top])
        top -= 1
        while top >= 0 and stage[top] == 2:  # a right half done: its run is left + right
            r = left[top] + r
            top -= 1
        if top < 0:
            return r
        # a left half done: keep it, then the right half
        h = ns[top] // 2
        h -= h % 8
        left[top], stage[top] = r, 2
        top += 1
        los[top], ns[top], stage[top] = los[top - 1] + h, ns[top - 1] - h, 0


@njit(cache=True)
def _pairwise_block(a, lo, n):
    """numpy's pairwise_sum for n <= 128 terms: fewer than 8 in order from 0, else 8
    interleaved partial sums, added pairwise, then the rest in order."""
    if n < 8:
        r = 0.0
        for i in range(lo, lo + n):
            r += a[i]
        return r
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    m = n - n % 8
    for i in range(lo + 8, lo + m, 8):
        r0, r1, r2, r3 = r0 + a[i], r1 + a[i + 1], r2 + a[i + 2], r3 + a[i + 3]
        r4, r5, r6, r7 = r4 + a[i + 4], r5 + a[i + 5], r6 + a[i + 6], r7 + a[i + 7]
    r = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for i in range(lo + m, lo + n):
        r += a[i]
    return r


@njit(cache=True)
def _shifted_knots(base, cols, o_same, o_apart, lo, hi):
    """The knots of the fit of :meth:`Fitter.fit`, (m, K): the base knots of the columns'
    joints, pair k's left outer knot (3k, k >= 1) moved by o_same - o_apart and its right
    one (3k+2, k <= n-2) by o_same + o_apart, clipped to the bounds (as np.clip), the first
    knot kept."""
    n, K = o_same.shape
    m = base.shape[0]
    th = np.empty((m, K))
    for i in range(m):
        k, r = i // 3, i % 3
        for j in range(K):
            x = base[i, cols[j]]
            if r == 0 and k >= 1:
                x = x + (o_same[k, j] - o_apart[k, j])
            elif r == 2 and k <= n - 2:
                x = x + (o_same[k, j] + o_apart[k, j])
            if not np.isnan(x):  # numpy's clip: min(max(x, lo), hi), NaN kept
                x = x if x > lo[j] else lo[j]
                x = x if x < hi[j] else hi[j]
            th[i, j] = x if i > 0 else base[0, cols[j]]
    return th


@njit(cache=True, inline="always")
def _others_max(st, k, j, N):
    """The largest stretch of row k over the joints other than j (0 for one joint)."""
    m = 0.0
    first = True
    for i in range(N):
        if i != j and (first or st[k, i] > m):
            m, first = st[k, i], False
    return m


@njit(cache=True)
def _accept_kernel(dA, dB, ps, vs, pe, ve, cand, where, rows, C, active, live, V, A, constrained):
    """The decisions of one iteration of :func:`_search_kernel` (one connection at a time).

    ``dA, dB, ps, vs, pe, ve`` (n, N): durations and end states of the kept pairs, updated
    in place; ``cand`` (6, len(rows), C*N): the same of the candidates (candidate c of
    joint j in column c*N + j). Returns the chosen candidate (n, N), -1 where kept, and the
    improvable mask.

    Only the joints that can take a candidate (active, pair live) are judged. A pair's
    judgement depends on the kept pairs k-1, k, k+1 only (its connections and the two
    stretches it belongs to), so a pass re-judges it only if one of them changed since its
    last judgement; otherwise it would come to the same values, and those did not change
    the pair then.
    """
    n, N = dA.shape
    choice = np.full((n, N), -1, np.int64)
    improvable = np.zeros((n, N), np.bool_)
    Ck = C + 1
    lk = np.empty((n, Ck, N))
    own = np.zeros((n, Ck, N))  # the joint's own time of the two stretches (the tie-break)
    st = np.empty((max(n - 1, 1), N))
    bef = np.empty((n, N))
    aft = np.empty((n, N))
    sweeps = 2 if constrained else 1
    judged = np.full(n, -1, np.int64)  # pass of a pair's last judgement
    changed_in = np.full(n, -1, np.int64)  # pass in which a pair last changed
    npass = -1
    for _ in range(sweeps):
        changed = False
        for parity in range(2):
            npass += 1
            if constrained:
                # The stretches of the kept pairs: all of them at the start, then only
                # those next to a pair that changed in the pass before (same values).
                for k in range(n):
                    if npass == 0 or changed_in[k] == npass - 1:
                        for j in range(N):
                            kd = dA[k, j] + dB[k, j]
                            bef[k, j] = 0.0 if k == 0 else (kd if k == n - 1 else dA[k, j])
                            aft[k, j] = kd if k == 0 else (0.0 if k == n - 1 else dB[k, j])
                for k in range(n - 1):
                    if npass == 0 or changed_in[k] == npass - 1 or changed_in[k + 1] == npass - 1:
                        for j in range(N):
                            conn = min_time_scalar(pe[k, j], ve[k, j], ps[k + 1, j], vs[k + 1, j], V[j], A[j])
                            st[k, j] = aft[k, j] + conn + bef[k + 1, j]
            any_better = False
            for k in rows:
                if k % 2 != parity:
                    continue
                r = where[k]
                kp, kn = max(k - 1, 0), min(k + 1, n - 1)
                if judged[k] >= 0 and changed_in[kp] < judged[k] and changed_in[k] < judged[k] \
                        and changed_in[kn] < judged[k]:
                    continue
                judged[k] = npass
                for j in range(N):
                    if not (active[j] and live[k, j]):
                        continue
                    prev_o = _others_max(st, k - 1, j, N) if constrained and k > 0 else 0.0
                    next_o = _others_max(st, k, j, N) if constrained and k < n - 1 else 0.0
                    for c in range(Ck):
                        if c < C:
                            x = c * N + j
                            cdA, cdB = cand[0, r, x], cand[1, r, x]
                            cps, cvs, cpe, cve = cand[2, r, x], cand[3, r, x], cand[4, r, x], cand[5, r, x]
                        else:
                            cdA, cdB, cps, cvs, cpe, cve = dA[k, j], dB[k, j], ps[k, j], vs[k, j], pe[k, j], ve[k, j]
                        dur = cdA + cdB
                        total = 0.0
                        if not constrained:
                            if k > 0:
                                total = min_time_scalar(pe[kp, j], ve[kp, j], cps, cvs, V[j], A[j])
                            total = total + dur
                            if k < n - 1:
                                total = total + min_time_scalar(cpe, cve, ps[kn, j], vs[kn, j], V[j], A[j])
                        else:
                            kbef = 0.0 if k == 0 else (dur if k == n - 1 else cdA)
                            kaft = dur if k == 0 else (0.0 if k == n - 1 else cdB)
                            if k > 0:
                                kin = min_time_scalar(pe[kp, j], ve[kp, j], cps, cvs, V[j], A[j])
                                fp = aft[kp, j] + kbef
                                tp = next_feasible_scalar(max(prev_o, fp + kin) - fp, pe[kp, j], ve[kp, j], cps, cvs,
                                                    V[j], A[j], kin)
                                total = max(prev_o, fp + tp)
                                own[k, c, j] = fp + kin
                            if k < n - 1:
                                kout = min_time_scalar(cpe, cve, ps[kn, j], vs[kn, j], V[j], A[j])
                                fn = kaft + bef[kn, j]
                                tn = next_feasible_scalar(max(next_o, fn + kout) - fn, cpe, cve, ps[kn, j], vs[kn, j],
                                                    V[j], A[j], kout)
                                total = total + max(next_o, fn + tn)
                                own[k, c, j] += fn + kout
                        lk[k, c, j] = total
            # decide (after all pairs of this parity are judged with the same neighbours)
            for k in rows:
                if k % 2 != parity or judged[k] != npass:
                    continue
                bj, bgain, bown, bbest = -1, -np.inf, -np.inf, 0
                for j in range(N):
                    if not (active[j] and live[k, j]):
                        continue
                    lc = lk[k, C, j]
                    tie = 1e-12 * (1.0 + lc)
                    best, lbest = 0, lk[k, 0, j]
                    for c in range(1, C):
                        if lk[k, c, j] < lbest - tie or (constrained and lk[k, c, j] <= lbest + tie
                                                         and own[k, c, j] < own[k, best, j]):
                            best, lbest = c, lk[k, c, j]
                    better = lbest < lc - tie
                    # Constrained: a candidate that keeps the synchronised time and shortens
                    # the joint's own stretches is taken too, so that joints tied as the
                    # slowest can improve one after the other (otherwise neither can).
                    even = constrained and not better and lbest <= lc + tie and \
                        own[k, best, j] < own[k, C, j] - 1e-9 * (1.0 + own[k, C, j])
                    if better or even:
                        improvable[k, j] = True
                        if not constrained:
                            _take(dA, dB, ps, vs, pe, ve, cand, where[k], k, j, best, N)
                            changed_in[k] = npass
                            choice[k, j] = best
                            any_better = True
                        else:
                            g, go = (lc - lbest, 0.0) if better else (0.0, own[k, C, j] - own[k, best, j])
                            if g > bgain or (g == bgain and go > bown):
                                bj, bgain, bown, bbest = j, g, go, best
                if constrained and bj >= 0:
                    _take(dA, dB, ps, vs, pe, ve, cand, where[k], k, bj, bbest, N)
                    changed_in[k] = npass
                    choice[k, bj] = bbest
                    any_better = True
            changed = changed or any_better
        if not changed:
            break
    return choice, improvable


@njit(cache=True, inline="always")
def _take(dA, dB, ps, vs, pe, ve, cand, r, k, j, c, N):
    x = c * N + j
    dA[k, j], dB[k, j], ps[k, j] = cand[0, r, x], cand[1, r, x], cand[2, r, x]
    vs[k, j], pe[k, j], ve[k, j] = cand[3, r, x], cand[4, r, x], cand[5, r, x]
