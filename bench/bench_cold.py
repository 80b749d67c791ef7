"""A cold start: one fresh process that plans the report's case and exits, as a user's script
or a CI job calls it.

Run:  .venv/bin/python bench/bench_cold.py [--rounds 9]

Rows, run in turn round by round (so that each sees the same load), wall time of the whole
process from its start to its exit, median and minimum:
- `python -m planner plan examples/puma600_report.json` with the kernels compiled ahead of time
  (the default once `make` or `python -m planner kernels build` has built them);
- the same with `OCQS_KERNELS=jit`: numba imported and every kernel loaded from its cache (the
  cache is warmed first, so no row compiles anything);
- `python -c "import numpy"`: the floor of any numpy program here;
- a TOPP-RA 0.6 process: import toppra, its seidel solve of the same via-points (v + a, a
  not-a-knot spline, 1000 grid points), the duration printed.
The issue's target (printed, not asserted): the ahead-of-time row at most 0.6 s.
"""

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
parser.add_argument("--rounds", type=int, default=9)
args = parser.parse_args()

TOPPRA = r"""
import json, numpy as np, toppra as ta, toppra.algorithm as algo, toppra.constraint as constraint
req = json.load(open("examples/puma600_report.json"))
via = np.deg2rad(np.array(req["via_points"], float))
V, A = np.deg2rad(req["limits"]["velocity"]), np.deg2rad(req["limits"]["acceleration"])
path = ta.SplineInterpolator(np.arange(len(via), dtype=float), via, bc_type="not-a-knot")
cons = [constraint.JointVelocityConstraint(np.vstack([-V, V]).T), constraint.JointAccelerationConstraint(np.vstack([-A, A]).T)]
traj = algo.TOPPRA(cons, path, gridpoints=np.linspace(0.0, path.duration, 1000), solver_wrapper="seidel").compute_trajectory(0, 0)
print(traj.duration)
"""

py = sys.executable
plan_cmd = [py, "-m", "planner", "plan", "examples/puma600_report.json", "--compact"]
rows = {
    "ocqs plan, ahead of time": (plan_cmd, {}),
    "ocqs plan, OCQS_KERNELS=jit": (plan_cmd, {"OCQS_KERNELS": "jit"}),
    "python -c 'import numpy'": ([py, "-c", "import numpy"], {}),
    "TOPP-RA (seidel), same case": ([py, "-c", TOPPRA], {}),
}
mode = subprocess.run([py, "-m", "planner", "kernels", "status"], cwd=ROOT, capture_output=True, text=True).stdout
print(mode.strip())
if "aot" not in mode:
    print("the ahead-of-time module is not built for this source: python -m planner kernels build")


def run(cmd, extra) -> float:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}  # caches as a user's install has
    env.update(extra)
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if done.returncode != 0:
        raise SystemExit(f"{cmd[:4]} failed: {done.stderr[-2000:]}")
    return dt


for cmd, extra in rows.values():  # warm: the disk cache, numba's cache, the .pyc files
    run(cmd, extra)
times = {name: [] for name in rows}
for _ in range(args.rounds):
    for name, (cmd, extra) in rows.items():
        times[name].append(run(cmd, extra))
print(f"cold processes, {args.rounds} rounds in turn: wall time of the whole process [s]")
print(f"{'':34} {'median':>8} {'min':>8} {'/ TOPP-RA':>10}")
ref = statistics.median(times["TOPP-RA (seidel), same case"])
for name, ts in times.items():
    print(f"{name:34} {statistics.median(ts):8.3f} {min(ts):8.3f} {statistics.median(ts) / ref:10.2f}")
aot = statistics.median(times["ocqs plan, ahead of time"])
print(f"\ntarget: a cold plan of the report's case at most 0.6 s: {aot:.3f} s "
      f"({'met' if aot <= 0.6 else 'not met'})")
