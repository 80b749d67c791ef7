"""Robot models: the packaged PUMA 600 URDF checked without trusting it.

The URDF (written by scripts/gen_puma600_urdf.py) is parsed by Pinocchio and compared with
a model built joint by joint from the DH table (planner.robots.puma_dh.build_model), with a
plain numpy product of standard DH matrices typed here from the report's Appendix D as
printed (mm, deg, cm), and with the dynamics identities that any correct model satisfies.
"""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from planner.errors import InvalidProblem
from planner.robots import PUMA600, get_robot, load_model, puma_dh, robot_names
from planner.robots.model import flange_frame, robot_info_from_model

REPO = Path(__file__).resolve().parents[2]

# Appendix D as printed, in the report's units; deliberately typed again here rather than
# imported, so that a typo or a unit slip in puma_dh shows up as a disagreement.
PRINTED_PHI_DEG = [90, 0, 90, 0, 0, 0]  # Table D.1, phi column
PRINTED_ALPHA_DEG = [-90, 0, 90, -90, 90, 0]  # Table D.1, alpha column
PRINTED_A_MM = [0, 431.8, -20.32, 0, 0, 0]  # Table D.1, a column
PRINTED_D_MM = [0, 149.09, 0, 433.07, 0, 56.25]  # Table D.1, d column
PRINTED_RANGE_DEG = [(-160, 160), (-225, 45), (-45, 225), (-110, 170), (-100, 100), (-266, 266)]
PRINTED_VELOCITY_DEG_S = list(puma_dh.TABLE2_VELOCITY_DEG)  # Table 2, velocity row
PRINTED_TORQUE_NM = list(puma_dh.TABLE2_TORQUE_NM)  # Table 2, torque row
PRINTED_MASS_KG = [2.27, 15.91, 6.82, 3.18, 0.91, 0.45]  # Table D.2
PRINTED_COM_CM = [[0, 0, 7.3], [-43.18, 0, 0], [0, 0, 10], [0, 10, 0], [0, 0, 1], [0, 0, 3]]
PRINTED_K2_CM2 = [  # Table D.3, squared radii of gyration
    [84.58, 170.9, 117.6],
    [62.85, 2323.0, 2369.0],
    [132.6, 416.7, 329.2],
    [106.3, 3.145, 103.1],
    [33.97, 33.97, 4.396],
    [120.1, 120.1, 6.667],
]
PRINTED_LOADED = (2.75, [0, 0, 8.018], [92.40, 92.40, 6.109])  # row "6 (loaded)"

G = 9.81  # m/s^2, gravity along -z_0 (joint-1 axis up), as the brief and Pinocchio default
VIA_POINT_1_DEG = list(puma_dh.TABLE1_VIA_DEG[0])  # Table 1, point 1
VIA_POINT_2_DEG = [60, 25, 180, 20, 30, 40]  # Table 1, point 2
N_SAMPLES = 25  # random configurations per check: enough to hit every joint's range
SEED = 20240601  # fixed, so a failure is reproducible


def _random_configurations(model: pin.Model, n: int = N_SAMPLES) -> np.ndarray:
    rng = np.random.default_rng(SEED)
    return rng.uniform(model.lowerPositionLimit, model.upperPositionLimit, (n, model.nq))


def _dh_matrix(theta: float, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH: Rz(theta) Tz(d) Tx(a) Rx(alpha), written out."""
    ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def _numpy_dh_frames(q: np.ndarray) -> list[np.ndarray]:
    """DH frames 1..6 in frame 0, from the printed table, theta = q + phi."""
    frames, transform = [], np.eye(4)
    for i in range(6):
        transform = transform @ _dh_matrix(
            q[i] + np.deg2rad(PRINTED_PHI_DEG[i]),
            PRINTED_D_MM[i] * 1e-3,
            PRINTED_A_MM[i] * 1e-3,
            np.deg2rad(PRINTED_ALPHA_DEG[i]),
        )
        frames.append(transform)
    return frames


def _numpy_potential_energy(q: np.ndarray) -> float:
    """Sum of m g z_com over the links, masses and centres of mass as printed."""
    energy = 0.0
    for i, frame in enumerate(_numpy_dh_frames(q)):
        com = frame @ np.append(np.asarray(PRINTED_COM_CM[i]) * 1e-2, 1.0)
        energy += PRINTED_MASS_KG[i] * G * com[2]
    return energy


@pytest.fixture(scope="module")
def urdf_model() -> pin.Model:
    return load_model("puma600")


@pytest.fixture(scope="module")
def dh_model() -> pin.Model:
    return puma_dh.build_model()


def _gravity(model: pin.Model, q_deg) -> np.ndarray:
    return pin.computeGeneralizedGravity(model, model.createData(), np.deg2rad(q_deg))


# --- the data -----------------------------------------------------------------------------


def test_dh_constants_are_appendix_d_converted_to_si():
    np.testing.assert_allclose(puma_dh.DH_PHI, np.deg2rad(PRINTED_PHI_DEG), rtol=0, atol=1e-15)
    np.testing.assert_allclose(puma_dh.DH_ALPHA, np.deg2rad(PRINTED_ALPHA_DEG), rtol=0, atol=1e-15)
    np.testing.assert_allclose(puma_dh.DH_A, np.array(PRINTED_A_MM) * 1e-3, rtol=1e-15)
    np.testing.assert_allclose(puma_dh.DH_D, np.array(PRINTED_D_MM) * 1e-3, rtol=1e-15)
    ranges = np.deg2rad(PRINTED_RANGE_DEG)
    np.testing.assert_allclose(puma_dh.LOWER, ranges[:, 0], rtol=1e-15)
    np.testing.assert_allclose(puma_dh.UPPER, ranges[:, 1], rtol=1e-15)
    velocity = np.deg2rad(PRINTED_VELOCITY_DEG_S)
    np.testing.assert_allclose(puma_dh.VELOCITY_LIMIT, velocity, rtol=1e-15)
    np.testing.assert_allclose(puma_dh.EFFORT_LIMIT, PRINTED_TORQUE_NM, rtol=1e-15)


def test_inertial_constants_are_tables_d2_d3_converted_to_si():
    mass, com, k2 = puma_dh.inertial_table()
    np.testing.assert_allclose(mass, PRINTED_MASS_KG, rtol=1e-15)
    np.testing.assert_allclose(com, np.array(PRINTED_COM_CM) * 1e-2, rtol=1e-15)
    np.testing.assert_allclose(k2, np.array(PRINTED_K2_CM2) * 1e-4, rtol=1e-15)
    mass, com, k2 = puma_dh.inertial_table(payload=True)
    np.testing.assert_allclose(mass[5], PRINTED_LOADED[0], rtol=1e-15)
    np.testing.assert_allclose(com[5], np.array(PRINTED_LOADED[1]) * 1e-2, rtol=1e-15)
    np.testing.assert_allclose(k2[5], np.array(PRINTED_LOADED[2]) * 1e-4, rtol=1e-15)


def test_registry_entry_of_puma600_agrees_with_appendix_d():
    # The registry keeps its own copy of the ranges and torque limits (no Pinocchio needed).
    np.testing.assert_allclose(PUMA600.lower, puma_dh.LOWER, rtol=1e-15)
    np.testing.assert_allclose(PUMA600.upper, puma_dh.UPPER, rtol=1e-15)
    np.testing.assert_allclose(PUMA600.effort, puma_dh.EFFORT_LIMIT, rtol=1e-15)
    assert PUMA600.joint_names == puma_dh.JOINT_NAMES


def test_loaded_row_is_link6_plus_an_isotropic_payload_about_the_frame_origin():
    """The evidence for reading Table D.3 about the link frame origin (puma_dh.INERTIA_ABOUT)."""
    m6, z6, (kx6, _, kz6) = PRINTED_MASS_KG[5], PRINTED_COM_CM[5][2], PRINTED_K2_CM2[5]
    m, (_, _, z), (kx, _, kz) = PRINTED_LOADED
    payload = m - m6
    z_payload = (m * z - m6 * z6) / payload
    kz_payload = (m * kz - m6 * kz6) / payload
    kx_payload_origin_reading = (m * kx - m6 * kx6) / payload - z_payload**2
    kx_payload_com_reading = (m * kx - m6 * (kx6 + (z - z6) ** 2)) / payload - (z_payload - z) ** 2
    assert z_payload == pytest.approx(9.0, abs=0.01)  # cm: the payload sits at a round 9 cm
    assert kz_payload == pytest.approx(6.0, abs=0.01)  # cm^2: its own k_z^2 is a round 6
    # About the origin the payload is isotropic (k_x^2 = k_z^2 = 6 cm^2, to the table's 4 digits).
    assert kx_payload_origin_reading == pytest.approx(kz_payload, abs=0.05)
    # About the centre of mass it would need k_x^2 = (9 cm)^2: the parallel-axis term itself.
    assert kx_payload_com_reading == pytest.approx(z_payload**2, abs=0.2)
    assert puma_dh.INERTIA_ABOUT == "origin"


# --- the URDF file --------------------------------------------------------------------------


def test_committed_urdf_files_are_what_the_generator_writes():
    result = subprocess.run(
        [sys.executable, str(REPO / "scripts" / "gen_puma600_urdf.py"), "--check"],
        capture_output=True,
        text=True,
    )
    assert result.returncode == 0, result.stderr


def _packaged_urdf(name: str) -> ET.Element:
    text = resources.files("planner.robots").joinpath("data", name).read_text()
    return ET.fromstring(text)


@pytest.mark.parametrize("filename", ["puma600.urdf", "puma600_loaded.urdf"])
def test_urdf_visuals_are_primitives_with_one_named_colour_per_link(filename):
    robot = _packaged_urdf(filename)
    colours = {m.get("name"): m.find("color").get("rgba") for m in robot.findall("material")}
    assert len(set(colours.values())) == len(colours)  # every named material looks different
    used_by_link: dict[str, set[str]] = {}
    for link in robot.findall("link"):
        for visual in link.findall("visual"):
            (shape,) = list(visual.find("geometry"))
            assert shape.tag in {"cylinder", "box"}  # no meshes: viewable without files
            body = link.get("name").removesuffix("_hub")  # a hub moves with its link
            used_by_link.setdefault(body, set()).add(visual.find("material").get("name"))
    expected = ["base_link", *puma_dh.LINK_NAMES]
    assert sorted(used_by_link) == sorted(expected)  # every body is drawn
    assert all(len(used) == 1 for used in used_by_link.values())  # one colour per body
    assert len({next(iter(u)) for u in used_by_link.values()}) == len(expected)  # all distinct
    assert not robot.findall(".//mesh")


def test_urdf_limits_are_table_d1_ranges_and_table_2_limits(urdf_model):
    assert tuple(urdf_model.names[1:]) == puma_dh.JOINT_NAMES
    np.testing.assert_allclose(urdf_model.lowerPositionLimit, puma_dh.LOWER, rtol=0, atol=0)
    np.testing.assert_allclose(urdf_model.upperPositionLimit, puma_dh.UPPER, rtol=0, atol=0)
    np.testing.assert_allclose(urdf_model.velocityLimit, puma_dh.VELOCITY_LIMIT, rtol=0, atol=0)
    np.testing.assert_allclose(urdf_model.effortLimit, puma_dh.EFFORT_LIMIT, rtol=0, atol=0)


def test_total_mass_is_the_sum_of_table_d2(urdf_model, dh_model):
    total = sum(PRINTED_MASS_KG)  # 29.54 kg, nothing else carries mass
    assert sum(inertia.mass for inertia in urdf_model.inertias) == pytest.approx(total, rel=1e-12)
    assert sum(inertia.mass for inertia in dh_model.inertias) == pytest.approx(total, rel=1e-12)


def test_link_inertias_are_m_k2_about_the_dh_frame_origins(urdf_model):
    # Each body of the URDF model, moved into its DH frame link{i}, must show Table D.3's
    # m k^2 as its second moments about that frame's origin (the reading we chose), the
    # Table D.2 centre of mass, and no products of inertia.
    for i, link in enumerate(puma_dh.LINK_NAMES):
        frame = urdf_model.frames[urdf_model.getFrameId(link)]
        inertia = frame.placement.actInv(urdf_model.inertias[frame.parentJoint])
        about_origin = inertia.matrix()[3:, 3:]
        expected = PRINTED_MASS_KG[i] * np.diag(PRINTED_K2_CM2[i]) * 1e-4
        np.testing.assert_allclose(about_origin, expected, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(inertia.lever, np.array(PRINTED_COM_CM[i]) * 1e-2, atol=1e-15)


def test_urdf_and_dh_built_models_have_the_same_bodies(urdf_model, dh_model):
    for joint in range(1, 7):
        a, b = urdf_model.inertias[joint], dh_model.inertias[joint]
        np.testing.assert_allclose(a.matrix(), b.matrix(), rtol=1e-12, atol=1e-14)


# --- kinematics -----------------------------------------------------------------------------


def test_every_link_frame_is_the_dh_frame_at_random_configurations(urdf_model, dh_model):
    data_urdf, data_dh = urdf_model.createData(), dh_model.createData()
    names = [*puma_dh.LINK_NAMES, "flange"]
    for q in _random_configurations(urdf_model):
        pin.framesForwardKinematics(urdf_model, data_urdf, q)
        pin.framesForwardKinematics(dh_model, data_dh, q)
        dh_frames = _numpy_dh_frames(q)
        targets = [*dh_frames, dh_frames[5]]  # the flange is DH frame 6
        for name, target in zip(names, targets):
            for model, data in ((urdf_model, data_urdf), (dh_model, data_dh)):
                placement = data.oMf[model.getFrameId(name)]
                # 1e-12 m / 1e-12: the same transforms in a different order of products
                np.testing.assert_allclose(placement.homogeneous, target, atol=1e-12)


def test_zero_configuration_stretches_the_arm_along_y0(urdf_model):
    # Hand-derived: theta = phi at q = 0 puts the upper arm, forearm and tool along +y_0,
    # the shoulder offset d_2 along -x_0 and the elbow offset a_3 along +z_0.
    data = urdf_model.createData()
    pin.framesForwardKinematics(urdf_model, data, np.zeros(6))
    flange = data.oMf[urdf_model.getFrameId(flange_frame("puma600"))].translation
    a2, a3, d2, d4, d6 = 0.4318, -0.02032, 0.14909, 0.43307, 0.05625  # Table D.1, m
    np.testing.assert_allclose(flange, [-d2, a2 + d4 + d6, -a3], atol=1e-12)


# --- dynamics ------------------------------------------------------------------------------


def test_rnea_equals_mass_matrix_times_acceleration_plus_nonlinear_effects(urdf_model, dh_model):
    rng = np.random.default_rng(SEED + 1)
    data, data_dh = urdf_model.createData(), dh_model.createData()
    for q in _random_configurations(urdf_model):
        v = rng.uniform(-1, 1, 6) * urdf_model.velocityLimit  # up to the Table 2 speeds
        a = rng.uniform(-2, 2, 6)  # rad/s^2, a few times the Table 2 accelerations
        tau = pin.rnea(urdf_model, data, q, v, a)
        mass_matrix = pin.crba(urdf_model, data, q)
        mass_matrix = np.triu(mass_matrix) + np.triu(mass_matrix, 1).T  # crba fills the upper half
        h = pin.nonLinearEffects(urdf_model, data, q, v)
        # 1e-9 N m: round-off of two algorithms on torques of order 100 N m
        np.testing.assert_allclose(tau, mass_matrix @ a + h, atol=1e-9)
        np.testing.assert_allclose(tau, pin.rnea(dh_model, data_dh, q, v, a), atol=1e-9)
        assert np.all(np.linalg.eigvalsh(mass_matrix) > 0)  # D(q) of eq. (52) is positive definite


def test_gravity_torque_is_the_gradient_of_the_potential_energy(urdf_model):
    data = urdf_model.createData()
    step = 1e-6  # rad: central differences, error ~ step^2 * V''' ~ 1e-10 N m
    for q in _random_configurations(urdf_model, 10):
        gravity = pin.computeGeneralizedGravity(urdf_model, data, q)
        gradient = np.empty(6)
        independent = np.empty(6)
        for j in range(6):
            dq = np.zeros(6)
            dq[j] = step
            up = pin.computePotentialEnergy(urdf_model, data, q + dq)
            down = pin.computePotentialEnergy(urdf_model, data, q - dq)
            gradient[j] = (up - down) / (2 * step)
            independent[j] = (
                _numpy_potential_energy(q + dq) - _numpy_potential_energy(q - dq)
            ) / (2 * step)
        # 1e-6 N m: the finite-difference round-off (1e-16 * 100 J / 1e-6 rad) dominates
        np.testing.assert_allclose(gravity, gradient, atol=1e-6)
        np.testing.assert_allclose(gravity, independent, atol=1e-6)  # numpy DH, printed data


def test_gravity_torque_at_via_point_1(urdf_model):
    """Table 1 row 1, standard DH frames, masses and centres of mass as printed.

    Computed: [0, -60.0323, -13.5515, 0.00356, -0.15988, 0] N m, i.e. the expected
    [0, -60.0, -13.6, 0.004, -0.16, 0] to the digits given, so frames, offsets and signs
    agree. The value is the torque each actuator must apply to hold the pose.
    """
    tau = _gravity(urdf_model, VIA_POINT_1_DEG)
    # Joint 1's axis is vertical, so gravity does no work along it: exactly zero.
    assert tau[0] == pytest.approx(0.0, abs=1e-12)
    # Link 6's centre of mass is on the joint-6 axis (Table D.2: x = y = 0): exactly zero.
    assert tau[5] == pytest.approx(0.0, abs=1e-12)
    assert tau[1] == pytest.approx(-60.0, abs=0.05)  # expected figure, given to 0.1 N m
    assert tau[2] == pytest.approx(-13.6, abs=0.05)  # expected figure, given to 0.1 N m
    assert tau[3] == pytest.approx(0.004, abs=0.0005)  # expected figure, given to 0.001 N m
    assert tau[4] == pytest.approx(-0.16, abs=0.005)  # expected figure, given to 0.01 N m
    # The inertia reading (origin vs centre of mass) must not matter for gravity: the DH-built
    # model agrees to round-off.
    np.testing.assert_allclose(tau, _gravity(puma_dh.build_model(), VIA_POINT_1_DEG), atol=1e-12)


def test_gravity_torque_at_via_point_2_exceeds_18_nm_on_joint_3(urdf_model):
    """Table 1 row 2: joints 2 and 3 each carry about 22 N m of gravity.

    Computed: [0, -21.6624, 21.9496, -0.0728, 0.2473, 0] N m. A joint-3 torque limit of
    18 N m therefore cannot hold via-point 2 (used by the dynamics tests of the planner).
    """
    tau = _gravity(urdf_model, VIA_POINT_2_DEG)
    assert tau[1] == pytest.approx(-21.662, abs=0.001)  # computed figure, to 1 mN m
    assert tau[2] == pytest.approx(21.950, abs=0.001)  # computed figure, to 1 mN m
    assert abs(tau[2]) > 18.0  # the margin the planner's infeasibility test relies on
    assert abs(tau[2]) < puma_dh.EFFORT_LIMIT[2]  # while Table 2's 89.4 N m holds it


def test_loaded_variant_changes_only_link_6(urdf_model):
    loaded = load_model("puma600", payload=True)
    assert loaded.inertias[6].mass == pytest.approx(2.75, rel=1e-15)  # row "6 (loaded)"
    built = puma_dh.build_model(payload=True)
    np.testing.assert_allclose(loaded.inertias[6].matrix(), built.inertias[6].matrix(), atol=1e-14)
    for joint in range(1, 6):  # links 1-5 are the same bodies
        np.testing.assert_allclose(
            loaded.inertias[joint].matrix(), urdf_model.inertias[joint].matrix(), rtol=1e-15
        )
    # Total 29.54 - 0.45 + 2.75 = 31.84 kg.
    assert sum(i.mass for i in loaded.inertias) == pytest.approx(31.84, rel=1e-12)
    # The payload's centre of mass is on the joint-6 axis too, so joint 6 still feels no
    # gravity, while the heavier wrist loads joint 5 more (lever 8.018 cm, 2.75 kg).
    tau_empty = _gravity(urdf_model, VIA_POINT_1_DEG)
    tau_loaded = _gravity(loaded, VIA_POINT_1_DEG)
    assert tau_loaded[5] == pytest.approx(0.0, abs=1e-12)
    assert abs(tau_loaded[4]) > abs(tau_empty[4])


# --- loading and the registry ---------------------------------------------------------------


def test_load_model_returns_independent_copies():
    first = load_model("puma600")
    first.effortLimit[:] = 1.0  # a caller tightening limits on its copy...
    assert load_model("puma600").effortLimit[2] == pytest.approx(89.4)  # ...affects no one else


def test_unknown_robot_and_foreign_payload_are_invalid_problems():
    with pytest.raises(InvalidProblem):
        load_model("puma560")  # never registered
    with pytest.raises(InvalidProblem):
        load_model("ur5", payload=True)  # only the PUMA 600 has a loaded variant
    with pytest.raises(InvalidProblem):
        flange_frame("puma560")


def test_ur5_from_example_robot_data_has_sane_dimensions():
    model = load_model("ur5")
    assert model.nq == 6
    data = model.createData()
    pin.framesForwardKinematics(model, data, np.zeros(6))
    flange = data.oMf[model.getFrameId(flange_frame("ur5"))].translation
    # Zero configuration stretches the arm horizontally: reach a2 + a3 = 0.425 + 0.39225 m.
    assert flange[0] == pytest.approx(0.81725, abs=1e-3)
    total = sum(inertia.mass for inertia in model.inertias)
    assert 15.0 < total < 25.0  # kg: the UR5 weighs 18.4 kg by its data sheet
    # Holding the stretched arm needs less than the 150 N m shoulder limit, but not nothing.
    gravity = pin.computeGeneralizedGravity(model, data, np.zeros(6))
    assert 10.0 < abs(gravity[1]) < model.effortLimit[1]


def test_panda_from_example_robot_data_is_a_seven_joint_arm():
    model = load_model("panda")
    assert model.nq == 7  # the two finger joints are locked
    assert model.existFrame(flange_frame("panda"))
    data = model.createData()
    q = 0.5 * (model.lowerPositionLimit + model.upperPositionLimit)  # mid-range pose
    pin.framesForwardKinematics(model, data, q)
    reach = np.linalg.norm(data.oMf[model.getFrameId(flange_frame("panda"))].translation)
    assert 0.2 < reach < 1.2  # m: the panda's reach is 0.855 m from its shoulder
    assert np.all(np.abs(pin.computeGeneralizedGravity(model, data, q)) < model.effortLimit)


def test_registry_lists_the_example_arms_and_keeps_the_puma():
    assert {"puma600", "ur5", "panda"} <= set(robot_names())
    assert get_robot("puma600") is PUMA600
    ur5 = get_robot("ur5")
    assert ur5.n_joints == 6
    np.testing.assert_allclose(ur5.effort, [150, 150, 150, 28, 28, 28])  # N m, from its URDF
    assert np.all(ur5.lower < ur5.upper)
    info = robot_info_from_model("panda")
    assert get_robot("panda").joint_names == info.joint_names == tuple(
        f"panda_joint{i}" for i in range(1, 8)
    )
    with pytest.raises(InvalidProblem):
        get_robot("puma560")
