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

from .connection import min_time, next_feasible_vec
from .compensation import constrained
from .layout import ClampedSpline, knot_positions, knot_times
from .pairs import PairSet, build_pairs, stop_pairs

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

    def fit(self, o_same: np.ndarray, o_apart: np.ndarray, cols: np.ndarray, rows=None) -> PairSet:
        """Pairs of the spline whose pair k has its outer knots shifted by the offsets.

        ``o_same``/``o_apart`` are (n, K), ``cols`` (K,) the joint of every column; only
        the pairs in ``rows`` are contracted and scaled (all by default). Pairs that leave
        the position bounds are replaced by stop pairs.
        """
        th = self.base[:, cols].copy()
        th[self.left[1:]] += (o_same - o_apart)[1:]
        th[self.right[:-1]] += (o_same + o_apart)[:-1]
        lo, hi = self.lower[cols], self.upper[cols]
        th = np.clip(th, lo, hi)
        th[self.left[0]] = self.base[self.left[0], cols]
        _, coeffs = self.spline.fit(th)
        pairs, valid = build_pairs(coeffs, self.h, self.vlim[cols], self.alim[cols], self.jlim[cols], lo, hi, rows)
        stops = self.stops.take_columns(cols)
        return pairs.select(~valid, stops if rows is None else stops.take_rows(rows))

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


def _top2_others(st: np.ndarray) -> np.ndarray:
    """For every column j, the row-wise maximum over the other columns."""
    N = st.shape[1]
    if N == 1:
        return np.zeros_like(st)
    order = np.argsort(st, axis=1)
    m1 = np.take_along_axis(st, order[:, -1:], axis=1)
    m2 = np.take_along_axis(st, order[:, -2:-1], axis=1)
    return np.where(np.arange(N)[None, :] == order[:, -1:], m2, m1)


def _accept(fitter: Fitter, cur: PairSet, cand: PairSet, C: int, active: np.ndarray, mode: str, live, rows):
    """Replace kept pairs by better candidates, even pairs first, then odd ones (so that a
    pair's neighbours are fixed while it is judged; only the pairs of one parity are
    evaluated at a time).

    Unconstrained mode judges a pair by its joint's own time: connection before + pair +
    connection after. Constrained mode judges it by the synchronised time of the two
    stretches it belongs to, S_{k-1} + S_k, where S is the slowest joint's stretch and
    the joint's own stretch is taken at its next feasible duration (a fixed-duration
    connection can have a gap); there one joint per pair changes at a time (the one that
    gains most), in two sweeps, so the others' stretches stay fixed while it is judged.
    The kept pair is judged as one more candidate (index C) in the same arrays; joints
    whose search has ended (``active`` False) keep their pairs.
    Returns the new kept pairs and the chosen candidate index (n, N), -1 where kept.
    """
    n, N = cur.dA.shape
    choice = np.full((n, N), -1)
    improvable = np.zeros((n, N), bool)
    where = np.full(n, -1)
    where[rows] = np.arange(len(rows))  # position of a pair in the candidate arrays
    V, A = fitter.vlim, fitter.alim
    Ck = C + 1
    names = [f.name for f in fields(PairSet)]
    kept = {k: getattr(cur, k).copy() for k in names}
    cnd = {k: getattr(cand, k) for k in names}
    sweeps = 1 if mode == "unconstrained" else 2
    for _ in range(sweeps):
        changed = False
        for parity in (0, 1):
            ks = rows[rows % 2 == parity]
            if ks.size == 0:
                continue
            kp, kn = np.maximum(ks - 1, 0), np.minimum(ks + 1, n - 1)
            has_prev = (ks > 0)[:, None, None]
            has_next = (ks < n - 1)[:, None, None]
            # candidates of these pairs, the kept pair last: (len(ks), Ck, N)
            rc = {k: np.concatenate([cnd[k][where[ks]], kept[k][ks]], axis=1).reshape((len(ks), Ck, N) + cnd[k].shape[2:])
                  for k in names}
            e = lambda x: x[:, None, :]  # noqa: E731
            dur = rc["dA"] + rc["dB"]
            first, last = (ks == 0)[:, None, None], (ks == n - 1)[:, None, None]
            kbef = np.where(first, 0.0, np.where(last, dur, rc["dA"]))
            kaft = np.where(first, dur, np.where(last, 0.0, rc["dB"]))
            kin = min_time(e(kept["p_end"][kp]), e(kept["v_end"][kp]), rc["p_start"], rc["v_start"], V, A)
            kout = min_time(rc["p_end"], rc["v_end"], e(kept["p_start"][kn]), e(kept["v_start"][kn]), V, A)
            if mode == "unconstrained":
                lk = np.where(has_prev, kin, 0.0) + dur + np.where(has_next, kout, 0.0)
            else:
                kd = kept["dA"] + kept["dB"]
                bef = np.where(np.arange(n)[:, None] == 0, 0.0, np.where(np.arange(n)[:, None] == n - 1, kd, kept["dA"]))
                aft = np.where(np.arange(n)[:, None] == 0, kd, np.where(np.arange(n)[:, None] == n - 1, 0.0, kept["dB"]))
                conn = min_time(kept["p_end"][:-1], kept["v_end"][:-1], kept["p_start"][1:], kept["v_start"][1:], V, A)
                oth = _top2_others(aft[:-1] + conn + bef[1:])  # (n-1, N)
                prev_o = e(oth[np.maximum(ks - 1, 0)])
                next_o = e(oth[np.minimum(ks, n - 2)])
                fp = e(aft[kp]) + kbef
                tp = next_feasible_vec(np.maximum(prev_o, fp + kin) - fp, e(kept["p_end"][kp]), e(kept["v_end"][kp]),
                                       rc["p_start"], rc["v_start"], V, A, tmin=kin)
                fn = kaft + e(bef[kn])
                tn = next_feasible_vec(np.maximum(next_o, fn + kout) - fn, rc["p_end"], rc["v_end"],
                                       e(kept["p_start"][kn]), e(kept["v_start"][kn]), V, A, tmin=kout)
                lk = (np.where(has_prev, np.maximum(prev_o, fp + tp), 0.0)
                      + np.where(has_next, np.maximum(next_o, fn + tn), 0.0))
            lc = lk[:, C]
            best = np.argmin(lk[:, :C], axis=1)
            lbest = np.take_along_axis(lk, best[:, None, :], axis=1)[:, 0, :]
            better = (lbest < lc - 1e-12 * (1.0 + lc)) & active[None, :] & live[ks]
            improvable[ks] |= better
            if mode != "unconstrained":
                gain = np.where(better, lc - lbest, -np.inf)
                better &= np.arange(N)[None, :] == np.argmax(gain, axis=1)[:, None]
            if not better.any():
                continue
            changed = True
            for k in names:
                v = rc[k]
                idx = best[:, None, :] if v.ndim == 3 else best[:, None, :, None]
                picked = np.take_along_axis(v, idx, axis=1)[:, 0]
                m = better if v.ndim == 3 else better[..., None]
                kept[k][ks] = np.where(m, picked, kept[k][ks])
            choice[ks] = np.where(better, best, choice[ks])
        if not changed:
            break
    return PairSet(**kept), choice, improvable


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
    live = np.ones((n, N), bool)
    idle = np.zeros((n, N), int)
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
            live[:] = True
            idle[:] = 0
            base_same, base_apart = o_same.copy(), o_apart.copy()
            phase_start = total.copy()
        d = (u * step)[None, :]
        cs = np.concatenate([base_same + s[0] * d for s in signs], axis=1)
        ca = np.concatenate([base_apart + s[1] * d for s in signs], axis=1)
        rows = np.flatnonzero((live & active[None, :]).any(axis=1))
        fitted = fitter.fit(cs, ca, allcols, rows)
        cand = _concat_columns([fitted, stops.take_rows(rows)])
        kept, choice, improvable = _accept(fitter, kept, cand, C, active, mode, live, rows)
        idle = np.where(improvable, 0, idle + 1)
        live &= idle < PATIENCE
        chosen_fit = (choice >= 0) & (choice < N_DIRECTIONS)
        ci = np.clip(choice, 0, N_DIRECTIONS - 1)
        o_same = np.where(chosen_fit, base_same + signs[ci, 0] * d, o_same)
        o_apart = np.where(chosen_fit, base_apart + signs[ci, 1] * d, o_apart)
        paths[active] += N_DIRECTIONS
        new_total = fitter.totals(kept, cols) if mode == "unconstrained" else \
            np.full(N, constrained(kept, fitter.vlim, fitter.alim).total_time)
        exchanged = (choice >= 0).any(axis=0) & live.any(axis=0) & active
        total = np.where(active, new_total, total)
        u = np.where(exchanged, u + 1, u)
        # The first phase of a round may go as far as the joint's range; a later phase
        # refines between two increments of the one before (eq. 47), so 10 steps of it.
        u_max = np.where(step >= theta_div, span / step, 10.0)
        end_phase = active & (~exchanged | (u > u_max))
        for j in np.flatnonzero(end_phase):
            phases[j] += 1
            gain = phase_start[j] - total[j]
            if (phases[j] >= 2 and gain < tol) or phases[j] >= MAX_PHASES:
                active[j] = False
                continue
            step[j] /= 10.0
            u[j] = 1
            live[:, j] = True
            idle[:, j] = 0
            base_same[:, j], base_apart[:, j] = o_same[:, j], o_apart[:, j]
            phase_start[j] = total[j]
    return kept, SearchStats(phases, paths, initial, fitter.totals(kept, cols))


def _concat_columns(sets: list[PairSet]) -> PairSet:
    return PairSet(**{k: np.concatenate([vars(s)[k] for s in sets], axis=1) for k in vars(sets[0])})
