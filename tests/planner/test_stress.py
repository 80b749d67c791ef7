"""Stress: generated problems at the edges real programs reach (generators: tests/helpers/stress.py).

Long programs (C1 up to 1000 via-points, C2 up to 200), joints that move once and then hold
still or never move, repeated rows, limits spread over 12 decades, stretches of hours, tiny
moves next to large ones, joints far from zero, tight ranges; both modes, C1 and C2, with
and without the search and refine.

Every problem is planned in rad and in deg. In rad, 6 joints go the way of ``POST /plan``
and the command line (``PlanRequest.model_validate`` + ``plan_request``, robot puma600, no
dynamics, no samples), other joint counts through ``plan(Problem(...))`` with the verifier
run again on the trajectory (``tests.helpers.plans.assert_verified``); in deg always the
request (robot null when not 6 joints), every angle quantity times 180/pi, ``theta_div``
left out. For every plan:

- no exception but the planner's errors and pydantic's ``ValidationError``, each naming its
  field (``InternalError``, an exception that escaped the planner, counts as a crash); and
  since every generated problem is feasible (no torque limits, via-points within the bounds:
  stopping at every via-point is a trajectory) no error at all, except for a program without
  motion (all rows equal), an ``InvalidProblem`` naming ``via_points`` (also accepted for a
  pinned move of 2e-313 rad, ``Case.may_refuse``);
- the verifier passes it;
- its total time is at least ``bounds.va_lower_bound`` of the problem the planner received
  times (1 - 1e-12), and at least the reported ``lower_bound`` to 1e-12; with refine, the
  refined time (when kept) is not below the reported bound;
- separately: rad and deg plan the same total time to 1e-9 relative, plus what the rounding
  of the units can move it by (``_rounding_slack``: nothing for ordinary problems); with
  refine, the OCQS plan it starts from (IPOPT's iterates are not invariant under a rounding);
- separately, for problems without bounds: the same time with bounds of +-1e9 rad.

Default run: 36 small generated problems, the problems found (``stress.FOUND``, minimised)
and a few hypothesis examples, well under a minute. ``--runslow`` adds 2,400 seeded problems
of full size (and their rad/deg and bounds checks), 6 C2 programs of 100-200 via-points and
450 hypothesis examples: about 45 minutes on two busy cores.
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from pydantic import ValidationError

from planner.checks.bounds import rest_to_rest_time, va_lower_bound
from planner.errors import InternalError, InvalidProblem, PlannerError
from planner.plan import plan
from planner.wire import PUMA_EXAMPLE, PlanRequest, PlanResponse, plan_request
from tests.helpers import stress as sg
from tests.helpers.plans import assert_verified

RTOL_BOUND = 1e-12
RTOL_UNITS = 1e-9

FAST_SEEDS = range(36)
SLOW_SEEDS = range(1000, 3400)
LONG_C2_SEEDS = range(6)
# Seeds of the full-size generator that found a class (small problems: kept in the default run).
FOUND_SEEDS = ((1146, "walk"), (1152, "walk"), (1555, "hold"), (1040, "tiny_large"), (2951, "tiny_large"),
               # unconstrained C2, a C2 connection's end correction rounded away on a phase at a
               # jerk limit of 5.6e7 (a change of 1e-16 of it): a via miss of 5e-8 of a tiny range
               (1754, "tiny_large"), (3273, "tiny_large"), (3306, "decades"))

_times_of: dict[tuple, dict] = {}  # key -> check_case's times, kept for the units test
_judged: set = set()  # keys check_case has seen (passed or failed)


class Refused(AssertionError):
    """A feasible problem answered with an error."""


def _names_a_field(exc: Exception) -> bool:
    if isinstance(exc, ValidationError):
        return all(e.get("loc") for e in exc.errors())
    return isinstance(exc, InvalidProblem) and bool(exc.field)


def _plan_or_error(case: sg.Case, units: str = "rad"):
    """(plan or response, None) or (None, the planner's or pydantic's error); any other
    exception propagates (a bug)."""
    try:
        if units == "rad" and case.via_path == "direct":
            return plan(case.problem()), None
        return plan_request(PlanRequest.model_validate(case.request(units))), None
    except (PlannerError, ValidationError) as exc:
        return None, exc


def _expect_plan(case: sg.Case, result, exc, units):
    if exc is None:
        assert not case.no_motion, "a program without motion was planned"
        return result
    if isinstance(exc, InternalError):  # an exception escaped the planner, wrapped: a crash
        cause = exc.__cause__
        raise AssertionError(f"crash ({units}): {type(cause).__name__}: {cause}") from exc
    assert _names_a_field(exc) or not isinstance(exc, (ValidationError, InvalidProblem)), \
        f"error without a field: {type(exc).__name__}: {exc}"
    if case.no_motion or case.may_refuse:
        assert isinstance(exc, InvalidProblem) and exc.field == "via_points", f"{type(exc).__name__}: {exc}"
        return None
    raise Refused(f"feasible problem refused ({units}): {type(exc).__name__}: {exc}")


def _planned_problem(case: sg.Case, units: str):
    """The problem as the planner receives it: in deg the request's numbers converted back
    to rad (one rounding each way, which moves a via-point by an ulp: a tiny move between
    large positions changes relatively by far more than 1e-12)."""
    if units == "rad" and case.via_path == "direct":
        return case.problem()
    return PlanRequest.model_validate(case.request(units)).to_problem()


def _check_times(case: sg.Case, total: float, lower_bound: float, refine, units: str):
    prob = _planned_problem(case, units)
    va = float(va_lower_bound(prob.via_points, prob.limits.velocity, prob.limits.acceleration).max())
    assert total >= va * (1 - RTOL_BOUND), f"{units}: total time {total!r} below the v+a bound {va!r}"
    assert lower_bound <= total * (1 + RTOL_BOUND), f"{units}: lower_bound {lower_bound!r} above total time {total!r}"
    if case.refine:
        assert refine is not None, f"{units}: refine asked, no refine report"
        refined = refine.refined_time if refine.kept == "refined" else total
        assert lower_bound <= refined * (1 + RTOL_BOUND), \
            f"{units}: lower_bound {lower_bound!r} above the refined time {refined!r} (kept {refine.kept})"


def _times(result) -> tuple[float, float]:
    """(total time, time of the OCQS plan: the same without refine, refine's start with it)."""
    total = float(result.total_time)
    ref = result.report.refine if isinstance(result, PlanResponse) else result.refine
    return total, (float(ref.ocqs_time) if ref is not None else total)


def check_case(case: sg.Case, key=None) -> dict[str, tuple[float, float]]:
    """Every assertion of the module docstring but the units one; returns {units: _times}."""
    if key is not None:
        _judged.add(key)
    times = {}
    for units in ("rad", "deg"):
        result, exc = _plan_or_error(case, units)
        result = _expect_plan(case, result, exc, units)
        if result is None:
            continue
        if isinstance(result, PlanResponse):
            checks = result.report.checks
            assert checks.ok, f"{units}: verifier: " + "; ".join(checks.violations[:6])
            assert np.isfinite(result.total_time) and result.total_time > 0
            _check_times(case, result.total_time, result.report.lower_bound, result.report.refine, units)
        else:
            assert_verified(result)
            _check_times(case, result.total_time, result.lower_bound, result.refine, units)
        times[units] = _times(result)
    if key is not None:
        _times_of[key] = times
    return times


def check_units(case: sg.Case, key=None):
    """The same problem in deg plans the same total time as in rad, to 1e-9 relative (with
    refine: the OCQS plan it starts from; IPOPT's answer is compared by nothing but the
    bounds, since a local solver's iterates are not invariant under the rounding of units)."""
    times = _times_of.pop(key, None) if key is not None else None
    if times is None and key is not None and key in _judged:
        pytest.skip("the plan failed its other checks (test_generated_problem and the like report it)")
    if times is None:  # not planned by check_case before: plan both (errors judged as there)
        times = {}
        for units in ("rad", "deg"):
            result = _expect_plan(case, *_plan_or_error(case, units), units)
            if result is not None:
                times[units] = _times(result)
    if case.no_motion or (case.may_refuse and len(times) < 2):
        return
    assert len(times) == 2, "no plan to compare (check_case failed on this problem)"
    rad, deg = times["rad"][1], times["deg"][1]
    what = "OCQS time (refine's start)" if case.refine else "total time"
    slack = _rounding_slack(case, rad)
    assert abs(deg - rad) <= RTOL_UNITS * rad + slack, \
        f"{what}: rad {rad!r} s, deg {deg!r} s: {abs(deg - rad) / rad:.3g} relative (rounding allows {slack:.3g} s)"


def _rounding_slack(case: sg.Case, total: float) -> float:
    """Seconds by which the deg problem's rounding may legitimately move the total time.

    In deg the planner receives each number multiplied by 180/pi and back by pi/180, one
    rounding each way: a via-point moves by about an ulp, which changes a move d between
    two via-points by |dd| (relatively a lot for a tiny move between large positions: 1e-9
    rad at 1e3 rad changes by 1e-4 of itself), and a limit by a few 1e-16. A move's
    time changes by at most about its own minimum time (the rest-to-rest time, or the
    jerk-limited one, whichever is longer) times |dd| / d, and the plan by T times a
    limit's relative change: the sum over all moves and joints, times four (a via-point
    shapes the spline pieces of the moves on both sides of it, and the layout spline
    spreads a change over its neighbours: a joint at 2.2e5 rad moved its plan by 1.3 times the
    doubled sum). For ordinary problems this is below 1e-12 T, so the 1e-9 stands."""
    pr, pd = _planned_problem(case, "rad"), _planned_problem(case, "deg")
    dr, dd = np.diff(pr.via_points, axis=0), np.diff(pd.via_points, axis=0)
    lr, ld = pr.limits, pd.limits
    t = np.maximum(rest_to_rest_time(dr, lr.velocity, lr.acceleration), np.cbrt(32.0 * np.abs(dr) / lr.jerk))
    with np.errstate(divide="ignore", invalid="ignore"):
        rel = np.where(dr != 0, np.abs(dd - dr) / np.abs(dr), 0.0)
    lim = max(float(np.max(np.abs(b / a - 1.0))) for a, b in
              ((lr.velocity, ld.velocity), (lr.acceleration, ld.acceleration), (lr.jerk, ld.jerk)))
    return 4.0 * (float((t * rel).sum()) + lim * total)


def check_unbounded(case: sg.Case):
    """Without position bounds and with bounds of +-1e9 rad (which the motion never comes near)
    the direct path plans the same total time, to 1e-9 relative."""
    times = {}
    for huge in (False, True):
        try:
            result, exc = plan(case.problem(huge=huge)), None
        except (PlannerError, ValidationError) as e:
            result, exc = None, e
        result = _expect_plan(case, result, exc, "rad, " + ("+-1e9 bounds" if huge else "no bounds"))
        if result is None:
            return
        assert_verified(result)
        times[huge] = _times(result)[1]
    free, huge = times[False], times[True]
    assert abs(free - huge) <= RTOL_UNITS * free, \
        f"no bounds: {free!r} s, bounds +-1e9: {huge!r} s: {abs(free - huge) / free:.3g} relative"


def _failure_context(case: sg.Case) -> str:
    return f"{case.label()} ({', '.join(case.notes) or 'plain'})\n{case.repro()}"


def run(case: sg.Case, key=None):
    try:
        check_case(case, key)
    except AssertionError as e:
        raise AssertionError(f"{e}\n{_failure_context(case)}") from None
    except Exception as e:  # not the planner's or pydantic's error: a crash
        raise AssertionError(f"crash: {type(e).__name__}: {e}\n{_failure_context(case)}") from e


def run_units(case: sg.Case, key=None):
    try:
        check_units(case, key)
    except AssertionError as e:
        raise AssertionError(f"{e}\n{_failure_context(case)}") from None


def run_unbounded(case: sg.Case):
    if not case.unbounded:
        pytest.skip("this problem has position bounds")
    try:
        check_unbounded(case)
    except AssertionError as e:
        raise AssertionError(f"{e}\n{_failure_context(case)}") from None


# ---- pinned problems of the classes found -----------------------------------------------------


@pytest.mark.parametrize("mode", ["constrained", "unconstrained"])
def test_long_program_with_a_joint_that_moves_once_then_holds_still(mode):
    # n = 180: joint 0 moves 0.01 rad between via-points 1 and 2 and holds still, joint 1 a
    # random walk, infinite bounds (C1 divided by zero in the pair scaling).
    run(sg.hold_still_case(180, mode))


@pytest.mark.parametrize("mode", ["constrained", "unconstrained"])
def test_c2_program_with_a_joint_that_moves_once_then_holds_still(mode):
    run(sg.hold_still_case(24, mode, "C2"))


@pytest.mark.parametrize("seconds", [1e4, 1e5])
@pytest.mark.parametrize("mode", ["constrained", "unconstrained"])
def test_c2_stretch_of_hours(mode, seconds):
    # A move lasting longer than Ruckig's duration cap (~7600 s) made C2 raise ValueError.
    case = sg.long_stretch_c2_case(mode, seconds)
    run(case, ("hours", mode, seconds))
    run_units(case, ("hours", mode, seconds))


# Found at the end of a session and not fixed yet: each a planner bug, strict (the test fails
# the day it passes, so the mark comes off with the fix). Empty: every class found is fixed.
OPEN: dict[str, str] = {}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=OPEN[n])) if n in OPEN
                                  else n for n in sorted(sg.FOUND)])
def test_found_problem(name):
    case = sg.found_case(name)
    run(case, ("found", name))
    run_units(case, ("found", name))
    if case.unbounded:
        run_unbounded(case)
    if sg.FOUND[name].get("shift"):
        moved = sg.shifted(case)
        assert np.array_equal(np.diff(moved.via, axis=0), np.diff(case.via, axis=0))  # the same moves
        here, there = plan(case.problem()).total_time, plan(moved.problem()).total_time
        # The same moves at another place are the same physical problem but not the same
        # numbers: the layout spline runs through the positions themselves, whose ulps differ
        # by 1e6 between 0.1 and 2.2e5 rad, and a joint far from zero is planned from an offset
        # (planner.units). The plans agree to 2e-8 here; 1e-7 is what the test holds them to.
        assert abs(here - there) <= 1e-7 * here, f"{here!r} s, shifted {there!r} s"


@pytest.mark.parametrize(("seed", "kind"), FOUND_SEEDS)
def test_found_generated_problem(seed, kind):
    case = sg.generate(seed, sg.FULL, kind=kind)
    run(case, ("found seed", seed))
    run_units(case, ("found seed", seed))


# ---- seeded numpy generators ----------------------------------------------------------------


@pytest.mark.parametrize("seed", FAST_SEEDS)
def test_generated_problem(seed):
    run(sg.generate(seed, sg.FAST), ("fast", seed))


@pytest.mark.parametrize("seed", FAST_SEEDS)
def test_generated_problem_plans_the_same_time_in_rad_and_deg(seed):
    run_units(sg.generate(seed, sg.FAST), ("fast", seed))


def test_an_hour_long_c2_connection_from_a_spline_state_ends_on_its_target():
    # found by the slow generated problems (seed 3138, C2, 4 via-points over an hour): a
    # connection from a spline state ended 7.9e-11 rad (1.2e-8 of the joint's range) off its
    # target, its end correction changing the jerk of 2.9e-5 s coasts between ramps to
    # 2.4e9 (scaled units), too little to move the acceleration there by one ulp; those
    # phases are held now, and the plan of the spline states passes without a fallback
    case = sg.generate(3138, sg.FULL)
    run(case, ("full", 3138))
    p = plan(case.problem())
    assert p.verification.ok, p.verification.violations
    assert p.notes == []


def test_a_plan_from_the_spline_states_the_verifier_refuses_gives_way_to_the_reports_construction(monkeypatch):
    # the safety net behind the spline states, with a fault put into them: every state 1 mrad
    # off its via-point, so the real verifier refuses that plan; the report's construction
    # plans it, verified, and the plan and the response say so
    module = sys.modules["planner.plan"]  # (``planner.plan`` as an attribute is the function)
    real = module._spline_starts

    def off_the_via_points(*args, **kwargs):
        out = []
        for t, ps in real(*args, **kwargs):
            d = np.zeros_like(ps.p_start)
            d[1:-1] = 1e-3
            out.append((t, replace(ps, cA=ps.cA + np.pad(d[..., None], ((0, 0), (0, 0), (0, 3))),
                                   cB=ps.cB + np.pad(d[..., None], ((0, 0), (0, 0), (0, 3))),
                                   p_start=ps.p_start + d, p_end=ps.p_end + d, pmin=ps.pmin + d, pmax=ps.pmax + d)))
        return out

    monkeypatch.setattr(module, "_spline_starts", off_the_via_points)
    req = PlanRequest.model_validate({**PUMA_EXAMPLE, "sample_rate": 0, "dynamics": False})
    p = plan(req.to_problem())
    assert p.verification.ok, p.verification.violations
    assert any("report's construction" in n and "via-point" in n for n in p.notes), p.notes
    assert p.total_time == pytest.approx(13.921, abs=5e-4)  # the report's construction's time
    body = plan_request(req)
    assert body.report.checks.ok and body.report.notes == p.notes


@pytest.mark.slow
@pytest.mark.parametrize("seed", SLOW_SEEDS)
def test_many_generated_problems(seed):
    run(sg.generate(seed, sg.FULL), ("full", seed))


@pytest.mark.slow
@pytest.mark.parametrize("seed", SLOW_SEEDS)
def test_many_generated_problems_plan_the_same_time_in_rad_and_deg(seed):
    run_units(sg.generate(seed, sg.FULL), ("full", seed))


@pytest.mark.parametrize("seed", FAST_SEEDS)
def test_generated_problem_plans_the_same_time_without_bounds_and_with_huge_ones(seed):
    run_unbounded(sg.generate(seed, sg.FAST))


@pytest.mark.slow
@pytest.mark.parametrize("seed", SLOW_SEEDS[::3])
def test_many_generated_problems_plan_the_same_time_without_bounds_and_with_huge_ones(seed):
    run_unbounded(sg.generate(seed, sg.FULL))


@pytest.mark.slow
@pytest.mark.parametrize("seed", LONG_C2_SEEDS)
def test_long_c2_program(seed):
    n = int(np.random.default_rng(seed).integers(100, 201))
    run(sg.generate(seed, sg.LONG_C2, kind=("walk", "puma", "hold")[seed % 3], continuity="C2",
                    mode=("constrained", "unconstrained")[seed % 2], n=n))


# ---- hypothesis -----------------------------------------------------------------------------

SETTINGS = dict(deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much])


@settings(max_examples=15, **SETTINGS)
@given(case=sg.cases(max_n=8, max_N=4))
def test_drawn_problem(case):
    note(_failure_context(case))
    check_case(case)


@settings(max_examples=8, **SETTINGS)
@given(case=sg.cases(max_n=8, max_N=4, refine=False))
def test_drawn_problem_plans_the_same_time_in_rad_and_deg(case):
    note(_failure_context(case))
    check_units(case)


@pytest.mark.slow
@settings(max_examples=300, **SETTINGS)
@given(case=sg.cases(max_n=30, max_N=12))
def test_many_drawn_problems(case):
    note(_failure_context(case))
    check_case(case)


@pytest.mark.slow
@settings(max_examples=150, **SETTINGS)
@given(case=sg.cases(max_n=30, max_N=12, refine=False))
def test_many_drawn_problems_plan_the_same_time_in_rad_and_deg(case):
    note(_failure_context(case))
    check_units(case)
