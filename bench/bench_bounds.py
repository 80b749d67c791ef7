"""The lower bounds against verified plans on random problems, and their cost.

For each seeded random 6-joint problem (3-8 via-points, Table 2 limits scaled 0.2-5 x per
quantity, constrained mode), in C1 and in C2, both bounds are divided by the plan's time:
the per-joint bound (each joint alone) and the synchronised bound (the joints share their
via instants; coupled windows). The denominator is OCQS's verified plan for every problem,
and the refined plan (the `refine` extra) for the first ``--refined`` of them (refining
1,000 problems twice takes long). Prints the mean and the worst of each ratio (1.0 would be
a bound meeting the plan), that no verified plan came in below a bound, and the bounds'
compute time at n = 8 and n = 1000 beside the plan's.

    .venv/bin/python bench/bench_bounds.py                    # 1,000 problems, 200 refined
    .venv/bin/python bench/bench_bounds.py --n 100 --refined 20
"""

from __future__ import annotations

import argparse
import statistics
import time
from functools import partial

import numpy as np
import puma

import planner.refine as refine_pkg
from planner import Limits, Problem, plan
from planner.checks.bounds import synchronised_lower_bound, va_lower_bound, vaj_lower_bound
from planner.robots import PUMA600

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--n", type=int, default=1000, help="random problems (default 1000)")
ap.add_argument("--refined", type=int, default=200, help="of which refined (default 200)")
ap.add_argument("--no-long-c2", action="store_true", help="skip the C2 plan at n = 1000 (minutes)")
args = ap.parse_args()
refined_n = args.refined if refine_pkg.available() else 0


def random_problem(seed: int, continuity: str, refine: bool) -> Problem:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 9))
    via = rng.uniform(PUMA600.lower, PUMA600.upper, (n, 6)) * 0.8
    f = rng.uniform(0.2, 5.0, 3)
    return Problem(via, Limits(puma.V * f[0], puma.A * f[1], puma.J * f[2], PUMA600.lower.copy(), PUMA600.upper.copy()),
                   continuity=continuity, refine=refine)


def verified(prob: Problem):
    p = plan(prob)
    if not p.verification.ok:
        raise SystemExit(f"the plan failed the verifier: {p.verification.violations[:2]}")
    return p


print(f"{args.n} random problems (n 3-8, 6 joints, Table 2 limits x 0.2-5, constrained), verified; "
      f"the first {refined_n} also refined")
print(f"{'':4s} {'bound / plan time':34s} {'problems':>8s} {'mean':>8s} {'min':>8s} {'max':>8s}")
for continuity in ("C1", "C2"):
    t0 = time.perf_counter()
    ratios = {k: [] for k in ("per joint / OCQS", "synchronised / OCQS", "per joint / refined",
                              "synchronised / refined")}
    below = 0
    for seed in range(args.n):
        for refine in (False, True) if seed < refined_n else (False,):
            p = verified(random_problem(seed, continuity, refine))
            den = "refined" if refine else "OCQS"
            ratios[f"per joint / {den}"].append(max(p.lower_bound_per_joint) / p.total_time)
            ratios[f"synchronised / {den}"].append(p.lower_bound_synchronised / p.total_time)
            below += p.total_time < p.lower_bound
    for name, r in ratios.items():
        if r:
            print(f"{continuity:4s} {name:34s} {len(r):8d} {statistics.mean(r):8.4f} {min(r):8.4f} {max(r):8.4f}")
    print(f"{continuity:4s} plans below their reported bound: {below}   ({time.perf_counter() - t0:.0f} s)")


def plan_fresh(via, continuity: str):
    return plan(Problem(via, puma.limits(), continuity=continuity))


def median_time(f, repeat: int) -> float:
    out = []
    for _ in range(repeat):
        t = time.perf_counter()
        f()
        out.append(time.perf_counter() - t)
    return statistics.median(out)


print("\ncompute (median of 5; a long plan once) of the bounds and of the plan (search on, no dynamics)")
print(f"{'':4s} {'n':>6s} {'per joint [ms]':>15s} {'synchronised [ms]':>18s} {'plan [ms]':>10s}")
rng = np.random.default_rng(1)
walk = np.clip(np.cumsum(rng.normal(0, 0.3, (1000, 6)), axis=0), PUMA600.lower, PUMA600.upper)
V, A, J = puma.V, puma.A, puma.J
for continuity in ("C1", "C2"):
    jerk = J if continuity == "C2" else None
    for n, via in ((8, puma.VIA), (1000, walk)):
        if jerk is None:
            per_joint = partial(va_lower_bound, via, V, A)
        else:
            per_joint = partial(vaj_lower_bound, via, V, A, J)
        sync = partial(synchronised_lower_bound, via, V, A, jlim=jerk)
        sync()  # compiled kernels loaded
        tj, ts = median_time(per_joint, 5), median_time(sync, 5)
        if continuity == "C2" and n > 100 and args.no_long_c2:
            tp = float("nan")
        else:
            tp = median_time(partial(plan_fresh, via, continuity), 1 if n > 100 else 5)
        print(f"{continuity:4s} {n:6d} {1e3 * tj:15.2f} {1e3 * ts:18.2f} {1e3 * tp:10.1f}")
