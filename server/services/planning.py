"""Planning off the event loop: a bounded pool of workers, a bounded wait for it, a time budget.

Why not a plain ``def`` route (the house habit for CPU-bound work): FastAPI's threadpool
has no per-call timeout and no bound on how many requests wait for it. Here

- at most ``workers`` plans compute at once (one worker each);
- a request waits for a free worker (FIFO, at most ``max_waiting`` requests and
  ``queue_timeout`` seconds; past either bound the client gets 503), so a burst of requests
  queues instead of failing;
- the time budget counts from the moment the plan starts computing, not from its arrival,
  so waiting in the queue never turns into a 503 of the budget;
- a plan past its budget is answered with 503, and so is a request whose coroutine is
  cancelled (the server stopping); its worker's slot is handed to another request only
  once the worker is free again.

The workers are of one of two kinds (``OCQS_PLANNING_POOL``):

- ``processes`` (:class:`_Processes`): one child process per worker, so the plans compute on
  every core (threads share one interpreter lock). A plan past its budget is stopped: its
  process is killed and replaced by a warm one. A process that dies while planning (a crash,
  the kernel's OOM killer) is a 503 for its request and is replaced the same way. The
  request goes to the child pickled, with the robot validation resolved (a registered or
  URDF robot is made known to the child under its key); the child returns what the thread
  path returns (:func:`answer_plan`'s ``Answer``: the plan's JSON, and its gzip for a client
  that accepts it, so that the main process compresses nothing), errors included, and the
  plan is stored by the main process.
- ``threads`` (:class:`_Threads`): daemon threads of the main process. Python cannot stop a
  thread, so a plan past its budget runs on in its thread, and the thread is not handed to
  another request until it ends.

Both warm up when the pool starts (the imports, the planner's compiled kernels, Pinocchio's
PUMA model), not on the first request.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import multiprocessing
import os
import queue
import signal
import threading
import time
import traceback
import zlib
from collections.abc import Awaitable, Callable
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Literal, TypeVar

from planner.plan import plan
from planner.wire import PlanRequest, PlanResponse, build_response

from ..schemas import PlanResult, PlanSummary
from .store import StoredPlan

T = TypeVar("T")
PoolKind = Literal["processes", "threads"]
log = logging.getLogger("ocqs.server")


class PlanningTimeout(Exception):
    """The plan did not finish within the time budget (HTTP 503)."""


class ServerBusy(Exception):
    """No planning worker became free within the queue's bounds (HTTP 503)."""


class WorkerLost(Exception):
    """The planning process ended while it computed the plan (HTTP 503; it is replaced)."""


class ClientGone(Exception):
    """The client disconnected while its request waited for a worker: nothing to plan for."""


# ---- the warm-up ----------------------------------------------------------------------

_warm = False  # this process has warmed up (a child forked from the forkserver inherits it)


def warm_up() -> None:
    """Plan small problems once, C1 and C2, and the report's case with its dynamics: the first
    plan of a process loads the compiled kernels (the ahead-of-time module, or numba's cache
    when it is not built) and Pinocchio's model."""
    from planner import Limits, Problem
    from planner.wire import PUMA_EXAMPLE

    global _warm
    try:
        for continuity in ("C1", "C2"):
            plan(Problem([[0.0], [1.0], [0.5]], Limits([1.0], [1.0], [1.0], [-2.0], [2.0]), continuity=continuity))
        req = PlanRequest.model_validate({**PUMA_EXAMPLE, "sample_rate": 10})
        compute_plan(req, "warm-up", 100_000)
        _warm = True
    except Exception:  # never stop the server for this
        log.exception("warm-up plan failed")


# ---- threads --------------------------------------------------------------------------


class _Threads:
    """Daemon threads fed from a queue, like a ThreadPoolExecutor whose threads are daemons:
    a computation past its budget must not keep the process alive when the server stops."""

    kind = "threads"

    def __init__(self, n: int, name: str):
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._threads = [threading.Thread(target=self._work, name=f"{name}-{i}", daemon=True) for i in range(n)]
        for t in self._threads:
            t.start()

    def start(self) -> None:
        """Load the compiled kernels in this process (the threads share them)."""
        warm_up()

    def submit(self, fn: Callable[..., T], args: tuple, on_free: Callable[[], None]) -> Future:
        fut: Future = Future()
        self._queue.put((fut, fn, args, on_free))
        return fut

    def stop(self, fut: Future) -> None:
        """A plan not started yet never starts; a thread cannot be stopped: a plan that has
        started runs on, its slot taken until it ends."""
        fut.cancel()

    def pids(self) -> list[int]:
        return []

    def _work(self) -> None:
        while (item := self._queue.get()) is not None:
            fut, fn, args, on_free = item
            try:
                if fut.set_running_or_notify_cancel():
                    try:
                        fut.set_result(fn(*args))
                    except BaseException as exc:  # handed to the waiting request, which maps it
                        fut.set_exception(exc)
            finally:
                on_free()

    def shutdown(self) -> None:
        for _ in self._threads:
            self._queue.put(None)


# ---- processes ------------------------------------------------------------------------

STARTUP_TIMEOUT = 120.0  # seconds a new planning process may take to import and warm up


class _RemoteTraceback(Exception):
    """The traceback of an exception raised in a planning process (its ``__cause__``, for the log)."""

    def __init__(self, tb: str):
        super().__init__(tb)

    def __str__(self) -> str:
        return self.args[0]


def _context():
    """forkserver where the platform has it: the children fork from a small server process
    that has imported and warmed the planner (:mod:`server.services.warm`), so a replacement
    is ready in milliseconds, and they inherit none of the service's threads; else spawn."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("forkserver")
        ctx.set_forkserver_preload(["server.services.warm"])
        _start_forkserver()
        return ctx
    return multiprocessing.get_context("spawn")


def _start_forkserver() -> None:
    """Start the forkserver so that it imports this service's own packages. It is a `python
    -c` started in the working directory, which Python puts first on its path (and Python
    3.11's forkserver ignores the parent's path): run from a folder holding another copy of
    the source (a Docker image's WORKDIR with the copied source), the planning processes
    imported that copy, not the installed package and its compiled kernels. Unless the
    working directory is where these packages come from, the forkserver starts with
    PYTHONSAFEPATH=1 (no working directory on its path), so it finds them where this process
    did: the installed package, an editable install's finder or PYTHONPATH."""
    from multiprocessing import forkserver

    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    if os.path.realpath(os.getcwd()) == os.path.realpath(root) or os.environ.get("PYTHONSAFEPATH"):
        forkserver.ensure_running()
        return
    os.environ["PYTHONSAFEPATH"] = "1"  # the forkserver inherits the environment as it starts
    try:
        forkserver.ensure_running()
    finally:
        del os.environ["PYTHONSAFEPATH"]


def _know_robots(args: tuple) -> None:
    """A request's robot as its validation resolved it in the main process (a registered
    name, a URDF), made known here under its key: the planner's dynamics ask for it by key."""
    from planner.robots import register

    for a in args:
        if isinstance(a, PlanRequest):
            info = a.robot_info
            if info is not None and not info.builtin:
                register(info)


def _child(conn) -> None:
    """A planning process: warm up, say so, then run what the parent sends until it sends
    None or goes away; every outcome goes back, an exception with its traceback."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the server, and the server stops us
    if not _warm:
        warm_up()
    conn.send(os.getpid())
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):  # the server is gone
            return
        if job is None:
            return
        fn, args = job
        try:
            _know_robots(args)
            reply = (True, fn(*args), None)
        except BaseException as exc:
            reply = (False, exc, traceback.format_exc())
        try:
            conn.send(reply)
        except Exception as exc:  # an outcome that does not pickle: a bug, answered as one
            conn.send((False, RuntimeError(f"a planning process could not return its outcome: {exc!r}"),
                       traceback.format_exc()))


class _Worker:
    """One planning process and the thread of the server that feeds it and waits on its pipe."""

    def __init__(self, pool: _Processes, index: int):
        self._pool = pool
        self.index = index
        self.proc = None
        self.conn = None
        self.current: Future | None = None  # the job it computes (under the pool's lock)
        self.stopped = False  # the current job's process was killed on purpose
        self.ready = threading.Event()
        self.thread = threading.Thread(target=self._run, name=f"{pool.name}-{index}", daemon=True)

    def _spawn(self) -> None:
        """A new warm process; retried while it fails (a fork may fail for a while under
        memory pressure), the slot staying taken meanwhile."""
        ctx, delay = self._pool.ctx, 0.2
        while not self._pool.closing:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_child, args=(child,), name=f"{self._pool.name}-{self.index}", daemon=True)
            try:
                proc.start()
                child.close()
                if not parent.poll(STARTUP_TIMEOUT):
                    raise TimeoutError(f"not ready within {STARTUP_TIMEOUT:g} s")
                parent.recv()
            except Exception:
                log.exception("a planning process did not start; retrying in %g s", delay)
                with contextlib.suppress(Exception):
                    proc.kill()
                    proc.join(5)
                parent.close()
                time.sleep(delay)
                delay = min(5.0, 2 * delay)
                continue
            with self._pool.lock:
                self.proc, self.conn = proc, parent
            return

    def _run(self) -> None:
        self._spawn()
        self.ready.set()
        while (item := self._pool.jobs.get()) is not None:
            fut, fn, args, on_free = item
            try:
                self._compute(fut, fn, args)
            finally:
                on_free()
        self._end()

    def _compute(self, fut: Future, fn: Callable, args: tuple) -> None:
        with self._pool.lock:  # with stop(): a job is either cancelled before it starts, or killable
            if not fut.set_running_or_notify_cancel():
                return
            if self.conn is None:  # the service is stopping
                fut.set_exception(ServerBusy("the service is stopping"))
                return
            self.current, self.stopped = fut, False
        reply = None
        try:
            self.conn.send((fn, args))
            reply = self.conn.recv()
        except (EOFError, OSError):  # the process ended: killed for its budget, or it crashed
            pass
        except Exception as exc:  # the job or its outcome would not pickle (a bug); the process is fine
            reply = (False, exc, None)
        with self._pool.lock:
            self.current = None
            stopped = self.stopped
        if reply is not None:
            ok, value, tb = reply
            if ok:
                fut.set_result(value)
            else:
                if tb and value.__cause__ is None:
                    value.__cause__ = _RemoteTraceback(tb)
                fut.set_exception(value)
        if reply is None or stopped:
            self.proc.join(5)
            code = self.proc.exitcode
            if reply is None:
                if not stopped:
                    log.error("planning process %s ended (exit code %s) while planning; replacing it",
                              self.proc.pid, code)
                fut.set_exception(PlanningTimeout("the plan was stopped") if stopped else
                                  WorkerLost(f"the planning process ended while computing this plan (exit code "
                                             f"{code}); it is replaced: retry"))
            self._replace()

    def stop(self, fut: Future) -> bool:
        """Kill the process if it computes ``fut`` (the caller holds the pool's lock)."""
        if self.current is not fut or self.proc is None:
            return False
        self.stopped = True
        with contextlib.suppress(Exception):
            self.proc.kill()
        return True

    def _replace(self) -> None:
        with self._pool.lock:
            proc, conn, self.proc, self.conn = self.proc, self.conn, None, None
        with contextlib.suppress(Exception):
            proc.kill()
        proc.join(5)
        conn.close()
        self._spawn()

    def _end(self) -> None:
        with self._pool.lock:
            proc, conn, self.proc, self.conn = self.proc, self.conn, None, None
        if proc is not None:
            with contextlib.suppress(Exception):
                proc.kill()
            proc.join(5)
            conn.close()

    def pid(self) -> int | None:
        proc = self.proc
        return None if proc is None else proc.pid


class _Processes:
    """Planning processes, each fed by a thread of the server; a plan past its budget is stopped
    by killing its process, which is then replaced."""

    kind = "processes"

    def __init__(self, n: int, name: str):
        self.name = name
        self.ctx = _context()
        self.jobs: queue.SimpleQueue = queue.SimpleQueue()
        self.lock = threading.Lock()
        self.closing = False
        self.workers = [_Worker(self, i) for i in range(n)]
        for w in self.workers:
            w.thread.start()

    def start(self, timeout: float = STARTUP_TIMEOUT) -> None:
        """Wait until every process has warmed up (bounded: a slow one is logged, not waited for)."""
        deadline = time.monotonic() + timeout
        for w in self.workers:
            if not w.ready.wait(max(0.0, deadline - time.monotonic())):
                log.warning("planning process %d not ready after %g s; serving without waiting for it", w.index,
                            timeout)

    def submit(self, fn: Callable[..., T], args: tuple, on_free: Callable[[], None]) -> Future:
        fut: Future = Future()
        self.jobs.put((fut, fn, args, on_free))
        return fut

    def stop(self, fut: Future) -> None:
        with self.lock:
            if fut.cancel():  # not started yet: it never will
                return
            for w in self.workers:
                if w.stop(fut):
                    return

    def pids(self) -> list[int]:
        """The planning processes' ids (a replaced one has a new id)."""
        return [p for p in (w.pid() for w in self.workers) if p is not None]

    def shutdown(self) -> None:
        """Stop every process at once: a plan still computing has nobody left to answer."""
        self.closing = True
        for _ in self.workers:
            self.jobs.put(None)
        with self.lock:
            for w in self.workers:
                if w.proc is not None:
                    w.stopped = True
                    with contextlib.suppress(Exception):
                        w.proc.kill()


# ---- the pool the routes use ------------------------------------------------------------


class PlanningPool:
    def __init__(self, workers: int, budget: float, max_waiting: int, queue_timeout: float,
                 kind: PoolKind = "threads"):
        self.workers = workers
        self.budget = budget
        self.max_waiting = max_waiting
        self.queue_timeout = queue_timeout
        self.kind = kind
        self.running = 0
        self.waiting = 0
        self._workers = _Processes(workers, "ocqs-plan") if kind == "processes" else _Threads(workers, "ocqs-plan")
        self._slots = asyncio.Semaphore(workers)

    def start(self) -> None:
        """Warm the workers up (blocks: call it in a thread): the imports, the compiled kernels."""
        self._workers.start()

    async def run(self, fn: Callable[..., T], *args, gone: Callable[[], Awaitable[bool]] | None = None) -> T:
        """``fn(*args)`` in a planning worker; raises PlanningTimeout, ServerBusy or WorkerLost (503).

        ``gone()`` is asked once a worker is free: a client that gave up while waiting
        (ClientGone) does not cost a plan. With processes, ``fn`` and ``args`` are pickled.
        """
        if self._slots.locked() and self.waiting >= self.max_waiting:
            raise ServerBusy(f"{self.waiting} requests are already waiting for a planning worker; retry later")
        self.waiting += 1
        try:
            await asyncio.wait_for(self._slots.acquire(), self.queue_timeout)
        except asyncio.TimeoutError:
            raise ServerBusy(f"no planning worker became free within {self.queue_timeout:g} s; retry later") from None
        finally:
            self.waiting -= 1
        loop = asyncio.get_running_loop()
        try:
            if gone is not None and await gone():
                raise ClientGone()
            # The slot is given back when the worker is free for another plan (with processes:
            # a killed one replaced), which may be long after this request has its answer.
            cfut = self._workers.submit(fn, args, lambda: self._call_soon(loop, self._finished))
        except BaseException:
            self._slots.release()
            raise
        self.running += 1
        fut = asyncio.wrap_future(cfut)
        # Retrieve the outcome even when nobody awaits it any more (timed out, client gone),
        # so that asyncio does not log "exception was never retrieved".
        fut.add_done_callback(lambda f: f.cancelled() or f.exception())
        try:
            done, _ = await asyncio.wait({fut}, timeout=self.budget)
        except asyncio.CancelledError:  # nobody waits for this plan any more (the server stops)
            self._workers.stop(cfut)
            raise
        if not done:
            self._workers.stop(cfut)
            raise PlanningTimeout(f"planning took longer than the time budget of {self.budget:g} s")
        return fut.result()

    def pids(self) -> list[int]:
        """The planning processes' ids (none with threads)."""
        return self._workers.pids()

    def _finished(self) -> None:
        self.running -= 1
        self._slots.release()

    @staticmethod
    def _call_soon(loop: asyncio.AbstractEventLoop, cb: Callable[[], None]) -> None:
        with contextlib.suppress(RuntimeError):  # the loop has closed (shutdown): nobody waits any more
            loop.call_soon_threadsafe(cb)

    def shutdown(self) -> None:
        """Threads end after their current plan, processes at once; nothing waits for them."""
        self._workers.shutdown()


# The level of every gzipped response (server.main's GZipMiddleware and the planning workers'):
# a plan's JSON (1.3 MB for the report's case at 100 Hz) shrinks 3.2 x in 6.5 ms, where level 9
# takes 7 x longer for 8 % less.
GZIP_LEVEL = 1


def gzipped(body: bytes) -> bytes:
    """``body`` gzipped as Starlette's GZipMiddleware writes a whole body (the same bytes)."""
    z = zlib.compressobj(GZIP_LEVEL, zlib.DEFLATED, 16 + zlib.MAX_WBITS)
    return z.compress(body) + z.flush()


@dataclass(frozen=True)
class Answer:
    """A plan as ``POST /plan`` answers it: the kept plan, and its body gzipped when the
    client accepts gzip and the body reaches the minimum size (None otherwise)."""

    stored: StoredPlan
    gzip: bytes | None


def answer_plan(req: PlanRequest, plan_id: str, max_samples: int, gzip_min_bytes: int) -> Answer:
    """:func:`compute_plan`, and its body gzipped in the same worker when it has at least
    ``gzip_min_bytes`` (0: never). In a planning process the compression then runs on the
    process's core, not in the main process, which serves every request."""
    stored = compute_plan(req, plan_id, max_samples)
    big = 0 < gzip_min_bytes <= len(stored.body)
    return Answer(stored, gzipped(stored.body) if big else None)


def compute_plan(req: PlanRequest, plan_id: str, max_samples: int) -> StoredPlan:
    """Plan, verify and serialise one request (runs in a planning worker).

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


__all__ = ["GZIP_LEVEL", "Answer", "ClientGone", "PlanningPool", "PlanningTimeout", "ServerBusy", "WorkerLost",
           "answer_plan", "compute_plan", "gzipped", "warm_up"]
