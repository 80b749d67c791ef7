"""The synchronised lower bound (constrained mode): a theorem, never above a verified plan.

docs/ALGORITHM.md, "The synchronised bound": windows of consecutive segments take every
joint at least its window time, disjoint windows follow each other in time, and the best
chain of them is computed exactly (the optimum of the window LP).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from planner.checks.bounds import (
    MARGIN,
    _longest_chain,
    _turning_rows,
    _window_times,
    edge_time,
    synchronised_lower_bound,
    va_lower_bound,
    windows,
)
from planner.problem import Limits, Problem, SearchOptions
from tests.helpers.plans import plan_verified, puma_problem

REFINED_C1 = 13.156  # s, the report's case refined (docs/REPRODUCTION.md); the best known 13.151 s


def test_the_report_case_is_bounded_at_12_59_s_and_the_refined_plan_within_1_045():
    p = plan_verified(puma_problem(refine=True))
    assert 12.59 <= p.lower_bound_synchronised <= 13.151
    assert p.lower_bound == p.lower_bound_synchronised
    assert p.total_time == pytest.approx(REFINED_C1, abs=1e-3)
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
