"""Planning time of OCQS (constrained mode, search on): the PUMA 600 case and random problems.

Run:  .venv/bin/python bench/bench_search.py [--repeats R] [--sizes 10 100 1000]

Prints min and median of time.perf_counter() around plan() (a fresh Problem is built before
the timer starts), the first call of the process separately (it includes any one-time cost:
imports already done, but compiled-kernel loading and caches are not warm), and the growth
exponent log(t2/t1)/log(n2/n1) between sizes from the minima. Random problems: N = 6,
PUMA 600 limits, via-points uniform in +-120 deg clipped to the PUMA bounds, RNG seeded
with n (as in bench_planner.py). Targets (issue): PUMA <= 12 ms (half of TOPP-RA's time
here), n = 1000 under 1 s, growth close to linear.

Then a long program shaped like a real one: a 6-joint random walk of --walk-n via-points
(np.cumsum of N(0, --walk-step rad) steps from the middle of the ranges, RNG seeded with 0),
clipped at the PUMA 600's ranges (so some via-points sit on a bound), Table 2 limits, C1,
search on, no dynamics. Printed: the plan's total time, its lower bound, the compute time
(median and min of --walk-repeats runs) and ``ok``: the plan's verification and an
independent re-run of planner.checks.verify.verify on its trajectory, both passed.
"""

import argparse
import statistics
import time

import numpy as np

from planner.checks.verify import verify
from planner.plan import plan
from planner.problem import Limits, Problem, SearchOptions
from planner.robots import PUMA600

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--repeats", type=int, default=0, help="repeats per case (default: by size)")
parser.add_argument("--sizes", type=int, nargs="*", default=[10, 100, 1000])
parser.add_argument("--mode", default="constrained", choices=["constrained", "unconstrained"])
parser.add_argument("--walk-n", type=int, default=1000, help="via-points of the random-walk program (0: skip it)")
parser.add_argument("--walk-step", type=float, default=0.05, help="standard deviation of its steps (rad)")
parser.add_argument("--walk-repeats", type=int, default=5, help="runs of the random-walk program")
args = parser.parse_args()

from puma import VIA, A, J, V  # noqa: E402  (the report's case, shared by the bench scripts)


def make_problem(via):
    limits = Limits(velocity=V.copy(), acceleration=A.copy(), jerk=J.copy(),
                    lower=PUMA600.lower.copy(), upper=PUMA600.upper.copy())
    return Problem(via_points=via, limits=limits, mode=args.mode, search=SearchOptions(enabled=True))


def timed(via, repeats):
    times = []
    for _ in range(repeats):
        problem = make_problem(via)
        t0 = time.perf_counter()
        p = plan(problem)
        times.append(time.perf_counter() - t0)
    return p, times


def row(name, p, times):
    print(f"{name:12} {len(times):5d} {1e3 * times[0]:10.2f} {1e3 * min(times):9.2f} "
          f"{1e3 * statistics.median(times):10.2f} {p.total_time:10.4f} {str(p.verification.ok):>5}", flush=True)


print(f"OCQS {args.mode}, search on")
print(f"{'case':12} {'reps':>5} {'first[ms]':>10} {'min[ms]':>9} {'median[ms]':>10} {'T [s]':>10} {'ok':>5}")
p, times = timed(VIA, args.repeats or 30)
row("PUMA n=8", p, times)
lo = np.maximum(PUMA600.lower, np.deg2rad(-120.0))
hi = np.minimum(PUMA600.upper, np.deg2rad(120.0))
prev = None
for n in args.sizes:
    via = np.random.default_rng(n).uniform(lo, hi, size=(n, 6))
    p, times = timed(via, args.repeats or max(3, 3000 // n))
    row(f"random n={n}", p, times)
    if prev:
        print(f"{'':12} growth exponent {np.log(min(times) / prev[1]) / np.log(n / prev[0]):.2f}")
    prev = (n, min(times))

if args.walk_n:
    rng = np.random.default_rng(0)
    mid = (PUMA600.lower + PUMA600.upper) / 2
    walk = mid + np.cumsum(rng.normal(0.0, args.walk_step, (args.walk_n, 6)), axis=0)
    walk = np.clip(walk, PUMA600.lower, PUMA600.upper)
    on_bound = int(((walk == PUMA600.lower) | (walk == PUMA600.upper)).sum())
    p, times = timed(walk, max(1, args.walk_repeats))
    ok = p.verification.ok and verify(p.trajectory, p.problem).ok
    print(f"\nrandom walk: n = {args.walk_n}, 6 joints, steps N(0, {args.walk_step:g} rad), clipped at the PUMA "
          f"ranges ({on_bound} values on a bound); C1, search on, no dynamics, {args.mode}")
    print(f"{'plan time [s]':>14} {'bound [s]':>10} {'median[ms]':>11} {'min[ms]':>9} {'runs':>5} {'ok':>5}")
    print(f"{p.total_time:14.4f} {p.lower_bound:10.4f} {1e3 * statistics.median(times):11.1f} "
          f"{1e3 * min(times):9.1f} {len(times):5d} {str(ok):>5}", flush=True)
