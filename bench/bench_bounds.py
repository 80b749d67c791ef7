"""The lower bounds against refined plans on random problems, and their cost.

For each seeded random 6-joint problem (3-8 via-points, Table 2 limits scaled 0.2-5 x per
quantity, constrained mode, C1) the plan is refined, verified, and both bounds are divided
by its time: the per-joint bound (each joint alone) and the synchronised bound (the joints
share their via instants). Prints the mean and the worst of each ratio (1.0 would be a bound
meeting the plan), that no verified plan came in below a bound, and the bounds' compute
time at n = 8 and n = 1000 beside the plan's.

    .venv/bin/python bench/bench_bounds.py            # 1,000 problems (a few minutes)
    .venv/bin/python bench/bench_bounds.py --n 100
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import puma

from planner import Limits, Problem, plan
from planner.checks.bounds import synchronised_lower_bound, va_lower_bound
from planner.robots import PUMA600

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--n", type=int, default=1000, help="random problems (default 1000)")
args = ap.parse_args()


def random_problem(seed: int) -> Problem:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    via = rng.uniform(PUMA600.lower, PUMA600.upper, (n, 6)) * 0.8
    f = rng.uniform(0.2, 5.0, 3)
    return Problem(via, Limits(puma.V * f[0], puma.A * f[1], puma.J * f[2], PUMA600.lower.copy(), PUMA600.upper.copy()),
                   refine=True)


per_joint, sync, below = [], [], 0
t0 = time.perf_counter()
for seed in range(args.n):
    p = plan(random_problem(seed))
    if not p.verification.ok:
        raise SystemExit(f"seed {seed}: the plan failed the verifier: {p.verification.violations[:2]}")
    per_joint.append(max(p.lower_bound_per_joint) / p.total_time)
    sync.append(p.lower_bound_synchronised / p.total_time)
    below += p.total_time < p.lower_bound
print(f"{args.n} random problems (n 3-8, 6 joints, Table 2 limits x 0.2-5, constrained C1, refined, verified), "
      f"{time.perf_counter() - t0:.0f} s")
print(f"{'bound / refined time':28s} {'mean':>8s} {'min':>8s} {'max':>8s}")
for name, r in (("per joint", per_joint), ("synchronised", sync)):
    print(f"{name:28s} {statistics.mean(r):8.4f} {min(r):8.4f} {max(r):8.4f}")
print(f"plans below their reported bound: {below}")

print("\ncompute (median of 5) of the bounds and of the plan (C1, search on, no dynamics)")
print(f"{'n':>6s} {'per joint [ms]':>15s} {'synchronised [ms]':>18s} {'plan [ms]':>10s}")
for n, prob in ((8, Problem(puma.VIA, puma.limits())), (1000, None)):
    if prob is None:
        rng = np.random.default_rng(1)
        walk = np.clip(np.cumsum(rng.normal(0, 0.3, (n, 6)), axis=0), PUMA600.lower, PUMA600.upper)
        prob = Problem(walk, puma.limits())
    V, A = prob.limits.velocity, prob.limits.acceleration
    synchronised_lower_bound(prob.via_points, V, A)  # compiled kernels loaded
    tj, ts, tp = [], [], []
    for _ in range(5):
        t = time.perf_counter()
        va_lower_bound(prob.via_points, V, A)
        tj.append(time.perf_counter() - t)
        t = time.perf_counter()
        synchronised_lower_bound(prob.via_points, V, A)
        ts.append(time.perf_counter() - t)
    for _ in range(1 if n > 100 else 5):
        t = time.perf_counter()
        plan(Problem(prob.via_points, puma.limits()))
        tp.append(time.perf_counter() - t)
    print(f"{n:6d} {1e3 * statistics.median(tj):15.2f} {1e3 * statistics.median(ts):18.2f} "
          f"{1e3 * statistics.median(tp):10.1f}")
