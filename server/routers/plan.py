"""``POST /plan``: the wire contract of ``docs/api-contract.md`` (version 1)."""

from __future__ import annotations

import asyncio
import uuid
from typing import Annotated

from fastapi import APIRouter, Body, Request, Response

from planner.wire import PUMA_EXAMPLE, PlanRequest
from planner.wire.request import UrdfRobotModel

from ..deps import PoolDep, SettingsDep, StoreDep, ViewerDep
from ..schemas import ErrorMessage, PlanResult, ValidationErrors
from ..services.planning import answer_plan

router = APIRouter(tags=["planning"])

_EXAMPLES = {
    "puma600_report": {
        "summary": "PUMA 600, the report's case",
        "description": "Zalzala & Morris (1988): Table 1 via-points, Table 2 limits, constrained mode, search on.",
        "value": PUMA_EXAMPLE,
    }
}


@router.post(
    "/plan",
    response_model=PlanResult,
    summary="Plan a minimum-time trajectory through the via-points",
    responses={
        200: {"description": "The plan, verified (see report.checks)",
              "headers": {"X-Plan-Id": {"description": "id of the kept plan: GET /plans/{id}",
                                        "schema": {"type": "string"}}}},
        413: {"model": ErrorMessage, "description": "The request body is over the size limit"},
        422: {"model": ValidationErrors | ErrorMessage,
              "description": "Malformed request (a detail list naming each field) or infeasible problem "
                             "(a detail message)"},
        503: {"model": ErrorMessage, "description": "Planning took longer than the time budget, or the server is busy",
              "headers": {"Retry-After": {"description": "seconds", "schema": {"type": "string"}}}},
    },
)
async def post_plan(req: Annotated[PlanRequest, Body(openapi_examples=_EXAMPLES)], request: Request, pool: PoolDep,
                    store: StoreDep, settings: SettingsDep, viewer: ViewerDep) -> Response:
    """Plan, verify and return the trajectory. The response is the contract's `PlanResponse`
    plus the `id` under which the plan is kept (also in the `X-Plan-Id` header)."""
    plan_id = uuid.uuid4().hex
    # gzip (for a client that accepts it, Starlette's rule) in the planning worker, beside the
    # JSON: the main process serves every request and would otherwise compress every body
    accepts = "gzip" in request.headers.get("Accept-Encoding", "")
    answer = await pool.run(answer_plan, req, plan_id, settings.max_samples,
                            settings.gzip_min_bytes if accepts else 0, gone=request.is_disconnected)
    stored = answer.stored
    await asyncio.to_thread(store.put, stored)  # a slow store (SQLite, Redis) never holds the event loop
    if isinstance(req.robot, UrdfRobotModel):  # its plan's page can show it after a restart too
        await asyncio.to_thread(request.app.state.robots.remember, req.robot_info, req.robot.model_dump())
    if viewer is not None and req.robot is not None:  # at once; the viewer thread reads it within a frame
        viewer.submit(stored.body, req, plan_id, req.robot_key)
    # The JSON (and its gzip) was made in the planning worker; return it as it is. A body with
    # its Content-Encoding set passes the GZipMiddleware untouched (which adds Vary to the others).
    headers = {"X-Plan-Id": plan_id, "Location": f"/plans/{plan_id}"}
    if answer.gzip is not None:
        headers |= {"Content-Encoding": "gzip", "Vary": "Accept-Encoding"}
    return Response(stored.body if answer.gzip is None else answer.gzip, media_type="application/json",
                    headers=headers)
