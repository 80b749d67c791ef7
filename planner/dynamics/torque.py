"""Joint torques along a trajectory and the dynamic scale factor, report section III.7.

The equations of motion tau = D(q) qdd + h(q, qd) + c(q) (eq. 52) are never written out by
hand: Pinocchio computes tau by the recursive Newton-Euler algorithm (``rnea``) and the
gravity vector c(q) by ``computeGeneralizedGravity``. Model and data are passed explicitly
(``data = model.createData()``); nothing here keeps global state. :class:`Dynamics` only
bundles a model with its data and a Pinocchio ``ModelPool`` for callers that evaluate many
batches of the same robot.

Arrays are in SI units and radians: q, qd, qdd of shape (K, N) for K samples of N joints,
torques in N m of the same shape.

Batching. Pinocchio 4.1 has no vectorised RNEA in numpy, but its Python bindings expose
``rneaInParallel(num_threads, ModelPool, q, v, a)``, which runs the C++ RNEA over the
columns of (N, K) matrices. A (K, N) C-ordered numpy array transposed is exactly the
column-major (N, K) matrix it expects, so no copy is made. Its results are bit-for-bit those
of a Python loop over ``pinocchio.rnea`` (tests/test_dynamics.py) and it takes about half
the CPU time of that loop (bench/bench_dynamics.py): the loop pays a Python call per sample.
A ``ModelPool`` holds copies of the model, so a pool built earlier does not see later edits
of the model (its gravity, say): :func:`joint_torques` builds a fresh one per call (about
30 us) unless the caller passes its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..errors import InfeasibleProblem, InvalidProblem, UnholdablePose

# Below this many samples a plain loop over pinocchio.rnea with the caller's data is cheaper
# than building a ModelPool (about 30 us, i.e. about ten RNEA calls from Python).
_BATCH_MIN = 16


def _samples(x, n: int, name: str) -> np.ndarray:
    """x as a C-ordered float (K, n) array; a single (n,) sample becomes (1, n)."""
    a = np.ascontiguousarray(x, dtype=float)
    if a.ndim == 1:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != n:
        raise InvalidProblem(f"expected shape (K, {n}) or ({n},), got {np.shape(x)}", field=name)
    return a


def _limit(tau_lim, N: int) -> np.ndarray:
    L = np.asarray(tau_lim, dtype=float).reshape(-1)
    if L.shape != (N,) or not np.all(np.isfinite(L)) or np.any(L <= 0):
        raise InvalidProblem(f"expected {N} positive finite torque limits (N m), got {tau_lim!r}",
                             field="limits.torque")
    return L


def _name(joint_names: Sequence[str] | None, j: int) -> str:
    return joint_names[j] if joint_names is not None else f"joint{j + 1}"


def joint_torques(model: pin.Model, data: pin.Data, q, qd, qdd, *, pool: pin.ModelPool | None = None,
                  threads: int = 1) -> np.ndarray:
    """tau(t) = D(q) qdd + h(q, qd) + c(q) (eq. 52) at K samples, shape (K, N), N m, plus
    the joints' friction where the model has any (:func:`friction_torques`).

    q, qd, qdd: (K, N) arrays (or one (N,) sample) of positions (rad), velocities (rad/s)
    and accelerations (rad/s^2). Computed by ``pinocchio.rnea``: for K >= 16 in one call of
    ``pinocchio.rneaInParallel`` over a ``ModelPool`` (``pool``, or a fresh single-threaded
    one built from ``model``), otherwise sample by sample with ``data``. ``threads`` > 1
    splits the samples over that many OpenMP threads; the pool must hold at least as many
    model/data pairs.
    """
    N = model.nv
    q, qd, qdd = _samples(q, model.nq, "q"), _samples(qd, N, "qd"), _samples(qdd, N, "qdd")
    K = q.shape[0]
    if qd.shape[0] != K or qdd.shape[0] != K:
        raise InvalidProblem(f"q, qd, qdd have {K}, {qd.shape[0]}, {qdd.shape[0]} samples", field="qd")
    if pool is None and K < _BATCH_MIN and threads == 1:
        out = np.empty((K, N))
        for k in range(K):
            out[k] = pin.rnea(model, data, q[k], qd[k], qdd[k])
    else:
        if pool is None:
            pool = pin.ModelPool(model, threads)
        out = np.empty((K, N))  # out.T is the column-major (N, K) matrix Pinocchio writes into
        pin.rneaInParallel(threads, pool, q.T, qd.T, qdd.T, out.T)
    if np.any(model.damping) or np.any(model.friction):
        out += friction_torques(model, qd)
    return out


def friction_torques(model: pin.Model, qd) -> np.ndarray:
    """The joints' friction, damping * qd + friction * sign(qd), shape (K, N), N m: the
    URDF's ``<dynamics damping friction>`` as Pinocchio reads them into ``model.damping``
    and ``model.friction`` (viscous N m s/rad, Coulomb N m; N s/m and N for a prismatic
    joint), which ``pinocchio.rnea`` itself ignores. At rest (qd = 0) the Coulomb term is
    taken as 0: a joint at rest needs no torque against its friction."""
    qd = _samples(qd, model.nv, "qd")
    return np.asarray(model.damping, float) * qd + np.asarray(model.friction, float) * np.sign(qd)


def coulomb_torques(model: pin.Model, qd) -> np.ndarray:
    """friction * sign(qd), (K, N): the part of the friction a time scaling leaves unchanged
    (the sign of qd / K is that of qd), like gravity in eq. (54)."""
    qd = _samples(qd, model.nv, "qd")
    return np.asarray(model.friction, float) * np.sign(qd)


def gravity_torques(model: pin.Model, data: pin.Data, q, *, pool: pin.ModelPool | None = None,
                    threads: int = 1) -> np.ndarray:
    """c(q), the gravity torque vector of eq. (52), at K samples, shape (K, N), N m.

    Sample by sample with ``pinocchio.computeGeneralizedGravity``; for K >= 16 as the RNEA
    at zero velocity and acceleration (which is c(q) by eq. 52, bit-for-bit equal in
    Pinocchio 4.1, see the tests) in one batched call, as in :func:`joint_torques`.
    """
    q = _samples(q, model.nq, "q")
    K, N = q.shape[0], model.nv
    if pool is None and K < _BATCH_MIN and threads == 1:
        out = np.empty((K, N))
        for k in range(K):
            out[k] = pin.computeGeneralizedGravity(model, data, q[k])
        return out
    zero = np.zeros((K, N))
    return joint_torques(model, data, q, zero, zero, pool=pool, threads=threads)


class RequiredScale(NamedTuple):
    """The dynamic scale factor K* of eqs. (54)-(57).

    factors: (K, N), the least K* >= 1 for each sample and joint;
    per_sample: (K,), the largest over the joints (scaling is for all joints at once);
    overall: the largest over the samples, i.e. a global time scaling's factor;
    sample, joint: where ``overall`` is reached (0-based indices).
    """

    factors: np.ndarray
    per_sample: np.ndarray
    overall: float
    sample: int
    joint: int


def required_scale(tau, c, tau_lim, joint_names: Sequence[str] | None = None) -> RequiredScale:
    """The least time-scaling factor K* that keeps |tau'| <= tau_lim, eqs. (54)-(57).

    Scaling time by K* on the same path (qd -> qd/K*, qdd -> qdd/K*^2) maps the torque to
    tau' = (tau - c)/K*^2 + c (eq. 54). Eq. (56) drops signs; here both sides of the bound
    hold (docs/ocqs-notes.md, "Dynamics (III.7)"): with d = tau - c,
    K*^2 >= d/(tau_lim - c) when d > 0 and K*^2 >= -d/(tau_lim + c) when d < 0, and
    K* >= 1 (eq. 57).

    tau, c: (K, N) torques and gravity torques (N m); tau_lim: (N,) symmetric limits.
    Raises InfeasibleProblem (joint = the 0-based joint index) where |c| >= tau_lim: as
    K* grows tau' tends to c, so no time scaling can bring that sample within its limit.
    """
    tau, c = np.atleast_2d(np.asarray(tau, float)), np.atleast_2d(np.asarray(c, float))
    if tau.shape != c.shape:
        raise InvalidProblem(f"tau {tau.shape} and c {c.shape} differ in shape", field="c")
    K, N = tau.shape
    L = _limit(tau_lim, N)
    held = np.abs(c) < L
    if not held.all():
        k, j = np.argwhere(~held)[0]
        raise InfeasibleProblem(
            f"{_name(joint_names, j)}: gravity torque {c[k, j]:.4g} N m at sample {k} reaches its "
            f"torque limit {L[j]:.4g} N m; no time scaling can hold this pose", joint=int(j))
    d = tau - c
    room = np.where(d > 0, L - c, L + c)  # > 0 everywhere since |c| < L
    factors = np.sqrt(np.maximum(np.abs(d) / room, 1.0))
    per_sample = factors.max(axis=1) if N else np.ones(K)
    if K == 0:
        return RequiredScale(factors, per_sample, 1.0, -1, -1)
    k, j = np.unravel_index(int(np.argmax(factors)), factors.shape)
    return RequiredScale(factors, per_sample, float(factors[k, j]), int(k), int(j))


def scaled_torques(tau, c, k_star) -> np.ndarray:
    """tau' = (tau - c)/K*^2 + c (eq. 54); k_star a scalar or one factor per sample (K,)."""
    tau, c = np.asarray(tau, float), np.asarray(c, float)
    k = np.asarray(k_star, float)
    if k.ndim == 1:
        k = k[:, None]
    return (tau - c) / k**2 + c


def check_holdable(model: pin.Model, data: pin.Data, via_points, tau_lim,
                   joint_names: Sequence[str] | None = None, rows=None) -> np.ndarray:
    """Gravity torques c(q_i) at the via-points (those of ``rows``, 0-based, when given), shape
    (n, N) (or (len(rows), N)); raises UnholdablePose if some via-point cannot be held at all,
    |c_j(q_i)| >= tau_lim_j.

    The trajectory passes each via-point and eq. (54) gives tau' -> c as K* grows, so no
    time scaling helps there (section III.7; docs/ocqs-notes.md). The error names the first
    such via-point and, of its joints, the one worst off: ``joint`` and ``via_point`` are
    0-based indices; the message gives the joint's name (``joint_names``, default
    "joint1".."jointN") and the via-point both 0-based and in the report's 1-based numbering.
    """
    q = _samples(via_points, model.nq, "via_points")
    index = np.arange(q.shape[0]) if rows is None else np.asarray(rows, int)
    c = gravity_torques(model, data, q[index])
    L = _limit(tau_lim, c.shape[1])
    ratio = np.abs(c) / L
    bad = np.flatnonzero((ratio >= 1.0).any(axis=1))
    if bad.size:
        k = int(bad[0])
        i, j = int(index[k]), int(np.argmax(ratio[k]))
        c_ij = c[k, j]
        others = int((ratio >= 1.0).sum()) - 1
        more = f" ({others} more joint/via-point pairs also fail)" if others else ""
        raise UnholdablePose(
            f"{_name(joint_names, j)} cannot hold via-point {i} (0-based; the report's via-point "
            f"{i + 1}): its gravity torque {c_ij:.4g} N m reaches the torque limit {L[j]:.4g} N m, "
            f"and no time scaling can change gravity{more}", joint=j, via_point=i)
    return c


def check_boundary_torque(model: pin.Model, data: pin.Data, q, v, a, tau_lim, which: str,
                          joint_names: Sequence[str] | None = None) -> None:
    """Raise InvalidProblem (field ``{which}_state``) when a moving start or end state needs
    more torque than the limits: tau(q, v, a) of eq. (52) at the via-point in that state (a
    = 0 in C1, whose acceleration may jump there: then gravity and the velocity terms alone).
    No plan can pass that state, and no time scaling changes it (it is the caller's)."""
    q, v, a = (np.asarray(x, float) for x in (q, v, a))
    tau = joint_torques(model, data, q, v, a)[0]
    L = _limit(tau_lim, tau.shape[0])
    ratio = np.abs(tau) / L
    if (ratio > 1.0).any():
        j = int(np.argmax(ratio))
        raise InvalidProblem(
            f"the {which} state needs {abs(tau[j]):.4g} N m on {_name(joint_names, j)} (its limit: {L[j]:.4g} N m) "
            f"at its via-point: no plan can {'leave' if which == 'start' else 'reach'} it within the torque limits",
            field=f"{which}_state")


def torque_profile(model: pin.Model, data: pin.Data, traj, rate: float, *,
                   pool: pin.ModelPool | None = None, threads: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(t, tau): the trajectory sampled at ``rate`` Hz (``traj.sample_times``, so the last
    sample is at the total time) and the joint torques there (eq. 52), shapes (K,), (K, N)."""
    t = traj.sample_times(rate)
    q, qd, qdd = (traj.evaluate(t, order) for order in range(3))
    return t, joint_torques(model, data, q, qd, qdd, pool=pool, threads=threads)


def torque_ratios(tau, tau_lim) -> np.ndarray:
    """max over the samples of |tau_j| / tau_lim_j, shape (N,); zeros for no samples."""
    tau = np.atleast_2d(np.asarray(tau, float))
    L = _limit(tau_lim, tau.shape[1])
    if tau.shape[0] == 0:
        return np.zeros(tau.shape[1])
    return np.abs(tau).max(axis=0) / L


class Dynamics:
    """A robot's model with its data and a ModelPool, for repeated batched evaluations.

    Build it after the model is final: the pool holds copies of the model made here.
    """

    def __init__(self, model: pin.Model, threads: int = 1):
        self.model = model
        self.data = model.createData()
        self.threads = int(threads)
        self.pool = pin.ModelPool(model, self.threads)

    def torques(self, q, qd, qdd) -> np.ndarray:
        """:func:`joint_torques` with this model, data and pool."""
        return joint_torques(self.model, self.data, q, qd, qdd, pool=self.pool, threads=self.threads)

    def gravity(self, q) -> np.ndarray:
        """:func:`gravity_torques` with this model, data and pool."""
        return gravity_torques(self.model, self.data, q, pool=self.pool, threads=self.threads)

    def fixed(self, q, qd) -> np.ndarray:
        """The torque a time scaling of the same path leaves unchanged: gravity c(q) and the
        Coulomb friction (eq. 54's c, with friction)."""
        c = self.gravity(q)
        if np.any(self.model.friction):
            c = c + coulomb_torques(self.model, qd)
        return c

    def profile(self, traj, rate: float) -> tuple[np.ndarray, np.ndarray]:
        """:func:`torque_profile` with this model, data and pool."""
        return torque_profile(self.model, self.data, traj, rate, pool=self.pool, threads=self.threads)
