"""Robots from URDF text: untrusted XML in, joints, limits and a Pinocchio-ready model out.

A URDF may come from a request (``robot: {"urdf": ...}``), so it is parsed as hostile input:

- defusedxml, with any ``<!DOCTYPE>`` refused: no DTD, no entity (an XML bomb is refused at
  its first declaration, before anything expands), no external reference;
- a size cap (:data:`MAX_URDF_CHARS`) before parsing;
- no file is ever read for it here: ``<mesh filename=...>`` is kept as text; the viewer
  resolves ``package://`` names inside installed packages only (:func:`mesh_roots`).

What is read: the kinematic tree (``<joint>`` with type, parent, child, ``<limit>``,
``<mimic>``, ``<dynamics damping friction>``: viscous and Coulomb friction, finite and
>= 0, in the torques of planner.dynamics) and which links carry an ``<inertial>`` with a
positive mass. The planned joints are the non-fixed, non-mimic joints in the order Pinocchio numbers them (depth
first from the root), or those a request names (in that order). Pinocchio gets the same
tree re-serialised by the standard library from the parsed elements (so it never sees a
DTD), with ``continuous`` joints written as ``revolute`` without bounds: their dynamics
are the same, and a revolute joint has one configuration variable where Pinocchio's
unbounded revolute has two (cos, sin).

MoveIt's ``joint_limits.yaml`` (as JSON) gives acceleration and jerk limits and may tighten
velocity and position limits (``has_velocity_limits`` / ``max_velocity``,
``has_position_limits`` / ``min_position`` / ``max_position``, ``has_acceleration_limits``
/ ``max_acceleration``, ``has_jerk_limits`` / ``max_jerk``), joint by joint, in SI units
(rad or m). A value looser than the URDF's is refused naming it.
"""

from __future__ import annotations

import hashlib
import json
import math
import xml.etree.ElementTree as StdET
from dataclasses import dataclass, field

import numpy as np
from defusedxml import DefusedXmlException
from defusedxml import ElementTree as SafeET

from ..errors import InvalidProblem

MAX_URDF_CHARS = 4_000_000  # a URDF's text (the server's body cap, OCQS_MAX_REQUEST_BYTES, may be lower)
MAX_JOINTS = 64  # joints a URDF may have (any kind)
KINDS = ("revolute", "continuous", "prismatic")
_OTHER_KINDS = ("fixed", "floating", "planar")
_LIMIT_KEYS = {"has_velocity_limits", "max_velocity", "has_acceleration_limits", "max_acceleration",
               "has_jerk_limits", "max_jerk", "has_position_limits", "min_position", "max_position",
               "has_effort_limits", "max_effort"}


@dataclass(frozen=True)
class UrdfJoint:
    name: str
    kind: str  # revolute, continuous, prismatic, fixed, floating, planar
    parent: str
    child: str
    lower: float  # rad or m; -inf without a bound
    upper: float
    velocity: float  # rad/s or m/s; nan when the URDF gives none
    effort: float  # N m or N; nan when the URDF gives none
    mimic: bool
    damping: float = 0.0  # <dynamics damping>: viscous friction, N m s/rad (N s/m)
    friction: float = 0.0  # <dynamics friction>: Coulomb friction, N m (N)


@dataclass(frozen=True)
class UrdfRobot:
    """A parsed URDF and the planned joints' limits (SI units; nan where nobody gives one)."""

    name: str
    key: str  # "urdf:" + a hash of the text and the options: the registry's key
    joints: tuple[UrdfJoint, ...]  # the planned joints, in order
    locked: tuple[str, ...]  # the other movable joints (held at 0, or at the bound nearest 0)
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    velocity: np.ndarray = field(repr=False)
    acceleration: np.ndarray = field(repr=False)
    jerk: np.ndarray = field(repr=False)
    effort: np.ndarray = field(repr=False)
    has_dynamics: bool
    flange: str  # the link at the end of the planned chain
    pinocchio_xml: str = field(repr=False)  # the tree as Pinocchio reads it (no DTD; continuous as revolute)
    text: str = field(repr=False)  # the URDF as given
    safe_xml: str = field(repr=False, default="")  # the whole tree re-serialised (no DTD can survive): for the viewer
    mesh_files: tuple[str, ...] = ()

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(j.kind for j in self.joints)


def _bad(msg: str, where: str = "robot.urdf") -> InvalidProblem:
    return InvalidProblem(msg, field=where)


def _float(el, attr: str, where: str, default: float = math.nan) -> float:
    raw = el.get(attr)
    if raw is None:
        return default
    try:
        x = float(raw)
    except ValueError:
        raise _bad(f"{where}: {attr}={raw!r} is not a number") from None
    if math.isnan(x):
        raise _bad(f"{where}: {attr} is not a number")
    return x


def parse_xml(text: str):
    """The root element of a URDF text, parsed without DTDs, entities or external references."""
    if not isinstance(text, str):
        raise _bad("must be the URDF's text (a string)")
    if len(text) > MAX_URDF_CHARS:
        raise _bad(f"is {len(text)} characters long; the limit is {MAX_URDF_CHARS}")
    try:
        root = SafeET.fromstring(text, forbid_dtd=True, forbid_entities=True, forbid_external=True)
    except DefusedXmlException as exc:
        raise _bad(f"refused: {type(exc).__name__} (a URDF needs no DTD, entity or external reference)") from None
    except StdET.ParseError as exc:
        raise _bad(f"is not well-formed XML: {exc}") from None
    if root.tag != "robot":
        raise _bad(f"the root element is <{root.tag}>, not <robot>")
    return root


def _joints(root) -> list[UrdfJoint]:
    out = []
    links = {el.get("name") for el in root.findall("link")}
    for el in root.findall("joint"):
        name, kind = el.get("name"), el.get("type")
        if not name:
            raise _bad("a <joint> has no name")
        where = f"joint {name!r}"
        if kind not in KINDS + _OTHER_KINDS:
            raise _bad(f"{where}: type {kind!r} is not a URDF joint type")
        if kind in ("floating", "planar"):
            raise _bad(f"{where}: a {kind} joint cannot be planned (a fixed-base arm is expected)")
        parent, child = el.find("parent"), el.find("child")
        if parent is None or child is None or not parent.get("link") or not child.get("link"):
            raise _bad(f"{where}: needs <parent link=...> and <child link=...>")
        for end in (parent.get("link"), child.get("link")):
            if end not in links:
                raise _bad(f"{where}: link {end!r} is not defined")
        lim = el.find("limit")
        lower, upper, vel, eff = -math.inf, math.inf, math.nan, math.nan
        if lim is not None:
            vel = _float(lim, "velocity", where)
            eff = _float(lim, "effort", where)
            if kind != "continuous":
                lower = _float(lim, "lower", where, -math.inf)
                upper = _float(lim, "upper", where, math.inf)
        elif kind in ("revolute", "prismatic"):
            raise _bad(f"{where}: a {kind} joint needs a <limit> (URDF requires one)")
        if kind in ("revolute", "prismatic") and not lower < upper:
            raise _bad(f"{where}: lower bound {lower} is not below the upper bound {upper}")
        dyn = el.find("dynamics")
        friction = [0.0, 0.0]
        if dyn is not None:
            for i, attr in enumerate(("damping", "friction")):
                x = _float(dyn, attr, f"{where}: <dynamics>", 0.0)
                if not (math.isfinite(x) and x >= 0.0):
                    raise _bad(f"{where}: <dynamics {attr}={dyn.get(attr)!r}> must be a finite number >= 0")
                friction[i] = x
        out.append(UrdfJoint(name, kind, parent.get("link"), child.get("link"), lower, upper,
                             vel if vel > 0 else math.nan, eff if eff > 0 else math.nan,
                             el.find("mimic") is not None, *friction))
    if len(out) > MAX_JOINTS:
        raise _bad(f"has {len(out)} joints; the limit is {MAX_JOINTS}")
    if len({j.name for j in out}) != len(out):
        raise _bad("two joints have the same name")
    return out


def _tree_order(joints: list[UrdfJoint]) -> list[UrdfJoint]:
    """Joints depth first from the root link, a link's child joints by name: Pinocchio's order
    (urdfdom keeps a link's child joints in the order of its name-sorted joint map)."""
    children: dict[str, list[UrdfJoint]] = {}
    for j in sorted(joints, key=lambda j: j.name):
        children.setdefault(j.parent, []).append(j)
    childs = {j.child for j in joints}
    roots = [j.parent for j in joints if j.parent not in childs]
    roots = list(dict.fromkeys(roots))
    if len(roots) != 1:
        raise _bad(f"the joints form {len(roots)} trees (roots {roots[:3]}); a URDF has one root link")
    if len(childs) != len(joints):
        raise _bad("a link is the child of two joints")
    out: list[UrdfJoint] = []
    stack = list(reversed(children.get(roots[0], [])))
    while stack:  # pre-order
        j = stack.pop()
        out.append(j)
        stack.extend(reversed(children.get(j.child, [])))
    if len(out) != len(joints):
        raise _bad("some joints are not connected to the root link (a loop?)")
    return out


def _chain_end(joints: list[UrdfJoint], last: UrdfJoint) -> str:
    """The link after ``last`` and the fixed joints that follow it one by one (a flange, a tool)."""
    by_parent: dict[str, list[UrdfJoint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    link = last.child
    while True:
        nxt = by_parent.get(link, [])
        if len(nxt) != 1 or nxt[0].kind != "fixed":
            return link
        link = nxt[0].child


def _massive_links(root) -> set[str]:
    out = set()
    for link in root.findall("link"):
        inertial = link.find("inertial")
        mass = inertial.find("mass") if inertial is not None else None
        if mass is not None and _float(mass, "value", f"link {link.get('name')!r}", 0.0) > 0:
            out.add(link.get("name"))
    return out


def _descendants(joints: list[UrdfJoint], start: UrdfJoint) -> set[str]:
    by_parent: dict[str, list[UrdfJoint]] = {}
    for j in joints:
        by_parent.setdefault(j.parent, []).append(j)
    out, stack = set(), [start.child]
    while stack:
        link = stack.pop()
        out.add(link)
        stack.extend(j.child for j in by_parent.get(link, []))
    return out


def _limits_table(joint_limits, names: tuple[str, ...], all_names: set[str]) -> dict[str, dict]:
    """MoveIt's joint_limits (the yaml's content as JSON, with or without its top-level
    ``joint_limits`` key): {joint: {key: value}} for the planned joints."""
    if joint_limits is None:
        return {}
    if not isinstance(joint_limits, dict):
        raise _bad("must be an object {joint name: {max_velocity, max_acceleration, ...}}", "robot.joint_limits")
    table = joint_limits.get("joint_limits", joint_limits) if set(joint_limits) - {
        "default_velocity_scaling_factor", "default_acceleration_scaling_factor", "joint_limits"} == set() \
        else joint_limits
    out = {}
    for joint, entry in table.items():
        where = f"robot.joint_limits.{joint}"
        if joint not in all_names:
            raise _bad(f"the URDF has no joint {joint!r}", where)
        if not isinstance(entry, dict):
            raise _bad("must be an object of MoveIt's limit keys", where)
        unknown = set(entry) - _LIMIT_KEYS
        if unknown:
            raise _bad(f"unknown key {sorted(unknown)[0]!r}; MoveIt's keys are {', '.join(sorted(_LIMIT_KEYS))}",
                       where)
        for k, v in entry.items():
            if k.startswith("has_"):
                if not isinstance(v, bool):
                    raise _bad(f"{k} must be true or false", where)
            elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise _bad(f"{k} must be a finite number", where)
            elif k.startswith("max_") and k != "max_position" and v <= 0:
                raise _bad(f"{k} must be positive", where)
        if joint in names:
            out[joint] = entry
    return out


def _merge(entry: dict, key: str, urdf_value: float, where: str, tighter: str = "below") -> float:
    """The joint_limits value of ``key`` when its ``has_`` flag is on, never looser than the URDF's."""
    flag = {"max_velocity": "has_velocity_limits", "max_acceleration": "has_acceleration_limits",
            "max_jerk": "has_jerk_limits", "min_position": "has_position_limits",
            "max_position": "has_position_limits", "max_effort": "has_effort_limits"}[key]
    if key not in entry or entry.get(flag) is False:
        return urdf_value
    v = float(entry[key])
    if not math.isnan(urdf_value):
        looser = v > urdf_value if tighter == "below" else v < urdf_value
        if looser:
            raise _bad(f"{key} = {v:g} is looser than the URDF's {urdf_value:g}: joint_limits may only tighten "
                       f"a URDF limit", where)
    return v


def robot_key(text: str, name: str | None = None, joints: list[str] | None = None,
              joint_limits: dict | None = None) -> str:
    """The registry's key of a URDF robot: a hash of its text, its name and its options."""
    h = hashlib.sha256()
    for part in (text, repr(name), json.dumps(joints), json.dumps(joint_limits, sort_keys=True, default=str)):
        h.update(str(part).encode("utf-8", "surrogatepass"))
        h.update(b"\x00")
    return "urdf:" + h.hexdigest()[:24]


def robot_from_urdf(text: str, name: str | None = None, joints: list[str] | None = None,
                    joint_limits: dict | None = None) -> UrdfRobot:
    """Parse a URDF (hostile input: see the module docstring) and the planned joints' limits."""
    root = parse_xml(text)
    key = robot_key(text, name, joints, joint_limits)
    name = name or root.get("name") or "urdf"
    found = _joints(root)
    if not found:
        raise _bad("has no joint: there is nothing to plan")
    every = _tree_order(found)
    movable = [j for j in every if j.kind in KINDS]
    default = [j for j in movable if not j.mimic]
    if joints is None:
        planned = default
    else:
        if not isinstance(joints, list) or not all(isinstance(x, str) for x in joints) or not joints:
            raise _bad("must be a non-empty list of joint names", "robot.joints")
        by_name = {j.name: j for j in every}
        for x in joints:
            if x not in by_name:
                raise _bad(f"the URDF has no joint {x!r}", "robot.joints")
            if by_name[x].kind not in KINDS:
                raise _bad(f"joint {x!r} is {by_name[x].kind}: only revolute, continuous and prismatic joints are "
                           f"planned", "robot.joints")
            if by_name[x].mimic:
                raise _bad(f"joint {x!r} mimics another joint: it cannot be planned on its own", "robot.joints")
        if len(set(joints)) != len(joints):
            raise _bad("names a joint twice", "robot.joints")
        order = [j.name for j in movable if j.name in joints]
        if order != joints:
            raise _bad(f"list the joints in the chain's order (Pinocchio's, depth first from the root): "
                       f"{', '.join(order)}", "robot.joints")
        planned = [by_name[x] for x in joints]
    if not planned:
        raise _bad("has no revolute, continuous or prismatic joint to plan")
    names = tuple(j.name for j in planned)
    table = _limits_table(joint_limits, names, {j.name for j in every})
    N = len(planned)
    lower, upper = np.array([j.lower for j in planned]), np.array([j.upper for j in planned])
    vel, eff = np.array([j.velocity for j in planned]), np.array([j.effort for j in planned])
    acc, jerk = np.full(N, np.nan), np.full(N, np.nan)
    for i, j in enumerate(planned):
        entry = table.get(j.name)
        if not entry:
            continue
        where = f"robot.joint_limits.{j.name}"
        vel[i] = _merge(entry, "max_velocity", vel[i], where)
        eff[i] = _merge(entry, "max_effort", eff[i], where)
        acc[i] = _merge(entry, "max_acceleration", acc[i], where)
        jerk[i] = _merge(entry, "max_jerk", jerk[i], where)
        lo = _merge(entry, "min_position", lower[i] if np.isfinite(lower[i]) else math.nan, where, "above")
        hi = _merge(entry, "max_position", upper[i] if np.isfinite(upper[i]) else math.nan, where)
        if j.kind != "continuous":
            lower[i], upper[i] = (lo if not math.isnan(lo) else lower[i]), (hi if not math.isnan(hi) else upper[i])
        if not lower[i] < upper[i]:
            raise _bad("min_position must be below max_position", where)
    massive = _massive_links(root)
    has_dynamics = bool(massive & set().union(*(_descendants(every, j) for j in planned)))
    locked = tuple(j.name for j in movable if j.name not in names)
    meshes = tuple(m.get("filename", "") for m in root.iter("mesh") if m.get("filename"))
    return UrdfRobot(name=str(name), key=key, joints=tuple(planned), locked=locked, lower=lower, upper=upper,
                     velocity=vel, acceleration=acc, jerk=jerk, effort=eff, has_dynamics=has_dynamics,
                     flange=_chain_end(every, planned[-1]), pinocchio_xml=_for_pinocchio(root), text=text,
                     safe_xml=StdET.tostring(root, encoding="unicode"),
                     mesh_files=meshes)


def _for_pinocchio(root) -> str:
    """The tree as Pinocchio reads it: continuous joints as revolute without bounds (the
    same dynamics, one configuration variable), every mesh and material file dropped (the
    dynamics need none, and nothing is read from disk)."""
    tree = StdET.fromstring(StdET.tostring(root))  # a copy, by the standard library (no DTD can survive)
    for el in tree.iter("joint"):
        if el.get("type") == "continuous":
            el.set("type", "revolute")
            lim = el.find("limit")
            if lim is None:
                lim = StdET.SubElement(el, "limit")
            lim.set("lower", "-1e10")
            lim.set("upper", "1e10")
            lim.set("effort", lim.get("effort", "0"))
            lim.set("velocity", lim.get("velocity", "0"))
    for link in tree.iter("link"):
        for tag in ("visual", "collision"):
            for el in link.findall(tag):
                link.remove(el)
    return StdET.tostring(tree, encoding="unicode")


def build_model(robot: UrdfRobot, gravity=(0.0, 0.0, -9.81)):
    """The Pinocchio model of the planned joints (the others locked), gravity along -z of the
    base (m/s^2)."""
    import pinocchio as pin

    try:
        full = pin.buildModelFromXML(robot.pinocchio_xml)
    except (RuntimeError, ValueError) as exc:
        raise _bad(f"Pinocchio cannot build a model from it: {exc}") from None
    locked_ids, ref = [], pin.neutral(full)
    for name in robot.locked:
        jid = full.getJointId(name)
        if jid >= full.njoints:
            continue
        locked_ids.append(jid)
        lo, hi = full.lowerPositionLimit[full.joints[jid].idx_q], full.upperPositionLimit[full.joints[jid].idx_q]
        ref[full.joints[jid].idx_q] = min(max(0.0, lo), hi)
    model = pin.buildReducedModel(full, locked_ids, ref) if locked_ids else full
    names = tuple(model.names[1:])
    if names != robot.joint_names:
        raise _bad(f"Pinocchio's joints {list(names)} are not the planned ones {list(robot.joint_names)}")
    if model.nq != model.nv:
        raise _bad("a planned joint has more than one configuration variable")
    model.name = robot.name
    # the friction as parsed and checked here (Pinocchio reads the same attributes)
    model.damping = np.array([j.damping for j in robot.joints], float)
    model.friction = np.array([j.friction for j in robot.joints], float)
    model.gravity = pin.Motion(np.asarray(gravity, float), np.zeros(3))
    return model
