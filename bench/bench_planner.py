"""OCQS vs TOPP-RA on the report's PUMA 600 case, and OCQS scaling with the number of via-points.

Run:  .venv/bin/python bench/bench_planner.py [--quick] [--json]

1. PUMA 600 (report, Table 1): OCQS constrained with/without search, unconstrained with search.
2. TOPP-RA 0.6 on the same via-points (velocity + acceleration constraints, 1000 grid points).
3. Random problems with n = 10, 100, 1000 via-points and the growth exponent between sizes.

Timing: time.perf_counter() around the call, median and minimum; the OCQS and TOPP-RA rows
of the report's case run in turn, round by round, so that both see the same load. For OCQS
a fresh Problem is built before the timer starts, so only plan() is timed. For TOPP-RA (its
seidel solver) the timer covers path, constraints, the TOPPRA object and
compute_trajectory(0, 0): from via-points to trajectory.
The issue's targets (printed, not asserted): PUMA with search at most half TOPP-RA's
planning time; n = 1000 under 1 s; growth close to linear.
"""

import argparse
import json
import multiprocessing
import statistics
import time

import numpy as np
import toppra as ta
import toppra.algorithm as algo
import toppra.constraint as constraint

from planner.plan import plan
from planner.problem import Limits, Problem, SearchOptions
from planner.robots import PUMA600

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--quick", action="store_true", help="few repeats, n = 10 and 100 only")
parser.add_argument("--json", action="store_true", help="also print the results as JSON")
parser.add_argument("--budget", type=float, default=600.0, help="seconds per random case (default 600)")
args = parser.parse_args()

REPEATS = 15 if args.quick else 40
SIZES = {10: 3, 100: 1} if args.quick else {10: 5, 100: 3, 1000: 1}  # n -> repeats
DENSE = 200_001  # samples for the sampled limit check

from puma import VIA, A, J, V  # noqa: E402  (the report's case, shared by the bench scripts)


def make_problem(via, mode="constrained", search=True):
    # Problem validates (and replaces) the fields of its Limits: a fresh one every time.
    limits = Limits(velocity=V.copy(), acceleration=A.copy(), jerk=J.copy(),
                    lower=PUMA600.lower.copy(), upper=PUMA600.upper.copy())
    return Problem(via_points=via, limits=limits, mode=mode, search=SearchOptions(enabled=search))


def time_ocqs(via, repeats, **kw):
    times = []
    for _ in range(repeats):
        problem = make_problem(via, **kw)
        t0 = time.perf_counter()
        p = plan(problem)
        times.append(time.perf_counter() - t0)
    return p, statistics.median(times)


def interleaved(runners: dict, rounds: int) -> dict:
    """Every runner (name -> (prepare, run)) once per round, in turn, so that each sees the
    same load of this shared machine: name -> (last result, times in s). ``prepare()`` is
    not timed (a fresh Problem), ``run(prepared)`` is."""
    times = {name: [] for name in runners}
    last = {}
    for _ in range(rounds):
        for name, (prepare, run) in runners.items():
            x = prepare()
            t0 = time.perf_counter()
            last[name] = run(x)
            times[name].append(time.perf_counter() - t0)
    return {name: (last[name], times[name]) for name in runners}


def sampled_ratios(evaluate, T):
    """max |v|/v_lim, |a|/a_lim, |j|/j_lim over DENSE uniform samples of [0, T]."""
    t = np.linspace(0.0, T, DENSE)
    return [float(np.max(np.abs(evaluate(t, k)) / lim)) for k, lim in ((1, V), (2, A), (3, J))]


def ocqs_row(name, p, t_med):
    v, a, j = sampled_ratios(p.trajectory.evaluate, p.total_time)
    violations = p.verification.violations
    return dict(name=name, total_time=p.total_time, lower_bound=p.lower_bound, gap=p.gap,
                ok=bool(p.verification.ok), violations=violations[:5], plan_ms=1e3 * t_med,
                max_v_ratio=v, max_a_ratio=a, max_j_ratio=j)


results = {"repeats": REPEATS, "dense_samples": DENSE}


# 2. PUMA 600, TOPP-RA 0.6 ---------------------------------------------------------------
# As in toppra's own examples: ta.SplineInterpolator (scipy CubicSpline, default
# bc_type "not-a-knot") over a uniform path parameter, here s_i = i. The "clamped" variant
# (zero path derivative at both ends) is shown too: the duration depends on it. Its fastest
# solver, seidel (toppra's default when it is built), named.
def run_toppra(bc_type):
    path = ta.SplineInterpolator(np.arange(len(VIA), dtype=float), VIA, bc_type=bc_type)
    constraints = [constraint.JointVelocityConstraint(V), constraint.JointAccelerationConstraint(A)]
    grid = np.linspace(0.0, path.duration, 1000)
    return algo.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel").compute_trajectory(0, 0)


# 1. and 2., interleaved: every OCQS row and both TOPP-RA rows in turn, REPEATS rounds
OCQS_ROWS = [("OCQS constrained, search", dict(mode="constrained", search=True)),
             ("OCQS constrained, no search", dict(mode="constrained", search=False)),
             ("OCQS unconstrained, search", dict(mode="unconstrained", search=True))]
runners = {name: ((lambda kw=kw: make_problem(VIA, **kw)), plan) for name, kw in OCQS_ROWS}
runners.update({f"TOPP-RA, spline {bc}": ((lambda bc=bc: bc), run_toppra) for bc in ("not-a-knot", "clamped")})
for _, kw in OCQS_ROWS:  # warm: the compiled kernels loaded, the caches filled
    plan(make_problem(VIA, **kw))
run_toppra("not-a-knot")
timed = interleaved(runners, REPEATS)
rows = []
for name, _ in OCQS_ROWS:
    p, ts = timed[name]
    rows.append(ocqs_row(name, p, statistics.median(ts)) | {"min_ms": 1e3 * min(ts)})
for bc_type in ("not-a-knot", "clamped"):
    traj, ts = timed[f"TOPP-RA, spline {bc_type}"]
    # The output is a SplineInterpolator in time; its scipy CubicSpline gives the jerk too.
    v, a, j = sampled_ratios(lambda t, k: traj.cspl(t, k), traj.duration)
    rows.append(dict(name=f"TOPP-RA, spline {bc_type}", total_time=traj.duration, lower_bound=None,
                     gap=None, ok=None, violations=[], plan_ms=1e3 * statistics.median(ts), min_ms=1e3 * min(ts),
                     max_v_ratio=v, max_a_ratio=a, max_j_ratio=j))
results["puma"] = rows

print(f"PUMA 600, report case (n = 8, N = 6); {REPEATS} runs of each, in turn: median and minimum; "
      f"limit ratios sampled at {DENSE} instants")
print(f"{'':30} {'T [s]':>8} {'LB [s]':>7} {'gap':>6} {'ok':>5} {'plan [ms]':>10} {'min [ms]':>9}"
      f" {'v/vlim':>7} {'a/alim':>7} {'j/jlim':>7}")
for r in rows:
    lb = f"{r['lower_bound']:7.3f}" if r["lower_bound"] is not None else f"{'-':>7}"
    gap = f"{r['gap']:6.3f}" if r["gap"] is not None else f"{'-':>6}"
    ok = str(r["ok"]) if r["ok"] is not None else "-"
    print(f"{r['name']:30} {r['total_time']:8.3f} {lb} {gap} {ok:>5} {r['plan_ms']:10.2f} {r['min_ms']:9.2f}"
          f" {r['max_v_ratio']:7.3f} {r['max_a_ratio']:7.3f} {r['max_j_ratio']:7.3f}")
    for msg in r["violations"]:
        print(f"    violation: {msg}")

ref = rows[3]  # TOPP-RA as in its examples
print(f"\nOCQS vs {ref['name']} (issue: TOPP-RA 0.6.10 gave 14.378 s, a up to 1.20x the limit)")
print(f"{'':30} {'median ratio':>13} {'min ratio':>10} {'T ratio':>8}  (target: plan time ratio <= 0.5 with search)")
compare = []
for r in rows[:3]:
    c = dict(name=r["name"], plan_time_ratio=r["plan_ms"] / ref["plan_ms"], min_time_ratio=r["min_ms"] / ref["min_ms"],
             total_time_ratio=r["total_time"] / ref["total_time"])
    compare.append(c)
    print(f"{r['name']:30} {c['plan_time_ratio']:13.2f} {c['min_time_ratio']:10.2f} {c['total_time_ratio']:8.3f}")
results["puma_vs_toppra"] = compare


# 3. Random problems: scaling with n -------------------------------------------------------
# Via-points uniform in [-120, 120] deg clipped to PUMA 600's bounds; RNG seeded with n.
# Each case runs in a child process that is stopped after --budget seconds (the search
# can be slow for large n); a stopped case gives a lower bound on time and exponent.
lo = np.maximum(PUMA600.lower, np.deg2rad(-120.0))
hi = np.minimum(PUMA600.upper, np.deg2rad(120.0))


def random_case(n, search, reps):
    via = np.random.default_rng(n).uniform(lo, hi, size=(n, 6))
    p, t_med = time_ocqs(via, reps, search=search)
    return dict(plan_s=t_med, total_time=p.total_time, gap=p.gap, ok=bool(p.verification.ok),
                violations=p.verification.violations[:5])


scaling = []
print(f"\nRandom problems, N = 6, PUMA 600 limits, seed = n, constrained mode, "
      f"budget {args.budget:g} s per case")
print(f"{'n':>5} {'search':>7} {'reps':>5} {'plan [s]':>9} {'T [s]':>9} {'gap':>6} {'ok':>5} {'exponent':>9}")
for search in (True, False):
    prev = None
    for n, reps in SIZES.items():
        pool = multiprocessing.get_context("fork").Pool(1)
        try:
            r = pool.apply_async(random_case, (n, search, reps)).get(timeout=args.budget)
            t, more = r["plan_s"], ""
        except multiprocessing.TimeoutError:
            r = dict(plan_s=None, total_time=None, gap=None, ok=None, violations=[])
            t, more = args.budget / reps, ">"  # mean time per run is at least this
        finally:
            pool.terminate()
        exponent = np.log(t / prev[1]) / np.log(n / prev[0]) if prev else None
        prev = (n, t)
        scaling.append(dict(n=n, search=search, repeats=reps, seed=n, exponent=exponent,
                            stopped_after_budget=bool(more), **r))
        if more:
            print(f"{n:5d} {str(search):>7} {reps:5d} {'>' + format(t, '.3g'):>9} {'-':>9} {'-':>6}"
                  f" {'-':>5} {'>' + format(exponent, '.2f'):>9}", flush=True)
            break
        exp_txt = f"{exponent:9.2f}" if exponent is not None else f"{'-':>9}"
        print(f"{n:5d} {str(search):>7} {reps:5d} {t:9.3f} {r['total_time']:9.2f} {r['gap']:6.3f}"
              f" {str(r['ok']):>5} {exp_txt}", flush=True)
        for msg in r["violations"]:
            print(f"    seed {n}: violation: {msg}")
results["scaling"] = scaling
print("(targets: n = 1000 under 1 s; exponent close to 1)")

if args.json:
    print(json.dumps(results, indent=1))
