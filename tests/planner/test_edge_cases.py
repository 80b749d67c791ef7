"""Edge cases of the planner, the report's PUMA case, the lower bound, the verifier's
ability to fail, and the validation of a Problem.

An edge case must end in a verified trajectory or in a clear ValueError-family error
(InvalidProblem / InfeasibleProblem); never NaN, never another exception.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from planner.checks.bounds import rest_to_rest_time, va_lower_bound
from planner.checks.verify import verify
from planner.errors import InfeasibleProblem, InvalidProblem, PlannerError
from planner.plan import plan
from planner.problem import Limits, Problem, SearchOptions
from tests.helpers.plans import (
    PUMA_ACCELERATION_DEG,
    PUMA_VELOCITY_DEG,
    PUMA_VIA_DEG,
    assert_verified,
    limits,
    plan_verified,
    problem,
    puma_limits,
)

MODES = ("constrained", "unconstrained")


def via_error(p) -> float:
    """Largest |position - via-point| at the plan's via instants, evaluated independently
    through Trajectory.evaluate (one joint at a time, at that joint's own instants)."""
    via = p.problem.via_points
    err = 0.0
    for j in range(via.shape[1]):
        pos = p.trajectory.evaluate(p.trajectory.via_times[j], 0)[:, j]
        err = max(err, float(np.abs(pos - via[:, j]).max()))
    return err


def assert_above_lower_bound(p):
    assert p.total_time >= p.lower_bound * (1 - 1e-9), f"{p.total_time} < lower bound {p.lower_bound}"


# --------------------------------------------------------------------------- PUMA case

@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
@pytest.mark.parametrize("mode", MODES)
def test_puma_case_gives_a_verified_plan(puma_plans, mode, search):
    p = puma_plans(mode, search)
    assert p.verification.ok


@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
def test_puma_unconstrained_is_never_slower_than_constrained(puma_plans, search):
    fast, slow = puma_plans("unconstrained", search), puma_plans("constrained", search)
    assert fast.total_time <= slow.total_time * (1 + 1e-9)


@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
def test_puma_constrained_via_times_are_the_same_for_all_joints(puma_plans, search):
    vt = puma_plans("constrained", search).trajectory.via_times
    assert vt.shape == (6, 8)
    assert np.array_equal(vt, np.broadcast_to(vt[0], vt.shape))


@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
def test_puma_constrained_trajectory_passes_every_via_point_at_the_shared_instants(puma_plans, search):
    p = puma_plans("constrained", search)
    pos = p.trajectory.evaluate(p.trajectory.via_times[0], 0)  # all joints at the shared instants
    assert np.abs(pos - np.deg2rad(PUMA_VIA_DEG)).max() <= 1e-9


@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
def test_puma_unconstrained_trajectory_passes_every_via_point_at_its_own_instants(puma_plans, search):
    assert via_error(puma_plans("unconstrained", search)) <= 1e-9


@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
@pytest.mark.parametrize("mode", MODES)
def test_puma_via_times_start_at_zero_and_never_decrease(puma_plans, mode, search):
    vt = puma_plans(mode, search).trajectory.via_times
    assert np.all(vt[:, 0] == 0.0) and np.all(np.diff(vt, axis=1) >= 0)


@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
@pytest.mark.parametrize("mode", MODES)
def test_puma_total_time_is_not_below_the_lower_bound(puma_plans, mode, search):
    assert_above_lower_bound(puma_plans(mode, search))


@pytest.mark.parametrize("mode", MODES)
def test_puma_search_does_not_make_the_plan_slower(puma_plans, mode):
    assert puma_plans(mode, True).total_time <= puma_plans(mode, False).total_time * (1 + 1e-9)


def test_puma_trajectory_starts_and_ends_at_the_first_and_last_via_points_at_rest(puma_plans):
    tr = puma_plans("constrained", True).trajectory
    ends = [0.0, tr.total_time]
    assert np.abs(tr.evaluate(ends, 0) - np.deg2rad([PUMA_VIA_DEG[0], PUMA_VIA_DEG[-1]])).max() <= 1e-9
    assert np.abs(tr.evaluate(ends, 1)).max() <= 1e-9


def test_puma_per_joint_report_has_one_table3_row_per_joint_with_the_shared_compensated_time(puma_plans):
    p = puma_plans("constrained", True)
    assert len(p.per_joint) == 6
    assert all(abs(r.compensated_time - p.total_time) <= 1e-9 for r in p.per_joint)


# --------------------------------------------------------------------------- lower bound

def test_rest_to_rest_time_is_a_triangle_below_the_cruise_distance():
    # d < V^2/A: accelerate for half, decelerate for half, t = 2 sqrt(d/A)
    assert rest_to_rest_time(0.25, 1.0, 1.0) == pytest.approx(1.0, rel=1e-12)


def test_rest_to_rest_time_is_a_trapezoid_beyond_the_cruise_distance():
    # d >= V^2/A: ramps of V/A each covering V^2/(2A), cruise the rest, t = d/V + V/A
    assert rest_to_rest_time(3.0, 1.0, 2.0) == pytest.approx(3.5, rel=1e-12)


def test_rest_to_rest_time_is_continuous_where_triangle_meets_trapezoid():
    V, A = 2.0, 3.0
    d = V * V / A
    assert rest_to_rest_time(d * (1 - 1e-12), V, A) == pytest.approx(rest_to_rest_time(d, V, A), rel=1e-9)


def test_lower_bound_of_puma_joint4_is_the_sum_of_its_five_rest_to_rest_stretches_by_hand():
    # joint 4 turns at 5 -> 110 -> 20 -> 60 -> -100 -> -30 deg; every stretch is shorter than
    # V^2/A = 150^2/70 = 321 deg, so each is a triangle 2 sqrt(d/A).
    stretches = np.array([105.0, 90.0, 40.0, 160.0, 70.0])
    by_hand = float(np.sum(2.0 * np.sqrt(stretches / 70.0)))
    assert by_hand == pytest.approx(11.253, abs=5e-4)
    lb = va_lower_bound(np.deg2rad(PUMA_VIA_DEG), np.deg2rad(PUMA_VELOCITY_DEG), np.deg2rad(PUMA_ACCELERATION_DEG))
    # at most that, and below it only by the allowances for the verifier's tolerances (~4e-9 here)
    assert by_hand * (1 - 1e-8) <= lb[3] <= by_hand


def test_lower_bound_of_puma_case_is_set_by_joint4(puma_plans):
    p = puma_plans("constrained", True)
    assert int(np.argmax(p.lower_bound_per_joint)) == 3
    assert max(p.lower_bound_per_joint) == pytest.approx(11.253, abs=5e-4)
    # constrained: the synchronised bound is better (the joints share their via instants)
    assert p.lower_bound == p.lower_bound_synchronised == pytest.approx(12.885, abs=5e-4)


def test_lower_bound_merges_plateaus_and_ignores_monotone_interior_via_points():
    # 0 -> 1 -> 1 -> 3 is one monotone stretch of 3, not three stretches
    lb = va_lower_bound(np.array([[0.0], [1.0], [1.0], [3.0]]), [1.0], [1.0])
    exact = float(rest_to_rest_time(3.0, 1.0, 1.0))
    assert exact * (1 - 1e-8) <= lb[0] <= exact


def test_lower_bound_of_a_joint_that_never_moves_is_zero():
    assert va_lower_bound(np.array([[0.5, 0.0], [0.5, 1.0]]), [1.0, 1.0], [1.0, 1.0])[0] == 0.0


# --------------------------------------------------------------------------- point-to-point, few via-points

@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
@pytest.mark.parametrize("mode", MODES)
def test_two_via_points_single_joint_plan_reaches_the_rest_to_rest_optimum_or_above(mode, search):
    p = plan_verified(problem([0.0, 1.0], mode=mode, search=search))
    assert_above_lower_bound(p)
    assert p.lower_bound == pytest.approx(float(rest_to_rest_time(1.0, 1.0, 1.0)))


@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
@pytest.mark.parametrize("mode", MODES)
def test_two_via_points_six_joints_give_a_verified_plan_through_both_points(mode, search):
    via = np.deg2rad([PUMA_VIA_DEG[0], PUMA_VIA_DEG[1]])
    p = plan_verified(Problem(via, puma_limits(), mode=mode, search=SearchOptions(enabled=search)))
    assert via_error(p) <= 1e-9
    assert_above_lower_bound(p)


@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
@pytest.mark.parametrize("mode", MODES)
def test_three_via_points_give_a_verified_plan_through_all_three(mode, search):
    via = np.deg2rad(PUMA_VIA_DEG[:3])
    p = plan_verified(Problem(via, puma_limits(), mode=mode, search=SearchOptions(enabled=search)))
    assert via_error(p) <= 1e-9
    assert_above_lower_bound(p)


def test_three_via_points_with_a_reversal_give_a_verified_plan():
    p = plan_verified(problem([0.0, 1.0, 0.0]))
    assert via_error(p) <= 1e-9
    assert_above_lower_bound(p)


# --------------------------------------------------------------------------- number of joints

@pytest.mark.parametrize("N", range(1, 8))
@pytest.mark.parametrize("mode", MODES)
def test_any_number_of_joints_from_one_to_seven_gives_a_verified_plan(N, mode):
    rng = np.random.default_rng(N)
    via = rng.uniform(-1.0, 1.0, size=(5, N))
    p = plan_verified(problem(via, mode=mode, velocity=rng.uniform(0.5, 2.0, N),
                              acceleration=rng.uniform(0.5, 2.0, N), jerk=rng.uniform(0.5, 2.0, N)))
    assert p.trajectory.n_joints == N
    assert p.trajectory.via_times.shape == (N, 5)
    assert_above_lower_bound(p)


# --------------------------------------------------------------------------- joints that do not move

@pytest.mark.parametrize("mode", MODES)
def test_joint_that_never_moves_stays_at_its_value_for_the_whole_plan(mode):
    via = np.array([[0.3, 0.0], [0.3, 1.0], [0.3, -0.5], [0.3, 0.2]])
    p = plan_verified(problem(via, mode=mode))
    t = np.linspace(0.0, p.total_time, 501)
    assert np.abs(p.trajectory.evaluate(t, 0)[:, 0] - 0.3).max() <= 1e-12


@pytest.mark.parametrize("mode", MODES)
def test_every_joint_but_one_still_gives_a_verified_plan_through_all_via_points(mode):
    via = np.zeros((4, 3))
    via[:, 1] = [0.0, 0.5, 1.5, 1.0]
    p = plan_verified(problem(via, mode=mode))
    assert via_error(p) <= 1e-9


@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
@pytest.mark.parametrize("mode", MODES)
def test_joint_that_holds_still_over_one_stretch_gives_a_verified_plan(mode, search):
    via = np.array([[0.0, 0.0], [1.0, 0.5], [1.0, 1.0], [0.0, 1.5]])  # joint 0 holds over stretch 1
    p = plan_verified(problem(via, mode=mode, search=search))
    assert via_error(p) <= 1e-9
    assert_above_lower_bound(p)


def test_puma_with_one_joint_frozen_over_a_middle_stretch_gives_a_verified_plan():
    via = np.array(PUMA_VIA_DEG, float)
    via[4, 2] = via[3, 2]  # joint 3 holds still from via-point 3 to via-point 4
    p = plan_verified(Problem(np.deg2rad(via), puma_limits()))
    assert via_error(p) <= 1e-9


# --------------------------------------------------------------------------- repeated via-points

@pytest.mark.parametrize("mode", MODES)
def test_consecutive_identical_via_points_give_a_verified_plan(mode):
    via = np.array([[0.0, 0.0], [1.0, 0.5], [1.0, 0.5], [0.0, 1.0]])
    p = plan_verified(problem(via, mode=mode))
    assert p.trajectory.via_times.shape == (2, 4)
    assert via_error(p) <= 1e-9


@pytest.mark.parametrize("mode", MODES)
def test_consecutive_identical_via_points_are_passed_at_the_same_instant(mode):
    via = np.array([[0.0, 0.0], [1.0, 0.5], [1.0, 0.5], [0.0, 1.0]])
    vt = plan_verified(problem(via, mode=mode)).trajectory.via_times
    assert np.array_equal(vt[:, 1], vt[:, 2])


def test_identical_first_and_last_rows_with_motion_between_give_a_verified_plan():
    p = plan_verified(problem([[0.0], [0.0], [1.0], [1.0]]))
    assert via_error(p) <= 1e-9


def test_repeated_rows_with_given_intervals_give_a_verified_plan():
    via = np.array([[0.0], [1.0], [1.0], [0.0]])
    p = plan_verified(problem(via, intervals=[2.0, 1.0, 2.0]))
    assert via_error(p) <= 1e-9


@pytest.mark.parametrize("n", [2, 5])
def test_all_via_points_identical_is_an_invalid_problem_naming_via_points(n):
    with pytest.raises(InvalidProblem) as e:
        plan(problem(np.full((n, 3), 0.25)))
    assert e.value.field == "via_points"
    assert "via_points" in str(e.value)


# --------------------------------------------------------------------------- position bounds

@pytest.mark.parametrize("mode", MODES)
def test_via_points_on_both_position_bounds_give_a_verified_plan_within_the_bounds(mode):
    # the middle via-point sits on the upper bound: the joint must not overshoot it
    p = plan_verified(problem([[0.0], [1.0], [0.0]], mode=mode, lower=0.0, upper=1.0))
    lo, hi = p.verification.position_range[0]
    assert lo >= 0.0 - 1e-12 and hi <= 1.0 + 1e-12


@pytest.mark.parametrize("mode", MODES)
def test_monotone_move_through_a_bound_at_the_end_stays_within_the_bounds(mode):
    p = plan_verified(problem([[-1.0], [0.0], [0.5], [1.0]], mode=mode, lower=-1.0, upper=1.0))
    lo, hi = p.verification.position_range[0]
    assert lo >= -1.0 - 1e-12 and hi <= 1.0 + 1e-12


def test_puma_via_points_pushed_onto_the_joint_ranges_give_a_verified_plan():
    lim = puma_limits()
    via = np.deg2rad(PUMA_VIA_DEG)
    via[3] = np.minimum(np.maximum(via[3], lim.lower), lim.upper)
    via[3, 0] = lim.upper[0]  # joint 1 exactly at +160 deg at via-point 3
    via[5, 1] = lim.lower[1]  # joint 2 exactly at -225 deg at via-point 5
    p = plan_verified(Problem(via, lim))
    assert via_error(p) <= 1e-9


def test_infinite_position_bounds_are_accepted():
    p = plan_verified(problem([0.0, 2.0, -1.0], lower=-np.inf, upper=np.inf))
    assert via_error(p) <= 1e-9


# --------------------------------------------------------------------------- scale of the limits

@pytest.mark.parametrize("scale", [1e-3, 1e4], ids=["tiny", "huge"])
@pytest.mark.parametrize("mode", MODES)
def test_tiny_and_huge_limits_give_a_verified_plan(scale, mode):
    via = np.array([[0.0, 0.0], [1.0, -0.5], [0.2, 0.5]])
    p = plan_verified(problem(via, mode=mode, velocity=scale, acceleration=scale, jerk=scale))
    assert via_error(p) <= 1e-9
    assert_above_lower_bound(p)


def test_plan_time_grows_when_every_limit_shrinks():
    via = np.array([[0.0], [1.0], [0.2]])
    fast = plan_verified(problem(via, velocity=10.0, acceleration=10.0, jerk=10.0))
    slow = plan_verified(problem(via, velocity=0.1, acceleration=0.1, jerk=0.1))
    assert slow.total_time > fast.total_time


@pytest.mark.parametrize("mode", MODES)
def test_limits_of_very_different_magnitudes_per_quantity_give_a_verified_plan(mode):
    via = np.array([[0.0, 0.0], [1.0, 2.0], [0.5, -1.0]])
    p = plan_verified(problem(via, mode=mode, velocity=[1e4, 1e-2], acceleration=[1e-2, 1e4], jerk=[1e3, 1e-3]))
    assert_above_lower_bound(p)


def test_tiny_motion_on_a_huge_robot_gives_a_verified_plan():
    p = plan_verified(problem([[0.0], [1e-9], [2e-9]], velocity=1e4, acceleration=1e4, jerk=1e4))
    assert via_error(p) <= 1e-9


# --------------------------------------------------------------------------- given intervals

@pytest.mark.parametrize("search", [True, False], ids=["search", "nosearch"])
@pytest.mark.parametrize("mode", MODES)
def test_given_intervals_give_a_verified_plan(mode, search):
    via = np.deg2rad(PUMA_VIA_DEG)
    p = plan_verified(Problem(via, puma_limits(), intervals=np.full(7, 3.0), mode=mode,
                              search=SearchOptions(enabled=search)))
    assert via_error(p) <= 1e-9
    assert_above_lower_bound(p)


@pytest.mark.parametrize("h", [1e-3, 1e3], ids=["short", "long"])
def test_given_intervals_far_from_feasible_still_give_a_verified_plan(h):
    p = plan_verified(problem([0.0, 1.0, -1.0, 0.5], intervals=[h, h, h]))
    assert_above_lower_bound(p)


def test_given_intervals_are_reported_as_the_assumed_time():
    p = plan_verified(problem([0.0, 1.0, -1.0], intervals=[2.0, 5.0]))
    assert all(r.assumed_time == pytest.approx(7.0) for r in p.per_joint)


# --------------------------------------------------------------------------- the verifier can fail

def corrupted(p):
    """A deep copy of p's trajectory, safe to damage."""
    return copy.deepcopy(p.trajectory)


def violations_of(traj, prob):
    v = verify(traj, prob)
    assert not v.ok, "the verifier accepted a damaged trajectory"
    return " | ".join(v.violations)


def middle_piece(tr, j):
    return len(tr.coeffs[j]) // 2


def test_verifier_accepts_the_undamaged_trajectory(puma_plans):
    p = puma_plans("constrained", True)
    assert verify(corrupted(p), p.problem).ok


def test_verifier_reports_an_acceleration_coefficient_scaled_up(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    k = int(np.argmax(np.abs(tr.coeffs[0][:, 2])))
    tr.coeffs[0][k, 2] *= 100.0
    assert "acceleration" in violations_of(tr, p.problem)


def test_verifier_reports_a_jerk_coefficient_scaled_up(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    k = int(np.argmax(np.abs(tr.coeffs[2][:, 3])))
    # 100 x the largest jerk, or 100 x the limit where joint 3's pieces are all quadratics
    # (the spline states' C1 plan has no cubic pairs there)
    jerk = max(100.0 * abs(tr.coeffs[2][k, 3]), 100.0 * p.problem.limits.jerk[2] / 6.0)
    tr.coeffs[2][k, 3] = jerk
    assert "jerk" in violations_of(tr, p.problem)


def test_verifier_reports_a_velocity_above_its_limit(puma_plans):
    p = puma_plans("constrained", True)
    tight = Problem(p.problem.via_points, puma_limits())
    tight.limits.velocity = tight.limits.velocity / 2.0
    assert "velocity" in violations_of(corrupted(p), tight)


def test_verifier_reports_a_shifted_position_as_a_jump(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    tr.coeffs[1][middle_piece(tr, 1), 0] += 0.01
    assert "joint2: position jumps" in violations_of(tr, p.problem)


def test_verifier_reports_a_changed_velocity_coefficient_as_a_jump(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    tr.coeffs[4][middle_piece(tr, 4), 1] += 0.01
    assert "joint5: velocity jumps" in violations_of(tr, p.problem)


def test_verifier_reports_a_start_that_is_not_at_rest(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    tr.coeffs[0][0, 1] = 0.01
    assert "joint1: not at rest" in violations_of(tr, p.problem)


def test_verifier_reports_a_changed_via_time_as_a_missed_via_point(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    tr.via_times[:, 3] += 0.3
    assert "misses via-point 3" in violations_of(tr, p.problem)


def test_verifier_reports_one_joint_off_the_shared_via_instants_in_constrained_mode(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    tr.via_times[2, 4] += 1e-3
    assert "shared instants" in violations_of(tr, p.problem)


def test_verifier_reports_via_times_out_of_order(puma_plans):
    p = puma_plans("unconstrained", True)
    tr = corrupted(p)
    tr.via_times[0, 2], tr.via_times[0, 3] = tr.via_times[0, 3], tr.via_times[0, 2]
    assert "not in order" in violations_of(tr, p.problem)


def test_verifier_reports_a_non_finite_coefficient(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    tr.coeffs[3][1, 2] = np.nan
    assert "non-finite" in violations_of(tr, p.problem)


def test_verifier_reports_a_joint_pushed_outside_its_position_bounds(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    tr.coeffs[0][:, 0] += 2.0  # joint 1 would reach 130 deg + 115 deg > 160 deg
    assert "joint1: position range" in violations_of(tr, p.problem)


def test_verifier_reports_a_trajectory_shorter_than_its_plan_for_one_joint(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    tr.breaks[5] = tr.breaks[5][:-1]
    tr.coeffs[5] = tr.coeffs[5][:-1]
    assert "joint6" in violations_of(tr, p.problem)


def test_verifier_reports_a_wrong_number_of_joints(puma_plans):
    p = puma_plans("constrained", True)
    tr = corrupted(p)
    del tr.breaks[-1], tr.coeffs[-1]
    assert "joints" in violations_of(tr, p.problem)


# --------------------------------------------------------------------------- validation

def valid_kwargs(**over):
    kw = dict(via_points=np.array([[0.0, 0.0], [1.0, -1.0], [0.5, 0.5]]), limits=limits(2))
    kw.update(over)
    return kw


def assert_invalid(field, **over):
    with pytest.raises(InvalidProblem) as e:
        Problem(**valid_kwargs(**over))
    assert e.value.field == field
    assert field in str(e.value)
    return e.value


def test_valid_problem_is_accepted():
    assert Problem(**valid_kwargs()).N == 2


@pytest.mark.parametrize("via", [
    np.zeros(3), np.zeros((2, 2, 2)), np.zeros((1, 2)), np.zeros((0, 2)), np.zeros((3, 0)),
    [[0.0, 1.0], [1.0]], "abc",
], ids=["1d", "3d", "one-row", "no-rows", "no-joints", "ragged", "text"])
def test_via_points_of_a_wrong_shape_are_invalid(via):
    assert_invalid("via_points", via_points=via)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf], ids=["nan", "inf", "-inf"])
def test_non_finite_via_point_is_invalid(bad):
    via = np.array([[0.0, 0.0], [1.0, bad], [0.5, 0.5]])
    e = assert_invalid("via_points", via_points=via)
    assert "row 1, joint 1" in str(e)


@pytest.mark.parametrize("name", ["velocity", "acceleration", "jerk"])
@pytest.mark.parametrize("value", [0.0, -1.0, np.nan, np.inf], ids=["zero", "negative", "nan", "inf"])
def test_non_positive_or_non_finite_rate_limit_is_invalid(name, value):
    lim = limits(2)
    getattr(lim, name)[1] = value
    assert_invalid(f"limits.{name}", limits=lim)


@pytest.mark.parametrize("name", ["velocity", "acceleration", "jerk"])
def test_rate_limit_with_the_wrong_number_of_joints_is_invalid(name):
    lim = limits(2)
    setattr(lim, name, np.ones(3))
    assert_invalid(f"limits.{name}", limits=lim)


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_nan_position_bound_is_invalid(side):
    lim = limits(2)
    getattr(lim, side)[0] = np.nan
    assert_invalid(f"limits.position.{side}", limits=lim)


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_position_bound_with_the_wrong_number_of_joints_is_invalid(side):
    lim = limits(2)
    setattr(lim, side, np.zeros(5))
    assert_invalid(f"limits.position.{side}", limits=lim)


@pytest.mark.parametrize("lower,upper", [(1.0, 1.0), (2.0, -2.0)], ids=["equal", "crossed"])
def test_lower_bound_not_below_upper_bound_is_invalid(lower, upper):
    lim = limits(2)
    lim.lower[0], lim.upper[0] = lower, upper
    assert_invalid("limits.position", limits=lim)


@pytest.mark.parametrize("value", [1.5, -1.5], ids=["above", "below"])
def test_via_point_outside_the_position_bounds_is_invalid(value):
    via = np.array([[0.0, 0.0], [1.0, -1.0], [0.5, value]])
    e = assert_invalid("via_points", via_points=via, limits=limits(2, lower=-1.2, upper=1.2))
    assert "row 2, joint 1" in str(e)


def test_puma_via_point_beyond_a_joint_range_is_invalid():
    via = np.deg2rad(PUMA_VIA_DEG)
    via[2, 0] = np.deg2rad(161.0)  # joint 1 range is +-160 deg
    assert_invalid("via_points", via_points=via, limits=puma_limits())


@pytest.mark.parametrize("mode", ["", "Constrained", "fast", None])
def test_unknown_mode_is_invalid(mode):
    assert_invalid("mode", mode=mode)


@pytest.mark.parametrize("h", [[1.0], [1.0, 1.0, 1.0], [1.0, 0.0], [1.0, -2.0], [1.0, np.nan], [np.inf, 1.0]],
                         ids=["short", "long", "zero", "negative", "nan", "inf"])
def test_bad_intervals_are_invalid(h):
    assert_invalid("intervals", intervals=h)


@pytest.mark.parametrize("opt", [dict(theta_div=0.0), dict(theta_div=-0.1), dict(theta_div=np.nan),
                                 dict(theta_div=np.full((2, 2), 0.1)), dict(theta_div=[0.1, 0.2, 0.3])],
                         ids=["zero", "negative", "nan", "2-d", "one-per-joint-of-three"])
def test_bad_search_step_is_invalid(opt):
    # (a step per joint of another length, or a table of them, had ended in an internal error)
    assert_invalid("search.theta_div", search=SearchOptions(**opt))


@pytest.mark.parametrize("tol", [0.0, -1.0, np.inf, np.array([0.01]), [0.01, 0.02]],
                         ids=["zero", "negative", "inf", "array", "list"])
def test_bad_search_tolerance_is_invalid(tol):
    # (an array of one tolerance had passed and ended in an internal error)
    assert_invalid("search.tol", search=SearchOptions(tol=tol))


def test_a_search_step_per_joint_plans():
    p = plan_verified(Problem(via_points=[[0.0, 0.0], [1.0, -0.5], [0.2, 0.4]],
                              limits=Limits([1.0, 2.0], [1.0, 3.0], [5.0, 5.0], [-2.0, -2.0], [2.0, 2.0]),
                              search=SearchOptions(theta_div=[0.1, 0.05])))
    assert p.total_time > 0


def test_wrong_number_of_joint_names_is_invalid():
    assert_invalid("joint_names", joint_names=["a", "b", "c"])


def test_invalid_and_infeasible_problems_are_value_errors():
    assert issubclass(InvalidProblem, PlannerError) and issubclass(InfeasibleProblem, PlannerError)
    assert issubclass(PlannerError, ValueError)


# --------------------------------------------------------------------------- regressions found by the property tests

def test_short_fast_connection_late_in_a_long_plan_stays_within_the_velocity_limit():
    # Found by test_properties: joint 1 may accelerate at 100 rad/s^2 but move at only 1e-3
    # rad/s, in a plan of about 1600 s. Its connections hold ramps of 7.6e-6 s placed at
    # t ~ 1331 s, where one ulp of an absolute break is 2.3e-13 s; a ramp that ends exactly
    # at V by construction must still end at V (within the verifier's 1e-9) once stored.
    prob = Problem(np.array([[0.5, 0.0], [1.0, 1.0]]),
                   Limits(velocity=[1e-3, 1e-3], acceleration=[100.0, 1.0], jerk=[1.0, 1.0],
                          lower=[0.0, 0.0], upper=[1.0, 1.0]),
                   search=SearchOptions(enabled=False))
    p = plan_verified(prob)
    assert p.verification.max_ratio["velocity"][0] <= 1 + 1e-9


def test_joint_with_a_huge_acceleration_limit_ends_at_rest_in_a_long_unconstrained_plan():
    # Found by a random search: joint 2 (V = 0.042 rad/s, A = 1566 rad/s^2) finishes its own
    # motion long before joint 1 (V = 0.0018 rad/s); with the given intervals the plan lasts
    # about 6200 s and joint 2 is left with an end velocity of 1.7e-9 rad/s.
    prob = Problem(
        np.array([[-2.4009051436235165, -2.396177684642002],
                  [-1.5196669832079008, -2.008155088501462],
                  [-2.115928750385755, -2.0007463058859853]]),
        Limits(velocity=[0.0017984547511075042, 0.04245098473809389],
               acceleration=[0.0630013819110224, 1565.609766474481],
               jerk=[0.006338189010755719, 5.575994913137484],
               lower=[-3.6383742537869996, -2.7233776241960594], upper=[1.0132507883711326, -1.866183547860591]),
        intervals=[0.297210285121603, 82.81985591120112], mode="unconstrained", search=SearchOptions(enabled=False))
    p = plan_verified(prob)
    assert abs(p.trajectory.evaluate([p.total_time], 1)[0, 1]) <= 1e-9 * (1 + 0.04245098473809389)


def test_joint_resting_over_several_stretches_has_no_piece_of_negative_duration():
    # Found by the slow property test (shrunk by hypothesis, then by hand); all limits are 1.
    # Joint 2 rests at 0 while the others move; its pieces are anchored at the shared via
    # instants, and the anchor at t = 2.8977 s leaves a piece of duration -4.4e-16 s.
    via = np.array([[0, 0, 0], [0, 0, 1], [0, 0, 0], [0.0875, 0, 0], [0, 0, 0], [0.0125, 0, 0], [0, 0, 0],
                    [0, 1, 0], [0, 0, 0]], float)
    prob = Problem(via, Limits(velocity=[1.0] * 3, acceleration=[1.0] * 3, jerk=[1.0] * 3, lower=[0.0] * 3,
                               upper=[0.1, 1.0, 1.0]), search=SearchOptions(enabled=False))
    p = plan_verified(prob)
    assert all((np.diff(b) >= 0).all() for b in p.trajectory.breaks)


@pytest.mark.parametrize("via", [[[0.0, 1.0], [1.0, 0.0]], [[0.0, 1.0], [1.0, 2.0]], [[0.0, 1.0], [1.0, 0.0], [0.0, 1.0]]])
def test_joints_tied_as_the_slowest_reach_stop_and_go(via):
    """Two joints with the same move and limits: the search changes one joint's pair at a
    time, which never lowers the synchronised time while the other is as slow (it stopped
    at 3.79 s for a 1 rad move); stopping at every via-point, 2 s per stretch here, is
    always a candidate now."""
    lim = Limits(np.ones(2), np.ones(2), np.ones(2), np.full(2, -5.0), np.full(2, 5.0))
    p = plan(Problem(np.array(via, float), lim))
    assert_verified(p)
    n = p.problem.n
    assert p.total_time <= 2.0 * (n - 1) * (1 + 1e-12)


def test_intervals_that_lay_out_a_plan_beyond_resolution_give_way_to_the_planners_own():
    # found by a differential review: intervals from 3e-6 to 2e5 s with the search off laid the
    # spline over a 1.2e8 s plan whose junction missed by 1.07e-9 of the range, refused by the
    # verifier; the plan of the planner's own intervals is verified and says why it was taken
    via = np.array([0.09368524180831102, 0.027821842135231714, 0.12220874758603814, 0.013249820550550004,
                    0.004206756796036371, 0.010960217591600385, 0.12166835228168428, -0.02138012040212965,
                    -0.13437521516924736, -0.30990253991212086, -0.38786607630425335, -0.5436560671692403,
                    -0.517608653593223, -0.6093243791432463, -0.6653967289796999, -0.5132543343830597,
                    -0.4810030436724519, -0.5265962640503169, -0.48995387257811285, -0.44639901654197556,
                    -0.35990282979447596, -0.41929162302929185, -0.4029775605520259])[:, None]
    intervals = np.array([18.375240485084717, 11.516589220872222, 0.5343882725692449, 94.97914999783487,
                          5740.976240534726, 4.6064106132472395e-06, 0.001611646251175849, 0.00014588064825300253,
                          0.048704888835339334, 0.00406981722606582, 0.07084531516204821, 0.00845631050589676,
                          121925.26621437487, 0.002395480438323049, 297.8636768126616, 0.05645019772622374,
                          0.0003732018441580573, 1.0876071614373222, 3353.0011384651693, 7.512012806940888e-05,
                          221648.5924900225, 2.52585364220825e-06])
    lim = Limits([1.7727550273632835], [2.5377047266474504], [2.753151376215063], [-np.inf], [np.inf])
    problem = Problem(via_points=via, limits=lim, mode="unconstrained", intervals=intervals,
                      search=SearchOptions(enabled=False, theta_div=0.1841719))
    p = plan(problem)
    assert p.verification.ok, p.verification.violations
    assert verify(p.trajectory, problem).ok
    assert any("own intervals" in n for n in p.notes)
