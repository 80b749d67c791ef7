"""The robots in the scene, for any registry key: meshes where they resolve, capsules otherwise.

- ``puma600``: the URDF packaged with the planner (primitive visuals, one colour per link).
- Any other robot with a URDF (the example-robot-data arms, a request's URDF, a registered
  one): read by yourdfpy from ``info.urdf.safe_xml`` (the text the registry re-serialised
  after refusing any DTD or entity), never from a file a request named. A mesh is drawn when
  its ``package://PKG/rest`` name resolves to a file under the installed example-robot-data
  package (:func:`mesh_roots`); every other name (absolute, ``file://``, relative, or a
  ``package://`` name that leaves the roots once resolved) is dropped unopened, and its link
  is drawn from the kinematic tree instead: capsules from the link's frame to its child
  joints, posed by yourdfpy's scene graph. So is every link of a robot without visuals.
- A robot yourdfpy cannot read (or one without a URDF): capsules between the joint frames
  of its Pinocchio model (forward kinematics of ``load_model(key)``).

The names of a request's links and joints never reach the scene: the viewer's copy of the
URDF calls them ``link0``, ``joint0``, ... (the GUI escapes the names it shows; see
:mod:`viewer.text`). Each robot hangs under its own root frame, lifted so that its lowest
part stands on the grid (z = 0); the same lift is applied to the flange positions of the plans.
"""

from __future__ import annotations

import io
import logging
import re
from contextlib import ExitStack
from dataclasses import dataclass
from functools import cache
from importlib import resources
from pathlib import Path

import numpy as np
import trimesh
import viser
import viser.transforms as tf
import yourdfpy
from defusedxml import ElementTree as SafeET
from viser.extras import ViserUrdf

from planner.robots import get_robot, load_model

log = logging.getLogger("ocqs.viewer")

MAX_VISUALS = 128  # visuals drawn per robot (a URDF repeating a mesh a thousand times would stall the viewer)
_FILES = ExitStack()  # keeps an extracted packaged URDF alive for the process, if it had to be extracted
# Capsule colours, alternating along the tree: hues a render check can count (orange, blue).
SKELETON_COLORS = ((235, 140, 30), (40, 110, 210))
# ---- where mesh files may come from ------------------------------------------------------


@cache
def mesh_roots() -> tuple[Path, ...]:
    """The folders meshes are read from: the installed example-robot-data package's
    ``robots`` directory and its share directory (``share/example-robot-data``); none when
    the package is missing."""
    from planner.robots.model import EXAMPLE_ROBOTS, example_robot_data_file

    sub = EXAMPLE_ROBOTS["ur5"]["urdf"]
    try:
        urdf = example_robot_data_file(sub).resolve()
    except Exception:  # not installed: no mesh resolves, every robot is drawn with capsules
        return ()
    robots = urdf.parents[len(Path(sub).parts) - 1]
    return robots, robots.parent


def _inside_roots(path: Path) -> bool:
    return any(path.is_relative_to(root) for root in mesh_roots())


def resolve_mesh(filename: str) -> Path | None:
    """The file of a URDF's ``package://PKG/rest`` mesh name under :func:`mesh_roots`, or
    None (any other form of name, or a path that resolves outside the roots). Nothing is
    opened here; a candidate is only stat-ed once it is known to lie inside the roots."""
    if not isinstance(filename, str) or not filename.startswith("package://") or "\x00" in filename:
        return None
    pkg, _, rest = filename.removeprefix("package://").partition("/")
    if not pkg or not rest or pkg in (".", ".."):
        return None
    roots = mesh_roots()
    if not roots:
        return None
    robots, share = roots
    for base in (robots / pkg, share.parent / pkg):  # package://ur_description/..., package://example-robot-data/...
        try:
            candidate = (base / rest).resolve()
        except (OSError, RuntimeError, ValueError):
            continue
        if _inside_roots(candidate) and candidate.is_file():
            return candidate
    return None


def _filename_handler(fname: str) -> str:
    """yourdfpy's hook: only the absolute files the viewer resolved itself, re-checked; "" (no
    file) for anything else."""
    try:
        path = Path(fname)
        if path.is_absolute() and path == path.resolve() and _inside_roots(path):
            return str(path)
    except (OSError, RuntimeError, ValueError):
        pass
    return ""


# ---- the viewer's copy of a URDF ---------------------------------------------------------


@dataclass(frozen=True)
class ViewerUrdf:
    """A URDF as the viewer draws it: links and joints renamed, meshes resolved or dropped."""

    xml: str
    joint_names: dict[str, str]  # the URDF's joint name -> the viewer's
    link_names: dict[str, str]  # the URDF's link name -> the viewer's
    bare_links: tuple[str, ...]  # the viewer's names of links drawn with capsules
    refused: tuple[str, ...]  # mesh names that did not resolve (as written)


def viewer_urdf(safe_xml: str) -> ViewerUrdf:
    """Rename, resolve, drop: see the module docstring. Collision elements are dropped (the
    viewer draws visuals only), and so are material textures (yourdfpy never reads them)."""
    root = SafeET.fromstring(safe_xml, forbid_dtd=True, forbid_entities=True, forbid_external=True)
    links = {el.get("name"): f"link{i}" for i, el in enumerate(root.findall("link"))}
    joints = {el.get("name"): f"joint{i}" for i, el in enumerate(root.findall("joint"))}
    materials = {el.get("name"): f"material{i}" for i, el in enumerate(root.findall("material"))}
    for el in root.findall("material"):
        el.set("name", materials[el.get("name")])
    refused: list[str] = []
    bare: list[str] = []
    drawn = False
    budget = MAX_VISUALS
    for el in root.findall("link"):
        el.set("name", links[el.get("name")])
        for coll in el.findall("collision"):
            el.remove(coll)
        had = kept = 0
        for vis in el.findall("visual"):
            had += 1
            vis.attrib.pop("name", None)
            mat = vis.find("material")
            if mat is not None:  # a reference to a top-level material keeps it, renamed
                name = mat.attrib.pop("name", None)
                if name in materials:
                    mat.set("name", materials[name])
                for tex in mat.findall("texture"):
                    mat.remove(tex)
            if budget <= 0:
                el.remove(vis)
                continue
            mesh = vis.find("geometry/mesh")
            if mesh is not None:
                path = resolve_mesh(mesh.get("filename", ""))
                if path is None:
                    refused.append(mesh.get("filename", ""))
                    el.remove(vis)
                    continue
                mesh.set("filename", str(path))
            kept += 1
            budget -= 1
        drawn = drawn or kept > 0
        if had and not kept:
            bare.append(el.get("name"))
    for el in root.findall("joint"):
        el.set("name", joints[el.get("name")])
        for tag in ("parent", "child"):
            sub = el.find(tag)
            if sub is not None and sub.get("link") in links:
                sub.set("link", links[sub.get("link")])
        mimic = el.find("mimic")
        if mimic is not None and mimic.get("joint") in joints:
            mimic.set("joint", joints[mimic.get("joint")])
    if not drawn:  # no visual at all: the whole robot from its tree
        bare = list(links.values())
    root.set("name", "robot")
    xml = SafeET.tostring(root, encoding="unicode")
    return ViewerUrdf(xml, joints, links, tuple(bare), tuple(refused))


@cache
def packaged_urdf(robot: str) -> yourdfpy.URDF:
    """The PUMA 600's packaged URDF (primitive visuals, no mesh files)."""
    ref = resources.files("planner.robots").joinpath("data", f"{robot}.urdf")
    path = Path(_FILES.enter_context(resources.as_file(ref)))
    return yourdfpy.URDF.load(str(path), build_scene_graph=True, load_meshes=True,
                              filename_handler=lambda fname: "")


def load_urdf(view: ViewerUrdf) -> yourdfpy.URDF:
    """yourdfpy's model of the viewer's copy (read from memory, meshes through the checked handler)."""
    if "<!" in view.xml:  # re-serialised by ElementTree: no DTD, comment or CDATA can be left
        raise ValueError("the viewer's URDF copy has a declaration")
    return yourdfpy.URDF.load(io.BytesIO(view.xml.encode()), build_scene_graph=True, load_meshes=True,
                              filename_handler=_filename_handler)


# ---- capsules ----------------------------------------------------------------------------


def capsules(segments, radius: float) -> trimesh.Trimesh:
    """Cylinders with round ends along ``segments`` ((a, b) point pairs); a ball for a point."""
    parts = []
    for a, b in segments:
        a, b = np.asarray(a, float), np.asarray(b, float)
        parts.append(trimesh.creation.icosphere(subdivisions=2, radius=radius).apply_translation(a))
        if np.linalg.norm(b - a) > 1e-6:
            parts.append(trimesh.creation.cylinder(radius=radius, segment=np.stack([a, b]), sections=16))
            parts.append(trimesh.creation.icosphere(subdivisions=2, radius=radius).apply_translation(b))
    return trimesh.util.concatenate(parts)


def _radius(points) -> float:
    reach = max((float(np.linalg.norm(p)) for p in points), default=0.0)
    return float(np.clip(0.05 * reach, 0.015, 0.05))


class _Skeleton:
    """Capsule bodies under ``root``: body i is rigid in its frame, posed by ``pose(transforms)``."""

    def __init__(self, server: viser.ViserServer, root: str, bodies: list[list], radius: float):
        self.frames, self.meshes = [], []
        for i, segments in enumerate(bodies):
            frame = server.scene.add_frame(f"{root}/skeleton/{i}", show_axes=False)
            mesh = capsules(segments, radius) if segments else None
            if mesh is not None:
                self.meshes.append(server.scene.add_mesh_simple(
                    f"{root}/skeleton/{i}/capsules", mesh.vertices, mesh.faces,
                    color=SKELETON_COLORS[i % len(SKELETON_COLORS)]))
            self.frames.append((frame, mesh))

    def pose(self, transforms) -> None:
        for (frame, _), T in zip(self.frames, transforms):
            frame.position = T[:3, 3]
            frame.wxyz = tf.SO3.from_matrix(T[:3, :3]).wxyz

    def lowest(self, transforms) -> float:
        zs = [(mesh.vertices @ T[:3, :3].T + T[:3, 3])[:, 2].min()
              for (_, mesh), T in zip(self.frames, transforms) if mesh is not None]
        return float(min(zs)) if zs else 0.0


class RobotView:
    """One robot in the scene: ``set_q`` poses it with the plan's joints (by name, rad or m)."""

    def __init__(self, server: viser.ViserServer, key: str):
        self.key = key
        self.info = get_robot(key)
        slug = re.sub(r"[^A-Za-z0-9_.-]", "_", key)
        self.node = f"/robots/{slug}"
        self.root = server.scene.add_frame(self.node, show_axes=False)
        self.urdf = None  # the ViserUrdf, when the robot is drawn from yourdfpy's model
        self._skeleton: _Skeleton | None = None
        self.refused: tuple[str, ...] = ()
        self.mode = "urdf"
        try:
            self._from_urdf(server)
        except Exception:  # yourdfpy cannot read it (or no URDF): capsules on Pinocchio's model
            if self.key == "puma600":
                raise
            log.info("robot %s: drawn from its Pinocchio model", key, exc_info=True)
            self.root.remove()  # and whatever was built under it
            self.root = server.scene.add_frame(self.node, show_axes=False)
            self.urdf, self._skeleton, self.mode = None, None, "pinocchio"
            self._from_pinocchio(server)
        self.lift = self._lowest_lift()
        self.root.position = (0.0, 0.0, self.lift)

    # ---- building ----------------------------------------------------------------------

    def _from_urdf(self, server) -> None:
        if self.key == "puma600":
            model, names, bare = packaged_urdf("puma600"), {n: n for n in self.info.joint_names}, ()
            self._links = {n: n for n in model.link_map}
        elif self.info.urdf is not None and getattr(self.info.urdf, "safe_xml", ""):
            view = viewer_urdf(self.info.urdf.safe_xml)
            model, names, bare = load_urdf(view), view.joint_names, view.bare_links
            self.refused, self._links = view.refused, view.link_names
        else:
            raise ValueError(f"robot {self.key!r} has no URDF for the viewer")
        self._model = model
        actuated = list(model.actuated_joint_names)
        self._index = {orig: actuated.index(mine) for orig, mine in names.items() if mine in actuated}
        # Joints the plan does not move stay where Pinocchio locks them: 0, or the bound nearest 0.
        self._cfg = np.array([float(np.clip(0.0, *(_bounds(j)))) for j in model.actuated_joints])
        has_geometry = model.scene is not None and len(model.scene.geometry) > 0
        if has_geometry:
            self.urdf = ViserUrdf(server, model, root_node_name=self.node)
        self._bare = [b for b in bare if b in model.link_map]
        if self._bare:
            model.update_cfg(self._cfg)
            bodies = [[(np.zeros(3), j.origin[:3, 3] if j.origin is not None else np.zeros(3))
                       for j in model.robot.joints if j.parent == link] or [(np.zeros(3), np.zeros(3))]
                      for link in self._bare]
            points = [model.get_transform(link)[:3, 3] for link in model.link_map]
            self._skeleton = _Skeleton(server, self.node, bodies, _radius(points))
        self._pose()

    def _from_pinocchio(self, server) -> None:
        import pinocchio as pin

        from planner.robots.model import flange_frame

        model = load_model(self.key)
        self._pin = (model, model.createData(), model.getFrameId(flange_frame(self.key)) if
                     model.existFrame(flange_frame(self.key)) else None)
        bodies: list[list] = [[] for _ in range(model.njoints)]
        for i in range(1, model.njoints):
            bodies[model.parents[i]].append((np.zeros(3), model.jointPlacements[i].translation.copy()))
        flange = self._pin[2]
        if flange is not None:
            f = model.frames[flange]
            bodies[f.parentJoint].append((np.zeros(3), f.placement.translation.copy()))
        bodies = [b or [(np.zeros(3), np.zeros(3))] for b in bodies]
        self._q = pin.neutral(model)
        self._names = {model.names[i]: model.joints[i].idx_q for i in range(1, model.njoints)}
        pin.forwardKinematics(model, self._pin[1], self._q)
        points = [m.translation for m in self._pin[1].oMi]
        self._skeleton = _Skeleton(server, self.node, bodies, _radius(points))
        self._pose()

    def _transforms(self) -> list[np.ndarray]:
        if self.mode == "urdf":
            return [self._model.get_transform(link) for link in self._bare]
        import pinocchio as pin

        model, data, _ = self._pin
        pin.forwardKinematics(model, data, self._q)
        return [m.homogeneous for m in data.oMi]

    def _pose(self) -> None:
        if self.mode == "urdf":
            if self.urdf is not None:
                self.urdf.update_cfg(self._cfg)
            else:
                self._model.update_cfg(self._cfg)
        if self._skeleton is not None:
            self._skeleton.pose(self._transforms())

    def _lowest_lift(self) -> float:
        low = []
        if self.mode == "urdf" and self.urdf is not None and self._model.scene is not None:
            low.append(float(self._model.scene.bounds[0, 2]))
        if self._skeleton is not None:
            low.append(self._skeleton.lowest(self._transforms()))
        return -min(low) if low else 0.0

    # ---- public ------------------------------------------------------------------------

    def set_q(self, joint_names, q) -> None:
        """Pose the robot: ``q`` in SI units (rad, m), one per name in ``joint_names``."""
        if self.mode == "urdf":
            for name, value in zip(joint_names, q):
                i = self._index.get(name)
                if i is not None:
                    self._cfg[i] = value
        else:
            for name, value in zip(joint_names, q):
                i = self._names.get(name)
                if i is not None:
                    self._q[i] = value
        self._pose()

    def link_position(self, link: str) -> np.ndarray:
        """Where link ``link`` (the URDF's name) is drawn, in the robot's base frame (m)."""
        if self.mode == "urdf":
            return self._model.get_transform(self._links[link])[:3, 3].copy()
        import pinocchio as pin

        model, data, _ = self._pin
        pin.forwardKinematics(model, data, self._q)
        pin.updateFramePlacements(model, data)
        return data.oMf[model.getFrameId(link)].translation.copy()

    @property
    def capsule_bodies(self) -> int:
        """Links (or Pinocchio bodies) drawn with capsules."""
        return 0 if self._skeleton is None else len(self._skeleton.frames)

    def capsule_positions(self) -> np.ndarray:
        """The capsule bodies' frame origins as the scene has them (base frame, m)."""
        if self._skeleton is None:
            return np.zeros((0, 3))
        return np.array([frame.position for frame, _ in self._skeleton.frames], float)

    def remove(self) -> None:
        self.root.remove()

    @property
    def visible(self) -> bool:
        return self.root.visible

    @visible.setter
    def visible(self, value: bool) -> None:
        self.root.visible = value


def _bounds(joint) -> tuple[float, float]:
    lim = joint.limit
    if joint.type == "continuous" or lim is None:
        return -np.inf, np.inf
    lo = lim.lower if lim.lower is not None else -np.inf
    hi = lim.upper if lim.upper is not None else np.inf
    return (lo, hi) if lo <= hi else (-np.inf, np.inf)
