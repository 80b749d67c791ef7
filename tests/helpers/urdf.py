"""URDF robots written for the tests: a 3-joint arm (one revolute, one continuous, one
prismatic joint) with inertials, its MoveIt joint limits, and hostile variants."""

from __future__ import annotations

from pathlib import Path

# examples/robots/tri_arm.urdf: the README's example robot
THREE_JOINT_URDF = (Path(__file__).resolve().parents[2] / "examples" / "robots" / "tri_arm.urdf").read_text()

# MoveIt's joint_limits.yaml, as JSON
THREE_JOINT_LIMITS = {"joint_limits": {
    "shoulder": {"has_acceleration_limits": True, "max_acceleration": 5.0, "has_jerk_limits": True, "max_jerk": 50.0},
    "wrist": {"has_velocity_limits": True, "max_velocity": 2.5, "has_acceleration_limits": True,
              "max_acceleration": 8.0, "has_jerk_limits": True, "max_jerk": 80.0},
    "slide": {"has_acceleration_limits": True, "max_acceleration": 1.0, "has_jerk_limits": True, "max_jerk": 10.0},
}}

# via-points: shoulder (deg or rad), wrist (several turns), slide (m, never converted)
THREE_JOINT_VIA_DEG = [[0.0, 0.0, 0.0], [40.0, 200.0, 0.2], [-30.0, 720.0, 0.05], [10.0, 650.0, 0.25]]


def three_joint_request(units: str = "deg", **extra) -> dict:
    via = THREE_JOINT_VIA_DEG if units == "deg" else [[r[0] * 3.141592653589793 / 180.0,
                                                       r[1] * 3.141592653589793 / 180.0, r[2]]
                                                      for r in THREE_JOINT_VIA_DEG]
    body = {"robot": {"urdf": THREE_JOINT_URDF, "joint_limits": THREE_JOINT_LIMITS}, "units": units,
            "via_points": via, "limits": {}, "sample_rate": 50}
    body.update(extra)
    return body


BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE robot [
  <!ENTITY a "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa">
  <!ENTITY b "&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;&a;">
  <!ENTITY c "&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;&b;">
  <!ENTITY d "&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;&c;">
  <!ENTITY e "&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;&d;">
  <!ENTITY f "&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;&e;">
  <!ENTITY g "&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;&f;">
]>
<robot name="&g;"><link name="base"/></robot>
"""

EXTERNAL_ENTITY = """<?xml version="1.0"?>
<!DOCTYPE robot [<!ENTITY secret SYSTEM "file:///etc/passwd">]>
<robot name="x"><link name="base">&secret;</link><link name="l1"/>
  <joint name="j" type="revolute"><parent link="base"/><child link="l1"/>
    <limit lower="-1" upper="1" velocity="1" effort="1"/></joint>
</robot>
"""

DOCTYPE_ONLY = """<?xml version="1.0"?>
<!DOCTYPE robot SYSTEM "http://example.invalid/robot.dtd">
<robot name="x"><link name="base"/></robot>
"""


def with_mesh(path: str) -> str:
    """The 3-joint URDF with a visual mesh at ``path`` on its forearm."""
    return THREE_JOINT_URDF.replace(
        '<link name="forearm">',
        f'<link name="forearm"><visual><geometry><mesh filename="{path}"/></geometry></visual>')


SCRIPT_LINK = THREE_JOINT_URDF.replace('"slider"', '"&lt;script&gt;alert(1)&lt;/script&gt;"')
