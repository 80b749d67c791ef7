"""Robot registry: robots are chosen by name, never by file path.

Each entry gives the joint names, position bounds (rad) and effort limits (N m) that a
request falls back on when it omits them. The kinematic and dynamic models (Pinocchio)
are loaded lazily by :func:`load_model` so that planning without dynamics never needs them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InvalidProblem
from . import puma_dh


@dataclass(frozen=True)
class RobotInfo:
    name: str
    joint_names: tuple[str, ...]
    lower: np.ndarray  # rad
    upper: np.ndarray  # rad
    effort: np.ndarray  # N m
    description: str = ""

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)


def _deg(values) -> np.ndarray:
    return np.deg2rad(np.asarray(values, dtype=float))


# PUMA 600, report Appendix D: joint ranges of Table D.1, torque limits of Table 2.
PUMA600 = RobotInfo(
    name="puma600",
    joint_names=tuple(f"joint{i}" for i in range(1, 7)),
    lower=puma_dh.LOWER.copy(),
    upper=puma_dh.UPPER.copy(),
    effort=puma_dh.EFFORT_LIMIT.copy(),
    description="Unimation PUMA 600, data of Zalzala & Morris (1988), Appendix D",
)

_REGISTRY: dict[str, RobotInfo] = {PUMA600.name: PUMA600}

# Arms of the example-robot-data package: their RobotInfo is read from the model's URDF on
# first use (planner.robots.model.robot_info_from_model), so listing them needs no Pinocchio.
_LAZY = ("panda", "ur5")


def robot_names() -> list[str]:
    return sorted(set(_REGISTRY) | set(_LAZY))


def get_robot(name: str) -> RobotInfo:
    if name not in _REGISTRY and name in _LAZY:
        from .model import robot_info_from_model

        _REGISTRY[name] = robot_info_from_model(name)
    try:
        return _REGISTRY[name]
    except KeyError:
        raise InvalidProblem(
            f"unknown robot {name!r}; known robots: {', '.join(robot_names())}", field="robot"
        ) from None


def register(info: RobotInfo) -> None:
    _REGISTRY[info.name] = info


def load_model(name: str, payload: bool = False):
    """Pinocchio model of robot ``name``; see :func:`planner.robots.model.load_model`.

    Imported on call, so that ``import planner.robots`` never needs Pinocchio.
    """
    from .model import load_model as _load_model

    return _load_model(name, payload)
