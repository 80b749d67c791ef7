"""``GET /robots``: the registered robots, their joints, bounds and effort limits."""

from __future__ import annotations

import numpy as np
from fastapi import APIRouter

from planner.robots import get_robot, robot_names

from ..schemas import RobotOut

router = APIRouter(tags=["robots"])


def robot_out(name: str) -> RobotOut:
    info = get_robot(name)
    return RobotOut(name=info.name, description=info.description, n_joints=info.n_joints,
                    joint_names=list(info.joint_names), lower_rad=info.lower.tolist(), upper_rad=info.upper.tolist(),
                    lower_deg=np.rad2deg(info.lower).tolist(), upper_deg=np.rad2deg(info.upper).tolist(),
                    effort=info.effort.tolist())


@router.get("/robots", response_model=list[RobotOut], summary="Robots a request may name")
def list_robots() -> list[RobotOut]:
    # A `def` route: the first call may read a robot's URDF (the lifespan reads them all at start).
    return [robot_out(name) for name in robot_names()]
