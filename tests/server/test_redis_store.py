"""The Redis plan store (server/services/redis_store.py): what the SQLite store promises, shared
by every replica. Real components only: a real ``redis-server`` (Debian's package, which
``make test`` installs when missing) started on a free loopback port for this module, and
real ``python -m server serve`` processes.

- put/get, the summaries newest first, the count; each key sees its own plans only;
- the bounds: count and bytes (the oldest go), a plan over the byte bound refused, a plan
  expired by Redis after the TTL (its key gone, and the indexes and the byte sum with it);
- two store clients (two replicas) writing at once leave the bounds exact;
- two service processes on different ports sharing one Redis: a plan posted to one is
  answered by the other byte for byte, and verified; with keys, only to the key that made it;
  a viewer following the store (``OCQS_VIEWER_FOLLOW``) shows a plan another replica made;
- settings: ``OCQS_STORE_URL=redis://...`` and ``OCQS_STORE_TTL``, and a Redis that does not
  answer refused by ``ocqs serve`` with a message (no traceback), 503 while serving.
"""

from __future__ import annotations

import asyncio
import json
import shutil
import subprocess
import threading
import time
from pathlib import Path

import httpx
import pytest
import redis

from planner.wire import PUMA_EXAMPLE
from server import Settings
from server.services.redis_store import RedisPlanStore
from server.services.store import open_store
from tests.helpers.browser import app_with_client, free_port, running_service
from tests.helpers.responses import assert_response_verified
from tests.server.test_store import quick, stored

REDIS_SERVER = "/usr/bin/redis-server"
# A replica without the viewer; a generous budget: a fresh process compiles the planner's kernels
# on its first plan, slowly on a loaded machine (tests never judge wall-clock times).
REPLICA = {"viewer": False, "example": False, "plan_time_budget": 600}


@pytest.fixture(scope="module")
def redis_url():
    """A real redis-server on a free loopback port, no persistence; stopped after the module."""
    if not Path(REDIS_SERVER).exists():
        pytest.skip(f"{REDIS_SERVER} is missing: apt-get install -y redis-server (make test installs it)")
    port = free_port()
    proc = subprocess.Popen([REDIS_SERVER, "--port", str(port), "--bind", "127.0.0.1", "--save", "",
                             "--appendonly", "no"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    client = redis.Redis(port=port)
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                client.ping()
                break
            except redis.ConnectionError:
                if proc.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError("redis-server did not start: " + proc.stdout.read().decode()[-2000:]) from None
                time.sleep(0.05)
        yield f"redis://127.0.0.1:{port}/0"
    finally:
        client.close()
        proc.terminate()
        proc.wait(10)
        proc.stdout.close()


@pytest.fixture
def make_store(redis_url):
    """Stores on a database emptied for this test."""
    redis.Redis.from_url(redis_url).flushdb()
    opened = []

    def make(capacity=32, max_bytes=1 << 30, ttl=float("inf")):
        s = RedisPlanStore(redis_url, capacity, max_bytes, ttl)
        opened.append(s)
        return s

    yield make
    for s in opened:
        s.close()


def raw(redis_url) -> redis.Redis:
    return redis.Redis.from_url(redis_url)


# ---- the interface --------------------------------------------------------------------


def test_put_then_get_returns_the_same_body_summary_and_owner(make_store):
    store = make_store()
    plan = stored(1, size=5000, owner="a" * 64)
    assert store.put(plan)
    got = store.get("plan-00001")
    assert got == plan
    assert store.get("plan-99999") is None


def test_summaries_are_newest_first_and_count_counts(make_store):
    store = make_store()
    for i in (3, 1, 2):
        store.put(stored(i))
    assert [s.id for s in store.summaries()] == ["plan-00002", "plan-00001", "plan-00003"]
    assert store.count() == 3 == len(store)
    store.put(stored(3))  # replaced: now the newest, still one
    assert [s.id for s in store.summaries()] == ["plan-00003", "plan-00002", "plan-00001"]
    assert len(store) == 3


def test_each_owner_sees_only_their_plans(make_store):
    store = make_store()
    alice, bob = store.view("a" * 64), store.view("b" * 64)
    alice.put(stored(1))
    bob.put(stored(2))
    store.put(stored(3))  # made without keys: nobody's
    assert [s.id for s in alice.summaries()] == ["plan-00001"] and len(alice) == 1
    assert [s.id for s in bob.summaries()] == ["plan-00002"] and len(bob) == 1
    assert alice.get("plan-00002") is None and bob.get("plan-00001") is None
    assert alice.get("plan-00003") is None and bob.get("plan-00003") is None
    assert alice.get("plan-00001").owner == "a" * 64
    assert store.get("plan-00003").owner is None
    assert len(store) == 3


# ---- the bounds -----------------------------------------------------------------------


def test_a_plan_expires_after_the_ttl_and_leaves_nothing_behind(make_store, redis_url):
    store = make_store(ttl=1.0)
    store.put(stored(1, size=3000, owner="a" * 64))
    assert 0 < raw(redis_url).pttl("ocqs:plan:plan-00001") <= 1000  # Redis itself expires it
    assert store.get("plan-00001") is not None and len(store) == 1
    time.sleep(1.3)
    assert store.get("plan-00001") is None
    assert store.summaries() == [] and len(store) == 0 and len(store.view("a" * 64)) == 0
    db = raw(redis_url)
    assert int(db.get("ocqs:bytes")) == 0
    assert db.zcard("ocqs:order") == 0 and db.hlen("ocqs:size") == 0 and not db.exists("ocqs:plan:plan-00001")


def test_without_a_ttl_plans_do_not_expire(make_store, redis_url):
    store = make_store()
    store.put(stored(1))
    assert raw(redis_url).pttl("ocqs:plan:plan-00001") == -1  # a key with no expiry


def test_the_count_bound_keeps_the_newest(make_store, redis_url):
    store = make_store(capacity=5)
    for i in range(40):
        assert store.put(stored(i))
    assert [s.id for s in store.summaries()] == [f"plan-{i:05d}" for i in range(39, 34, -1)]
    assert len(store) == 5
    assert store.get("plan-00034") is None and store.get("plan-00035") is not None
    assert len(raw(redis_url).keys("ocqs:plan:*")) == 5  # dropped from Redis, not only from the answers


def test_the_byte_bound_keeps_the_newest_and_refuses_a_plan_over_it(make_store, redis_url):
    store = make_store(capacity=100, max_bytes=1000)
    for i in range(10):
        store.put(stored(i, size=300))
    assert [s.id for s in store.summaries()] == ["plan-00009", "plan-00008", "plan-00007"]
    assert not store.put(stored(99, size=1001))
    assert store.get("plan-00099") is None and len(store) == 3
    assert int(raw(redis_url).get("ocqs:bytes")) == sum(len(store.get(s.id).body) for s in store.summaries())


def test_a_store_of_capacity_zero_keeps_nothing(make_store):
    store = make_store(capacity=0)
    assert not store.put(stored(1))
    assert store.summaries() == [] and len(store) == 0


def test_two_clients_writing_at_once_keep_the_bounds_exact(make_store, redis_url):
    """Two replicas (two store objects) and four threads each: every script is atomic."""
    replicas = [make_store(capacity=37, max_bytes=60_000), make_store(capacity=37, max_bytes=60_000)]
    errors, start = [], threading.Barrier(8)

    def work(t):
        try:
            start.wait()
            for k in range(30):
                assert replicas[t % 2].put(stored(t * 30 + k, size=1500))
                replicas[(t + 1) % 2].summaries()
        except BaseException as exc:  # reported below, in the test's thread
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(t,)) for t in range(8)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(60)
    assert not errors, errors
    one, other = replicas
    assert len(one) == len(other) == len(one.summaries())
    kept = sum(len(one.get(s.id).body) for s in one.summaries())
    assert kept <= 60_000 and len(one) <= 37
    assert int(raw(redis_url).get("ocqs:bytes")) == kept
    assert len(raw(redis_url).keys("ocqs:plan:*")) == len(one)


# ---- replicas -------------------------------------------------------------------------


def test_a_plan_posted_to_one_replica_is_read_from_the_other(redis_url):
    raw(redis_url).flushdb()
    with running_service(**REPLICA, store_url=redis_url) as (one, _h1), \
            running_service(**REPLICA, store_url=redis_url) as (other, _h2):
        assert one != other
        posted = httpx.post(one + "/plan", json=PUMA_EXAMPLE, timeout=120, trust_env=False)
        assert posted.status_code == 200, posted.text[:2000]
        plan_id = posted.headers["X-Plan-Id"]
        read = httpx.get(other + f"/plans/{plan_id}", timeout=30, trust_env=False)
        assert read.status_code == 200
        assert read.content == posted.content
        assert_response_verified(read.json(), PUMA_EXAMPLE)
        listed = httpx.get(other + "/plans", timeout=30, trust_env=False).json()["plans"]
        assert [p["id"] for p in listed] == [plan_id]
        assert httpx.get(other + "/health", timeout=30, trust_env=False).json()["plans_stored"] == 1


def test_with_keys_a_replica_answers_a_plan_to_the_key_that_made_it_only(redis_url):
    raw(redis_url).flushdb()
    keys = "key-alice,key-bob"
    alice, bob = ({"Authorization": f"Bearer key-{who}"} for who in ("alice", "bob"))
    with running_service(**REPLICA, store_url=redis_url, api_keys=keys) as (one, _h1), \
            running_service(**REPLICA, store_url=redis_url, api_keys=keys) as (other, _h2):
        posted = httpx.post(one + "/plan", json=quick(), headers=alice, timeout=120, trust_env=False)
        assert posted.status_code == 200, posted.text[:2000]
        assert_response_verified(posted.json(), quick())
        plan_id = posted.headers["X-Plan-Id"]
        assert httpx.get(other + f"/plans/{plan_id}", headers=alice, timeout=30, trust_env=False).content == \
            posted.content
        assert httpx.get(other + f"/plans/{plan_id}", headers=bob, timeout=30, trust_env=False).status_code == 404
        assert httpx.get(other + "/plans", headers=bob, timeout=30, trust_env=False).json()["plans"] == []
        assert httpx.get(other + f"/plans/{plan_id}", timeout=30, trust_env=False).status_code == 401


def test_a_viewer_process_follows_the_plans_another_replica_makes(redis_url):
    """The viewer (real viser, in this process) of an app following the shared store shows a
    plan posted to a replica process it has never talked to."""
    raw(redis_url).flushdb()

    async def scenario():
        async with app_with_client(store_url=redis_url, viewer=True, viewer_port=free_port(), viewer_example=False,
                                   viewer_follow=True, viewer_follow_interval=0.2) as (app, _client):
            assert app.state.viewer is not None and app.state.follower is not None
            with running_service(**REPLICA, store_url=redis_url) as (replica, _h):
                posted = httpx.post(replica + "/plan", json=quick(), timeout=120, trust_env=False)
                assert posted.status_code == 200, posted.text[:2000]
                plan_id = posted.headers["X-Plan-Id"]
                deadline = time.monotonic() + 30
                while plan_id not in app.state.viewer.plan_ids():
                    assert time.monotonic() < deadline, "the viewer did not show the other replica's plan"
                    await asyncio.sleep(0.1)
            assert app.state.viewer.plan_ids()[0] == plan_id
            assert_response_verified(posted.json(), quick())

    asyncio.run(scenario())


# ---- settings -------------------------------------------------------------------------


def test_the_store_url_and_ttl_come_from_the_environment(redis_url, monkeypatch):
    monkeypatch.setenv("OCQS_STORE_URL", redis_url)
    monkeypatch.setenv("OCQS_STORE_TTL", "90")
    monkeypatch.setenv("OCQS_STORED_PLANS", "7")
    store = open_store(Settings())
    try:
        assert isinstance(store, RedisPlanStore)
        assert (store.url, store.ttl, store.capacity) == (redis_url, 90.0, 7)
    finally:
        store.close()
    monkeypatch.delenv("OCQS_STORE_TTL")
    monkeypatch.setenv("OCQS_PLAN_MAX_AGE", "3600")
    store = open_store(Settings())
    assert store.ttl == 3600.0  # without its own TTL, the plans' maximum age
    store.close()


def test_serve_refuses_a_redis_that_does_not_answer(monkeypatch, capsys):
    from server import serve

    monkeypatch.setenv("OCQS_STORE_URL", f"redis://:hunter2@127.0.0.1:{free_port()}/0")
    assert serve() == 2  # before anything binds
    err = capsys.readouterr().err
    assert "cannot open the plan store" in err and "cannot reach Redis" in err
    assert "hunter2" not in err  # the password is never printed


def test_a_redis_that_stops_answering_is_a_503_not_a_500(tmp_path):
    """A Redis of its own, stopped while the service runs: the routes that need it say 503."""
    if shutil.which(REDIS_SERVER) is None:
        pytest.skip(f"{REDIS_SERVER} is missing")
    port = free_port()
    proc = subprocess.Popen([REDIS_SERVER, "--port", str(port), "--bind", "127.0.0.1", "--save", "",
                             "--appendonly", "no"], stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 20
        while True:
            try:
                redis.Redis(port=port).ping()
                break
            except redis.ConnectionError:
                assert time.monotonic() < deadline, "redis-server did not start"
                time.sleep(0.05)
        with running_service(**REPLICA, store_url=f"redis://127.0.0.1:{port}/0") as (base, _h):
            proc.terminate()
            proc.wait(10)
            resp = httpx.get(base + "/plans", timeout=60, trust_env=False)
            assert resp.status_code == 503, resp.text
            assert "does not answer" in json.loads(resp.text)["detail"]
            assert httpx.get(base + "/health", timeout=60, trust_env=False).status_code == 503  # out of the pool
    finally:
        if proc.poll() is None:
            proc.terminate()
            proc.wait(10)



def test_a_robot_registered_on_one_replica_plans_on_the_other(redis_url):
    from tests.helpers.urdf import THREE_JOINT_LIMITS, THREE_JOINT_URDF, three_joint_request

    raw(redis_url).flushdb()
    spec = {"name": "tri-arm", "urdf": THREE_JOINT_URDF, "joint_limits": THREE_JOINT_LIMITS}
    body = {**three_joint_request("deg", sample_rate=0), "robot": "tri-arm"}
    with running_service(**REPLICA, store_url=redis_url) as (one, _h1), \
            running_service(**REPLICA, store_url=redis_url) as (other, _h2):
        assert httpx.post(one + "/robots", json=spec, timeout=60, trust_env=False).status_code == 201
        assert httpx.post(other + "/robots", json=spec, timeout=60, trust_env=False).status_code == 409  # taken
        shown = httpx.get(other + "/robots/tri-arm", timeout=60, trust_env=False)
        assert shown.status_code == 200 and shown.json()["joint_kinds"] == ["revolute", "continuous", "prismatic"]
        planned = httpx.post(other + "/plan", json=body, timeout=600, trust_env=False)
        assert planned.status_code == 200, planned.text[:2000]
        inline = {**body, "robot": {"urdf": THREE_JOINT_URDF, "joint_limits": THREE_JOINT_LIMITS}}
        assert_response_verified(planned.json(), inline)
        assert httpx.delete(one + "/robots/tri-arm", timeout=60, trust_env=False).status_code == 204
        assert httpx.get(other + "/robots/tri-arm", timeout=60, trust_env=False).status_code == 404  # at once
        assert httpx.post(other + "/plan", json=body, timeout=600, trust_env=False).status_code == 422
