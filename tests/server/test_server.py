"""The HTTP service (issue 4): POST /plan and friends, in-process and over a real uvicorn.

In-process tests drive the app through httpx's ASGI transport with the app's lifespan
running; the others start ``python -m server serve`` (the ``ocqs serve`` command) on a free
loopback port. Every plan a test receives is checked here, independently of the server: its
verifier said ok, its pieces hit the via-points at the via times, and ``joint_trajectory``
is the samples in radians.
"""

from __future__ import annotations

import asyncio
import copy
import json
import math
import subprocess
import sys
import threading
import time
from contextlib import asynccontextmanager, contextmanager
from pathlib import Path

import httpx
import numpy as np
import pytest

import server.main as server_main
from planner.robots import get_robot, puma_dh
from planner.wire import PUMA_EXAMPLE, PlanRequest, plan_request
from server import Settings
from server.services import planning
from tests.helpers.browser import app_with_client, running_service, wait_for_health

ROOT = Path(__file__).resolve().parents[2]


# ---- helpers ------------------------------------------------------------------------


def puma(**changes) -> dict:
    """The report's PUMA 600 request (a deep copy), with top-level fields changed."""
    req = copy.deepcopy(PUMA_EXAMPLE)
    req.update(changes)
    return req


def quick(**changes) -> dict:
    """The PUMA request without search and samples: the cheapest real plan."""
    return puma(search={"enabled": False}, sample_rate=0, **changes)


def slow_request(n: int = 100, seed: int = 4) -> dict:
    """n random via-points inside the PUMA 600 bounds, search on: a plan of seconds."""
    info = get_robot("puma600")
    via = np.random.default_rng(seed).uniform(0.9 * info.lower, 0.9 * info.upper, size=(n, info.n_joints))
    return puma(units="rad", via_points=via.tolist(), sample_rate=0,
                limits={k: np.deg2rad(v).tolist() for k, v in PUMA_EXAMPLE["limits"].items() if k != "torque"},
                search={"enabled": True, "theta_div": math.radians(10), "tol": 0.01})


def piece_value(piece: dict, t: float) -> float:
    return sum(c * (t - piece["t0"]) ** k for k, c in enumerate(piece["coeffs"]))


def assert_plan_matches_request(body: dict, req: dict) -> None:
    """The independent re-check of a plan received over the wire."""
    assert body["report"]["checks"]["ok"] is True, body["report"]["checks"]["violations"]
    via = np.asarray(req["via_points"], float)
    T = body["total_time"]
    assert T > 0
    for j, (pieces, times) in enumerate(zip(body["pieces"], body["via_times"], strict=True)):
        # The pieces cover [0, T] without gaps.
        assert pieces[0]["t0"] == 0.0
        assert pieces[-1]["t1"] == pytest.approx(T, abs=1e-9)
        for a, b in zip(pieces, pieces[1:]):
            assert b["t0"] == pytest.approx(a["t1"], abs=1e-12)
        # Evaluated at via_times, they hit the via-points.
        assert len(times) == len(via)
        for i, t in enumerate(times):
            piece = next(p for p in pieces if p["t0"] - 1e-12 <= t <= p["t1"] + 1e-12)
            assert piece_value(piece, t) == pytest.approx(via[i, j], abs=1e-6), f"joint {j}, via-point {i}"
    if req.get("sample_rate", 100) > 0:
        f = math.pi / 180 if body["units"] == "deg" else 1.0
        s, jt = body["samples"], body["joint_trajectory"]
        assert jt["joint_names"] == body["joint_names"]
        assert len(jt["points"]) == len(s["t"]) > 1
        positions = np.array([p["positions"] for p in jt["points"]])
        velocities = np.array([p["velocities"] for p in jt["points"]])
        stamps = np.array([p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
                           for p in jt["points"]])
        np.testing.assert_allclose(positions, np.asarray(s["position"]) * f, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(velocities, np.asarray(s["velocity"]) * f, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(stamps, s["t"], atol=1e-9)


def assert_names_field(resp: httpx.Response, *path, status: int = 422) -> list[dict]:
    """``resp`` is a ``status`` error with FastAPI's detail list, one entry located at ``path``."""
    assert resp.status_code == status, resp.text
    detail = resp.json()["detail"]
    assert isinstance(detail, list) and detail
    locs = [tuple(e["loc"]) for e in detail]
    want = ("body", *path)
    assert any(loc[:len(want)] == want for loc in locs), f"no error at {want}: {locs}"
    return detail


def raw_json_with(text_replacements: dict[str, str]) -> str:
    """The PUMA request as JSON text with tokens swapped in (json.dumps cannot write NaN here)."""
    text = json.dumps(PUMA_EXAMPLE)
    for old, new in text_replacements.items():
        assert old in text
        text = text.replace(old, new, 1)
    return text


# ---- in-process ---------------------------------------------------------------------


@pytest.fixture
def anyio_backend():
    return "asyncio"


@asynccontextmanager
async def app_client(**settings):
    async with app_with_client(**settings) as (_app, client):
        yield client


@pytest.fixture
async def client():
    async with app_client() as c:
        yield c


@pytest.mark.anyio
async def test_puma_example_round_trips(client):
    resp = await client.post("/plan", json=PUMA_EXAMPLE)
    assert resp.status_code == 200, resp.text
    body = resp.json()
    assert_plan_matches_request(body, PUMA_EXAMPLE)
    assert body["id"] == resp.headers["X-Plan-Id"]
    # The service answers what the library plans for the same request.
    assert body["total_time"] == plan_request(PlanRequest.model_validate(PUMA_EXAMPLE)).total_time


@pytest.mark.anyio
async def test_a_plan_is_kept_and_listed(client):
    resp = await client.post("/plan", json=PUMA_EXAMPLE)
    plan_id = resp.headers["X-Plan-Id"]
    kept = await client.get(f"/plans/{plan_id}")
    assert kept.status_code == 200
    assert kept.content == resp.content
    listed = (await client.get("/plans")).json()
    assert [p["id"] for p in listed["plans"]] == [plan_id]
    assert listed["plans"][0]["ok"] is True
    assert (await client.get("/health")).json()["plans_stored"] == 1


@pytest.mark.anyio
async def test_unknown_plan_is_404(client):
    resp = await client.get("/plans/nonexistent")
    assert resp.status_code == 404
    assert "nonexistent" in resp.json()["detail"]


@pytest.mark.anyio
async def test_kept_plans_are_bounded_oldest_dropped_first():
    async with app_client(stored_plans=2) as c:
        ids = [(await c.post("/plan", json=quick())).headers["X-Plan-Id"] for _ in range(3)]
        listed = (await c.get("/plans")).json()
        assert [p["id"] for p in listed["plans"]] == ids[:0:-1]  # newest first, the oldest dropped
        assert (await c.get(f"/plans/{ids[0]}")).status_code == 404


@pytest.mark.anyio
async def test_openapi_describes_plan_with_the_report_example(client):
    spec = (await client.get("/openapi.json")).json()
    body = spec["paths"]["/plan"]["post"]["requestBody"]["content"]["application/json"]
    assert body["examples"]["puma600_report"]["value"] == json.loads(json.dumps(PUMA_EXAMPLE))
    assert body["schema"]["$ref"].endswith("/PlanRequest")
    responses = spec["paths"]["/plan"]["post"]["responses"]
    assert {"200", "413", "422", "503"} <= set(responses)
    docs = await client.get("/docs")
    assert docs.status_code == 200 and "swagger" in docs.text.lower()


@pytest.mark.anyio
async def test_robots_give_bounds_in_rad_and_deg_and_effort(client):
    robots = {r["name"]: r for r in (await client.get("/robots")).json()}
    assert {"puma600", "ur5", "panda"} <= set(robots)
    p = robots["puma600"]
    assert p["n_joints"] == 6 and p["joint_names"][0] == "joint1"
    np.testing.assert_allclose(p["lower_deg"], [-160, -225, -45, -110, -100, -266])
    np.testing.assert_allclose(np.deg2rad(p["upper_deg"]), p["upper_rad"])
    assert p["effort"] == list(puma_dh.TABLE2_TORQUE_NM)


@pytest.mark.anyio
async def test_health_reports_version_and_no_viewer_by_default(client):
    h = (await client.get("/health")).json()
    assert h["status"] == "ok" and h["version"]
    assert h["viewer_port"] is None
    assert h["plans_stored"] == 0


@pytest.mark.anyio
async def test_health_reports_the_viewer_port_when_the_viewer_is_on():
    async with app_client(viewer=True, viewer_port=8123) as c:
        assert (await c.get("/health")).json()["viewer_port"] == 8123


# Bad input: one class per test, each asserting the status and the field named.


@pytest.mark.anyio
async def test_via_points_of_the_wrong_shape_are_422(client):
    resp = await client.post("/plan", json=puma(via_points=list(puma_dh.TABLE1_VIA_DEG[0])))
    assert_names_field(resp, "via_points")


@pytest.mark.anyio
async def test_fewer_than_two_via_points_are_422(client):
    resp = await client.post("/plan", json=puma(via_points=[list(puma_dh.TABLE1_VIA_DEG[0])]))
    detail = assert_names_field(resp, "via_points")
    assert "at least 2" in detail[0]["msg"]


@pytest.mark.anyio
async def test_a_row_of_the_wrong_length_is_422(client):
    req = puma()
    req["via_points"][3] = [130, -45, 120, 110, -60]
    detail = assert_names_field(resp := await client.post("/plan", json=req), "via_points")
    assert "row 3" in detail[0]["msg"], resp.text


@pytest.mark.anyio
async def test_nan_in_via_points_is_422_not_500(client):
    text = raw_json_with({"[10, 15, 45": "[NaN, 15, 45"})
    resp = await client.post("/plan", content=text, headers={"content-type": "application/json"})
    detail = assert_names_field(resp, "via_points", 0, 0)
    assert detail[0]["type"] == "finite_number"


@pytest.mark.anyio
async def test_infinite_limit_is_422_not_500(client):
    text = raw_json_with({'"velocity": [100': '"velocity": [Infinity', '"jerk": [60': '"jerk": [-Infinity'})
    resp = await client.post("/plan", content=text, headers={"content-type": "application/json"})
    assert_names_field(resp, "limits", "velocity", 0)
    assert_names_field(resp, "limits", "jerk", 0)


@pytest.mark.anyio
async def test_a_non_positive_limit_is_422(client):
    req = puma()
    req["limits"]["acceleration"][2] = 0
    assert_names_field(await client.post("/plan", json=req), "limits", "acceleration", 2)


@pytest.mark.anyio
async def test_a_via_point_outside_the_position_bounds_is_422(client):
    req = puma()
    req["via_points"][1][0] = 170  # joint 1 of the PUMA 600 stops at 160 deg
    detail = assert_names_field(await client.post("/plan", json=req), "via_points")
    assert "via_points[1][0]" in detail[0]["msg"]
    assert "input" not in detail[0]  # the whole request is not echoed back


@pytest.mark.anyio
async def test_an_unknown_robot_is_422(client):
    detail = assert_names_field(await client.post("/plan", json=puma(robot="r2d2")), "robot")
    assert "r2d2" in detail[0]["msg"]


@pytest.mark.anyio
async def test_an_unknown_mode_is_422(client):
    assert_names_field(await client.post("/plan", json=puma(mode="fastest")), "mode")


@pytest.mark.anyio
async def test_malformed_json_is_422(client):
    resp = await client.post("/plan", content=b'{"via_points": [[1, 2', headers={"content-type": "application/json"})
    assert resp.status_code == 422
    assert resp.json()["detail"][0]["type"] == "json_invalid"


@pytest.mark.anyio
async def test_a_body_that_is_not_utf8_is_422(client):
    resp = await client.post("/plan", content=b'{"robot": "\xff\xfe"}', headers={"content-type": "application/json"})
    assert_names_field(resp, status=422)
    assert resp.json()["detail"][0]["type"] == "json_invalid"


@pytest.mark.anyio
async def test_json_nested_too_deeply_is_422(client):
    resp = await client.post("/plan", content=b"[" * 100_000, headers={"content-type": "application/json"})
    assert resp.status_code == 422, resp.text
    assert resp.json()["detail"][0]["type"] == "json_invalid"


@pytest.mark.anyio
async def test_a_problem_the_planner_refuses_is_422_with_its_message(client):
    resp = await client.post("/plan", json=puma(via_points=[list(puma_dh.TABLE1_VIA_DEG[0])] * 3))
    assert resp.status_code == 422
    assert resp.json()["detail"].startswith("via_points: ")


@pytest.mark.anyio
async def test_too_many_samples_is_422_naming_sample_rate(client):
    # 14.3 s at 10 kHz would be 143 000 samples, over the default limit of 100 000.
    resp = await client.post("/plan", json=puma(sample_rate=10000))
    assert resp.status_code == 422
    assert resp.json()["detail"].startswith("sample_rate: ")


@pytest.mark.anyio
async def test_a_body_over_the_declared_size_limit_is_413():
    async with app_client(max_request_bytes=500) as c:
        resp = await c.post("/plan", json=PUMA_EXAMPLE)
        assert int(resp.request.headers["content-length"]) > 500
        assert resp.status_code == 413
        assert "limit of 500 bytes" in resp.json()["detail"]


@pytest.mark.anyio
async def test_a_chunked_body_over_the_size_limit_is_413(client):
    async def chunks():  # no Content-Length: the bytes themselves are counted
        for _ in range(100):
            yield b" " * 20_000

    resp = await client.post("/plan", content=chunks(), headers={"content-type": "application/json"})
    assert "content-length" not in resp.request.headers
    assert resp.status_code == 413


@pytest.mark.anyio
async def test_planning_past_the_time_budget_is_503():
    async with app_client(plan_time_budget=0.001) as c:
        resp = await c.post("/plan", json=PUMA_EXAMPLE)
        assert resp.status_code == 503
        assert "time budget" in resp.json()["detail"]
        assert resp.headers["Retry-After"]


@pytest.fixture
def gated_planning(monkeypatch):
    """Plans wait for ``gate.set()`` before computing: planning that lasts as long as a test wants
    (in the planning threads of this process: the tests using it run with OCQS_PLANNING_POOL=threads;
    tests/server/test_planning_pool.py has the processes' own)."""
    gate = threading.Event()
    real_plan = planning.plan

    def gated(problem):
        assert gate.wait(150), "the test never opened the gate"
        return real_plan(problem)

    monkeypatch.setattr(planning, "plan", gated)
    # the threads' warm-up plans through the same function: kept out of the gate (it held a
    # plan of its own there for 30 s, and the full-queue test saw no plan running for 60 s)
    monkeypatch.setattr(server_main, "warm_up", lambda: None)
    yield gate
    gate.set()


@pytest.mark.anyio
async def test_health_answers_while_a_plan_is_computing(gated_planning):
    async with app_client(planning_pool="threads") as c:
        post = asyncio.create_task(c.post("/plan", json=PUMA_EXAMPLE))
        h = await wait_for_health(c, plans_running=1)
        assert h["status"] == "ok"
        assert not post.done()
        gated_planning.set()
        assert (await post).status_code == 200


@pytest.mark.anyio
async def test_a_burst_waits_for_the_planning_thread_instead_of_failing(gated_planning):
    async with app_client(planning_pool="threads", planning_workers=1, plan_time_budget=10) as c:
        posts = [asyncio.create_task(c.post("/plan", json=quick())) for _ in range(6)]
        await wait_for_health(c, tasks=posts, plans_running=1, plans_waiting=5)
        gated_planning.set()
        codes = [r.status_code for r in await asyncio.gather(*posts)]
        assert codes == [200] * 6


@pytest.mark.anyio
async def test_a_full_queue_is_503_at_once(gated_planning):
    async with app_client(planning_pool="threads", planning_workers=1, max_queued_plans=1) as c:
        # one at a time, each seen where it should be before the next is sent (sent together,
        # the two were once never seen in place at the same instant on a loaded machine)
        first = asyncio.create_task(c.post("/plan", json=quick()))
        await wait_for_health(c, tasks=[first], plans_running=1)
        second = asyncio.create_task(c.post("/plan", json=quick()))
        await wait_for_health(c, tasks=[first, second], plans_running=1, plans_waiting=1)
        third = await c.post("/plan", json=quick())
        assert third.status_code == 503
        assert "waiting" in third.json()["detail"]
        gated_planning.set()
        assert [(await first).status_code, (await second).status_code] == [200, 200]


@pytest.mark.anyio
async def test_a_client_gone_before_its_turn_costs_no_plan():
    pool = planning.PlanningPool(workers=1, budget=5, max_waiting=4, queue_timeout=5)
    calls = []

    async def gone():
        return True

    with pytest.raises(planning.ClientGone):
        await pool.run(calls.append, "planned", gone=gone)
    assert calls == [] and pool.running == 0
    assert await pool.run(len, "thread freed") == 12  # the slot was given back
    pool.shutdown()


@pytest.mark.anyio
async def test_an_unexpected_error_is_a_clean_500(monkeypatch, caplog):
    def broken(problem):
        raise RuntimeError("secret internals")

    monkeypatch.setattr(planning, "plan", broken)
    async with app_client(planning_pool="threads") as c:
        resp = await c.post("/plan", json=PUMA_EXAMPLE)
        assert resp.status_code == 500
        detail = resp.json()["detail"]
        assert detail.startswith("internal server error")
        assert "secret" not in resp.text and "Traceback" not in resp.text
        assert (await c.get("/health")).status_code == 200  # and the service goes on
    assert "secret internals" in caplog.text  # logged, for the operator


@pytest.mark.anyio
async def test_cors_allows_the_configured_origins_only():
    async with app_client(cors_origins=["http://127.0.0.1:8080"]) as c:
        ok = await c.get("/health", headers={"Origin": "http://127.0.0.1:8080"})
        assert ok.headers["access-control-allow-origin"] == "http://127.0.0.1:8080"
        other = await c.get("/health", headers={"Origin": "http://elsewhere.example"})
        assert "access-control-allow-origin" not in other.headers


def test_settings_come_from_the_environment(monkeypatch):
    monkeypatch.delenv("OCQS_HOST", raising=False)
    monkeypatch.setenv("OCQS_PORT", "9123")
    monkeypatch.setenv("OCQS_VIEWER", "true")
    monkeypatch.setenv("OCQS_VIEWER_PORT", "9124")
    monkeypatch.setenv("OCQS_MAX_REQUEST_BYTES", "5000")
    monkeypatch.setenv("OCQS_PLAN_TIME_BUDGET", "2.5")
    monkeypatch.setenv("OCQS_CORS_ORIGINS", "http://127.0.0.1:8080, http://localhost:8080")
    s = Settings()
    assert (s.port, s.viewer, s.viewer_port, s.max_request_bytes, s.plan_time_budget) == (9123, True, 9124, 5000, 2.5)
    assert s.cors_origins == ["http://127.0.0.1:8080", "http://localhost:8080"]
    assert Settings().host == "127.0.0.1"


def test_serve_binds_loopback_by_default(monkeypatch):
    import uvicorn

    from server.cli import main

    calls = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: calls.append(kw))
    for name in ("OCQS_HOST", "OCQS_PORT"):
        monkeypatch.delenv(name, raising=False)
    assert main(["serve"]) == 0
    assert main(["serve", "--port", "9001"]) == 0
    assert (calls[0]["host"], calls[0]["port"]) == ("127.0.0.1", 8000)
    assert (calls[1]["host"], calls[1]["port"]) == ("127.0.0.1", 9001)


def test_the_planner_library_imports_no_web_stack():
    code = ("import sys, planner, planner.cli, planner.wire; "
            "print(sorted(m for m in ('fastapi', 'starlette', 'uvicorn', 'server') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


# ---- over a real uvicorn --------------------------------------------------------------


@contextmanager
def running_server(**env):
    """``python -m server serve`` on a free loopback port, viewer off; yields its base URL."""
    with running_service(viewer=False, example=False, **env) as (base, _health):
        yield base


@pytest.fixture(scope="module")
def server():
    with running_server() as base:
        yield base


@pytest.fixture
def http(server):
    with httpx.Client(base_url=server, timeout=120, trust_env=False) as c:
        yield c


def test_uvicorn_puma_example_round_trips(http):
    resp = http.post("/plan", json=PUMA_EXAMPLE)
    assert resp.status_code == 200, resp.text
    assert_plan_matches_request(resp.json(), PUMA_EXAMPLE)
    plan_id = resp.headers["X-Plan-Id"]
    assert http.get(f"/plans/{plan_id}").content == resp.content


def test_uvicorn_example_file_round_trips(http):
    req = json.loads((ROOT / "examples" / "puma600_report.json").read_text())
    resp = http.post("/plan", content=(ROOT / "examples" / "puma600_report.json").read_bytes(),
                     headers={"content-type": "application/json"})
    assert resp.status_code == 200, resp.text
    assert_plan_matches_request(resp.json(), req)


def test_uvicorn_nan_is_422(http):
    text = raw_json_with({"[60, 25, 180": "[60, NaN, 180"})
    resp = http.post("/plan", content=text, headers={"content-type": "application/json"})
    assert_names_field(resp, "via_points", 1, 1)


def test_uvicorn_oversize_body_is_413(http):
    body = b'{"via_points": [' + b"0.0, " * 300_000 + b"0.0]}"  # 1.5 MB, over the 1 MiB default
    resp = http.post("/plan", content=body, headers={"content-type": "application/json"})
    assert resp.status_code == 413
    assert http.get("/health").status_code == 200


def test_uvicorn_health_answers_while_a_slow_plan_runs(http, server):
    result = {}

    def post():
        with httpx.Client(base_url=server, timeout=120, trust_env=False) as c:
            result["resp"] = c.post("/plan", json=slow_request())

    worker = threading.Thread(target=post)
    worker.start()
    try:
        seen = None
        for _ in range(1000):  # bounded: 10 s
            h = http.get("/health", timeout=5)
            assert h.status_code == 200
            if h.json()["plans_running"] >= 1:
                seen = h.json()
                break
            time.sleep(0.01)
        assert seen is not None, "the slow plan never showed as running"
        assert seen["status"] == "ok"
    finally:
        worker.join(120)
    assert result["resp"].status_code == 200, result["resp"].text
    assert_plan_matches_request(result["resp"].json(), slow_request())


def test_uvicorn_time_budget_from_the_environment_gives_503():
    with running_server(plan_time_budget=0.001) as base, httpx.Client(base_url=base, timeout=60, trust_env=False) as c:
        resp = c.post("/plan", json=PUMA_EXAMPLE)
        assert resp.status_code == 503
        assert "0.001 s" in resp.json()["detail"]
        assert c.get("/health").json()["status"] == "ok"
