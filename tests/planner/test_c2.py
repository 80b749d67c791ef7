"""continuity "C2": acceleration continuous and |jerk| within limits everywhere."""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner import InvalidProblem, Limits, PlannerError, Problem, SearchOptions, plan, verify
from planner.checks.bounds import vaj_lower_bound
from planner.robots import puma_dh
from tests.helpers.plans import PUMA_VIA_DEG, plan_verified, puma_limits

VEL, ACC, JERK = puma_dh.TABLE2_VELOCITY_DEG, puma_dh.TABLE2_ACCELERATION_DEG, puma_dh.TABLE2_JERK_DEG
RUCKIG_STOP_AND_GO = 24.915  # s, Ruckig 0.19.4 stopping at every via-point (issue 7)


@pytest.fixture(scope="module")
def c2_plan():
    return plan_verified(Problem(np.deg2rad(PUMA_VIA_DEG), puma_limits(), continuity="C2"))


def test_puma_c2_plan_is_verified_with_continuous_acceleration(c2_plan):
    v = c2_plan.verification
    assert v.ok, v.violations
    assert max(v.max_acceleration_jump) < 1e-8  # rad/s^2: no jump anywhere
    assert max(v.max_ratio["jerk"]) <= 1 + 1e-9


def test_puma_c2_plan_beats_stopping_at_every_via_point(c2_plan):
    assert c2_plan.total_time < RUCKIG_STOP_AND_GO
    assert c2_plan.total_time >= c2_plan.lower_bound


def test_jerk_aware_lower_bound_of_the_report_case():
    # joint 4's five stretches, each at rest at its reversals with the acceleration free
    lim = puma_limits()
    b = vaj_lower_bound(np.deg2rad(PUMA_VIA_DEG), lim.velocity, lim.acceleration, lim.jerk)
    assert b.max() == pytest.approx(13.60, abs=0.01) and int(np.argmax(b)) == 3


def test_c1_plan_fails_the_c2_verifier():
    p = plan(Problem(np.deg2rad(PUMA_VIA_DEG), puma_limits()))
    assert p.verification.ok
    as_c2 = dataclasses.replace(p.problem, continuity="C2")
    v = verify(p.trajectory, as_c2)
    assert not v.ok and any("C2: acceleration jumps" in x for x in v.violations)


def test_unknown_continuity_is_invalid():
    with pytest.raises(InvalidProblem) as e:
        Problem(np.deg2rad(PUMA_VIA_DEG), puma_limits(), continuity="C3")
    assert e.value.field == "continuity"


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(1, 4), st.integers(2, 8), st.integers(0, 2**32 - 1), st.sampled_from(["constrained", "unconstrained"]),
       st.booleans())
def test_random_c2_problems_are_verified_or_refused(N, n, seed, mode, search):
    rng = np.random.default_rng(seed)
    scale = 10.0 ** rng.uniform(-1, 1)
    lim = Limits(rng.uniform(0.5, 2, N) / scale, rng.uniform(0.5, 2, N) / scale ** 2, rng.uniform(0.5, 2, N) / scale ** 3,
                 np.full(N, -3.0), np.full(N, 3.0))
    via = rng.uniform(-2.5, 2.5, size=(n, N))
    try:
        p = plan(Problem(via, lim, mode=mode, continuity="C2", search=SearchOptions(enabled=search)))
    except PlannerError:
        return
    assert p.verification.ok, p.verification.violations
    assert np.isfinite(p.total_time) and p.total_time >= p.lower_bound * (1 - 1e-9)


def test_short_jerk_limited_connection_ends_exactly_on_its_via_point():
    # Found by the property test above: Ruckig meets a target position only to about 1e-8;
    # the last connection here is short, so the miss must be removed by re-aiming, not by a
    # velocity-changing correction (which would leave the joint not quite at rest).
    rng = np.random.default_rng(753)
    scale = 10.0 ** rng.uniform(-1, 1)
    lim = Limits(rng.uniform(0.5, 2, 2) / scale, rng.uniform(0.5, 2, 2) / scale ** 2, rng.uniform(0.5, 2, 2) / scale ** 3,
                 np.full(2, -3.0), np.full(2, 3.0))
    via = rng.uniform(-2.5, 2.5, size=(4, 2))
    p = plan(Problem(via, lim, mode="unconstrained", continuity="C2"))
    assert p.verification.ok, p.verification.violations
    assert p.verification.max_via_error < 1e-9


def test_c2_plans_in_parallel_threads_are_identical():
    """The server plans in several threads: every thread has its own Ruckig instance (one
    shared instance's input buffers could be overwritten between a thread's set-up and its
    solve)."""
    from tests.helpers.plans import in_threads

    via = np.deg2rad(PUMA_VIA_DEG)
    ref = plan(Problem(via, puma_limits(), continuity="C2"))
    out = in_threads(lambda: plan(Problem(via, puma_limits(), continuity="C2")).total_time, repeats=2)
    assert out == [ref.total_time] * 6


def test_connection_sums_are_numpys_to_the_bit():
    """The connections' phases are summed in Python (numpy's per-call cost on seven numbers
    was most of a connection's): the sums must be numpy's own, pairwise from 8 terms on, or
    the pieces and the end correction's decisions would change."""
    from planner.connections.c2 import _sum

    rng = np.random.default_rng(17)
    for n in range(1, 25):
        for _ in range(200):
            x = 10.0 ** rng.uniform(-12, 6, n) * rng.choice([1.0, -1.0], n)
            assert _sum(x.tolist()) == float(np.sum(x))


@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-3.0, 3.0),
       st.sampled_from([-0.1, -1e-3, -1e-6, -1e-9, 1e-9, 1e-7, 1e-5, 1e-3, 0.1, 0.5]), st.floats(-2.0, 2.0), st.booleans())
def test_duration_only_solves_refuse_what_the_full_solve_refuses(u, a0, vb, ab, d, gap, log_j, timed):
    """A solve for a duration alone reads Ruckig's profile (did it brake first?) only for a
    state near the velocity limit: it must refuse exactly the connections the full solve
    refuses, and agree with it on the duration otherwise. States near V with the acceleration
    pushing outward, the cases where Ruckig brakes."""
    from planner.connections.c2 import NoConnection, _solver

    V, A, J = 1.0, 2.0, 10.0 ** log_j
    # |v| + a^2 / (2 J) = V (1 - gap): inside the limit or (gap < 0) beyond it; or v at 0.99 V
    va = (1.0 - gap) * V - (a0 * A) ** 2 / (2.0 * J) if u > 0.5 else 0.99 * V
    if va < -V:
        return
    args = (0.0, va, a0 * A, d, vb * V, ab * A, V, A, J, 1.5 if timed else None)
    got = {}
    for full in (True, False):
        try:
            r = _solver().solve(*args, full=full)
            got[full] = r.duration if full else r
        except NoConnection as exc:
            got[full] = "refused" if "within V" in str(exc) else "failed"
    assert got[True] == got[False]
