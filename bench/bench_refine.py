"""The refinement (``refine: true``) on the report's PUMA 600 case, in one run.

For C1 and C2, constrained and unconstrained, prints OCQS alone, OCQS + refinement (the
solve warm-started from OCQS's plan) and a cold start of the same refinement from uniform
timing (equal stretch durations summing to the assumed time, straight lines), with their
totals, the verifier's verdict and the compute times (the plans: minimum of the repeats;
the warm and cold solves: run in turns, median of three times as many), and the
constrained results against the general NLP's optimum measured with casadi + IPOPT
(13.151 s C1, 16.032 s C2; docs/REPRODUCTION.md).

    .venv/bin/python bench/bench_refine.py [--repeats 5]
"""

import argparse
import time

import numpy as np
from puma import VIA, limits

from planner import Problem, plan, refine
from planner.checks.verify import verify

OPTIMUM = {"C1": 13.151, "C2": 16.032}


def best_of(fn, repeats):
    out, ts = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return out, min(ts) * 1e3


def interleaved(fns, repeats):
    """Run the functions in turns (so that the machine's load falls on all alike); their
    last results and their median times in ms."""
    ts = [[] for _ in fns]
    outs = [None] * len(fns)
    for _ in range(repeats):
        for i, fn in enumerate(fns):
            t0 = time.perf_counter()
            outs[i] = fn()
            ts[i].append(time.perf_counter() - t0)
    return outs, [float(np.median(t)) * 1e3 for t in ts]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    print(f"PUMA 600, report case; plan times: minimum of {args.repeats} runs; solve times: median of "
          f"{3 * args.repeats}, warm and cold in turns")
    print(f"{'':40s} {'T [s]':>8s} {'vs opt':>7s} {'ok':>5s} {'iter':>5s} {'ms':>8s}")
    ratios = []
    for cont in ("C1", "C2"):
        for mode in ("constrained", "unconstrained"):
            def problem(r=False):
                return Problem(VIA, limits(), mode=mode, continuity=cont, refine=r)

            plan(problem(True))  # compile, build the solver once for this shape
            base, ms0 = best_of(lambda: plan(problem()), args.repeats)
            ref, ms1 = best_of(lambda: plan(problem(True)), args.repeats)
            r = ref.refine
            lim = problem().limits
            T0 = np.full(VIA.shape[0] - 1, base.intervals.sum() / (VIA.shape[0] - 1))
            solve_args = (VIA, lim.velocity, lim.acceleration, lim.jerk, lim.lower, lim.upper)
            (warm, cold), (ms_w, ms_c) = interleaved(
                [lambda: refine.solve(*solve_args, continuity=cont, mode=mode, start=base.trajectory),
                 lambda: refine.solve(*solve_args, continuity=cont, mode=mode, T_guess=T0)], 3 * args.repeats)
            opt = OPTIMUM[cont] if mode == "constrained" else None

            def row(label, T, ok, it, ms):
                vs = f"{T / opt:7.4f}" if opt else f"{'':7s}"
                print(f"{label:40s} {T:8.3f} {vs} {str(ok):>5s} {it:>5} {ms:8.1f}")

            print(f"-- {cont} {mode}: lower bound {base.lower_bound:.3f} s")
            row("OCQS", base.total_time, base.verification.ok, "", ms0)
            row(f"OCQS + refine (kept: {r.kept})", ref.total_time, ref.verification.ok, r.iterations, ms1)
            row("  refine solve, warm from OCQS", warm.trajectory.total_time,
                verify(warm.trajectory, problem()).ok, warm.iterations, ms_w)
            row("  refine solve, cold from uniform timing", cold.trajectory.total_time,
                verify(cold.trajectory, problem()).ok, cold.iterations, ms_c)
            print(f"{'  warm / cold solve time':40s} {ms_w / ms_c:8.3f}   (iterations {warm.iterations} / {cold.iterations})"
                  f"; refined / lower bound {ref.total_time / base.lower_bound:.3f}")
            ratios.append(ms_w / ms_c)
    print(f"warm / cold solve time, geometric mean over the four cases: {float(np.exp(np.mean(np.log(ratios)))):.3f}")


if __name__ == "__main__":
    main()
