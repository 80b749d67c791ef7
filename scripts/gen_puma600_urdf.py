"""Write the PUMA 600 URDF files of the report's Appendix D.

    python scripts/gen_puma600_urdf.py           # (re)write planner/robots/data/*.urdf
    python scripts/gen_puma600_urdf.py --check   # exit 1 if the committed files are stale

Two files are written: ``puma600.urdf`` (Tables D.1-D.3) and ``puma600_loaded.urdf``, in
which link 6 is the "6 (loaded)" row of Tables D.2 and D.3 (2.75 kg). The numbers come from
:mod:`planner.robots.puma_dh`, the single source of the PUMA data; see its docstring for the
units and conventions.

Kinematics. Table D.1 is standard DH: frame i = frame i-1 . Rz(theta_i) Tz(d_i) Tx(a_i)
Rx(alpha_i), with theta_i = q_i + phi_i. A URDF joint applies its rotation *after* its fixed
origin, so each DH row becomes two URDF joints:

- ``joint{i}`` (revolute, axis z), parent ``link{i-1}`` (``base_link`` for i = 1), origin
  ``rpy = (0, 0, phi_i)``, child ``link{i}_hub``: DH frame i-1 turned by theta_i. The joint
  value is therefore the report's joint variable q_i of Table 1, and the joint ranges of
  Table D.1 are its limits.
- ``link{i}_fixed`` (fixed), origin ``xyz = (a_i, 0, d_i)``, ``rpy = (alpha_i, 0, 0)``, child
  ``link{i}``: exactly DH frame i. ``base_link`` is DH frame 0 (z_0 up, the joint-1 axis).
- ``flange_fixed`` (fixed, identity), child ``flange``: the tool flange at DH frame 6.

Limits. ``<limit>`` carries the Table D.1 range (rad), the Table 2 velocity limit (deg/s
converted to rad/s) and the Table 2 torque limit (N m). Acceleration and jerk limits have
no URDF field; they belong to the planning request.

Inertia. Mass and centre of mass of link i (Table D.2) are given in DH frame i and sit on
``link{i}``. Table D.3 lists squared radii of gyration k^2, so the second moments are m k^2
per axis. They are read as moments about the *origin of DH frame i*, not about the centre
of mass: the "6 (loaded)" row is link 6 plus an isotropic payload only in that reading (the
argument is in ``puma_dh.INERTIA_ABOUT``). This departs from the common reading of PUMA
data sets (about the centre of mass); it changes inertial torques only, never gravity
torques. URDF wants the inertia about the centre of mass, so the parallel-axis theorem is
applied (``puma_dh.inertia_about_com``). Link 2's centre of mass (x = -43.18 cm = -a_2, on the
joint-2 axis) is taken as printed.

Visuals. Primitives only (``<cylinder>``, ``<box>``), sized from the DH lengths, so the arm
is recognisable in a viewer without mesh files; one named material per link. The visuals
carry no mass and there is no collision geometry. The pedestal under ``base_link`` is
illustrative (the report gives no base height; DH frame 0 is at the shoulder).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:  # run from a checkout without installing the package
    sys.path.insert(0, str(REPO))

from planner.robots import puma_dh as P  # noqa: E402

DATA_DIR = REPO / "planner" / "robots" / "data"
OUTPUTS = {False: DATA_DIR / "puma600.urdf", True: DATA_DIR / "puma600_loaded.urdf"}

# One colour per link (rgba), so each body is told apart in a viewer.
MATERIALS = {
    "base_link": (0.25, 0.25, 0.27, 1.0),  # dark grey
    "link1": (0.78, 0.78, 0.80, 1.0),  # light grey
    "link2": (0.90, 0.45, 0.10, 1.0),  # orange
    "link3": (0.15, 0.45, 0.80, 1.0),  # blue
    "link4": (0.20, 0.65, 0.30, 1.0),  # green
    "link5": (0.85, 0.75, 0.15, 1.0),  # yellow
    "link6": (0.60, 0.25, 0.70, 1.0),  # purple
}


def _num(x: float) -> str:
    # Shortest text that reads back to the same double, so limits and angles survive exactly.
    value = float(x)
    if value == 0.0:
        return "0"
    return repr(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)


def _vec(values) -> str:
    return " ".join(_num(v) for v in values)


def _cylinder(radius: float, length: float, xyz=(0, 0, 0), rpy=(0, 0, 0)):
    return ("cylinder", f'radius="{_num(radius)}" length="{_num(length)}"', xyz, rpy)


def _box(size, xyz=(0, 0, 0), rpy=(0, 0, 0)):
    return ("box", f'size="{_vec(size)}"', xyz, rpy)


def _visuals(material: str, shapes) -> list[str]:
    lines = []
    for kind, attributes, xyz, rpy in shapes:
        lines += [
            "    <visual>",
            f'      <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>',
            f"      <geometry><{kind} {attributes}/></geometry>",
            f'      <material name="{material}"/>',
            "    </visual>",
        ]
    return lines


def _visual_shapes() -> dict[str, list]:
    """Primitive shapes per URDF link, in that link's frame (cylinders lie along z).

    A ``link{i}_hub`` frame is DH frame i-1 turned by theta_i: d_i runs along its z and a_i
    along its x, so the DH segments of row i are drawn there. Joint housings sit on the
    joint axis, the z of the frame before the joint.
    """
    a, d = P.DH_A, P.DH_D
    y_axis = (np.pi / 2, 0, 0)  # turns a cylinder's z onto y
    return {
        "base_link": [_cylinder(0.10, 0.50, xyz=(0, 0, -0.41))],  # illustrative pedestal
        "link1_hub": [_cylinder(0.085, 0.22, xyz=(0, 0, -0.05))],  # trunk about joint 1
        "link1": [_cylinder(0.075, 0.14)],  # shoulder housing on the joint-2 axis (z_1)
        "link2_hub": [
            _cylinder(0.05, d[1], xyz=(0, 0, d[1] / 2)),  # shoulder offset d_2
            _box((a[1] + 0.10, 0.09, 0.07), xyz=(a[1] / 2, 0, d[1])),  # upper arm a_2
        ],
        "link2": [_cylinder(0.06, 0.10)],  # elbow housing on the joint-3 axis (z_2)
        "link3_hub": [_box((abs(a[2]) + 0.08, 0.08, 0.08), xyz=(a[2] / 2, 0, 0))],  # a_3
        "link3": [_cylinder(0.045, 0.6 * d[3] + 0.04, xyz=(0, 0, 0.3 * d[3] - 0.02))],  # forearm
        "link4_hub": [_cylinder(0.04, 0.4 * d[3], xyz=(0, 0, 0.8 * d[3]))],  # wrist sleeve, d_4
        "link4": [_cylinder(0.035, 0.09)],  # wrist housing on the joint-5 axis (z_4)
        "link5_hub": [_box((0.05, 0.05, 0.05))],  # wrist centre
        "link5": [_cylinder(0.03, 0.03, xyz=(0, 0, 0.015))],  # on the joint-6 axis (z_5)
        "link6_hub": [_cylinder(0.02, d[5], xyz=(0, 0, d[5] / 2))],  # tool shaft, d_6
        "link6": [
            _cylinder(0.035, 0.008, xyz=(0, 0, -0.004)),  # flange disc
            _box((0.03, 0.006, 0.006), xyz=(0.02, 0, -0.004)),  # marks x_6
            _cylinder(0.003, 0.03, xyz=(0, 0.015, -0.004), rpy=y_axis),  # marks y_6
        ],
    }


def _inertial(mass: float, com, k2) -> list[str]:
    inertia = P.inertia_about_com(mass, com, k2)
    (ixx, ixy, ixz), (_, iyy, iyz), (_, _, izz) = inertia
    return [
        "    <inertial>",
        f'      <origin xyz="{_vec(com)}" rpy="0 0 0"/>',
        f'      <mass value="{_num(mass)}"/>',
        f'      <inertia ixx="{_num(ixx)}" ixy="{_num(ixy)}" ixz="{_num(ixz)}"'
        f' iyy="{_num(iyy)}" iyz="{_num(iyz)}" izz="{_num(izz)}"/>',
        "    </inertial>",
    ]


def _link(name: str, material: str | None, shapes, inertial: list[str] | None = None) -> list[str]:
    body = (inertial or []) + (_visuals(material, shapes) if material else [])
    if not body:
        return [f'  <link name="{name}"/>']
    return [f'  <link name="{name}">', *body, "  </link>"]


def urdf_text(payload: bool = False) -> str:
    """The URDF document, as text."""
    mass, com, k2 = P.inertial_table(payload)
    shapes = _visual_shapes()
    name = "puma600_loaded" if payload else "puma600"
    variant = "link 6 loaded (row '6 (loaded)')" if payload else "link 6 unloaded"
    lines = [
        '<?xml version="1.0"?>',
        "<!-- Generated by scripts/gen_puma600_urdf.py from planner/robots/puma_dh.py;"
        " do not edit. -->",
        "<!-- PUMA 600 of the report's Appendix D (Tables D.1-D.3) and Table 2 limits, "
        f"{variant}. -->",
        "<!-- Link frames link1..link6 are the standard DH frames 1..6, base_link is frame 0; "
        "joint values are the report's joint variables (theta = q + phi). -->",
        f'<robot name="{name}">',
    ]
    for material, rgba in MATERIALS.items():
        lines.append(f'  <material name="{material}"><color rgba="{_vec(rgba)}"/></material>')
    lines += _link(P.BASE_NAME, "base_link", shapes["base_link"])
    parent = P.BASE_NAME
    for i in range(P.N_JOINTS):
        link, hub = P.LINK_NAMES[i], f"{P.LINK_NAMES[i]}_hub"
        lines += [
            f'  <joint name="{P.JOINT_NAMES[i]}" type="revolute">',
            f'    <parent link="{parent}"/>',
            f'    <child link="{hub}"/>',
            f'    <origin xyz="0 0 0" rpy="0 0 {_num(P.DH_PHI[i])}"/>',
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{_num(P.LOWER[i])}" upper="{_num(P.UPPER[i])}"'
            f' effort="{_num(P.EFFORT_LIMIT[i])}" velocity="{_num(P.VELOCITY_LIMIT[i])}"/>',
            "  </joint>",
        ]
        lines += _link(hub, link, shapes[hub])
        lines += [
            f'  <joint name="{link}_fixed" type="fixed">',
            f'    <parent link="{hub}"/>',
            f'    <child link="{link}"/>',
            f'    <origin xyz="{_vec((P.DH_A[i], 0, P.DH_D[i]))}"'
            f' rpy="{_vec((P.DH_ALPHA[i], 0, 0))}"/>',
            "  </joint>",
        ]
        lines += _link(link, link, shapes[link], _inertial(mass[i], com[i], k2[i]))
        parent = link
    lines += [
        f'  <joint name="{P.FLANGE_NAME}_fixed" type="fixed">',
        f'    <parent link="{parent}"/>',
        f'    <child link="{P.FLANGE_NAME}"/>',
        '    <origin xyz="0 0 0" rpy="0 0 0"/>',
        "  </joint>",
        f'  <link name="{P.FLANGE_NAME}"/>',
        "</robot>",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="fail if the files are stale")
    args = parser.parse_args(argv)
    stale = []
    for payload, path in OUTPUTS.items():
        text = urdf_text(payload)
        if args.check:
            if not path.is_file() or path.read_text() != text:
                stale.append(path.name)
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"wrote {path.relative_to(REPO)}")
    if stale:
        print(f"stale: {', '.join(stale)}; run scripts/gen_puma600_urdf.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
