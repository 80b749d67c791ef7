"""``ocqs batch REQUESTS.jsonl -o RESULTS.jsonl``: many plans from one file, in order.

One request (a ``POST /plan`` body) per input line; one output line per input line, in the
same order: the plan as ``POST /plan`` returns it (:func:`server.services.planning.compute_plan`,
the service's own code path, ``id`` included), or an error object

    {"error": {"status": 422, "field": "limits.velocity.0", "detail": "Input should be ...",
               "errors": [{"field": ..., "detail": ...}, ...]}}

naming the field (``null`` when the error is of the line as a whole: not JSON, not an object,
an infeasible problem). A failing line never stops the batch.

Where the plans are computed:

- ``--workers 1``: in this process;
- ``--workers K`` (default: the cores, at most 4): K local worker processes
  (``concurrent.futures.ProcessPoolExecutor``);
- ``--ray ADDRESS``: Ray tasks on a cluster (``pip install 'ocqs[ray]'``; every node needs ocqs
  installed); ``auto`` joins the local cluster if one runs, else starts one of ``--workers``
  CPUs in this process (``ray.init(num_cpus=K)``) and stops it at the end.

At most a few lines per worker are in flight at once and the output is written as soon as
its predecessors are, so a file of any length runs in bounded memory. A progress bar (tqdm)
and, at the end, a summary (counts, the slowest lines with their numbers) go to stderr.
Exit status: 0 every line is a verified plan; 1 some plan failed its verifier (a bug: please
report it); 2 some line is an error, or the files cannot be read or written.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field

from pydantic import ValidationError

from planner.errors import InvalidProblem, PlannerError
from planner.wire import PlanRequest

from .errors import clean_validation_error
from .services.planning import compute_plan

IN_FLIGHT_PER_WORKER = 4  # lines handed out ahead per worker: enough to keep it busy, bounded


def default_workers() -> int:
    return max(1, min(4, os.cpu_count() or 1))


@dataclass(frozen=True)
class LineResult:
    text: str  # the output line, without its newline
    status: int  # 200 for a plan, else the error's HTTP status
    ok: bool  # a plan whose verifier said ok
    seconds: float  # time spent on the line where it was computed


def _error(status: int, errors: list[tuple[str | None, str]]) -> str:
    first_field, first_detail = errors[0]
    body = {"status": status, "field": first_field, "detail": first_detail}
    if len(errors) > 1:
        body["errors"] = [{"field": f, "detail": d} for f, d in errors]
    return json.dumps({"error": body})


def _field(loc: list) -> str | None:
    parts = [str(p) for p in loc if p != "body"]
    return ".".join(parts) or None


def plan_line(line: str, max_samples: int) -> LineResult:
    """One input line to its output line: what ``POST /plan`` would answer, as one JSON line."""
    start = time.perf_counter()
    elapsed = lambda: time.perf_counter() - start  # noqa: E731
    try:
        payload = json.loads(line)
    except (json.JSONDecodeError, RecursionError) as exc:
        why = "nested too deeply" if isinstance(exc, RecursionError) else str(exc)
        return LineResult(_error(422, [(None, f"the line cannot be read as JSON: {why}")]), 422, False, elapsed())
    try:
        req = PlanRequest.model_validate(payload)
        stored = compute_plan(req, uuid.uuid4().hex, max_samples)
    except ValidationError as exc:
        errors = [clean_validation_error(e) for e in exc.errors()]
        return LineResult(_error(422, [(_field(e["loc"]), e["msg"]) for e in errors]), 422, False, elapsed())
    except InvalidProblem as exc:
        return LineResult(_error(422, [(exc.field, exc.reason)]), 422, False, elapsed())
    except PlannerError as exc:  # infeasible, or a bug the planner caught (the service's 422 too)
        return LineResult(_error(422, [(None, str(exc))]), 422, False, elapsed())
    except Exception as exc:  # never stop the batch; the line says what happened
        return LineResult(_error(500, [(None, f"internal error: {type(exc).__name__}: {exc}")]), 500, False, elapsed())
    return LineResult(stored.body.decode(), 200, stored.summary.ok, elapsed())


# ---- where the lines are computed -----------------------------------------------------


def _in_order(submit: Callable[[str], Future], lines: Iterable[str], window: int,
              done: Callable[[], None]) -> Iterator[LineResult]:
    """The results of ``submit(line)`` for every line, in the lines' order, with at most
    ``window`` lines in flight; ``done()`` is called as each one completes (the progress)."""
    pending: dict[int, Future] = {}
    ready: dict[int, LineResult] = {}
    it = enumerate(lines)
    next_out = 0
    exhausted = False
    while True:
        while not exhausted and len(pending) + len(ready) < window:
            try:
                i, line = next(it)
            except StopIteration:
                exhausted = True
                break
            pending[i] = submit(line)
        if not pending and not ready:
            return
        if next_out not in ready:
            finished, _ = wait(pending.values(), return_when=FIRST_COMPLETED)
            for i in [i for i, f in pending.items() if f in finished]:
                ready[i] = pending.pop(i).result()
                done()
        while next_out in ready:
            yield ready.pop(next_out)
            next_out += 1


class _Here:
    """``--workers 1``: in this process (the executor interface, for one code path)."""

    def submit(self, fn, *args) -> Future:
        fut: Future = Future()
        fut.set_result(fn(*args))
        return fut

    def shutdown(self) -> None:
        pass


class _RayTasks:
    """Ray tasks, as futures: each task is one line (``plan_line`` on a worker of the cluster)."""

    def __init__(self, address: str, num_cpus: int):
        try:
            import ray
        except ImportError:
            raise SystemExit("error: --ray needs Ray: pip install 'ocqs[ray]'") from None
        self.ray = ray
        self.started = False
        if not ray.is_initialized():
            kw = {"include_dashboard": False, "logging_level": "WARNING", "log_to_driver": False}
            if address == "auto":
                try:  # a cluster already running on this machine (ray start --head)
                    ray.init(address="auto", **kw)
                except ConnectionError:
                    ray.init(num_cpus=num_cpus, **kw)
            else:
                ray.init(address=address, **kw)
            self.started = True
        self.task = ray.remote(num_cpus=1)(plan_line)

    def submit(self, fn, *args) -> Future:
        return self.task.remote(*args).future()

    def shutdown(self) -> None:
        if self.started:
            self.ray.shutdown()


# ---- the command ----------------------------------------------------------------------


@dataclass
class Summary:
    lines: int = 0
    plans: int = 0
    not_verified: int = 0
    errors: dict[int, int] = field(default_factory=dict)  # status -> count
    slowest: list[tuple[float, int]] = field(default_factory=list)  # (seconds, line number)
    wall: float = 0.0

    def add(self, number: int, r: LineResult, keep: int = 5) -> None:
        self.lines += 1
        if r.status == 200:
            self.plans += 1
            self.not_verified += not r.ok
        else:
            self.errors[r.status] = self.errors.get(r.status, 0) + 1
        self.slowest = sorted([*self.slowest, (r.seconds, number)], reverse=True)[:keep]

    @property
    def n_errors(self) -> int:
        return sum(self.errors.values())

    def text(self) -> str:
        errors = ", ".join(f"{n} x {status}" for status, n in sorted(self.errors.items()))
        lines = [f"ocqs batch: {self.lines} lines in {self.wall:.1f} s: {self.plans - self.not_verified} ok, "
                 f"{self.n_errors} errors" + (f" ({errors})" if errors else "")
                 + (f", {self.not_verified} plans FAILED their verifier" if self.not_verified else "")]
        if self.slowest:
            lines.append("slowest: " + ", ".join(f"line {n} ({s:.2f} s)" for s, n in self.slowest))
        return "\n".join(lines)

    def exit_status(self) -> int:
        return 1 if self.not_verified else 2 if self.n_errors else 0


def _count_lines(path: str) -> int:
    with open(path, "rb") as fh:
        return sum(1 for _ in fh)


def run_batch(requests: str, output: str, workers: int, ray_address: str | None = None, max_samples: int | None = None,
              progress: bool = True) -> Summary:
    """Plan every line of ``requests`` into ``output`` (``-``: stdout); the summary."""
    from tqdm import tqdm

    if max_samples is None:
        from .config import Settings

        max_samples = Settings().max_samples
    total = _count_lines(requests)
    if ray_address is not None:
        pool = _RayTasks(ray_address, workers)
        window = IN_FLIGHT_PER_WORKER * max(1, int(pool.ray.cluster_resources().get("CPU", workers)))
    elif workers <= 1:
        pool, window = _Here(), 1
    else:
        import multiprocessing

        # forkserver: the workers do not inherit this process's threads (tqdm's, Ray's)
        method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
        pool = ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context(method))
        window = IN_FLIGHT_PER_WORKER * workers
    summary = Summary()
    start = time.perf_counter()
    try:
        with (contextlib.nullcontext(sys.stdout) if output == "-" else open(output, "w", encoding="utf-8")) as out, \
                open(requests, encoding="utf-8", errors="surrogateescape") as fh, \
                tqdm(total=total, file=sys.stderr, unit="plan", disable=not progress, dynamic_ncols=True) as bar:
            lines = (line.rstrip("\r\n") for line in fh)
            submit = lambda line: pool.submit(plan_line, line, max_samples)  # noqa: E731
            for number, result in enumerate(_in_order(submit, lines, window, lambda: bar.update(1)), start=1):
                out.write(result.text + "\n")
                summary.add(number, result)
            out.flush()
    finally:
        pool.shutdown()
    summary.wall = time.perf_counter() - start
    return summary


def cmd_batch(args) -> int:
    if not os.path.isfile(args.requests):
        print(f"error: cannot read {args.requests}: no such file", file=sys.stderr)
        return 2
    try:
        summary = run_batch(args.requests, args.output, args.workers, args.ray, progress=not args.quiet)
    except OSError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(summary.text(), file=sys.stderr)
    return summary.exit_status()


def add_batch_arguments(p) -> None:
    p.add_argument("requests", help="a JSON Lines file: one request (a POST /plan body) per line")
    p.add_argument("-o", "--output", required=True, help="where the results go, one JSON line per request "
                   "(a plan, or {\"error\": {...}} naming the field); - for stdout")
    p.add_argument("--workers", type=int, default=default_workers(),
                   help="local worker processes (default: the cores, at most 4; 1: in this process); "
                        "with --ray, the CPUs of a local cluster it starts")
    p.add_argument("--ray", metavar="ADDRESS", default=None,
                   help="fan the lines out as Ray tasks on the cluster at ADDRESS (auto: the local one, "
                        "started for the batch when none runs); needs pip install 'ocqs[ray]'")
    p.add_argument("--quiet", action="store_true", help="no progress bar (the summary is still printed)")


__all__ = ["LineResult", "Summary", "add_batch_arguments", "cmd_batch", "plan_line", "run_batch"]
