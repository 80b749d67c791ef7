"""The 3D viewer in a real browser (issue 5): Debian's Chromium, software WebGL, the real service.

The service runs as ``ocqs serve`` with the viewer on (free loopback ports) and plans the
report's PUMA case at start. Each check can fail: the render check counts the links' colours
in the 3D view, the motion check compares two screenshots taken apart in time. Screenshots
are kept in ``artifacts/``.

A robot given by its URDF (issue 14) is shown by a viewer started here, with an empty scene
first: drawn (its region differs from the empty scene's) and moving, with capsules and with
meshes.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time

import httpx
import numpy as np
import pytest

from planner.wire import PUMA_EXAMPLE
from tests.helpers.browser import (
    ARTIFACTS,
    ROOT,
    VIEWPORT,
    changed_fraction,
    crop,
    free_port,
    link_colour_masks,
    link_colour_pixels,
    running_service,
    screenshot,
    shows_the_arm,
    wait_for_the_arm,
    wait_for_viser,
)
from tests.helpers.viewer_robots import HOSTILE_MESHES, IMG, SCRIPT, body, three_joint_urdf, verified
from viewer import PlanViewer

MIN_MOTION = 0.002  # share of the crop's pixels that change in 1.5 s while the arm moves
MIN_ARM_PIXELS = 150  # link-coloured pixels in any pose of the arm (thousands in most)


@pytest.fixture(scope="module")
def service():
    with running_service(viewer=True, example=True) as (base, health):
        yield base, health


@pytest.fixture(scope="module")
def viewer_page(service, browser):
    base, health = service
    page = browser.new_page(viewport=VIEWPORT)
    page.goto(f"http://127.0.0.1:{health['viewer_port']}/")
    wait_for_viser(page)
    page.get_by_text("total time").first.wait_for(timeout=30_000)  # the example's summary
    yield page
    page.close()



def motion_after(page, first, name: str, wait: float = 1.0, patience: float = 30.0):
    """A screenshot ``wait`` s after ``first`` and the fraction of the 3D view that changed;
    on a loaded machine the playback can stall for a while, so screenshots are taken again
    (every 0.5 s, for up to ``patience`` s) until the view has moved."""
    time.sleep(wait)
    deadline = time.monotonic() + patience
    while True:
        second = crop(screenshot(page, name))
        moved = changed_fraction(first, second)
        if moved >= MIN_MOTION or time.monotonic() > deadline:
            return second, moved
        time.sleep(0.5)

def test_health_shows_the_viewer_port_the_viewer_really_serves(service):
    base, health = service
    assert health["viewer_port"]
    page = httpx.get(f"http://127.0.0.1:{health['viewer_port']}/", timeout=10, trust_env=False)
    assert page.status_code == 200 and "<html" in page.text.lower()


def test_viewer_renders_the_arm_in_its_link_colours(viewer_page):
    _, colours = wait_for_the_arm(viewer_page, "viewer")
    assert shows_the_arm(colours), colours


def test_viewer_arm_moves_along_the_plan(viewer_page):
    first, colours = wait_for_the_arm(viewer_page, "viewer-motion-1")
    assert shows_the_arm(colours), colours
    time.sleep(1.5)
    second = crop(screenshot(viewer_page, "viewer-motion-2"))
    moved = changed_fraction(first, second)
    print(f"viewer: {moved:.4f} of the 3D view changed in 1.5 s")
    assert moved >= MIN_MOTION
    # Still the arm (in some poses little of it faces the camera), not a blank view.
    assert sum(link_colour_pixels(second).values()) >= MIN_ARM_PIXELS, link_colour_pixels(second)


def test_scrubbing_the_time_slider_pauses_the_arm_there_and_play_resumes(viewer_page):
    total = 13.42  # the report's case, as the slider's end shows it
    track = viewer_page.locator(".mantine-Slider-root").nth(1).bounding_box()  # speed, then time
    at_a_quarter = (track["x"] + 0.25 * track["width"], track["y"] + track["height"] / 2)
    viewer_page.mouse.click(*at_a_quarter)
    viewer_page.get_by_text("Play", exact=True).first.wait_for(timeout=10_000)
    # The first touch pauses; while playing, the client may send the time the server had just
    # pushed instead of the one clicked (both sides write that slider). Paused, it is exact.
    viewer_page.mouse.click(*at_a_quarter)
    time.sleep(0.5)
    first = crop(screenshot(viewer_page, "viewer-scrubbed-1"))
    time.sleep(1.0)
    second = crop(screenshot(viewer_page, "viewer-scrubbed-2"))
    assert changed_fraction(first, second) < 0.0005  # paused: the view stands still
    shown = float(viewer_page.locator("input:visible").nth(4).input_value())  # the time slider's field
    assert shown == pytest.approx(0.25 * total, abs=1.0)
    viewer_page.get_by_text("Play", exact=True).first.evaluate("e => e.closest('button').click()")
    viewer_page.get_by_text("Pause", exact=True).first.wait_for(timeout=10_000)
    time.sleep(1.5)
    assert changed_fraction(second, crop(screenshot(viewer_page, "viewer-resumed"))) >= MIN_MOTION


def test_viewer_shows_the_profiles_and_the_summary(viewer_page):
    units = {"position": "deg", "velocity": "deg/s", "acceleration": "deg/s²", "jerk": "deg/s³", "torque": "N m"}
    for name, unit in units.items():  # the uPlot panels' titles
        assert viewer_page.get_by_text(f"{name} ({unit}) · joint1").count() >= 1, name
    for text in ("total time", "lower bound", "gap", "checks"):
        assert viewer_page.get_by_text(text, exact=True).first.is_visible(), text


def test_a_plan_posted_through_the_api_appears_in_the_viewer(service, viewer_page):
    base, _ = service
    request = dict(PUMA_EXAMPLE, via_points=PUMA_EXAMPLE["via_points"][:4], sample_rate=20)
    resp = httpx.post(base + "/plan", json=request, timeout=120, trust_env=False)
    assert resp.status_code == 200
    plan_id = resp.headers["X-Plan-Id"]
    posted = time.monotonic()
    # The info panel names the plan shown: the new one, within a second on the server's side
    # (tests/test_viewer.py); the browser's own rendering adds its part here.
    viewer_page.get_by_text(plan_id[:8]).first.wait_for(timeout=10_000)
    assert time.monotonic() - posted < 10
    assert viewer_page.get_by_text("4 via-points").first.is_visible()
    screenshot(viewer_page, "viewer-posted-plan")


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """``ocqs plan examples/puma600_report.json --html OUT.html`` (as python -m server)."""
    ARTIFACTS.mkdir(exist_ok=True)
    out = ARTIFACTS / "puma600_animation.html"
    run = subprocess.run([sys.executable, "-m", "server", "plan", "examples/puma600_report.json", "--compact",
                          "--html", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=180)
    return run, out


def test_html_export_is_written_and_stdout_stays_the_response_json(exported):
    run, out = exported
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["report"]["checks"]["ok"] is True  # viser's banner went to stderr
    html = out.read_text()
    assert "__VISER_EMBED_DATA__" in html and len(html) > 100_000


def test_html_export_plays_from_a_file_url(exported, browser):
    run, out = exported
    assert run.returncode == 0, run.stderr
    page = browser.new_page(viewport=VIEWPORT)
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    try:
        page.goto(out.resolve().as_uri())
        page.wait_for_selector("canvas", timeout=60_000)
        assert page.get_by_text("WebGL unavailable").count() == 0, "the browser has no WebGL"
        first, colours = wait_for_the_arm(page, "export-1")
        assert shows_the_arm(colours), colours
        second, moved = motion_after(page, first, "export-2", wait=1.5)
    finally:
        page.close()
    colours = link_colour_pixels(second)
    assert sum(colours.values()) >= MIN_ARM_PIXELS, colours
    print(f"export: {moved:.4f} of the 3D view changed")
    assert moved >= MIN_MOTION
    assert all(u.startswith(("file:", "data:", "blob:")) for u in requests), [u for u in requests if "http" in u]


def test_ocqs_view_shows_a_saved_response(exported, browser, tmp_path):
    run, _ = exported
    saved = tmp_path / "plan.json"
    saved.write_text(run.stdout)
    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "server", "view", str(saved), "--port", str(port)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    page = browser.new_page(viewport=VIEWPORT)
    try:
        for _ in range(100):  # "viewer on http://127.0.0.1:PORT/ ...", once it serves
            line = proc.stderr.readline()
            if not line or "viewer on http://" in line:
                break
        assert "viewer on http://127.0.0.1:" in line, line
        page.goto(line.split()[2])
        wait_for_viser(page)
        page.get_by_text("total time").first.wait_for(timeout=30_000)
        assert page.get_by_text("8 via-points").first.is_visible()
        assert page.get_by_text("read back from report.checks.max_ratio").first.is_visible()
        _, colours = wait_for_the_arm(page, "ocqs-view")
        assert shows_the_arm(colours), colours
    finally:
        page.close()
        proc.terminate()
        proc.wait(15)


# ---- a robot given by its URDF (issue 14) ------------------------------------------------------


def _settled(page, name: str, timeout: float = 45.0) -> np.ndarray:
    """The 3D view once two screenshots half a second apart agree (viser fades its canvas
    in under software WebGL): the crop of the last."""
    deadline = time.monotonic() + timeout
    last = crop(screenshot(page, name))
    while True:
        time.sleep(0.5)
        now = crop(screenshot(page, name))
        if changed_fraction(last, now) < 0.0005 or time.monotonic() > deadline:
            return now
        last = now


def _region(mask: np.ndarray, pad: int = 5) -> tuple[slice, slice]:
    """The bounding box of ``mask``'s pixels, ``pad`` pixels wider."""
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    return (slice(max(rows[0] - pad, 0), rows[-1] + pad + 1), slice(max(cols[0] - pad, 0), cols[-1] + pad + 1))


@pytest.fixture(scope="module")
def urdf_plans():
    """The 3-joint URDF robot, planned and verified: with meshes that resolve, and with
    meshes at /etc/passwd (drawn with capsules, in orange and blue), its robot, flange link
    and prismatic joint named as markup."""
    hostile = three_joint_urdf(HOSTILE_MESHES, robot=SCRIPT, tip=SCRIPT, joint3=IMG)
    return {"capsules": verified(body(hostile, ("j_rev", "j_cont", IMG))), "meshes": verified(body(three_joint_urdf()))}


@pytest.fixture(scope="module")
def urdf_viewer_page(browser):
    """A viewer that starts with an empty scene (no robot), in the browser."""
    viewer = PlanViewer(port=0, robot=None, fps=20)
    page = browser.new_page(viewport=VIEWPORT)
    page.dialogs = []  # an alert() of a name run as script would land here
    page.on("dialog", lambda d: (page.dialogs.append(d.message), d.dismiss()))
    try:
        page.goto(f"http://127.0.0.1:{viewer.port}/")
        wait_for_viser(page)
        yield viewer, page, _settled(page, "urdf-empty-scene")
    finally:
        page.close()
        viewer.close()


def _show(viewer, page, req, out, plan_id: str) -> None:
    viewer.submit(out, req, plan_id, req.robot_key)
    page.get_by_text(f"{out['total_time']:.3f} s").first.wait_for(timeout=30_000)  # its summary


def test_a_urdf_robot_drawn_with_capsules_shows_and_moves_in_the_viewer(urdf_viewer_page, urdf_plans):
    viewer, page, empty = urdf_viewer_page
    assert sum(link_colour_pixels(empty).values()) < 50, link_colour_pixels(empty)  # the grid only
    req, out = urdf_plans["capsules"]
    _show(viewer, page, req, out, "c" * 32)
    first, colours = wait_for_the_arm(page, "urdf-capsules-1")
    assert shows_the_arm(colours, total=300, colours=2, each=30), colours  # orange and blue capsules
    # Where the robot is drawn, the view is not the empty scene's.
    rows, cols = _region(np.logical_or.reduce(list(link_colour_masks(first).values())))
    changed = changed_fraction(empty[rows, cols], first[rows, cols])
    print(f"capsules: {changed:.3f} of the robot's region differs from the empty scene")
    # about 0.2 here: the capsules fill part of their bounding box (0.085 once, caught in a pose
    # stretched across the view: thin capsules in a wide box); the empty scene's is 0
    assert changed >= 0.05
    time.sleep(1.0)
    second = crop(screenshot(page, "urdf-capsules-2"))
    moved = changed_fraction(first, second)
    print(f"capsules: {moved:.4f} of the 3D view changed in 1 s")
    assert moved >= MIN_MOTION
    assert sum(link_colour_pixels(second).values()) >= MIN_ARM_PIXELS  # still drawn


def test_the_urdfs_names_show_as_text_in_the_viewer(urdf_viewer_page):
    viewer, page, _ = urdf_viewer_page
    assert viewer.current is not None and viewer.current.plan_id == "c" * 32
    assert page.get_by_text(SCRIPT).first.is_visible()  # the summary's markdown shows it as text
    assert page.locator("img[src=x]").count() == 0 and page.dialogs == []
    assert page.evaluate("() => [...document.scripts].some(s => s.textContent.includes('alert(1)'))") is False


def test_the_profiles_of_a_urdf_robot_show_metres_and_cope_with_an_unbounded_joint(urdf_viewer_page):
    viewer, page, _ = urdf_viewer_page
    viewer.gui_joint.value = "j_cont"  # continuous: no position bounds
    page.get_by_text("position (deg) · j_cont").first.wait_for(timeout=10_000)
    viewer.gui_joint.value = viewer.gui_joint.options[2]  # prismatic, in metres in a deg plan
    page.get_by_text("velocity (m/s) · &lt;img src=x onerror=alert(2)&gt;").first.wait_for(timeout=10_000)
    assert page.dialogs == []
    screenshot(page, "urdf-profiles")


def test_a_urdf_robot_drawn_with_its_meshes_shows_and_moves_in_the_viewer(urdf_viewer_page, urdf_plans):
    viewer, page, empty = urdf_viewer_page
    req, out = urdf_plans["meshes"]
    _show(viewer, page, req, out, "m" * 32)
    deadline = time.monotonic() + 30
    while True:  # the capsule robot hidden, the meshes drawn: the view differs from the empty scene
        first = crop(screenshot(page, "urdf-meshes-1"))
        drawn = changed_fraction(empty, first)
        if (drawn >= 0.01 and sum(link_colour_pixels(first).values()) < 50) or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    print(f"meshes: {drawn:.4f} of the 3D view differs from the empty scene")
    assert drawn >= 0.01
    assert sum(link_colour_pixels(first).values()) < 50  # UR5's grey meshes, not the capsules
    second, moved = motion_after(page, first, "urdf-meshes-2")
    print(f"meshes: {moved:.4f} of the 3D view changed")
    assert moved >= MIN_MOTION


def test_the_offline_html_of_a_urdf_robot_plays_from_a_file_url(urdf_plans, browser):
    from viewer import export_html, load_plan

    req, out = urdf_plans["capsules"]
    ARTIFACTS.mkdir(exist_ok=True)
    path = ARTIFACTS / "urdf_animation.html"
    path.write_text(export_html(load_plan(out, req, plan_id="a" * 32)))
    page = browser.new_page(viewport=VIEWPORT)
    requests = []
    page.on("request", lambda r: requests.append(r.url))
    try:
        page.goto(path.resolve().as_uri())
        page.wait_for_selector("canvas", timeout=60_000)
        assert page.get_by_text("WebGL unavailable").count() == 0, "the browser has no WebGL"
        assert page.title().startswith(f"ocqs · {SCRIPT} · flange {SCRIPT}")  # the escaped title, read as text
        first, colours = wait_for_the_arm(page, "urdf-export-1")
        assert shows_the_arm(colours, total=300, colours=2, each=30), colours
        second, moved = motion_after(page, first, "urdf-export-2")
    finally:
        page.close()
    print(f"urdf export: {moved:.4f} of the 3D view changed")
    assert moved >= MIN_MOTION
    assert all(u.startswith(("file:", "data:", "blob:")) for u in requests), [u for u in requests if "http" in u]
