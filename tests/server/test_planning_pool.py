"""The planning pool's two kinds (issue 17): worker processes (``OCQS_PLANNING_POOL=processes``)
answer what the threads answer, with the same time budget, queue bound and cancellation, and
a plan past its budget, or a process that dies, is stopped and its process replaced; and the
responses are gzipped for a client that asks.

In-process: the app with its lifespan (the pool's real processes) behind httpx's ASGI
transport. Every plan received goes through the verifier.
"""

from __future__ import annotations

import asyncio
import copy
import json
import math
import os
import re
import signal

import httpx
import numpy as np
import pytest

from planner.robots import get_robot
from planner.wire import PUMA_EXAMPLE, PlanRequest
from tests.helpers.browser import app_with_client, wait_for_health
from tests.helpers.responses import assert_response_verified
from tests.helpers.urdf import THREE_JOINT_LIMITS, THREE_JOINT_URDF, three_joint_request


@pytest.fixture
def anyio_backend():
    return "asyncio"


def puma(**changes) -> dict:
    req = copy.deepcopy(PUMA_EXAMPLE)
    req.update(changes)
    return req


def quick() -> dict:
    """The cheapest real plan: the report's case without search and samples."""
    return puma(search={"enabled": False}, sample_rate=0)


def long_request(n: int = 300, seed: int = 4) -> dict:
    """n random via-points inside the PUMA 600's bounds, C2 and refined: a plan far longer than
    the budgets below."""
    info = get_robot("puma600")
    via = np.random.default_rng(seed).uniform(0.9 * info.lower, 0.9 * info.upper, size=(n, info.n_joints))
    return puma(units="rad", via_points=via.tolist(), sample_rate=0, continuity="C2", refine=True, dynamics=False,
                limits={k: np.deg2rad(v).tolist() for k, v in PUMA_EXAMPLE["limits"].items() if k != "torque"},
                search={"enabled": True, "theta_div": math.radians(10), "tol": 0.01})


def without_run_details(body: bytes) -> bytes:
    """A response's bytes without what differs from one run to the next: its id, its compute time."""
    return re.sub(rb'"compute_ms":[-+0-9.eE]+', b'"compute_ms":0',
                  re.sub(rb'"id":"[0-9a-f]{32}"', b'"id":""', body))


async def plan_ok(c: httpx.AsyncClient, body: dict) -> dict:
    resp = await c.post("/plan", json=body)
    assert resp.status_code == 200, resp.text[:2000]
    out = resp.json()
    assert_response_verified(out, body)
    return out


# ---- the same answers ---------------------------------------------------------------


@pytest.mark.anyio
async def test_processes_answer_the_same_bytes_as_threads(tmp_path):
    bodies = {}
    for kind in ("threads", "processes"):
        async with app_with_client(planning_pool=kind, store_url="memory://", data_dir=tmp_path) as (_app, c):
            resp = await c.post("/plan", json=PUMA_EXAMPLE, headers={"accept-encoding": "identity"})
            assert resp.status_code == 200, resp.text[:2000]
            assert_response_verified(resp.json(), PUMA_EXAMPLE)
            assert (await c.get(f"/plans/{resp.headers['X-Plan-Id']}")).content == resp.content  # kept as sent
            bodies[kind] = without_run_details(resp.content)
    assert bodies["processes"] == bodies["threads"]


@pytest.mark.anyio
@pytest.mark.parametrize("body, start", [
    (puma(via_points=[PUMA_EXAMPLE["via_points"][0]] * 3), "via_points: "),  # the planner refuses it
    (puma(sample_rate=10000), "sample_rate: "),  # 143 000 samples, over the sample budget
])
async def test_a_planner_error_in_a_process_is_the_threads_422(tmp_path, body, start):
    answers = {}
    for kind in ("threads", "processes"):
        async with app_with_client(planning_pool=kind, store_url="memory://", data_dir=tmp_path) as (_app, c):
            resp = await c.post("/plan", json=body)
            assert resp.status_code == 422, resp.text[:2000]
            answers[kind] = resp.json()
    assert answers["processes"]["detail"].startswith(start)
    assert answers["processes"] == answers["threads"]


@pytest.mark.anyio
async def test_urdf_and_registered_robots_plan_in_processes(tmp_path):
    async with app_with_client(planning_pool="processes", data_dir=tmp_path) as (_app, c):
        inline = three_joint_request("deg", dynamics=True)
        await plan_ok(c, inline)  # the robot's torques: its Pinocchio model, built in the process
        spec = {"name": "tri-arm", "urdf": THREE_JOINT_URDF, "joint_limits": THREE_JOINT_LIMITS}
        assert (await c.post("/robots", json=spec)).status_code == 201
        await plan_ok(c, {**three_joint_request("deg", dynamics=True), "robot": "tri-arm"})


# ---- budget, crash, queue, cancellation ----------------------------------------------


@pytest.mark.anyio
async def test_a_plan_past_the_budget_is_stopped_and_the_next_is_served(tmp_path):
    async with app_with_client(planning_pool="processes", planning_workers=1, plan_time_budget=0.5,
                               store_url="memory://", data_dir=tmp_path) as (app, c):
        (before,) = app.state.pool.pids()
        resp = await c.post("/plan", json=long_request())
        assert resp.status_code == 503
        assert "time budget" in resp.json()["detail"] and resp.headers["Retry-After"]
        await plan_ok(c, quick())  # served by the replacement: the slot came back with it
        (after,) = app.state.pool.pids()
        assert after != before  # the process over budget was killed, not left computing
        assert (await c.get("/health")).json()["plans_running"] == 0


@pytest.mark.anyio
async def test_a_process_that_dies_while_planning_is_a_503_and_is_replaced(tmp_path):
    async with app_with_client(planning_pool="processes", planning_workers=1, plan_time_budget=60,
                               store_url="memory://", data_dir=tmp_path) as (app, c):
        post = asyncio.create_task(c.post("/plan", json=long_request()))
        await wait_for_health(c, plans_running=1)
        (pid,) = app.state.pool.pids()
        os.kill(pid, signal.SIGKILL)  # as the kernel's OOM killer would
        resp = await post
        assert resp.status_code == 503
        assert "ended" in resp.json()["detail"] and "Traceback" not in resp.text
        await plan_ok(c, quick())
        assert app.state.pool.pids() != [pid]


@pytest.mark.anyio
async def test_a_full_queue_of_processes_is_503_at_once_and_a_cancelled_plan_frees_its_process(tmp_path):
    async with app_with_client(planning_pool="processes", planning_workers=1, max_queued_plans=1,
                               plan_time_budget=60, store_url="memory://", data_dir=tmp_path) as (app, c):
        (pid,) = app.state.pool.pids()
        first = asyncio.create_task(c.post("/plan", json=long_request()))
        await wait_for_health(c, plans_running=1)
        second = asyncio.create_task(c.post("/plan", json=quick()))
        await wait_for_health(c, plans_running=1, plans_waiting=1)
        third = await c.post("/plan", json=quick())
        assert third.status_code == 503
        assert "waiting" in third.json()["detail"]
        first.cancel()  # nobody waits for the long plan any more: its process is stopped
        with pytest.raises(asyncio.CancelledError):
            await first
        resp = await second  # the waiting request gets the replacement
        assert resp.status_code == 200, resp.text[:2000]
        assert_response_verified(resp.json(), quick())
        assert app.state.pool.pids() != [pid]


# ---- gzip -----------------------------------------------------------------------------


@pytest.mark.anyio
async def test_a_plan_is_gzipped_when_the_client_asks_and_not_otherwise(tmp_path):
    async with app_with_client(data_dir=tmp_path, store_url="memory://") as (_app, c):
        zipped = await c.post("/plan", json=PUMA_EXAMPLE, headers={"accept-encoding": "gzip"})
        assert zipped.status_code == 200
        assert zipped.headers["content-encoding"] == "gzip"
        assert zipped.headers["vary"].lower() == "accept-encoding"  # once: the middleware left it alone
        raw = await c.post("/plan", json=PUMA_EXAMPLE, headers={"accept-encoding": "identity"})
        assert raw.status_code == 200 and "content-encoding" not in raw.headers
        assert raw.headers["vary"].lower() == "accept-encoding"
        assert int(zipped.headers["content-length"]) < len(raw.content) / 2
        for resp in (zipped, raw):  # the pieces complete in both: the verifier passes on them
            assert_response_verified(resp.json(), PUMA_EXAMPLE)
        assert without_run_details(zipped.content) == without_run_details(raw.content)
        kept = await c.get(f"/plans/{zipped.headers['X-Plan-Id']}", headers={"accept-encoding": "gzip"})
        assert kept.headers["content-encoding"] == "gzip" and kept.content == zipped.content
        small = await c.get("/health", headers={"accept-encoding": "gzip"})
        assert "content-encoding" not in small.headers  # under the minimum size: as it is


def test_a_planning_worker_gzips_the_body_as_the_middleware_would_and_only_past_the_minimum():
    """POST /plan's gzip is made in its planning worker (answer_plan), beside the JSON: the
    same bytes as Starlette's GZipMiddleware (GET /plans/{id} is gzipped there, and the test
    above compares both), and none below the minimum or with a minimum of 0."""
    import gzip
    import zlib

    from server.services.planning import GZIP_LEVEL, answer_plan, gzipped

    req = PlanRequest.model_validate(puma(sample_rate=20))
    ans = answer_plan(req, "a" * 32, 200_000, 1024)
    body = ans.stored.body
    assert len(body) > 1024 and ans.gzip is not None and len(ans.gzip) < len(body) / 2
    assert gzip.decompress(ans.gzip) == body
    z = zlib.compressobj(GZIP_LEVEL, zlib.DEFLATED, 16 + zlib.MAX_WBITS)  # Starlette's GZipResponder
    assert ans.gzip == gzipped(body) == z.compress(body) + z.flush()
    assert answer_plan(req, "a" * 32, 200_000, 0).gzip is None
    # (a body's length varies by a few bytes with its compute_ms)
    assert answer_plan(req, "a" * 32, 200_000, 2 * len(body)).gzip is None
    assert answer_plan(req, "a" * 32, 200_000, len(body) // 2).gzip is not None
    assert_response_verified(json.loads(body), puma(sample_rate=20))


@pytest.mark.anyio
async def test_the_sample_budget_stays_a_clear_422_with_gzip(tmp_path):
    async with app_with_client(data_dir=tmp_path, store_url="memory://") as (_app, c):
        resp = await c.post("/plan", json=puma(sample_rate=10000), headers={"accept-encoding": "gzip"})
        assert resp.status_code == 422
        assert resp.json()["detail"].startswith("sample_rate: ")


@pytest.mark.anyio
async def test_gzip_is_off_with_a_minimum_of_zero(tmp_path):
    async with app_with_client(data_dir=tmp_path, store_url="memory://", gzip_min_bytes=0) as (_app, c):
        resp = await c.post("/plan", json=quick(), headers={"accept-encoding": "gzip"})
        assert resp.status_code == 200 and "content-encoding" not in resp.headers
        assert_response_verified(json.loads(resp.content), quick())


# ---- the planning processes import this service's own packages ------------------------


def test_planning_processes_import_the_service_s_packages_whatever_the_working_directory(tmp_path):
    """The forkserver the planning processes fork from is a `python -c` started in the working
    directory, and it imports the planner to warm up: run from a folder holding another copy
    of `planner` and `server` (a Docker image's WORKDIR with the copied source), the processes
    must still have the packages the service itself runs, not that folder's copies."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    import planner

    # a working copy of the source, as a Docker image's WORKDIR holds (the forkserver's warm-up
    # imports it there and its children inherit it; a copy that fails to import would not show)
    decoy = tmp_path / "decoy"
    src = Path(planner.__file__).resolve().parents[1]
    for name in ("planner", "server"):
        shutil.copytree(src / name, decoy / name, ignore=shutil.ignore_patterns("__pycache__", "_kernels_*"))
    script = tmp_path / "run.py"
    script.write_text("from server.services.planning import _context\n"
                      "if __name__ == '__main__':\n"
                      "    ctx = _context()\n"
                      "    with ctx.Pool(1) as pool:\n"
                      "        print(pool.apply(eval, (\"__import__('planner').__file__\",)))\n")
    env = {k: v for k, v in os.environ.items() if k != "PYTHONSAFEPATH"}
    root = str(Path(planner.__file__).resolve().parents[1])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    done = subprocess.run([sys.executable, str(script)], cwd=decoy, env=env, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert Path(done.stdout.split()[-1]).resolve() == Path(planner.__file__).resolve(), done.stdout
