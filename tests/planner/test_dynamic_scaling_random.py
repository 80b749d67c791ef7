"""Random torque-binding problems on the PUMA 600 and the UR5: the per-joint III.7 (the
default ``dynamics_method``, with its constructions under lowered limits and, in C1, the
retiming of its paths) is verified with its torque at 1 kHz, never slower than the report's
III.7 on the same problem, and a retimed plan is faster than the plan without the retiming. A few
examples in the default run; thousands with ``--runslow``.

Joint 1 of both arms turns about the vertical: no gravity, so its limit can be set anywhere
below the unscaled plan's peak and some time scaling always holds it. A second joint is
tightened too in some examples, never below 1.2 x the gravity torque of the unscaled path.
"""

import sys
from unittest.mock import patch

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner import InfeasibleProblem, InvalidProblem, Limits, Problem
from planner.robots import get_robot, load_model, puma_dh
from tests.helpers.plans import plan_verified

HYP = dict(deadline=None, derandomize=True, database=None,
           suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
ARMS = {
    "puma600": (np.deg2rad(puma_dh.TABLE2_VELOCITY_DEG), np.deg2rad(puma_dh.TABLE2_ACCELERATION_DEG),
                np.deg2rad(puma_dh.TABLE2_JERK_DEG)),
    "ur5": (np.full(6, 1.5), np.full(6, 3.0), np.full(6, 10.0)),
}


@st.composite
def torque_binding(draw, robot):
    info = get_robot(robot)
    V, A, J = ARMS[robot]
    n = draw(st.integers(3, 5))
    lo, hi = np.maximum(info.lower, -2.5), np.minimum(info.upper, 2.5)
    u = np.array(draw(st.lists(st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6), min_size=n, max_size=n)))
    via = lo + u * (hi - lo)
    assume(np.all(np.abs(np.diff(via[:, 0])) > 0.05))  # joint 1 moves in every stretch
    continuity = draw(st.sampled_from(["C1", "C2"]))
    mode = draw(st.sampled_from(["constrained", "unconstrained"]))
    frac = draw(st.floats(0.25, 0.9))
    second = draw(st.one_of(st.none(), st.tuples(st.integers(1, 5), st.floats(0.6, 0.95))))
    # a moving start in some examples: every joint at a fraction of its V (and of its A in C2)
    # towards its next via-point
    start = draw(st.one_of(st.none(), st.tuples(st.floats(0.05, 0.5), st.floats(0.0, 0.5))))
    if start is not None:
        toward = np.sign(via[1] - via[0])
        start = (start[0] * V * toward, start[1] * A * toward if continuity == "C2" else None)
    return info, via, (V, A, J), continuity, mode, frac, second, start


def problem(info, via, vaj, continuity, mode, torque, method="joint", start=None):
    V, A, J = (x.copy() for x in vaj)
    lim = Limits(V, A, J, info.lower.copy(), info.upper.copy(), np.asarray(torque, float))
    v0, a0 = start if start is not None else (None, None)
    return Problem(via, lim, mode=mode, continuity=continuity, robot=info.key, dynamics=True,
                   joint_names=list(info.joint_names), dynamics_method=method, start_velocity=v0,
                   start_acceleration=a0)


def check(case, assume=assume):
    info, via, vaj, continuity, mode, frac, second, start = case
    try:
        free = plan_verified(problem(info, via, vaj, continuity, mode, info.effort, start=start))
    except InvalidProblem as exc:  # a drawn start that cannot leave within the limits at all
        assert start is not None and exc.field.startswith("start_state"), exc
        assume(False)
    assume(free.dynamics.iterations == 0)  # the robot's own limits hold, so the peaks below are the motion's
    model = load_model(info.key)
    tr = free.trajectory
    t = tr.sample_times(1000.0)
    from planner.dynamics import gravity_torques

    gravity = np.abs(gravity_torques(model, model.createData(), tr.evaluate(t, 0))).max(axis=0)
    peak = np.asarray(free.verification.max_ratio.torque) * info.effort
    torque = info.effort.copy()
    torque[0] = frac * peak[0]
    if second is not None:
        j, f = second
        torque[j] = min(info.effort[j], max(f * peak[j], 1.2 * gravity[j]))
    try:
        report = plan_verified(problem(info, via, vaj, continuity, mode, torque, "report", start))
    except InfeasibleProblem:  # the slowed path's gravity reaches a limit: for either method
        assume(False)
    except InvalidProblem as exc:
        assert start is not None, exc
        if exc.field == "dynamics_method":  # the report's rule lowers the limits below what the start needs
            try:  # the per-joint rules plan it, verified, or say that none holds the torque with the state kept
                plan_verified(problem(info, via, vaj, continuity, mode, torque, start=start))
            except InfeasibleProblem as per_joint:
                assert "no dynamic scaling of this plan holds the torque" in str(per_joint)
            return
        assert exc.field == "start_state", exc  # the start needs more torque than the tightened limits
        with pytest.raises(InvalidProblem) as per_joint:  # for the per-joint method too
            plan_verified(problem(info, via, vaj, continuity, mode, torque, start=start))
        assert per_joint.value.field == "start_state"
        return
    fast = plan_verified(problem(info, via, vaj, continuity, mode, torque, start=start))  # verified with the torque
    assert fast.dynamics.method == "joint" and report.dynamics.method == "report"
    # slowed by rounds of III.7, or constructed under lowered limits, or as fast as without the torque
    d = fast.dynamics
    assert d.iterations > 0 or d.lowered_acceleration is not None or fast.total_time == free.total_time
    assert fast.total_time <= report.total_time
    assert max(fast.verification.max_ratio.torque) <= 1.0 + 1e-6
    if continuity == "C1" and d.kept.startswith("retimed"):  # never slower than without the retiming
        assert all(k == "retimed" for kinds in fast.trajectory.kinds for k in kinds)
        unchanged = lambda problem, index, built, unscaled, **kw: built  # noqa: E731
        with patch.object(sys.modules["planner.plan"], "_retimed_candidates", unchanged):
            without = plan_verified(problem(info, via, vaj, continuity, mode, torque, start=start))
        assert "retimed" not in without.dynamics.candidates
        assert fast.total_time < without.total_time and fast.total_time == d.candidates[d.kept]
        assert fast.total_time >= fast.lower_bound  # the kinematic bounds hold for a retimed plan too
    elif continuity == "C2":
        assert "retimed" not in d.candidates


@pytest.mark.parametrize("robot", sorted(ARMS))
@settings(max_examples=2, **HYP)
@given(data=st.data())
def test_random_torque_binding_problems_are_verified_and_never_slower_than_the_reports(robot, data):
    check(data.draw(torque_binding(robot)))


@pytest.mark.slow
@pytest.mark.parametrize("robot", sorted(ARMS))
@settings(max_examples=1000, **HYP)
@given(data=st.data())
def test_random_torque_binding_problems_many(robot, data):
    check(data.draw(torque_binding(robot)))


def test_a_per_joint_path_whose_gravity_cannot_be_held_leaves_the_other_plans():
    # Found by the slow run: the per-joint plans passed a pose where joint 5's gravity reached
    # its tightened limit (InfeasibleProblem); the report's and the global plans hold
    info = get_robot("puma600")
    via = np.array([[-2.5, -0.6584, 0.634, 2.1837, -1.7453, 1.6757], [-0.2373, -2.5, 2.3655, -1.3168, -1.4577, 0.266],
                    [-2.5, -2.2934, 2.416, -1.4227, -0.1589, -2.0789]])
    case = (info, via, ARMS["puma600"], "C1", "constrained", 0.377, (4, 0.891), None)

    def must(condition):  # outside hypothesis: every assumption has to hold
        assert condition

    check(case, assume=must)


def test_a_per_joint_plan_the_verifier_refuses_is_not_kept():
    # Found by the slow run (C2, unconstrained): a per-joint plan 7.50 s long broke joint 1's
    # velocity limit by 12 % (a connection's acceleration lowered below its ends'); the
    # report's 8.14 s plan is kept
    info = get_robot("ur5")
    via = np.array([[-1.689, -0.1169, -0.0891, -2.3068, -1.689, -0.341], [-0.0177, -1.5241, -0.7882, -2.5, -1.689, -0.3929],
                    [-1.0774, -2.495, 1.2428, -1.5915, -2.5, -1.689], [1.5802, -0.079, 0.0584, -2.5, -1.416, 2.4203]])

    def must(condition):
        assert condition

    check((info, via, ARMS["ur5"], "C2", "unconstrained", 0.5, None, None), assume=must)
