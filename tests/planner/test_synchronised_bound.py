"""The synchronised lower bound (constrained mode): a theorem, never above a verified plan.

docs/ALGORITHM.md, "The synchronised bound" and "Coupled windows": windows of consecutive
segments take every joint at least its window time, disjoint windows follow each other in
time, and the best chain of them is computed exactly (the optimum of the window LP); with
one joint's velocity (C2: and acceleration) at each junction shared by the windows on both
sides, in boxes of a grid, by dynamic programming. The pieces are checked against the
time-optimal profiles (connections.c1 / Ruckig's in connections.c2), their monotonicity
claims on dense grids, and the bound against verified plans (OCQS, refined, stopping at
every via-point) of random problems with moving ends, tiny moves next to large ones and
joints holding still.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

import planner.refine as refine_pkg
from planner.checks.bounds import (
    MARGIN,
    _between,
    _brake,
    _from_rest,
    _longest_chain,
    _monotone_c2,
    _peak_at_start,
    _peak_parts,
    _peaked,
    _reach,
    _rise_env,
    _rise_time,
    _stretch,
    _to_rest,
    _to_zero,
    _turning_rows,
    _window_times,
    _wtime,
    coupled_lower_bound,
    edge_time,
    rest_to_rest_time,
    stretch_time_c2,
    synchronised_lower_bound,
    va_lower_bound,
    windows,
)
from planner.connections.c1 import min_time as min_time_c1
from planner.connections.c2 import min_time as min_time_c2
from planner.connections.table import NoConnection
from planner.errors import PlannerError
from planner.problem import Limits, Problem, SearchOptions
from tests.helpers.plans import plan_verified, puma_problem

REFINED_C1 = 13.156  # s, the report's case refined (docs/REPRODUCTION.md); the best known 13.151 s
REFINED_C2 = 16.046  # s, in C2; the best known 16.032 s


def test_the_report_case_is_bounded_at_12_88_s_and_the_refined_plan_within_1_022():
    p = plan_verified(puma_problem(refine=True))
    assert 12.88 <= p.lower_bound_synchronised <= 13.151
    assert p.lower_bound == p.lower_bound_synchronised
    assert p.total_time == pytest.approx(REFINED_C1, abs=1e-3)
    assert p.gap <= 1.022


def test_the_report_case_in_c2_is_bounded_at_15_36_s_and_the_refined_plan_within_1_045():
    """The issue's 1.045 (the bound needs 15.355 s; 128 x 3 boxes up to 10 via-points give
    15.362 s): docs/ALGORITHM.md."""
    p = plan_verified(puma_problem(continuity="C2", refine=True))
    assert 15.355 <= p.lower_bound_synchronised <= 16.032
    assert p.lower_bound == p.lower_bound_synchronised
    assert p.total_time == pytest.approx(REFINED_C2, abs=2e-3)
    assert p.gap <= 1.045


def test_unconstrained_mode_has_no_synchronised_bound():
    p = plan_verified(puma_problem("unconstrained"))
    assert p.lower_bound_synchronised is None
    assert p.lower_bound == max(p.lower_bound_per_joint)


def test_the_edge_time_is_the_least_time_to_rest_from_any_speed_within_v():
    V, A = 2.0, 0.5
    d = np.array([0.0, 0.1, V * V / (2 * A), 10.0])
    t = edge_time(d, V, A)
    # the distance covered braking to rest in time t from the best speed within V
    v0 = np.minimum(A * t, V)
    covered = np.where(A * t <= V, A * t * t / 2, V * (t - V / A) + V * V / (2 * A))
    np.testing.assert_allclose(covered, d, rtol=1e-12, atol=1e-15)
    assert (v0 <= V + 1e-15).all()


def test_the_longest_chain_is_the_window_lp_optimum():
    """The dynamic programme against scipy's HiGHS on the LP it solves exactly."""
    rng = np.random.default_rng(5)
    for _ in range(30):
        n = int(rng.integers(3, 14))
        wins = np.array(sorted({(int(a), int(b)) for a, b in rng.integers(0, n, (40, 2)) if a < b}), np.int64)
        wt = rng.uniform(0.0, 3.0, len(wins))
        order = np.argsort(wins[:, 1], kind="stable")
        dp = _longest_chain(n, wins[order, 0], wins[order, 1], wt[order])
        A = np.zeros((len(wins), n - 1))
        for i, (a, b) in enumerate(wins):
            A[i, a:b] = 1.0
        lp = linprog(np.ones(n - 1), A_ub=-A, b_ub=-wt, bounds=(0, None), method="highs")
        assert lp.status == 0
        assert dp == pytest.approx(lp.fun, rel=1e-9, abs=1e-12)


def test_the_window_kernel_counts_the_whole_program_as_the_per_joint_bound():
    rng = np.random.default_rng(2)
    via = np.cumsum(rng.normal(0, 0.4, (9, 3)), axis=0)
    V, A = rng.uniform(0.5, 2, 3), rng.uniform(0.5, 2, 3)
    n = len(via)
    per_joint = va_lower_bound(via, V, A)
    for j in range(3):
        w = _window_times(np.ascontiguousarray(via[:, j]), np.array([0]), np.array([n - 1]), V[j], A[j],
                          2.0 * (1e-9 * np.ptp(via[:, j]) + 16 * np.spacing(np.abs(via[:, j]).max())), n)
        assert w[0] * (1 - MARGIN) == pytest.approx(per_joint[j], rel=1e-12)


def test_windows_cover_every_segment_and_the_whole_program():
    rows = [_turning_rows(np.array([0, 1, 2, 1, 0, 3, 3, 1.0]))]
    w = windows(8, rows, span=2)
    assert (0, 7) in w and all((k, k + 1) in w for k in range(7))
    assert list(rows[0]) == [0, 2, 4, 6, 7]


def random_problem(rng, continuity: str, search: bool, refine: bool = False) -> Problem:
    n, N = int(rng.integers(3, 9)), int(rng.integers(1, 5))
    via = rng.uniform(-2, 2, (n, N))
    scale = 10.0 ** rng.uniform(-1, 1, 3)
    lim = Limits(rng.uniform(0.3, 2, N) * scale[0], rng.uniform(0.3, 2, N) * scale[1],
                 rng.uniform(0.3, 3, N) * scale[2], np.full(N, -np.inf), np.full(N, np.inf))
    return Problem(via, lim, continuity=continuity, search=SearchOptions(enabled=search), refine=refine)


@pytest.mark.parametrize("seed", range(24))
def test_the_bound_is_at_most_every_verified_plan_and_at_least_the_per_joint_bound(seed):
    rng = np.random.default_rng(1000 + seed)
    continuity = "C2" if seed % 3 == 0 else "C1"
    problems = [random_problem(np.random.default_rng(1000 + seed), continuity, search) for search in (True, False)]
    if seed % 4 == 0:
        problems.append(random_problem(np.random.default_rng(1000 + seed), continuity, True, refine=True))
    for prob in problems:
        p = plan_verified(prob)
        sync = p.lower_bound_synchronised
        assert sync is not None
        assert sync >= max(p.lower_bound_per_joint) * (1 - 1e-9) or continuity == "C2"
        assert sync <= p.total_time * (1 + 1e-12), (sync, p.total_time)
        assert p.lower_bound <= p.total_time * (1 + 1e-12)
    del rng


def test_the_bound_of_the_c2_per_joint_bound_case_is_below_its_verified_plans():
    lim = Limits([1.0], [100.0], [1.0], [-np.inf], [np.inf])
    p = plan_verified(Problem(np.array([[0.0], [1.0], [-1.0]]), lim, continuity="C2", refine=True))
    assert p.lower_bound <= p.total_time
    assert synchronised_lower_bound(p.problem.via_points, [1.0], [100.0]) <= p.total_time


def test_the_report_case_in_c2_is_bounded_by_jerk_aware_windows():
    """C2: the stretches between zero-velocity instants take their jerk-aware time
    (checks.bounds.stretch_time_c2); 14.836 s on the report's case, above the per-joint
    13.598 s and below the best-known C2 plan, 16.032 s."""
    p = plan_verified(puma_problem(continuity="C2", search=False))
    assert max(p.lower_bound_per_joint) == pytest.approx(13.598, abs=1e-3)
    assert 14.8 <= p.lower_bound_synchronised <= 16.032
    assert p.lower_bound == p.lower_bound_synchronised <= p.total_time


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(200))
def test_many_random_c2_plans_stay_above_the_synchronised_bound(seed):
    for search in (True, False):
        p = plan_verified(random_problem(np.random.default_rng(5000 + seed), "C2", search))
        assert p.lower_bound_synchronised <= p.total_time * (1 + 1e-12)


# --- the coupled windows' pieces against the time-optimal profiles ----------------------------

def _ruckig(p1, v0, a0, v1, a1, V, A, J):
    try:
        return min_time_c2(0.0, v0, a0, p1, v1, a1, V, A, J)
    except NoConnection:
        return np.inf


def _limits(rng):
    return tuple(10.0 ** rng.uniform(-1, 1, 3))


def test_the_scalar_stretch_time_is_the_closed_form():
    rng = np.random.default_rng(11)
    for _ in range(400):
        d, (V, A, J), k = 10.0 ** rng.uniform(-3, 2), _limits(rng), int(rng.integers(0, 3))
        assert _stretch(d, V, A, J, k) == pytest.approx(float(stretch_time_c2(d, V, A, J, k)), rel=1e-13)
        assert _stretch(d, V, A, np.inf, k) == pytest.approx(float(rest_to_rest_time(d, V, A)), rel=1e-13)


@pytest.mark.parametrize("c2", [False, True])
def test_an_edge_takes_at_least_the_bound_from_every_state_of_its_box(c2):
    """From a state (u, alpha) in a box to a zero-velocity instant beyond d: every
    time-optimal profile from a sampled state of the box, over sampled displacements >= d and
    end accelerations, takes at least the box's bound (C1: connections.c1.min_time)."""
    rng = np.random.default_rng(21 + c2)
    checked = 0
    for _ in range(300):
        (V, A, J), d = _limits(rng), 10.0 ** rng.uniform(-2, 1)
        u = np.sort(rng.uniform(-V, V, 2))
        if rng.uniform() < 0.3:
            u = np.array([0.0, u[1]]) if u[1] > 0 else np.array([u[0], 0.0])
        al = np.sort(rng.uniform(-A, A, 2)) if c2 else np.array([-A, A])
        b = _to_zero(d, u[0], u[1], al[0], al[1], V, A, J if c2 else np.inf, 0.0)
        for uu in np.linspace(u[0], u[1], 4):
            for aa in (np.linspace(al[0], al[1], 3) if c2 else [0.0]):
                if c2:
                    best = min(_ruckig(D, uu, aa, 0.0, ae, V, A, J) for D in d * np.array([1.0, 1.05, 1.3, 2.0])
                               for ae in np.linspace(-A, A, 7) * (1 - 1e-9))
                else:
                    best = min(float(min_time_c1(0.0, uu, D, 0.0, V, A)) for D in d * np.array([1.0, 1.05, 1.3, 2.0, 4.0]))
                if np.isfinite(best):
                    checked += 1
                    assert b <= best * (1 + 1e-9), (V, A, J, d, u, al, uu, aa, b, best)
    assert checked > 500


@pytest.mark.parametrize("c2", [False, True])
def test_a_monotone_window_takes_at_least_the_bound_between_any_states_of_its_boxes(c2):
    """A window without an interior reversal (m = 1) from (v_a, a_a) to (v_b, a_b) over the
    displacement D (either end possibly a plan end at rest): the time-optimal profile between
    sampled states of the boxes takes at least the bound."""
    rng = np.random.default_rng(31 + c2)
    checked = 0
    for _ in range(400):
        (V, A, J), D = _limits(rng), 10.0 ** rng.uniform(-2, 1) * rng.choice([-1.0, 1.0])
        Jc = J if c2 else np.inf
        so, eo = bool(rng.uniform() < 0.8), bool(rng.uniform() < 0.8)
        if not (so or eo):
            so = True

        def box(V, A):
            v = np.sort(rng.uniform(-V, V, 2))
            a = np.sort(rng.uniform(-A, A, 2)) if c2 else np.array([-A, A])
            return v, a

        (va, aa), (vb, ab) = box(V, A), box(V, A)
        if not so:
            va, aa = np.zeros(2), np.zeros(2)
        if not eo:
            vb, ab = np.zeros(2), np.zeros(2)
        sF = 1.0 if D >= 0 else -1.0
        b = _wtime(1, 0.0, abs(D), sF, abs(D), sF, abs(D), 0.0, 0.0, 0.0, 0.0, so, eo,
                   va[0], va[1], aa[0], aa[1], -1.0 if so else 0.0, vb[0], vb[1], ab[0], ab[1], -1.0 if eo else 0.0,
                   V, A, Jc)
        for x in np.linspace(va[0], va[1], 3):
            for y in np.linspace(vb[0], vb[1], 3):
                for p in (np.linspace(aa[0], aa[1], 3) if c2 and so else [0.0]):
                    for q in (np.linspace(ab[0], ab[1], 3) if c2 and eo else [0.0]):
                        t = _ruckig(D, x, p, y, q, V, A, J) if c2 else float(min_time_c1(0.0, x, D, y, V, A))
                        if np.isfinite(t):
                            checked += 1
                            assert b <= t * (1 + 1e-9), (V, A, J, D, va, aa, vb, ab, x, y, p, q, b, t)
    assert checked > 1000


def test_the_monotone_pieces_are_monotone_where_the_proof_says():
    """_brake rises with u and alpha, _rise_time rises with the gain and falls with alpha,
    _peak_at_start falls with u and beta, _reach falls with u: the box bounds take them at
    the box's corners."""
    rng = np.random.default_rng(41)
    for _ in range(200):
        V, A, J = _limits(rng)
        g = np.linspace(0.0, 1.0, 41)
        u, al, d = rng.uniform(0.01, 1) * V, rng.uniform(-A, A), 10.0 ** rng.uniform(-2, 1)
        seqs = [
            ([_brake(x * V, al, A, J)[0] for x in g], 1), ([_brake(x * V, al, A, J)[1] for x in g], 1),
            ([_brake(u, A * (2 * x - 1), A, J)[0] for x in g], 1), ([_brake(u, A * (2 * x - 1), A, J)[1] for x in g], 1),
            ([_rise_time(x * V, al, A, J) for x in g], 1), ([_rise_time(u, A * (2 * x - 1), A, J) for x in g], -1),
            ([_peak_at_start(d, 0.01 * V + x * V, 0.3 * A, A, J) for x in g], -1),
            ([_peak_at_start(d, u, x * A, A, J) for x in g], -1),
            ([_reach(d, V * (2 * x - 1), V, A) for x in g], -1),
        ]
        for vals, sign in seqs:
            steps = sign * np.diff(vals)
            assert np.all(steps >= -1e-12 * max(1.0, np.max(np.abs(vals)))), (V, A, J, u, al, d, vals)


def test_the_unimodal_pieces_take_their_minimum_where_the_proof_says():
    """_to_rest and _from_rest minimise over a velocity interval at one clipped point: no
    point of a dense grid of the interval gives less."""
    rng = np.random.default_rng(51)
    for _ in range(300):
        V, A, _ = _limits(rng)
        d = 10.0 ** rng.uniform(-2, 1)
        lo, hi = np.sort(rng.uniform(-V, V, 2))
        grid = np.linspace(lo, hi, 201)
        t = _to_rest(d, lo, hi, V, A)
        assert t <= min(_between(d, np.inf, x, 0.0, V, A) for x in grid) * (1 + 1e-12)
        dh = d * (1 + rng.uniform(0, 0.5))
        t = _from_rest(d, dh, lo, hi, V, A)
        assert t <= min(_between(d, dh, 0.0, x, V, A) for x in grid) * (1 + 1e-12)


# --- C2: the rise from a box and the pieces built on it (docs/ALGORITHM.md, "rise from a box") ---

def _rise_profile(w, u1, a1, A, J, s):
    """The envelope E_w of :func:`_rise_env` sampled at the times s, by integrating its
    acceleration min(A, al + J s, J (t - s)) numerically (not its closed form)."""
    t, _ = _rise_env(w, u1, a1, A, J)
    us = min(u1, w)
    al = min(a1, np.sqrt(2.0 * J * (w - us)))
    grid = np.linspace(0.0, t, 20001)
    acc = np.minimum(np.minimum(A, al + J * grid), J * (t - grid))
    vel = us + np.concatenate([[0.0], np.cumsum(0.5 * (acc[1:] + acc[:-1]) * np.diff(grid))])
    return np.interp(s, grid, vel, right=w), grid, vel


def test_the_rise_envelope_ends_at_its_peak_and_its_loss_is_the_area_below_it():
    rng = np.random.default_rng(61)
    for _ in range(300):
        V, A, J = _limits(rng)
        w = rng.uniform(0.01, 1.0) * V
        u1, a1 = rng.uniform(-1, 1) * V, rng.uniform(-1, 1) * A
        t, lam = _rise_env(w, u1, a1, A, J)
        _, grid, vel = _rise_profile(w, u1, a1, A, J, 0.0)
        scale = max(w, abs(u1), A * A / J)
        assert vel[-1] == pytest.approx(w, rel=1e-6, abs=1e-6 * scale)
        area = np.sum(0.5 * ((w - vel[1:]) + (w - vel[:-1])) * np.diff(grid))
        assert lam == pytest.approx(area, rel=1e-6, abs=1e-9 * scale * max(t, 1e-12))
        assert lam >= 0.0 and t >= 0.0


def test_the_rise_envelope_grows_with_the_peak_as_the_proof_says():
    """t_E(w) does not decrease, E_w rises pointwise with w, and lam(w') - lam(w) <=
    (w' - w) t(w'): what the minimisation over w in _peaked rests on."""
    rng = np.random.default_rng(62)
    for _ in range(200):
        V, A, J = _limits(rng)
        u1, a1 = rng.uniform(-1, 1) * V, rng.uniform(-1, 1) * A
        ws = np.linspace(1e-3, 1.0, 200) * V
        tl = np.array([_rise_env(w, u1, a1, A, J) for w in ws])
        t, lam = tl[:, 0], tl[:, 1]
        tol = 1e-12 * max(t.max(), 1e-300)
        assert np.all(np.diff(t) >= -tol)
        assert np.all(np.diff(lam) <= np.diff(ws) * t[1:] + 1e-12 * max(lam.max(), 1e-300))
        k = int(rng.integers(0, 199))
        s = np.linspace(0.0, t[k + 1], 50)
        lo_env = _rise_profile(ws[k], u1, a1, A, J, s)[0]
        hi_env = _rise_profile(ws[k + 1], u1, a1, A, J, s)[0]
        assert np.all(hi_env >= lo_env - 1e-6 * max(V, abs(u1)))


def test_peaked_is_the_minimum_over_the_peak_of_its_relaxation():
    """_peaked against a dense grid of w of max(t(w), (d + lam(w)) / w): never above it
    (a bound of the relaxation) and close to it (the bracket converged)."""
    rng = np.random.default_rng(63)
    for _ in range(300):
        V, A, J = _limits(rng)
        d = 10.0 ** rng.uniform(-3, 1) * max(V * V / A, V * A / J)
        u1, a1, u2, a2 = rng.uniform(-1, 1) * V, rng.uniform(-1, 1) * A, rng.uniform(-1, 1) * V, rng.uniform(-1, 1) * A
        lo = rng.uniform(0.0, 0.9) * V
        b = _peaked(d, lo, V, u1, a1, u2, a2, A, J)
        ws = np.concatenate([np.linspace(max(lo, 1e-9 * V), V, 4001)])
        h = []
        for w in ws:
            t, lam, _ = _peak_parts(w, u1, a1, u2, a2, A, J)
            h.append(max(t, (d + lam) / w))
        assert b <= min(h) * (1 + 1e-12), (V, A, J, d, u1, a1, u2, a2, lo, b, min(h))
        assert b >= min(h) * (1 - 2e-3), (V, A, J, d, u1, a1, u2, a2, lo, b, min(h))


def _c2_box(rng, width):
    c, h = rng.uniform(-1, 1), rng.uniform(0, width)
    lo, hi = max(c - h, -1.0), min(c + h, 1.0)
    return (c, c) if rng.uniform() < 0.15 else (lo, hi)


def _check_monotone_c2(rng, boxes):
    checked = 0
    for _ in range(boxes):
        V, A, J = 10.0 ** rng.uniform(-2, 2, 3)
        D = 10.0 ** rng.uniform(-3, 1.5) * (V * V / A if rng.uniform() < 0.5 else 1.0)
        (va0, va1), (aa0, aa1), (vb0, vb1), (ab0, ab1) = (_c2_box(rng, 0.3), _c2_box(rng, 1.0), _c2_box(rng, 0.3),
                                                          _c2_box(rng, 1.0))
        kind = rng.integers(0, 4)
        if kind == 1:
            va0 = va1 = aa0 = aa1 = 0.0  # the plan's start, at rest
        if kind == 2:
            vb0 = vb1 = ab0 = ab1 = 0.0
        # along the travel; the end's acceleration in reversed time is -a
        b = _monotone_c2(D, va0 * V, va1 * V, aa0 * A, aa1 * A, vb0 * V, vb1 * V, -ab1 * A, -ab0 * A, V, A, J)
        for x in np.linspace(va0, va1, 3):
            for p in np.linspace(aa0, aa1, 3):
                for y in np.linspace(vb0, vb1, 3):
                    for q in np.linspace(ab0, ab1, 3):
                        for DD in (D, 1.2 * D):
                            t = _ruckig(DD, x * V, p * A, y * V, q * A, V, A, J)
                            if np.isfinite(t):
                                checked += 1
                                assert b <= t * (1 + 1e-9), (V, A, J, D, DD, va0, va1, aa0, aa1, vb0, vb1, ab0,
                                                             ab1, x, p, y, q, b, t)
    return checked


def test_a_c2_monotone_window_is_below_the_time_optimal_profile_from_every_state_of_its_boxes():
    """_monotone_c2 (the velocity's peak: interior, at the start or at the end) against
    Ruckig between sampled states of random boxes, limits over four decades."""
    assert _check_monotone_c2(np.random.default_rng(64), 120) > 5000


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(20))
def test_many_c2_monotone_windows_are_below_the_time_optimal_profiles(seed):
    assert _check_monotone_c2(np.random.default_rng(6400 + seed), 150) > 5000


def _check_c2_edge(rng, boxes):
    checked = 0
    for _ in range(boxes):
        V, A, J = 10.0 ** rng.uniform(-2, 2, 3)
        d = 10.0 ** rng.uniform(-3, 1.5) * (V * V / A if rng.uniform() < 0.5 else 1.0)
        (u0, u1), (a0, a1) = _c2_box(rng, 0.3), _c2_box(rng, 1.0)
        b = _to_zero(d, u0 * V, u1 * V, a0 * A, a1 * A, V, A, J, 0.0)
        for x in np.linspace(u0, u1, 3) * V:
            for p in np.linspace(a0, a1, 3) * A:
                best = min(_ruckig(D, x, p, 0.0, ae, V, A, J) for D in d * np.array([1.0, 1.05, 1.3, 2.0])
                           for ae in np.linspace(-A, A, 9) * (1 - 1e-9))
                if np.isfinite(best):
                    checked += 1
                    assert b <= best * (1 + 1e-9), (V, A, J, d, u0, u1, a0, a1, x, p, b, best)
    return checked


def test_a_c2_edge_is_below_the_time_optimal_profile_from_every_state_of_its_box():
    """_to_zero in C2 (with the interior peak's rise from the box, _peaked) against Ruckig
    from sampled states of random boxes to rest beyond d, limits over four decades."""
    assert _check_c2_edge(np.random.default_rng(65), 250) > 1000


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(10))
def test_many_c2_edges_are_below_the_time_optimal_profiles(seed):
    assert _check_c2_edge(np.random.default_rng(6500 + seed), 300) > 1200


def test_a_finer_grid_never_lowers_the_report_case_much_and_every_grid_is_below_the_best_known():
    p = puma_problem()
    via, lim = p.via_points, p.limits
    for grid in ((2, 1), (8, 2), (24, 4)):
        c1 = coupled_lower_bound(via, lim.velocity, lim.acceleration, grid=(grid[0], 1))
        c2 = coupled_lower_bound(via, lim.velocity, lim.acceleration, lim.jerk, grid=grid)
        assert c1 <= 13.151 and c2 <= 16.032
    assert c1 >= 12.88 and c2 >= 15.2  # the 24 x 4 grid


# --- against verified plans of random problems ------------------------------------------------

def _stop_plan_time(prob: Problem) -> float:
    """The time of a plan stopping at every via-point: per segment the slowest joint's
    time-optimal move (from the start state, to the end state), the others waiting at rest.
    inf when a boundary state has no such move."""
    via, lim = prob.via_points, prob.limits
    n, N = via.shape
    z = np.zeros(N)
    v = [z] * n
    a = [z] * n
    if prob.start_velocity is not None:
        v[0] = np.asarray(prob.start_velocity, float)
    if prob.end_velocity is not None:
        v[-1] = np.asarray(prob.end_velocity, float)
    if prob.start_acceleration is not None:
        a[0] = np.asarray(prob.start_acceleration, float)
    if prob.end_acceleration is not None:
        a[-1] = np.asarray(prob.end_acceleration, float)
    if n == 2 and prob.moving_ends:
        return np.inf  # one segment between two moving states: no waiting
    total = 0.0
    for k in range(n - 1):
        seg = 0.0
        for j in range(N):
            if prob.continuity == "C2":
                t = _ruckig(via[k + 1, j] - via[k, j], v[k][j], a[k][j], v[k + 1][j], a[k + 1][j],
                            lim.velocity[j], lim.acceleration[j], lim.jerk[j])
            else:
                t = float(min_time_c1(via[k, j], v[k][j], via[k + 1, j], v[k + 1][j], lim.velocity[j],
                                      lim.acceleration[j]))
            seg = max(seg, t)
        total += seg
    return total


def _mixed_problem(rng, continuity: str, search: bool, refine: bool = False, moving: bool = False) -> Problem:
    """3-8 via-points, 1-4 joints, limits over two decades; some joints holding still, some
    moving a thousandth of the others; with ``moving`` a start and an end state."""
    n, N = int(rng.integers(3, 9)), int(rng.integers(1, 5))
    via = rng.uniform(-2, 2, (n, N))
    kind = rng.uniform(size=N)
    via[:, kind < 0.15] = 0.3  # holding still
    tiny = (kind >= 0.15) & (kind < 0.3)
    via[:, tiny] = 1e-3 * via[:, tiny]
    scale = 10.0 ** rng.uniform(-1, 1, 3)
    V, A, J = rng.uniform(0.3, 2, N) * scale[0], rng.uniform(0.3, 2, N) * scale[1], rng.uniform(0.3, 3, N) * scale[2]
    lim = Limits(V, A, J, np.full(N, -np.inf), np.full(N, np.inf))
    kw = {}
    if moving:
        for end in ("start", "end"):
            if rng.uniform() < 0.75:
                vel = rng.uniform(-0.8, 0.8, N) * V * (rng.uniform(size=N) < 0.8)
                kw[f"{end}_velocity"] = vel
                if continuity == "C2":
                    room = np.sqrt(np.maximum(2.0 * J * (V - np.abs(vel)), 0.0))  # keeps |v| <= V reachable
                    kw[f"{end}_acceleration"] = rng.uniform(-1, 1, N) * np.minimum(A, room) * 0.8
    return Problem(via, lim, continuity=continuity, search=SearchOptions(enabled=search), refine=refine, **kw)


def _check_bounds_below_plans(seed: int, continuity: str, moving: bool, refine: bool) -> None:
    made = []
    for search in (True, False):
        try:
            made.append(_mixed_problem(np.random.default_rng(seed), continuity, search, moving=moving))
        except PlannerError:
            return  # a boundary state refused (beyond a limit): nothing to bound
    if refine and refine_pkg.available():
        made.append(_mixed_problem(np.random.default_rng(seed), continuity, True, refine=True, moving=moving))
    stop = _stop_plan_time(made[0])
    for prob in made:
        try:
            p = plan_verified(prob)
        except PlannerError:
            continue
        sync = p.lower_bound_synchronised
        assert sync is not None
        if not prob.moving_ends:
            assert sync >= max(p.lower_bound_per_joint) * (1 - 1e-12)
        assert p.lower_bound >= max(sync, max(p.lower_bound_per_joint))
        assert sync <= p.total_time * (1 + 1e-12), (seed, sync, p.total_time)
        assert sync <= stop * (1 + 1e-9), (seed, sync, stop)


@pytest.mark.parametrize("seed", range(16))
@pytest.mark.parametrize("continuity", ["C1", "C2"])
@pytest.mark.parametrize("moving", [False, True])
def test_the_bound_is_below_every_verified_plan_with_moving_ends_tiny_and_still_joints(seed, continuity, moving):
    _check_bounds_below_plans(7000 + seed, continuity, moving, refine=seed % 4 == 0)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(1500))
@pytest.mark.parametrize("continuity", ["C1", "C2"])
@pytest.mark.parametrize("moving", [False, True])
def test_many_random_bounds_are_below_every_verified_plan(seed, continuity, moving):
    case = (20000 + seed, continuity, moving)
    if case not in OPEN_C2_EXCESS:
        _check_bounds_below_plans(20000 + seed, continuity, moving, refine=seed % 10 == 0)
        return
    # strict: the test fails once the planner plans these (then drop them from the set)
    with pytest.raises(AssertionError, match="reaches 1.000000 x its limit"):
        _check_bounds_below_plans(20000 + seed, continuity, moving, refine=seed % 10 == 0)
    pytest.xfail(OPEN_C2_EXCESS[case])


# Open planner bugs found by this run (not the bound's), pinned strictly until fixed. Found and
# fixed: seeds 20075 and 20378 in C2, a connection's end correction 6e-9 V past V between
# states at +V and -V (and 1.1e-9 A past A): such a connection now turns its end pairs into
# stops (planner.ocqs.compensation); they are the first cases of the run below.
OPEN_C2_EXCESS: dict = {}


def test_a_problem_asked_twice_gets_the_same_bounds_in_its_own_array():
    from planner.plan import bounds_of

    prob = puma_problem()
    first, again = bounds_of(prob), bounds_of(prob)
    assert first[1:] == again[1:] and first[0] is not again[0]
    np.testing.assert_array_equal(first[0], again[0])
    assert bounds_of(puma_problem(continuity="C2"))[1] > first[1]  # another problem, its own bound


def test_a_repeated_via_point_keeps_the_bound_below_the_plan():
    # found by hypothesis (tests/planner/test_moving_ends.py): with via-points 1 and 2 equal
    # the bound said 3.93 s of a problem planned and verified in 3.59 s; the bound is taken on
    # the via-points with the repeat merged, as the planner plans them
    from planner.wire import PlanRequest, plan_request
    from tests.helpers.responses import assert_response_verified

    body = {"robot": None, "via_points": [[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            "sample_rate": 0, "limits": {"velocity": [1.0, 2.0, 0.5], "acceleration": [2.0, 1.0, 3.0],
                                         "jerk": [10.0, 5.0, 20.0],
                                         "position": {"lower": [-3.0] * 3, "upper": [3.0] * 3}}}
    for continuity in ("C1", "C2"):
        resp = plan_request(PlanRequest.model_validate({**body, "continuity": continuity}))
        assert_response_verified(resp.model_dump(mode="json"), {**body, "continuity": continuity})
        merged = plan_request(PlanRequest.model_validate({**body, "continuity": continuity,
                                                          "via_points": [body["via_points"][i] for i in (0, 1, 3)]}))
        assert resp.report.lower_bound <= resp.total_time
        assert resp.report.lower_bound_synchronised == merged.report.lower_bound_synchronised


@pytest.mark.parametrize("case", [(20075, "C2", False), (20378, "C2", False), (20378, "C2", True)])
def test_the_c2_plans_once_past_a_limit_are_verified_and_above_the_bound(case):
    seed, continuity, moving = case
    _check_bounds_below_plans(seed, continuity, moving, refine=False)
