"""Robot registry: a robot is a name (built in, or registered with the service) or a URDF.

Each entry gives the joint names and kinds, position bounds, effort limits and, where the
robot's data give them, velocity, acceleration and jerk limits (SI units: rad or m; nan
where nobody gives one) that a request falls back on, and may only tighten. The kinematic
and dynamic models (Pinocchio) are loaded lazily by :func:`load_model`, so planning without
dynamics never needs them.

- Built in: the PUMA 600 of the report (its V, A, J come with each request, as in the
  report's Table 2) and the serial arms of the example-robot-data package, read from their
  URDF on first use.
- URDF robots (``robot: {"urdf": ...}`` in a request, or registered by name with the
  service): parsed by :mod:`planner.robots.urdf` and kept under a key that hashes their
  text and options (``urdf:...``), in a bounded cache.
- Resolvers (:func:`add_resolver`): a function from a name to a robot, asked when the name
  is neither built in nor cached (the service's registered robots, per API key).
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..errors import InvalidProblem
from . import puma_dh

KINDS = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class RobotInfo:
    name: str
    joint_names: tuple[str, ...]
    lower: np.ndarray  # rad (m for a prismatic joint); -inf / inf without a bound
    upper: np.ndarray
    effort: np.ndarray  # N m (N); nan where none is given
    description: str = ""
    kinds: tuple[str, ...] = ()  # per joint, one of KINDS (empty: all revolute)
    velocity: np.ndarray | None = None  # rad/s (m/s); nan where none is given
    acceleration: np.ndarray | None = None
    jerk: np.ndarray | None = None
    has_dynamics: bool = True  # inertial data for the planned chain
    flange: str = "flange"  # the frame at the end of the chain
    key: str = ""  # the registry's key (the name for a built-in robot)
    builtin: bool = True
    urdf: object | None = field(default=None, repr=False)  # planner.robots.urdf.UrdfRobot of a URDF robot

    def __post_init__(self):
        if not self.key:
            object.__setattr__(self, "key", self.name)
        if not self.kinds:
            object.__setattr__(self, "kinds", ("revolute",) * len(self.joint_names))

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def linear(self) -> np.ndarray:
        """True for a prismatic joint (metres, never converted to degrees)."""
        return np.array([k == "prismatic" for k in self.kinds], bool)

    def limit(self, kind: str) -> np.ndarray:
        """The robot's velocity, acceleration or jerk limits (nan where it gives none)."""
        v = getattr(self, kind)
        return np.full(self.n_joints, np.nan) if v is None else np.asarray(v, float)


def _deg(values) -> np.ndarray:
    return np.deg2rad(np.asarray(values, dtype=float))


# PUMA 600, report Appendix D: joint ranges of Table D.1, torque limits of Table 2. Its
# velocity, acceleration and jerk limits are the request's (the report's Table 2 is an
# experiment's choice, not the arm's data sheet).
PUMA600 = RobotInfo(
    name="puma600",
    joint_names=tuple(f"joint{i}" for i in range(1, 7)),
    lower=puma_dh.LOWER.copy(),
    upper=puma_dh.UPPER.copy(),
    effort=puma_dh.EFFORT_LIMIT.copy(),
    description="Unimation PUMA 600, data of Zalzala & Morris (1988), Appendix D",
)

_REGISTRY: dict[str, RobotInfo] = {PUMA600.name: PUMA600}
_LOCK = threading.Lock()

# URDF robots by key, least recently used first; bounded (each holds its URDF text).
MAX_CACHED = 64
_CACHE: OrderedDict[str, RobotInfo] = OrderedDict()
_RESOLVERS: list[Callable[[str], RobotInfo | None]] = []


def builtin_names() -> list[str]:
    from .model import example_robot_names

    return sorted(set(_REGISTRY) | set(example_robot_names()))


def robot_names() -> list[str]:
    """The built-in robots' names (registered robots are listed by the service)."""
    return builtin_names()


def get_robot(name: str) -> RobotInfo:
    """The robot of a built-in name, a key of :func:`robot_from_urdf`, or a name a resolver knows."""
    if not isinstance(name, str):
        raise InvalidProblem("must be a robot's name", field="robot")
    with _LOCK:
        info = _REGISTRY.get(name) or _CACHE.get(name)
        if info is not None and name in _CACHE:
            _CACHE.move_to_end(name)
    if info is not None:
        return info
    from .model import example_robot_info, example_robot_names

    if name in example_robot_names():
        info = example_robot_info(name)
        with _LOCK:
            _REGISTRY[name] = info
        return info
    for resolve in list(_RESOLVERS):
        info = resolve(name)
        if info is not None:
            return info
    raise InvalidProblem(f"unknown robot {name!r}; built-in robots: {', '.join(robot_names())} (GET /robots lists "
                         f"the registered ones too)", field="robot")


def add_resolver(resolve: Callable[[str], RobotInfo | None]) -> None:
    """Ask ``resolve(name)`` for names that are neither built in nor cached."""
    if resolve not in _RESOLVERS:
        _RESOLVERS.append(resolve)


def remove_resolver(resolve) -> None:
    if resolve in _RESOLVERS:
        _RESOLVERS.remove(resolve)


def info_from_urdf(robot, description: str = "", builtin: bool = False) -> RobotInfo:
    """The RobotInfo of a parsed URDF (:class:`planner.robots.urdf.UrdfRobot`)."""
    return RobotInfo(name=robot.name, joint_names=robot.joint_names, lower=robot.lower.copy(),
                     upper=robot.upper.copy(), effort=robot.effort.copy(), description=description,
                     kinds=robot.kinds, velocity=robot.velocity.copy(), acceleration=robot.acceleration.copy(),
                     jerk=robot.jerk.copy(), has_dynamics=robot.has_dynamics, flange=robot.flange,
                     key=robot.name if builtin else robot.key, builtin=builtin, urdf=robot)


def robot_from_urdf(urdf: str, name: str | None = None, joints: list[str] | None = None,
                    joint_limits: dict | None = None, description: str = "") -> RobotInfo:
    """A URDF robot (parsed as untrusted input), cached under its key (``info.key``)."""
    from .urdf import robot_from_urdf as parse
    from .urdf import robot_key

    if isinstance(urdf, str):
        key = robot_key(urdf, name, joints, joint_limits)
        with _LOCK:
            hit = _CACHE.get(key)
            if hit is not None:
                _CACHE.move_to_end(key)
                return hit
    parsed = parse(urdf, name, joints, joint_limits)
    info = info_from_urdf(parsed, description or f"from a URDF ({parsed.name})")
    with _LOCK:
        _CACHE[info.key] = info
        while len(_CACHE) > MAX_CACHED:
            _CACHE.popitem(last=False)
    return info


def register(info: RobotInfo) -> None:
    """Make ``info`` known under its key (a test's robot, say)."""
    with _LOCK:
        if info.builtin:
            _REGISTRY[info.key] = info
        else:
            _CACHE[info.key] = info


def load_model(name: str, payload=False):
    """Pinocchio model of robot ``name``; see :func:`planner.robots.model.load_model`.

    Imported on call, so that ``import planner.robots`` never needs Pinocchio.
    """
    from .model import load_model as _load_model

    return _load_model(name, payload)
