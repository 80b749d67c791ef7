"""``ocqs batch`` (server/batch.py): 200 seeded requests, some invalid, through the real command
as a subprocess: with local worker processes, and as Ray tasks on a local Ray instance
(``num_cpus=2``; real Ray, skipped only when the ``ray`` extra is not installed).

- 200 lines out, one per line in, in order: every plan is verified again on its pieces
  against its own line's request (an output out of order would miss that line's via-points);
- every invalid line (a row of the wrong length, a negative limit, a string as a number, a
  line that is not JSON) is an error object naming its field, and the batch goes on;
- the summary on stderr counts them and names the slowest lines; the exit status says some
  lines failed (2);
- the workers and Ray plan the same times as one process.
"""

from __future__ import annotations

import copy
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from planner.wire import PUMA_EXAMPLE
from server.batch import plan_line
from tests.helpers.responses import assert_response_verified

ROOT = Path(__file__).resolve().parents[2]
N_LINES = 200


def valid_request(rng: np.random.Generator) -> dict:
    """A kinematic problem of 1-4 joints and 2-6 via-points, no robot, no samples."""
    joints, n = int(rng.integers(1, 5)), int(rng.integers(2, 7))
    via = np.cumsum(rng.uniform(-1.0, 1.0, (n, joints)), axis=0)
    lim = lambda lo, hi: rng.uniform(lo, hi, joints).round(3).tolist()  # noqa: E731
    return {"robot": None, "via_points": via.round(4).tolist(), "sample_rate": 0,
            "continuity": "C2" if rng.random() < 0.2 else "C1",
            "mode": "unconstrained" if rng.random() < 0.2 else "constrained",
            "limits": {"velocity": lim(0.5, 2.0), "acceleration": lim(0.5, 3.0), "jerk": lim(1.0, 5.0)}}


def broken(rng: np.random.Generator, kind: str) -> tuple[str, str | None]:
    """An invalid line of ``kind`` and the field its error must name."""
    body = valid_request(rng)
    joints = len(body["via_points"][0])
    if kind == "row length":
        body["via_points"][1] = body["via_points"][1] + [0.5]
        return json.dumps(body), "via_points"
    if kind == "negative limit":
        j = int(rng.integers(joints))
        body["limits"]["acceleration"][j] = -1.0
        return json.dumps(body), f"limits.acceleration.{j}"
    if kind == "string number":
        body["limits"]["jerk"][0] = str(body["limits"]["jerk"][0])
        return json.dumps(body), "limits.jerk.0"
    return json.dumps(body)[:-7], None  # cut short: not JSON, no field to name


KINDS = ("row length", "negative limit", "string number", "not json")


def requests_file(tmp_path: Path, seed: int = 2026) -> tuple[Path, list]:
    """The input file; per line, ``("ok", body)`` or ``("error", field)``."""
    rng = np.random.default_rng(seed)
    lines, expected = [], []
    for i in range(N_LINES):
        if i % 9 == 4:
            text, field = broken(rng, KINDS[(i // 9) % len(KINDS)])
            lines.append(text)
            expected.append(("error", field))
        else:
            body = valid_request(rng)
            lines.append(json.dumps(body))
            expected.append(("ok", body))
    path = tmp_path / "requests.jsonl"
    path.write_text("\n".join(lines) + "\n")
    return path, expected


def run_batch(tmp_path: Path, *args: str) -> tuple[subprocess.CompletedProcess, list[dict], list]:
    requests, expected = requests_file(tmp_path)
    out = tmp_path / "results.jsonl"
    proc = subprocess.run([sys.executable, "-m", "server", "batch", str(requests), "-o", str(out), *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=1800)
    assert proc.returncode in (0, 2), proc.stderr[-3000:]
    results = [json.loads(line) for line in out.read_text().splitlines()]
    return proc, results, expected


def assert_the_batch(proc, results: list[dict], expected: list) -> None:
    """Every line answered in order: plans verified against their own request, errors naming the field."""
    assert len(results) == N_LINES == len(expected)
    n_errors = sum(kind == "error" for kind, _ in expected)
    assert 0 < n_errors < N_LINES
    for number, (result, (kind, what)) in enumerate(zip(results, expected), start=1):
        if kind == "ok":
            assert "error" not in result, (number, result)
            assert_response_verified(result, what)
            assert len(result["id"]) == 32
        else:
            assert set(result) == {"error"}, (number, result)
            err = result["error"]
            assert err["status"] == 422 and err["field"] == what, (number, err)
            assert err["detail"]
    summary = re.search(r"ocqs batch: (\d+) lines in [\d.]+ s: (\d+) ok, (\d+) errors \((\d+) x 422\)", proc.stderr)
    assert summary, proc.stderr[-2000:]
    assert [int(g) for g in summary.groups()] == [N_LINES, N_LINES - n_errors, n_errors, n_errors]
    slowest = re.search(r"slowest: (.*)", proc.stderr).group(1)
    numbers = [int(n) for n in re.findall(r"line (\d+) \(", slowest)]
    assert len(numbers) == 5 and len(set(numbers)) == 5 and all(1 <= n <= N_LINES for n in numbers)
    assert proc.returncode == 2  # some lines are errors


def total_times(results: list[dict]) -> list:
    return [r.get("total_time") for r in results]


@pytest.fixture(scope="module")
def one_process(tmp_path_factory):
    """The batch in one process (``--workers 1``): the reference for the others."""
    proc, results, expected = run_batch(tmp_path_factory.mktemp("one"), "--workers", "1")
    return proc, results, expected


def test_a_batch_in_one_process_answers_every_line_in_order(one_process):
    assert_the_batch(*one_process)


def test_a_batch_on_worker_processes_answers_every_line_in_order(tmp_path, one_process):
    proc, results, expected = run_batch(tmp_path, "--workers", "2")
    assert_the_batch(proc, results, expected)
    assert total_times(results) == total_times(one_process[1])  # the same plans, wherever computed


@pytest.mark.ray
def test_a_batch_on_a_local_ray_instance_answers_every_line_in_order(tmp_path, one_process):
    pytest.importorskip("ray", reason="the ray extra is not installed (pip install 'ocqs[ray]'; make test installs it)")
    proc, results, expected = run_batch(tmp_path, "--ray", "auto", "--workers", "2")
    assert_the_batch(proc, results, expected)
    assert total_times(results) == total_times(one_process[1])


def test_the_progress_bar_goes_to_stderr_and_quiet_turns_it_off(one_process, tmp_path):
    assert f"{N_LINES}/{N_LINES}" in one_process[0].stderr  # tqdm's last state
    requests = tmp_path / "two.jsonl"
    requests.write_text(json.dumps(valid_request(np.random.default_rng(1))) + "\n")
    proc = subprocess.run([sys.executable, "-m", "server", "batch", str(requests), "-o", "-", "--workers", "1",
                           "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "1/1" not in proc.stderr and "ocqs batch: 1 lines" in proc.stderr
    assert_response_verified(json.loads(proc.stdout), json.loads(requests.read_text()))


# ---- one line, in process -------------------------------------------------------------


def test_a_line_is_planned_as_post_plan_plans_it():
    body = copy.deepcopy(PUMA_EXAMPLE)
    result = plan_line(json.dumps(body), 100_000)
    assert (result.status, result.ok) == (200, True)
    out = json.loads(result.text)
    assert_response_verified(out, body)
    assert abs(out["total_time"] - 13.418) < 5e-4  # the report's case, as the README gives it


def test_an_infeasible_or_oversampled_line_is_an_error_line():
    body = copy.deepcopy(PUMA_EXAMPLE)
    body["sample_rate"] = 10_000  # 13.9 s at 10 kHz: over the 100000 samples allowed
    err = json.loads(plan_line(json.dumps(body), 100_000).text)["error"]
    assert err["status"] == 422 and err["field"] == "sample_rate"
    assert plan_line("[1, 2]", 100_000).status == 422  # JSON, but not a request
    assert json.loads(plan_line("", 100_000).text)["error"]["field"] is None  # an empty line too


def test_a_line_with_several_errors_names_each():
    body = copy.deepcopy(PUMA_EXAMPLE)
    body["limits"]["velocity"][0] = -1
    body["limits"]["jerk"][2] = "fast"
    err = json.loads(plan_line(json.dumps(body), 100_000).text)["error"]
    assert err["field"] == "limits.velocity.0"
    assert [e["field"] for e in err["errors"]] == ["limits.velocity.0", "limits.jerk.2"]
