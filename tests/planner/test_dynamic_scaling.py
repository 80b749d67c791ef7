"""Section III.7 in the planner: torque-limited plans on the PUMA 600 and a second arm, by
the report's method (``dynamics_method: "report"``) and the per-joint one (the default)."""

import sys
from dataclasses import replace

import numpy as np
import pytest
from pydantic import ValidationError

from planner import InfeasibleProblem, InvalidProblem, Limits, Problem, plan
from planner.problem import SearchOptions
from planner.robots import get_robot, puma_dh
from planner.wire import PlanRequest, plan_request
from tests.helpers.plans import PUMA_VIA_DEG, plan_verified

PUMA = get_robot("puma600")
VEL, ACC, JERK = puma_dh.TABLE2_VELOCITY_DEG, puma_dh.TABLE2_ACCELERATION_DEG, puma_dh.TABLE2_JERK_DEG
REPORT_TORQUE = np.array(puma_dh.TABLE2_TORQUE_NM)  # N m, Table 2


def puma(torque, payload=False, mode="constrained", method="joint", continuity="C1", spline_states=True):
    lim = Limits(np.deg2rad(VEL), np.deg2rad(ACC), np.deg2rad(JERK), PUMA.lower, PUMA.upper,
                 np.asarray(torque, float))
    return plan_verified(Problem(np.deg2rad(PUMA_VIA_DEG), lim, mode=mode, continuity=continuity, robot="puma600",
                                 dynamics=True, payload=payload, dynamics_method=method,
                                 search=SearchOptions(spline_states=spline_states)))


def joint1(limit):
    tq = REPORT_TORQUE.copy()
    tq[0] = limit
    return tq


def test_report_limits_do_not_bind_torque_and_ratios_are_reported():
    p = puma(REPORT_TORQUE)
    assert p.verification.ok, p.verification.violations
    r = p.verification.max_ratio["torque"]
    # joint 2 carries the upper arm against gravity: about a third of its 186.4 N m limit
    assert 0.25 < r[1] < 0.45 and max(r) == r[1]
    assert p.dynamics.iterations == 0 and not p.dynamics.scaled_pairs and not p.dynamics.scaled_connections


@pytest.mark.parametrize("payload", [False, True], ids=["unloaded", "payload"])
def test_tight_joint1_torque_engages_the_reports_local_scaling_that_beats_global_scaling(payload):
    # Joint 1's axis is vertical: its torque is purely inertial, so slowing down helps. 4 N m
    # is below what the unscaled plan needs (about 4.2 N m unloaded, 4.7 N m with payload).
    p = puma(joint1(4.0), payload, method="report")
    d = p.dynamics
    assert p.verification.ok, p.verification.violations  # includes torque at 1 kHz
    assert p.verification.max_ratio["torque"][0] <= 1.0
    assert d.global_scale > 1.0 and (d.scaled_pairs or d.scaled_connections)
    # only some segments were slowed, and the total grew by less than global scaling needs
    assert len(d.scaled_pairs) < 8
    assert d.unscaled_time < p.total_time < d.global_time
    assert d.method == d.kept == "report" and d.candidates == {"report": p.total_time}


# The report's III.7 on its case with joint 1's limit lowered: the figures of bench/bench_torque.py.
REPORT_TIMES = {4.0: 14.075, 2.0: 18.948, 1.0: 32.631}


@pytest.mark.parametrize("limit", [4.0, 2.0, 1.0])
def test_report_method_keeps_its_figures(limit):
    # the report's III.7 on the report's construction (no spline states): its published figures
    p = puma(joint1(limit), method="report", spline_states=False)
    assert p.total_time == pytest.approx(REPORT_TIMES[limit], abs=5e-4)


@pytest.mark.parametrize("limit", [4.0, 2.0, 1.0])
def test_joint_method_is_verified_and_faster_than_the_reports(limit):
    p = puma(joint1(limit))  # verified with the torque at 1 kHz
    d = p.dynamics
    # the per-joint rounds' plan, or (where the torque binds hard) the retiming of a path
    assert d.method == "joint" and d.kept in ("joint", "retimed", "retimed unscaled")
    assert p.total_time <= d.candidates["report"] and p.total_time < REPORT_TIMES[limit] - 1e-3
    assert p.total_time == min(d.candidates.values())


# TOPP-RA 0.6's time on the same via-points and limits (bench/bench_torque.py: a not-a-knot
# spline, 1000 grid points; its torque 14 % and 23 % over the limits between them)
TOPPRA_TIMES = {2.0: 15.957, 1.0: 18.907}


@pytest.mark.parametrize("limit", [2.0, 1.0])
def test_lowered_limits_construct_faster_plans_where_the_torque_binds_hard(limit):
    # the construction again under joint 1's acceleration limit lowered by its K*^2 or K*:
    # 16.688 -> 14.667 s at 2 N m, 24.653 -> 20.338 s at 1 N m, verified with the torque
    p = puma(joint1(limit))
    d = p.dynamics
    assert d.lowered_acceleration is not None and d.lowered_acceleration[0] < 1.0
    assert all(f == 1.0 for f in d.lowered_acceleration[1:])  # joint 1's torque alone was over
    assert {"lowered 2", "lowered 1"} <= set(d.candidates) and p.total_time == min(d.candidates.values())
    assert d.joint_scales[0] == pytest.approx(d.global_scale) and d.unscaled_time < p.total_time
    assert p.total_time < {2.0: 14.7, 1.0: 20.4}[limit]
    if limit == 2.0:
        assert p.total_time < TOPPRA_TIMES[limit]


def test_lowered_constructions_past_their_sample_count_are_not_built_and_the_notes_say_so(monkeypatch):
    # the module (``planner.plan`` as an attribute is the function); 1,000 samples: the
    # report's case at 2 N m has 13,418
    monkeypatch.setattr(sys.modules["planner.plan"], "LOWERED_MAX_SAMPLES", 1000)
    p = puma(joint1(2.0))
    assert p.dynamics.lowered_acceleration is None and "lowered 2" not in p.dynamics.candidates
    # the per-joint rounds' plan alone, or the retiming of its path or of the unscaled plan's
    assert min(t for k, t in p.dynamics.candidates.items() if not k.startswith("retimed")) == pytest.approx(
        16.688, abs=5e-4)
    assert p.total_time == min(p.dynamics.candidates.values())
    assert any("no construction under lowered limits" in n and "13,418 torque samples" in n for n in p.notes), p.notes


def test_with_the_refinement_the_lowered_constructions_wait_for_it_to_fail():
    body = dict(limits=Limits(np.deg2rad(VEL), np.deg2rad(ACC), np.deg2rad(JERK), PUMA.lower, PUMA.upper, joint1(2.0)),
                robot="puma600", dynamics=True)
    refined = plan_verified(Problem(np.deg2rad(PUMA_VIA_DEG), refine=True, **body))
    alone = plan_verified(Problem(np.deg2rad(PUMA_VIA_DEG), **body))
    assert refined.refine.kept == "refined" and refined.total_time < alone.total_time
    assert refined.dynamics.lowered_acceleration is None and "lowered 2" not in refined.dynamics.candidates


def moving_start(a_fraction, continuity="C2"):
    v0, a0 = np.zeros(6), np.zeros(6)
    v0[0], a0[0] = 0.2, a_fraction * np.deg2rad(ACC[0])
    lim = Limits(np.deg2rad(VEL), np.deg2rad(ACC), np.deg2rad(JERK), PUMA.lower, PUMA.upper, joint1(2.0))
    return Problem(np.deg2rad(PUMA_VIA_DEG), lim, continuity=continuity, robot="puma600", dynamics=True,
                   start_velocity=v0, start_acceleration=a0 if continuity == "C2" else None)


@pytest.mark.parametrize("method", ["joint", "report"])
def test_a_moving_start_keeps_its_state_through_the_dynamic_scaling(method):
    # the start's pair (no duration: the caller's state) is never time-scaled with the others,
    # and every candidate passes the verifier (the next test has the case that broke it)
    p = plan_verified(replace(moving_start(0.3), dynamics_method=method))
    assert p.dynamics.iterations > 0 or p.dynamics.lowered_acceleration is not None
    assert p.trajectory.evaluate(np.array([0.0]), 1)[0, 0] == pytest.approx(0.2, abs=1e-9)
    assert p.trajectory.evaluate(np.array([0.0]), 2)[0, 0] == pytest.approx(0.3 * np.deg2rad(ACC[0]), abs=1e-9)


def test_a_moving_start_the_reports_rule_cannot_keep_is_refused_naming_the_method():
    # joint 1 leaves at 1 rad/s and 0.4 of its acceleration limit: the report's rule lowers its
    # first connection's limits below what that state needs (no connection is left), so the
    # request names the method; the per-joint rules find no plan that keeps the state either,
    # and say so (never an unverified plan). At 0.8 rad/s both methods plan it.
    p = moving_start(0.4)
    v0 = p.start_velocity.copy()
    v0[0] = 1.0
    p = replace(p, start_velocity=v0)
    with pytest.raises(InvalidProblem) as e:
        plan(replace(p, dynamics_method="report"))
    assert e.value.field == "dynamics_method" and "never scales that state" in str(e.value)
    with pytest.raises(InfeasibleProblem, match="no dynamic scaling of this plan holds the torque"):
        plan(p)
    v0[0] = 0.8
    for method in ("report", "joint"):
        slower = plan_verified(replace(p, start_velocity=v0, dynamics_method=method))
        assert slower.trajectory.evaluate(np.array([0.0]), 1)[0, 0] == pytest.approx(0.8, abs=1e-9)


def test_a_moving_start_that_needs_more_torque_than_the_limit_is_refused_naming_it():
    # joint 1 leaves at 0.8 of its acceleration limit: 3.05 N m at the start, over its 2 N m.
    # Before: the report's rule time-scaled the start's pair with its neighbours and its plan
    # left at 0.162 rad/s where 0.2 was asked, returned unverified; the per-joint method
    # refused the start as leaving the position bounds. No plan can leave this state.
    with pytest.raises(InvalidProblem) as e:
        plan(moving_start(0.8))
    assert e.value.field == "start_state" and "3.053 N m on joint1" in str(e.value)
    # in C1 its acceleration may jump there: gravity and the velocity terms alone, well within
    assert plan_verified(moving_start(0.8, "C1")).verification.ok


def test_joint_method_where_joint1s_own_inertia_binds_costs_next_to_nothing():
    # At 4 N m the excess is joint 1's own M_11 qdd_1 in connections with slack: lowering its
    # acceleration there alone keeps the unscaled time (13.921 s; the report's rule 14.075 s)
    p = puma(joint1(4.0))
    assert p.total_time <= p.dynamics.unscaled_time * (1 + 1e-6)
    assert p.dynamics.scaled_connections and all(s.joint == 0 for s in p.dynamics.scaled_connections)


@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_joint_method_with_payload_and_either_continuity_is_never_slower(continuity):
    fast, report = (puma(joint1(4.0), True, method=m, continuity=continuity) for m in ("joint", "report"))
    assert fast.total_time <= report.total_time


def test_unknown_dynamics_method_is_refused_naming_the_field():
    with pytest.raises(InvalidProblem) as e:
        Problem(np.deg2rad(PUMA_VIA_DEG), Limits(np.deg2rad(VEL), np.deg2rad(ACC), np.deg2rad(JERK), PUMA.lower,
                                                 PUMA.upper, REPORT_TORQUE.copy()),
                robot="puma600", dynamics=True, dynamics_method="fast")
    assert e.value.field == "dynamics_method"
    body = {"robot": "puma600", "units": "deg", "via_points": PUMA_VIA_DEG, "dynamics_method": "fast"}
    with pytest.raises(ValidationError) as v:
        PlanRequest.model_validate(body)
    assert [err["loc"] for err in v.value.errors()] == [("dynamics_method",)]


def test_request_dynamics_method_reaches_the_plan():
    body = {"robot": "puma600", "units": "deg", "via_points": PUMA_VIA_DEG, "sample_rate": 10,
            "limits": {"velocity": VEL, "acceleration": ACC, "jerk": JERK, "torque": joint1(2.0).tolist()}}
    default = plan_request(PlanRequest.model_validate(body))
    report = plan_request(PlanRequest.model_validate({**body, "dynamics_method": "report"}))
    assert default.report.checks.ok and report.report.checks.ok
    assert default.report.dynamics.method == "joint" and report.report.dynamics.method == "report"
    assert default.total_time < report.total_time


def test_gravity_beyond_the_limit_is_infeasible_naming_joint_and_via_point():
    # Joint 3 holds about 22 N m of gravity at via-point 2 (0-based 1): 18 N m cannot hold it
    tq = REPORT_TORQUE.copy()
    tq[2] = 18.0
    with pytest.raises(InfeasibleProblem) as e:
        puma(tq)
    assert e.value.joint == 2 and e.value.via_point == 1 and "joint3" in str(e.value)


def test_service_request_with_tight_torque_reports_scaled_segments():
    body = {"robot": "puma600", "units": "deg", "via_points": PUMA_VIA_DEG,
            "limits": {"velocity": VEL, "acceleration": ACC, "jerk": JERK,
                       "torque": [4.0, 186.4, 89.4, 24.2, 20.1, 21.3]}, "sample_rate": 50}
    resp = plan_request(PlanRequest.model_validate(body))
    assert resp.report.checks.ok
    assert resp.report.dynamics.scaled_connections or resp.report.dynamics.scaled_pairs
    assert resp.report.checks.max_ratio.torque[0] <= 1.0
    tau = np.array(resp.samples.torque)
    assert tau.shape == (len(resp.samples.t), 6) and np.abs(tau[:, 0]).max() <= 4.0 * (1 + 1e-6)
    assert resp.joint_trajectory.points[3].effort == pytest.approx(tau[3].tolist())


def test_second_robot_plans_random_via_points_end_to_end():
    ur5 = get_robot("ur5")
    rng = np.random.default_rng(11)
    lo, hi = np.maximum(ur5.lower, -2.5), np.minimum(ur5.upper, 2.5)
    via = rng.uniform(lo, hi, size=(6, ur5.n_joints))
    N = ur5.n_joints
    lim = Limits(np.full(N, 1.5), np.full(N, 3.0), np.full(N, 10.0), ur5.lower, ur5.upper, ur5.effort.copy())
    p = plan_verified(Problem(via, lim, robot="ur5", dynamics=True, joint_names=list(ur5.joint_names)))
    assert len(p.verification.max_ratio["torque"]) == N
    assert p.total_time >= p.lower_bound


# Three via-points whose middle pose (joint 1 at 2.5, joint 2 at -2.5, joint 3 at its lower
# bound) needs 60.79 N m on joint 2: in unconstrained mode the arm never takes it (joint 3
# leaves its bound only after joint 2 is there, joint 1 goes on at its own pace)
UNTAKEN = np.array([[-2.5, -0.8573009, -np.pi / 4, -1.9198622, -1.7453293, -2.5],
                    [2.5, -2.5, -np.pi / 4, -1.9198622, -1.7453293, -2.5],
                    [-2.5, -2.5, 2.5, -1.9198622, -1.7453293, -2.5]])


def untaken(mode, torque, **kw):
    lim = Limits(np.deg2rad(VEL), np.deg2rad(ACC), np.deg2rad(JERK), PUMA.lower, PUMA.upper, np.asarray(torque, float))
    return Problem(np.clip(UNTAKEN, PUMA.lower, PUMA.upper), lim, mode=mode, robot="puma600", dynamics=True, **kw)


def test_in_unconstrained_mode_only_the_poses_the_arm_takes_must_hold_their_gravity():
    from planner.dynamics import gravity_torques
    from planner.robots import load_model

    free = plan_verified(untaken("unconstrained", REPORT_TORQUE))
    model = load_model("puma600")
    tr = free.trajectory
    path = np.abs(gravity_torques(model, model.createData(), tr.evaluate(tr.sample_times(1000.0), 0))).max(axis=0)
    middle = abs(gravity_torques(model, model.createData(), untaken("constrained", REPORT_TORQUE).via_points[1])[0, 1])
    assert middle > 1.5 * path[1]  # the middle pose needs more than any pose of the path
    tq = REPORT_TORQUE.copy()
    tq[1] = 1.2 * path[1]
    p = plan_verified(untaken("unconstrained", tq))  # verified with the torque at 1 kHz
    assert max(p.verification.max_ratio.torque) <= 1.0
    with pytest.raises(InfeasibleProblem) as e:  # constrained: every joint is at via-point 1 at once
        plan(untaken("constrained", tq))
    assert e.value.via_point == 1 and e.value.joint == 1 and "cannot hold via-point 1" in str(e.value)


def test_an_unholdable_last_via_point_is_not_blamed_on_a_moving_start():
    # found by the random tests: three via-points, a moving start, the last row index equal
    # to the last stretch's: the pose's gravity was reported as the end state's fault
    tq = REPORT_TORQUE.copy()
    tq[1] = 30.0
    v0 = np.zeros(6)
    v0[0] = 0.5
    with pytest.raises(InfeasibleProblem) as e:
        plan(untaken("constrained", tq, start_velocity=v0))
    assert not isinstance(e.value, InvalidProblem) and e.value.via_point == 1 and "gravity" in str(e.value)


def test_a_joint_moving_a_few_ulps_does_not_leave_the_per_joint_method_without_a_plan():
    # found by the random tests: the UR5's shoulder lift moves by 4.4e-16 rad, so the planner
    # works with its velocity limit lowered to 1.7e-10 rad/s (planner.units.representable);
    # judged by that limit, the rounding of its pieces refused every candidate of the
    # per-joint method, which raised where the report's method planned. The candidates are
    # judged by the user's limits, as the plan is.
    ur5 = get_robot("ur5")
    lo, hi = np.maximum(ur5.lower, -2.5), np.minimum(ur5.upper, 2.5)
    u = np.zeros((3, 6))
    u[1, 0], u[1, 1] = 1.0, 1e-16
    via = lo + u * (hi - lo)
    assert 0 < np.ptp(via[:, 1]) < 1e-15
    N = ur5.n_joints
    tq = ur5.effort.copy()
    tq[0] = 2.0
    lim = Limits(np.full(N, 1.5), np.full(N, 3.0), np.full(N, 10.0), ur5.lower, ur5.upper, tq)
    p = plan_verified(Problem(via, lim, robot="ur5", dynamics=True, joint_names=list(ur5.joint_names)))
    report = plan_verified(Problem(via, replace(lim, torque=tq.copy()), robot="ur5", dynamics=True,
                                   joint_names=list(ur5.joint_names), dynamics_method="report"))
    assert p.total_time <= report.total_time and max(p.verification.max_ratio.torque) <= 1.0
