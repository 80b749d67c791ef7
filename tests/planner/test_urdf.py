"""Robots from URDF text (planner.robots.urdf): joints and limits read, hostile input
refused, dynamics from the same URDF through Pinocchio, and every built-in robot planning."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from planner.errors import InvalidProblem
from planner.robots import builtin_names, get_robot, load_model, robot_from_urdf
from planner.robots.model import Payload
from planner.robots.urdf import MAX_URDF_CHARS
from planner.wire import PlanRequest, plan_request
from tests.helpers.responses import assert_pieces_verified
from tests.helpers.urdf import (
    BILLION_LAUGHS,
    DOCTYPE_ONLY,
    EXTERNAL_ENTITY,
    THREE_JOINT_LIMITS,
    THREE_JOINT_URDF,
    three_joint_request,
)


def three():
    return robot_from_urdf(THREE_JOINT_URDF, joint_limits=THREE_JOINT_LIMITS)


def test_the_three_joint_urdf_is_read_joint_by_joint():
    info = three()
    assert info.joint_names == ("shoulder", "wrist", "slide")
    assert info.kinds == ("revolute", "continuous", "prismatic")
    assert list(info.linear) == [False, False, True]
    np.testing.assert_array_equal(info.lower, [-2.0, -np.inf, 0.0])
    np.testing.assert_array_equal(info.upper, [2.0, np.inf, 0.3])
    np.testing.assert_array_equal(info.velocity, [2.0, 2.5, 0.5])  # the wrist's tightened by joint_limits
    np.testing.assert_array_equal(info.acceleration, [5.0, 8.0, 1.0])
    np.testing.assert_array_equal(info.jerk, [50.0, 80.0, 10.0])
    np.testing.assert_array_equal(info.effort, [80.0, 20.0, 100.0])
    assert info.has_dynamics and info.flange == "tool"
    assert info.key.startswith("urdf:") and get_robot(info.key) is info


def test_the_urdfs_dynamics_are_pinocchios_on_the_same_text():
    """The planner's model (continuous written as revolute) against Pinocchio's own parse of
    the URDF as given (a continuous joint there has cos and sin as its configuration)."""
    ours = load_model(three().key)
    native = pin.buildModelFromXML(THREE_JOINT_URDF)
    assert tuple(ours.names[1:]) == tuple(native.names[1:]) == ("shoulder", "wrist", "slide")
    assert (ours.nq, native.nq) == (3, 4)
    rng = np.random.default_rng(3)
    d1, d2 = ours.createData(), native.createData()
    for _ in range(20):
        q, v, a = rng.uniform(-2, 2, 3), rng.uniform(-3, 3, 3), rng.uniform(-5, 5, 3)
        q[2] = abs(q[2]) * 0.1
        qn = np.array([q[0], math.cos(q[1]), math.sin(q[1]), q[2]])
        np.testing.assert_allclose(pin.rnea(ours, d1, q, v, a), pin.rnea(native, d2, qn, v, a), rtol=1e-12,
                                   atol=1e-12)


def test_a_general_payload_adds_its_gravity_at_the_flange():
    key = three().key
    bare, loaded = load_model(key), load_model(key, Payload(2.0, (0.01, 0.0, 0.0), (0.001,) * 3 + (0.0,) * 3))
    q = np.array([0.5, 0.2, 0.1])
    g0 = pin.computeGeneralizedGravity(bare, bare.createData(), q)
    g1 = pin.computeGeneralizedGravity(loaded, loaded.createData(), q)
    assert abs(g1[0]) > abs(g0[0]) + 1.0  # 2 kg about 0.4 m out: about 8 N m more on the shoulder
    with pytest.raises(InvalidProblem, match="frame"):
        load_model(key, Payload(1.0, frame="nowhere"))


def test_joint_limits_may_tighten_a_urdf_limit_never_loosen_it():
    loose = {"wrist": {"has_velocity_limits": True, "max_velocity": 30.0}}
    with pytest.raises(InvalidProblem) as exc:
        robot_from_urdf(THREE_JOINT_URDF, joint_limits=loose)
    assert exc.value.field == "robot.joint_limits.wrist" and "looser" in str(exc.value)
    with pytest.raises(InvalidProblem, match="unknown key"):
        robot_from_urdf(THREE_JOINT_URDF, joint_limits={"wrist": {"max_speed": 1.0}})
    with pytest.raises(InvalidProblem, match="no joint 'elbow'"):
        robot_from_urdf(THREE_JOINT_URDF, joint_limits={"elbow": {"max_velocity": 1.0}})


def test_the_planned_joints_are_named_in_the_chains_order():
    info = robot_from_urdf(THREE_JOINT_URDF, joints=["shoulder", "slide"], joint_limits=THREE_JOINT_LIMITS)
    assert info.joint_names == ("shoulder", "slide") and info.urdf.locked == ("wrist",)
    assert tuple(load_model(info.key).names[1:]) == ("shoulder", "slide")
    for joints, field in ((["slide", "shoulder"], "chain's order"), (["tool_joint"], "fixed"),
                          (["elbow"], "no joint")):
        with pytest.raises(InvalidProblem, match=field) as exc:
            robot_from_urdf(THREE_JOINT_URDF, joints=joints)
        assert exc.value.field == "robot.joints"


@pytest.mark.parametrize("text", [BILLION_LAUGHS, EXTERNAL_ENTITY, DOCTYPE_ONLY], ids=["bomb", "entity", "doctype"])
def test_a_urdf_with_a_dtd_is_refused_before_anything_expands(text):
    with pytest.raises(InvalidProblem) as exc:
        robot_from_urdf(text)
    assert exc.value.field == "robot.urdf" and "DTD" in str(exc.value)


def test_malformed_and_oversized_urdfs_are_refused_naming_the_field():
    for text, words in (("<robot><link name='a'>", "well-formed"), ("<model/>", "not <robot>"),
                        ("<robot name='x'><link name='a'/></robot>", "no joint"),
                        (THREE_JOINT_URDF.replace('type="prismatic"', 'type="floating"'), "floating"),
                        (THREE_JOINT_URDF.replace('upper="0.3"', 'upper="-1"'), "not below"),
                        (" " * (MAX_URDF_CHARS + 1), "characters long")):
        with pytest.raises(InvalidProblem, match=words) as exc:
            robot_from_urdf(text)
        assert exc.value.field == "robot.urdf"


def test_a_urdf_without_inertials_plans_kinematically_and_refuses_the_dynamics():
    bare = THREE_JOINT_URDF
    while "<inertial>" in bare:
        a = bare.index("<inertial>")
        bare = bare[:a] + bare[bare.index("</inertial>") + len("</inertial>"):]
    body = three_joint_request(sample_rate=0)
    body["robot"]["urdf"] = bare
    req = PlanRequest.model_validate(body)
    assert not req.use_dynamics
    resp = plan_request(req)
    assert resp.report.checks.ok and resp.report.checks.max_ratio.torque is None
    with pytest.raises(ValueError, match="inertial"):
        PlanRequest.model_validate({**body, "dynamics": True})


def test_the_three_joint_robot_plans_in_deg_with_the_slide_in_metres():
    req = PlanRequest.model_validate(three_joint_request("deg"))
    resp = plan_request(req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert_pieces_verified(resp.model_dump(mode="json"), req)
    # the slide's pieces are in m, the others in deg: the last via-point read off the pieces
    end = [joint[-1] for joint in resp.pieces]
    at_end = [sum(c * (p.t1 - p.t0) ** k for k, c in enumerate(p.coeffs)) for p in end]
    np.testing.assert_allclose(at_end, [10.0, 650.0, 0.25], atol=1e-6)
    rad = plan_request(PlanRequest.model_validate(three_joint_request("rad")))
    assert rad.total_time == pytest.approx(resp.total_time, rel=1e-9)
    assert resp.report.checks.max_ratio.torque is not None and max(resp.report.checks.max_ratio.torque) <= 1.0


@pytest.mark.parametrize("N", [2, 7, 12])
def test_without_a_robot_any_number_of_joints_plans(N):
    rng = np.random.default_rng(N)
    via = np.cumsum(rng.uniform(-1.0, 1.0, (5, N)), axis=0)
    body = {"robot": None, "via_points": via.tolist(), "sample_rate": 0,
            "limits": {"velocity": [1.0] * N, "acceleration": [2.0] * N, "jerk": [10.0] * N}}
    req = PlanRequest.model_validate(body)
    resp = plan_request(req)
    assert len(resp.joint_names) == N and resp.report.checks.ok
    assert_pieces_verified(resp.model_dump(mode="json"), req)


@pytest.mark.parametrize("name", builtin_names())
def test_every_builtin_robot_plans_five_random_via_points_with_dynamics(name):
    info = get_robot(name)
    rng = np.random.default_rng(sum(map(ord, name)))
    lo = np.where(np.isfinite(info.lower), info.lower, -math.pi)
    hi = np.where(np.isfinite(info.upper), info.upper, math.pi)
    mid, half = (lo + hi) / 2.0, (hi - lo) / 2.0
    via = mid + rng.uniform(-0.4, 0.4, (5, info.n_joints)) * half  # the inner part of every range
    N = info.n_joints
    lim = {"acceleration": [2.0] * N, "jerk": [20.0] * N}
    if info.velocity is None:
        lim["velocity"] = [1.0] * N
    body = {"robot": name, "via_points": via.tolist(), "limits": lim, "sample_rate": 0, "dynamics": True}
    req = PlanRequest.model_validate(body)
    resp = plan_request(req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert resp.report.checks.max_ratio.torque is not None
    assert_pieces_verified(resp.model_dump(mode="json"), req)


def test_a_request_may_tighten_a_robots_limits_never_loosen_them():
    ok = three_joint_request(sample_rate=0, limits={"velocity": [60.0, 100.0, 0.2]})  # deg/s, deg/s, m/s
    assert plan_request(PlanRequest.model_validate(ok)).report.checks.ok
    for limits, field in (({"velocity": [60.0, 100.0, 0.6]}, "limits.velocity"),  # the slide's URDF says 0.5 m/s
                          ({"position": {"lower": [-200.0, -1e3, 0.0], "upper": [10.0, 1e3, 0.3]}},
                           "limits.position.lower"),
                          ({"torque": [80.0, 25.0, 100.0]}, "limits.torque")):
        with pytest.raises(ValueError, match=field):
            PlanRequest.model_validate(three_joint_request(sample_rate=0, limits=limits)).to_problem()


def test_a_limit_nobody_gives_is_refused_naming_it_and_the_joint():
    body = three_joint_request(sample_rate=0)
    body["robot"]["joint_limits"] = {"joint_limits": {"shoulder": {"has_jerk_limits": True, "max_jerk": 5.0}}}
    with pytest.raises(ValueError, match="limits.acceleration") as exc:
        PlanRequest.model_validate(body)
    assert "shoulder" in str(exc.value)
    with pytest.raises(ValueError, match="limits.velocity"):
        PlanRequest.model_validate({"robot": None, "via_points": [[0.0], [1.0]], "limits": {}})


def test_a_payload_in_a_request_raises_the_torques_of_any_robot():
    base = three_joint_request("deg")
    loaded = {**base, "payload": {"mass": 1.5, "com": [0.02, 0.0, 0.0], "inertia": [1e-3, 1e-3, 1e-3, 0, 0, 0]}}
    bare_resp = plan_request(PlanRequest.model_validate(base))
    req = PlanRequest.model_validate(loaded)
    assert isinstance(req.to_problem().payload, Payload)
    resp = plan_request(req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert_pieces_verified(resp.model_dump(mode="json"), req)
    # the shoulder carries the payload: its largest torque ratio grows
    assert max(resp.report.checks.max_ratio.torque) > max(bare_resp.report.checks.max_ratio.torque)
    with pytest.raises(ValueError, match="frame"):
        plan_request(PlanRequest.model_validate({**loaded, "payload": {"mass": 1.0, "frame": "nowhere"}}))
    with pytest.raises(ValueError, match="PUMA"):
        PlanRequest.model_validate({**base, "payload": True})
