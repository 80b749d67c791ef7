"""Planning time of OCQS (constrained mode, search on): the PUMA 600 case and random problems.

Run:  .venv/bin/python bench/bench_search.py [--repeats R] [--sizes 10 100 1000]

Prints min and median of time.perf_counter() around plan() (a fresh Problem is built before
the timer starts), the first call of the process separately (it includes any one-time cost:
imports already done, but compiled-kernel loading and caches are not warm), and the growth
exponent log(t2/t1)/log(n2/n1) between sizes from the minima. Random problems: N = 6,
PUMA 600 limits, via-points uniform in +-120 deg clipped to the PUMA bounds, RNG seeded
with n (as in bench_planner.py). Targets (issue): PUMA <= 12 ms (half of TOPP-RA's time
here), n = 1000 under 1 s, growth close to linear.
"""

import argparse
import statistics
import time

import numpy as np

from planner.plan import plan
from planner.problem import Limits, Problem, SearchOptions
from planner.robots import PUMA600

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--repeats", type=int, default=0, help="repeats per case (default: by size)")
parser.add_argument("--sizes", type=int, nargs="*", default=[10, 100, 1000])
parser.add_argument("--mode", default="constrained", choices=["constrained", "unconstrained"])
args = parser.parse_args()

from puma import A, J, V, VIA  # noqa: E402  (the report's case, shared by the bench scripts)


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
