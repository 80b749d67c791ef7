"""Speed at size (issue 17): C1, C1 + refine, C2, C2 + refine on long random programs.

Run:  .venv/bin/python bench/bench_scale.py [--sizes 10,100,1000] [--budget 60] [--json]

For each n (default 10, 100, 1000 via-points), one seeded 6-joint random walk through the
PUMA 600's joint ranges (seed = n; each step normal with a tenth of the joint's range as
its deviation, reflected inside 5 % margins of the range), Table 2's velocity, acceleration
and jerk limits, constrained mode, search on, no dynamics: the same problem for the four
requests. Each row: the plan's total time (s), the compute (wall time of ``plan()``, s), the
growth exponent log(t2/t1)/log(n2/n1) of the compute against the previous n, the planner's
own verification, and with refine which plan was kept, the gain and OCQS's time over the
refined plan's. Each case runs in a child process (forked after a warm-up) stopped after
``--budget`` seconds: a stopped case prints ``>`` lower bounds and the run goes on.
The issue's targets are printed beside the figures, not asserted.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import time

import numpy as np
from puma import limits  # the report's case, shared by the bench scripts

from planner.plan import plan
from planner.problem import Problem, SearchOptions
from planner.robots import PUMA600

CASES = (("C1", False), ("C1", True), ("C2", False), ("C2", True))
SERVICE_BUDGET = 30.0  # s: the service's default OCQS_PLAN_TIME_BUDGET

# The targets on a 2-core machine, per (continuity, refine) and n: compute at most
# this many seconds; and OCQS's total time over the refined plan's at most RATIO.
COMPUTE_TARGET = {("C2", False): {100: 0.5, 1000: 5.0}, ("C1", True): {100: 1.0, 1000: SERVICE_BUDGET},
                  ("C2", True): {100: 3.0, 1000: SERVICE_BUDGET}}
RATIO_TARGET = {"C1": 1.05, "C2": 1.15}


def random_walk(n: int, seed: int) -> np.ndarray:
    """n via-points (rad) of a 6-joint random walk inside the PUMA 600's ranges."""
    rng = np.random.default_rng(seed)
    span = PUMA600.upper - PUMA600.lower
    lo, hi = PUMA600.lower + 0.05 * span, PUMA600.upper - 0.05 * span
    x = rng.uniform(lo, hi)
    rows = [x]
    for step in rng.normal(0.0, 0.1 * span, size=(n - 1, len(span))):
        x = x + step
        x = np.where(x > hi, 2 * hi - x, x)
        x = np.clip(np.where(x < lo, 2 * lo - x, x), lo, hi)
        rows.append(x)
    return np.array(rows)


def problem(via: np.ndarray, continuity: str, refine: bool) -> Problem:
    return Problem(via_points=via, limits=limits(), continuity=continuity, refine=refine, dynamics=False,
                   search=SearchOptions(enabled=True))


def run_case(n: int, continuity: str, refine: bool) -> dict:
    """One plan, timed (runs in the child process)."""
    p = problem(random_walk(n, n), continuity, refine)
    t0 = time.perf_counter()
    result = plan(p)
    compute = time.perf_counter() - t0
    out = dict(total_time=result.total_time, compute_s=compute, ok=bool(result.verification.ok),
               violations=list(result.verification.violations[:3]))
    r = result.refine
    if r is not None:
        out.update(kept=r.kept, gain=r.gain, ocqs_time=r.ocqs_time, refined_time=r.refined_time, reason=r.reason,
                   refine_s=r.compute_ms / 1000.0)
    return out


def warm_up() -> None:
    """The compiled kernels and the refinement's solvers loaded once, before the children fork
    (two small walks per request: a kernel compiled or loaded on first use is shared by them),
    and the refinement's window programs, which a long program's windows use whatever its
    length (``planner.refine.warm_up``, as the service's processes do when they start)."""
    for continuity, refine in CASES:
        try:
            for n in (4, 12):
                plan(problem(random_walk(n, 0), continuity, refine))
        except Exception as exc:  # the refine extra may be missing: its rows will say so
            print(f"warm-up {continuity}{' + refine' if refine else ''}: {type(exc).__name__}: {exc}")
    from planner import refine as refinement

    if refinement.available():
        refinement.warm_up(6)


def in_child(budget: float, n: int, continuity: str, refine: bool) -> dict | None:
    """``run_case`` in a forked child, or None when it is stopped after ``budget`` seconds."""
    pool = multiprocessing.get_context("fork").Pool(1)
    try:
        return pool.apply_async(run_case, (n, continuity, refine)).get(timeout=budget)
    except multiprocessing.TimeoutError:
        return None
    except Exception as exc:  # the planner refused (say, no refine extra): the row says why
        return dict(error=f"{type(exc).__name__}: {exc}")
    finally:
        pool.terminate()
        pool.join()


def target_text(key: tuple[str, bool], n: int, r: dict | None, exponent: float | None) -> str:
    parts = []
    limit = COMPUTE_TARGET.get(key, {}).get(n)
    if limit is not None:
        parts.append(f"compute <= {limit:g} s")
    if key == ("C2", False) and exponent is not None:
        parts.append("exponent <= 1")
    if key[1] and n >= 100:
        parts.append(f"OCQS/refined <= {RATIO_TARGET[key[0]]:g}")
        if n >= 1000:
            parts.append("a gain")
    return "; ".join(parts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="10,100,1000", help="numbers of via-points (default 10,100,1000)")
    ap.add_argument("--budget", type=float, default=60.0, help="seconds per case before it is stopped (default 60)")
    ap.add_argument("--json", action="store_true", help="also print the results as JSON")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]

    warm_up()
    print(f"6-joint random walks through the PUMA 600's ranges (seed = n), Table 2 limits, constrained, search on, "
          f"no dynamics; budget {args.budget:g} s per case; {multiprocessing.cpu_count()} cores")
    head = (f"{'n':>5} {'request':<12} {'T [s]':>9} {'compute [s]':>12} {'exponent':>9} {'ok':>5} "
            f"{'kept':>7} {'gain [s]':>9} {'OCQS/ref':>9}  targets")
    print(head)
    results = []
    for continuity, refine in CASES:
        key, name = (continuity, refine), continuity + (" + refine" if refine else "")
        prev = None
        for n in sizes:
            r = in_child(args.budget, n, continuity, refine)
            stopped = r is None
            t = args.budget if stopped else r.get("compute_s")
            exponent = (math.log(t / prev[1]) / math.log(n / prev[0])) if prev and t and prev[1] else None
            if t is not None and not stopped:
                prev = (n, t)
            results.append(dict(n=n, continuity=continuity, refine=refine, seed=n, stopped_after_budget=stopped,
                                exponent=exponent, **(r or {})))
            more = ">" if stopped else ""
            exp_txt = "-" if exponent is None else f"{more}{exponent:.2f}"
            if r is not None and "error" in r:
                print(f"{n:5d} {name:<12} {'-':>9} {'-':>12} {'-':>9} {'-':>5}  {r['error'][:80]}")
                continue
            if stopped:
                row = f"{n:5d} {name:<12} {'-':>9} {'>' + format(t, '.3g'):>12} {exp_txt:>9} {'-':>5}"
                row += f" {'-':>7} {'-':>9} {'-':>9}"
            else:
                row = (f"{n:5d} {name:<12} {r['total_time']:9.3f} {t:12.3f} {exp_txt:>9} {str(r['ok']):>5}")
                if refine:
                    ratio = r["ocqs_time"] / r["refined_time"] if r.get("refined_time") else None
                    row += (f" {r['kept']:>7} {r['gain']:9.3f} "
                            f"{'-' if ratio is None else format(ratio, '.3f'):>9}")
                else:
                    row += f" {'':>7} {'':>9} {'':>9}"
            print(f"{row}  {target_text(key, n, r, exponent)}", flush=True)
            if r is not None and refine and r.get("reason"):
                print(f"{'':6}OCQS kept: {r['reason'][:150]}")
            for msg in (r or {}).get("violations", []):
                print(f"{'':6}violation: {msg}")
            if stopped:
                prev = None
    print("(targets, issue 17: C2 at n = 100 in at most 0.5 s of compute and n = 1000 in at most 5 s, growth at "
          "most linear; OCQS within 1.15 x its refined plan in C2 and 1.05 x in C1 at n = 100; refinement at "
          f"n = 100 at most 1 s (C1) and 3 s (C2), at n = 1000 within the service's {SERVICE_BUDGET:g} s with a "
          "gain, never slower than OCQS)")
    if args.json:
        print(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
