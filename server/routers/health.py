"""``GET /health``: liveness, version, viewer port, plan counts. Never waits for planning."""

from __future__ import annotations

from fastapi import APIRouter
from starlette.concurrency import run_in_threadpool

from .. import __version__
from ..deps import AllPlansDep, PoolDep, ViewerDep
from ..schemas import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, summary="Is the service up")
async def health(pool: PoolDep, store: AllPlansDep, viewer: ViewerDep) -> Health:
    # The port the viewer really bound: viser takes the next free one when the asked one is busy.
    stored = await run_in_threadpool(len, store)  # the store's count, off the event loop (SQLite, Redis)
    return Health(status="ok", version=__version__, viewer_port=viewer.port if viewer is not None else None,
                  plans_stored=stored, plans_running=pool.running, plans_waiting=pool.waiting)
