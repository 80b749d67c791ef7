"""Planning off the event loop: a bounded thread pool, a bounded wait for it, a time budget.

Why not a plain ``def`` route (the house habit for CPU-bound work): FastAPI's threadpool
has no per-call timeout and no bound on how many requests wait for it. Here

- at most ``workers`` plans compute at once (one thread each);
- a request waits for a free thread (FIFO, at most ``max_waiting`` requests and
  ``queue_timeout`` seconds; past either bound the client gets 503), so a burst of requests
  queues instead of failing;
- the time budget counts from the moment the plan starts computing, not from its arrival,
  so waiting in the queue never turns into a 503 of the budget;
- a plan past its budget is answered with 503; Python cannot stop a thread, so the
  computation runs on in its thread, and its thread is not handed to another request
  until it ends (the slot is released by the thread's completion, not by the timeout).
"""

from __future__ import annotations

import asyncio
import contextlib
import queue
import threading
import time
from collections.abc import Awaitable, Callable
from concurrent.futures import Future
from typing import TypeVar

from planner.plan import plan
from planner.wire import PlanRequest, PlanResponse, build_response

from ..schemas import PlanResult, PlanSummary
from .store import StoredPlan

T = TypeVar("T")


class PlanningTimeout(Exception):
    """The plan did not finish within the time budget (HTTP 503)."""


class ServerBusy(Exception):
    """No planning thread became free within the queue's bounds (HTTP 503)."""


class _Workers:
    """Daemon threads fed from a queue, like a ThreadPoolExecutor whose threads are daemons:
    a computation past its budget must not keep the process alive when the server stops."""

    def __init__(self, n: int, name: str):
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._threads = [threading.Thread(target=self._work, name=f"{name}-{i}", daemon=True) for i in range(n)]
        for t in self._threads:
            t.start()

    def submit(self, fn: Callable[..., T], *args) -> Future:
        fut: Future = Future()
        self._queue.put((fut, fn, args))
        return fut

    def _work(self) -> None:
        while (item := self._queue.get()) is not None:
            fut, fn, args = item
            if not fut.set_running_or_notify_cancel():
                continue
            try:
                fut.set_result(fn(*args))
            except BaseException as exc:  # handed to the waiting request, which maps it
                fut.set_exception(exc)

    def shutdown(self) -> None:
        for _ in self._threads:
            self._queue.put(None)


class ClientGone(Exception):
    """The client disconnected while its request waited for a thread: nothing to plan for."""


class PlanningPool:
    def __init__(self, workers: int, budget: float, max_waiting: int, queue_timeout: float):
        self.workers = workers
        self.budget = budget
        self.max_waiting = max_waiting
        self.queue_timeout = queue_timeout
        self.running = 0
        self.waiting = 0
        self._workers = _Workers(workers, "ocqs-plan")
        self._slots = asyncio.Semaphore(workers)

    async def run(self, fn: Callable[..., T], *args, gone: Callable[[], Awaitable[bool]] | None = None) -> T:
        """``fn(*args)`` in a planning thread; raises PlanningTimeout or ServerBusy (503).

        ``gone()`` is asked once a thread is free: a client that gave up while waiting
        (ClientGone) does not cost a plan.
        """
        if self._slots.locked() and self.waiting >= self.max_waiting:
            raise ServerBusy(f"{self.waiting} requests are already waiting for a planning thread; retry later")
        self.waiting += 1
        try:
            await asyncio.wait_for(self._slots.acquire(), self.queue_timeout)
        except asyncio.TimeoutError:
            raise ServerBusy(f"no planning thread became free within {self.queue_timeout:g} s; retry later") from None
        finally:
            self.waiting -= 1
        loop = asyncio.get_running_loop()
        try:
            if gone is not None and await gone():
                raise ClientGone()
            cfut = self._workers.submit(fn, *args)
        except BaseException:
            self._slots.release()
            raise
        self.running += 1
        cfut.add_done_callback(lambda _f: self._call_soon(loop, self._finished))
        fut = asyncio.wrap_future(cfut)
        # Retrieve the outcome even when nobody awaits it any more (timed out, client gone),
        # so that asyncio does not log "exception was never retrieved".
        fut.add_done_callback(lambda f: f.cancelled() or f.exception())
        done, _ = await asyncio.wait({fut}, timeout=self.budget)
        if not done:
            raise PlanningTimeout(f"planning took longer than the time budget of {self.budget:g} s")
        return fut.result()

    def _finished(self) -> None:
        self.running -= 1
        self._slots.release()

    @staticmethod
    def _call_soon(loop: asyncio.AbstractEventLoop, cb: Callable[[], None]) -> None:
        with contextlib.suppress(RuntimeError):  # the loop has closed (shutdown): nobody waits any more
            loop.call_soon_threadsafe(cb)

    def shutdown(self) -> None:
        """Let the threads end after their current plan; nothing waits for them."""
        self._workers.shutdown()


def compute_plan(req: PlanRequest, plan_id: str, max_samples: int) -> StoredPlan:
    """Plan, verify and serialise one request (runs in a planning thread).

    The steps of :func:`planner.wire.plan_request`, split so that the JSON is made here,
    off the event loop (``build_response`` refuses a response over ``max_samples``).
    """
    result = plan(req.to_problem())
    resp = build_response(req, result, max_samples)
    out = PlanResult.model_construct(id=plan_id, **{k: getattr(resp, k) for k in PlanResponse.model_fields})
    summary = PlanSummary(id=plan_id, created=time.time(), robot=_robot_of(req), mode=resp.mode,
                          n_via_points=len(req.via_points), total_time=resp.total_time,
                          ok=resp.report.checks.ok, compute_ms=resp.report.compute_ms)
    return StoredPlan(summary=summary, body=out.model_dump_json().encode())


def _robot_of(req: PlanRequest) -> str | None:
    """What a kept plan names as its robot: the name the request gave, or the key of a robot
    given by its URDF (the registry answers it: see server.services.robots)."""
    return req.robot if isinstance(req.robot, str) or req.robot is None else req.robot_key


__all__ = ["ClientGone", "PlanningPool", "PlanningTimeout", "ServerBusy", "compute_plan"]
