"""The viewer and the offline HTML for a robot given by its URDF (issue 14).

A 3-joint URDF written here (a revolute, a continuous and a prismatic joint, with inertials
and visuals): once with meshes named ``package://...`` that resolve inside the installed
example-robot-data package, once with meshes pointing at ``/etc/passwd`` (absolute, as a
``file://`` URL, relative, and a ``package://`` name that climbs out). The viewer builds
both (meshes for the first, capsules for the second), poses them along a verified plan,
and opens no file outside the allowed roots: an audit hook (``sys.addaudithook``) records
every ``open`` while they are built. Names from the URDF show escaped wherever the viewer
shows them.
"""

from __future__ import annotations

import base64
import json
import sys
import time
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pytest
import viser

from planner.robots import get_robot, robot_from_urdf, robot_names
from tests.helpers.viewer_robots import (
    HOSTILE_MESHES,
    IMG,
    SCRIPT,
    UR5_MESHES,
    assert_response_verified,
    body,
    three_joint_urdf,
    verified,
)
from viewer import PlanViewer, export_html, load_plan
from viewer.app import profile_title, with_cursor
from viewer.plan_data import robot_for_joints
from viewer.robot import MAX_VISUALS, RobotView, mesh_roots, resolve_mesh, viewer_urdf


@pytest.fixture(scope="module")
def meshed():
    return verified(body(three_joint_urdf()))


@pytest.fixture(scope="module")
def hostile():
    """Meshes at /etc/passwd; the flange link and the prismatic joint named as markup."""
    names = ("j_rev", "j_cont", IMG)
    return verified(body(three_joint_urdf(HOSTILE_MESHES, robot=SCRIPT, tip=SCRIPT, joint3=IMG), names))


@pytest.fixture(scope="module")
def scene():
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    server.stop()


# ---- where meshes may come from ------------------------------------------------------------


def test_package_names_resolve_inside_the_example_robot_data_package():
    robots, share = mesh_roots()
    assert robots.name == "robots" and share == robots.parent
    for name in UR5_MESHES:
        path = resolve_mesh(name)
        assert path is not None and path.is_file() and path.is_relative_to(robots), name


@pytest.mark.parametrize("name", [*HOSTILE_MESHES, "package://example-robot-data/../../../../../etc/passwd",
                                  "package://../etc/passwd", "package:///etc/passwd", "meshes/base.dae",
                                  "package://pinocchio/package.xml", "package://ur_description/meshes/none.dae",
                                  "package://ur_description/\x00/base.dae", "http://example.com/a.dae"])
def test_every_other_mesh_name_resolves_to_nothing(name):
    assert resolve_mesh(name) is None


_RECORDING: list[list[str]] = []


def _record_opens(event: str, args) -> None:
    if event == "open" and _RECORDING and isinstance(args[0], (str, bytes, Path)):
        _RECORDING[-1].append(str(args[0], "utf-8", "replace") if isinstance(args[0], bytes) else str(args[0]))


def test_building_both_robots_opens_no_file_outside_the_allowed_roots(meshed, hostile):
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        RobotView(server, meshed[0].robot_key).remove()  # imports what loading a mesh needs, first
        sys.addaudithook(_record_opens)  # for the process: it records only while _RECORDING has a list
        _RECORDING.append([])
        try:
            views = [RobotView(server, req.robot_key) for req in (meshed[0], hostile[0])]
        finally:
            opened = _RECORDING.pop()
    finally:
        server.stop()
    roots = mesh_roots()
    resolved = [Path(p).resolve() for p in opened]
    meshes = {resolve_mesh(m) for m in UR5_MESHES}
    assert meshes <= set(resolved), opened  # the hook saw the meshes that were read
    assert not any(p == Path("/etc/passwd") or "passwd" in p.name for p in resolved), opened
    outside = [p for p in resolved if not any(p.is_relative_to(r) for r in roots)]
    assert outside == [], outside
    assert views[1].refused == HOSTILE_MESHES


# ---- drawn, and moving with the plan ---------------------------------------------------------


def test_a_robot_whose_meshes_resolve_is_drawn_with_them(meshed, scene):
    view = RobotView(scene, meshed[0].robot_key)
    assert view.mode == "urdf" and view.urdf is not None and view.refused == ()
    assert view.capsule_bodies == 0
    assert 0.0 <= view.lift < 0.1  # the base mesh stands on the grid


def test_a_robot_whose_meshes_are_refused_is_drawn_with_capsules(hostile, scene):
    view = RobotView(scene, hostile[0].robot_key)
    assert view.mode == "urdf" and view.urdf is None  # nothing of the URDF's visuals was loaded
    assert view.capsule_bodies == 4  # base, arm1, arm2 and the tip


def test_a_robot_without_visuals_is_drawn_with_capsules(scene):
    req, _ = verified(body(three_joint_urdf(visuals=False)))
    view = RobotView(scene, req.robot_key)
    assert view.refused == () and view.capsule_bodies == 4
    assert view.lift > 0.0  # the base's capsule stands on the grid


@pytest.mark.parametrize("which", ["meshed", "hostile"])
def test_the_drawn_robot_follows_the_plan_to_its_flange_positions(which, request, scene):
    req, out = request.getfixturevalue(which)
    plan = load_plan(out, req, plan_id=which)
    view = RobotView(scene, plan.robot)
    flange = get_robot(plan.robot).flange
    before = view.capsule_positions()
    for t, expected in zip(np.linspace(0.0, plan.total_time, 7), _flange_at(plan, 7)):
        view.set_q(plan.joint_names, plan.q(t))
        # yourdfpy's tree, as drawn, against Pinocchio's forward kinematics of the same URDF
        np.testing.assert_allclose(view.link_position(flange), expected, atol=1e-6)
    if which == "hostile":
        moved = np.linalg.norm(view.capsule_positions() - before, axis=1)
        # base, arm1 (its origin on the first axis: it turns in place), arm2, tip
        assert moved[0] < 1e-12 and moved[1] < 1e-9 and (moved[2:] > 0.01).all(), moved


def _flange_at(plan, k: int) -> np.ndarray:
    from viewer.plan_data import flange_positions

    t = np.linspace(0.0, plan.total_time, k)
    return flange_positions(plan.robot, np.array([plan.q(ti) for ti in t]))


@pytest.mark.parametrize("name", [n for n in robot_names() if n != "puma600"])
def test_every_built_in_arm_is_drawn_with_all_its_meshes(name, scene):
    view = RobotView(scene, name)
    assert view.mode == "urdf" and view.urdf is not None
    assert view.refused == () and view.capsule_bodies == 0  # every package:// name resolved
    assert np.isfinite(view.lift) and abs(view.lift) < 0.5


def test_a_built_in_arm_with_meshes_is_drawn_and_posed(scene):
    view = RobotView(scene, "ur5")
    info = get_robot("ur5")
    assert view.urdf is not None and view.capsule_bodies == 0
    q = np.linspace(-1.0, 1.0, info.n_joints)
    view.set_q(info.joint_names, q)
    from viewer.plan_data import flange_positions

    np.testing.assert_allclose(view.link_position(info.flange), flange_positions("ur5", q[None])[0], atol=1e-6)


# ---- units, limits, continuous joints ----------------------------------------------------


def test_a_prismatic_joint_stays_in_metres_in_a_deg_plan(meshed):
    req, out = meshed
    plan = load_plan(out, req)
    np.testing.assert_allclose(plan.unit_factors, [np.pi / 180, np.pi / 180, 1.0])
    np.testing.assert_allclose(plan.via_q, np.array(req.via_points) * plan.unit_factors, atol=1e-9)
    assert plan.joint_unit(2) == "m" and plan.joint_unit(0) == "deg"
    assert profile_title(plan, "velocity", 2) == "velocity (m/s) · j_pri"
    assert profile_title(plan, "torque", 2) == "torque (N) · j_pri"
    assert profile_title(plan, "jerk", 1) == "jerk (deg/s³) · j_cont"


def test_limits_left_to_the_robot_are_drawn_from_its_urdf_and_joint_limits(meshed):
    req, out = meshed
    lim = load_plan(out, req).limits
    assert not lim.inferred
    np.testing.assert_allclose(lim.velocity, [np.rad2deg(2.0), np.rad2deg(3.0), 0.5])
    np.testing.assert_allclose(lim.acceleration, [np.rad2deg(4.0), np.rad2deg(6.0), 1.5])
    np.testing.assert_allclose(lim.band("position", 2), (0.0, 0.3))
    np.testing.assert_allclose(lim.band("torque", 2), (-500.0, 500.0))


def test_a_saved_response_of_a_urdf_robot_is_read_with_its_key(meshed):
    req, out = meshed
    with pytest.raises(ValueError):
        robot_for_joints(out["joint_names"])  # no built-in robot has these joints
    plan = load_plan(out, robot=req.robot_key)
    assert plan.limits.inferred and plan.robot == req.robot_key
    np.testing.assert_allclose(plan.limits.band("position", 2), (0.0, 0.3))  # metres, not degrees
    np.testing.assert_allclose(plan.via_q, np.array(req.via_points) * plan.unit_factors, atol=1e-9)


def test_a_continuous_joint_has_no_position_band_and_its_plot_data_are_finite(meshed):
    req, out = meshed
    plan = load_plan(out, req)
    assert plan.limits.band("position", 1) == (-np.inf, np.inf)
    x, y, hi, lo, cursor = with_cursor(plan.t, plan.profiles["position"][:, 1], plan.limits.band("position", 1), 1.0)
    assert np.isnan(hi).all() and np.isnan(lo).all()  # no line, rather than one at infinity
    assert np.isfinite(x).all() and np.isfinite(y).all()
    assert np.isfinite(cursor[~np.isnan(cursor)]).all() and (~np.isnan(cursor)).sum() == 2


# ---- names from the URDF, escaped ----------------------------------------------------------


def test_the_summary_shows_the_urdfs_names_escaped(hostile):
    req, out = hostile
    plan = load_plan(out, req, plan_id="f" * 32)
    md = plan.summary_markdown()
    assert "<script>" not in md and "<img" not in md
    assert "&lt;script&gt;alert\\(1\\)&lt;/script&gt;" in md  # the robot and its flange link
    assert "&lt;" in plan.label and "<" not in plan.label
    assert profile_title(plan, "position", 2) == "position (m) · &lt;img src=x onerror=alert(2)&gt;"


def test_the_export_shows_the_urdfs_names_escaped_and_records_none(hostile):
    req, out = hostile
    page = export_html(load_plan(out, req, plan_id="e" * 32))
    assert SCRIPT not in page and "alert(2)" not in page
    assert "<title>ocqs · &lt;script&gt;alert(1)&lt;/script&gt; · flange &lt;script&gt;alert(1)&lt;/script&gt;" in page
    start = page.index('__VISER_EMBED_DATA__="') + len('__VISER_EMBED_DATA__="')
    recording = base64.b64decode(page[start:page.index('"', start)])
    assert len(recording) > 10_000  # the capsules, posed frame by frame
    assert b"alert" not in recording and b"passwd" not in recording


def test_the_live_viewer_shows_the_urdfs_names_escaped(hostile):
    req, out = hostile
    viewer = PlanViewer(port=0, robot=None)
    try:
        viewer.submit(json.dumps(out).encode(), req, "d" * 32, req.robot_key)
        deadline = time.monotonic() + 30
        while viewer.current is None:
            assert time.monotonic() < deadline, "the plan was not shown"
            time.sleep(0.05)
        assert viewer.gui_joint.options == ("j_rev", "j_cont", "&lt;img src=x onerror=alert(2)&gt;")
        assert "<script>" not in viewer.gui_info.content and "&lt;script&gt;" in viewer.gui_info.content
        assert all("<" not in label for label in viewer.gui_plan.options)
    finally:
        viewer.close()


def test_the_viewers_copy_renames_every_name_and_keeps_material_references():
    text = ('<robot name="r"><material name="orange &amp; co"><color rgba="1 0.5 0 1"/></material>'
            f'<link name={quoteattr(SCRIPT)}><visual><geometry><box size="0.1 0.1 0.1"/></geometry>'
            '<material name="orange &amp; co"/></visual></link><link name="b"/>'
            f'<joint name={quoteattr(IMG)} type="revolute"><parent link={quoteattr(SCRIPT)}/><child link="b"/>'
            '<limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>')
    view = viewer_urdf(get_robot(robot_from_urdf(text).key).urdf.safe_xml)
    assert "alert" not in view.xml and "orange" not in view.xml
    assert view.link_names == {SCRIPT: "link0", "b": "link1"} and view.joint_names == {IMG: "joint0"}
    assert view.xml.count('name="material0"') == 2  # the definition and the visual's reference to it
    assert view.bare_links == ()  # the box is drawn as it is


def test_the_viewer_draws_at_most_max_visuals_of_a_robot():
    boxes = '<visual><geometry><box size="0.01 0.01 0.01"/></geometry></visual>' * (MAX_VISUALS + 50)
    text = (f'<robot name="r"><link name="a">{boxes}</link><link name="b"/><joint name="j" type="revolute">'
            '<parent link="a"/><child link="b"/><limit lower="-1" upper="1" velocity="1" effort="1"/></joint></robot>')
    view = viewer_urdf(robot_from_urdf(text).urdf.safe_xml)
    assert view.xml.count("<visual>") == MAX_VISUALS


# ---- through the service -------------------------------------------------------------------


@pytest.fixture
def anyio_backend():
    return "asyncio"


@pytest.mark.anyio
async def test_a_urdf_robot_posted_to_the_service_reaches_the_viewer_and_its_animation_page(hostile):
    import asyncio

    from tests.helpers.browser import app_with_client

    req, out = hostile
    async with app_with_client(viewer=True, viewer_port=0, viewer_example=False) as (app, client):
        resp = await client.post("/plan", json=req.model_dump(mode="json", exclude_unset=True))
        assert resp.status_code == 200, resp.text
        plan_id = resp.headers["X-Plan-Id"]
        assert_response_verified(resp.json(), req)
        viewer = app.state.viewer
        deadline = time.monotonic() + 30
        while viewer.current is None or viewer.current.plan_id != plan_id:
            assert time.monotonic() < deadline, "the viewer did not show the plan"
            await asyncio.sleep(0.05)
        assert viewer.current.robot == req.robot_key and viewer.current.robot_name == SCRIPT
        page = await client.get(f"/plans/{plan_id}/animation.html")
        assert page.status_code == 200 and "__VISER_EMBED_DATA__" in page.text
        assert SCRIPT not in page.text and "&lt;script&gt;alert(1)&lt;/script&gt;" in page.text


def test_a_robot_without_a_urdf_for_the_viewer_is_drawn_on_its_pinocchio_joints(meshed, scene):
    """Without XML the viewer can read (here: a copy of the robot without it), the capsules
    hang on the joints of the planner's own model and follow the plan all the same."""
    from dataclasses import replace

    from planner.robots import register

    req, out = meshed
    info = get_robot(req.robot_key)
    key = info.key + "-without-xml"
    register(replace(info, key=key, urdf=replace(info.urdf, key=key, safe_xml="")))
    plan = load_plan(out, req, robot=key)
    view = RobotView(scene, key)
    assert view.mode == "pinocchio" and view.capsule_bodies == 4  # the universe and the three joints
    before = view.capsule_positions()
    for t, expected in zip(np.linspace(0.0, plan.total_time, 5), _flange_at(plan, 5)):
        view.set_q(plan.joint_names, plan.q(t))
        np.testing.assert_allclose(view.link_position(info.flange), expected, atol=1e-9)
    moved = np.linalg.norm(view.capsule_positions() - before, axis=1)
    assert moved[0] < 1e-12 and moved[1] < 1e-9 and (moved[2:] > 0.01).all(), moved


def test_the_viewer_summary_says_a_plan_starts_moving():
    """A plan from a moving start state (start_state) is marked in the viewer's summary, with
    the joint and its velocity at t = 0 read off the exact pieces; a plan from rest is not."""
    from planner.wire import PUMA_EXAMPLE, PlanRequest, plan_request
    from viewer import load_plan

    body = dict(PUMA_EXAMPLE, sample_rate=0, dynamics=False, start_state={"velocity": [20.0, 0, 0, 0, 0, 0]})
    req = PlanRequest.model_validate(body)
    resp = plan_request(req)
    assert resp.report.checks.ok, resp.report.checks.violations
    moving = load_plan(resp.model_dump(mode="json"), req, plan_id="moving")
    assert [n for n, _ in moving.start_moving()] == ["joint1"]
    assert abs(moving.start_moving()[0][1] - 20.0) < 1e-5
    assert "starts moving" in moving.summary_markdown() and "joint1 v = 20" in moving.summary_markdown()
    rest_req = PlanRequest.model_validate(dict(PUMA_EXAMPLE, sample_rate=0, dynamics=False))
    rest = load_plan(plan_request(rest_req).model_dump(mode="json"), rest_req, plan_id="rest")
    assert rest.start_moving() == [] and "starts moving" not in rest.summary_markdown()
