"""The plan store (server/services/store.py): plans outlive the process, stay bounded, and
survive a writer killed mid-write. Real components only: a real SQLite file in a temporary
folder, the real app in-process, and once the real ``python -m server serve`` process.

- restart: a plan made by one app (and one ``serve`` process) is answered byte for byte by
  the next one on the same data directory;
- bounds: count, bytes and age hold for both backends (no unbounded growth of the file's rows);
- a writer process killed with SIGKILL in the middle of its writes leaves a database that
  opens, passes SQLite's integrity check and answers every plan it committed (WAL);
- concurrent puts from many threads lose nothing and break nothing;
- the settings: sqlite under OCQS_DATA_DIR by default, memory://, and a URL no backend takes refused
  clearly (the redis:// store has its own tests, tests/server/test_redis_store.py).
"""

from __future__ import annotations

import copy
import json
import os
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import pytest
from pydantic import ValidationError

from planner.wire import PUMA_EXAMPLE
from server import Settings
from server.schemas import PlanSummary
from server.services.store import MemoryPlanStore, SQLitePlanStore, StoredPlan, open_store
from tests.helpers.browser import app_with_client, running_service

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def anyio_backend():
    return "asyncio"


def quick() -> dict:
    """The PUMA request without search and samples: the cheapest real plan."""
    req = copy.deepcopy(PUMA_EXAMPLE)
    req.update(search={"enabled": False}, sample_rate=0)
    return req


def stored(i: int, created: float | None = None, size: int = 100, owner: str | None = None,
           random: bool = False) -> StoredPlan:
    """Plan ``plan-{i}``, a JSON body of about ``size`` bytes (``random``: hardly compressible)."""
    summary = PlanSummary(id=f"plan-{i:05d}", created=time.time() if created is None else created, robot=None,
                          mode="constrained", n_via_points=2, total_time=float(i), ok=True, compute_ms=1.0)
    n = max(0, size - 30)
    pad = os.urandom(n // 2 + 1).hex()[:n] if random else "x" * n
    body = json.dumps({"id": summary.id, "pad": pad}).encode()
    return StoredPlan(summary=summary, body=body, owner=owner)


@pytest.fixture(params=["sqlite", "memory"])
def make_store(request, tmp_path):
    """A store of either backend with the given bounds (the SQLite one in a temporary file)."""
    opened = []

    def make(capacity=32, max_bytes=1 << 30, max_age=float("inf")):
        if request.param == "sqlite":
            s = SQLitePlanStore(tmp_path / "plans.sqlite3", capacity, max_bytes, max_age)
        else:
            s = MemoryPlanStore(capacity, max_bytes, max_age)
        opened.append(s)
        return s

    yield make
    for s in opened:
        s.close()


def rows(path: Path) -> int:
    with sqlite3.connect(path) as db:
        return db.execute("SELECT COUNT(*) FROM plans").fetchone()[0]


# ---- restarts -------------------------------------------------------------------------


@pytest.mark.anyio
async def test_a_plan_outlives_the_app_that_made_it(tmp_path):
    async with app_with_client(data_dir=tmp_path) as (_app, client):
        resp = await client.post("/plan", json=quick())
        assert resp.status_code == 200, resp.text
        plan_id = resp.headers["X-Plan-Id"]
    assert (tmp_path / "plans.sqlite3").exists()
    async with app_with_client(data_dir=tmp_path) as (_app, client):
        again = await client.get(f"/plans/{plan_id}")
        assert again.status_code == 200
        assert again.content == resp.content
        assert [p["id"] for p in (await client.get("/plans")).json()["plans"]] == [plan_id]
        assert (await client.get("/health")).json()["plans_stored"] == 1


def test_a_plan_outlives_the_serve_process_that_made_it(tmp_path):
    with running_service(viewer=False, example=False, data_dir=tmp_path) as (base, _health):
        resp = httpx.post(base + "/plan", json=quick(), timeout=120, trust_env=False)
        assert resp.status_code == 200, resp.text
        plan_id = resp.headers["X-Plan-Id"]
    with running_service(viewer=False, example=False, data_dir=tmp_path) as (base, health):
        assert health["plans_stored"] == 1
        again = httpx.get(base + f"/plans/{plan_id}", timeout=30, trust_env=False)
        assert again.status_code == 200
        assert again.content == resp.content


@pytest.mark.anyio
async def test_memory_store_forgets_with_the_app(tmp_path):
    async with app_with_client(data_dir=tmp_path, store_url="memory://") as (_app, client):
        plan_id = (await client.post("/plan", json=quick())).headers["X-Plan-Id"]
        assert (await client.get(f"/plans/{plan_id}")).status_code == 200
    async with app_with_client(data_dir=tmp_path, store_url="memory://") as (_app, client):
        assert (await client.get(f"/plans/{plan_id}")).status_code == 404
    assert not (tmp_path / "plans.sqlite3").exists()


# ---- bounds ---------------------------------------------------------------------------


def test_count_bound_keeps_the_newest(make_store, tmp_path):
    store = make_store(capacity=5)
    for i in range(40):
        assert store.put(stored(i))
    assert [s.id for s in store.summaries()] == [f"plan-{i:05d}" for i in range(39, 34, -1)]
    assert len(store) == 5
    assert store.get("plan-00034") is None and store.get("plan-00035") is not None
    if isinstance(store, SQLitePlanStore):
        assert rows(store.path) == 5  # dropped from the file, not only from the answers


def test_byte_bound_keeps_the_newest_and_refuses_a_plan_over_it(make_store):
    store = make_store(capacity=100, max_bytes=1000)
    for i in range(10):
        store.put(stored(i, size=300))
    assert [s.id for s in store.summaries()] == ["plan-00009", "plan-00008", "plan-00007"]
    assert not store.put(stored(99, size=1001))
    assert store.get("plan-00099") is None and len(store) == 3


def test_age_bound_drops_old_plans_on_write_and_hides_them_on_read(make_store):
    store = make_store(max_age=60.0)
    now = time.time()
    store.put(stored(1, created=now - 3600))  # already past the age: dropped at once
    store.put(stored(2, created=now - 59.0))  # past it within a second or two
    store.put(stored(3, created=now))
    assert store.get("plan-00001") is None
    assert [s.id for s in store.summaries()] == ["plan-00003", "plan-00002"]
    time.sleep(2.0)
    assert store.get("plan-00002") is None
    assert [s.id for s in store.summaries()] == ["plan-00003"]
    assert len(store) == 1


def test_sqlite_bounds_apply_to_what_an_earlier_process_left(tmp_path):
    path = tmp_path / "plans.sqlite3"
    first = SQLitePlanStore(path, 100, 1 << 30)
    now = time.time()
    for i in range(20):
        first.put(stored(i, created=now - 1000 + i))
    first.close()
    second = SQLitePlanStore(path, 4, 1 << 30, max_age=995.5)  # smaller bounds after a restart
    assert [s.id for s in second.summaries()] == [f"plan-{i:05d}" for i in (19, 18, 17, 16)]
    second.put(stored(100))
    assert rows(path) == 4
    assert [s.id for s in second.summaries()][-1] == "plan-00017"
    second.close()


def test_replacing_a_plan_keeps_one_row(make_store):
    store = make_store()
    store.put(stored(1, size=100))
    store.put(stored(1, size=500))
    assert len(store) == 1 and len(store.get("plan-00001").body) >= 500


def test_the_service_file_does_not_grow_past_the_count(tmp_path):
    store = SQLitePlanStore(tmp_path / "plans.sqlite3", 10, 1 << 30)
    for i in range(300):
        store.put(stored(i, size=20_000, random=True))
    store.close()
    assert rows(tmp_path / "plans.sqlite3") == 10
    # Freed pages are reused: the file stays near ten plans, far from 300 x 20 kB (6 MB).
    total = sum(p.stat().st_size for p in tmp_path.iterdir())
    assert total < 1_000_000, total


# ---- crashes and threads --------------------------------------------------------------


WRITER = r"""
import json, sys, time
from server.schemas import PlanSummary
from server.services.store import SQLitePlanStore, StoredPlan

store = SQLitePlanStore(sys.argv[1], 10_000, 1 << 34)
i = 0
while True:
    s = PlanSummary(id=f"w{i}", created=time.time(), robot=None, mode="constrained", n_via_points=2,
                    total_time=float(i), ok=True, compute_ms=1.0)
    body = json.dumps({"i": i, "pad": [i] * 20000}).encode()
    store.put(StoredPlan(summary=s, body=body))
    print(i, flush=True)
    i += 1
"""


@pytest.mark.parametrize("after", [5, 40, 120])
def test_a_writer_killed_mid_write_leaves_a_database_that_answers(tmp_path, after):
    path = tmp_path / "plans.sqlite3"
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(path)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        committed = -1
        while committed < after:  # each printed number is a committed plan
            line = proc.stdout.readline()
            assert line, "the writer died on its own"
            committed = int(line)
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # in the middle of its next write
        proc.wait(10)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    with sqlite3.connect(path) as db:
        assert db.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    store = SQLitePlanStore(path, 10_000, 1 << 34)
    try:
        n = len(store)
        assert n >= committed + 1  # every committed plan is there (perhaps the one being written too)
        for i in (0, committed // 2, committed):
            assert json.loads(store.get(f"w{i}").body)["i"] == i
        assert store.summaries()[0].id == f"w{n - 1}"
        assert store.put(stored(1))  # and it takes new plans
    finally:
        store.close()


@pytest.mark.parametrize("capacity", [1000, 37])
def test_concurrent_puts_from_threads(make_store, capacity):
    store = make_store(capacity=capacity)
    threads, per_thread = 8, 40
    errors = []
    start = threading.Barrier(threads)

    def work(t):
        try:
            start.wait()
            for k in range(per_thread):
                i = t * per_thread + k
                assert store.put(stored(i, size=2000))
                got = store.get(f"plan-{i:05d}")  # may be dropped already under the small capacity
                assert got is None or json.loads(got.body)["id"] == f"plan-{i:05d}"
                store.summaries()
        except BaseException as exc:  # reported below, in the test's thread
            errors.append(exc)

    workers = [threading.Thread(target=work, args=(t,)) for t in range(threads)]
    for w in workers:
        w.start()
    for w in workers:
        w.join(60)
    assert not errors, errors
    n = min(capacity, threads * per_thread)
    assert len(store) == n and len(store.summaries()) == n
    assert len({s.id for s in store.summaries()}) == n
    for s in store.summaries():
        assert json.loads(store.get(s.id).body)["id"] == s.id


@pytest.mark.anyio
async def test_concurrent_plans_through_the_app_are_all_kept(tmp_path):
    import asyncio

    async with app_with_client(data_dir=tmp_path, planning_workers=4) as (_app, client):
        responses = await asyncio.gather(*(client.post("/plan", json=quick()) for _ in range(12)))
        assert all(r.status_code == 200 for r in responses)
        for r in responses:
            assert (await client.get(f"/plans/{r.headers['X-Plan-Id']}")).content == r.content
        assert len((await client.get("/plans")).json()["plans"]) == 12


# ---- settings -------------------------------------------------------------------------


def test_the_default_store_is_a_wal_sqlite_file_under_the_data_dir(tmp_path, monkeypatch):
    monkeypatch.delenv("OCQS_STORE_URL", raising=False)
    monkeypatch.setenv("OCQS_DATA_DIR", str(tmp_path / "data"))
    settings = Settings()
    assert settings.store_url == "sqlite:///plans.sqlite3"
    store = open_store(settings)
    try:
        assert isinstance(store, SQLitePlanStore) and store.path == tmp_path / "data" / "plans.sqlite3"
    finally:
        store.close()
    with sqlite3.connect(tmp_path / "data" / "plans.sqlite3") as db:
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    absolute = open_store(Settings(store_url=f"sqlite:///{tmp_path / 'elsewhere.db'}"))
    assert absolute.path == tmp_path / "elsewhere.db"
    absolute.close()


def test_the_default_data_dir_is_the_users(monkeypatch, tmp_path):
    monkeypatch.delenv("OCQS_DATA_DIR", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))
    assert Settings().data_dir == tmp_path / "ocqs"
    monkeypatch.delenv("XDG_DATA_HOME")
    assert Settings().data_dir == Path.home() / ".local" / "share" / "ocqs"


def test_plan_max_age_comes_from_the_environment(monkeypatch):
    monkeypatch.setenv("OCQS_PLAN_MAX_AGE", "3600")
    monkeypatch.setenv("OCQS_STORE_URL", "memory://")
    s = Settings()
    assert (s.plan_max_age, s.store_url) == (3600.0, "memory://")
    assert Settings(plan_max_age=7 * 24 * 3600).plan_max_age == 604800


@pytest.mark.parametrize("url", ["redis://", "postgres://x", "sqlite:///"])
def test_a_store_url_this_build_cannot_open_is_a_clear_error(url, monkeypatch, capsys):
    with pytest.raises(ValidationError) as err:
        Settings(store_url=url)
    assert "redis://HOST:PORT/DB" in str(err.value) and "sqlite:///FILE" in str(err.value)
    from server import serve

    monkeypatch.setenv("OCQS_STORE_URL", url)
    assert serve() == 2  # before anything binds
    assert "OCQS_STORE_URL" in capsys.readouterr().err


def test_serve_says_so_when_the_store_cannot_open(tmp_path, monkeypatch, capsys):
    import uvicorn

    from server import serve

    calls = []
    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: calls.append(kw))
    in_the_way = tmp_path / "a-file"
    in_the_way.write_text("not a folder")
    monkeypatch.setenv("OCQS_DATA_DIR", str(in_the_way))
    assert serve() == 2 and calls == []
    err = capsys.readouterr().err
    assert "cannot open the plan store" in err and str(in_the_way / "plans.sqlite3") in err
    monkeypatch.setenv("OCQS_DATA_DIR", str(tmp_path / "fine"))
    assert serve() == 0 and len(calls) == 1
