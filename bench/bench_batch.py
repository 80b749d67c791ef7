"""``ocqs batch`` on 200 seeded problems: one process, two worker processes, and Ray.

    .venv/bin/python bench/bench_batch.py                 # 200 lines, --workers 1 / --workers 2 / --ray auto
    .venv/bin/python bench/bench_batch.py --lines 1000 --workers 4

The problems: 1-4 joints, 2-6 via-points of a random walk, no robot, no samples, C1 (C2 one
in five), one line in nine invalid (as in tests/server/test_batch.py). Each mode runs the
real command as a subprocess; printed per mode: the wall time of the whole command (Python's
start, the workers' or Ray's start, the plans), the batch's own time from its summary (the
plans and the workers' start, without the interpreter's), the lines that are verified plans,
and both times as ratios to the one-process run. ``--ray auto`` starts a local Ray instance of
``--workers`` CPUs (or joins a running one) and needs the ray extra. Run it on an otherwise
idle machine: with two cores, two workers can at best halve the time.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def request(rng: np.random.Generator) -> dict:
    joints, n = int(rng.integers(1, 5)), int(rng.integers(2, 7))
    via = np.cumsum(rng.uniform(-1.0, 1.0, (n, joints)), axis=0)
    lim = lambda lo, hi: rng.uniform(lo, hi, joints).round(3).tolist()  # noqa: E731
    return {"robot": None, "via_points": via.round(4).tolist(), "sample_rate": 0,
            "continuity": "C2" if rng.random() < 0.2 else "C1",
            "mode": "unconstrained" if rng.random() < 0.2 else "constrained",
            "limits": {"velocity": lim(0.5, 2.0), "acceleration": lim(0.5, 3.0), "jerk": lim(1.0, 5.0)}}


def write_requests(path: Path, lines: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    out = []
    for i in range(lines):
        body = request(rng)
        if i % 9 == 4:
            body["limits"]["acceleration"][0] = -1.0
        out.append(json.dumps(body))
    path.write_text("\n".join(out) + "\n")


def run(requests: Path, results: Path, *args: str) -> tuple[float, float, int]:
    """Wall time of the command, the batch's own time (its summary), verified plans."""
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "server", "batch", str(requests), "-o", str(results), "--quiet",
                           *args], cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - start
    m = re.search(r"lines in ([\d.]+) s: (\d+) ok", proc.stderr)
    if proc.returncode not in (0, 2) or m is None:
        raise SystemExit(f"ocqs batch {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    verified = sum(1 for line in results.read_text().splitlines()
                   if json.loads(line).get("report", {}).get("checks", {}).get("ok"))
    assert verified == int(m.group(2)), (verified, m.group(2))
    return wall, float(m.group(1)), verified


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--lines", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--no-ray", action="store_true", help="skip the Ray run")
    args = ap.parse_args()
    modes = [("one process", ["--workers", "1"]), (f"--workers {args.workers}", ["--workers", str(args.workers)])]
    if not args.no_ray:
        try:
            import ray  # noqa: F401
        except ImportError:
            print("(ray is not installed: pip install 'ocqs[ray]'; the Ray run is skipped)")
        else:
            modes.append(("--ray auto", ["--ray", "auto", "--workers", str(args.workers)]))
    with tempfile.TemporaryDirectory() as tmp:
        requests = Path(tmp) / "requests.jsonl"
        write_requests(requests, args.lines, args.seed)
        rows = [(name, *run(requests, Path(tmp) / "results.jsonl", *flags)) for name, flags in modes]
    base_wall, base_batch = rows[0][1], rows[0][2]
    print(f"ocqs batch, {args.lines} lines (1 in 9 invalid), seed {args.seed}")
    print(f"{'mode':<14} {'command s':>10} {'batch s':>9} {'verified':>9} {'command / one':>14} {'batch / one':>12}")
    for name, wall, batch, verified in rows:
        print(f"{name:<14} {wall:>10.2f} {batch:>9.2f} {verified:>9d} {wall / base_wall:>14.3f} {batch / base_batch:>12.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
