"""The lower bounds of planner.checks.bounds: the C2 (jerk-aware) bound is a theorem in closed form
(docs/ALGORITHM.md, "Lower bound"). These tests check it against an independent 50-digit
evaluation, against Ruckig's time-optimal profiles, against the v+a bound and stopping at
every reversal, for monotonicity in every limit, and against verified plans."""

from __future__ import annotations

from decimal import Decimal, getcontext

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.checks.bounds import MARGIN, stretch_time_c2, turning_values, va_lower_bound, vaj_lower_bound
from planner.connections.c2 import min_time as min_time_c2
from planner.connections.table import NoConnection
from planner.errors import PlannerError
from planner.problem import Limits, Problem, SearchOptions
from tests.helpers.plans import PUMA_VIA_DEG, limits, plan_verified, puma_limits, puma_problem


def test_the_margin_covers_the_verifiers_limit_tolerance():
    from planner.checks.verify import LIMIT_RTOL

    assert MARGIN >= LIMIT_RTOL + 1e-12

HYP = dict(deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow])


def decades(lo, hi):
    return st.floats(lo, hi).map(lambda x: 10.0 ** x)


# --- an independent evaluation of the theorem in 50-digit arithmetic ------------------------

def _reference_time(d, V, A, J, k) -> Decimal:
    """The stretch's minimum time from the theorem's phases, in Decimal: the rises' durations
    and displacements integrated from their acceleration profiles (not the closed forms the
    planner uses), the peak found by bisection on the displacement itself."""
    getcontext().prec = 50
    d, V, A, J = (Decimal(repr(float(x))) for x in (d, V, A, J))
    two = Decimal(2)

    def rest(w):  # a = min(J s, A, J (t - s)): ramps of A' = min(A, sqrt(w J)), a hold between
        a = min(A, (w * J).sqrt())
        t = 2 * a / J + (w - a * a / J) / a
        return t, w * t / 2  # the profile is point-symmetric about its midpoint

    def free(w):  # a = min(A, J (t - s)): a hold at a0 = min(A, sqrt(2 w J)), then a ramp
        a = min(A, (two * w * J).sqrt())
        hold = (w - a * a / (2 * J)) / a
        ramp = a / J
        # the hold covers a hold^2 / 2; the ramp starts at a * hold and adds a r - J r^2 / 2
        x = a * hold * hold / 2 + a * hold * ramp + a * ramp * ramp / 2 - J * ramp ** 3 / 6
        return hold + ramp, x

    def phases(w):
        ts, xs = rest(w)
        tf, xf = free(w)
        return k * ts + (2 - k) * tf, k * xs + (2 - k) * xf

    tV, xV = phases(V)
    if xV <= d:
        return tV + (d - xV) / V
    lo, hi = Decimal(0), V
    for _ in range(170):
        mid = (lo + hi) / 2
        if phases(mid)[1] < d:
            lo = mid
        else:
            hi = mid
    return phases(hi)[0]


@settings(max_examples=300, **HYP)
@given(decades(-3, 3), decades(-2, 2), decades(-2, 2), decades(-2, 2), st.integers(0, 2))
def test_closed_form_agrees_with_a_50_digit_evaluation(d, V, A, J, k):
    exact = _reference_time(d, V, A, J, k)
    got = float(stretch_time_c2(d, V, A, J, k))
    assert abs(Decimal(got) - exact) <= Decimal("1e-13") * exact, (got, exact)
    assert Decimal(got * (1.0 - MARGIN)) <= exact  # the margin covers the rounding


def test_closed_form_is_continuous_at_its_regime_boundaries():
    # units A = J = 1: the rises change shape at w = 1/2 (free end) and w = 1 (end at rest);
    # the peaks there cover these distances (d) and the cruise starts where d reaches V's
    A = J = 1.0
    for k, ds in ((0, [2 / 3]), (1, [0.5 ** 1.5 + 1 / 3, 47 / 24]), (2, [2.0])):
        for d in ds:
            below, at, above = stretch_time_c2(np.array([d * (1 - 1e-13), d, d * (1 + 1e-13)]), 1e3, A, J, k)
            assert below <= at <= above and above - below < 1e-11
    for k in (0, 1, 2):
        for V in (0.1, 0.7, 3.0):  # increasing in d over six decades, cruise or not
            t = stretch_time_c2(np.geomspace(1e-3, 1e3, 4001), V, A, J, k)
            assert np.all(np.diff(t) > 0)


# --- against Ruckig's time-optimal profiles -------------------------------------------------

def _ruckig(d, a0, a1, V, A, J):
    try:
        return min_time_c2(0.0, 0.0, a0, d, 0.0, a1, V, A, J)
    except NoConnection:  # from v = 0 this acceleration cannot be kept within |v| <= V
        return np.inf


@pytest.mark.parametrize("k", [0, 1, 2])
def test_a_stretch_takes_at_least_the_bound_and_ruckig_attains_it(k):
    # Hundreds of random stretches with limits over four decades: Ruckig's time-optimal
    # profile for every end acceleration on a grid (a = 0 where the end is at rest; where it
    # is free, the sign a reversal allows: accelerating out of the start, decelerating into
    # the end) never beats the bound, and between the theorem's end accelerations
    # +-min(A, sqrt(2 w J)) it takes the bound's time: the bound is the exact minimum.
    rng = np.random.default_rng(100 + k)
    grid = np.linspace(0.0, 1.0, 11 if k == 0 else 41)
    gaps = []
    for _ in range(120 if k == 0 else 200):
        d, V, A, J = 10.0 ** rng.uniform(-2, 2), *(10.0 ** rng.uniform(-2, 2, 3))
        T = float(stretch_time_c2(d, V, A, J, k)) * (1.0 - MARGIN)
        ends0 = grid * A if k == 0 else [0.0]
        ends1 = grid * A if k <= 1 else [0.0]
        best = min(_ruckig(d, x, -y, V, A, J) for x in ends0 for y in ends1)
        assert best >= T, (d, V, A, J, T, best)
        # the theorem's profile: peak w = min(V, the peak whose rises cover d)
        w = _peak_of(d, V, A, J, k)
        a = min(A, np.sqrt(2.0 * w * J)) * (1.0 - 1e-7)  # just inside the limits, for Ruckig
        at = _ruckig(d, a if k == 0 else 0.0, -a if k <= 1 else 0.0, V, A, J)
        assert at == pytest.approx(T, rel=1e-6), (d, V, A, J)
        gaps.append(best / T - 1.0)
    print(f"k={k}: the grid's best is {np.median(gaps):.2%} above the bound (median), {max(gaps):.2%} at most")


def _peak_of(d, V, A, J, k):
    """The theorem's peak velocity: the smallest w whose rises and cruise fit the bound."""
    lo, hi = 0.0, V
    T = float(stretch_time_c2(d, V, A, J, k))
    for _ in range(100):  # the bound with V lowered to w rises as w falls below the peak
        m = 0.5 * (lo + hi)
        if float(stretch_time_c2(d, m, A, J, k)) > T * (1 + 1e-12):
            lo = m
        else:
            hi = m
    return hi


def test_long_cruises_in_closed_form():
    # V and A both reached, both ends at rest: the classic double S, d/V + V/A + A/J
    d, V, A, J = 10.0, 1.0, 2.0, 4.0
    assert float(stretch_time_c2(d, V, A, J, 2)) == pytest.approx(d / V + V / A + A / J, rel=1e-14)
    # both ends free (a = +A at the start, -A at the end): only the ramps into and out of
    # the cruise cost time, d/V + V/A + A^3 / (12 J^2 V)
    assert float(stretch_time_c2(d, V, A, J, 0)) == pytest.approx(d / V + V / A + A ** 3 / (12 * J * J * V), rel=1e-14)


# --- the joint's bound ----------------------------------------------------------------------

def test_the_case_whose_old_bound_was_above_a_verified_plan():
    # Joint 1 goes 0 -> 1 -> -1 with V = 1, A = 100, J = 1: from rest only accelerations
    # below sqrt(2 V J) keep |v| <= V, so the old grid of reversal accelerations (0, 0.1 A,
    # ...) missed the optimum and gave 7.175 s, above this verified 6.238 s plan.
    via = np.zeros((3, 6))
    via[:, 0] = [0.0, 1.0, -1.0]
    p = plan_verified(Problem(via, limits(6, velocity=1.0, acceleration=100.0, jerk=1.0),
                              continuity="C2", refine=True))
    assert p.lower_bound <= p.total_time and p.lower_bound < 6.238
    # stretch 0 -> 1 (rest, then free): peak w with (1 + 2 sqrt(2) / 3) w^1.5 = 1 in 3.414 sqrt(w);
    # stretch 1 -> -1 (free, then rest): V reached, 2 + 1 + sqrt(2) / 3 s
    w = (1.0 / (1.0 + 2.0 * np.sqrt(2.0) / 3.0)) ** (2.0 / 3.0)
    assert p.lower_bound == pytest.approx((2.0 + np.sqrt(2.0)) * np.sqrt(w) + 3.0 + np.sqrt(2.0) / 3.0, rel=4 * MARGIN)
    # A does not matter once A^2 / 2J exceeds V; lowering it to 1 raises the bound
    b = {A: vaj_lower_bound(via, np.ones(6), np.full(6, A), np.ones(6))[0] for A in (1.0, 10.0, 100.0)}
    assert b[100.0] == pytest.approx(b[10.0], rel=1e-14) and b[1.0] > b[10.0]


def _random_joint_data(rng, n, N):
    via = rng.uniform(-2.0, 2.0, size=(n, N))
    via[:, rng.uniform(size=N) < 0.2] = 0.5  # some joints never move
    V, A, J = (10.0 ** rng.uniform(-1.5, 1.5, N) for _ in range(3))
    return via, V, A, J


@settings(max_examples=200, **HYP)
@given(st.integers(2, 9), st.integers(1, 4), st.integers(0, 2**32 - 1), st.sampled_from(["V", "A", "J"]),
       st.floats(0.0, 3.0))
def test_raising_a_limit_never_raises_the_bound(n, N, seed, which, log_factor):
    via, V, A, J = _random_joint_data(np.random.default_rng(seed), n, N)
    lims = dict(V=V, A=A, J=J)
    before = vaj_lower_bound(via, lims["V"], lims["A"], lims["J"])
    lims[which] = lims[which] * 10.0 ** log_factor
    after = vaj_lower_bound(via, lims["V"], lims["A"], lims["J"])
    assert np.all(after <= before * (1 + 1e-13)), (which, before, after)


@settings(max_examples=300, **HYP)
@given(decades(-3, 3), decades(-2, 2), decades(-2, 2), decades(-2, 2), st.integers(0, 2),
       st.sampled_from([1, 2, 3]), st.floats(0.0, 3.0))
def test_one_stretch_is_monotone_in_every_limit(d, V, A, J, k, which, log_factor):
    lim = [V, A, J]
    before = float(stretch_time_c2(d, *lim, k))
    lim[which - 1] *= 10.0 ** log_factor
    assert float(stretch_time_c2(d, *lim, k)) <= before * (1 + 1e-13)


def test_between_the_v_a_bound_and_stopping_at_every_reversal():
    # Any C2 trajectory is C1-feasible, so the jerk-aware bound is at least the v+a bound; it
    # is at most a trajectory's time: Ruckig from rest to rest (a = 0) over every stretch.
    rng = np.random.default_rng(7)
    for _ in range(60):
        via, V, A, J = _random_joint_data(rng, int(rng.integers(2, 9)), int(rng.integers(1, 4)))
        b = vaj_lower_bound(via, V, A, J)
        assert np.all(b >= va_lower_bound(via, V, A) * (1 - MARGIN) * (1 - 1e-12))
        for j in range(via.shape[1]):
            steps = np.abs(np.diff(turning_values(via[:, j])))
            if len(steps) == 0:
                assert b[j] == 0.0  # a joint that never moves
                continue
            stop_and_go = sum(min_time_c2(0.0, 0.0, 0.0, s, 0.0, 0.0, V[j], A[j], J[j]) for s in steps)
            assert 0.0 < b[j] <= stop_and_go * (1 + 1e-9)
    # with J far above A^2 / V the jerk hardly matters: both bounds meet
    via = np.array([[0.0], [2.0], [-1.0], [0.5]])
    assert vaj_lower_bound(via, [1.0], [1.0], [1e9])[0] == pytest.approx(va_lower_bound(via, [1.0], [1.0])[0], rel=1e-8)


def test_the_report_case_in_c2():
    lim = puma_limits()
    via = np.deg2rad(PUMA_VIA_DEG)
    b = vaj_lower_bound(via, lim.velocity, lim.acceleration, lim.jerk)
    va = va_lower_bound(via, lim.velocity, lim.acceleration)
    print(f"report's case: C2 bound {b.max():.4f} s (joint {int(np.argmax(b)) + 1}), v+a bound {va.max():.4f} s")
    assert va.max() == pytest.approx(11.253, abs=5e-4)
    assert va.max() < b.max() < 16.032  # the v+a bound, the best known C2 plan (a general NLP)
    assert b.max() == pytest.approx(13.5983, abs=1e-4) and int(np.argmax(b)) == 3
    p = plan_verified(puma_problem(continuity="C2", search=False))
    assert max(p.lower_bound_per_joint) == pytest.approx(b.max(), rel=1e-15)
    assert p.lower_bound == max(b.max(), p.lower_bound_synchronised) and p.total_time >= p.lower_bound


# --- against verified plans -----------------------------------------------------------------

def _random_c2_problem(seed, mode, refine):
    rng = np.random.default_rng(seed)
    n, N = int(rng.integers(2, 9)), int(rng.integers(1, 4))
    via = rng.uniform(-2.5, 2.5, size=(n, N))
    V, A, J = (10.0 ** rng.uniform(-1, 1, N) for _ in range(3))
    lim = Limits(V, A, J, np.full(N, -3.0), np.full(N, 3.0))
    return Problem(via, lim, mode=mode, continuity="C2", refine=refine,
                   search=SearchOptions(enabled=bool(rng.integers(0, 2))))


def _check_plans(seeds):
    planned, closest = 0, np.inf
    for seed in seeds:
        for mode in ("constrained", "unconstrained"):
            for refine in (False, True):
                try:
                    p = plan_verified(_random_c2_problem(seed, mode, refine))
                except PlannerError:
                    continue
                planned += 1
                # The margin covers the verifier's limit tolerance, so not even a plan at the
                # optimum, within its limits to 1e-9, is below the bound. (Its tolerance for
                # acceleration jumps, 1e-7 A, could in principle let one through.)
                assert p.total_time >= p.lower_bound, (seed, mode, refine, p.total_time, p.lower_bound)
                # each joint is at rest again at its last via instant (then it dwells)
                ends = np.asarray(p.trajectory.via_times)[:, -1]
                assert np.all(np.asarray(p.lower_bound_per_joint) <= ends), (seed, mode, refine)
                closest = min(closest, p.total_time / p.lower_bound)
    print(f"{planned} verified plans, the closest at 1 + {closest - 1:.3g} times its bound")
    assert planned >= len(seeds) * 2  # most problems are planned, not refused


def test_no_verified_plan_is_below_the_bound():
    _check_plans(range(6))


@pytest.mark.slow
def test_no_verified_plan_is_below_the_bound_many():
    _check_plans(range(1000, 1080))
