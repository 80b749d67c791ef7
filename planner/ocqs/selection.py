"""Pair selection (beyond the report): C2's pairs, and C1's after the spline states.

The search of section III.6 judges pairs by the time of their acceleration-limited
connections. With jerk-limited connections the best pairs differ: a pair that enters and
leaves at full acceleration costs a jerk ramp on both sides. So in C2 mode the pairs are
chosen again, pair by pair and joint by joint, among a few candidates (the pair the search
kept, the pair of the first fit, the stop pair, the spline states, and "flying" pairs that
pass their via-point at a third or two thirds of V with zero acceleration), by the
synchronised time of the two stretches the pair belongs to with Ruckig's connections, the
joint's own at its next feasible duration (the same measure as the constrained search, eqs.
42-45 replaced as in docs/ALGORITHM.md), in unconstrained mode by the joint's own time.
Sweeps repeat while a sweep gains. The same choice serves C1 after the spline states
(:data:`C1_CONNECTIONS`: the acceleration-limited connections' closed forms in place of
Ruckig's).
"""

from __future__ import annotations

import heapq
from typing import NamedTuple

import numpy as np

from ..compiled import njit
from ..connections.c1 import min_time_scalar
from ..connections.c1 import min_time_scalar as c1_min_time
from ..connections.c1 import next_feasible_scalar as c1_next_feasible
from ..connections.c2 import duration, min_time, pair_accelerations
from ..connections.table import NoConnection
from .layout import interpolating_states
from .pairs import PairSet

FLYING = (1.0 / 3.0, 2.0 / 3.0)  # fractions of V (chosen on random problems, not the report's case)
MAX_SWEEPS = 10


def state_pairs(via: np.ndarray, v: np.ndarray, a: np.ndarray) -> PairSet:
    """Pairs whose both intervals vanished: joint j passes via-point k in the state
    (v[k, j], a[k, j]) (a point, no duration). The first and last rows are taken at rest."""
    via = np.asarray(via, float)
    n, N = via.shape
    v, a = np.array(v, float), np.array(a, float)
    v[[0, -1]] = a[[0, -1]] = 0.0
    c = np.zeros((n, N, 4))
    c[..., 0], c[..., 1], c[..., 2] = via, v, a / 2.0
    z = np.zeros((n, N))
    return PairSet(c, z, c.copy(), z.copy(), via.copy(), v.copy(), via.copy(), v.copy(), via.copy(), via.copy(),
                   np.full((n, N), 2), np.zeros((n, N), bool))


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
    return state_pairs(via, v, np.zeros((n, N)))


def spline_pairs(via: np.ndarray, via_times: np.ndarray, vlim, alim, jlim, ends=None) -> PairSet | None:
    """Pairs passing every via-point in the state of the cubic spline through the via-points
    at ``via_times`` ((N, n): a joint's via instants), clamped at rest at both ends (or at
    ``ends`` = (v_start, v_end), (N,) each), with the velocity within V and the acceleration
    within A and, where it drives the velocity towards V, within what the jerk limit can
    still turn before V (a state beyond that has no jerk-limited connection). None when the
    instants are not increasing. See docs/ALGORITHM.md, "Spline states": the states of a
    spline along a plausible timing are what the pair selection starts from."""
    via = np.asarray(via, float)
    n, N = via.shape
    V, A, J = (np.broadcast_to(np.asarray(x, float), (N,)) for x in (vlim, alim, jlim))
    times = np.asarray(via_times, float)
    if not (np.all(np.isfinite(times)) and np.all(np.diff(times, axis=1) > 0.0)):
        return None
    v0, v1 = (np.zeros(N), np.zeros(N)) if ends is None else (np.asarray(ends[0], float), np.asarray(ends[1], float))
    v, a = np.zeros((n, N)), np.zeros((n, N))
    # one spline of every joint when they share their via instants (constrained mode)
    groups = [np.arange(N)] if np.all(times == times[:1]) else [np.array([j]) for j in range(N)]
    for cols in groups:
        t = times[cols[0]]
        v[:, cols], a[:, cols] = interpolating_states(t, via[:, cols], v0[cols], v1[cols])
    inside = 1.0 - 1e-3
    v = np.clip(v, -inside * V, inside * V)
    turn = inside * np.sqrt(2.0 * J * (V - np.abs(v)))  # a * v > 0 brings v to V unless |a| <= this
    a = np.clip(a, -inside * A, inside * A)
    a = np.where(a * v > 0.0, np.clip(a, -turn, turn), a)
    return state_pairs(via, v, a)


# Slowdowns of the C1 timing for the spline states, all of them candidates of the selection
# (on the report's case and six random walks of 10-100 via-points, steps of 0.1 gave 1 % shorter
# plans for twice the selection's time)
SPLINE_SLOWDOWNS = tuple(1.0 + 0.2 * i for i in range(6))
SPLINE_EXTRAS = len(SPLINE_SLOWDOWNS) - 1  # the spline candidates after the start that join the selection's
# C1: the C1 timing itself and a little faster or slower (on the same problems the best was 0.9-1.0)
SPLINE_FACTORS_C1 = (0.85, 0.9, 0.95, 1.0, 1.05, 1.1)
SPLINE_EXTRAS_C1 = 3  # C1: the spline states after the fastest that join the selection's candidates
# C1: the fastest spline states' velocities scaled by these, candidates of the selection too
C1_VELOCITY_SCALES = (0.8, 0.9, 0.95, 1.05, 1.1, 1.2)


def spline_candidates(via: np.ndarray, c1_via_times: np.ndarray, vlim, alim, jlim, total_of, ends=None,
                      boundary=None, slowdowns=SPLINE_SLOWDOWNS) -> list[tuple[float, PairSet]]:
    """The :func:`spline_pairs` along the C1 timing times each of ``slowdowns``, with the
    synchronised total ``total_of(pairs)`` of each (inf where it has no connections), fastest
    first. ``boundary`` = (mask, pairs): where the mask is set (a moving start or end) the
    boundary's pairs are kept."""
    out = []
    for i, f in enumerate(slowdowns):
        ps = spline_pairs(via, np.asarray(c1_via_times, float) * f, vlim, alim, jlim, ends)
        if ps is None:
            return []
        if boundary is not None and boundary[0].any():
            ps = ps.select(boundary[0], boundary[1])
        try:
            total = float(total_of(ps))
        except NoConnection:
            total = np.inf
        out.append((total, i, ps))
    out.sort(key=lambda x: (x[0], x[1]))
    return [(t, ps) for t, _, ps in out]


class _Pair:
    """One pair of one joint: its end states and its time before and after the via-point."""

    __slots__ = ("ps", "vs", "as_", "pe", "ve", "ae", "before", "after", "src", "idx")

    def __init__(self, row: tuple, k: int, j: int, src: int):
        ps, vs, as_, pe, ve, ae, before, after = row
        self.ps, self.vs, self.as_, self.pe = ps[k][j], vs[k][j], as_[k][j], pe[k][j]
        self.ve, self.ae, self.before, self.after = ve[k][j], ae[k][j], before[k][j], after[k][j]
        self.src, self.idx = src, (k, j)


def _states(ps: PairSet) -> np.ndarray:
    """A PairSet's start and end states and its times before and after the via-points,
    (8, n, N): p, v, a at the start, p, v, a at the end, before, after (:class:`_Pair`)."""
    a_start, a_end = pair_accelerations(ps)
    return np.array([ps.p_start, ps.v_start, a_start, ps.p_end, ps.v_end, a_end, ps.before_via(), ps.after_via()],
                    float)


class Connections(NamedTuple):
    """The connections a selection times its stretches with, all (pa, va, aa, pb, vb, ab, V, A,
    J) as Ruckig's: ``min_time``, ``duration`` (T first: the feasible duration for T); and a
    bound of min_time that prunes candidates: the acceleration-limited connection's minimum
    duration times ``below`` (:func:`_bounds_below`), which is min_time itself when
    ``below_is_min_time``."""

    min_time: object
    duration: object
    below: float
    below_is_min_time: bool


# C2: a jerk-limited connection is one of the double integrator's under the same V and A, so
# the acceleration-limited one's minimum duration is a bound of it, less a relative 1e-9 for
# Ruckig's precision
C2_BELOW = 1.0 - 1e-9


def _c1_min_time(pa, va, aa, pb, vb, ab, V, A, J) -> float:
    return c1_min_time(pa, va, pb, vb, V, A)


def _c1_duration(T, pa, va, aa, pb, vb, ab, V, A, J) -> float:
    t = c1_next_feasible(T, pa, va, pb, vb, V, A, c1_min_time(pa, va, pb, vb, V, A))
    if not np.isfinite(t):
        raise NoConnection("no acceleration-limited connection of that duration")
    return t


C2_CONNECTIONS = Connections(min_time, duration, C2_BELOW, False)
C1_CONNECTIONS = Connections(_c1_min_time, _c1_duration, 1.0, True)


@njit(cache=True)
def _bounds_below(states, k, j, prev, nxt, V, A, factor, constrained, o_prev, o_next):
    """For every option s of pair k of joint j (``states`` (8, n, N, S): the options'
    :func:`_states`), a lower bound of its cost in :func:`select_pairs`: the stretches k - 1
    (from the kept option ``prev`` of pair k - 1) and k (to ``nxt`` of pair k + 1) timed with
    the acceleration-limited connections' minimum durations times ``factor``, and in
    constrained mode at least the other joints' stretches ``o_prev``, ``o_next``."""
    n, S = states.shape[1], states.shape[3]
    out = np.empty(S)
    for s in range(S):
        total = 0.0
        if k >= 1:
            own = states[7, k - 1, j, prev] + min_time_scalar(states[3, k - 1, j, prev], states[4, k - 1, j, prev],
                                                              states[0, k, j, s], states[1, k, j, s], V, A) * factor \
                + states[6, k, j, s]
            total += (o_prev if o_prev > own else own) if constrained else own
        if k <= n - 2:
            own = states[7, k, j, s] + min_time_scalar(states[3, k, j, s], states[4, k, j, s], states[0, k + 1, j, nxt],
                                                       states[1, k + 1, j, nxt], V, A) * factor \
                + states[6, k + 1, j, nxt]
            total += (o_next if o_next > own else own) if constrained else own
        out[s] = total
    return out


@njit(cache=True, inline="always")
def _c1_conn(states, k, j, a, b, V, A):
    # the shortest acceleration-limited connection from option a of pair k to option b of pair k + 1
    return min_time_scalar(states[3, k, j, a], states[4, k, j, a], states[0, k + 1, j, b], states[1, k + 1, j, b], V, A)


@njit(cache=True, inline="always")
def _c1_stretch(states, k, j, a, b, V, A):
    # select_pairs' stretch: a.after + conn(a, b) + b.before
    return states[7, k, j, a] + _c1_conn(states, k, j, a, b, V, A) + states[6, k + 1, j, b]


@njit(cache=True, inline="always")
def _c1_synced(states, k, j, a, b, others, V, A):
    # select_pairs' synced (exact) with the acceleration-limited connections (_c1_duration)
    fixed = states[7, k, j, a] + states[6, k + 1, j, b]
    t = _c1_conn(states, k, j, a, b, V, A)
    if t == np.inf:
        return np.inf
    own = fixed + t
    want = (others if others > own else own) - fixed
    if want > t * (1 + 1e-12):
        got = c1_next_feasible(want, states[3, k, j, a], states[4, k, j, a], states[0, k + 1, j, b],
                               states[1, k + 1, j, b], V, A, t)
        want = got if np.isfinite(got) else np.inf
    own = fixed + want
    return others if others > own else own


@njit(cache=True, inline="always")
def _c1_cost(states, k, j, prev, c, nxt, o_prev, o_next, V, A, constrained):
    # select_pairs' cost of option c of pair k of joint j (prev, nxt: -1 where there is none)
    total = 0.0
    if not constrained:
        if prev >= 0:
            total += _c1_stretch(states, k - 1, j, prev, c, V, A)
        if nxt >= 0:
            total += _c1_stretch(states, k, j, c, nxt, V, A)
        return total
    if prev >= 0:
        total += _c1_synced(states, k - 1, j, prev, c, o_prev, V, A)
    if nxt >= 0:
        total += _c1_synced(states, k, j, c, nxt, o_next, V, A)
    return total


@njit(cache=True, inline="always")
def _row_others_max(st, r, j):
    # _others_max(st[r], j): Python's max, the first of the largest (0 for a single joint)
    m = 0.0
    first = True
    for i in range(st.shape[1]):
        if i == j:
            continue
        x = st[r, i]
        if first:
            m = x
            first = False
        elif x > m:
            m = x
    return m


@njit(cache=True)
def _select_c1(states, V, A, constrained, max_sweeps):
    """:func:`select_pairs`' sweeps with the acceleration-limited connections
    (:data:`C1_CONNECTIONS`) in one kernel: the same judgements, in the same order, with the
    same operations (the candidates in the order of the heap's (bound, index), which for
    distinct indices is a scan for the least); returns the option chosen for every (pair,
    joint), (n, N)."""
    n, N, S = states.shape[1], states.shape[2], states.shape[3]
    cur = np.zeros((n, N), np.int64)
    st = np.zeros((max(n - 1, 1), N))
    for k in range(n - 1):
        for j in range(N):
            st[k, j] = _c1_stretch(states, k, j, cur[k, j], cur[k + 1, j], V[j], A[j])
    tick = 1
    changed = np.ones(n + 2, np.int64)
    judged = np.zeros((n, N), np.int64)
    active = np.zeros(S, np.bool_)
    for _ in range(max_sweeps):
        gained = False
        for k in range(n):
            for j in range(N):
                last = max(changed[k], changed[k + 1], changed[k + 2])
                if judged[k, j] > last:
                    continue
                tick += 1
                judged[k, j] = tick
                Vj, Aj = V[j], A[j]
                prev = cur[k - 1, j] if k > 0 else -1
                nxt = cur[k + 1, j] if k < n - 1 else -1
                o_prev = _row_others_max(st, k - 1, j) if prev >= 0 else 0.0
                o_next = _row_others_max(st, k, j) if nxt >= 0 else 0.0
                if constrained and prev < 0 and nxt < 0:
                    continue
                mine = cur[k, j]
                base = _c1_cost(states, k, j, prev, mine, nxt, o_prev, o_next, Vj, Aj, constrained)
                floor = base - 1e-9 * (1 + base) if np.isfinite(base) else np.inf
                if constrained and o_prev + o_next >= floor:
                    continue
                below = _bounds_below(states, k, j, prev if prev >= 0 else 0, nxt if nxt >= 0 else 0, Vj, Aj, 1.0,
                                      constrained, o_prev, o_next)
                for i in range(S):
                    active[i] = i != mine and below[i] < floor
                best, best_v = -1, 0.0
                while True:
                    m = -1
                    for i in range(S):
                        if active[i] and (m < 0 or below[i] < below[m]):
                            m = i
                    if m < 0:
                        break
                    active[m] = False
                    if best >= 0 and below[m] > best_v:
                        break
                    v = _c1_cost(states, k, j, prev, m, nxt, o_prev, o_next, Vj, Aj, constrained)
                    if v != np.inf and v < floor and (best < 0 or v < best_v or (v == best_v and m < best)):
                        best, best_v = m, v
                if best >= 0:
                    cur[k, j] = best
                    if prev >= 0:
                        st[k - 1, j] = _c1_stretch(states, k - 1, j, prev, best, Vj, Aj)
                    if nxt >= 0:
                        st[k, j] = _c1_stretch(states, k, j, best, nxt, Vj, Aj)
                    tick += 1
                    changed[k + 1] = tick
                    gained = True
        if not gained:
            break
    return cur


def _others_max(row: list[float], j: int) -> float:
    """The largest entry of ``row`` but its j-th (0 for a single joint)."""
    return max(row[:j] + row[j + 1:], default=0.0)


def select_pairs(start: PairSet, candidates: list[PairSet], vlim, alim, jlim, mode: str,
                 extra: list[PairSet] = (), connections: Connections = C2_CONNECTIONS) -> PairSet:
    """Choose every (pair, joint) among ``candidates`` and ``extra`` (PairSets, (n, N) each),
    beginning with ``start``, the stretches timed with ``connections`` (C2's by default)."""
    min_time, duration = connections.min_time, connections.duration
    # the joints' limits as Python floats: the connections' arithmetic on numpy scalars costs
    # several times more
    vlim, alim, jlim = (np.asarray(x, float).tolist() for x in (vlim, alim, jlim))
    # a bound that is the minimum durations themselves (C1) is not computed twice
    first_tier = 1 if connections.below_is_min_time else 0
    constrained = mode != "unconstrained"
    n, N = start.dA.shape
    sets = [start] + list(candidates) + list(extra)
    states = np.ascontiguousarray(np.stack([_states(s) for s in sets], axis=-1))  # (8, n, N, S)
    if connections is C1_CONNECTIONS:  # the same sweeps in one kernel (_select_c1)
        return _chosen(sets, _select_c1(states, np.array(vlim), np.array(alim), constrained, MAX_SWEEPS))
    rows = [tuple(x.tolist()) for x in np.moveaxis(states, -1, 0)]
    opts = [[[_Pair(r, k, j, i) for i, r in enumerate(rows)] for j in range(N)] for k in range(n)]
    cur = [[opts[k][j][0] for j in range(N)] for k in range(n)]

    shortest: dict = {}  # Ruckig's minimum durations, once per pair of options
    timed: dict = {}  # and its feasible durations at the durations asked for

    def conn(a: _Pair, b: _Pair, j: int) -> float:
        key = (a.idx, a.src, b.src)
        t = shortest.get(key)
        if t is None:
            try:
                t = min_time(a.pe, a.ve, a.ae, b.ps, b.vs, b.as_, vlim[j], alim[j], jlim[j])
            except NoConnection:  # a state that cannot be braked within the limits
                t = np.inf
            shortest[key] = t
        return t

    def stretch(k: int, j: int, a: _Pair, b: _Pair) -> float:
        return a.after + conn(a, b, j) + b.before

    def synced(j: int, a: _Pair, b: _Pair, others: float, exact: bool = True) -> float:
        """A stretch's duration for all joints if joint j's pairs are a and b: at least the
        others' and joint j's shortest, and (``exact``) past any blocked interval of j's
        connection; without ``exact`` a lower bound of it that needs no fixed-duration
        solve (the blocked intervals ignored)."""
        fixed = a.after + b.before
        t = conn(a, b, j)
        if t == np.inf:
            return np.inf
        own = fixed + t
        want = (others if others > own else own) - fixed
        if exact and want > t * (1 + 1e-12):
            key = (a.idx, a.src, b.src, want)
            got = timed.get(key)
            if got is None:
                try:
                    got = duration(want, a.pe, a.ve, a.ae, b.ps, b.vs, b.as_, vlim[j], alim[j], jlim[j])
                except NoConnection:  # Ruckig found no profile of that duration
                    got = np.inf
                timed[key] = got
            want = got
        own = fixed + want
        return others if others > own else own

    st = [[stretch(k, j, cur[k][j], cur[k + 1][j]) for j in range(N)] for k in range(n - 1)]
    # A pair's judgement depends only on rows k-1, k and k+1 (its neighbours and the two
    # stretches it belongs to): it is judged again only when one of them changed since its
    # last judgement (otherwise it would come to the same decision: keep its pair).
    tick = 1
    changed = [1] * (n + 2)  # tick of the last change of row k (shifted by one)
    judged = [[0] * N for _ in range(n)]
    for _ in range(MAX_SWEEPS):
        gained = False
        for k in range(n):
            for j in range(N):
                last = changed[k] if changed[k] > changed[k + 1] else changed[k + 1]
                if judged[k][j] > (last if last > changed[k + 2] else changed[k + 2]):
                    continue
                tick += 1
                judged[k][j] = tick
                # the stretches pair k belongs to: k - 1 (from the kept pair before) and k (to the
                # kept pair after), and the other joints' durations of them
                prev = cur[k - 1][j] if k > 0 else None
                nxt = cur[k + 1][j] if k < n - 1 else None
                o_prev = _others_max(st[k - 1], j) if prev is not None else 0.0
                o_next = _others_max(st[k], j) if nxt is not None else 0.0

                def cost(c: _Pair, exact: bool = True) -> float:
                    total = 0.0
                    if not constrained:
                        if prev is not None:
                            total += stretch(k - 1, j, prev, c)
                        if nxt is not None:
                            total += stretch(k, j, c, nxt)
                        return total
                    if prev is not None:
                        total += synced(j, prev, c, o_prev, exact)
                    if nxt is not None:
                        total += synced(j, c, nxt, o_next, exact)
                    return total

                if constrained and prev is None and nxt is None:
                    continue
                base = cost(cur[k][j])
                # (a start whose stretch has no connection of the duration asked costs inf: any
                # finite candidate then improves it)
                floor = base - 1e-9 * (1 + base) if np.isfinite(base) else np.inf
                if constrained and o_prev + o_next >= floor:
                    continue  # the other joints set both stretches: no pair of this joint can shorten them
                # Branch and bound, the same choice as judging every candidate exactly (the
                # least cost, then the first candidate set): candidates are taken in the order
                # of a lower bound of their cost, first without Ruckig (cost_below), then from
                # Ruckig's minimum durations (no fixed-duration solve), and judged exactly,
                # until no bound left can reach the best found.
                mine = cur[k][j].src
                below = _bounds_below(states, k, j, cur[k - 1][j].src if k > 0 else 0,
                                      cur[k + 1][j].src if k < n - 1 else 0, vlim[j], alim[j], connections.below,
                                      constrained, o_prev, o_next).tolist()
                heap = [(lo, first_tier, i) for i, lo in enumerate(below) if i != mine and lo < floor]
                heapq.heapify(heap)
                best = None
                while heap:
                    lo, tier, i = heapq.heappop(heap)
                    if best is not None and lo > best[0]:
                        break
                    c = opts[k][j][i]
                    if tier == 0:
                        lo = cost(c, exact=False)
                        if lo < floor:
                            heapq.heappush(heap, (lo, 1, i))
                        continue
                    v = cost(c)
                    if v != np.inf and v < floor and (best is None or (v, i) < (best[0], best[1].src)):
                        best = (v, c)
                if best is not None:
                    c = best[1]
                    cur[k][j] = c
                    if prev is not None:
                        st[k - 1][j] = stretch(k - 1, j, prev, c)
                    if nxt is not None:
                        st[k][j] = stretch(k, j, c, nxt)
                    tick += 1
                    changed[k + 1] = tick
                    gained = True
        if not gained:
            break
    return _chosen(sets, np.array([[cur[k][j].src for j in range(N)] for k in range(n)]))


def _chosen(sets: list[PairSet], src: np.ndarray) -> PairSet:
    """A new PairSet taking every (pair, joint) from the set ``src`` (n, N) names."""
    out = sets[0]
    n, N = src.shape
    for i in np.unique(src[src > 0]).tolist():  # (a set no pair was taken from changes nothing)
        out = out.select(src == i, sets[i])
    return out.select(np.zeros((n, N), bool), out) if out is sets[0] else out  # a new PairSet either way
