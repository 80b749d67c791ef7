"""``GET /plans`` and ``GET /plans/{id}``: the recent plans kept in memory."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Response

from ..deps import StoreDep
from ..schemas import ErrorMessage, PlanList, PlanResult

router = APIRouter(tags=["plans"])


@router.get("/plans", response_model=PlanList, summary="The recent plans, newest first")
async def list_plans(store: StoreDep) -> PlanList:
    return PlanList(plans=store.summaries(), capacity=store.capacity)


@router.get("/plans/{plan_id}", response_model=PlanResult, summary="A recent plan, as POST /plan returned it",
            responses={404: {"model": ErrorMessage, "description": "No such plan kept (unknown or dropped)"}})
async def get_plan(plan_id: str, store: StoreDep) -> Response:
    stored = store.get(plan_id)
    if stored is None:
        raise HTTPException(404, f"no plan {plan_id!r} is kept (only the last {store.capacity} are)")
    return Response(stored.body, media_type="application/json", headers={"X-Plan-Id": plan_id})
