"""Issue 15, the outputs a controller takes: ``joint_trajectory`` as a whole ROS 2
``trajectory_msgs/msg/JointTrajectory`` (header, one point per sample or per via-point),
CDR through rosbags' ROS 2 typestore, the CSV of a response, ``scaling`` (MoveIt's factors)
and ``timing`` (a minimum duration and a time quantum, by a uniform slow-down).

Every plan is judged again here, independently of the response's own report: the exact
pieces read back from the JSON go through ``planner.checks.verify``.
"""

from __future__ import annotations

import copy
import csv
import io
import json
import math

import numpy as np
import pytest
from pydantic import ValidationError

from planner.checks.verify import verify
from planner.cli import main as planner_main
from planner.wire import PUMA_EXAMPLE, PlanRequest, csv_columns, plan_request, ros2_message, trajectory_csv, trajectory_of
from server.cli import main as ocqs_main

# three joints, no robot: a plan of milliseconds
BASE = {
    "robot": None,
    "units": "rad",
    "via_points": [[0.0, 0.5, -0.3], [1.0, -0.2, 0.4], [0.4, 0.9, 1.2], [-0.5, 0.1, 0.0]],
    "limits": {"velocity": [1.0, 1.5, 0.8], "acceleration": [2.0, 1.0, 1.5], "jerk": [5.0, 4.0, 6.0]},
    "search": {"enabled": False},
    "sample_rate": 50,
}


def request(**changes) -> PlanRequest:
    body = copy.deepcopy(BASE)
    body.update(changes)
    return PlanRequest.model_validate(body)


def planned(**changes):
    req = request(**changes)
    resp = plan_request(req)
    body = resp.model_dump(mode="json")
    again = verify(trajectory_of(body), req.to_problem())
    assert resp.report.checks.ok and again.ok, resp.report.checks.violations + again.violations
    return req, resp, body


def seconds(d) -> float:
    return d["sec"] + 1e-9 * d["nanosec"]


# ---- joint_trajectory: a whole JointTrajectory -----------------------------------------


def test_joint_trajectory_is_a_whole_message_and_version_1_keys_stay():
    _, resp, body = planned()
    jt = body["joint_trajectory"]
    assert set(jt) == {"header", "joint_names", "points"}
    assert jt["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": ""}
    assert jt["joint_names"] == body["joint_names"]
    assert set(jt["points"][0]) == {"positions", "velocities", "accelerations", "effort", "time_from_start"}
    assert jt["points"][0]["effort"] == []  # no dynamics without a robot
    assert len(jt["points"]) == len(body["samples"]["t"])
    for key in ("total_time", "units", "mode", "joint_names", "via_times", "pieces", "samples", "report"):
        assert key in body
    np.testing.assert_allclose([seconds(p["time_from_start"]) for p in jt["points"]], body["samples"]["t"], atol=1e-9)


def test_header_comes_from_the_request():
    _, _, body = planned(header={"frame_id": "base_link", "stamp": {"sec": 17, "nanosec": 250}})
    assert body["joint_trajectory"]["header"] == {"stamp": {"sec": 17, "nanosec": 250}, "frame_id": "base_link"}
    _, _, body = planned(header={"frame_id": "world"})
    assert body["joint_trajectory"]["header"] == {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "world"}


@pytest.mark.parametrize("header, field", [({"stamp": {"sec": 0, "nanosec": 10 ** 9}}, "nanosec"),
                                           ({"stamp": {"sec": 2 ** 31}}, "sec"),
                                           ({"frame_id": 3}, "frame_id"), ({"seq": 1}, "seq")])
def test_bad_header_names_its_field(header, field):
    with pytest.raises(ValidationError) as exc:
        request(header=header)
    assert any(field in e["loc"] for e in exc.value.errors()), exc.value.errors()


def test_via_points_give_one_point_per_via_point_with_its_exact_state():
    req, resp, body = planned(trajectory_points="via_points", sample_rate=0)
    traj = trajectory_of(body)
    pts = body["joint_trajectory"]["points"]
    assert body["samples"] is None and len(pts) == len(req.via_points)
    t = np.array([seconds(p["time_from_start"]) for p in pts])
    np.testing.assert_allclose(t, body["via_times"][0], atol=1e-9)
    assert (np.diff(t) > 0).all()
    np.testing.assert_allclose([p["positions"] for p in pts], req.via_points, atol=1e-9)
    np.testing.assert_allclose([p["velocities"] for p in pts], traj.evaluate(body["via_times"][0], 1), atol=1e-12)
    np.testing.assert_allclose([p["accelerations"] for p in pts], traj.evaluate(body["via_times"][0], 2), atol=1e-12)
    assert np.abs(pts[0]["velocities"]).max() < 1e-9 and np.abs(pts[-1]["velocities"]).max() < 1e-9
    assert np.abs(pts[1]["velocities"]).max() > 1e-3  # a via-point passed in motion, not a stop


def test_via_points_in_degrees_are_radians_and_carry_the_effort_with_the_dynamics():
    req = PlanRequest.model_validate({**copy.deepcopy(PUMA_EXAMPLE), "search": {"enabled": False},
                                      "trajectory_points": "via_points"})
    resp = plan_request(req)
    pts = resp.joint_trajectory.points
    assert resp.report.checks.ok and len(pts) == len(req.via_points)
    np.testing.assert_allclose([p.positions for p in pts], np.deg2rad(req.via_points), atol=1e-9)
    assert all(len(p.effort) == req.n_joints for p in pts)
    assert resp.samples is not None and len(resp.samples.t) > len(pts)  # the samples stay in `samples`


def test_via_points_need_constrained_mode():
    with pytest.raises(ValidationError, match="trajectory_points"):
        request(trajectory_points="via_points", mode="unconstrained")


def test_cdr_round_trip_through_the_ros2_typestore():
    from rosbags.typesys import Stores, get_typestore

    req = PlanRequest.model_validate({**copy.deepcopy(PUMA_EXAMPLE), "search": {"enabled": False},
                                      "sample_rate": 20, "header": {"frame_id": "base", "stamp": {"sec": 3}}})
    msg = ros2_message(plan_request(req))
    assert msg["points"][5]["effort"]  # the dynamics ran: efforts are there
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    Time, Duration = T["builtin_interfaces/msg/Time"], T["builtin_interfaces/msg/Duration"]
    Header, Point = T["std_msgs/msg/Header"], T["trajectory_msgs/msg/JointTrajectoryPoint"]
    ros = T["trajectory_msgs/msg/JointTrajectory"](
        header=Header(stamp=Time(**msg["header"]["stamp"]), frame_id=msg["header"]["frame_id"]),
        joint_names=msg["joint_names"],
        points=[Point(positions=np.array(p["positions"]), velocities=np.array(p["velocities"]),
                      accelerations=np.array(p["accelerations"]), effort=np.array(p["effort"], float),
                      time_from_start=Duration(**p["time_from_start"])) for p in msg["points"]])
    raw = ts.serialize_cdr(ros, "trajectory_msgs/msg/JointTrajectory")
    back = ts.deserialize_cdr(raw, "trajectory_msgs/msg/JointTrajectory")
    assert back.header.frame_id == "base" and back.header.stamp.sec == 3 and back.header.stamp.nanosec == 0
    assert list(back.joint_names) == msg["joint_names"]
    assert len(back.points) == len(msg["points"])
    for got, want in zip(back.points, msg["points"]):
        for key in ("positions", "velocities", "accelerations", "effort"):
            assert getattr(got, key).tolist() == want[key]  # float64 in CDR: bit for bit
        assert (got.time_from_start.sec, got.time_from_start.nanosec) == (want["time_from_start"]["sec"],
                                                                          want["time_from_start"]["nanosec"])


def test_ros2_message_without_points_says_what_to_ask_for():
    req = request(sample_rate=0)
    with pytest.raises(ValueError, match="sample_rate"):
        ros2_message(plan_request(req))


# ---- CSV -----------------------------------------------------------------------------


def test_csv_of_a_response_is_radians_from_the_pieces():
    body = copy.deepcopy(BASE)
    body.update(units="deg", via_points=np.rad2deg(BASE["via_points"]).tolist(),
                limits={k: np.rad2deg(v).tolist() for k, v in BASE["limits"].items()})
    req = PlanRequest.model_validate(body)
    out = plan_request(req).model_dump(mode="json")
    rows = list(csv.DictReader(io.StringIO(trajectory_csv(out))))
    names = out["joint_names"]
    assert list(rows[0]) == csv_columns(names)
    assert [float(r["t"]) for r in rows] == out["samples"]["t"]
    for r, i in zip(rows, range(len(rows))):
        for j, name in enumerate(names):
            assert float(r[f"{name}_position"]) == pytest.approx(math.radians(out["samples"]["position"][i][j]),
                                                                  abs=1e-12)
            assert float(r[f"{name}_velocity"]) == pytest.approx(math.radians(out["samples"]["velocity"][i][j]),
                                                                  abs=1e-12)
    rows = list(csv.DictReader(io.StringIO(trajectory_csv(out, rate=10.0))))
    assert float(rows[1]["t"]) == pytest.approx(0.1) and float(rows[-1]["t"]) == out["total_time"]


# ---- scaling -------------------------------------------------------------------------


def test_velocity_scaling_half_keeps_every_velocity_ratio_at_most_a_half():
    _, full, _ = planned()
    req, resp, body = planned(scaling={"velocity": 0.5})
    ratios = resp.report.checks.max_ratio
    assert max(ratios.velocity) <= 0.5 * (1 + 1e-9)
    assert max(ratios.velocity) > 0.45  # against the request's own limits: the scaled ones are reached
    assert resp.total_time > full.total_time
    lim = req.to_problem().limits
    np.testing.assert_allclose(lim.velocity, 0.5 * np.asarray(BASE["limits"]["velocity"]))
    np.testing.assert_allclose(lim.acceleration, BASE["limits"]["acceleration"])
    v = np.abs(trajectory_of(body).evaluate(np.linspace(0, resp.total_time, 2001), 1))
    assert (v <= 0.5 * np.asarray(BASE["limits"]["velocity"]) * (1 + 1e-9)).all()


def test_all_three_factors_scale_their_limits():
    req, resp, _ = planned(scaling={"velocity": 0.8, "acceleration": 0.5, "jerk": 0.25}, continuity="C2")
    r = resp.report.checks.max_ratio
    assert max(r.velocity) <= 0.8 + 1e-9 and max(r.acceleration) <= 0.5 + 1e-9 and max(r.jerk) <= 0.25 + 1e-9


@pytest.mark.parametrize("name", ["velocity", "acceleration", "jerk"])
@pytest.mark.parametrize("value", [0, 0.0, -0.5, 1.5, float("nan"), True, "0.5"])
def test_scaling_outside_zero_one_names_the_field(name, value):
    with pytest.raises(ValidationError) as exc:
        request(scaling={name: value})
    assert [e["loc"] for e in exc.value.errors()] == [("scaling", name)]


# ---- timing --------------------------------------------------------------------------


def test_duration_quantum_makes_the_total_time_a_multiple_and_the_samples_too():
    _, free, _ = planned()
    q = 0.004
    _, resp, body = planned(timing={"duration_quantum": q}, sample_rate=30)
    T = resp.total_time
    k = round(T / q)
    assert abs(T - k * q) <= 1e-12 * T
    assert free.total_time <= T < free.total_time + q * (1 + 1e-9)
    t = np.asarray(body["samples"]["t"])
    assert np.abs(t / q - np.round(t / q)).max() < 1e-9
    assert t[-1] == T and len(t) > 2
    assert np.diff(t)[:-1] == pytest.approx(8 * q)  # 1/30 s is nearest 8 quanta
    rep = resp.report
    assert rep.timing.planned_time == pytest.approx(free.total_time)
    assert rep.timing.dilation == pytest.approx(T / free.total_time)
    assert rep.gap == pytest.approx(T / rep.lower_bound)
    stamps = [seconds(p["time_from_start"]) for p in body["joint_trajectory"]["points"]]
    np.testing.assert_allclose(stamps, t, atol=1e-9)


def test_min_duration_longer_than_the_plan_gives_exactly_it():
    _, free, _ = planned()
    D = free.total_time * 1.7 + 0.123
    req, resp, body = planned(timing={"min_duration": D})
    assert resp.total_time == D
    assert all(j[-1]["t1"] == D for j in body["pieces"]) and all(v[-1] == D for v in body["via_times"])
    c = D / free.total_time
    r0, r1 = free.report.checks.max_ratio, resp.report.checks.max_ratio
    np.testing.assert_allclose(r1.velocity, np.asarray(r0.velocity) / c, rtol=1e-6)
    np.testing.assert_allclose(r1.acceleration, np.asarray(r0.acceleration) / c ** 2, rtol=1e-6)
    np.testing.assert_allclose(r1.jerk, np.asarray(r0.jerk) / c ** 3, rtol=1e-6)
    np.testing.assert_allclose(trajectory_of(body).evaluate(body["via_times"][0]), req.via_points, atol=1e-9)
    assert resp.report.gap == pytest.approx(D / resp.report.lower_bound)


def test_min_duration_shorter_than_the_plan_changes_nothing_and_both_together_round_up():
    _, free, _ = planned()
    _, resp, _ = planned(timing={"min_duration": free.total_time / 2})
    assert resp.total_time == free.total_time and resp.report.timing.dilation == 1.0
    _, resp, _ = planned(timing={"min_duration": 10.0, "duration_quantum": 0.3})
    assert resp.total_time == pytest.approx(10.2, rel=1e-12)


def test_timing_with_the_dynamics_is_verified_again_with_the_torque():
    req = PlanRequest.model_validate({**copy.deepcopy(PUMA_EXAMPLE), "search": {"enabled": False},
                                      "sample_rate": 10, "timing": {"duration_quantum": 0.01}})
    resp = plan_request(req)
    assert resp.report.checks.ok and resp.report.checks.max_ratio.torque
    assert abs(resp.total_time / 0.01 - round(resp.total_time / 0.01)) < 1e-9


@pytest.mark.parametrize("timing, field", [({"duration_quantum": 0}, "duration_quantum"),
                                           ({"min_duration": -1.0}, "min_duration"),
                                           ({"min_duration": 1e9}, "min_duration"),
                                           ({"quantum": 0.1}, "quantum")])
def test_bad_timing_names_its_field(timing, field):
    with pytest.raises(ValidationError) as exc:
        request(timing=timing)
    assert any(e["loc"][:2] == ("timing", field) for e in exc.value.errors()), exc.value.errors()


# ---- command line --------------------------------------------------------------------


@pytest.fixture
def request_file(tmp_path):
    path = tmp_path / "request.json"
    path.write_text(json.dumps({**BASE, "header": {"frame_id": "base_link"}}), encoding="utf-8")
    return str(path)


@pytest.mark.parametrize("main", [planner_main, ocqs_main], ids=["python -m planner", "ocqs"])
def test_command_line_formats(main, request_file, capsys):
    assert main(["plan", request_file]) == 0
    body = json.loads(capsys.readouterr().out)
    assert body["joint_trajectory"]["header"]["frame_id"] == "base_link"
    assert main(["plan", request_file, "--format", "ros2", "--compact"]) == 0
    out = capsys.readouterr().out
    assert out.count("\n") == 1 and json.loads(out) == body["joint_trajectory"]
    assert main(["plan", request_file, "--format", "csv"]) == 0
    reader = csv.DictReader(io.StringIO(capsys.readouterr().out))
    rows = list(reader)
    assert reader.fieldnames == csv_columns(body["joint_names"])
    assert [float(r["t"]) for r in rows] == body["samples"]["t"]
    assert [float(r["joint2_position"]) for r in rows] == [p[1] for p in body["samples"]["position"]]


def test_command_line_ros2_without_points_is_status_2(tmp_path, capsys):
    path = tmp_path / "request.json"
    path.write_text(json.dumps({**BASE, "sample_rate": 0}), encoding="utf-8")
    assert planner_main(["plan", str(path), "--format", "ros2"]) == 2
    assert "sample_rate" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        planner_main(["plan", str(path), "--format", "yaml"])


def test_table_names_the_slow_down(tmp_path, capsys):
    path = tmp_path / "request.json"
    path.write_text(json.dumps({**BASE, "timing": {"min_duration": 20.0}}), encoding="utf-8")
    assert planner_main(["plan", str(path), "--table"]) == 0
    assert "to 20.000000 s" in capsys.readouterr().out
