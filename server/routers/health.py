"""``GET /health``: liveness, version, viewer port, plan counts. Never waits for planning."""

from __future__ import annotations

from fastapi import APIRouter

from .. import __version__
from ..deps import PoolDep, SettingsDep, StoreDep
from ..schemas import Health

router = APIRouter(tags=["health"])


@router.get("/health", response_model=Health, summary="Is the service up")
async def health(settings: SettingsDep, pool: PoolDep, store: StoreDep) -> Health:
    return Health(status="ok", version=__version__, viewer_port=settings.viewer_port if settings.viewer else None,
                  plans_stored=len(store), plans_running=pool.running, plans_waiting=pool.waiting)
