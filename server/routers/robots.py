"""``/robots``: the built-in robots and the caller's registered ones (``POST /robots``)."""

from __future__ import annotations

import asyncio
import math
from typing import Annotated

from fastapi import APIRouter, Body, HTTPException, Request, Response

from planner.errors import InvalidProblem
from planner.robots import RobotInfo, builtin_names, get_robot

from ..schemas import ErrorMessage, RobotIn, RobotOut, ValidationErrors
from ..services.auth import OWNER_SCOPE_KEY
from ..services.robots import NameTaken, RegistryFull

router = APIRouter(tags=["robots"])


def _num(xs, f: float = 1.0) -> list[float | None]:
    """Floats for JSON; an absent limit (nan) or a missing bound (inf) is null."""
    return [None if not math.isfinite(float(x)) else float(x) * f for x in xs]


def robot_out(info: RobotInfo) -> RobotOut:
    deg = [1.0 if k == "prismatic" else 180.0 / math.pi for k in info.kinds]
    return RobotOut(name=info.name, description=info.description, n_joints=info.n_joints,
                    joint_names=list(info.joint_names), joint_kinds=list(info.kinds),
                    lower_rad=_num(info.lower), upper_rad=_num(info.upper),
                    lower_deg=[None if x is None else x * d for x, d in zip(_num(info.lower), deg)],
                    upper_deg=[None if x is None else x * d for x, d in zip(_num(info.upper), deg)],
                    effort=_num(info.effort), velocity=_num(info.limit("velocity")),
                    acceleration=_num(info.limit("acceleration")), jerk=_num(info.limit("jerk")),
                    has_dynamics=info.has_dynamics, builtin=info.builtin)


def _registry(request: Request):
    return request.app.state.robots


def _owner(request: Request) -> str | None:
    return request.scope.get(OWNER_SCOPE_KEY)


@router.get("/robots", response_model=list[RobotOut], summary="Robots a request may name: built in and registered")
def list_robots(request: Request) -> list[RobotOut]:
    # A `def` route: the first call may read a robot's URDF (the lifespan reads them all at start).
    reg, owner = _registry(request), _owner(request)
    mine = [reg.get(owner, name) for name in reg.names(owner)]
    return [robot_out(get_robot(name)) for name in builtin_names()] + [robot_out(i) for i in mine if i is not None]


@router.get("/robots/{name}", response_model=RobotOut, summary="One robot: its joints, limits and dynamics",
            responses={404: {"model": ErrorMessage}})
def show_robot(name: str, request: Request) -> RobotOut:
    if name in builtin_names():
        return robot_out(get_robot(name))
    info = _registry(request).get(_owner(request), name)
    if info is None:
        raise HTTPException(404, f"no robot {name!r}: GET /robots lists the built-in and your registered ones")
    return robot_out(info)


@router.post("/robots", status_code=201, response_model=RobotOut, summary="Register a robot by its URDF",
             responses={409: {"model": ErrorMessage, "description": "The name is taken (or built in)"},
                        413: {"model": ErrorMessage, "description": "The request body is over the size limit"},
                        422: {"model": ValidationErrors | ErrorMessage,
                              "description": "Malformed body (a detail list naming each field), or the URDF or its "
                                             "limits refused (a detail message naming the field)"}})
async def register_robot(robot: Annotated[RobotIn, Body()], request: Request, response: Response) -> RobotOut:
    reg = _registry(request)
    why = reg.check_name(robot.name)
    if why is not None:
        raise HTTPException(409 if robot.name in builtin_names() else 422, why)
    spec = robot.model_dump(exclude={"name"}, exclude_none=True)
    try:  # parsing a URDF is CPU work: off the event loop
        info = await asyncio.to_thread(reg.add, _owner(request), robot.name, spec)
    except (NameTaken, RegistryFull) as exc:
        raise HTTPException(409, str(exc)) from None
    except InvalidProblem as exc:
        raise HTTPException(422, str(exc)) from None
    response.headers["Location"] = f"/robots/{robot.name}"
    return robot_out(info)


@router.delete("/robots/{name}", status_code=204, summary="Remove a registered robot",
               responses={403: {"model": ErrorMessage, "description": "A built-in robot cannot be removed"},
                          404: {"model": ErrorMessage}})
def delete_robot(name: str, request: Request) -> Response:
    if name in builtin_names():
        raise HTTPException(403, f"{name!r} is a built-in robot: it cannot be removed")
    if not _registry(request).delete(_owner(request), name):
        raise HTTPException(404, f"no registered robot {name!r}")
    return Response(status_code=204)
