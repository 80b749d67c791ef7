"""The app factory, its lifespan, and ``serve`` (what ``ocqs serve`` runs)."""

from __future__ import annotations

import asyncio
import json
import logging
import sqlite3
import sys
from contextlib import asynccontextmanager

from fastapi import FastAPI
from fastapi.middleware.cors import CORSMiddleware
from fastapi.middleware.gzip import GZipMiddleware
from fastapi.staticfiles import StaticFiles
from pydantic import ValidationError

from planner.robots import add_resolver, get_robot, remove_resolver, robot_names
from planner.wire import PUMA_EXAMPLE

from . import __version__, errors
from .config import Settings
from .middleware import BodySizeLimit, ErrorGuard, RequireApiKey
from .routers import health, page, plan, plans, robots
from .services.auth import ApiKeys, exposure_problems
from .services.follow import StoreFollower
from .services.planning import GZIP_LEVEL, PlanningPool, warm_up
from .services.robots import open_registry
from .services.store import StoreConfigError, open_store
from .services.viewer import plan_the_example, start_viewer

log = logging.getLogger("ocqs.server")

DESCRIPTION = """Minimum-time joint trajectories through via-points under position, velocity,
acceleration and jerk limits (OCQS, Zalzala & Morris 1988), each verified against every limit.
The request example is the report's PUMA 600 case."""


def create_app(settings: Settings | None = None) -> FastAPI:
    """The application; ``settings`` default to the environment (``OCQS_*``)."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        # Robots of example-robot-data are read from their URDF on first use: do it now, not
        # while validating the first request on the event loop.
        for name in robot_names():
            try:
                get_robot(name)
            except Exception:  # a broken robot model must not stop the others from being served
                log.exception("cannot load robot %r", name)
        app.state.pool = PlanningPool(settings.planning_workers, settings.plan_time_budget,
                                      settings.max_queued_plans, settings.queue_timeout, settings.planning_pool)
        if settings.planning_pool == "processes":  # served once every process is warm
            await asyncio.to_thread(app.state.pool.start)
        app.state.store = await asyncio.to_thread(open_store, settings)
        app.state.robots = await asyncio.to_thread(open_registry, settings)
        add_resolver(app.state.robots.resolve)
        log.info("ocqs %s: %d planning %s, time budget %g s, body limit %d bytes, plans in %s, %s", __version__,
                 settings.planning_workers, settings.planning_pool, settings.plan_time_budget,
                 settings.max_request_bytes,
                 _store_where(settings), f"{len(settings.api_keys)} API keys" if settings.api_keys else "no API key")
        app.state.viewer = start_viewer(settings) if settings.viewer else None
        app.state.follower = None
        if app.state.viewer is not None and settings.viewer_follow:  # other replicas' plans too
            app.state.follower = StoreFollower(app.state.store, app.state.viewer, settings.viewer_follow_interval,
                                               max(1, settings.stored_plans))
        example = None
        if app.state.viewer is not None and settings.viewer_example:
            example = asyncio.create_task(plan_the_example(app))
        elif settings.planning_pool == "threads":  # load the planner's compiled kernels now, not in the first request
            example = asyncio.create_task(asyncio.to_thread(warm_up))
        try:
            yield
        finally:
            if example is not None:
                example.cancel()
            app.state.pool.shutdown()
            if app.state.follower is not None:
                await asyncio.to_thread(app.state.follower.close)
            if app.state.viewer is not None:
                await asyncio.to_thread(app.state.viewer.close)
            app.state.store.close()
            remove_resolver(app.state.robots.resolve)
            app.state.robots.close()

    app = FastAPI(title="ocqs", version=__version__, description=DESCRIPTION, lifespan=lifespan)
    app.state.settings = settings
    app.state.viewer = None
    errors.install(app)
    for module in (plan, plans, robots, health, page):
        app.include_router(module.router)
    app.mount("/static", StaticFiles(directory=page.STATIC), name="static")
    # Added innermost first: ErrorGuard wraps everything, CORS headers go on 401s and 413s too,
    # and no body is read before the key is checked. gzip for a client that accepts it, at
    # GZIP_LEVEL (server.services.planning; Starlette compresses a large body in a thread); POST
    # /plan's body comes gzipped from its planning worker already.
    app.add_middleware(BodySizeLimit, max_bytes=settings.max_request_bytes)
    app.add_middleware(RequireApiKey, keys=ApiKeys(settings.api_keys))
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=settings.cors_origins, allow_methods=["GET", "POST"],
                           allow_headers=["*"], expose_headers=["X-Plan-Id"])
    if settings.gzip_min_bytes > 0:
        app.add_middleware(GZipMiddleware, minimum_size=settings.gzip_min_bytes, compresslevel=GZIP_LEVEL)
    app.add_middleware(ErrorGuard)
    app.openapi = lambda: _openapi_with_the_example(app)
    return app


def _store_where(settings: Settings) -> str:
    from .services.store import redact_url, sqlite_path

    url = settings.store_url
    if url.startswith("sqlite:"):
        return str(sqlite_path(url, settings.data_dir))
    return redact_url(url)


def _openapi_with_the_example(app: FastAPI) -> dict:
    """FastAPI's document, with the request example exactly as the contract writes it: FastAPI
    leaves null members out of the document, and the report's case has ``"intervals": null``."""
    if app.openapi_schema is None:
        doc = FastAPI.openapi(app)
        media = doc["paths"]["/plan"]["post"]["requestBody"]["content"]["application/json"]
        media["examples"]["puma600_report"]["value"] = json.loads(json.dumps(PUMA_EXAMPLE))
        app.openapi_schema = doc
    return app.openapi_schema


def serve(host: str | None = None, port: int | None = None) -> int:
    """Run the service with uvicorn (blocks); host and port override the settings.

    Exit status 2 without serving when a setting is invalid, when the plan store cannot open,
    or when serving would expose the plans to other machines without API keys (see
    :func:`services.auth.exposure_problems`).
    """
    import uvicorn

    try:
        settings = Settings()
    except ValidationError as exc:
        for err in exc.errors():
            name = "OCQS_" + "_".join(str(p) for p in err["loc"]).upper()
            print(f"error: {name}: {err['msg']}", file=sys.stderr)
        return 2
    updates = {k: v for k, v in (("host", host), ("port", port)) if v is not None}
    settings = settings.model_copy(update=updates)
    problems = exposure_problems(settings)
    if problems:
        for problem in problems:
            print(f"error: not serving: {problem}.", file=sys.stderr)
        return 2
    try:  # a store that cannot open is said here, not as a traceback of the lifespan
        open_store(settings).close()
    except (OSError, sqlite3.Error, StoreConfigError) as exc:
        print(f"error: not serving: cannot open the plan store {_store_where(settings)}: {exc}", file=sys.stderr)
        return 2
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port, log_level=settings.log_level)
    return 0
