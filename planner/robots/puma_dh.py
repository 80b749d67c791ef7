"""PUMA 600 data of the report's Appendix D, and a Pinocchio model built straight from it.

This module is the single source of the PUMA 600 numbers: ``scripts/gen_puma600_urdf.py``
imports the tables below to write the packaged URDF, and the tests build a second model
with :func:`build_model` (``addJoint``/``appendBodyToJoint``/``addFrame``, no URDF) to
cross-check the one parsed from that URDF. The planner itself loads the URDF through
:func:`planner.robots.model.load_model`; nothing in the planner should call this builder.

Conventions (all SI here; the report's units are converted once, below):

- Standard DH (Table D.1): the transform from link frame i-1 to link frame i is
  ``Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``, joint i turning about z_{i-1}.
- The phi column of Table D.1 is a joint-angle offset: ``theta_i = q_i + phi_i``, where q_i
  is the joint variable of Table 1 (the via-points) and of the joint ranges of Table D.1.
- Table D.2: link i's mass and centre of mass, the latter in DH frame i. Link 2's centre of
  mass, x = -43.18 cm = -a_2, lies on the joint-2 axis; it is taken as printed.
- Table D.3: the "radii of gyration (cm^2)" are squared radii k^2, so the second moments
  are ``m k^2`` per axis of DH frame i (diagonal). They are read as moments about the
  *origin of DH frame i*, not about the centre of mass; see :data:`INERTIA_ABOUT`.
- Gravity is 9.81 m/s^2 along -z_0 (z_0 is the joint-1 axis, pointing up).
"""

from __future__ import annotations

import numpy as np

N_JOINTS = 6
JOINT_NAMES = tuple(f"joint{i}" for i in range(1, N_JOINTS + 1))
# Names of the Pinocchio frames equal to the DH frames 1..6, and of the tool flange.
LINK_NAMES = tuple(f"link{i}" for i in range(1, N_JOINTS + 1))
BASE_NAME = "base_link"  # DH frame 0
FLANGE_NAME = "flange"  # coincides with DH frame 6
GRAVITY = 9.81  # m/s^2, along -z_0


def _frozen(values, scale: float = 1.0) -> np.ndarray:
    array = np.asarray(values, dtype=float) * scale
    array.setflags(write=False)
    return array


_DEG = np.pi / 180.0
_MM = 1e-3
_CM = 1e-2
_CM2 = 1e-4

# Table D.1: link coordinate parameters.
DH_PHI = _frozen([90, 0, 90, 0, 0, 0], _DEG)  # rad, theta = q + phi
DH_ALPHA = _frozen([-90, 0, 90, -90, 90, 0], _DEG)  # rad
DH_A = _frozen([0, 431.8, -20.32, 0, 0, 0], _MM)  # m
DH_D = _frozen([0, 149.09, 0, 433.07, 0, 56.25], _MM)  # m
# Table D.1: theta range, read as the range of the joint variable q (Table 1 uses q).
LOWER = _frozen([-160, -225, -45, -110, -100, -266], _DEG)  # rad
UPPER = _frozen([160, 45, 225, 170, 100, 266], _DEG)  # rad

# The report's case, as printed: Table 1's via-points (deg; rows are via-points, columns
# joints 1-6) and Table 2's limits (deg/s, deg/s^2, deg/s^3, N m). Every test, bench script
# and example takes them from here.
TABLE1_VIA_DEG = ((10, 15, 45, 5, 10, 6), (60, 25, 180, 20, 30, 40), (75, 30, 200, 60, -40, 80),
                  (130, -45, 120, 110, -60, 70), (110, -55, 15, 20, 10, -10), (100, -70, -10, 60, 50, 10),
                  (-10, -10, 100, -100, -40, 30), (-50, 10, 50, -30, 10, 20))
TABLE2_VELOCITY_DEG = (100, 95, 100, 150, 130, 110)
TABLE2_ACCELERATION_DEG = (45, 40, 75, 70, 90, 80)
TABLE2_JERK_DEG = (60, 60, 55, 70, 75, 70)
TABLE2_TORQUE_NM = (97.6, 186.4, 89.4, 24.2, 20.1, 21.3)

# Table 2: velocity and torque limits of the arm (acceleration and jerk limits belong to the request).
VELOCITY_LIMIT = _frozen(TABLE2_VELOCITY_DEG, _DEG)  # rad/s
EFFORT_LIMIT = _frozen(TABLE2_TORQUE_NM)  # N m

# Table D.2: link masses (kg) and centres of mass in DH frame i (m).
LINK_MASS = _frozen([2.27, 15.91, 6.82, 3.18, 0.91, 0.45])
LINK_COM = _frozen(
    [
        [0, 0, 7.3],
        [-43.18, 0, 0],
        [0, 0, 10],
        [0, 10, 0],
        [0, 0, 1.0],
        [0, 0, 3.0],
    ],
    _CM,
)
# Table D.3: squared radii of gyration k^2 along the axes of DH frame i (m^2).
LINK_K2 = _frozen(
    [
        [84.58, 170.9, 117.6],
        [62.85, 2323.0, 2369.0],
        [132.6, 416.7, 329.2],
        [106.3, 3.145, 103.1],
        [33.97, 33.97, 4.396],
        [120.1, 120.1, 6.667],
    ],
    _CM2,
)
# Tables D.2 and D.3, row "6 (loaded)": link 6 together with its payload.
LOADED_LINK6_MASS = 2.75  # kg
LOADED_LINK6_COM = _frozen([0, 0, 8.018], _CM)  # m
LOADED_LINK6_K2 = _frozen([92.40, 92.40, 6.109], _CM2)  # m^2

INERTIA_ABOUT = "origin"
"""Table D.3's second moments are taken about the origin of DH frame i.

The report does not say. The "6 (loaded)" row decides it: it is link 6 plus a 2.30 kg
payload whose centre of mass sits at z = (2.75 * 8.018 - 0.45 * 3) / 2.30 = 9.00 cm and whose
own k_z^2 is (2.75 * 6.109 - 0.45 * 6.667) / 2.30 = 6.00 cm^2. Read about the frame origin, the
row's k_x^2 = 92.40 gives the payload's own k_x^2 as (2.75 * 92.40 - 0.45 * 120.1) / 2.30 - 9.00^2
= 5.98 cm^2, i.e. an isotropic payload (k^2 = 6 cm^2 about every axis). Read about the centre
of mass, the same row needs a payload with k_x^2 = 81 cm^2 = (9 cm)^2 but k_z^2 = 6 cm^2, the
tell-tale of a parallel-axis term about the frame origin. The origin reading also gives link 2
a plausible inertia about its centre of mass (k^2 = 62.85, 458.5, 504.5 cm^2, i.e. 0.10, 0.73,
0.80 kg m^2) where the centre-of-mass reading would give it 3.77 kg m^2 about its centre of
mass and the joint-2 axis, about seven times the 0.54 kg m^2 published for the heavier
(17.4 kg) upper arm of the better documented PUMA 560. This is the
pseudo-inertia convention of the Lagrangian (DH) formulation the report's dynamics come from,
where the link's second moments enter about the link frame. The choice does not affect
gravity torques, only the inertial ones.

Link 4's data violate the triangle inequality of principal moments by 0.055 cm^2 in either
reading (k_x^2 - k_y^2 - k_z^2 is the same about the origin and about the centre of mass,
because the offset is along y): a rounding artefact of the table, kept as printed.
"""


def inertial_table(payload: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Masses (6,), centres of mass (6, 3) and k^2 (6, 3) of links 1..6, SI.

    With ``payload`` link 6 is replaced by the "6 (loaded)" rows of Tables D.2 and D.3.
    """
    mass = np.array(LINK_MASS)
    com = np.array(LINK_COM)
    k2 = np.array(LINK_K2)
    if payload:
        mass[5] = LOADED_LINK6_MASS
        com[5] = LOADED_LINK6_COM
        k2[5] = LOADED_LINK6_K2
    return mass, com, k2


def inertia_about_com(mass: float, com: np.ndarray, k2: np.ndarray) -> np.ndarray:
    """3x3 rotational inertia about the centre of mass, axes of DH frame i (kg m^2).

    Table D.3 gives ``m k^2`` about the frame origin (:data:`INERTIA_ABOUT`); the
    parallel-axis theorem moves it to the centre of mass, as URDF and Pinocchio want.
    """
    com = np.asarray(com, dtype=float)
    about_origin = mass * np.diag(np.asarray(k2, dtype=float))
    return about_origin - mass * (com @ com * np.eye(3) - np.outer(com, com))


def dh_static(i: int) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and translation of ``Tz(d_i) Tx(a_i) Rx(alpha_i)`` (0-based i).

    This is the part of the DH transform that follows the joint rotation; it places DH
    frame i in the frame of joint i (DH frame i-1 turned by theta_i about z_{i-1}).
    """
    ca, sa = np.cos(DH_ALPHA[i]), np.sin(DH_ALPHA[i])
    rotation = np.array([[1.0, 0.0, 0.0], [0.0, ca, -sa], [0.0, sa, ca]])
    translation = np.array([DH_A[i], 0.0, DH_D[i]])
    return rotation, translation


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def build_model(payload: bool = False):
    """Pinocchio model of the PUMA 600 built directly from the DH table (no URDF).

    Joint i is a revolute joint about z of its own frame, placed at DH frame i-1 turned by
    phi_i, so that a joint value q_i gives the DH angle theta_i = q_i + phi_i. The body of link
    i is attached in DH frame i; frames named ``link1``..``link6`` and ``flange`` are DH
    frames 1..6 (the flange is DH frame 6), ``base_link`` is DH frame 0.
    """
    import pinocchio as pin

    model = pin.Model()
    model.name = "puma600_loaded" if payload else "puma600"
    model.gravity = pin.Motion(np.array([0.0, 0.0, -GRAVITY]), np.zeros(3))
    mass, com, k2 = inertial_table(payload)

    base_frame = model.addFrame(
        pin.Frame(BASE_NAME, 0, 0, pin.SE3.Identity(), pin.FrameType.BODY)
    )
    parent_joint, parent_frame = 0, base_frame
    previous_link = pin.SE3.Identity()  # DH frame i-1 in the frame of joint i-1
    for i in range(N_JOINTS):
        joint_placement = previous_link * pin.SE3(rot_z(DH_PHI[i]), np.zeros(3))
        joint_id = model.addJoint(
            parent_joint,
            pin.JointModelRZ(),
            joint_placement,
            JOINT_NAMES[i],
            np.array([EFFORT_LIMIT[i]]),
            np.array([VELOCITY_LIMIT[i]]),
            np.array([LOWER[i]]),
            np.array([UPPER[i]]),
        )
        joint_frame = model.addJointFrame(joint_id, parent_frame)
        link = pin.SE3(*dh_static(i))
        inertia = pin.Inertia(mass[i], com[i], inertia_about_com(mass[i], com[i], k2[i]))
        model.appendBodyToJoint(joint_id, inertia, link)
        parent_frame = model.addBodyFrame(LINK_NAMES[i], joint_id, link, joint_frame)
        parent_joint, previous_link = joint_id, link
    model.addFrame(
        pin.Frame(FLANGE_NAME, parent_joint, parent_frame, previous_link, pin.FrameType.OP_FRAME)
    )
    return model
