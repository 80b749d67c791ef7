"""Load test of the HTTP service: N concurrent clients over loopback, bounded in count and time.

    .venv/bin/python bench/load.py                      # 200 clients, 200 PUMA requests, threads then processes
    .venv/bin/python bench/load.py --pools processes    # one server, its planning in worker processes
    .venv/bin/python bench/load.py --clients 50 --requests 500 --duration 120
    .venv/bin/python bench/load.py --url http://127.0.0.1:8000   # against a running server

Each client sends the request file (default: the report's PUMA 600 case) again and again
until ``--requests`` have been sent in all or ``--duration`` seconds have passed; a request
still unanswered at the deadline is counted as lost. A request is *answered* when it gets a
200 whose ``report.checks.ok`` is true and *failed* on any other status, an unverified plan
or a transport error. Meanwhile ``/health`` is polled to show that it keeps answering.

Prints requests sent, answered, failed and lost, the status codes, p50/p99 latency of the
answered requests, plans per second, and the /health latency under load. Only loopback
addresses are accepted.

Without ``--url`` it starts a server for each of ``--pools`` (``OCQS_PLANNING_POOL``:
``threads``, ``processes``; the other ``OCQS_*`` settings from the environment), loads them in
turns (``--rounds`` times) and ends with the plans per second of each and their ratio to the
first. The clients ask for gzip as
httpx does (``Accept-Encoding: gzip, deflate``) unless ``--no-gzip``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import ipaddress
import json
import os
import socket
import subprocess
import sys
import time
from collections import Counter
from contextlib import contextmanager
from pathlib import Path
from urllib.parse import urlsplit

import httpx
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def is_loopback(url: str) -> bool:
    host = urlsplit(url).hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def tree_cpu_seconds(pid: int) -> float | None:
    """CPU seconds (user + system) of process ``pid`` and all its descendants, the reaped ones
    included (their time is in their parent's), from /proc; None where there is no /proc."""
    try:
        tick = os.sysconf("SC_CLK_TCK")
        stats = {}
        for entry in os.listdir("/proc"):
            if entry.isdigit():
                try:
                    with open(f"/proc/{entry}/stat") as fh:
                        fields = fh.read().rsplit(")", 1)[1].split()
                except OSError:
                    continue  # ended meanwhile
                stats[int(entry)] = (int(fields[1]), sum(int(x) for x in fields[11:15]))  # ppid, u+s+cu+cs
    except (OSError, ValueError, AttributeError):
        return None
    tree, todo = set(), [pid]
    while todo:
        p = todo.pop()
        tree.add(p)
        todo.extend(c for c, (ppid, _) in stats.items() if ppid == p and c not in tree)
    return sum(stats[p][1] for p in tree if p in stats) / tick


@contextmanager
def local_server(startup_timeout: float = 120.0, **settings: str):
    """``python -m server serve`` on a free loopback port (``settings`` as ``OCQS_*``), stopped on exit."""
    port = free_port()
    env = dict(os.environ)
    env.update({f"OCQS_{k.upper()}": v for k, v in settings.items()})
    proc = subprocess.Popen([sys.executable, "-m", "server", "serve", "--port", str(port)], cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + startup_timeout
        while True:
            if proc.poll() is not None:
                raise SystemExit(f"the server exited with status {proc.returncode}")
            try:
                if httpx.get(url + "/health", timeout=1, trust_env=False).status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if time.monotonic() > deadline:
                raise SystemExit(f"the server did not answer /health within {startup_timeout:g} s")
            time.sleep(0.1)
        yield url, proc.pid
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(10)


def verified(resp: httpx.Response, stats: dict) -> bool:
    """report.checks.ok of a 200. The first answer is parsed whole; the others are searched for
    the verdict in the server's compact JSON, so that parsing a megabyte per answer does not
    take the CPU from the server under test on the same machine."""
    if not stats["parsed_one"]:
        stats["parsed_one"] = True
        return resp.json()["report"]["checks"]["ok"] is True
    return b'"checks":{"ok":true,' in resp.content


async def run_load(url: str, body: bytes, clients: int, total: int, duration: float, timeout: float,
                   gzip: bool = True) -> dict:
    limits = httpx.Limits(max_connections=clients + 1, max_keepalive_connections=clients + 1)
    stats = {"sent": 0, "answered": 0, "failed": 0, "codes": Counter(), "latency": [], "errors": Counter(),
             "health_latency": [], "peak_waiting": 0, "peak_stored": 0, "last_stored": 0, "parsed_one": False,
             "encodings": Counter()}
    headers = {"content-type": "application/json"}
    if not gzip:
        headers["accept-encoding"] = "identity"
    t_start = time.perf_counter()
    deadline = t_start + duration
    last_answer = t_start

    async with httpx.AsyncClient(base_url=url, limits=limits, timeout=timeout, trust_env=False) as client:

        async def one_client() -> None:
            nonlocal last_answer
            while stats["sent"] < total and time.perf_counter() < deadline:
                stats["sent"] += 1
                t0 = time.perf_counter()
                try:
                    resp = await client.post("/plan", content=body, headers=headers)
                except httpx.HTTPError as exc:
                    stats["failed"] += 1
                    stats["errors"][type(exc).__name__] += 1
                    continue
                stats["codes"][resp.status_code] += 1
                stats["encodings"][resp.headers.get("content-encoding", "identity")] += 1
                if resp.status_code == 200 and verified(resp, stats):
                    stats["answered"] += 1
                    stats["latency"].append(time.perf_counter() - t0)
                    last_answer = time.perf_counter()
                else:
                    stats["failed"] += 1

        async def watch_health(done: asyncio.Event) -> None:
            while not done.is_set():
                t0 = time.perf_counter()
                try:
                    h = (await client.get("/health", timeout=10)).json()
                    stats["health_latency"].append(time.perf_counter() - t0)
                    stats["peak_waiting"] = max(stats["peak_waiting"], h.get("plans_waiting", 0))
                    stats["peak_stored"] = max(stats["peak_stored"], h.get("plans_stored", 0))
                    stats["last_stored"] = h.get("plans_stored", 0)
                except httpx.HTTPError as exc:
                    stats["errors"]["health " + type(exc).__name__] += 1
                with contextlib.suppress(asyncio.TimeoutError):
                    await asyncio.wait_for(done.wait(), 0.5)

        done = asyncio.Event()
        watcher = asyncio.create_task(watch_health(done))
        tasks = [asyncio.create_task(one_client()) for _ in range(clients)]
        # The requests in flight at the deadline are lost: cancelled, neither answered nor failed.
        _, pending = await asyncio.wait(tasks, timeout=max(0.0, deadline - time.perf_counter()) + timeout)
        for t in pending:
            t.cancel()
        await asyncio.gather(*pending, return_exceptions=True)
        done.set()
        await watcher
    stats["wall"] = last_answer - t_start
    return stats


def report(stats: dict, clients: int) -> str:
    lat = np.asarray(stats["latency"])
    health = np.asarray(stats["health_latency"])
    lost = stats["sent"] - stats["answered"] - stats["failed"]
    pct = (lambda a, q: f"{np.percentile(a, q):.3f} s" if a.size else "-")
    lines = [
        f"clients          {clients}",
        f"requests sent    {stats['sent']}",
        f"answered         {stats['answered']} (200 with report.checks.ok)",
        f"failed           {stats['failed']}",
        f"lost             {lost}",
        f"status codes     {dict(sorted(stats['codes'].items()))}; encodings {dict(stats['encodings'])}",
        f"latency          p50 {pct(lat, 50)}, p99 {pct(lat, 99)}, max {pct(lat, 100)}",
        f"plans per second {stats['answered'] / stats['wall']:.2f} over {stats['wall']:.2f} s"
        if stats["wall"] > 0 else "plans per second -",
        f"/health          {health.size} polls, p50 {pct(health, 50)}, max {pct(health, 100)}; "
        f"peak queue {stats['peak_waiting']} requests waiting",
        f"plans kept       peak {stats['peak_stored']}, last {stats['last_stored']} (the store's bound: "
        f"OCQS_STORED_PLANS, and OCQS_STORE_TTL with Redis)",
    ]
    if stats["errors"]:
        lines.append(f"errors           {dict(stats['errors'])}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--url", help="a running server (loopback only); default: start one")
    p.add_argument("--clients", type=int, default=200, help="concurrent clients (default 200)")
    p.add_argument("--requests", type=int, default=None, help="requests in all (default: one per client)")
    p.add_argument("--duration", type=float, default=300.0, help="stop sending after this many seconds (default 300)")
    p.add_argument("--timeout", type=float, default=300.0, help="per-request timeout, s (default 300)")
    p.add_argument("--request", type=Path, default=ROOT / "examples" / "puma600_report.json",
                   help="request JSON file (default: the report's PUMA 600 case)")
    p.add_argument("--pools", default="threads,processes",
                   help="without --url: the OCQS_PLANNING_POOL of each server started in turn "
                        "(default threads,processes)")
    p.add_argument("--no-gzip", dest="gzip", action="store_false", help="ask for uncompressed responses")
    p.add_argument("--rounds", type=int, default=1, help="without --url: load each server this many times, in "
                   "turns (default 1)")
    args = p.parse_args(argv)
    if args.clients < 1 or args.duration <= 0 or args.rounds < 1:
        p.error("--clients and --rounds must be >= 1 and --duration > 0")
    pools = [k.strip() for k in args.pools.split(",") if k.strip()]
    if not pools or set(pools) - {"threads", "processes"}:
        p.error("--pools: a comma-separated list of threads, processes")
    total = args.requests if args.requests is not None else args.clients
    body = json.dumps(json.loads(args.request.read_text())).encode()

    def go(url: str, pid: int | None = None) -> tuple[int, float]:
        print(f"{url}: {args.clients} clients, {total} requests of {args.request.name}, at most {args.duration:g} s"
              f"{'' if args.gzip else ', no gzip'}")
        cpu0 = tree_cpu_seconds(pid) if pid else None
        stats = asyncio.run(run_load(url, body, args.clients, total, args.duration, args.timeout, args.gzip))
        print(report(stats, args.clients))
        cpu1 = tree_cpu_seconds(pid) if pid else None
        if cpu0 is not None and cpu1 is not None and stats["answered"] and stats["wall"] > 0:
            # On a machine shared with other work: how much of it the server got, and per plan.
            print(f"server CPU       {cpu1 - cpu0:.1f} s (its processes), {(cpu1 - cpu0) / stats['wall']:.2f} cores "
                  f"on average, {1000 * (cpu1 - cpu0) / stats['answered']:.0f} ms per plan")
        lost = stats["sent"] - stats["answered"] - stats["failed"]
        rate = stats["answered"] / stats["wall"] if stats["wall"] > 0 else 0.0
        return (0 if stats["failed"] == 0 and lost == 0 else 1), rate

    if args.url:
        if not is_loopback(args.url):
            p.error(f"{args.url}: only loopback addresses (127.0.0.1, ::1, localhost)")
        return go(args.url.rstrip("/"))[0]
    status, rates = 0, {pool: [] for pool in pools}
    with contextlib.ExitStack() as servers:  # all up at once; the idle ones take no CPU
        started = {pool: servers.enter_context(local_server(planning_pool=pool)) for pool in pools}
        for r in range(args.rounds):
            for pool in pools:
                print(f"\n== OCQS_PLANNING_POOL={pool}" + (f", round {r + 1} of {args.rounds}" if args.rounds > 1 else ""))
                code, rate = go(*started[pool])
                rates[pool].append(rate)
                status = max(status, code)
    if len(pools) > 1:
        first = pools[0]
        # Each round's ratio is of two runs a minute apart: on a shared machine, the median of
        # those moves less than the ratio of the medians.
        ratios = {k: [v / f for v, f in zip(vs, rates[first]) if f] for k, vs in rates.items()}
        print("\nplans per second" + (f" (median of {args.rounds} rounds)" if args.rounds > 1 else "") + ": " +
              ", ".join(f"{k} {np.median(v):.2f}" + ("" if k == first or not ratios[k] else
                                                     f" ({np.median(ratios[k]):.2f} x {first})")
                        for k, v in rates.items()) + f" on {os.cpu_count()} cores")
    return status


if __name__ == "__main__":
    sys.exit(main())
