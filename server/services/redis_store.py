"""The plan store in Redis (``OCQS_STORE_URL=redis://HOST:PORT/DB``): shared by every replica.

The same :class:`~server.services.store.PlanStore` as the SQLite file, for replicas on several
machines: a plan one replica made is answered by every other. Bounded the same way, by count
(``OCQS_STORED_PLANS``) and bytes of JSON (``OCQS_STORED_PLANS_BYTES``), the oldest going
first; and plans expire after ``OCQS_STORE_TTL`` seconds (default ``OCQS_PLAN_MAX_AGE``):
Redis itself deletes a plan's key then (``PEXPIRE``), so memory is given back even when no
replica runs.

The keys, under a prefix (``ocqs:``):

- ``plan:{id}``: a hash: ``summary`` (the JSON of :class:`PlanSummary`), ``body`` (the
  response JSON as ``POST /plan`` returned it), ``owner``; it expires with the TTL;
- ``order`` and ``by-owner:{owner}``: sorted sets of ids scored by their insertion number
  (``seq``), newest largest: every plan, and each owner's (``-`` for plans made without keys);
- ``expires``: a sorted set of ids scored by their expiry (ms, the Redis server's clock, so
  that replicas with different clocks agree); ``size`` and ``owner``: hashes id -> bytes,
  owner; ``bytes``: the sum of the sizes.

Every write and every listing is one Lua script, atomic on the server: it first drops the
expired plans' index entries (their hash is already gone), then does its work, so two
replicas writing at once never leave the count or the byte sum wrong. One Redis (or a
primary with replicas), not Redis Cluster: the scripts touch keys they compute.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from contextlib import contextmanager

import redis

from ..schemas import PlanSummary
from .store import _ANY, PlanStore, StoreConfigError, StoredPlan, StoreUnavailable, redact_url

_NOBODY = "-"  # the owner tag of a plan made without keys (owners are hex sha256 digests)

_LIB = """
local p = ARGV[1]
local function now_ms()
  local t = redis.call('TIME')
  return tonumber(t[1]) * 1000 + math.floor(tonumber(t[2]) / 1000)
end
local function drop(id)
  local size = redis.call('HGET', p .. 'size', id)
  if size then redis.call('DECRBY', p .. 'bytes', size) end
  local owner = redis.call('HGET', p .. 'owner', id)
  if owner then redis.call('ZREM', p .. 'by-owner:' .. owner, id) end
  redis.call('HDEL', p .. 'size', id)
  redis.call('HDEL', p .. 'owner', id)
  redis.call('ZREM', p .. 'order', id)
  redis.call('ZREM', p .. 'expires', id)
  redis.call('DEL', p .. 'plan:' .. id)
end
local function sweep(now)
  for _, id in ipairs(redis.call('ZRANGEBYSCORE', p .. 'expires', '-inf', now)) do drop(id) end
end
local function index(owner)
  if owner == '' then return p .. 'order' end
  return p .. 'by-owner:' .. owner
end
"""

# ARGV: prefix, id, owner, summary, body, size, ttl_ms (0: none), capacity, max_bytes
_PUT = _LIB + """
local id, owner, size, ttl = ARGV[2], ARGV[3], tonumber(ARGV[6]), tonumber(ARGV[7])
local capacity, max_bytes = tonumber(ARGV[8]), tonumber(ARGV[9])
local now = now_ms()
sweep(now)
drop(id)
local seq = redis.call('INCR', p .. 'seq')
local key = p .. 'plan:' .. id
redis.call('HSET', key, 'summary', ARGV[4], 'body', ARGV[5], 'owner', owner)
if ttl > 0 then
  redis.call('PEXPIRE', key, ttl)
  redis.call('ZADD', p .. 'expires', now + ttl, id)
end
redis.call('ZADD', p .. 'order', seq, id)
redis.call('ZADD', p .. 'by-owner:' .. owner, seq, id)
redis.call('HSET', p .. 'size', id, size)
redis.call('HSET', p .. 'owner', id, owner)
redis.call('INCRBY', p .. 'bytes', size)
while redis.call('ZCARD', p .. 'order') > capacity or tonumber(redis.call('GET', p .. 'bytes')) > max_bytes do
  drop(redis.call('ZRANGE', p .. 'order', 0, 0)[1])
end
return 1
"""

# ARGV: prefix, owner ('' for every plan), limit; the summaries' JSON, newest first
_SUMMARIES = _LIB + """
sweep(now_ms())
local out = {}
for _, id in ipairs(redis.call('ZREVRANGE', index(ARGV[2]), 0, tonumber(ARGV[3]) - 1)) do
  local s = redis.call('HGET', p .. 'plan:' .. id, 'summary')
  if s then out[#out + 1] = s end
end
return out
"""

# ARGV: prefix, owner ('' for every plan)
_COUNT = _LIB + """
sweep(now_ms())
return redis.call('ZCARD', index(ARGV[2]))
"""


@contextmanager
def _reachable(url: str) -> Iterator[None]:
    """A Redis that stops answering (down, restarting, unreachable) is StoreUnavailable (503)."""
    try:
        yield
    except (redis.ConnectionError, redis.TimeoutError) as exc:
        raise StoreUnavailable(f"the plan store (Redis at {redact_url(url)}) does not answer: {exc}") from exc


def _tag(owner) -> str:
    return _NOBODY if owner is None else owner


class RedisPlanStore(PlanStore):
    """Plans in one Redis database; safe from many threads and many processes.

    ``ttl`` seconds (``inf``: none) counts from the put, by the Redis server's clock.
    """

    def __init__(self, url: str, capacity: int, max_bytes: int, ttl: float = float("inf"), prefix: str = "ocqs:"):
        self.url = url
        self.capacity = capacity
        self.max_bytes = max_bytes
        self.ttl = ttl
        self.prefix = prefix
        self._ttl_ms = 0 if math.isinf(ttl) else max(1, round(ttl * 1000))
        try:
            self._db = redis.Redis.from_url(url, socket_timeout=30, socket_connect_timeout=10,
                                            health_check_interval=30)
            self._db.ping()
        except (redis.RedisError, ValueError) as exc:
            raise StoreConfigError(f"cannot reach Redis at {redact_url(url)}: {exc}") from exc
        self._put = self._db.register_script(_PUT)
        self._summaries = self._db.register_script(_SUMMARIES)
        self._count = self._db.register_script(_COUNT)

    def put(self, plan: StoredPlan) -> bool:
        size = len(plan.body)
        if self.capacity == 0 or size > self.max_bytes:
            return False
        with _reachable(self.url):
            self._put(args=[self.prefix, plan.summary.id, _tag(plan.owner), plan.summary.model_dump_json(), plan.body,
                            size, self._ttl_ms, self.capacity, self.max_bytes])
        return True

    def get(self, plan_id: str, owner=_ANY) -> StoredPlan | None:
        with _reachable(self.url):
            summary, body, tag = self._db.hmget(self.prefix + "plan:" + plan_id, ["summary", "body", "owner"])
        if summary is None or body is None:
            return None
        stored_owner = None if tag is None or tag.decode() == _NOBODY else tag.decode()
        if owner is not _ANY and stored_owner != owner:
            return None
        return StoredPlan(summary=PlanSummary.model_validate_json(summary), body=bytes(body), owner=stored_owner)

    def summaries(self, owner=_ANY) -> list[PlanSummary]:
        with _reachable(self.url):
            rows = self._summaries(args=[self.prefix, "" if owner is _ANY else _tag(owner), max(self.capacity, 1)])
        return [PlanSummary.model_validate(json.loads(r)) for r in rows][: self.capacity]

    def count(self, owner=_ANY) -> int:
        with _reachable(self.url):
            return int(self._count(args=[self.prefix, "" if owner is _ANY else _tag(owner)]))

    def close(self) -> None:
        self._db.close()


__all__ = ["RedisPlanStore"]
