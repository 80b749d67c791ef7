"""``GET /plans``, ``GET /plans/{id}`` and ``GET /plans/{id}/trajectory.csv``: the recent plans
kept by the service."""

from __future__ import annotations

import json
from typing import Annotated

from fastapi import APIRouter, HTTPException, Query, Response
from starlette.concurrency import run_in_threadpool

from planner.errors import InvalidProblem
from planner.wire import CSV_UNITS, trajectory_csv

from ..deps import StoreDep
from ..schemas import ErrorMessage, PlanList, PlanResult, ValidationErrors

router = APIRouter(tags=["plans"])


@router.get("/plans", response_model=PlanList, summary="The recent plans, newest first")
async def list_plans(store: StoreDep) -> PlanList:
    # store calls (SQLite, Redis) in a worker thread: a slow store never holds the event loop
    return PlanList(plans=await run_in_threadpool(store.summaries), capacity=store.capacity)


@router.get("/plans/{plan_id}", response_model=PlanResult, summary="A recent plan, as POST /plan returned it",
            responses={404: {"model": ErrorMessage, "description": "No such plan kept (unknown or dropped)"}})
async def get_plan(plan_id: str, store: StoreDep) -> Response:
    stored = await run_in_threadpool(store.get, plan_id)
    if stored is None:
        raise HTTPException(404, f"no plan {plan_id!r} is kept (only the last {store.capacity} are)")
    return Response(stored.body, media_type="application/json", headers={"X-Plan-Id": plan_id})


@router.get("/plans/{plan_id}/trajectory.csv", summary="A recent plan as CSV, radians and SI",
            response_class=Response,
            responses={200: {"content": {"text/csv": {}},
                             "description": "A header row (t, then per joint <joint>_position, _velocity, "
                                            "_acceleration, _jerk, and _effort with the plan's torque samples), then "
                                            "one row per sample instant, evaluated from the exact pieces; " + CSV_UNITS},
                       404: {"model": ErrorMessage, "description": "No such plan kept (unknown or dropped)"},
                       422: {"model": ValidationErrors | ErrorMessage,
                             "description": "A malformed rate (a detail list), or one too high for the plan's duration"}})
async def get_plan_csv(plan_id: str, store: StoreDep, rate: Annotated[float | None, Query(
        gt=0, le=10000, description="rows per second (Hz); default: the plan's own sample instants (100 Hz for a plan "
                                    "made without samples)")] = None) -> Response:
    """The plan's trajectory as CSV, in radians and SI whatever the request's units (as
    `joint_trajectory`): what a controller or a spreadsheet takes."""
    stored = await run_in_threadpool(store.get, plan_id)
    if stored is None:
        raise HTTPException(404, f"no plan {plan_id!r} is kept (only the last {store.capacity} are)")
    try:
        text = await run_in_threadpool(lambda: trajectory_csv(json.loads(stored.body), rate))
    except InvalidProblem as exc:
        raise HTTPException(422, str(exc)) from exc
    return Response(text, media_type="text/csv; charset=utf-8; header=present",
                    headers={"X-Plan-Id": plan_id, "X-Units": "SI: rad, rad/s, rad/s^2, rad/s^3, N m; t in s",
                             "Content-Disposition": f'inline; filename="{plan_id}.csv"'})
