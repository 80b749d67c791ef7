"""Properties of the planner over random problems (hypothesis).

Random problems: N = 1..7 joints, n = 2..30 via-points, limits spread over several orders of
magnitude per joint and per quantity, random position bounds, via-points anywhere within
them (on the bounds too), some rows repeated, some joints that never move, sometimes given
intervals, both modes, search on and off. Every plan goes through the verifier.

The default run is sized to stay well under a minute on two cores and draws the limits of
one random time scale (well conditioned, yet spanning many orders of magnitude); ``-m slow``
runs a bigger variant with every limit drawn independently.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, event, given, note, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from planner.errors import InfeasibleProblem, InvalidProblem
from planner.plan import plan
from planner.problem import Limits, Problem, SearchOptions
from tests.helpers.plans import assert_verified

SETTINGS = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@st.composite
def problem_inputs(draw, max_n=30, max_N=7, independent_limits=False):
    """Keyword arguments of a random Problem (without mode and search), as plain arrays, so
    that a fresh Problem (and Limits) can be built from them for each mode.

    By default the limits are those of a random time scale c (10^-2 .. 10^2 s: velocity
    ~ 1/c, acceleration ~ 1/c^2, jerk ~ 1/c^3, so the jerk limit alone spans 10^-7 .. 10^7)
    times a factor of 10^-1 .. 10^1 per joint and quantity. With ``independent_limits``
    every limit is drawn on its own from 10^-3 .. 10^4, which also makes problems where a
    very large acceleration limit meets a very small velocity limit in a plan thousands of
    seconds long.
    """
    N = draw(st.integers(1, max_N), label="N")
    n = draw(st.integers(2, max_n), label="n")
    if independent_limits:
        exponent = hnp.arrays(float, N, elements=st.floats(-3.0, 4.0), fill=st.nothing())
        velocity = 10.0 ** draw(exponent, label="log10 velocity")
        acceleration = 10.0 ** draw(exponent, label="log10 acceleration")
        jerk = 10.0 ** draw(exponent, label="log10 jerk")
    else:
        c = 10.0 ** draw(st.floats(-2.0, 2.0), label="log10 time scale")
        spread = hnp.arrays(float, N, elements=st.floats(-1.0, 1.0), fill=st.nothing())
        velocity = 10.0 ** draw(spread, label="log10 velocity * c") / c
        acceleration = 10.0 ** draw(spread, label="log10 acceleration * c^2") / c**2
        jerk = 10.0 ** draw(spread, label="log10 jerk * c^3") / c**3
    lower = draw(hnp.arrays(float, N, elements=st.floats(-5.0, 0.0), fill=st.nothing()), label="lower")
    width = 10.0 ** draw(hnp.arrays(float, N, elements=st.floats(-2.0, 1.0), fill=st.nothing()), label="log10 width")
    upper = lower + width
    frac = draw(hnp.arrays(float, (n, N), elements=st.floats(0.0, 1.0), fill=st.nothing()), label="fractions")
    frac = np.where(frac < 1e-12, 0.0, frac)  # a subnormal fraction is a move the planner refuses (tested apart)
    via = np.clip(lower + frac * width, lower, upper)  # 0 and 1 put the via-point on a bound
    sometimes = st.sampled_from([False, False, False, False, True])  # about one in five
    repeat = draw(hnp.arrays(bool, n - 1, elements=sometimes, fill=st.nothing()), label="row repeats its predecessor")
    for i in np.flatnonzero(repeat) + 1:
        via[i] = via[i - 1]
    frozen = draw(hnp.arrays(bool, N, elements=sometimes, fill=st.nothing()), label="joint never moves")
    via[:, frozen] = via[0, frozen]
    intervals = None
    if draw(st.booleans(), label="intervals given"):
        log_h = hnp.arrays(float, n - 1, elements=st.floats(-2.0, 2.0), fill=st.nothing())
        intervals = 10.0 ** draw(log_h, label="log10 intervals")
    return dict(via_points=via, velocity=velocity, acceleration=acceleration, jerk=jerk, lower=lower, upper=upper,
                intervals=intervals)


def build(inputs, mode, search) -> Problem:
    lim = Limits(velocity=inputs["velocity"].copy(), acceleration=inputs["acceleration"].copy(),
                 jerk=inputs["jerk"].copy(), lower=inputs["lower"].copy(), upper=inputs["upper"].copy())
    h = None if inputs["intervals"] is None else inputs["intervals"].copy()
    return Problem(inputs["via_points"].copy(), lim, intervals=h, mode=mode, search=SearchOptions(enabled=search))


def has_motion(inputs) -> bool:
    return bool(np.any(inputs["via_points"] != inputs["via_points"][0]))


def plan_or_planner_error(prob):
    """A plan that passed the verifier gate, or None after an InvalidProblem/InfeasibleProblem.
    Any other exception propagates and fails the test."""
    event(f"N = {prob.N}, n {'<= 10' if prob.n <= 10 else '> 10'}")
    try:
        p = plan(prob)
    except (InvalidProblem, InfeasibleProblem) as e:
        note(f"planner error: {type(e).__name__}: {e}")
        event(f"planner error: {type(e).__name__}")
        return None
    assert_verified(p)
    return p


def reproducer(inputs, mode, search) -> str:
    """The drawn problem as Python code (full precision), for the failure report."""
    h = inputs["intervals"]
    return (f"Problem(np.array({inputs['via_points'].tolist()!r}), Limits(velocity={inputs['velocity'].tolist()!r}, "
            f"acceleration={inputs['acceleration'].tolist()!r}, jerk={inputs['jerk'].tolist()!r}, "
            f"lower={inputs['lower'].tolist()!r}, upper={inputs['upper'].tolist()!r}), "
            f"intervals={None if h is None else h.tolist()!r}, mode={mode!r}, search=SearchOptions(enabled={search!r}))")


def check_verified_plan_or_planner_error(inputs, mode, search):
    note(reproducer(inputs, mode, search))
    p = plan_or_planner_error(build(inputs, mode, search))
    if p is not None:
        assert np.isfinite(p.total_time)
        assert p.total_time >= p.lower_bound * (1 - 1e-9), f"{p.total_time} < lower bound {p.lower_bound}"


@settings(max_examples=60, **SETTINGS)
@given(inputs=problem_inputs(), mode=st.sampled_from(["constrained", "unconstrained"]), search=st.booleans())
def test_random_problem_gives_a_verified_plan_not_below_the_lower_bound_or_a_planner_error(inputs, mode, search):
    check_verified_plan_or_planner_error(inputs, mode, search)


@pytest.mark.slow
@settings(max_examples=300, **SETTINGS)
@given(inputs=problem_inputs(independent_limits=True), mode=st.sampled_from(["constrained", "unconstrained"]),
       search=st.booleans())
def test_many_random_problems_with_independent_limits_give_a_verified_plan_or_a_planner_error(inputs, mode, search):
    # Known to fail (planner bugs, see the regression tests at the end of test_edge_cases):
    # with a large acceleration limit against a small velocity limit in a long plan, stored
    # pieces overshoot |v| <= V, or leave velocity jumps, by 1e-9 .. 3e-7; and a resting
    # joint anchored at shared via instants can get a piece of negative duration (-4e-16 s).
    check_verified_plan_or_planner_error(inputs, mode, search)


@settings(max_examples=25, **SETTINGS)
@given(inputs=problem_inputs(max_n=12), search=st.booleans())
def test_random_unconstrained_plan_is_never_slower_than_the_constrained_plan(inputs, search):
    assume(has_motion(inputs))
    fast = plan_or_planner_error(build(inputs, "unconstrained", search))
    slow = plan_or_planner_error(build(inputs, "constrained", search))
    assume(fast is not None and slow is not None)
    assert fast.total_time <= slow.total_time * (1 + 1e-9), f"unconstrained {fast.total_time} > constrained {slow.total_time}"


@settings(max_examples=25, **SETTINGS)
@given(inputs=problem_inputs(max_n=12), mode=st.sampled_from(["constrained", "unconstrained"]), search=st.booleans())
def test_random_problem_with_motion_is_planned_without_error(inputs, mode, search):
    # Without torque limits every such problem is feasible (stop at every via-point), so the
    # planner must return a plan, not an error.
    assume(has_motion(inputs))
    p = plan(build(inputs, mode, search))
    assert_verified(p)


@settings(max_examples=25, **SETTINGS)
@given(inputs=problem_inputs(max_n=12), search=st.booleans())
def test_random_constrained_plan_passes_every_via_point_at_instants_shared_by_all_joints(inputs, search):
    assume(has_motion(inputs))
    p = plan_or_planner_error(build(inputs, "constrained", search))
    assume(p is not None)
    vt = p.trajectory.via_times
    assert np.array_equal(vt, np.broadcast_to(vt[0], vt.shape))
    pos = p.trajectory.evaluate(vt[0], 0)
    assert np.abs(pos - inputs["via_points"]).max() <= 1e-9


@settings(max_examples=15, **SETTINGS)
@given(inputs=problem_inputs(max_n=8))
def test_random_problem_without_motion_is_an_invalid_problem_naming_via_points(inputs):
    inputs["via_points"][:] = inputs["via_points"][0]
    with pytest.raises(InvalidProblem) as e:
        plan(build(inputs, "constrained", False))
    assert e.value.field == "via_points"


@settings(max_examples=25, **SETTINGS)
@given(inputs=problem_inputs(max_n=8), row=st.integers(0, 29), joint=st.integers(0, 6),
       above=st.booleans(), by=st.floats(1e-6, 10.0))
def test_random_via_point_outside_the_bounds_is_an_invalid_problem_naming_via_points(inputs, row, joint, above, by):
    via = inputs["via_points"]
    i, j = row % via.shape[0], joint % via.shape[1]
    via[i, j] = inputs["upper"][j] + by if above else inputs["lower"][j] - by
    with pytest.raises(InvalidProblem) as e:
        build(inputs, "constrained", True)
    assert e.value.field == "via_points"
