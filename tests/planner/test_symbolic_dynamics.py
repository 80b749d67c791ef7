"""The symbolic RNEA (planner.dynamics.symbolic) against Pinocchio's own.

On 200 random states per model: the PUMA 600 (with and without payload), every arm of the
registry, and models built here with every joint kind supported (revolute about x, y, z and
an unaligned axis, prismatic likewise, continuous about x, y, z and an unaligned axis, a
branch, armature): tau against ``pinocchio.rnea``, the gravity against
``computeGeneralizedGravity``, the derivatives against ``computeRNEADerivatives``, the
friction terms against their formula. With ``-s`` the accuracy, build and evaluation times
and graph sizes are printed; nothing is asserted on time.
"""

from __future__ import annotations

import time
import zlib

import numpy as np
import pinocchio as pin
import pytest

ca = pytest.importorskip("casadi")

from planner.dynamics.symbolic import (  # noqa: E402
    gravity_function,
    pinocchio_configuration,
    rnea_expression,
    rnea_function,
)
from planner.errors import InvalidProblem  # noqa: E402
from planner.robots import load_model, robot_names  # noqa: E402

STATES = 200
TOL = 1e-10  # relative to the torque scale max(1 N m, max |tau|) of each state


def _random_placement(rng) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(*rng.uniform(-np.pi, np.pi, 3)), rng.uniform(-0.5, 0.5, 3))


def _random_inertia(rng) -> pin.Inertia:
    B = rng.normal(size=(3, 3))
    return pin.Inertia(float(rng.uniform(0.5, 5.0)), rng.uniform(-0.3, 0.3, 3), 0.1 * (B @ B.T) + 0.01 * np.eye(3))


def _every_kind_model(seed: int = 3) -> pin.Model:
    """A tree with every joint kind built by addJoint: joint 6 branches off joint 2."""
    rng = np.random.default_rng(seed)
    kinds = [pin.JointModelRX(), pin.JointModelRY(), pin.JointModelRZ(),
             pin.JointModelRevoluteUnaligned(np.array([0.0, 0.6, -0.8])),
             pin.JointModelPX(), pin.JointModelPY(), pin.JointModelPZ(),
             pin.JointModelPrismaticUnaligned(np.array([0.48, 0.6, 0.64])),
             pin.JointModelRUBX(), pin.JointModelRUBY(), pin.JointModelRUBZ()]
    model = pin.Model()
    model.name = "every_kind"
    parent = 0
    for k, joint in enumerate(kinds):
        parent = model.addJoint(2 if k == 5 else parent, joint, _random_placement(rng), f"j{k}")
        model.appendBodyToJoint(parent, _random_inertia(rng), _random_placement(rng))
    model.armature = rng.uniform(0.0, 0.5, model.nv)
    model.gravity = pin.Motion(np.array([0.3, -0.2, -9.81]), np.zeros(3))
    return model


# Pinocchio's Python bindings cannot set the axis of a RevoluteUnboundedUnaligned joint;
# its URDF parser makes one for a continuous joint about an unaligned axis.
_URDF = """<robot name="continuous_unaligned">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0.1 0.2 0.3" rpy="0.1 0.2 0.3"/><mass value="2"/>
    <inertia ixx="0.3" ixy="0.01" ixz="0.02" iyy="0.4" iyz="0.03" izz="0.5"/></inertial></link>
  <link name="l2"><inertial><origin xyz="0.2 -0.1 0.05" rpy="0.4 -0.3 0.2"/><mass value="1.5"/>
    <inertia ixx="0.2" ixy="0.0" ixz="0.01" iyy="0.25" iyz="0.0" izz="0.1"/></inertial></link>
  <link name="l3"><inertial><origin xyz="0.0 0.1 0.2"/><mass value="0.7"/>
    <inertia ixx="0.05" ixy="0.0" ixz="0.0" iyy="0.04" iyz="0.0" izz="0.03"/></inertial></link>
  <joint name="j1" type="continuous"><parent link="base"/><child link="l1"/>
    <origin xyz="0.1 0 0.2" rpy="0.3 0 0"/><axis xyz="0 0.6 0.8"/><dynamics damping="0.5" friction="0.7"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.3 0.1 0" rpy="0 0.5 1.0"/><axis xyz="0.36 0.48 0.8"/>
    <limit lower="-2" upper="2" effort="10" velocity="3"/><dynamics damping="0.2" friction="0.1"/></joint>
  <joint name="j3" type="prismatic"><parent link="l2"/><child link="l3"/>
    <origin xyz="0 0.2 0.1" rpy="1.0 0 0.3"/><axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="50" velocity="1"/></joint>
</robot>"""


def _urdf_model() -> pin.Model:
    model = pin.buildModelFromXML(_URDF)
    model.gravity = pin.Motion(np.array([0.0, 0.0, -9.81]), np.zeros(3))
    return model


def _models():
    out = {"puma600": load_model("puma600"), "puma600+payload": load_model("puma600", payload=True)}
    for name in robot_names():
        if name != "puma600":
            out[name] = load_model(name)
    out["every_kind"] = _every_kind_model()
    out["continuous_unaligned"] = _urdf_model()
    return out


MODELS = _models()


def _states(model, rng, K: int = STATES):
    """K random (q, v, a) of shape (K, nv): q inside the position limits where they are
    finite and below 4 (rad or m), else in [-pi, pi]; v inside the velocity limits (else
    +-3); a in +-20."""
    lo = np.full(model.nv, -np.pi)
    hi = np.full(model.nv, np.pi)
    vmax = np.full(model.nv, 3.0)
    ok = np.isfinite(model.lowerPositionLimit) & np.isfinite(model.upperPositionLimit)
    if model.nq == model.nv:
        ok &= (np.abs(model.lowerPositionLimit) < 4) & (np.abs(model.upperPositionLimit) < 4)
        lo[ok], hi[ok] = model.lowerPositionLimit[ok], model.upperPositionLimit[ok]
        vok = np.isfinite(model.velocityLimit) & (model.velocityLimit > 0) & (model.velocityLimit < 100)
        vmax[vok] = model.velocityLimit[vok]
    q = rng.uniform(lo, hi, (K, model.nv))
    v = rng.uniform(-vmax, vmax, (K, model.nv))
    a = rng.uniform(-20.0, 20.0, (K, model.nv))
    return q, v, a


def _batch(f, *args):
    """f evaluated on K states at once (casadi's map over the columns), shape (K, nv)."""
    K = args[0].shape[0]
    return np.array(f.map(K)(*(x.T for x in args))).T


def _scaled_error(reference: np.ndarray, value: np.ndarray) -> np.ndarray:
    scale = np.maximum(1.0, np.abs(reference).max(axis=1))
    return np.abs(value - reference).max(axis=1) / scale


@pytest.mark.parametrize("name", list(MODELS))
def test_rnea_matches_pinocchio(name):
    model = MODELS[name]
    data = model.createData()
    q, v, a = _states(model, np.random.default_rng(zlib.crc32(name.encode())))
    qp = pinocchio_configuration(model, q)
    reference = np.array([pin.rnea(model, data, qp[k], v[k], a[k]) for k in range(len(q))])
    tau = _batch(rnea_function(model), q, v, a)
    err = _scaled_error(reference, tau)
    print(f"\n{name}: max |tau - rnea| = {np.abs(tau - reference).max():.2e} N m, "
          f"relative {err.max():.2e}, torque scale up to {np.abs(reference).max():.4g} N m")
    assert err.max() <= TOL


@pytest.mark.parametrize("name", list(MODELS))
def test_gravity_matches_pinocchio(name):
    model = MODELS[name]
    data = model.createData()
    q, _, _ = _states(model, np.random.default_rng(7))
    qp = pinocchio_configuration(model, q)
    reference = np.array([pin.computeGeneralizedGravity(model, data, x) for x in qp])
    zero = np.zeros_like(q)
    assert _scaled_error(reference, _batch(rnea_function(model), q, zero, zero)).max() <= TOL
    gravity = gravity_function(model)
    assert _scaled_error(reference, _batch(gravity, q)).max() <= TOL
    # v = a = 0 as constants: the velocity and acceleration terms are not in the graph
    assert gravity.n_instructions() < rnea_function(model).n_instructions()


@pytest.mark.parametrize("name", ["puma600", "every_kind", "continuous_unaligned"])
def test_derivatives_match_pinocchio(name):
    """IPOPT will differentiate the expression: its Jacobians against Pinocchio's analytic
    RNEA derivatives (for a continuous joint, d/dq of its angle is Pinocchio's tangent)."""
    model = MODELS[name]
    data = model.createData()
    q, v, a = (ca.SX.sym(s, model.nv) for s in "qva")
    tau = rnea_expression(model, q, v, a)
    jac = ca.Function("tau_jacobian", [q, v, a], [ca.jacobian(tau, x) for x in (q, v, a)])
    for qk, vk, ak in zip(*_states(model, np.random.default_rng(11), 20)):
        ref = pin.computeRNEADerivatives(model, data, pinocchio_configuration(model, qk), vk, ak)
        for mine, theirs in zip(jac(qk, vk, ak), ref):
            theirs = np.asarray(theirs)
            assert np.abs(np.array(mine) - theirs).max() <= TOL * max(1.0, np.abs(theirs).max())


def test_friction_terms():
    """damping * v + friction * tanh(v / eps) (smooth) or * sign(v) (sign) on top of the
    RNEA, with v = 0 exactly in some states (sign(0) = 0)."""
    model = MODELS["continuous_unaligned"]
    assert np.any(model.damping) and np.any(model.friction)
    q, v, a = _states(model, np.random.default_rng(5))
    v[::10, 0] = 0.0
    v[1::7, 1] = 1e-4  # inside the smooth step
    off = _batch(rnea_function(model), q, v, a)
    eps = 1e-3
    smooth = _batch(rnea_function(model, friction="smooth", smoothing=eps), q, v, a)
    exact = _batch(rnea_function(model, friction="sign"), q, v, a)
    np.testing.assert_allclose(smooth - off, model.damping * v + model.friction * np.tanh(v / eps), rtol=0, atol=1e-12)
    np.testing.assert_allclose(exact - off, model.damping * v + model.friction * np.sign(v), rtol=0, atol=1e-12)
    # a model without damping and friction: the same function, term for term
    puma = MODELS["puma600"]
    assert not np.any(puma.damping) and not np.any(puma.friction)
    assert (rnea_function(puma, friction="smooth").n_instructions()
            == rnea_function(puma).n_instructions())


def test_symbols_and_errors():
    model = MODELS["puma600"]
    f = rnea_function(model)
    # an MX call (as an MX program would make it) gives the same numbers
    q, v, a = (ca.MX.sym(s, model.nv) for s in "qva")
    g = ca.Function("g", [q, v, a], [f(q, v, a)])
    x = np.linspace(-1, 1, 3 * model.nv).reshape(3, model.nv)
    np.testing.assert_array_equal(np.array(g(*x)), np.array(f(*x)))
    # numbers in, numbers out (folded while building: equal to rounding)
    np.testing.assert_allclose(np.array(ca.evalf(rnea_expression(model, *x))), np.array(f(*x)), rtol=0, atol=1e-12)
    with pytest.raises(InvalidProblem):
        rnea_function(model, friction="coulomb")
    with pytest.raises(InvalidProblem):
        rnea_expression(model, np.zeros(5), np.zeros(6), np.zeros(6))
    free = pin.Model()
    free.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "base")
    with pytest.raises(InvalidProblem, match="JointModelFreeFlyer"):
        rnea_function(free)
    # continuous joints: (cos q, sin q) in Pinocchio's configuration
    urdf = MODELS["continuous_unaligned"]
    assert urdf.nq == urdf.nv + 1
    np.testing.assert_allclose(pinocchio_configuration(urdf, [0.5, -0.2, 0.1]), [np.cos(0.5), np.sin(0.5), -0.2, 0.1])


def test_measure_puma():
    """Build time, evaluation time and graph size, printed (-s); no assertion on time."""
    model = load_model("puma600")
    t0 = time.perf_counter()
    f = rnea_function(model)
    build = time.perf_counter() - t0
    q, v, a = _states(model, np.random.default_rng(0), 1000)
    t0 = time.perf_counter()
    for k in range(1000):
        f(q[k], v[k], a[k])
    one_by_one = time.perf_counter() - t0
    fm = f.map(1000)
    t0 = time.perf_counter()
    fm(q.T, v.T, a.T)
    mapped = time.perf_counter() - t0
    data = model.createData()
    t0 = time.perf_counter()
    for k in range(1000):
        pin.rnea(model, data, q[k], v[k], a[k])
    pinocchio_loop = time.perf_counter() - t0
    qs, vs, as_ = (ca.SX.sym(s, model.nv) for s in "qva")
    tau = rnea_expression(model, qs, vs, as_)
    x = ca.vertcat(qs, vs, as_)
    jac = ca.Function("tau_jacobian", [x], [ca.jacobian(tau, x)])
    lam = ca.SX.sym("l", model.nv)
    hess = ca.Function("tau_hessian", [x, lam], [ca.hessian(ca.dot(lam, tau), x)[0]])
    print(f"\nPUMA 600 symbolic RNEA: built in {build * 1e3:.1f} ms; {f.n_instructions()} instructions, "
          f"{f.n_nodes()} nodes"
          f"\n  1000 evaluations: one call each {one_by_one * 1e3:.1f} ms, one mapped call {mapped * 1e3:.2f} ms "
          f"(pinocchio.rnea loop {pinocchio_loop * 1e3:.1f} ms)"
          f"\n  Jacobian in (q, v, a): {jac.n_instructions()} instructions; Hessian of l . tau: "
          f"{hess.n_instructions()} instructions")
    assert f.n_instructions() > 0
