"""Dependencies: the state the lifespan made, taken from the app (no module globals)."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import Depends, HTTPException, Request

from .config import Settings
from .services.auth import OWNER_SCOPE_KEY
from .services.planning import PlanningPool
from .services.store import OwnedPlans, PlanStore


def get_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_pool(request: Request) -> PlanningPool:
    return request.app.state.pool


def get_store(request: Request) -> PlanStore | OwnedPlans:
    """The plans the caller may see and add to: all of them when the service has no keys, the
    caller's own (their key's) when it has."""
    store: PlanStore = request.app.state.store
    if not request.app.state.settings.api_keys:
        return store
    owner = request.scope.get(OWNER_SCOPE_KEY)
    if owner is None:  # a public path asking for plans: never hand out everyone's
        raise HTTPException(401, "this service needs an API key: send the header 'Authorization: Bearer KEY'",
                            headers={"WWW-Authenticate": "Bearer"})
    return store.view(owner)


def get_all_plans(request: Request) -> PlanStore:
    """The whole store, whoever made the plans: for counts (``/health``), never for contents."""
    return request.app.state.store


def get_viewer(request: Request):
    """The running viewer (:class:`viewer.PlanViewer`), or None when it is off."""
    return getattr(request.app.state, "viewer", None)


SettingsDep = Annotated[Settings, Depends(get_settings)]
PoolDep = Annotated[PlanningPool, Depends(get_pool)]
StoreDep = Annotated[PlanStore | OwnedPlans, Depends(get_store)]
AllPlansDep = Annotated[PlanStore, Depends(get_all_plans)]
ViewerDep = Annotated[Any, Depends(get_viewer)]
