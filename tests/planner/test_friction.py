"""Friction from the URDF (``<dynamics damping friction>``): parsed with the hostile-input
rules, viscous and Coulomb terms in the torque check (planner.dynamics.joint_torques, which
the verifier calls) and in the planning."""

import numpy as np
import pinocchio as pin
import pytest

from planner import InvalidProblem, Limits, Problem
from planner.dynamics import coulomb_torques, friction_torques, joint_torques
from planner.robots import load_model, robot_from_urdf
from tests.helpers.plans import plan_verified
from tests.helpers.urdf import THREE_JOINT_LIMITS, THREE_JOINT_URDF

DAMPING = (0.4, 0.05, 2.0)
FRICTION = (1.5, 0.2, 3.0)


def with_friction(damping=DAMPING, friction=FRICTION) -> str:
    text = THREE_JOINT_URDF
    for joint, d, f in zip(("shoulder", "wrist", "slide"), damping, friction):
        head = f'<joint name="{joint}" '
        i = text.index(head)
        end = text.index("</joint>", i)
        text = text[:end] + f'<dynamics damping="{d}" friction="{f}"/>' + text[end:]
    return text


def test_the_urdfs_damping_and_friction_are_read_per_joint_into_the_model():
    info = robot_from_urdf(with_friction(), joint_limits=THREE_JOINT_LIMITS)
    assert [(j.damping, j.friction) for j in info.urdf.joints] == list(zip(DAMPING, FRICTION))
    model = load_model(info.key)
    np.testing.assert_array_equal(model.damping, DAMPING)
    np.testing.assert_array_equal(model.friction, FRICTION)


def test_a_joint_without_dynamics_has_no_friction():
    info = robot_from_urdf(THREE_JOINT_URDF, joint_limits=THREE_JOINT_LIMITS)
    assert all(j.damping == 0.0 and j.friction == 0.0 for j in info.urdf.joints)
    assert not np.any(load_model(info.key).damping) and not np.any(load_model(info.key).friction)


@pytest.mark.parametrize("attr, value", [("damping", "-0.1"), ("friction", "-2"), ("friction", "inf"),
                                         ("damping", "nan"), ("damping", "a lot")])
def test_a_negative_or_non_finite_friction_is_refused_naming_the_joint(attr, value):
    text = with_friction().replace(f'<dynamics damping="{DAMPING[1]}" friction="{FRICTION[1]}"/>',
                                   f'<dynamics {attr}="{value}"/>')
    with pytest.raises(InvalidProblem) as e:
        robot_from_urdf(text)
    assert e.value.field == "robot.urdf" and "'wrist'" in str(e.value)


@pytest.mark.parametrize("K", [3, 200])  # the per-sample loop and the batched RNEA
def test_joint_torques_add_viscous_and_coulomb_friction_to_the_rnea(K):
    model = load_model(robot_from_urdf(with_friction(), joint_limits=THREE_JOINT_LIMITS).key)
    data = model.createData()
    rng = np.random.default_rng(K)
    q, qd, qdd = rng.uniform(-1, 1, (K, 3)) * [1, 3, 0.1], rng.uniform(-2, 2, (K, 3)), rng.uniform(-5, 5, (K, 3))
    qd[0] = 0.0  # at rest the Coulomb term is 0
    rnea = np.array([pin.rnea(model, data, q[k], qd[k], qdd[k]) for k in range(K)])
    expect = rnea + np.array(DAMPING) * qd + np.array(FRICTION) * np.sign(qd)
    np.testing.assert_allclose(joint_torques(model, data, q, qd, qdd), expect, rtol=1e-13, atol=1e-12)
    np.testing.assert_allclose(friction_torques(model, qd), expect - rnea, rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(coulomb_torques(model, qd)[0], 0.0)


@pytest.mark.parametrize("method", ["joint", "report"])
def test_a_plan_with_friction_is_verified_with_it_and_holds_a_tight_torque(method):
    info = robot_from_urdf(with_friction(), joint_limits=THREE_JOINT_LIMITS)
    via = np.array([[0.0, 0.0, 0.0], [0.7, 3.5, 0.2], [-0.5, 12.6, 0.05], [0.2, 11.3, 0.25]])

    def problem(torque):
        lim = Limits(info.velocity.copy(), info.acceleration.copy(), info.jerk.copy(), info.lower.copy(),
                     info.upper.copy(), np.asarray(torque, float))
        return Problem(via, lim, robot=info.key, dynamics=True, joint_names=list(info.joint_names),
                       dynamics_method=method)

    free = plan_verified(problem(info.effort))
    peak = np.asarray(free.verification.max_ratio.torque) * info.effort
    model = load_model(info.key)
    t = free.trajectory.sample_times(1000.0)
    q, qd, qdd = (free.trajectory.evaluate(t, k) for k in range(3))
    no_friction = np.array([pin.rnea(model, model.createData(), q[k], qd[k], qdd[k]) for k in range(len(t))])
    with_it = no_friction + friction_torques(model, qd)
    # the verifier's torque includes the friction
    np.testing.assert_allclose(peak, np.abs(with_it).max(axis=0), rtol=1e-12)
    assert np.all(np.abs(np.abs(with_it).max(axis=0) - np.abs(no_friction).max(axis=0)) > 0.05)
    tight = info.effort.copy()
    # the slide: 3 N m of gravity and 3 N of Coulomb friction that no slowing down removes,
    # about 7.2 N at the peak
    tight[2] = 0.92 * peak[2]
    p = plan_verified(problem(tight))
    assert p.total_time > free.total_time and p.verification.max_ratio.torque[2] <= 1.0 + 1e-6
