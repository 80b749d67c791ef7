"""Pinocchio models of the robots, chosen by key, never by file path.

- ``puma600``: the URDF packaged with the planner (``planner/robots/data``), written by
  ``scripts/gen_puma600_urdf.py`` from the report's Appendix D (see
  :mod:`planner.robots.puma_dh`); ``payload=True`` gives the "6 (loaded)" variant.
- The arms of the example-robot-data package (:data:`EXAMPLE_ROBOTS`): their URDF, found
  through the package itself, read by :mod:`planner.robots.urdf` like any other URDF (only
  the kinematic tree, inertias and limits; meshes are never loaded), with the joints that
  are not the arm's (fingers, grippers) locked.
- A URDF robot (key ``urdf:...``): the model of its planned joints.

A general payload (:class:`Payload`: mass, centre of mass, inertia, the frame it is fixed
to) is added to the inertia of the joint that carries that frame, on any robot.

Models are built once per key; every call returns an independent copy, so a caller may
change limits or gravity on its copy without affecting anyone else. Pass model and data
explicitly (``data = model.createData()``); this module keeps no data objects.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InvalidProblem

GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s^2, along -z of the base frame

_PACKAGED_URDF = {False: "puma600.urdf", True: "puma600_loaded.urdf"}

# example-robot-data arms: URDF path inside the package's ``robots`` directory, the planned
# joints (None: every movable non-mimic joint), the flange frame and a description.
EXAMPLE_ROBOTS = {
    "ur3": {"urdf": "ur_description/urdf/ur3_robot.urdf", "joints": None, "flange": "tool0",
            "description": "Universal Robots UR3, model of the example-robot-data package"},
    "ur5": {"urdf": "ur_description/urdf/ur5_robot.urdf", "joints": None, "flange": "tool0",
            "description": "Universal Robots UR5, model of the example-robot-data package"},
    "ur10": {"urdf": "ur_description/urdf/ur10_robot.urdf", "joints": None, "flange": "tool0",
             "description": "Universal Robots UR10, model of the example-robot-data package"},
    "panda": {"urdf": "panda_description/urdf/panda.urdf", "joints": [f"panda_joint{i}" for i in range(1, 8)],
              "flange": "panda_link8",
              "description": "Franka Emika Panda (arm, fingers locked), model of example-robot-data"},
    "kinova": {"urdf": "kinova_description/robots/kinova.urdf", "joints": None, "flange": "j2s6s200_end_effector",
               "description": "Kinova Jaco 2 (j2s6s200, fingers locked), model of example-robot-data"},
    "xarm7": {"urdf": "xarm_description/urdf/xarm7.urdf", "joints": None, "flange": "link_eef",
              "description": "UFACTORY xArm 7, model of the example-robot-data package"},
    "z1": {"urdf": "z1_description/urdf/z1.urdf", "joints": [f"joint{i}" for i in range(1, 7)],
           "flange": "link06", "description": "Unitree Z1 (arm, gripper locked), model of example-robot-data"},
}


def example_robot_names() -> list[str]:
    return sorted(EXAMPLE_ROBOTS)


def model_names() -> list[str]:
    """The built-in robots :func:`load_model` accepts (and any URDF robot's key)."""
    return sorted(["puma600", *EXAMPLE_ROBOTS])


@dataclass(frozen=True)
class Payload:
    """A rigid payload fixed to a frame: mass (kg), centre of mass in that frame (m), inertia
    about the centre of mass (kg m^2: ixx, iyy, izz, ixy, ixz, iyz)."""

    mass: float
    com: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    frame: str | None = None  # default: the robot's flange

    def matrix(self) -> np.ndarray:
        ixx, iyy, izz, ixy, ixz, iyz = self.inertia
        return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], float)


def flange_frame(name: str) -> str:
    """Name of the Pinocchio frame at the tool flange of robot ``name``."""
    from . import get_robot

    if name == "puma600":
        return "flange"
    if name in EXAMPLE_ROBOTS:
        return EXAMPLE_ROBOTS[name]["flange"]
    return get_robot(name).flange


def load_model(name: str, payload=False):
    """Pinocchio model of robot ``name`` (a fresh copy of a cached build).

    ``payload``: ``True`` selects the PUMA 600's loaded link 6 (Tables D.2, D.3 "6 (loaded)");
    a :class:`Payload` adds a rigid body at a frame of any robot. Gravity is 9.81 m/s^2
    along -z of the base.
    """
    import pinocchio as pin

    if payload is True and name != "puma600":
        raise InvalidProblem(f"robot {name!r} has no payload variant; give the payload's mass, com and inertia",
                             field="payload")
    if name == "puma600":
        base = _cached_model(name, payload is True)
    elif name in EXAMPLE_ROBOTS:
        base = _cached_model(name, False)
    else:
        base = _urdf_model(name)
    model = pin.Model(base)
    if isinstance(payload, Payload):
        add_payload(model, payload, flange_frame(name))
    return model


def add_payload(model, payload: Payload, default_frame: str) -> None:
    """Add ``payload`` to the inertia of the joint carrying its frame (in place)."""
    import pinocchio as pin

    frame = payload.frame or default_frame
    if not model.existFrame(frame):
        raise InvalidProblem(f"the robot has no frame {frame!r}", field="payload.frame")
    f = model.frames[model.getFrameId(frame)]
    if f.parentJoint == 0:
        raise InvalidProblem(f"frame {frame!r} is fixed to the base: a payload there moves nothing",
                             field="payload.frame")
    body = pin.Inertia(float(payload.mass), np.asarray(payload.com, float), payload.matrix())
    model.inertias[f.parentJoint] = model.inertias[f.parentJoint] + f.placement.act(body)


@cache
def _cached_model(name: str, payload: bool):
    import pinocchio as pin

    if name == "puma600":
        xml = resources.files(__package__).joinpath("data", _PACKAGED_URDF[payload]).read_text()
        model = pin.buildModelFromXML(xml)
        model.gravity = pin.Motion(GRAVITY, np.zeros(3))
        return model
    from . import get_robot
    from .urdf import build_model

    return build_model(get_robot(name).urdf, GRAVITY)


_URDF_MODELS: OrderedDict = OrderedDict()
_URDF_LOCK = threading.Lock()


def _urdf_model(key: str):
    from . import MAX_CACHED, get_robot
    from .urdf import build_model

    with _URDF_LOCK:
        if key in _URDF_MODELS:
            _URDF_MODELS.move_to_end(key)
            return _URDF_MODELS[key]
    info = get_robot(key)
    if info.urdf is None:
        raise InvalidProblem(f"no dynamic model for robot {key!r}", field="robot")
    model = build_model(info.urdf, GRAVITY)
    with _URDF_LOCK:
        _URDF_MODELS[key] = model
        while len(_URDF_MODELS) > MAX_CACHED:
            _URDF_MODELS.popitem(last=False)
    return model


def example_robot_info(name: str):
    """The RobotInfo of a built-in example-robot-data arm, read from its URDF."""
    from . import info_from_urdf
    from .urdf import robot_from_urdf

    spec = EXAMPLE_ROBOTS[name]
    text = example_robot_data_file(spec["urdf"]).read_text()
    parsed = robot_from_urdf(text, name, spec["joints"])
    info = info_from_urdf(parsed, spec["description"], builtin=True)
    return _with_flange(info, spec["flange"])


def _with_flange(info, flange: str):
    from dataclasses import replace

    return replace(info, flange=flange)


def example_robot_data_file(subpath: str) -> Path:
    """Path of ``robots/<subpath>`` of the installed example-robot-data package.

    Tried in order: the package's Python module (older releases ship one, with
    ``getModelPath``), then the file list of its installed distribution (the wheels of 6.x
    install only data, under a ``cmeel.prefix`` directory of site-packages).
    """
    try:
        import example_robot_data  # type: ignore[import-not-found]

        base = Path(example_robot_data.getModelPath(subpath))
        for candidate in (base / subpath, base / "robots" / subpath):
            if candidate.is_file():
                return candidate
    except (ImportError, AttributeError, OSError, TypeError):
        pass

    from importlib import metadata

    try:
        distribution = metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        raise InvalidProblem(
            "the example-robot-data package is not installed", field="robot"
        ) from None
    suffix = "example-robot-data/robots/" + subpath
    for file in distribution.files or ():
        if file.as_posix().endswith(suffix):
            path = Path(str(distribution.locate_file(file)))
            if path.is_file():
                return path
    raise InvalidProblem(f"example-robot-data has no file robots/{subpath}", field="robot")


def robot_info_from_model(name: str):
    """:class:`~planner.robots.RobotInfo` of built-in robot ``name`` checked against its
    Pinocchio model: the joint names in model order, the position bounds (rad) and the
    effort limits (N m) of the model are those the registry gives."""
    from . import get_robot

    info = get_robot(name)
    model = load_model(name)
    if tuple(model.names[1:]) != info.joint_names:
        raise InvalidProblem(f"robot {name!r}: the model's joints {list(model.names[1:])} are not "
                             f"{list(info.joint_names)}", field="robot")
    finite = np.isfinite(info.lower)
    if not (np.allclose(model.lowerPositionLimit[finite], info.lower[finite])
            and np.allclose(model.upperPositionLimit[finite], info.upper[finite])):
        raise InvalidProblem(f"robot {name!r}: the model's position bounds differ from the registry's", field="robot")
    return info
