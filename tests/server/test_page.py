"""The planning page at ``/`` in a real browser (issue 5): Debian's Chromium, the real service.

The page is plain HTML/JS served by the service itself; these tests fill and submit its form
like a person would, and check what it shows. Screenshots are kept in ``artifacts/``.
"""

from __future__ import annotations

import re
from urllib.parse import urlsplit

import httpx
import pytest

from planner.wire import PUMA_EXAMPLE
from tests.helpers.browser import ARTIFACTS, running_service, screenshot


@pytest.fixture(scope="module")
def service():
    # The viewer on (for the link to it) but without the start-up example: nothing else plans.
    with running_service(viewer=True, example=False) as (base, health):
        yield base, health


@pytest.fixture
def page(service, browser):
    base, _ = service
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    page.requests = []
    page.on("request", lambda r: page.requests.append(r.url))
    page.goto(base + "/")
    page.wait_for_selector("body[data-ready=true]", timeout=30_000)
    yield page
    page.close()


def plan_and_wait(page):
    page.click("#plan-button")
    page.wait_for_function("!document.querySelector('#plan-button').disabled", timeout=120_000)


def test_page_loads_prefilled_with_the_reports_case(page, service):
    base, _ = service
    rows = page.locator("#via-table tr.via-row")
    assert rows.count() == len(PUMA_EXAMPLE["via_points"])
    for i, row in enumerate(PUMA_EXAMPLE["via_points"]):
        for j, value in enumerate(row):
            assert float(page.input_value(f'[data-loc="via_points.{i}.{j}"]')) == value
    for j, value in enumerate(PUMA_EXAMPLE["limits"]["velocity"]):
        assert float(page.input_value(f'[data-loc="limits.velocity.{j}"]')) == value
    assert page.input_value("#units") == "deg" and page.input_value("#mode") == "constrained"
    assert page.is_checked("#search-enabled")
    # Everything the page loaded came from the service itself: no CDN, no other origin.
    origin = urlsplit(base).netloc
    assert all(urlsplit(u).netloc == origin for u in page.requests if u.startswith("http")), page.requests
    screenshot(page, "page")


def test_plan_on_the_prefilled_case_shows_the_total_time_and_the_plots(page, service):
    base, _ = service
    plan_and_wait(page)
    page.wait_for_selector("#result:not([hidden])")
    shown = page.text_content("#total-time")
    assert re.fullmatch(r"\d+\.\d{3} s", shown), shown
    same = httpx.post(base + "/plan", json=PUMA_EXAMPLE, timeout=120, trust_env=False).json()
    assert shown == f"{same['total_time']:.3f} s"  # the page shows what the service planned
    assert page.text_content("#checks").startswith("ok")
    assert page.locator("#table3 tr").count() == 1 + 6
    for profile in ("position", "velocity", "acceleration", "jerk", "torque"):
        points = page.get_attribute(f'#plots figure[data-profile="{profile}"] polyline', "points")
        assert len(points.split()) >= 100, profile
    assert page.locator('#plots figure[data-profile="velocity"] line.limit').count() == 2
    page.locator("#plots").scroll_into_view_if_needed()
    page.screenshot(path=str(ARTIFACTS / "page-result.png"), full_page=True)


def test_a_bad_limit_shows_the_error_next_to_its_field(page):
    page.fill('[data-loc="limits.velocity.2"]', "-5")
    plan_and_wait(page)
    error = page.locator('.field-error[data-for="limits.velocity.2"]')
    error.wait_for()
    assert "greater than 0" in error.text_content()
    assert "invalid" in page.get_attribute('[data-loc="limits.velocity.2"]', "class")
    # The error sits in the field's own cell, right after the input.
    assert page.evaluate("""() => document.querySelector('[data-loc="limits.velocity.2"]').nextElementSibling
                                    .dataset.for""") == "limits.velocity.2"
    assert page.is_hidden("#result")
    screenshot(page, "page-error")


def test_a_via_point_outside_the_bounds_marks_its_cell(page):
    page.fill('[data-loc="via_points.1.2"]', "300")  # joint3 of the PUMA stops at 225 deg
    plan_and_wait(page)
    error = page.locator('.field-error[data-for="via_points.1.2"]')
    error.wait_for()
    assert "outside the position bounds" in error.text_content()


def test_text_in_a_number_field_is_named_by_the_service(page):
    page.fill('[data-loc="via_points.0.0"]', "ten")
    plan_and_wait(page)
    error = page.locator('.field-error[data-for="via_points.0.0"]')
    error.wait_for()
    assert "valid number" in error.text_content()


def test_the_result_links_to_the_viewer_showing_that_plan(page, service):
    base, health = service
    plan_and_wait(page)
    link = page.locator("#viewer-link")
    assert link.is_visible()
    href = link.get_attribute("href")
    plan_id = re.fullmatch(r"/plans/([0-9a-f]{32})/view", href).group(1)
    resp = httpx.get(base + href, follow_redirects=False, trust_env=False, timeout=10)
    assert resp.status_code == 303
    assert resp.headers["location"] == f"http://127.0.0.1:{health['viewer_port']}/"
    assert httpx.get(base + f"/plans/{plan_id}", trust_env=False, timeout=10).status_code == 200


def test_switching_units_converts_the_form_and_plans_the_same_trajectory(page):
    plan_and_wait(page)
    in_degrees = page.text_content("#total-time")
    page.select_option("#units", "rad")
    assert float(page.input_value('[data-loc="via_points.0.0"]')) == pytest.approx(0.174533, abs=1e-6)
    assert float(page.input_value('[data-loc="limits.velocity.0"]')) == pytest.approx(1.74533, abs=1e-5)
    assert page.text_content("#limits-table td.unit") == "rad/s"
    plan_and_wait(page)
    assert page.text_content("#total-time") == in_degrees
    assert "(rad/s)" in page.text_content('#plots figure[data-profile="velocity"] figcaption')


def test_another_robot_gets_its_joints_and_a_case_inside_its_bounds(page):
    page.select_option("#robot", "ur5")
    headers = page.locator("#via-table tr").first.locator("th").all_text_contents()
    assert headers[1:7] == ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint",
                            "wrist_2_joint", "wrist_3_joint"]
    plan_and_wait(page)
    assert page.locator(".field-error").count() == 0, page.locator(".field-error").all_text_contents()
    assert re.fullmatch(r"\d+\.\d{3} s", page.text_content("#total-time"))
    assert page.text_content("#table3 tr:nth-child(2) td.name") == "shoulder_pan_joint"


def test_the_continuity_choice_is_sent(page, service):
    base, _ = service
    page.select_option("#continuity", "C2")
    plan_and_wait(page)
    same = httpx.post(base + "/plan", json=dict(PUMA_EXAMPLE, continuity="C2"), timeout=120, trust_env=False).json()
    assert page.text_content("#total-time") == f"{same['total_time']:.3f} s"


def test_the_refine_choice_is_sent_and_its_outcome_shown(page, service):
    base, _ = service
    assert page.get_attribute("#refine", "data-loc") == "refine"  # a 422 naming the field lands next to it
    assert not page.is_checked("#refine")  # the example does not refine
    with page.expect_request(lambda r: r.url.endswith("/plan") and r.method == "POST") as sent:
        plan_and_wait(page)
    plain = sent.value.post_data_json
    assert plain["refine"] is False
    assert page.is_hidden("#refine-summary")  # report.refine is null

    page.check("#refine")
    with page.expect_response(lambda r: r.url.endswith("/plan") and r.request.method == "POST") as got:
        plan_and_wait(page)
    assert got.value.request.post_data_json == dict(plain, refine=True)  # the same request, refined
    line = page.locator("#refine-summary")
    assert line.is_visible()
    # the page shows its own response (IPOPT's iteration count may differ between two runs under
    # load: its solves are bounded by a time budget as well as by iterations)
    same = got.value.json()
    refine = same["report"]["refine"]
    assert refine["kept"] == "refined"  # the report's case: the refinement is faster and verified
    m = re.fullmatch(r"refined: (\d+\.\d{3}) s → (\d+\.\d{3}) s \((\d+\.\d{3}) s saved, \d+ ms, (\d+) iterations\)",
                     line.text_content())
    assert m, line.text_content()
    assert m.groups() == (f"{refine['ocqs_time']:.3f}", f"{refine['refined_time']:.3f}", f"{refine['gain']:.3f}",
                          str(refine["iterations"]))
    assert page.text_content("#total-time") == f"{same['total_time']:.3f} s" == f"{refine['refined_time']:.3f} s"
    line.scroll_into_view_if_needed()
    screenshot(page, "page-refined")
    # The other outcome, as the page words it.
    kept = page.evaluate("() => refineText({kept: 'ocqs', reason: 'the refined plan failed the verifier'})")
    assert kept == "refinement kept the OCQS plan: the refined plan failed the verifier"


def test_a_start_state_is_sent_and_the_plan_says_it_starts_moving(page, service):
    page.fill('#limits-table input[data-loc="start_state.velocity.0"]', "20")  # deg/s on joint 1
    with page.expect_response(lambda r: r.url.endswith("/plan") and r.request.method == "POST") as got:
        plan_and_wait(page)
    sent = got.value.request.post_data_json
    assert sent["start_state"] == {"velocity": [20.0, 0, 0, 0, 0, 0], "acceleration": [0, 0, 0, 0, 0, 0]}
    out = got.value.json()
    assert out["report"]["checks"]["ok"], out["report"]["checks"]["violations"]
    first = out["pieces"][0][0]["coeffs"]
    assert abs(first[1] - 20.0) <= 1e-7 * 100.0  # the plan starts at 20 deg/s (limit 100 deg/s)
    line = page.locator("#start-state")
    assert line.is_visible() and line.text_content() == "▶ starts moving: joint1 v = 20"
    page.fill('#limits-table input[data-loc="start_state.velocity.0"]', "")
    plan_and_wait(page)
    assert page.locator("#start-state").is_hidden()  # at rest again


def test_with_api_keys_the_page_asks_for_one_and_sends_it(browser):
    with running_service(viewer=False, example=False, api_keys="page-key") as (base, _health):
        page = browser.new_page(viewport={"width": 1280, "height": 900})
        try:
            page.goto(base + "/")
            page.wait_for_selector("#key-label", state="visible", timeout=60_000)
            assert "needs an API key" in page.text_content("#health")
            page.fill("#api-key", "wrong-key")
            page.press("#api-key", "Enter")
            page.wait_for_function("document.querySelector('#health').textContent.includes('not accepted')",
                                   timeout=60_000)
            page.fill("#api-key", "page-key")
            page.press("#api-key", "Enter")
            page.wait_for_selector("body[data-ready=true]", timeout=60_000)
            with page.expect_response(lambda r: r.url.endswith("/plan") and r.request.method == "POST") as got:
                plan_and_wait(page)
            assert got.value.status == 200
            assert got.value.request.headers["authorization"] == "Bearer page-key"
            assert got.value.json()["report"]["checks"]["ok"]
            # the kept plan's JSON, behind the key, opens from the page's link
            plan_id = got.value.json()["id"]
            assert httpx.get(base + f"/plans/{plan_id}", trust_env=False, timeout=30).status_code == 401
            with page.context.expect_page() as popup:
                page.click("#json-link")
            assert plan_id in popup.value.content() or popup.value.url.startswith("blob:")
        finally:
            page.close()
