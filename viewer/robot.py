"""The robots in the scene: their URDF loaded with yourdfpy, drawn by ``viser.extras.ViserUrdf``.

- ``puma600``: the URDF packaged with the planner (primitive visuals with one colour per link,
  no mesh files).
- ``ur5``, ``panda``: the URDF of the example-robot-data package with its meshes (``.dae``
  read by trimesh through pycollada); ``package://`` names resolve inside that package.

Each robot hangs under its own root frame, lifted so that its lowest visual part stands on
the grid (z = 0); the same lift is applied to the flange positions of the plans.
"""

from __future__ import annotations

from contextlib import ExitStack
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np
import viser
import yourdfpy
from viser.extras import ViserUrdf

# example-robot-data files, as planner.robots.model finds them.
_EXAMPLE_URDF = {"ur5": "ur_description/urdf/ur5_robot.urdf", "panda": "panda_description/urdf/panda.urdf"}
_FILES = ExitStack()  # keeps an extracted packaged URDF alive for the process, if it had to be extracted


def urdf_path(robot: str) -> Path:
    if robot == "puma600":
        ref = resources.files("planner.robots").joinpath("data", "puma600.urdf")
        return Path(_FILES.enter_context(resources.as_file(ref)))
    if robot in _EXAMPLE_URDF:
        from planner.robots.model import example_robot_data_file

        return example_robot_data_file(_EXAMPLE_URDF[robot])
    raise ValueError(f"the viewer has no URDF for robot {robot!r}")


@cache
def load_urdf(robot: str) -> yourdfpy.URDF:
    path = urdf_path(robot)
    # .../share/example-robot-data/robots/<pkg>/urdf/<file>: package://example-robot-data/... is under share/.
    share = path.parents[4] if robot in _EXAMPLE_URDF else path.parent

    def filename(fname: str) -> str:  # yourdfpy calls it with fname=
        if fname.startswith("package://"):
            return str(share / fname.removeprefix("package://"))
        return str(path.parent / fname)

    return yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=True, filename_handler=filename)


class RobotView:
    """One robot in the scene: ``set_q`` poses it with the plan's joints (by name, in rad)."""

    def __init__(self, server: viser.ViserServer, robot: str):
        urdf = load_urdf(robot)
        self.robot = robot
        self.lift = float(-urdf.scene.bounds[0, 2]) if urdf.scene is not None else 0.0
        self.root = server.scene.add_frame(f"/robots/{robot}", show_axes=False, position=(0.0, 0.0, self.lift))
        self.urdf = ViserUrdf(server, urdf, root_node_name=f"/robots/{robot}")
        self._names = list(urdf.actuated_joint_names)
        self._cfg = np.zeros(len(self._names))

    def set_q(self, joint_names, q) -> None:
        for name, value in zip(joint_names, q):
            if name in self._names:
                self._cfg[self._names.index(name)] = value
        self.urdf.update_cfg(self._cfg)

    @property
    def visible(self) -> bool:
        return self.root.visible

    @visible.setter
    def visible(self, value: bool) -> None:
        self.root.visible = value
