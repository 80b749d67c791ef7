"""The plan store behind ``GET /plans`` and ``GET /plans/{id}`` (the viewer and the page read it).

One interface, :class:`PlanStore`, three backends chosen by ``OCQS_STORE_URL``
(:func:`open_store`):

- ``memory://``: the plans of this process, gone when it stops (tests);
- ``sqlite:///PATH`` (the default, ``sqlite:///plans.sqlite3``): one SQLite file, a relative
  ``PATH`` under ``OCQS_DATA_DIR`` (``sqlite:////abs/path`` for an absolute one). WAL mode, so a
  process killed mid-write leaves a database that opens with every committed plan, and several
  processes on one machine may share the file;
- ``redis://HOST:PORT/DB`` (``rediss://`` with TLS): one Redis database shared by every replica,
  plans expiring after ``OCQS_STORE_TTL`` seconds (:mod:`server.services.redis_store`).

All are bounded the same way: at most ``capacity`` plans (``OCQS_STORED_PLANS``), at most
``max_bytes`` of JSON (``OCQS_STORED_PLANS_BYTES``), none older than ``max_age`` seconds
(``OCQS_PLAN_MAX_AGE``); the oldest go first, and a plan larger than the whole byte bound is
not kept at all (it is still returned to the client that asked for it).

A plan may carry an ``owner`` (the hash of the API key that made it, see
:mod:`server.services.auth`); :meth:`PlanStore.view` gives the plans of one owner only, with
the same methods, and is what the routes get when the service has keys.
"""

from __future__ import annotations

import dataclasses
import sqlite3
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING
from urllib.parse import urlsplit

from ..schemas import PlanSummary

if TYPE_CHECKING:
    from ..config import Settings


@dataclass(frozen=True)
class StoredPlan:
    summary: PlanSummary
    body: bytes  # the response JSON exactly as POST /plan returned it
    owner: str | None = None  # the hash of the API key that made it; None: made without keys


class StoreConfigError(ValueError):
    """``OCQS_STORE_URL`` names a store this build cannot open."""


class StoreUnavailable(RuntimeError):
    """The store is configured but cannot answer now (its server is down): HTTP 503."""


_ANY = object()  # owner filter: every plan, whoever made it


class PlanStore:
    """The interface the routes use; ``owner`` filters (default: every plan)."""

    capacity: int

    def put(self, plan: StoredPlan) -> bool:
        """Keep ``plan`` (replacing one of the same id); False if it is not kept (too large, or
        the store keeps nothing)."""
        raise NotImplementedError

    def get(self, plan_id: str, owner=_ANY) -> StoredPlan | None:
        raise NotImplementedError

    def summaries(self, owner=_ANY) -> list[PlanSummary]:
        """Newest first."""
        raise NotImplementedError

    def count(self, owner=_ANY) -> int:
        raise NotImplementedError

    def __len__(self) -> int:
        return self.count()

    def close(self) -> None:
        pass

    def view(self, owner: str) -> OwnedPlans:
        """The plans of ``owner`` only (plans made without a key belong to nobody)."""
        return OwnedPlans(self, owner)


class OwnedPlans:
    """One owner's plans: the store's methods, filtered, and ``put`` marks the plan as theirs."""

    def __init__(self, store: PlanStore, owner: str):
        self.store = store
        self.owner = owner

    @property
    def capacity(self) -> int:
        return self.store.capacity

    def put(self, plan: StoredPlan) -> bool:
        return self.store.put(dataclasses.replace(plan, owner=self.owner))

    def get(self, plan_id: str) -> StoredPlan | None:
        return self.store.get(plan_id, owner=self.owner)

    def summaries(self) -> list[PlanSummary]:
        return self.store.summaries(owner=self.owner)

    def __len__(self) -> int:
        return self.store.count(owner=self.owner)


class MemoryPlanStore(PlanStore):
    def __init__(self, capacity: int, max_bytes: int, max_age: float = float("inf")):
        self.capacity = capacity
        self.max_bytes = max_bytes
        self.max_age = max_age
        self._plans: OrderedDict[str, StoredPlan] = OrderedDict()
        self._bytes = 0
        self._lock = threading.Lock()

    def put(self, plan: StoredPlan) -> bool:
        size = len(plan.body)
        if self.capacity == 0 or size > self.max_bytes:
            return False
        with self._lock:
            old = self._plans.pop(plan.summary.id, None)
            if old is not None:
                self._bytes -= len(old.body)
            self._plans[plan.summary.id] = plan
            self._bytes += size
            self._drop(time.time())
        return True

    def _drop(self, now: float) -> None:
        """The oldest plans while over a bound or past the age (under the lock)."""
        while self._plans:
            oldest = next(iter(self._plans.values()))
            if (len(self._plans) <= self.capacity and self._bytes <= self.max_bytes
                    and oldest.summary.created >= now - self.max_age):
                break
            self._plans.popitem(last=False)
            self._bytes -= len(oldest.body)

    def _current(self, owner) -> list[StoredPlan]:
        with self._lock:
            self._drop(time.time())
            return [p for p in self._plans.values() if owner is _ANY or p.owner == owner]

    def get(self, plan_id: str, owner=_ANY) -> StoredPlan | None:
        with self._lock:
            self._drop(time.time())
            plan = self._plans.get(plan_id)
        return plan if plan is not None and (owner is _ANY or plan.owner == owner) else None

    def summaries(self, owner=_ANY) -> list[PlanSummary]:
        return [p.summary for p in reversed(self._current(owner))]

    def count(self, owner=_ANY) -> int:
        return len(self._current(owner))


_SCHEMA = """
CREATE TABLE IF NOT EXISTS plans (
    seq          INTEGER PRIMARY KEY AUTOINCREMENT,  -- insertion order: newest is largest
    id           TEXT NOT NULL UNIQUE,
    created      REAL NOT NULL,                      -- Unix time
    owner        TEXT,                               -- sha256 of the API key, NULL without keys
    robot        TEXT,
    mode         TEXT NOT NULL,
    n_via_points INTEGER NOT NULL,
    total_time   REAL NOT NULL,
    ok           INTEGER NOT NULL,
    compute_ms   REAL NOT NULL,
    size         INTEGER NOT NULL,                   -- bytes of the JSON (the byte bound counts these)
    body         BLOB NOT NULL                       -- the JSON, as POST /plan returned it
);
CREATE INDEX IF NOT EXISTS plans_created ON plans (created);
CREATE INDEX IF NOT EXISTS plans_owner ON plans (owner, seq);
"""

_SUMMARY = "id, created, robot, mode, n_via_points, total_time, ok, compute_ms"


def _summary(row) -> PlanSummary:
    plan_id, created, robot, mode, n_via_points, total_time, ok, compute_ms = row
    return PlanSummary(id=plan_id, created=created, robot=robot, mode=mode, n_via_points=n_via_points,
                       total_time=total_time, ok=bool(ok), compute_ms=compute_ms)


class SQLitePlanStore(PlanStore):
    """Plans in one SQLite file (the stdlib ``sqlite3``), safe to use from many threads.

    One connection guarded by a lock: SQLite serialises writers anyway, and a plan is written
    once. The JSON is kept as it is, not compressed: the routes read and write the store on the
    event loop, and zlib would take most of the time (about 130 ms to halve a 10 MB plan of
    100000 samples, against some 60 ms for SQLite to write it whole). ``synchronous=NORMAL``
    in WAL mode: a commit is durable across a crash of the process (it is in the log); a power
    loss may lose the last commits, never the database.
    """

    def __init__(self, path: str | Path, capacity: int, max_bytes: int, max_age: float = float("inf")):
        self.path = Path(path)
        self.capacity = capacity
        self.max_bytes = max_bytes
        self.max_age = max_age
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._lock = threading.Lock()
        self._db = sqlite3.connect(self.path, timeout=30, check_same_thread=False, isolation_level=None)
        with self._lock:
            mode = self._db.execute("PRAGMA journal_mode=WAL").fetchone()[0]
            if mode.lower() != "wal":
                raise StoreConfigError(f"{self.path}: SQLite refused WAL mode ({mode}); is it on a network file system?")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(_SCHEMA)
            self._db.execute("BEGIN IMMEDIATE")
            self._drop(self._db)  # the bounds of this process over what an earlier one left
            self._db.execute("COMMIT")

    def _oldest_allowed(self) -> float:
        return time.time() - self.max_age if self.max_age != float("inf") else float("-inf")

    def put(self, plan: StoredPlan) -> bool:
        size = len(plan.body)
        if self.capacity == 0 or size > self.max_bytes:
            return False
        s = plan.summary
        with self._lock:
            db = self._db
            db.execute("BEGIN IMMEDIATE")
            try:
                db.execute("DELETE FROM plans WHERE id = ?", (s.id,))
                db.execute(f"INSERT INTO plans ({_SUMMARY}, owner, size, body) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                           (s.id, s.created, s.robot, s.mode, s.n_via_points, s.total_time, int(s.ok), s.compute_ms,
                            plan.owner, size, plan.body))
                self._drop(db)
                db.execute("COMMIT")
            except BaseException:
                db.execute("ROLLBACK")
                raise
        return True

    def _drop(self, db: sqlite3.Connection) -> None:
        """Past the age, over the count, over the bytes: the oldest go (inside the transaction)."""
        db.execute("DELETE FROM plans WHERE created < ?", (self._oldest_allowed(),))
        db.execute("DELETE FROM plans WHERE seq <= (SELECT seq FROM plans ORDER BY seq DESC LIMIT 1 OFFSET ?)",
                   (self.capacity,))
        db.execute("DELETE FROM plans WHERE seq <= (SELECT seq FROM (SELECT seq, SUM(size) OVER (ORDER BY seq DESC) "
                   "AS total FROM plans) WHERE total > ? ORDER BY seq DESC LIMIT 1)", (self.max_bytes,))

    def _where(self, owner) -> tuple[str, tuple]:
        if owner is _ANY:
            return "created >= ?", (self._oldest_allowed(),)
        return "created >= ? AND owner IS ?", (self._oldest_allowed(), owner)

    def get(self, plan_id: str, owner=_ANY) -> StoredPlan | None:
        where, args = self._where(owner)
        with self._lock:
            row = self._db.execute(f"SELECT {_SUMMARY}, owner, body FROM plans WHERE id = ? AND {where}",
                                   (plan_id, *args)).fetchone()
        if row is None:
            return None
        return StoredPlan(summary=_summary(row[:8]), body=bytes(row[9]), owner=row[8])

    def summaries(self, owner=_ANY) -> list[PlanSummary]:
        where, args = self._where(owner)
        with self._lock:
            rows = self._db.execute(f"SELECT {_SUMMARY} FROM plans WHERE {where} ORDER BY seq DESC LIMIT ?",
                                    (*args, self.capacity)).fetchall()
        return [_summary(r) for r in rows]

    def count(self, owner=_ANY) -> int:
        where, args = self._where(owner)
        with self._lock:
            return self._db.execute(f"SELECT COUNT(*) FROM plans WHERE {where}", args).fetchone()[0]

    def close(self) -> None:
        with self._lock:
            self._db.close()


def sqlite_path(url: str, data_dir: Path) -> Path:
    """The file of ``sqlite:///PATH``: a relative PATH under ``data_dir``."""
    rest = url[len("sqlite:///"):]
    if not rest:
        raise StoreConfigError(f"OCQS_STORE_URL={url!r} names no file: use sqlite:///FILE (under OCQS_DATA_DIR) "
                               "or sqlite:////absolute/path")
    path = Path(rest).expanduser()
    return path if path.is_absolute() else Path(data_dir).expanduser() / path


def redact_url(url: str) -> str:
    """``url`` with its password, if any, replaced by ``***`` (for logs and messages)."""
    parts = urlsplit(url)
    if not parts.password:
        return url
    netloc = f"{parts.username or ''}:***@{parts.hostname}" + (f":{parts.port}" if parts.port else "")
    return parts._replace(netloc=netloc).geturl()


def check_store_url(url: str) -> str:
    """``url`` if this build can open it; StoreConfigError saying why not."""
    if url == "memory://" or (url.startswith("sqlite:///") and len(url) > len("sqlite:///")):
        return url
    if url.startswith(("redis://", "rediss://")) and len(url.split("://", 1)[1].strip("/")) > 0:
        return url
    raise StoreConfigError(f"OCQS_STORE_URL={url!r}: not a store this service knows; "
                           "use sqlite:///FILE (under OCQS_DATA_DIR), sqlite:////absolute/path, "
                           "redis://HOST:PORT/DB or memory://")


def open_store(settings: Settings) -> PlanStore:
    """The store ``settings.store_url`` names, with the settings' bounds."""
    url = check_store_url(settings.store_url)
    bounds = (settings.stored_plans, settings.stored_plans_bytes, settings.plan_max_age)
    if url == "memory://":
        return MemoryPlanStore(*bounds)
    if url.startswith(("redis://", "rediss://")):
        from .redis_store import RedisPlanStore

        ttl = settings.store_ttl if settings.store_ttl is not None else settings.plan_max_age
        return RedisPlanStore(url, settings.stored_plans, settings.stored_plans_bytes, ttl)
    return SQLitePlanStore(sqlite_path(url, settings.data_dir), *bounds)


__all__ = ["MemoryPlanStore", "OwnedPlans", "PlanStore", "SQLitePlanStore", "StoreConfigError", "StoreUnavailable", "StoredPlan",
           "check_store_url", "open_store", "redact_url", "sqlite_path"]
