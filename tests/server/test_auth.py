"""Access (server/services/auth.py, the RequireApiKey middleware): with ``OCQS_API_KEYS`` set,
nothing but ``/health`` and the page's static files answers without a key; a wrong key is 403;
each key sees only its own plans; ``ocqs serve`` will not bind another machine's reach
without keys. Real components: the real app in-process, the real ``python -m server serve``.
"""

from __future__ import annotations

import copy
import hashlib
import os
import sqlite3
import subprocess
import sys
from pathlib import Path

import httpx
import pytest
from starlette.routing import Mount

from planner.wire import PUMA_EXAMPLE
from server import Settings
from server.services.auth import ApiKeys, exposure_problems, is_loopback, key_id
from tests.helpers.browser import app_with_client, free_port, running_service

ROOT = Path(__file__).resolve().parents[2]
KEY_A, KEY_B = "key-a-0123456789abcdef", "key-b-fedcba9876543210"


@pytest.fixture
def anyio_backend():
    return "asyncio"


def quick() -> dict:
    req = copy.deepcopy(PUMA_EXAMPLE)
    req.update(search={"enabled": False}, sample_rate=0)
    return req


def bearer(key: str) -> dict:
    return {"Authorization": f"Bearer {key}"}


PUBLIC = {"/health", "/"}


def every_route(app) -> list[tuple[str, str]]:
    """(method, path) of every route of the app (the routers' and FastAPI's own), path
    parameters filled in, and a file under each mount."""
    from server.routers import health, page, plan, plans, robots

    routes = [r for m in (plan, plans, robots, health, page) for r in m.router.routes] + list(app.routes)
    out = []
    for route in routes:
        if isinstance(route, Mount):
            out.append(("GET", route.path + "/app.js"))
        elif getattr(route, "methods", None):
            path = route.path.replace("{plan_id}", "0" * 32)
            out += [(method, path) for method in sorted(route.methods) if method != "HEAD"]
    return out


@pytest.mark.anyio
async def test_no_route_but_health_and_the_page_answers_without_a_key(tmp_path):
    async with app_with_client(data_dir=tmp_path, api_keys=[KEY_A]) as (app, client):
        routes = every_route(app)
        assert ("POST", "/plan") in routes and ("GET", "/plans/{}".format("0" * 32)) in routes
        assert ("GET", "/docs") in routes and ("GET", "/static/app.js") in routes
        for method, path in routes + [("GET", "/no-such-route"), ("POST", "/plans")]:
            resp = await client.request(method, path, json=quick() if method == "POST" else None)
            if path in PUBLIC or path.startswith("/static/"):
                assert resp.status_code == 200, (method, path, resp.status_code)
            else:
                assert resp.status_code == 401, (method, path, resp.status_code)
                assert resp.headers["WWW-Authenticate"].startswith("Bearer")
                assert "Authorization: Bearer" in resp.json()["detail"]
        # /health tells no plan and needs nothing
        assert set((await client.get("/health")).json()) >= {"status", "plans_stored"}


@pytest.mark.anyio
async def test_a_wrong_key_is_403_and_a_malformed_header_401(tmp_path):
    async with app_with_client(data_dir=tmp_path, api_keys=[KEY_A, KEY_B]) as (_app, client):
        assert (await client.get("/plans", headers=bearer("nope"))).status_code == 403
        assert (await client.get("/plans", headers=bearer(KEY_A + "x"))).status_code == 403
        assert (await client.get("/plans", headers=bearer(KEY_A[:-1]))).status_code == 403
        for header in (KEY_A, f"Basic {KEY_A}", "Bearer", "Bearer   "):
            assert (await client.get("/plans", headers={"Authorization": header})).status_code == 401, header
        for key in (KEY_A, KEY_B):
            assert (await client.get("/plans", headers=bearer(key))).status_code == 200
            assert (await client.get("/robots", headers=bearer(key))).status_code == 200
            assert (await client.get("/openapi.json", headers=bearer(key))).status_code == 200
        assert (await client.get("/plans", headers={"authorization": f"bearer {KEY_B}"})).status_code == 200


@pytest.mark.anyio
async def test_no_body_is_read_before_the_key_is_checked(tmp_path):
    async with app_with_client(data_dir=tmp_path, api_keys=[KEY_A], max_request_bytes=1000) as (_app, client):
        big = b"{" + b" " * 5000 + b"}"
        resp = await client.post("/plan", content=big, headers={"content-type": "application/json"})
        assert resp.status_code == 401
        resp = await client.post("/plan", content=big, headers={"content-type": "application/json", **bearer(KEY_A)})
        assert resp.status_code == 413


@pytest.mark.anyio
async def test_one_key_cannot_read_another_keys_plans(tmp_path):
    async with app_with_client(data_dir=tmp_path, api_keys=[KEY_A, KEY_B]) as (_app, client):
        resp = await client.post("/plan", json=quick(), headers=bearer(KEY_A))
        assert resp.status_code == 200, resp.text
        plan_a = resp.headers["X-Plan-Id"]
        plan_b = (await client.post("/plan", json=quick(), headers=bearer(KEY_B))).headers["X-Plan-Id"]

        assert (await client.get(f"/plans/{plan_a}", headers=bearer(KEY_A))).content == resp.content
        for path in (f"/plans/{plan_a}", f"/plans/{plan_a}/animation.html"):
            got = await client.get(path, headers=bearer(KEY_B))
            assert got.status_code == 404, path  # as if it did not exist
            assert KEY_A not in got.text
        listed_a = (await client.get("/plans", headers=bearer(KEY_A))).json()["plans"]
        listed_b = (await client.get("/plans", headers=bearer(KEY_B))).json()["plans"]
        assert [p["id"] for p in listed_a] == [plan_a]
        assert [p["id"] for p in listed_b] == [plan_b]
        assert (await client.get("/health")).json()["plans_stored"] == 2

    # The store keeps the key's sha256, never the key; ownership outlives the process.
    db = (tmp_path / "plans.sqlite3").read_bytes()
    assert KEY_A.encode() not in db and KEY_B.encode() not in db
    with sqlite3.connect(tmp_path / "plans.sqlite3") as conn:
        owners = dict(conn.execute("SELECT id, owner FROM plans"))
    assert owners == {plan_a: hashlib.sha256(KEY_A.encode()).hexdigest(), plan_b: key_id(KEY_B)}
    async with app_with_client(data_dir=tmp_path, api_keys=[KEY_B]) as (_app, client):
        assert (await client.get(f"/plans/{plan_a}", headers=bearer(KEY_B))).status_code == 404
        assert (await client.get(f"/plans/{plan_b}", headers=bearer(KEY_B))).status_code == 200
        assert (await client.get(f"/plans/{plan_a}", headers=bearer(KEY_A))).status_code == 403  # no longer a key


@pytest.mark.anyio
async def test_plans_made_without_keys_belong_to_no_key(tmp_path):
    async with app_with_client(data_dir=tmp_path) as (_app, client):  # open, as before keys
        open_plan = (await client.post("/plan", json=quick())).headers["X-Plan-Id"]
    async with app_with_client(data_dir=tmp_path, api_keys=[KEY_A]) as (_app, client):
        assert (await client.get(f"/plans/{open_plan}", headers=bearer(KEY_A))).status_code == 404
        assert (await client.get("/plans", headers=bearer(KEY_A))).json()["plans"] == []


@pytest.mark.anyio
async def test_cors_preflight_needs_no_key(tmp_path):
    origin = "http://127.0.0.1:9999"
    async with app_with_client(data_dir=tmp_path, api_keys=[KEY_A], cors_origins=[origin]) as (_app, client):
        pre = await client.options("/plan", headers={"Origin": origin, "Access-Control-Request-Method": "POST",
                                                     "Access-Control-Request-Headers": "authorization,content-type"})
        assert pre.status_code == 200
        denied = await client.get("/plans", headers={"Origin": origin})
        assert denied.status_code == 401 and denied.headers["access-control-allow-origin"] == origin


def test_keys_come_from_the_environment_and_stay_out_of_reprs(monkeypatch):
    monkeypatch.setenv("OCQS_API_KEYS", f" {KEY_A}, ,{KEY_B} ")
    s = Settings()
    assert s.api_keys == [KEY_A, KEY_B]
    assert KEY_A not in repr(s) and KEY_A not in str(s)
    monkeypatch.setenv("OCQS_API_KEYS", "")
    assert Settings().api_keys == []


def test_api_keys_compare_digests():
    keys = ApiKeys([KEY_A, KEY_B])
    assert keys.enabled and not ApiKeys([]).enabled
    assert keys.owner(KEY_A) == key_id(KEY_A) and keys.owner(KEY_B) == key_id(KEY_B)
    assert keys.owner("") is None and keys.owner(KEY_A.upper()) is None and keys.owner("é") is None


def test_loopback_addresses():
    assert all(map(is_loopback, ["127.0.0.1", "127.1.2.3", "::1", "[::1]", "localhost"]))
    assert not any(map(is_loopback, ["0.0.0.0", "::", "192.168.1.5", "example.org", ""]))


@pytest.mark.parametrize("env, refused", [
    ({"OCQS_HOST": "0.0.0.0"}, "OCQS_API_KEYS"),
    ({"OCQS_HOST": "::"}, "OCQS_API_KEYS"),
    ({"OCQS_HOST": "0.0.0.0", "OCQS_API_KEYS": KEY_A}, None),
    ({"OCQS_HOST": "0.0.0.0", "OCQS_ALLOW_OPEN": "1"}, None),
    ({"OCQS_VIEWER": "1", "OCQS_VIEWER_HOST": "0.0.0.0", "OCQS_API_KEYS": KEY_A}, "OCQS_VIEWER_HOST"),
    ({"OCQS_VIEWER": "1", "OCQS_VIEWER_HOST": "0.0.0.0", "OCQS_ALLOW_OPEN": "true"}, None),
    ({"OCQS_VIEWER": "0", "OCQS_VIEWER_HOST": "0.0.0.0"}, None),
    ({}, None),
])
def test_serve_refuses_other_machines_without_keys(env, refused, monkeypatch, capsys):
    import uvicorn

    from server import serve

    calls = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: calls.append(kw))
    for name in ("OCQS_HOST", "OCQS_API_KEYS", "OCQS_ALLOW_OPEN", "OCQS_VIEWER", "OCQS_VIEWER_HOST"):
        monkeypatch.delenv(name, raising=False)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    status = serve()
    err = capsys.readouterr().err
    if refused:
        assert status == 2 and calls == []
        assert refused in err and "OCQS_ALLOW_OPEN=1" in err and "not serving" in err
    else:
        assert status == 0 and len(calls) == 1, err
    assert bool(exposure_problems(Settings())) == bool(refused)


def test_the_serve_command_refuses_0000_without_keys():
    env = {k: v for k, v in os.environ.items() if not k.startswith("OCQS_")}
    port = free_port()
    done = subprocess.run([sys.executable, "-m", "server", "serve", "--host", "0.0.0.0", "--port", str(port)],
                          cwd=ROOT, env={**env, "OCQS_VIEWER": "false"}, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert "0.0.0.0" in done.stderr and "OCQS_API_KEYS" in done.stderr and "OCQS_ALLOW_OPEN=1" in done.stderr
    assert "Traceback" not in done.stderr


def test_the_serve_process_with_keys(tmp_path):
    with running_service(viewer=False, example=False, data_dir=tmp_path, api_keys=f"{KEY_A},{KEY_B}") as (base, h):
        assert h["status"] == "ok"  # /health is public: the helper polled it without a key
        with httpx.Client(base_url=base, timeout=120, trust_env=False) as http:
            assert http.post("/plan", json=quick()).status_code == 401
            assert http.get("/", headers={}).status_code == 200
            resp = http.post("/plan", json=quick(), headers=bearer(KEY_A))
            assert resp.status_code == 200, resp.text
            plan_id = resp.headers["X-Plan-Id"]
            assert http.get(f"/plans/{plan_id}", headers=bearer(KEY_A)).content == resp.content
            assert http.get(f"/plans/{plan_id}", headers=bearer(KEY_B)).status_code == 404
            assert http.get(f"/plans/{plan_id}", headers=bearer("wrong")).status_code == 403
            assert http.get(f"/plans/{plan_id}").status_code == 401
