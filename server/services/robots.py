"""Registered robots: ``POST /robots`` keeps a URDF robot under a name, per API key.

A registered robot is its specification as the request gave it (URDF text, planned joints,
MoveIt's joint limits, a description), kept in SQLite under the data directory
(``OCQS_DATA_DIR/robots.sqlite3``, WAL mode) so that it survives a restart, in the plan
store's Redis when there is one (every replica sees the same robots), or in memory when the
plan store is in memory (``memory://``). Every name is per owner (the key id of
:mod:`server.services.auth`; one shared owner without keys): one key never sees another's.

The planner asks this registry through a resolver (:func:`planner.robots.add_resolver`)
for a name it does not know: the owner is the one of the request being validated
(:data:`CURRENT_OWNER`, set by the key middleware). A plan refers to its robot by the
robot's content key (``urdf:...``): the registry answers those too, for every owner (the key
hashes the URDF text and options, and a request cannot name a key), and remembers the
robots given inline in requests (a bounded number) so that a kept plan can still be shown
after a restart.
"""

from __future__ import annotations

import contextvars
import json
import re
import sqlite3
import threading
import time
from pathlib import Path

from planner.robots import RobotInfo, builtin_names, robot_from_urdf

CURRENT_OWNER: contextvars.ContextVar[str | None] = contextvars.ContextVar("ocqs_owner", default=None)
OPEN = ""  # the owner of everything when the service has no keys
NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_.-]{0,63}$")
MAX_ROBOTS_PER_OWNER = 100
MAX_REMEMBERED = 256  # inline robots kept for their plans' pages


class RobotRegistry:
    """Registered robots (SQLite at ``path``, or in memory when ``path`` is None)."""

    def __init__(self, path: Path | None):
        self._lock = threading.Lock()
        self._cache: dict[tuple[str, str], RobotInfo] = {}
        self._path = path
        if path is None:
            self._db = sqlite3.connect(":memory:", check_same_thread=False)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._db = sqlite3.connect(str(path), check_same_thread=False, timeout=10.0)
            self._db.execute("PRAGMA journal_mode=WAL")
        with self._db:
            self._db.execute("CREATE TABLE IF NOT EXISTS robots (owner TEXT NOT NULL, name TEXT NOT NULL, "
                             "key TEXT NOT NULL, spec TEXT NOT NULL, created REAL NOT NULL, PRIMARY KEY (owner, name))")
            self._db.execute("CREATE TABLE IF NOT EXISTS inline (key TEXT PRIMARY KEY, spec TEXT NOT NULL, "
                             "used REAL NOT NULL)")

    # --- the routes' side -------------------------------------------------------------

    @staticmethod
    def check_name(name: str) -> str | None:
        """Why ``name`` cannot be registered, or None."""
        if not NAME.match(name):
            return ("a robot's name is 1 to 64 letters, digits, '_', '.' or '-', starting with a letter; got "
                    f"{name[:80]!r}")
        if name in builtin_names():
            return f"{name!r} is a built-in robot"
        return None

    def add(self, owner: str | None, name: str, spec: dict) -> RobotInfo:
        """Register ``spec`` (parsed first: an invalid URDF raises InvalidProblem) under ``name``."""
        info = _info(name, spec)
        owner = owner or OPEN
        with self._lock, self._db:
            (count,) = self._db.execute("SELECT COUNT(*) FROM robots WHERE owner = ?", (owner,)).fetchone()
            if count >= MAX_ROBOTS_PER_OWNER:
                raise RegistryFull(f"at most {MAX_ROBOTS_PER_OWNER} robots per key; delete one first")
            try:
                self._db.execute("INSERT INTO robots VALUES (?, ?, ?, ?, ?)",
                                 (owner, name, info.key, json.dumps(spec), time.time()))
            except sqlite3.IntegrityError:
                raise NameTaken(f"a robot named {name!r} is registered already; DELETE /robots/{name} first") from None
            self._cache[(owner, name)] = info
        return info

    def get(self, owner: str | None, name: str) -> RobotInfo | None:
        owner = owner or OPEN
        with self._lock:
            hit = self._cache.get((owner, name))
            if hit is not None:
                return hit
            row = self._db.execute("SELECT spec FROM robots WHERE owner = ? AND name = ?", (owner, name)).fetchone()
        if row is None:
            return None
        info = _info(name, json.loads(row[0]))
        with self._lock:
            self._cache[(owner, name)] = info
        return info

    def names(self, owner: str | None) -> list[str]:
        with self._lock:
            rows = self._db.execute("SELECT name FROM robots WHERE owner = ? ORDER BY name", (owner or OPEN,))
            return [r[0] for r in rows.fetchall()]

    def delete(self, owner: str | None, name: str) -> bool:
        owner = owner or OPEN
        with self._lock, self._db:
            cur = self._db.execute("DELETE FROM robots WHERE owner = ? AND name = ?", (owner, name))
            self._cache.pop((owner, name), None)
            return cur.rowcount > 0

    # --- the planner's side -----------------------------------------------------------

    def remember(self, info: RobotInfo, spec: dict) -> None:
        """Keep an inline robot's specification under its key (for its plans' pages)."""
        with self._lock, self._db:
            self._db.execute("INSERT INTO inline VALUES (?, ?, ?) ON CONFLICT(key) DO UPDATE SET used = excluded.used",
                             (info.key, json.dumps(spec), time.time()))
            self._db.execute("DELETE FROM inline WHERE key NOT IN (SELECT key FROM inline ORDER BY used DESC "
                             "LIMIT ?)", (MAX_REMEMBERED,))

    def by_key(self, key: str) -> RobotInfo | None:
        with self._lock:
            row = self._db.execute("SELECT name, spec FROM robots WHERE key = ? LIMIT 1", (key,)).fetchone()
            if row is None:
                inline = self._db.execute("SELECT spec FROM inline WHERE key = ?", (key,)).fetchone()
                row = None if inline is None else (None, inline[0])
        if row is None:
            return None
        spec = json.loads(row[1])
        return _info(row[0] or spec.get("name"), spec)

    def resolve(self, name: str) -> RobotInfo | None:
        """The planner's resolver: a content key for anyone, a name for the current owner."""
        if name.startswith("urdf:"):
            return self.by_key(name)
        return self.get(CURRENT_OWNER.get(), name)

    def close(self) -> None:
        with self._lock:
            self._db.close()


class NameTaken(Exception):
    """A robot of that name is registered already (409)."""


class RegistryFull(Exception):
    """The owner has registered as many robots as allowed (409)."""


def _info(name: str | None, spec: dict) -> RobotInfo:
    return robot_from_urdf(spec["urdf"], name, spec.get("joints"), spec.get("joint_limits"),
                           spec.get("description") or "")


class RedisRobotRegistry(RobotRegistry):
    """The same registry in the Redis of the plan store (``OCQS_STORE_URL=redis://...``), so
    that every replica sees the same robots: a hash per owner (name -> specification), one
    key per robot's content key (for the plans' pages), inline robots expiring after 30 days.
    Nothing is cached here but the parsed robots, by content key (planner.robots' cache): a
    robot deleted through one replica is gone for the others at once."""

    INLINE_TTL = 30 * 24 * 3600

    def __init__(self, url: str, prefix: str = "ocqs:"):
        import redis

        from .store import StoreConfigError

        self._redis = redis
        self.url, self.prefix = url, prefix
        try:
            self._db = redis.Redis.from_url(url, socket_timeout=30, socket_connect_timeout=10)
            self._db.ping()
        except (redis.RedisError, ValueError) as exc:
            from .store import redact_url

            raise StoreConfigError(f"cannot reach Redis at {redact_url(url)}: {exc}") from exc

    def _owner_key(self, owner: str | None) -> str:
        return f"{self.prefix}robots:{owner or OPEN}"

    def _call(self, fn, *args):
        from .redis_store import _reachable

        with _reachable(self.url):
            return fn(*args)

    def add(self, owner: str | None, name: str, spec: dict) -> RobotInfo:
        info = _info(name, spec)
        key = self._owner_key(owner)
        if self._call(self._db.hlen, key) >= MAX_ROBOTS_PER_OWNER:
            raise RegistryFull(f"at most {MAX_ROBOTS_PER_OWNER} robots per key; delete one first")
        if not self._call(self._db.hsetnx, key, name, json.dumps({**spec, "key": info.key})):
            raise NameTaken(f"a robot named {name!r} is registered already; DELETE /robots/{name} first")
        self._call(self._db.set, f"{self.prefix}robotkey:{info.key}", json.dumps({**spec, "name": name}))
        return info

    def get(self, owner: str | None, name: str) -> RobotInfo | None:
        raw = self._call(self._db.hget, self._owner_key(owner), name)
        if raw is None:
            return None
        spec = json.loads(raw)
        spec.pop("key", None)
        return _info(name, spec)

    def names(self, owner: str | None) -> list[str]:
        return sorted(x.decode() for x in self._call(self._db.hkeys, self._owner_key(owner)))

    def delete(self, owner: str | None, name: str) -> bool:
        return bool(self._call(self._db.hdel, self._owner_key(owner), name))

    def remember(self, info: RobotInfo, spec: dict) -> None:
        self._call(self._db.set, f"{self.prefix}robotkey:{info.key}", json.dumps(spec), self.INLINE_TTL)

    def by_key(self, key: str) -> RobotInfo | None:
        raw = self._call(self._db.get, f"{self.prefix}robotkey:{key}")
        if raw is None:
            return None
        spec = json.loads(raw)
        return _info(spec.pop("name", None) or spec.get("name"), spec)

    def close(self) -> None:
        self._db.close()


def open_registry(settings) -> RobotRegistry:
    """In memory with a ``memory://`` plan store, in the same Redis with a Redis one (shared by
    the replicas), else SQLite in the data directory."""
    url = str(settings.store_url)
    if url.startswith("memory:"):
        return RobotRegistry(None)
    if url.startswith(("redis://", "rediss://")):
        return RedisRobotRegistry(url)
    return RobotRegistry(Path(settings.data_dir) / "robots.sqlite3")
