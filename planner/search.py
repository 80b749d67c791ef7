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

from dataclasses import dataclass

import numpy as np

from .connection import min_time, next_feasible_vec
from .compensation import constrained
from .layout import ClampedSpline, knot_positions, knot_times
from .pairs import PairSet, build_pairs, stop_pairs

N_DIRECTIONS = 4  # (same, +), (same, -), (apart, +), (apart, -)
MAX_PHASES = 8
MAX_ROUNDS = 4


@dataclass
class SearchStats:
    phases: np.ndarray  # (N,) search phases per joint
    paths: np.ndarray  # (N,) searched paths per joint
    initial_total: np.ndarray  # (N,) each joint's own time with the initial fit
    final_total: np.ndarray  # (N,) after the search


class Fitter:
    """The layout of one problem: knot times, base knots, limits, one spline matrix."""

    def __init__(self, via, intervals, vlim, alim, jlim, lower, upper):
        self.via = np.asarray(via, float)
        self.n, self.N = self.via.shape
        self.t = knot_times(intervals)
        self.h = np.diff(self.t)
        self.spline = ClampedSpline(self.t)
        self.base = knot_positions(self.via)
        self.vlim, self.alim, self.jlim = (np.asarray(x, float) for x in (vlim, alim, jlim))
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        n = self.n
        self.left = 3 * np.arange(n)  # left outer knot of pair k (k >= 1)
        self.right = 3 * np.arange(n) + 2  # right outer knot of pair k (k <= n-2)
        self.stops = stop_pairs(self.via)

    def fit(self, o_same: np.ndarray, o_apart: np.ndarray, cols: np.ndarray) -> PairSet:
        """Pairs of the spline whose pair k has its outer knots shifted by the offsets.

        ``o_same``/``o_apart`` are (n, K), ``cols`` (K,) the joint of every column. Pairs
        that leave the position bounds are replaced by stop pairs.
        """
        th = self.base[:, cols].copy()
        th[self.left[1:]] += (o_same - o_apart)[1:]
        th[self.right[:-1]] += (o_same + o_apart)[:-1]
        lo, hi = self.lower[cols], self.upper[cols]
        th = np.clip(th, lo, hi)
        th[self.left[0]] = self.base[self.left[0], cols]
        _, coeffs = self.spline.fit(th)
        pairs, valid = build_pairs(coeffs, self.h, self.vlim[cols], self.alim[cols], self.jlim[cols], lo, hi)
        return pairs.select(~valid, self.stops.take_columns(cols))

    def connection_times(self, pairs: PairSet, cols) -> np.ndarray:
        """Shortest connection between consecutive pairs, (n-1, K)."""
        return min_time(pairs.p_end[:-1], pairs.v_end[:-1], pairs.p_start[1:], pairs.v_start[1:],
                        self.vlim[cols], self.alim[cols])

    def totals(self, pairs: PairSet, cols) -> np.ndarray:
        return pairs.duration.sum(axis=0) + self.connection_times(pairs, cols).sum(axis=0)


def _parts(ps: PairSet, n: int):
    """Time before and after the via-point of every pair (leading axis: pairs)."""
    before, after = ps.dA.copy(), ps.dB.copy()
    before[0], after[0] = 0.0, ps.dA[0] + ps.dB[0]
    before[n - 1], after[n - 1] = ps.dA[n - 1] + ps.dB[n - 1], 0.0
    return before, after


def _neighbour_terms(fitter: Fitter, cur: PairSet, cand: PairSet, C: int):
    """For C candidates (n, C, N): the shortest connection from the kept previous pair and
    to the kept next pair (0 where there is none), and the time before and after the
    via-point. Returns (cin, cout, before, after) and the candidates reshaped."""
    n, N = cur.dA.shape
    rc = PairSet(**{k: v.reshape((n, C, N) + v.shape[2:]) for k, v in vars(cand).items()})
    e = lambda x: x[:, None]  # noqa: E731
    cin = np.zeros((n, C, N))
    cout = np.zeros((n, C, N))
    V, A = fitter.vlim, fitter.alim
    cin[1:] = min_time(e(cur.p_end[:-1]), e(cur.v_end[:-1]), rc.p_start[1:], rc.v_start[1:], V, A)
    cout[:-1] = min_time(rc.p_end[:-1], rc.v_end[:-1], e(cur.p_start[1:]), e(cur.v_start[1:]), V, A)
    return (cin, cout) + _parts(rc, n), rc


def _top2_others(st: np.ndarray) -> np.ndarray:
    """For every column j, the row-wise maximum over the other columns."""
    N = st.shape[1]
    if N == 1:
        return np.zeros_like(st)
    order = np.argsort(st, axis=1)
    m1 = np.take_along_axis(st, order[:, -1:], axis=1)
    m2 = np.take_along_axis(st, order[:, -2:-1], axis=1)
    return np.where(np.arange(N)[None, :] == order[:, -1:], m2, m1)


def _accept(fitter: Fitter, cur: PairSet, cand: PairSet, C: int, active: np.ndarray, mode: str):
    """Replace kept pairs by better candidates, even pairs first, then odd ones (so that a
    pair's neighbours are fixed while it is judged).

    Unconstrained mode judges a pair by its joint's own time: connection before + pair +
    connection after. Constrained mode judges it by the synchronised time of the two
    stretches it belongs to, S_{k-1} + S_k, where S is the slowest joint's stretch and
    the joint's own stretch is taken at its next feasible duration (a fixed-duration
    connection can have a gap); there one joint per pair changes at a time (the one that
    gains most), repeated while anything improves, so the others' stretches stay fixed.
    Returns the new kept pairs and the chosen candidate index (n, N), -1 where kept.
    """
    n, N = cur.dA.shape
    choice = np.full((n, N), -1)
    V, A = fitter.vlim, fitter.alim
    Ck = C + 1  # the kept pair is judged as candidate C, in the same arrays
    sweeps = 1 if mode == "unconstrained" else N
    zero = np.zeros((1, N))
    has_prev = (np.arange(n) > 0)[:, None, None]
    has_next = (np.arange(n) < n - 1)[:, None, None]
    for _ in range(sweeps):
        changed = False
        for parity in (0, 1):
            on_parity = (np.arange(n) % 2 == parity)[:, None]
            allc = _concat_columns([cand, cur])
            (kin, kout, kbef, kaft), rc = _neighbour_terms(fitter, cur, allc, Ck)
            if mode == "unconstrained":
                lk = kin + rc.duration + kout
            else:
                # stretch k of joint j = after(k) + connection k + before(k+1), kept pairs
                st = kaft[:-1, C] + kout[:-1, C] + kbef[1:, C]  # (n-1, N)
                oth = _top2_others(st)
                e = lambda x: x[:, None, :]  # noqa: E731
                prev_o, next_o = e(np.vstack([zero, oth])), e(np.vstack([oth, zero]))
                aprev = e(np.vstack([zero, kaft[:-1, C]]))
                bnext = e(np.vstack([kbef[1:, C], zero]))
                fp = aprev + kbef
                tp = next_feasible_vec(np.maximum(prev_o, fp + kin) - fp, e(np.vstack([zero, cur.p_end[:-1]])),
                                       e(np.vstack([zero, cur.v_end[:-1]])), rc.p_start, rc.v_start, V, A)
                fn = kaft + bnext
                tn = next_feasible_vec(np.maximum(next_o, fn + kout) - fn, rc.p_end, rc.v_end,
                                       e(np.vstack([cur.p_start[1:], zero])), e(np.vstack([cur.v_start[1:], zero])),
                                       V, A)
                lk = (np.where(has_prev, np.maximum(prev_o, fp + tp), 0.0)
                      + np.where(has_next, np.maximum(next_o, fn + tn), 0.0))
            lc = lk[:, C]
            best = np.argmin(lk[:, :C], axis=1)
            lbest = np.take_along_axis(lk, best[:, None, :], axis=1)[:, 0, :]
            better = lbest < lc - 1e-12 * (1.0 + lc)
            if mode != "unconstrained":
                gain = np.where(active[None, :] & better, lc - lbest, -np.inf)
                jbest = np.argmax(gain, axis=1)
                better &= np.arange(N)[None, :] == jbest[:, None]
            better &= on_parity & active[None, :]
            if not better.any():
                continue
            changed = True
            colidx = best * N + np.arange(N)[None, :]
            picked = PairSet(**{k: np.take_along_axis(v, colidx if v.ndim == 2 else colidx[..., None], axis=1)
                                for k, v in vars(cand).items()})
            cur = cur.select(better, picked)
            choice = np.where(better, best, choice)
        if not changed:
            break
    return cur, choice


def synchronised_total(fitter: Fitter, pairs: PairSet) -> float:
    """Sum over stretches of the slowest joint's shortest stretch (gaps ignored)."""
    n = fitter.n
    bef, aft = _parts(pairs, n)
    conn = fitter.connection_times(pairs, np.arange(fitter.N))
    return float((aft[:-1] + conn + bef[1:]).max(axis=1).sum())


def run_search(fitter: Fitter, enabled: bool, theta_div: float, tol: float, mode: str = "constrained"):
    """Initial fit, then (when enabled) the phased search. Returns the kept pairs (n, N)
    and the per-joint statistics."""
    n, N = fitter.n, fitter.N
    cols = np.arange(N)
    zeros = np.zeros((n, N))
    kept = fitter.fit(zeros, zeros, cols)
    initial = fitter.totals(kept, cols)
    progress = initial.copy() if mode == "unconstrained" else \
        np.full(N, constrained(kept, fitter.vlim, fitter.alim).total_time)
    phases = np.zeros(N, int)
    paths = np.ones(N, int)  # the initial fit is the first path
    if not enabled or n < 2:
        return kept, SearchStats(phases, paths, initial, initial.copy())

    span = np.where(np.isfinite(fitter.upper - fitter.lower), fitter.upper - fitter.lower,
                    4.0 * np.ptp(fitter.via, axis=0) + theta_div)
    o_same, o_apart = zeros.copy(), zeros.copy()
    base_same, base_apart = o_same.copy(), o_apart.copy()
    step = np.full(N, float(theta_div))
    u = np.ones(N)
    active = np.ones(N, bool)
    total = progress.copy()
    phase_start = total.copy()
    signs = np.array([[1, 0], [-1, 0], [0, 1], [0, -1]], float)  # (same, apart) per direction
    C = N_DIRECTIONS + 1
    allcols = np.tile(cols, N_DIRECTIONS)
    stops = fitter.stops
    rounds, round_start = 1, float(total.max())
    for _ in range(100000):
        if not active.any():
            # A new round from theta_div while the previous one still gained (the
            # accepted pairs changed the neighbourhood every pair is judged in).
            if rounds >= MAX_ROUNDS or round_start - float(total.max()) < tol:
                break
            rounds, round_start = rounds + 1, float(total.max())
            active[:] = True
            step[:], u[:] = theta_div, 1
            base_same, base_apart = o_same.copy(), o_apart.copy()
            phase_start = total.copy()
        d = (u * step)[None, :]
        cs = np.concatenate([base_same + s[0] * d for s in signs], axis=1)
        ca = np.concatenate([base_apart + s[1] * d for s in signs], axis=1)
        fitted = fitter.fit(cs, ca, allcols)
        cand = _concat_columns([fitted, stops])
        kept, choice = _accept(fitter, kept, cand, C, active, mode)
        chosen_fit = (choice >= 0) & (choice < N_DIRECTIONS)
        ci = np.clip(choice, 0, N_DIRECTIONS - 1)
        o_same = np.where(chosen_fit, base_same + signs[ci, 0] * d, o_same)
        o_apart = np.where(chosen_fit, base_apart + signs[ci, 1] * d, o_apart)
        paths[active] += N_DIRECTIONS
        new_total = fitter.totals(kept, cols) if mode == "unconstrained" else \
            np.full(N, constrained(kept, fitter.vlim, fitter.alim).total_time)
        exchanged = (choice >= 0).any(axis=0) & active
        total = np.where(active, new_total, total)
        u = np.where(exchanged, u + 1, u)
        end_phase = active & (~exchanged | (u * step > span))
        for j in np.flatnonzero(end_phase):
            phases[j] += 1
            gain = phase_start[j] - total[j]
            if (phases[j] >= 2 and gain < tol) or phases[j] >= MAX_PHASES:
                active[j] = False
                continue
            step[j] /= 10.0
            u[j] = 1
            base_same[:, j], base_apart[:, j] = o_same[:, j], o_apart[:, j]
            phase_start[j] = total[j]
    return kept, SearchStats(phases, paths, initial, fitter.totals(kept, cols))


def _concat_columns(sets: list[PairSet]) -> PairSet:
    return PairSet(**{k: np.concatenate([vars(s)[k] for s in sets], axis=1) for k in vars(sets[0])})
