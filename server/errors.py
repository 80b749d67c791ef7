"""Exception handlers: every error the service answers on purpose, as JSON.

- request validation (pydantic, via FastAPI): 422 with FastAPI's ``detail`` list, each entry
  naming its field in ``loc``. FastAPI's own handler would echo the offending input, which
  fails for NaN and infinities (JSON has no such numbers: a 500) and repeats the whole body
  for errors of the request as a whole; here inputs are echoed only when small and finite.
- :class:`planner.errors.PlannerError` (an infeasible or invalid problem found while
  planning): 422 with ``{"detail": message}``.
- the planning pool's timeout and busy errors, a planning process that died while planning,
  and a plan store that does not answer (a Redis
  that is down): 503 with ``{"detail": message}``.
- a body FastAPI cannot even decode (not UTF-8, nested too deep for the JSON parser):
  FastAPI answers 400; the contract wants 422 for every malformed request, so it is a 422
  ``json_invalid`` at ``["body"]``.
"""

from __future__ import annotations

import math
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exception_handlers import http_exception_handler
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from planner.errors import PlannerError

from .services.planning import ClientGone, PlanningTimeout, ServerBusy, WorkerLost
from .services.store import StoreUnavailable

_MAX_ECHO = 200  # characters of an offending string echoed back


def _finite(x: Any) -> Any:
    """A JSON-safe small value: non-finite floats as strings, long strings cut, containers dropped."""
    if isinstance(x, float) and not math.isfinite(x):
        return "NaN" if math.isnan(x) else ("Infinity" if x > 0 else "-Infinity")
    if isinstance(x, str):
        return x if len(x) <= _MAX_ECHO else x[:_MAX_ECHO] + "..."
    if x is None or isinstance(x, (bool, int, float)):
        return x
    return None


def clean_validation_error(e: dict) -> dict:
    loc = list(e.get("loc", ()))
    ctx = e.get("ctx") or {}
    cause = ctx.get("error")
    field = getattr(cause, "field", None)
    if field and loc in (["body"], []):
        # An error of the request as a whole that knows its field (a via-point outside the
        # position bounds): point at the field.
        loc = ["body", *str(field).split(".")]
    out: dict[str, Any] = {"type": str(e.get("type", "value_error")), "loc": loc, "msg": str(e.get("msg", ""))}
    echoed = _finite(e.get("input"))
    if echoed is not None:
        out["input"] = echoed
    if ctx:
        out["ctx"] = {k: (str(v) if isinstance(v, BaseException) else _finite(v)) for k, v in ctx.items()}
    return out


async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
    return JSONResponse({"detail": [clean_validation_error(e) for e in exc.errors()]}, 422)


async def http_error(request: Request, exc: HTTPException):
    cause = exc.__cause__
    if exc.status_code == 400 and isinstance(cause, (ValueError, RecursionError)):
        why = "nested too deeply" if isinstance(cause, RecursionError) else str(cause)[:_MAX_ECHO]
        return JSONResponse({"detail": [{"type": "json_invalid", "loc": ["body"],
                                         "msg": f"the body cannot be read as JSON: {why}"}]}, 422)
    return await http_exception_handler(request, exc)


async def planner_error(request: Request, exc: PlannerError) -> JSONResponse:
    return JSONResponse({"detail": str(exc)}, 422)


async def planning_unavailable(request: Request, exc: Exception) -> JSONResponse:
    return JSONResponse({"detail": str(exc)}, 503, headers={"Retry-After": "1"})


def install(app: FastAPI) -> None:
    app.add_exception_handler(RequestValidationError, validation_error)
    app.add_exception_handler(HTTPException, http_error)
    app.add_exception_handler(PlannerError, planner_error)
    app.add_exception_handler(PlanningTimeout, planning_unavailable)
    app.add_exception_handler(ServerBusy, planning_unavailable)
    app.add_exception_handler(WorkerLost, planning_unavailable)  # its process is replaced: a retry is served
    app.add_exception_handler(StoreUnavailable, planning_unavailable)
    app.add_exception_handler(ClientGone, planning_unavailable)  # nobody is left to read it
