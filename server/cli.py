"""The application's command line: ``ocqs plan|serve|view|batch``.

``ocqs plan REQUEST.json`` is the library's ``python -m planner plan`` (``--format
json|csv|ros2``) with ``--html OUT.html`` (the animation as one offline HTML file); ``ocqs
serve`` runs the HTTP service; ``ocqs view PLAN.json`` shows a saved plan in the 3D viewer; ``ocqs batch REQUESTS.jsonl -o
RESULTS.jsonl`` plans one request per line (:mod:`server.batch`). The viewer is imported inside its
subcommands only.
"""

from __future__ import annotations

import argparse
import json
import sys

from pydantic import ValidationError

from planner.cli import add_plan_arguments, cmd_plan, error_text
from planner.errors import PlannerError
from planner.wire import PlanRequest, PlanResponse, plan_request


def write_html(req: PlanRequest, resp: PlanResponse, path: str) -> None:
    from viewer import export_html, load_plan

    html = export_html(load_plan(resp.model_dump(mode="json"), req))
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(html)
    print(f"wrote {path} ({len(html) / 1e6:.1f} MB): open it in a browser, no server needed", file=sys.stderr)


def cmd_serve(args) -> int:
    from . import serve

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
        print("error: " + error_text(exc), file=sys.stderr)
        return 2
    if "pieces" not in payload:  # a request, not a response: plan it
        try:
            request = PlanRequest.model_validate(payload)
            payload = plan_request(request).model_dump(mode="json")
        except (ValidationError, PlannerError) as exc:
            print("error: " + error_text(exc), file=sys.stderr)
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
    pl = sub.add_parser("plan", help="plan a request file and print the response (JSON, CSV or ROS 2)")
    add_plan_arguments(pl)
    pl.add_argument("--html", metavar="OUT.html", default=None,
                    help="also write the plan's animation as one self-contained HTML file (plays offline)")
    pl.set_defaults(func=lambda args: cmd_plan(args, write_html))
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
    from .batch import add_batch_arguments, cmd_batch

    bt = sub.add_parser("batch", help="plan one request per line of a JSON Lines file, in order, one result per line")
    add_batch_arguments(bt)
    bt.set_defaults(func=cmd_batch)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.func(args)
