"""The library's command line: ``python -m planner plan REQUEST.json``.

Prints the response JSON of the API contract (``--format json``, the default), the plan
as CSV (``--format csv``: radians and SI, the columns of ``GET /plans/{id}/trajectory.csv``)
or its ROS 2 ``trajectory_msgs/msg/JointTrajectory`` as JSON (``--format ros2``);
``--table`` prints the per-joint bookkeeping of the report's Table 3 instead, with the
total time, the lower bound and the checks. Exit status 0: planned and verified; 1: planned but the verifier found a violation
(a bug); 2: a bad or infeasible request, with the field and the reason on stderr. It needs
nothing but the planner: the application's ``ocqs`` command (``server.cli``: plan with
``--html``, serve, view) builds on it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from collections.abc import Callable

from pydantic import ValidationError

from .errors import PlannerError
from .wire import PlanRequest, PlanResponse, plan_request, ros2_message, trajectory_csv

FORMATS = ("json", "csv", "ros2")


def format_table(resp: PlanResponse) -> str:
    rows = resp.report.per_joint
    head = ("joint", "assumed", "initial", "phases", "paths", "minimized", "compensated", "vanished", "stops")
    lines = ["%-8s %9s %9s %7s %6s %10s %12s %9s %6s" % head]
    for name, r in zip(resp.joint_names, rows):
        lines.append("%-8s %9.3f %9.3f %7d %6d %10.3f %12.3f %9d %6d" % (
            name, r.assumed_time, r.initial_time, r.search_phases, r.searched_paths, r.minimized_time,
            r.compensated_time, r.vanished_intervals, r.stop_pairs))
    rep = resp.report
    lines.append("")
    lines.append(f"total time   {resp.total_time:.3f} s ({resp.mode})")
    kind = "v+a+j" if resp.continuity == "C2" else "v+a"
    per_joint = max(rep.lower_bound_per_joint)
    sync = rep.lower_bound_synchronised
    which = (f"synchronised; per joint {per_joint:.3f} s" if sync is not None and sync >= per_joint
             else f"per joint, {kind}" + ("" if sync is None else f"; synchronised {sync:.3f} s"))
    lines.append(f"lower bound  {rep.lower_bound:.3f} s ({which}); gap {rep.gap:.3f}")
    worst = {k: max(v) for k, v in dataclasses.asdict(rep.checks.max_ratio).items() if v}
    lines.append("checks       " + ("ok" if rep.checks.ok else "FAILED") + "; max |x|/limit: " +
                 ", ".join(f"{k} {v:.4f}" for k, v in worst.items()))
    for v in rep.checks.violations:
        lines.append("  violation: " + v)
    if rep.timing is not None:
        lines.append(f"timing       planned {rep.timing.planned_time:.6f} s, slowed down {rep.timing.dilation:.9f}x "
                     f"to {resp.total_time:.6f} s")
    lines.append(f"compute      {rep.compute_ms:.1f} ms")
    r = rep.refine
    if r is not None:
        what = (f"{r.ocqs_time:.3f} s -> {r.refined_time:.3f} s, {r.gain:.3f} s saved" if r.kept == "refined"
                else f"OCQS's {r.ocqs_time:.3f} s kept: {r.reason}")
        lines.append(f"refinement   {what} ({r.compute_ms:.0f} ms, {r.iterations} IPOPT iterations, "
                     f"{r.steps} steps per stretch)")
    return "\n".join(lines)


def error_text(exc: Exception) -> str:
    if isinstance(exc, ValidationError):
        parts = []
        for e in exc.errors():
            loc = ".".join(str(x) for x in e["loc"]) or "request"
            parts.append(f"{loc}: {e['msg']}")
        return "invalid request:\n  " + "\n  ".join(parts)
    return f"cannot plan: {exc}"


def read_request(path: str) -> dict | None:
    """The JSON of a request file, or None after saying why on stderr."""
    try:
        with open(path, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        print(f"error: cannot read {path}: {exc}", file=sys.stderr)
        return None


def cmd_plan(args, html: Callable[[PlanRequest, PlanResponse, str], None] | None = None) -> int:
    """Plan a request file; ``html(request, response, path)`` writes ``--html`` when the
    application offers it."""
    payload = read_request(args.request)
    if payload is None:
        return 2
    try:
        req = PlanRequest.model_validate(payload)
        resp = plan_request(req)
    except (ValidationError, PlannerError) as exc:
        print("error: " + error_text(exc), file=sys.stderr)
        return 2
    if getattr(args, "html", None) and html is not None:
        html(req, resp, args.html)
    fmt = getattr(args, "format", "json")
    if args.table:
        print(format_table(resp))
    elif fmt == "csv":
        sys.stdout.write(trajectory_csv(resp.model_dump(mode="json")))
    elif fmt == "ros2":
        try:
            msg = ros2_message(resp)
        except PlannerError as exc:
            print("error: " + error_text(exc), file=sys.stderr)
            return 2
        print(json.dumps(msg, indent=None if args.compact else 1))
    else:
        print(resp.model_dump_json(indent=None if args.compact else 1))
    return 0 if resp.report.checks.ok else 1


def add_plan_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("request", help="request JSON file (see the API contract)")
    p.add_argument("--table", action="store_true", help="print the Table 3 bookkeeping instead of JSON")
    p.add_argument("--format", choices=FORMATS, default="json",
                   help="json: the response (default); csv: t and per joint position, velocity, acceleration, jerk "
                        "(and effort), radians and SI, at the plan's samples; ros2: joint_trajectory, the ROS 2 "
                        "trajectory_msgs/msg/JointTrajectory, as JSON")
    p.add_argument("--compact", action="store_true", help="JSON on one line")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m planner", description="Minimum-time joint trajectories (OCQS), "
                                "verified.")
    sub = p.add_subparsers(dest="command", required=True)
    add_plan_arguments(sub.add_parser("plan", help="plan a request file and print the response (JSON, CSV or ROS 2)"))
    k = sub.add_parser("kernels", help="the compiled kernels: build the ahead-of-time module for this source, say "
                       "which are in use (status), or record the argument types a pytest run calls them with")
    k.add_argument("action", choices=("build", "status", "record"))
    k.add_argument("pytest_args", nargs=argparse.REMAINDER, help="for record: pytest's arguments")
    args = p.parse_args(argv)
    if args.command == "kernels":
        from . import compiled

        return compiled.main([args.action, *args.pytest_args])
    return cmd_plan(args)
