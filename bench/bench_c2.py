"""C2 mode (jerk-limited everywhere) on the report's PUMA 600 case, against references.

Prints, in one run: OCQS with continuity "C2" (constrained and unconstrained, alone and
with the refinement when the 'refine' extra is installed), the
jerk-aware lower bound (acceleration free at reversals), and Ruckig stopping at every
via-point (each stretch a synchronised multi-DoF rest-to-rest move under v, a, j limits).

    .venv/bin/python bench/bench_c2.py
"""

import time

import numpy as np
from puma import VIA, A, J, V, limits
from ruckig import InputParameter, Result, Ruckig, Trajectory

from planner import Problem, plan
from planner.refine import available


def ruckig_stop_and_go() -> float:
    N = VIA.shape[1]
    otg = Ruckig(N)
    total = 0.0
    for a, b in zip(VIA[:-1], VIA[1:]):
        inp = InputParameter(N)
        inp.current_position, inp.target_position = a.tolist(), b.tolist()
        inp.current_velocity = inp.current_acceleration = [0.0] * N
        inp.target_velocity = inp.target_acceleration = [0.0] * N
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = V.tolist(), A.tolist(), J.tolist()
        traj = Trajectory(N)
        assert otg.calculate(inp, traj) in (Result.Working, Result.Finished)
        total += traj.duration
    return total


def timed(mode, repeats=5, refine=False):
    plan(Problem(VIA, limits(), mode=mode, continuity="C2", refine=refine))  # compile / warm caches
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        p = plan(Problem(VIA, limits(), mode=mode, continuity="C2", refine=refine))
        ts.append(time.perf_counter() - t0)
    return p, float(np.median(ts)) * 1e3


def main():
    ref = ruckig_stop_and_go()
    print("PUMA 600, report case, C2 (acceleration continuous, |jerk| <= limit everywhere)")
    print(f"{'':34s} {'T [s]':>8s} {'bound':>8s} {'gap':>6s} {'ok':>5s} {'plan [ms]':>10s}")
    runs = [(m, False) for m in ("constrained", "unconstrained")]
    runs += [(m, True) for m in ("constrained", "unconstrained")] if available() else []
    for mode, refine in runs:
        p, ms = timed(mode, refine=refine)
        label = ("OCQS C2 + refine " if refine else "OCQS C2 ") + mode
        print(f"{label:34s} {p.total_time:8.3f} {p.lower_bound:8.3f} {p.gap:6.3f} {str(p.verification.ok):>5s} "
              f"{ms:10.1f}")
    bound = p.lower_bound
    print(f"{'Ruckig stop-and-go (v, a, j)':34s} {ref:8.3f} {bound:8.3f} {ref / bound:6.3f}")
    print(f"jerk-aware lower bound            {bound:8.3f}   (issue: about 13.60 s; aim 1.10x = {1.1 * bound:.2f} s)")


if __name__ == "__main__":
    main()
