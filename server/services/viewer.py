"""The 3D viewer in the service: started and stopped by the lifespan, fed by ``POST /plan``.

viser runs its own server thread on its own port (it cannot be mounted inside FastAPI), so
the lifespan starts it next to uvicorn and stops it after the last request; one uvicorn
worker per viewer. The viewer package (viser, yourdfpy) is imported only when the viewer is
on. Every successful plan is handed to the viewer with ``submit``, which returns at once.
"""

from __future__ import annotations

import asyncio
import logging
import uuid

from planner.wire import PUMA_EXAMPLE, PlanRequest

from ..config import Settings

log = logging.getLogger("ocqs.server")
# The viewer's address goes to uvicorn's own log too, the one `ocqs serve` shows.
shown = logging.getLogger("uvicorn.error")


def start_viewer(settings: Settings):
    """A running :class:`viewer.PlanViewer`, or None when it cannot start (logged)."""
    try:
        from viewer import PlanViewer

        viewer = PlanViewer(host=settings.viewer_host, port=settings.viewer_port, max_plans=max(1, settings.stored_plans))
    except Exception:  # the planning service stays useful without its viewer
        log.exception("the viewer could not start; serving without it")
        return None
    shown.info("ocqs viewer on http://%s:%d (asked for port %d)", settings.viewer_host, viewer.port,
               settings.viewer_port)
    return viewer


async def plan_the_example(app) -> None:
    """Plan the report's PUMA 600 case like a POST /plan would, so the viewer starts with it."""
    from .planning import compute_plan

    req = PlanRequest.model_validate(PUMA_EXAMPLE)
    plan_id = uuid.uuid4().hex
    try:
        stored = await app.state.pool.run(compute_plan, req, plan_id, app.state.settings.max_samples)
    except asyncio.CancelledError:
        raise
    except Exception:
        log.exception("planning the PUMA example for the viewer failed")
        return
    app.state.store.put(stored)
    app.state.viewer.submit(stored.body, req, plan_id, req.robot_key)
    shown.info("ocqs viewer: the PUMA example is plan %s (%.3f s)", plan_id, stored.summary.total_time)
