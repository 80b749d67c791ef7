"""Command line: ``python -m planner plan REQUEST.json`` (also ``ocqs plan``).

Prints the response JSON of the API contract; ``--table`` prints the per-joint
bookkeeping of the report's Table 3 instead, with the total time, the lower bound and the
checks; ``--html OUT.html`` also writes the animation as one offline HTML file. Exit status
2 on a bad or infeasible request, with the reason on stderr. ``ocqs serve`` runs the HTTP
service; ``ocqs view PLAN.json`` shows a saved plan in the 3D viewer. The web stack and the
viewer are imported inside their subcommands only.
"""

from __future__ import annotations

import argparse
import json
import sys

from pydantic import ValidationError

from .errors import PlannerError
from .schema import PlanRequest, PlanResponse, plan_request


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
    lines.append(f"lower bound  {rep.lower_bound:.3f} s ({kind}, rest-to-rest over monotone stretches); "
                 f"gap {rep.gap:.3f}")
    worst = {k: max(v) for k, v in rep.checks.max_ratio.model_dump().items() if v}
    lines.append("checks       " + ("ok" if rep.checks.ok else "FAILED") + "; max |x|/limit: " +
                 ", ".join(f"{k} {v:.4f}" for k, v in worst.items()))
    for v in rep.checks.violations:
        lines.append("  violation: " + v)
    lines.append(f"compute      {rep.compute_ms:.1f} ms")
    r = rep.refine
    if r is not None:
        what = (f"{r.ocqs_time:.3f} s -> {r.refined_time:.3f} s, {r.gain:.3f} s saved" if r.kept == "refined"
                else f"OCQS's {r.ocqs_time:.3f} s kept: {r.reason}")
        lines.append(f"refinement   {what} ({r.compute_ms:.0f} ms, {r.iterations} IPOPT iterations, "
                     f"{r.steps} steps per stretch)")
    return "\n".join(lines)


def _error_text(exc: Exception) -> str:
    if isinstance(exc, ValidationError):
        parts = []
        for e in exc.errors():
            loc = ".".join(str(x) for x in e["loc"]) or "request"
            parts.append(f"{loc}: {e['msg']}")
        return "invalid request:\n  " + "\n  ".join(parts)
    return f"cannot plan: {exc}"


def cmd_plan(args) -> int:
    try:
        with open(args.request, encoding="utf-8") as fh:
            payload = json.load(fh)
    except (OSError, json.JSONDecodeError) as exc:
        print(f"error: cannot read {args.request}: {exc}", file=sys.stderr)
        return 2
    try:
        req = PlanRequest.model_validate(payload)
        resp = plan_request(req)
    except (ValidationError, PlannerError) as exc:
        print("error: " + _error_text(exc), file=sys.stderr)
        return 2
    if args.html:
        # Imported here: the planner library itself never imports the viewer (viser).
        from viewer import export_html, load_plan

        html = export_html(load_plan(resp.model_dump(mode="json"), req))
        with open(args.html, "w", encoding="utf-8") as fh:
            fh.write(html)
        print(f"wrote {args.html} ({len(html) / 1e6:.1f} MB): open it in a browser, no server needed",
              file=sys.stderr)
    if args.table:
        print(format_table(resp))
    else:
        print(resp.model_dump_json(indent=None if args.compact else 1))
    return 0 if resp.report.checks.ok else 1


def cmd_serve(args) -> int:
    # Imported here so that the planner library itself never imports the web stack.
    from server import serve

    return serve(host=args.host, port=args.port)


def cmd_view(args) -> int:
    """Show a saved response of POST /plan (or plan a request file first) in the 3D viewer."""
    try:
        with open(args.plan, encoding="utf-8") as fh:
            payload = json.load(fh)
        request = None
        if args.request:
            with open(args.request, encoding="utf-8") as fh:
                request = PlanRequest.model_validate(json.load(fh))
    except (OSError, json.JSONDecodeError) as exc:
        print(f"error: cannot read {exc.filename or args.plan}: {exc}", file=sys.stderr)
        return 2
    except ValidationError as exc:
        print("error: " + _error_text(exc), file=sys.stderr)
        return 2
    if "pieces" not in payload:  # a request, not a response: plan it
        try:
            request = PlanRequest.model_validate(payload)
            payload = plan_request(request).model_dump(mode="json")
        except (ValidationError, PlannerError) as exc:
            print("error: " + _error_text(exc), file=sys.stderr)
            return 2
    import time

    from viewer import PlanViewer

    viewer = PlanViewer(host=args.host, port=args.port)
    try:
        viewer.submit(payload, request, payload.get("id") or "saved-plan", args.robot)
        print(f"viewer on http://{args.host}:{viewer.port}/ (Ctrl-C to stop)", file=sys.stderr, flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        return 0
    finally:
        viewer.close()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="ocqs", description="Minimum-time joint trajectories (OCQS), verified.")
    sub = p.add_subparsers(dest="command", required=True)
    pl = sub.add_parser("plan", help="plan a request file and print the response JSON")
    pl.add_argument("request", help="request JSON file (see the API contract)")
    pl.add_argument("--table", action="store_true", help="print the Table 3 bookkeeping instead of JSON")
    pl.add_argument("--compact", action="store_true", help="JSON on one line")
    pl.add_argument("--html", metavar="OUT.html", default=None,
                    help="also write the plan's animation as one self-contained HTML file (plays offline)")
    pl.set_defaults(func=cmd_plan)
    sv = sub.add_parser("serve", help="run the HTTP service (POST /plan) with uvicorn")
    sv.add_argument("--host", default=None, help="address to bind (default: OCQS_HOST, else 127.0.0.1)")
    sv.add_argument("--port", type=int, default=None, help="port to bind (default: OCQS_PORT, else 8000)")
    sv.set_defaults(func=cmd_serve)
    vw = sub.add_parser("view", help="show a saved plan (response JSON, or a request to plan) in the 3D viewer")
    vw.add_argument("plan", help="a response of POST /plan saved as JSON (or a request file: it is planned first)")
    vw.add_argument("--request", default=None, help="the request of that response, for the limits drawn "
                    "(without it they are read back from report.checks.max_ratio)")
    vw.add_argument("--robot", default=None, help="robot name (default: the one whose joint names match)")
    vw.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    vw.add_argument("--port", type=int, default=8080, help="port (default 8080; the next free one if busy)")
    vw.set_defaults(func=cmd_view)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)
