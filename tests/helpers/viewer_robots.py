"""URDF robots the viewer's tests draw: a 3-joint arm (a revolute, a continuous and a
prismatic joint) with inertials and mesh visuals, its MoveIt joint limits, and the plans
the tests make of it, each through the verifier.

Its meshes are named ``package://...`` inside the installed example-robot-data package
(they resolve), or, in the hostile variant, point at ``/etc/passwd`` in four ways.
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from planner.wire import PlanRequest, plan_request
from tests.helpers.responses import assert_pieces_verified

UR5_MESHES = ("package://ur_description/meshes/ur5/visual/base.dae",
              "package://ur_description/meshes/ur5/visual/shoulder.dae",
              "package://example-robot-data/robots/ur_description/meshes/ur5/visual/upperarm.dae",
              "package://ur_description/meshes/ur5/visual/forearm.dae")
HOSTILE_MESHES = ("/etc/passwd", "file:///etc/passwd", "../../../../etc/passwd",
                  "package://ur_description/../../../../../../../../../../etc/passwd")
SCRIPT = "<script>alert(1)</script>"
IMG = "<img src=x onerror=alert(2)>"
JOINTS = ("j_rev", "j_cont", "j_pri")


def three_joint_urdf(meshes=UR5_MESHES, robot="three", tip="tip", joint3="j_pri", visuals=True) -> str:
    """base -(revolute, z)- arm1 -(continuous, y)- arm2 -(prismatic, z, 0..0.3 m)- tip."""

    def link(name: str, mesh: str, mass: float) -> str:
        visual = f'<visual><geometry><mesh filename={quoteattr(mesh)}/></geometry></visual>' if visuals else ""
        return (f'<link name={quoteattr(name)}><inertial><origin xyz="0 0 0.05"/><mass value="{mass}"/>'
                f'<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>{visual}'
                f'<collision><geometry><mesh filename={quoteattr(mesh)}/></geometry></collision></link>')

    return f"""<robot name={quoteattr(robot)}>
  {link("base", meshes[0], 4.0)}{link("arm1", meshes[1], 1.0)}{link("arm2", meshes[2], 1.0)}{link(tip, meshes[3], 0.5)}
  <joint name="j_rev" type="revolute"><parent link="base"/><child link="arm1"/>
    <origin xyz="0 0 0.09"/><axis xyz="0 0 1"/><limit lower="-2.5" upper="2.5" velocity="2" effort="150"/></joint>
  <joint name="j_cont" type="continuous"><parent link="arm1"/><child link="arm2"/>
    <origin xyz="0 0.13 0" rpy="0 1.5708 0"/><axis xyz="0 1 0"/><limit velocity="3" effort="150"/></joint>
  <joint name={quoteattr(joint3)} type="prismatic"><parent link="arm2"/><child link={quoteattr(tip)}/>
    <origin xyz="0 0 0.4"/><axis xyz="0 0 1"/><limit lower="0" upper="0.3" velocity="0.5" effort="500"/></joint>
</robot>"""


def joint_limits(names=JOINTS) -> dict:
    """MoveIt's joint_limits.yaml as JSON: the acceleration and jerk the URDF cannot give."""
    return {j: {"has_acceleration_limits": True, "max_acceleration": a, "has_jerk_limits": True, "max_jerk": 8 * a}
            for j, a in zip(names, (4.0, 6.0, 1.5))}


def body(urdf: str, names=JOINTS, units: str = "deg") -> dict:
    # deg: the angles convert, the prismatic joint (third) stays in metres.
    via = [[0.0, 0.0, 0.0], [60.0, 200.0, 0.25], [-40.0, 420.0, 0.1], [10.0, 380.0, 0.3]]
    return {"robot": {"urdf": urdf, "joint_limits": joint_limits(names)}, "units": units, "via_points": via,
            "limits": {}, "sample_rate": 0}


def verified(b: dict):
    """(request, response JSON): the plan's own checks, and the verifier again on the pieces
    as the response gives them (converted back to SI with the request's unit factors)."""
    req = PlanRequest.model_validate(b)
    resp = plan_request(req)
    out = resp.model_dump(mode="json")
    assert_response_verified(out, req)
    return req, out


def assert_response_verified(out: dict, req: PlanRequest) -> None:
    """A response's own checks passed, and the verifier passes its pieces (in SI units)."""
    assert out["report"]["checks"]["ok"], out["report"]["checks"]["violations"]
    assert_pieces_verified(out, req)
