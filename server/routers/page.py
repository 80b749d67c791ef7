"""The page at ``/`` (``static/``: plain HTML, CSS and JS, no external CDN) and the
links from it to the 3D viewer. Not part of the API contract: hidden from the OpenAPI document.

- ``GET /``: the planning page.
- ``GET /plans/{id}/view``: show that plan in the viewer and redirect there (404 if the
  viewer is off or the plan is not kept).
- ``GET /plans/{id}/animation.html``: the plan's offline animation, one self-contained HTML
  file (viser's scene serializer), as ``ocqs plan --html`` writes it.
"""

from __future__ import annotations

import json

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, RedirectResponse

import static

from ..deps import StoreDep, ViewerDep

STATIC = static.DIR  # the page's files: the top-level static/ folder, package data in the wheel

router = APIRouter(include_in_schema=False)


@router.get("/")
def index() -> FileResponse:
    return FileResponse(STATIC / "index.html", media_type="text/html")


@router.get("/plans/{plan_id}/view")
def view_plan(plan_id: str, request: Request, store: StoreDep, viewer: ViewerDep) -> RedirectResponse:
    if viewer is None:
        raise HTTPException(404, "the viewer is off (start the service with OCQS_VIEWER=1)")
    stored = store.get(plan_id)
    if stored is None:
        raise HTTPException(404, f"no plan {plan_id!r} is kept (only the last {store.capacity} are)")
    if stored.summary.robot is None:
        raise HTTPException(422, "a plan without a robot (robot null) has no arm to show")
    viewer.show(plan_id)
    return RedirectResponse(f"http://{request.url.hostname}:{viewer.port}/", 303)


@router.get("/plans/{plan_id}/animation.html")
def plan_animation(plan_id: str, store: StoreDep) -> HTMLResponse:
    # A `def` route: building the recording takes a few seconds of CPU, off the event loop.
    stored = store.get(plan_id)
    if stored is None:
        raise HTTPException(404, f"no plan {plan_id!r} is kept (only the last {store.capacity} are)")
    if stored.summary.robot is None:
        raise HTTPException(422, "a plan without a robot (robot null) has no arm to animate")
    from viewer import export_html, load_plan

    html = export_html(load_plan(json.loads(stored.body), plan_id=plan_id, robot=stored.summary.robot))
    return HTMLResponse(html, headers={"Content-Disposition": f'inline; filename="ocqs-{plan_id[:8]}.html"'})
