"""Joint torques as a CasADi expression: the recursive Newton-Euler algorithm written out
symbolically from a Pinocchio model's own data (docs/ALGORITHM.md, "Torque inside the
refinement").

Pinocchio's pip wheel has no CasADi bindings, so a program that wants tau(q, v, a) inside
IPOPT cannot call ``pinocchio.rnea``. This module rebuilds the same algorithm in CasADi's
SX from what the model holds: ``jointPlacements`` (parent joint frame to joint frame),
each joint's kind and axis, ``inertias`` (mass, centre of mass and rotational inertia about
the centre of mass, in the joint frame), ``parents``, ``gravity`` and ``armature``; on
request ``damping`` and ``friction``. The result matches ``pinocchio.rnea`` to rounding
(tests/planner/test_symbolic_dynamics.py).

Conventions. q is one angle (rad) or displacement (m) per degree of freedom, size nv,
also for continuous joints, whose Pinocchio configuration is (cos q, sin q):
:func:`pinocchio_configuration` maps such a q to Pinocchio's. Spatial vectors are
Pinocchio's: motion (linear, angular), force (force, moment), expressed in the joint frame.

Joints supported (every one-degree-of-freedom joint without an offset between the joint's
motion and its axis): revolute (RX, RY, RZ, RevoluteUnaligned), continuous (RUBX, RUBY,
RUBZ, RevoluteUnboundedUnaligned) and prismatic (PX, PY, PZ, PrismaticUnaligned). Any other
joint kind (free-flyer, spherical, planar, helical, mimic, composite, ...) raises
InvalidProblem. Trees are handled too: Pinocchio numbers every joint after its parent.

Friction. ``pinocchio.rnea`` ignores ``model.damping`` and ``model.friction``, so by default
so does this (``friction="off"``), and the torques agree with the verifier's. With
``friction="smooth"`` the expression adds damping * v + friction * tanh(v / smoothing) (a
smooth Coulomb term, for a program); ``friction="sign"`` adds damping * v + friction *
sign(v) (exact, for checking). A model with no damping and no friction adds nothing.
"""

from __future__ import annotations

from typing import Literal

import casadi as ca
import numpy as np

from ..errors import InvalidProblem

Friction = Literal["off", "smooth", "sign"]

# Entries of the model's constant rotations, translations and axes below this are set to
# zero: URDF rotations carry cos(pi/2) = 6e-17 and the like, and an exact zero lets CasADi
# drop the products it multiplies (a smaller graph); the torques move by ~1e-16 relative.
SNAP = 1e-14

_REVOLUTE = {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}
_CONTINUOUS = {"JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned"}
_PRISMATIC = {"JointModelPX", "JointModelPY", "JointModelPZ", "JointModelPrismaticUnaligned"}


def _snap(x) -> np.ndarray:
    x = np.array(x, dtype=float)
    x[np.abs(x) < SNAP] = 0.0
    return x


def _joints(model):
    """Per joint (1..njoints-1): (kind, axis, nq index, nv index); kind is "R", "U"
    (continuous) or "P". The axis is read from the joint's own motion subspace S, constant
    in the joint frame for these kinds, so it is Pinocchio's by construction."""
    import pinocchio as pin

    q0 = pin.neutral(model)
    out = []
    for i in range(1, model.njoints):
        jm = model.joints[i]
        name = jm.shortname()
        if name in _REVOLUTE:
            kind = "R"
        elif name in _CONTINUOUS:
            kind = "U"
        elif name in _PRISMATIC:
            kind = "P"
        else:
            raise InvalidProblem(
                f"joint {model.names[i]!r} is a {name}: the symbolic dynamics supports revolute, "
                "continuous and prismatic joints only", field="robot")
        jd = jm.createData()
        jm.calc(jd, q0)
        S = np.asarray(jd.S, dtype=float).reshape(6)
        linear, angular = S[:3], S[3:]
        axis, other = (linear, angular) if kind == "P" else (angular, linear)
        if np.any(np.abs(other) > SNAP) or abs(np.linalg.norm(axis) - 1.0) > 1e-12:
            raise InvalidProblem(f"joint {model.names[i]!r}: unexpected motion subspace {S}", field="robot")
        out.append((kind, _snap(axis), jm.idx_q, jm.idx_v))
    return out


def _rotation(axis: np.ndarray, c, s):
    """Rotation by the angle (cos c, sin s) about the unit ``axis``: exact entries for a
    coordinate axis, Rodrigues' formula c I + s [u]x + (1 - c) u u^T otherwise."""
    nonzero = np.flatnonzero(axis)
    if nonzero.size == 1:
        k = int(nonzero[0])
        sg = float(np.sign(axis[k]))
        i, j = (k + 1) % 3, (k + 2) % 3
        R = ca.SX.zeros(3, 3)
        R[k, k] = 1.0
        R[i, i] = c
        R[j, j] = c
        R[j, i] = sg * s
        R[i, j] = -sg * s
        return R
    u = ca.DM(axis)
    ux = ca.skew(u)
    return c * ca.DM.eye(3) + s * ux + (1 - c) * (u @ u.T)


def _inertia_times(m: float, com, Ic, v, w):
    """Spatial inertia times a motion (v, w), both in the joint frame: the force
    f = m (v - c x w) and the moment about the frame's origin n = Ic w + c x f."""
    f = m * (v - ca.cross(com, w))
    return f, Ic @ w + ca.cross(com, f)


def rnea_expression(model, q, v, a, *, friction: Friction = "off", smoothing: float = 1e-3):
    """tau = RNEA(q, v, a) as a CasADi expression (nv x 1) in the given symbols or values.

    q, v, a: SX (or DM / numbers) of size model.nv; q is one angle or displacement per
    degree of freedom (continuous joints too). The expression is Pinocchio's RNEA: gravity,
    payload (it is part of the model's inertias) and armature (armature * a) included;
    friction as the module says. For MX symbols call :func:`rnea_function` on them.
    """
    if friction not in ("off", "smooth", "sign"):
        raise InvalidProblem(f"friction must be 'off', 'smooth' or 'sign', got {friction!r}", field="friction")
    nv = model.nv
    q, v, a = (ca.SX(x) if not isinstance(x, ca.SX) else x for x in (q, v, a))
    q, v, a = (ca.reshape(x, -1, 1) for x in (q, v, a))
    for name, x in (("q", q), ("v", v), ("a", a)):
        if x.shape[0] != nv:
            raise InvalidProblem(f"{name} has {x.shape[0]} entries, the model {nv} degrees of freedom", field=name)
    joints = _joints(model)
    n = model.njoints
    g = model.gravity
    zero = ca.SX.zeros(3, 1)
    # spatial velocity and acceleration of each joint frame, in that frame; the base is at
    # rest and accelerates upwards at g, which puts gravity into every link's force
    vel = [(zero, zero)] + [None] * (n - 1)
    acc = [(ca.SX(-_snap(g.linear)), ca.SX(-_snap(g.angular)))] + [None] * (n - 1)
    frames = [None] * n  # (Rp, pp, Rj, tj): placement then joint motion, parent to joint
    force = [None] * n
    for i in range(1, n):
        kind, axis, iq, iv = joints[i - 1]
        p = model.parents[i]
        M = model.jointPlacements[i]
        Rp, pp = ca.DM(_snap(M.rotation)), ca.DM(_snap(M.translation))
        qi, vi, ai = q[iv], v[iv], a[iv]
        u = ca.DM(axis)
        if kind == "P":
            Rj, tj = None, u * qi
        else:
            Rj, tj = _rotation(axis, ca.cos(qi), ca.sin(qi)), None
        frames[i] = (Rp, pp, Rj, tj)

        def act_inv(x, Rp=Rp, pp=pp, Rj=Rj, tj=tj):
            """A motion of the parent frame expressed in joint i's frame: through the
            placement (Rp, pp), then the joint's motion (Rj, tj)."""
            lin, ang = x
            lin, ang = Rp.T @ (lin - ca.cross(pp, ang)), Rp.T @ ang
            if tj is not None:
                lin = lin - ca.cross(tj, ang)
            if Rj is not None:
                lin, ang = Rj.T @ lin, Rj.T @ ang
            return lin, ang

        # S qd and S qdd: along the axis, linear for a prismatic joint, angular otherwise
        if kind == "P":
            sv, sa = (u * vi, zero), (u * ai, zero)
        else:
            sv, sa = (zero, u * vi), (zero, u * ai)
        lin, ang = act_inv(vel[p])
        vel[i] = (lin + sv[0], ang + sv[1])
        lin, ang = act_inv(acc[p])
        wv, vv = vel[i][1], vel[i][0]
        # a_i = X a_p + S qdd + v_i x (S qd), motion cross product (w x v2 + v x w2, w x w2)
        acc[i] = (lin + sa[0] + ca.cross(wv, sv[0]) + ca.cross(vv, sv[1]),
                  ang + sa[1] + ca.cross(wv, sv[1]))
        Y = model.inertias[i]
        m, com, Ic = float(Y.mass), ca.DM(_snap(Y.lever)), ca.DM(_snap(Y.inertia))
        fa, na = _inertia_times(m, com, Ic, *acc[i])
        fv, nv_ = _inertia_times(m, com, Ic, vv, wv)
        # f_i = I a_i + v_i x* (I v_i), force cross product (w x f, w x n + v x f)
        force[i] = (fa + ca.cross(wv, fv), na + ca.cross(wv, nv_) + ca.cross(vv, fv))
    tau = [None] * nv
    for i in range(n - 1, 0, -1):
        kind, axis, iq, iv = joints[i - 1]
        f, nm = force[i]
        u = ca.DM(axis)
        tau[iv] = ca.dot(u, f if kind == "P" else nm)
        p = model.parents[i]
        if p > 0:
            Rp, pp, Rj, tj = frames[i]
            if Rj is not None:
                f, nm = Rj @ f, Rj @ nm
            if tj is not None:
                nm = nm + ca.cross(tj, f)
            f, nm = Rp @ f, Rp @ nm + ca.cross(pp, Rp @ f)
            fp, np_ = force[p]
            force[p] = (fp + f, np_ + nm)
    tau = ca.vertcat(*tau)
    armature = _snap(model.armature)
    if np.any(armature):
        tau = tau + ca.DM(armature) * a
    if friction != "off":
        damping, coulomb = _snap(model.damping), _snap(model.friction)
        if np.any(damping):
            tau = tau + ca.DM(damping) * v
        if np.any(coulomb):
            sign = ca.tanh(v / smoothing) if friction == "smooth" else ca.sign(v)
            tau = tau + ca.DM(coulomb) * sign
    return tau


def rnea_function(model, *, friction: Friction = "off", smoothing: float = 1e-3,
                  name: str | None = None) -> ca.Function:
    """casadi.Function (q, v, a) -> tau, all of size model.nv (see :func:`rnea_expression`).

    Built on SX; it can be called on numbers, SX or MX, and ``.map(K)`` evaluates K states
    given as (nv, K) matrices in one call.
    """
    nv = model.nv
    q, v, a = ca.SX.sym("q", nv), ca.SX.sym("v", nv), ca.SX.sym("a", nv)
    tau = rnea_expression(model, q, v, a, friction=friction, smoothing=smoothing)
    return ca.Function(name or f"rnea_{model.name or 'model'}", [q, v, a], [tau], ["q", "v", "a"], ["tau"])


def gravity_function(model, *, name: str | None = None) -> ca.Function:
    """casadi.Function q -> c(q), the gravity torques (RNEA at v = a = 0, friction off):
    the zeros are constants, so the velocity and acceleration terms drop out of the graph."""
    nv = model.nv
    q = ca.SX.sym("q", nv)
    zero = ca.SX.zeros(nv, 1)
    tau = rnea_expression(model, q, zero, zero)
    return ca.Function(name or f"gravity_{model.name or 'model'}", [q], [tau], ["q"], ["tau"])


def pinocchio_configuration(model, q) -> np.ndarray:
    """Pinocchio's configuration (size nq) of the per-degree-of-freedom q (size nv, or
    (K, nv) for K states): (cos q, sin q) for continuous joints, q itself otherwise."""
    q = np.asarray(q, dtype=float)
    if q.shape[-1] != model.nv:
        raise InvalidProblem(f"q has {q.shape[-1]} entries per state, the model {model.nv} degrees of freedom",
                             field="q")
    out = np.empty(q.shape[:-1] + (model.nq,))
    for kind, _, iq, iv in _joints(model):
        if kind == "U":
            out[..., iq] = np.cos(q[..., iv])
            out[..., iq + 1] = np.sin(q[..., iv])
        else:
            out[..., iq] = q[..., iv]
    return out
