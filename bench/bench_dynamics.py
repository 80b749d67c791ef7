"""Joint torques (RNEA) along a 15 s plan sampled at 1 kHz: Python loop vs batched Pinocchio.

Run:  .venv/bin/python bench/bench_dynamics.py [--repeats R] [--json]

The trajectory is the report's PUMA 600 plan (Table 1 via-points, Table 2 limits, constrained
mode with search) re-timed to last exactly 15 s (t -> K t, so qd/K and qdd/K^2 on the same
path, eq. 54): 15001 samples of 6 joints. Samples are evaluated once before the timers;
each variant is then timed on the same (15001, 6) arrays:

- loop:        a Python loop over pinocchio.rnea into a preallocated array;
- batched:     planner.dynamics.joint_torques (one pinocchio.rneaInParallel call, a fresh
               single-threaded ModelPool built inside the timer);
- Dynamics(T): planner.dynamics.Dynamics with a pool of T threads built before the timer,
               for T = 1 and, if the machine has more cores, os.cpu_count();
- gravity loop / batched: c(q) by computeGeneralizedGravity per sample vs gravity_torques;
- profile:     torque_profile, i.e. trajectory evaluation (3 x evaluate) plus torques.

Timing: median (and minimum) of time.perf_counter() over R runs, with the median process
CPU time beside it: on a loaded machine wall time exceeds CPU time. The load average is
printed first. The issue's target (printed, not asserted): well under 50 ms.
"""

import argparse
import json
import os
import statistics
import time

import numpy as np
import pinocchio as pin
import puma

from planner import dynamics
from planner.plan import plan
from planner.problem import Problem
from planner.robots import load_model

parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--repeats", type=int, default=21, help="runs per variant (default 21)")
parser.add_argument("--json", action="store_true", help="also print the results as JSON")
args = parser.parse_args()

VIA, LIMITS = puma.VIA, puma.limits()
DURATION, RATE = 15.0, 1000.0  # s, Hz: the "15 s plan at 1 kHz"

traj = plan(Problem(VIA, LIMITS)).trajectory
k = DURATION / traj.total_time  # time scale factor of the re-timing
t = np.arange(int(round(DURATION * RATE)) + 1) / RATE
q = traj.evaluate(t / k, 0)
qd = traj.evaluate(t / k, 1) / k
qdd = traj.evaluate(t / k, 2) / k**2

model = load_model("puma600")
data = model.createData()


def loop_rnea():
    out = np.empty_like(q)
    for i in range(len(q)):
        out[i] = pin.rnea(model, data, q[i], qd[i], qdd[i])
    return out


def loop_gravity():
    out = np.empty_like(q)
    for i in range(len(q)):
        out[i] = pin.computeGeneralizedGravity(model, data, q[i])
    return out


def timed(f):
    f()  # warm-up
    wall, cpu = [], []
    for _ in range(args.repeats):
        w, c = time.perf_counter(), time.process_time()
        f()
        wall.append(time.perf_counter() - w)
        cpu.append(time.process_time() - c)
    return {"median_ms": 1e3 * statistics.median(wall), "min_ms": 1e3 * min(wall),
            "cpu_median_ms": 1e3 * statistics.median(cpu)}


ref = loop_rnea()
variants = {
    "loop (pinocchio.rnea per sample)": loop_rnea,
    "batched (joint_torques, fresh pool)": lambda: dynamics.joint_torques(model, data, q, qd, qdd),
}
threads = sorted({1, os.cpu_count() or 1})
for n in threads:
    dyn = dynamics.Dynamics(model, threads=n)
    assert np.array_equal(dyn.torques(q, qd, qdd), ref), "batched RNEA differs from the loop"
    variants[f"Dynamics(threads={n})"] = lambda d=dyn: d.torques(q, qd, qdd)
variants["gravity loop (computeGeneralizedGravity)"] = loop_gravity
variants["gravity batched (gravity_torques)"] = lambda: dynamics.gravity_torques(model, data, q)
variants["profile (torque_profile incl. evaluate)"] = (
    lambda: dynamics.torque_profile(model, data, traj, RATE * k))  # same sample count as above

print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; pinocchio {pin.__version__}")
print(f"PUMA plan {traj.total_time:.3f} s re-timed to {DURATION} s: {len(t)} samples x {model.nv} joints;"
      f" {args.repeats} runs each")
print(f"{'variant':44s} {'median ms':>10s} {'min ms':>8s} {'cpu ms':>8s}")
results = {}
for name, f in variants.items():
    r = results[name] = timed(f)
    print(f"{name:44s} {r['median_ms']:10.2f} {r['min_ms']:8.2f} {r['cpu_median_ms']:8.2f}")
print("target: well under 50 ms")
if args.json:
    print(json.dumps({"samples": len(t), "joints": model.nv, "results": results}, indent=1))
