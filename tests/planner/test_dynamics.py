"""Dynamics of section III.7: batched RNEA, the scaling law (eq. 54), the sign-correct scale
factor (eqs. 55-57 as corrected in docs/ocqs-notes.md), holdability of via-points, torque
ratios of the report's PUMA 600 plan.

The PUMA plan is the conftest's ``puma_plans("constrained", True)``: the report's Table 1
via-points and Table 2 limits, planned once and passed through the verifier gate.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from planner.dynamics import (
    Dynamics,
    check_holdable,
    gravity_torques,
    joint_torques,
    required_scale,
    scaled_torques,
    torque_profile,
    torque_ratios,
)
from planner.errors import InfeasibleProblem, InvalidProblem
from planner.robots import PUMA600, get_robot, load_model, puma_dh
from tests.helpers.plans import PUMA_VIA_DEG

RATE = 1000.0  # Hz: the sampling rate for torque checks
PUMA_TORQUE_NM = np.array(puma_dh.TABLE2_TORQUE_NM)  # report, Table 2


@pytest.fixture(scope="module")
def puma():
    model = load_model("puma600")
    return model, model.createData()


@pytest.fixture(scope="module")
def puma_samples(puma_plans):
    """(t, q, qd, qdd, tau, c) of the report's PUMA plan at 1 kHz."""
    model = load_model("puma600")
    data = model.createData()
    traj = puma_plans("constrained", True).trajectory
    t = traj.sample_times(RATE)
    q, qd, qdd = (traj.evaluate(t, k) for k in range(3))
    return t, q, qd, qdd, joint_torques(model, data, q, qd, qdd), gravity_torques(model, data, q)


def _loop_rnea(model, data, q, qd, qdd):
    """pinocchio.rnea sample by sample, plus the URDF's friction (the Panda's damping 0.003)."""
    tau = np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(len(q))])
    return tau + model.damping * qd + model.friction * np.sign(qd)


# --- batched RNEA ----------------------------------------------------------------------------

@pytest.mark.parametrize("robot", ["puma600", "ur5", "panda"])
@pytest.mark.parametrize("K", [1, 15, 16, 500])  # 15 / 16 straddle the loop / batch switch
def test_batched_rnea_equals_a_per_sample_rnea_loop(robot, K):
    model = load_model(robot)
    data = model.createData()
    rng = np.random.default_rng(K)
    q = rng.uniform(-np.pi, np.pi, (K, model.nq))
    qd, qdd = rng.uniform(-2, 2, (K, model.nv)), rng.uniform(-5, 5, (K, model.nv))
    # Same C++ RNEA, same operations in the same order: equal to the last bit in pin 4.1.
    np.testing.assert_array_equal(joint_torques(model, data, q, qd, qdd), _loop_rnea(model, data, q, qd, qdd))


def test_two_thread_pool_gives_the_same_torques_as_the_loop(puma):
    model, data = puma
    rng = np.random.default_rng(2)
    q, qd, qdd = (rng.uniform(-2, 2, (300, 6)) for _ in range(3))
    # Threads only split the samples between them; each sample's arithmetic is unchanged.
    np.testing.assert_array_equal(Dynamics(model, threads=2).torques(q, qd, qdd), _loop_rnea(model, data, q, qd, qdd))


@pytest.mark.parametrize("K", [3, 400])
def test_batched_gravity_equals_compute_generalized_gravity(puma, K):
    model, data = puma
    q = np.random.default_rng(K).uniform(-np.pi, np.pi, (K, 6))
    ref = np.array([pin.computeGeneralizedGravity(model, data, x) for x in q])
    # RNEA at qd = qdd = 0 is c(q) (eq. 52); 1e-12 N m is rounding on torques of ~60 N m.
    np.testing.assert_allclose(gravity_torques(model, data, q), ref, rtol=0, atol=1e-12)


def test_joint_torques_rejects_a_wrong_number_of_joints(puma):
    model, data = puma
    with pytest.raises(InvalidProblem):
        joint_torques(model, data, np.zeros((4, 5)), np.zeros((4, 5)), np.zeros((4, 5)))


# --- the scaling law, eq. (54) ---------------------------------------------------------------

@pytest.mark.parametrize("K", [1.0, 1.3, 2.5])
def test_retiming_the_puma_plan_by_k_maps_torque_by_eq_54(puma, puma_samples, K):
    model, data = puma
    _, q, qd, qdd, tau, c = puma_samples
    # t -> K t on the same path: same q, qd / K, qdd / K^2 (section III.7).
    retimed = joint_torques(model, data, q, qd / K, qdd / K**2)
    # (tau - c)/K^2 + c exactly up to rounding: torques are below 70 N m, 1e-9 is far above
    # the ~1e-13 rounding of the RNEA and far below any modelling effect.
    np.testing.assert_allclose(retimed, scaled_torques(tau, c, K), rtol=0, atol=1e-9)


# --- required_scale, eqs. (55)-(57) with signs -----------------------------------------------

def test_required_scale_is_one_when_the_limits_already_hold():
    tau, c = np.array([[10.0, -5.0]]), np.array([[2.0, -1.0]])
    # |tau| < limit already: eq. (57) keeps K* = 1 instead of speeding up.
    assert required_scale(tau, c, [20.0, 20.0]).overall == 1.0


def test_required_scale_bounds_a_negative_excess_with_the_limit_plus_gravity():
    # tau = -30, c = -20, limit 25: d = -10 < 0, so K*^2 >= 10 / (25 - 20) = 2. Eq. (56) as
    # printed would give (-10)/(25 + 20) < 0, whose square root is not a number.
    s = required_scale([[-30.0]], [[-20.0]], [25.0])
    assert s.overall == pytest.approx(np.sqrt(2.0), rel=1e-15)
    assert scaled_torques([[-30.0]], [[-20.0]], s.overall)[0, 0] == pytest.approx(-25.0, rel=1e-14)


def test_required_scale_bounds_a_positive_excess_with_the_limit_minus_gravity():
    # tau = 30, c = 20, limit 25: d = 10 > 0, so K*^2 >= 10 / (25 - 20) = 2.
    assert required_scale([[30.0]], [[20.0]], [25.0]).overall == pytest.approx(np.sqrt(2.0), rel=1e-15)


def test_required_scale_reports_gravity_at_the_limit_as_infeasible():
    # |c| = 26 > 25: tau' -> c as K* grows (eq. 54), so no K* reaches the limit.
    with pytest.raises(InfeasibleProblem, match="joint2") as e:
        required_scale([[0.0, 30.0]], [[0.0, -26.0]], [25.0, 25.0])
    assert e.value.joint == 1


def test_required_scale_makes_joint_1_at_4_nm_fit_and_no_less_does(puma, puma_samples):
    model, data = puma
    _, q, qd, qdd, tau, c = puma_samples
    lim = PUMA_TORQUE_NM.copy()
    lim[0] = 4.0  # N m: joint 1's axis is vertical (c_1 = 0), so only inertia can load it
    peak = np.abs(tau[:, 0]).max()
    # Measured 4.21 N m on this plan (the "about 8.3 N m" is for a faster trajectory):
    # above 4 N m, so torque binds; below 5 N m, since this plan is already slow (14 s).
    assert 4.0 < peak < 5.0, f"joint 1 peak inertial torque {peak:.3f} N m"
    s = required_scale(tau, c, lim)
    assert s.overall > 1.0 and s.joint == 0
    # c_1 = 0 for a vertical axis, so eq. (54) gives K*^2 = peak / 4 exactly.
    assert s.overall == pytest.approx(np.sqrt(peak / 4.0), rel=1e-9)
    fits = joint_torques(model, data, q, qd / s.overall, qdd / s.overall**2)
    # 1e-9 N m: rounding of the re-timed RNEA at the binding sample, where equality holds.
    assert np.all(np.abs(fits) <= lim + 1e-9)
    k = s.overall * (1 - 1e-4)  # 0.01 % faster: joint 1 then exceeds 4 N m by ~0.02 %
    over = joint_torques(model, data, q, qd / k, qdd / k**2)
    assert np.abs(over[:, 0]).max() > lim[0]


def test_per_sample_factors_scale_each_sample_into_its_limit(puma_samples):
    _, _, _, _, tau, c = puma_samples
    lim = PUMA_TORQUE_NM.copy()
    lim[0] = 4.0  # as above: binds at a few samples only
    s = required_scale(tau, c, lim)
    # Local scaling (section III.7) needs only each sample's own factor, not the global one.
    assert np.all(np.abs(scaled_torques(tau, c, s.per_sample)) <= lim + 1e-9)
    # Most of the trajectory needs no scaling: that is why the report scales locally.
    assert (s.per_sample == 1.0).mean() > 0.5


# --- check_holdable: gravity alone against the limits ---------------------------------------

def test_joint_3_at_18_nm_cannot_hold_via_point_2(puma):
    model, data = puma
    lim = PUMA_TORQUE_NM.copy()
    lim[2] = 18.0  # N m, below joint 3's ~22 N m of gravity torque at via-point 2
    with pytest.raises(InfeasibleProblem) as e:
        check_holdable(model, data, np.deg2rad(PUMA_VIA_DEG), lim, PUMA600.joint_names)
    # Via-point 2 of the report is index 1; joint 3 is index 2.
    assert (e.value.joint, e.value.via_point) == (2, 1)
    assert "joint3" in str(e.value) and "via-point 1" in str(e.value) and "via-point 2" in str(e.value)


def test_the_report_limits_hold_every_via_point(puma):
    model, data = puma
    c = check_holdable(model, data, np.deg2rad(PUMA_VIA_DEG), PUMA_TORQUE_NM, PUMA600.joint_names)
    # Joint 3 at via-point 2: about 22 N m (measured 21.95 N m), within the report's 89.4 N m.
    assert 21.0 < c[1, 2] < 23.0
    assert np.all(np.abs(c) < PUMA_TORQUE_NM)


# --- torque profile and ratios of the report's plan -----------------------------------------

def test_torque_profile_samples_the_plan_at_the_rate(puma, puma_plans):
    model, data = puma
    traj = puma_plans("constrained", True).trajectory
    t, tau = torque_profile(model, data, traj, RATE)
    np.testing.assert_array_equal(t, traj.sample_times(RATE))
    assert tau.shape == (len(t), 6) and np.isfinite(tau).all()


def test_torque_does_not_bind_on_the_report_plan_with_the_report_limits(puma_samples):
    _, q, _, _, tau, _ = puma_samples
    r = torque_ratios(tau, PUMA_TORQUE_NM)
    # Measured about [0.04, 0.34, 0.27, 0.01, 0.02, 0.00]: the issue expects ~36 % at most.
    assert np.all(r < 1.0)
    assert int(np.argmax(r)) == 1
    # The plan ends at rest at via-point 8, where tau = c: joint 2 holds 60.95 N m there.
    assert r[1] >= 60.9 / PUMA_TORQUE_NM[1]
    assert r[1] < 0.5


def test_torque_ratios_are_max_abs_torque_over_limit():
    tau = np.array([[1.0, -4.0], [-3.0, 2.0]])
    np.testing.assert_array_equal(torque_ratios(tau, [6.0, 8.0]), [0.5, 0.5])  # 3/6, 4/8


def test_check_holdable_gives_one_gravity_torque_per_joint_of_the_ur5():
    info = get_robot("ur5")
    model = load_model("ur5")
    c = check_holdable(model, model.createData(), np.zeros((1, model.nq)), info.effort, info.joint_names)
    assert c.shape == (1, info.n_joints)


def test_own_factor_brings_the_own_inertia_term_within_what_the_rest_leaves():
    from planner.dynamics.scaling import own_factor

    # tau = own + rest = 3 + 0.5 against 2 N m: own / g^2 <= 1.5, g^2 = 2; negative side alike
    g = own_factor(np.array([1.5, 1.5]), np.array([2.0, -2.0]), np.array([3.5, -3.5]), np.array([2.0, 2.0]))
    np.testing.assert_allclose(g, np.sqrt(2.0))
    assert 3.0 / g[0] ** 2 + 0.5 == pytest.approx(2.0)
    # no own term of the excess's sign, or a rest beyond the limit: no factor
    g = own_factor(np.array([1.0, 1.0]), np.array([-1.0, 0.5]), np.array([2.5, 2.6]), np.array([2.0, 2.0]))
    assert np.isinf(g).all()
    # within the limit already: 1
    assert own_factor(np.array([1.0]), np.array([1.0]), np.array([1.5]), np.array([2.0]))[0] == 1.0
