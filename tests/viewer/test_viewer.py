"""The viewer without a browser (issue 5): what it computes from a plan, how the service starts
it, feeds it and reports it. The browser checks are in tests/test_viewer_browser.py.
"""

from __future__ import annotations

import asyncio
import json
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from planner.robots import PUMA600
from planner.wire import PUMA_EXAMPLE, PlanRequest, plan_request
from tests.helpers.browser import app_with_client
from viewer import PlanViewer, load_plan
from viewer.app import with_cursor
from viewer.plan_data import robot_for_joints

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def puma_response() -> dict:
    resp = plan_request(PlanRequest.model_validate(PUMA_EXAMPLE))
    assert resp.report.checks.ok, resp.report.checks.violations  # the verifier's gate
    return resp.model_dump(mode="json")


@pytest.fixture(scope="module")
def puma_plan(puma_response):
    return load_plan(puma_response, PUMA_EXAMPLE, plan_id="0123456789abcdef")


def wait_until(condition, timeout: float) -> float:
    """Seconds until ``condition()`` held; fails after ``timeout``."""
    start = time.monotonic()
    while not condition():
        assert time.monotonic() - start < timeout, f"not within {timeout} s"
        time.sleep(0.01)
    return time.monotonic() - start


# ---- what the viewer draws ----------------------------------------------------------------


def test_via_point_configurations_are_the_requests(puma_plan):
    np.testing.assert_allclose(puma_plan.via_q, np.deg2rad(PUMA_EXAMPLE["via_points"]), atol=1e-9)


def test_via_markers_sit_at_the_flange_of_the_urdf_the_viewer_draws(puma_plan):
    import yourdfpy

    # The arm drawn is yourdfpy's reading of the URDF; the markers come from Pinocchio's.
    urdf = yourdfpy.URDF.load(str(ROOT / "planner/robots/data/puma600.urdf"), load_meshes=False)
    for q, marker in zip(puma_plan.via_q, puma_plan.flange_via):
        urdf.update_cfg(q)
        np.testing.assert_allclose(urdf.get_transform("flange", "base_link")[:3, 3], marker, atol=1e-9)


def test_flange_path_starts_and_ends_at_the_first_and_last_via_points(puma_plan):
    np.testing.assert_allclose(puma_plan.flange_path[0], puma_plan.flange_via[0], atol=1e-9)
    np.testing.assert_allclose(puma_plan.flange_path[-1], puma_plan.flange_via[-1], atol=1e-9)
    assert np.linalg.norm(np.diff(puma_plan.flange_path, axis=0), axis=1).max() < 0.1  # a line, not jumps


def test_profiles_are_the_planners_exact_trajectory(puma_plan):
    from tests.helpers.plans import plan_verified

    result = plan_verified(PlanRequest.model_validate(PUMA_EXAMPLE).to_problem())
    for name, d in (("position", 0), ("velocity", 1), ("acceleration", 2)):
        np.testing.assert_allclose(puma_plan.profiles[name], np.rad2deg(result.trajectory.evaluate(puma_plan.t, d)),
                                   atol=1e-6, err_msg=name)
    assert puma_plan.profiles["torque"].shape == (len(puma_plan.t), 6)
    assert puma_plan.torque_note == ""  # the plan's own torques, not recomputed


def test_pose_at_a_via_time_is_the_via_point(puma_plan):
    for i, t in enumerate(puma_plan.via_times[0]):
        np.testing.assert_allclose(puma_plan.q(t), puma_plan.via_q[i], atol=1e-9)


def test_limits_drawn_are_the_requests(puma_plan):
    lim = puma_plan.limits
    assert not lim.inferred
    assert lim.band("velocity", 2) == (-100.0, 100.0)
    assert lim.band("jerk", 5) == (-70.0, 70.0)
    assert lim.band("torque", 1) == (-186.4, 186.4)
    np.testing.assert_allclose(lim.band("position", 2), np.rad2deg([PUMA600.lower[2], PUMA600.upper[2]]))


def test_limits_without_the_request_are_read_back_from_the_verifiers_ratios(puma_response):
    plan = load_plan(puma_response)  # what `ocqs view` has for a saved response
    assert plan.limits.inferred and plan.robot == "puma600"
    np.testing.assert_allclose(plan.limits.acceleration, PUMA_EXAMPLE["limits"]["acceleration"], rtol=0.02)
    assert plan.limits.velocity[2] == pytest.approx(100.0, rel=0.02)  # joint 3 reaches its velocity limit
    assert "read back" in plan.summary_markdown()


def test_a_saved_response_names_its_robot_through_its_joints():
    assert robot_for_joints([f"joint{i}" for i in range(1, 7)]) == "puma600"
    with pytest.raises(ValueError):
        robot_for_joints(["a", "b"])


def test_the_summary_shows_time_bound_gap_and_checks(puma_plan, puma_response):
    md = puma_plan.summary_markdown()
    rep = puma_response["report"]
    for text in (f"{puma_response['total_time']:.3f} s", f"{rep['lower_bound']:.3f} s", f"{rep['gap']:.3f}", "| ok |"):
        assert text in md, text


def test_the_cursor_is_a_vertical_line_at_the_current_time():
    t = np.linspace(0.0, 2.0, 5)
    x, y, hi, lo, cursor = with_cursor(t, t**2, (-1.0, 5.0), 0.75)
    assert list(x) == [0.0, 0.5, 0.75, 0.75, 1.0, 1.5, 2.0]
    assert y[2] == y[3] == pytest.approx(np.interp(0.75, t, t**2))
    assert np.isnan(cursor[[0, 1, 4, 5, 6]]).all() and (cursor[2], cursor[3]) == (-1.0, 5.0)
    assert (hi == 5.0).all() and (lo == -1.0).all()


# ---- the live viewer --------------------------------------------------------------------


def test_a_submitted_plan_is_shown_within_a_second(puma_response):
    viewer = PlanViewer(port=0)
    try:
        took = None
        viewer.submit(json.dumps(puma_response).encode(), PUMA_EXAMPLE, "feedbeef" * 4, "puma600")
        took = wait_until(lambda: viewer.current is not None and viewer.current.plan_id == "feedbeef" * 4, 1.0)
        assert viewer.gui_plan.value == viewer.current.label and viewer.gui_plan.value.startswith("feedbeef")
        assert viewer.gui_time.max == round(puma_response["total_time"], 2)
        assert "feedbeef" in viewer.gui_info.content
        assert viewer.plan_ids() == ["feedbeef" * 4]
    finally:
        viewer.close()
    assert took < 1.0


def test_the_viewer_keeps_the_recent_plans_newest_first_and_follows_the_latest(puma_response):
    viewer = PlanViewer(port=0, max_plans=2)
    try:
        for name in ("a", "b", "c"):
            viewer.submit(puma_response, None, name * 32, "puma600")
        wait_until(lambda: viewer.plan_ids() == ["c" * 32, "b" * 32], 5.0)
        wait_until(lambda: viewer.current is not None and viewer.current.plan_id == "c" * 32, 1.0)
        assert viewer.gui_plan.options[0].startswith("cccccccc")
        viewer.show("b" * 32)
        wait_until(lambda: viewer.current.plan_id == "b" * 32, 1.0)
    finally:
        viewer.close()


def test_a_response_the_viewer_cannot_read_does_not_stop_it(puma_response):
    viewer = PlanViewer(port=0)
    try:
        viewer.submit(b"{not json", None, "broken", "puma600")
        viewer.submit(puma_response, None, "fine", "puma600")
        wait_until(lambda: viewer.current is not None and viewer.current.plan_id == "fine", 5.0)
        assert viewer.plan_ids() == ["fine"]
    finally:
        viewer.close()


# ---- in the service ---------------------------------------------------------------------


@pytest.fixture
def anyio_backend():
    return "asyncio"


app_client = app_with_client


@pytest.mark.anyio
async def test_health_shows_the_port_the_viewer_really_bound_when_the_asked_one_is_busy():
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        asked = busy.getsockname()[1]
        async with app_client(viewer=True, viewer_port=asked, viewer_example=False) as (app, client):
            shown = (await client.get("/health")).json()["viewer_port"]
            assert shown == app.state.viewer.port != asked
            assert httpx.get(f"http://127.0.0.1:{shown}/", timeout=10, trust_env=False).status_code == 200


@pytest.mark.anyio
async def test_every_successful_post_reaches_the_viewer_within_a_second():
    async with app_client(viewer=True, viewer_port=0, viewer_example=False) as (app, client):
        resp = await client.post("/plan", json=PUMA_EXAMPLE)
        assert resp.status_code == 200
        plan_id = resp.headers["X-Plan-Id"]
        took = await asyncio.to_thread(
            wait_until, lambda: app.state.viewer.current is not None and app.state.viewer.current.plan_id == plan_id,
            1.0)
        assert took < 1.0
        bad = await client.post("/plan", json=dict(PUMA_EXAMPLE, sample_rate=-1))
        assert bad.status_code == 422
        await asyncio.sleep(0.2)
        assert app.state.viewer.plan_ids() == [plan_id]  # a refused request shows nothing


@pytest.mark.anyio
async def test_the_viewer_starts_with_the_reports_case_planned():
    async with app_client(viewer=True, viewer_port=0) as (app, client):
        await asyncio.to_thread(wait_until, lambda: app.state.viewer.current is not None, 60.0)
        kept = (await client.get("/plans")).json()["plans"]
        assert [p["id"] for p in kept] == [app.state.viewer.current.plan_id]
        assert kept[0]["robot"] == "puma600" and kept[0]["n_via_points"] == 8 and kept[0]["ok"]


@pytest.mark.anyio
async def test_without_the_viewer_health_says_null_and_the_view_link_is_404():
    async with app_client() as (app, client):
        assert app.state.viewer is None
        assert (await client.get("/health")).json()["viewer_port"] is None
        plan_id = (await client.post("/plan", json=PUMA_EXAMPLE)).headers["X-Plan-Id"]
        view = await client.get(f"/plans/{plan_id}/view")
        assert view.status_code == 404 and "viewer is off" in view.json()["detail"]


@pytest.mark.anyio
async def test_the_view_link_shows_the_plan_and_redirects_to_the_viewer():
    async with app_client(viewer=True, viewer_port=0, viewer_example=False) as (app, client):
        first = (await client.post("/plan", json=PUMA_EXAMPLE)).headers["X-Plan-Id"]
        second = (await client.post("/plan", json=dict(PUMA_EXAMPLE, mode="unconstrained"))).headers["X-Plan-Id"]
        await asyncio.to_thread(wait_until, lambda: app.state.viewer.current.plan_id == second, 5.0)
        view = await client.get(f"/plans/{first}/view")
        assert view.status_code == 303 and view.headers["location"] == f"http://testserver:{app.state.viewer.port}/"
        await asyncio.to_thread(wait_until, lambda: app.state.viewer.current.plan_id == first, 1.0)
        assert (await client.get("/plans/nosuchplan/view")).status_code == 404


@pytest.mark.anyio
async def test_the_page_and_its_files_are_served_without_the_viewer():
    async with app_client() as (app, client):
        page = await client.get("/")
        assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
        assert 'id="plan-form"' in page.text
        for path in ("/static/app.js", "/static/style.css"):
            assert (await client.get(path)).status_code == 200, path
        assert "/" not in (await client.get("/openapi.json")).json()["paths"]  # not part of the contract


@pytest.mark.anyio
async def test_the_animation_link_serves_one_offline_html_file():
    async with app_client() as (app, client):
        plan_id = (await client.post("/plan", json=dict(PUMA_EXAMPLE, via_points=PUMA_EXAMPLE["via_points"][:3],
                                                         sample_rate=0))).headers["X-Plan-Id"]
        page = await client.get(f"/plans/{plan_id}/animation.html")
        assert page.status_code == 200 and "__VISER_EMBED_DATA__" in page.text
        assert (await client.get("/plans/nosuchplan/animation.html")).status_code == 404


def test_the_planner_library_imports_no_viewer():
    code = ("import sys, planner, planner.cli, planner.wire, planner.plan; "
            "print(sorted(m for m in ('viewer', 'viser', 'yourdfpy', 'trimesh') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_the_animation_never_runs_faster_than_30_frames_a_second():
    viewer = PlanViewer(port=0, fps=120)
    try:
        assert viewer.fps == 30.0
    finally:
        viewer.close()


def test_summary_names_the_continuity_of_the_plan():
    from planner.wire import PUMA_EXAMPLE, PlanRequest, plan_request
    from viewer.plan_data import load_plan

    body = dict(PUMA_EXAMPLE, continuity="C2", dynamics=False, sample_rate=20)
    req = PlanRequest.model_validate(body)
    vp = load_plan(plan_request(req).model_dump(), req)
    assert vp.continuity == "C2" and " C2 " in vp.summary_markdown()


def test_summary_says_refined_with_the_seconds_saved(puma_response):
    body = dict(PUMA_EXAMPLE, refine=True, sample_rate=20)
    response = plan_request(PlanRequest.model_validate(body)).model_dump(mode="json")
    refine = response["report"]["refine"]
    assert refine["kept"] == "refined"
    md = load_plan(response, body).summary_markdown()
    assert f" refined ({refine['gain']:.3f} s saved) " in md
    # Without the refinement: report.refine null, or absent in an older saved response.
    assert "refined" not in load_plan(puma_response).summary_markdown()
    older = json.loads(json.dumps(puma_response))
    del older["report"]["refine"]
    assert "refined" not in load_plan(older).summary_markdown()


def test_summary_says_which_plan_iii7_kept_and_a_retimings_margin():
    body = dict(PUMA_EXAMPLE, sample_rate=20)
    body["limits"] = dict(PUMA_EXAMPLE["limits"], torque=[1.0, 186.4, 89.4, 24.2, 20.1, 21.3])
    response = plan_request(PlanRequest.model_validate(body)).model_dump(mode="json")
    dyn = response["report"]["dynamics"]
    assert response["report"]["checks"]["ok"] and dyn["kept"] == "retimed"
    md = load_plan(response, body).summary_markdown()
    assert f"| III.7 kept | retimed (limits x {1 - dyn['retiming_margin']:g} between its grid points) |" in md
    body["limits"]["torque"][0] = 97.6  # Table 2: the torque holds, nothing is slowed
    response = plan_request(PlanRequest.model_validate(body)).model_dump(mode="json")
    assert response["report"]["checks"]["ok"]
    assert "between its grid points" not in load_plan(response, body).summary_markdown()
