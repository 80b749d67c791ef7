"""Pinocchio models of the registered robots, chosen by name, never by file path.

- ``puma600``: the URDF packaged with the planner (``planner/robots/data``), written by
  ``scripts/gen_puma600_urdf.py`` from the report's Appendix D (see
  :mod:`planner.robots.puma_dh`); ``payload=True`` gives the "6 (loaded)" variant.
- ``ur5`` and ``panda``: URDF files of the example-robot-data package, found through the
  package itself (its Python module when it has one, otherwise the files its installed
  distribution lists). Only the kinematic tree, inertias and limits are read; meshes are
  never loaded. The panda's two finger joints are locked (closed), leaving its 7 arm joints.

Models are parsed once; every call returns an independent copy, so a caller may change
limits or gravity on its copy without affecting anyone else. Pass model and data
explicitly (``data = model.createData()``); this module keeps no data objects.
"""

from __future__ import annotations

from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np

from ..errors import InvalidProblem

GRAVITY = np.array([0.0, 0.0, -9.81])  # m/s^2, along -z of the base frame

_PACKAGED_URDF = {False: "puma600.urdf", True: "puma600_loaded.urdf"}

# example-robot-data robots: URDF path inside the package's ``robots`` directory, the
# flange frame, joints to lock (and where), and a one-line description.
_EXAMPLE_ROBOTS = {
    "ur5": {
        "urdf": "ur_description/urdf/ur5_robot.urdf",
        "flange": "tool0",
        "locked": {},
        "description": "Universal Robots UR5, model of the example-robot-data package",
    },
    "panda": {
        "urdf": "panda_description/urdf/panda.urdf",
        "flange": "panda_link8",
        "locked": {"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0},
        "description": "Franka Emika Panda (arm, fingers locked), model of example-robot-data",
    },
}

_FLANGES = {"puma600": "flange"} | {name: spec["flange"] for name, spec in _EXAMPLE_ROBOTS.items()}


def model_names() -> list[str]:
    """Names :func:`load_model` accepts."""
    return sorted(_FLANGES)


def _unknown(name: str):
    return InvalidProblem(
        f"no dynamic model for robot {name!r}; known models: {', '.join(model_names())}",
        field="robot",
    )


def flange_frame(name: str) -> str:
    """Name of the Pinocchio frame at the tool flange of robot ``name``."""
    try:
        return _FLANGES[name]
    except KeyError:
        raise _unknown(name) from None


def load_model(name: str, payload: bool = False):
    """Pinocchio model of robot ``name`` (a fresh copy of a cached parse).

    ``payload`` selects the PUMA 600's loaded link 6 (Tables D.2, D.3 "6 (loaded)");
    the other robots have no payload variant. Gravity is 9.81 m/s^2 along -z of the base.
    """
    import pinocchio as pin

    if name not in _FLANGES:
        raise _unknown(name)
    if payload and name != "puma600":
        raise InvalidProblem(f"robot {name!r} has no payload variant", field="payload")
    return pin.Model(_cached_model(name, bool(payload)))


@cache
def _cached_model(name: str, payload: bool):
    import pinocchio as pin

    if name == "puma600":
        xml = resources.files(__package__).joinpath("data", _PACKAGED_URDF[payload]).read_text()
        model = pin.buildModelFromXML(xml)
    else:
        spec = _EXAMPLE_ROBOTS[name]
        model = pin.buildModelFromUrdf(str(example_robot_data_file(spec["urdf"])))
        if spec["locked"]:
            locked = [model.getJointId(joint) for joint in spec["locked"]]
            reference = pin.neutral(model)
            for joint, value in spec["locked"].items():
                reference[model.joints[model.getJointId(joint)].idx_q] = value
            model = pin.buildReducedModel(model, locked, reference)
        model.name = name
    model.gravity = pin.Motion(GRAVITY, np.zeros(3))
    return model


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
    """:class:`~planner.robots.RobotInfo` of robot ``name`` read from its model.

    Joint names in model order, position bounds (rad) and effort limits (N m) as the model's
    URDF gives them; used to register the example-robot-data arms.
    """
    from . import RobotInfo

    model = load_model(name)
    description = _EXAMPLE_ROBOTS.get(name, {}).get(
        "description", "Unimation PUMA 600, report Appendix D (packaged URDF)"
    )
    return RobotInfo(
        name=name,
        joint_names=tuple(model.names[1:]),
        lower=model.lowerPositionLimit.copy(),
        upper=model.upperPositionLimit.copy(),
        effort=model.effortLimit.copy(),
        description=description,
    )
