"""Section III.7: dynamic scaling, local to the pairs and connections that break a torque
limit; two methods (``Problem.dynamics_method``).

``"joint"`` (the default, docs/ALGORITHM.md "Dynamics (III.7)"): where a joint's excess is
its own inertia, M_jj(q) qdd_j of tau = M(q) qdd + h(q, qd) (Pinocchio's ``crba``), only
that joint's element is slowed: its connection's acceleration (and jerk) limit is lowered,
its velocity limit kept, or its pair time-scaled, by the factor g that brings the own term
within what the rest of the torque leaves (:func:`own_factor`; "its own" where g is at most
a threshold times K*); a connection with slack in its stretch then costs no time at all.
Elsewhere the report's rule is applied to the elements of the joints whose acceleration adds
to the excess (M_jm qdd_m of its sign) and of the joint itself, not of every joint. The plans
of this rule (one per threshold), of the report's rule and of one global time scaling are
all built and the fastest whose torque holds at every sample is kept, so the method is
never slower than the report's.

``"report"``: the torque along the plan is computed with Pinocchio (RNEA, eq. 52) at a
fixed rate. Where a joint's torque exceeds its limit, the element of that joint's trajectory
holding the sample (a pair, or a connection) is slowed *for all joints at once* by the least
factor K* of eqs. (54)-(57) with the sign-correct bound (planner.dynamics.required_scale):

- a pair (III.7.1): its two kept cubics are time-scaled by K* (eqs. 18-27), positions
  unchanged, velocity / K*, acceleration / K*^2, jerk / K*^3;
- a connection (III.7.2): its acceleration limit is divided by K*^2 and its velocity limit
  by K* (eqs. 62-63: the quadratic's acceleration falls by K*^2), and the pairs on both
  sides are scaled by K* like a pair, so the connection keeps its ends within the new
  velocity limit.

The neighbouring connections are then refitted and all stretches re-synchronised by the
same compensation as before (eqs. 58-61 refit the side quadratics; here every connection is
exact), and the torque is checked again, until it holds at every sample. A global time
scaling of everything by the worst K* always succeeds (the whole plan is the same path,
eq. 54 holds exactly), so it is the fallback after MAX_ITERATIONS local rounds; the report
says how much time the local scaling saved against it.
"""

from __future__ import annotations

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass

from .. import poly
from ..errors import InfeasibleProblem, InvalidProblem
from ..ocqs.pairs import PairSet

METHODS = ("joint", "report")
# Method "joint": a sample's excess is its joint's own where lowering that joint alone needs a
# factor g at most this many times the all-joint K*; each threshold is one candidate plan.
OWN_THRESHOLDS = (1.0, 1.5)
MAX_ITERATIONS = 30
MARGIN = 1e-3  # relative: the factor is raised by this so that torque between samples holds too


@dataclass
class ScaledSegment:
    """A pair or a connection slowed by the dynamic scaling, and its factor K* (eq. 57);
    ``joint`` when only that joint's element was slowed (method "joint"), else all joints'."""

    factor: float
    pair: int | None = None
    connection: int | None = None
    joint: int | None = None


@dataclass
class DynamicsReport:
    """Section III.7: what the dynamic scaling did (``report.dynamics``)."""

    iterations: int = Field(0, description="rounds of local scaling")
    scaled_pairs: list[ScaledSegment] = Field(default_factory=list)
    scaled_connections: list[ScaledSegment] = Field(default_factory=list)
    unscaled_time: float = Field(0.0, description="total time before the dynamic scaling (s)")
    global_scale: float = Field(1.0, description="factor a global time scaling of that plan would need")
    global_time: float = Field(0.0, description="total time a global time scaling would give (s)")
    final_time: float = Field(0.0, description="total time after the local scaling (s)")
    fallback_global: bool = Field(False, description="the local scaling gave up and the whole plan was slowed")
    max_ratio: list[float] = Field(default_factory=list, description="per joint, max |torque| / limit")
    method: str = Field("report", description="the method asked for: 'joint' (the default) or 'report' (III.7 "
                                              "as printed)")
    kept: str = Field("report", description="whose plan was kept: 'joint', 'report' or 'global' (method 'joint' "
                                            "builds all three and keeps the fastest whose torque holds), "
                                            "'retimed' or 'retimed unscaled' (method 'joint', C1: a time-optimal "
                                            "retiming of the kept plan's path or of the unscaled plan's); the "
                                            "method's name when the torque held without scaling")
    candidates: dict[str, float] = Field(default_factory=dict, description="total time of every plan built (s)")
    joint_scales: list[float] = Field(default_factory=list, description="per joint, the factor K* a global time "
                                      "scaling of the unscaled plan would need for that joint's torque")
    lowered_acceleration: list[float] | None = Field(None, description="method 'joint': per joint, the factor of "
                                                     "its acceleration limit the kept plan was constructed under "
                                                     "(jerk: that factor to the power 1.5); none: the joints' own")
    retiming_margin: float | None = Field(None, description="method 'joint', C1: the kept plan is a retiming of a plan's "
                                          "path (kept 'retimed' or 'retimed unscaled'), planned within the limits times "
                                          "(1 - this margin); none: not retimed")


def scale_pairs(pairs: PairSet, factors: np.ndarray) -> PairSet:
    """Time-scale pair k of every joint by factors[k], or of joint j by factors[k, j] when
    the factors are (n, N) (eqs. 18-27)."""
    f = np.asarray(factors, float)
    K = (f[:, None] if f.ndim == 1 else f) * np.ones_like(pairs.dA)
    # A pair of no duration in the first or last row is a boundary state (a moving start or
    # end): the caller's, never scaled (v / K would change it; at rest it is the same anyway).
    for row in (0, -1):
        K[row] = np.where(pairs.duration[row] == 0.0, 1.0, K[row])
    return PairSet(poly.time_scale(pairs.cA, K), pairs.dA * K, poly.time_scale(pairs.cB, K), pairs.dB * K,
                   pairs.p_start, pairs.v_start / K, pairs.p_end, pairs.v_end / K, pairs.pmin, pairs.pmax,
                   pairs.vanished, pairs.stop)


def element_edges(pairs: PairSet, timing) -> np.ndarray:
    """Start times of every joint's elements, (N, 2n): pair 0, connection 0, pair 1, ...,
    pair n-1, and the end of pair n-1."""
    n, N = pairs.dA.shape
    d = np.empty((2 * n - 1, N))
    d[0::2] = pairs.duration
    d[1::2] = timing.conn_durations
    return np.concatenate([np.zeros((1, N)), np.cumsum(d, axis=0)]).T


def _elements(edges: np.ndarray, jj: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index of joint jj[i]'s element holding time t[i] (even: pair e // 2, odd: connection
    e // 2)."""
    e = np.empty(len(jj), np.int64)
    for j in np.unique(jj):
        m = jj == j
        e[m] = np.searchsorted(edges[j], t[m], side="right") - 1
    return np.clip(e, 0, edges.shape[1] - 2)


class _Limits:
    """The connections' limits (n-1, N) as factors of the joints' (N,): velocity / fv,
    acceleration / fa^2, jerk / fa^3."""

    def __init__(self, limits, n: int):
        self.V, self.A, self.J = (np.asarray(x, float) for x in limits)
        N = self.V.shape[0]
        self.fv, self.fa = np.ones((n - 1, N)), np.ones((n - 1, N))

    def __call__(self):
        if not ((self.fv != 1.0).any() or (self.fa != 1.0).any()):
            b = np.ones_like(self.fv)
            return self.V * b, self.A * b, self.J * b
        return self.V / self.fv, self.A / self.fa ** 2, self.J / self.fa ** 3

    def scaled(self, conn_scale):
        """The report's rule: one factor per connection for all joints."""
        f = np.asarray(conn_scale, float)[:, None]
        return self.V[None, :] / f, self.A[None, :] / f ** 2, self.J[None, :] / f ** 3


def _torque(dyn, traj, tau_lim, rate, joint_names):
    from .torque import required_scale  # Pinocchio: only with the dynamics

    t, tau = dyn.profile(traj, rate)
    # Eq. (54)'s fixed part (gravity, Coulomb friction) only where some torque is over its
    # limit: elsewhere every factor is 1 whatever c is (tau <= L is tau - c <= L - c, and
    # -L <= tau is c - tau <= L + c: the ratios of eq. 56 are at most 1),
    # and 0 stands in for it. A pose whose gravity reaches a limit is refused once a sample
    # there needs scaling, i.e. once slowing the plan there is what is asked of it.
    c = np.zeros_like(tau)
    over = np.flatnonzero((np.abs(tau) > np.asarray(tau_lim, float)).any(axis=1))
    if over.size:
        q = traj.evaluate(t[over], 0)
        c[over] = dyn.fixed(q, traj.evaluate(t[over], 1)) if np.any(dyn.model.friction) else dyn.gravity(q)
    return t, tau, c, required_scale(tau, c, tau_lim, joint_names)


def torque_scaling(dyn, tau_lim: np.ndarray, rate: float, pairs: PairSet, rebuild, joint_names, limits=None,
                   method: str = "report", valid=None, others: bool = True):
    """Scale pairs and connections until the torque holds at every sample.

    ``rebuild(pairs, (V, A, J))`` returns (pairs, timing, conns, trajectory) for scaled
    pairs and the connections' limits, each (n-1, N); ``limits`` = (V, A, J) are the joints'
    own, (N,). ``method``: "report" (section III.7 as printed) or "joint" (see the module's
    docstring). ``valid(trajectory)``: whether a plan passes the verifier (every limit, the
    via-points, the continuity); method "joint" keeps a plan other than the report's only
    if it does (the compensation with per-joint limits is not valid by construction in C2: a
    connection's acceleration limit lowered below its ends' accelerations). Without
    ``others`` (method "joint" only) the report's and the global plans are not built: the
    per-joint plans alone, InfeasibleProblem when none holds. Returns the final
    (pairs, timing, conns, trajectory) and a :class:`DynamicsReport`.
    """
    valid = valid or (lambda traj: True)
    n = pairs.dA.shape[0]
    lim = _Limits(limits, n)
    failure = None
    if not others:
        failure = InfeasibleProblem("the per-joint plans alone were asked for, and none holds the torque")
        out, rep = _unscaled(dyn, tau_lim, rate, pairs, rebuild, joint_names, lim)
        if rep.iterations > 0:  # the unscaled plan is not one of the candidates
            out = None
    else:
        try:
            out, rep = _report_scaling(dyn, tau_lim, rate, pairs, rebuild, joint_names, lim)
            rep.candidates = {"report": rep.final_time}
        except InfeasibleProblem as exc:
            # the report's slowed path passes a pose whose gravity (and Coulomb friction) reaches
            # a limit, or its limits have no connection from a moving end's state; the global
            # and the per-joint plans may still hold
            if method == "report" and isinstance(exc, ScaledAway):
                raise InvalidProblem(str(exc), field="dynamics_method") from None
            if method == "report":
                raise
            failure, (out, rep) = exc, (None, _unscaled(dyn, tau_lim, rate, pairs, rebuild, joint_names, lim)[1])
    rep.method = rep.kept = method
    if method == "report" or rep.iterations == 0:  # the report's plan, or the unscaled one (the torque held)
        rep.candidates = {method: rep.final_time}
        return out, rep
    # (time, name, plan, rounds, scaled segments): the report's, the global, the per-joint ones
    found = [] if out is None else [(out[3].total_time, "report", out, None, None)]
    if others and not rep.fallback_global:  # the report's rule gave up: its plan is the global one already
        f = rep.global_scale * (1 + MARGIN)
        try:
            g = rebuild(scale_pairs(pairs, np.full(n, f)), lim.scaled(np.full(n - 1, f)))
        except InfeasibleProblem:  # a moving end's state has no connection under the scaled limits
            g = None
        if g is not None:
            rep.candidates["global"] = g[3].total_time
            if _holds(dyn, g[3], tau_lim, rate, joint_names):
                found.append((g[3].total_time, "global", g, None, None))
    for threshold in OWN_THRESHOLDS:
        own = _joint_scaling(dyn, tau_lim, rate, pairs, rebuild, joint_names, _Limits(limits, n), threshold)
        if own is not None:  # its torque holds at every sample (its loop's exit)
            o, iterations, segs = own
            rep.candidates["joint" if threshold == OWN_THRESHOLDS[0] else f"joint {threshold:g}"] = o[3].total_time
            found.append((o[3].total_time, "joint", o, iterations, segs))
    best = kept = None
    for _, name, plan, iterations, segs in sorted(found, key=lambda c: c[0]):
        if valid(plan[3]):  # the fastest the verifier passes
            best, kept = plan, name
            if name == "joint":
                rep.iterations, (rep.scaled_pairs, rep.scaled_connections) = iterations, segs
                rep.fallback_global = False
            break
    if best is None:
        if isinstance(failure, ScaledAway):  # (its advice is this method)
            failure = None
        raise failure or InfeasibleProblem("no dynamic scaling of this plan holds the torque within every other "
                                           "limit (a moving start or end keeps its state: its pair is not scaled)")
    if kept == "global":
        rep.fallback_global = True
        f = rep.global_scale * (1 + MARGIN)
        rep.scaled_pairs = [ScaledSegment(float(f), pair=k) for k in range(pairs.dA.shape[0])]
        rep.scaled_connections = [ScaledSegment(float(f), connection=k) for k in range(pairs.dA.shape[0] - 1)]
    rep.kept = kept
    rep.final_time = best[3].total_time
    _, tau, _, _ = _torque(dyn, best[3], tau_lim, rate, joint_names)
    rep.max_ratio = _ratios(tau, tau_lim)
    return best, rep


def _holds(dyn, traj, tau_lim, rate, joint_names) -> bool:
    try:
        return _torque(dyn, traj, tau_lim, rate, joint_names)[3].overall <= 1.0
    except InfeasibleProblem:
        return False


def _unscaled(dyn, tau_lim, rate, pairs: PairSet, rebuild, joint_names, lim: _Limits):
    """The unscaled plan and its report alone (its time and its global factor)."""
    out = rebuild(pairs, lim.scaled(np.ones(pairs.dA.shape[0] - 1)))
    traj = out[3]
    t, tau, _, rs = _torque(dyn, traj, tau_lim, rate, joint_names)
    return out, DynamicsReport(iterations=int(rs.overall > 1.0), unscaled_time=traj.total_time,
                               global_scale=rs.overall, global_time=traj.total_time * rs.overall,
                               final_time=traj.total_time, joint_scales=_joint_scales(rs, pairs.dA.shape[1]),
                               max_ratio=_ratios(tau, tau_lim))


def _ratios(tau, tau_lim) -> list[float]:
    from .torque import torque_ratios  # Pinocchio: only with the dynamics

    return torque_ratios(tau, tau_lim).tolist()


def _joint_scales(rs, N: int) -> list[float]:
    """Per joint, the largest factor K* over the samples (1 with no samples)."""
    return rs.factors.max(axis=0).tolist() if len(rs.factors) else [1.0] * N


def _report_scaling(dyn, tau_lim, rate, pairs: PairSet, rebuild, joint_names, lim: _Limits):
    """Section III.7 as printed (the module's docstring, "report")."""
    n, N = pairs.dA.shape
    pair_scale = np.ones(n)
    conn_scale = np.ones(n - 1)
    rep = DynamicsReport()
    out = rebuild(pairs, lim.scaled(conn_scale))
    for it in range(MAX_ITERATIONS + 1):
        ps, timing, conns, traj = out
        t, tau, c, rs = _torque(dyn, traj, tau_lim, rate, joint_names)
        if it == 0:
            rep.unscaled_time = traj.total_time
            rep.global_scale = rs.overall
            rep.joint_scales = _joint_scales(rs, N)
            rep.global_time = traj.total_time * rs.overall
        rep.max_ratio = _ratios(tau, tau_lim)
        if rs.overall <= 1.0:
            break
        if it == MAX_ITERATIONS:
            # global fallback: the same path, slowed everywhere by the worst factor
            f = rs.overall * (1 + MARGIN)
            pair_scale *= f
            conn_scale *= f
            rep.fallback_global = True
            out = _rescaled(rebuild, scale_pairs(pairs, pair_scale), lim.scaled(conn_scale))
            continue
        ss, jj = np.nonzero(rs.factors > 1.0)
        need = np.ones(2 * n - 1)
        np.maximum.at(need, _elements(element_edges(ps, timing), jj, t[ss]), rs.factors[ss, jj])
        for e in np.flatnonzero(need > 1.0):
            f = float(need[e]) * (1 + MARGIN)
            k = e // 2
            if e % 2 == 0:
                pair_scale[k] *= f
            else:
                conn_scale[k] *= f
                pair_scale[k] *= f
                pair_scale[k + 1] *= f
        out = _rescaled(rebuild, scale_pairs(pairs, pair_scale), lim.scaled(conn_scale))
        rep.iterations = it + 1
    ps, timing, conns, traj = out
    rep.final_time = traj.total_time
    rep.scaled_pairs = [ScaledSegment(float(f), pair=int(k)) for k, f in enumerate(pair_scale) if f > 1.0]
    rep.scaled_connections = [ScaledSegment(float(f), connection=int(k)) for k, f in enumerate(conn_scale) if f > 1.0]
    return out, rep


class ScaledAway(InfeasibleProblem):
    """The report's rule lowered a connection's limits below what a moving start or end state
    needs (a rest-to-rest connection exists under any limits): its plan does not exist."""


def _rescaled(rebuild, pairs, limits):
    try:
        return rebuild(pairs, limits)
    except InfeasibleProblem as exc:
        raise ScaledAway(f"the report's III.7 lowered the limits of a connection below what its moving start or "
                         f"end state needs ({exc}): it has no plan here; the default dynamics_method 'joint' "
                         f"scales joint by joint and never scales that state") from None


def _segments(scale: np.ndarray, what: str) -> list[ScaledSegment]:
    """The scaled elements of (n, N) or (n-1, N) factors: one entry for all joints where
    they share it, else one per joint."""
    out = []
    for k, row in enumerate(scale):
        if not (row > 1.0).any():
            continue
        if (row == row[0]).all():
            out.append(ScaledSegment(float(row[0]), **{what: k}))
        else:
            out += [ScaledSegment(float(f), joint=int(j), **{what: k}) for j, f in enumerate(row) if f > 1.0]
    return out


def own_factor(M_jj: np.ndarray, qdd_j: np.ndarray, tau_j: np.ndarray, L_j: np.ndarray) -> np.ndarray:
    """The least g >= 1 with |rest + own / g^2| <= L (inf where none exists), for the own
    term own = M_jj qdd_j of tau_j and the rest of it, rest = tau_j - own, held fixed.

    With s = sign(tau_j), s own > 0 and s rest < L: g^2 = s own / (L - s rest). Lowering
    joint j's acceleration by g^2 where it sits at its limit (a connection's ramp) divides
    the own term by g^2 and leaves the rest as it is but for the velocity terms of joint j
    (smaller too, as its velocity falls); the next round's torque shows what is left.
    """
    s = np.sign(tau_j)
    own = s * M_jj * qdd_j
    room = L_j - (s * tau_j - own)
    with np.errstate(divide="ignore", invalid="ignore"):
        g = np.where((own > 0) & (room > 0), np.sqrt(own / room), np.inf)
    return np.maximum(g, 1.0)


def _joint_scaling(dyn, tau_lim, rate, pairs: PairSet, rebuild, joint_names, lim: _Limits, threshold: float):
    """The method "joint" (the module's docstring) with one of OWN_THRESHOLDS; None if it
    does not hold the torque within MAX_ITERATIONS rounds (the other plans remain)."""
    import pinocchio as pin

    n, N = pairs.dA.shape
    pair_scale = np.ones((n, N))
    out = rebuild(pairs, lim())
    L = np.asarray(tau_lim, float)
    for it in range(MAX_ITERATIONS + 1):
        ps, timing, conns, traj = out
        try:
            t, tau, c, rs = _torque(dyn, traj, tau_lim, rate, joint_names)
        except InfeasibleProblem:  # this path passes a pose its gravity (and friction) cannot hold
            return None
        if rs.overall <= 1.0:
            return out, it, (_segments(pair_scale, "pair"), _segments(lim.fa, "connection"))
        if it == MAX_ITERATIONS:
            return None
        ss, jj = np.nonzero(rs.factors > 1.0)
        q, qdd = traj.evaluate(t[ss], 0), traj.evaluate(t[ss], 2)
        # row jj[i] of the joint-space inertia matrix at each sample (crba fills the upper triangle)
        rows = np.empty((len(ss), N))
        for i, j in enumerate(jj):
            M = pin.crba(dyn.model, dyn.data, q[i])
            rows[i, :j], rows[i, j:] = M[:j, j], M[j, j:]
        idx = np.arange(len(ss))
        g = own_factor(rows[idx, jj], qdd[idx, jj], tau[ss, jj], L[jj] / (1 + MARGIN))
        edges = element_edges(ps, timing)
        e = _elements(edges, jj, t[ss])
        k = e // 2
        K = rs.factors[ss, jj]
        mine = g <= K * threshold  # its own inertia: only this joint's element, acceleration only
        need_p, need_c, need_v = np.ones((n, N)), np.ones((n - 1, N)), np.ones((n - 1, N))
        pair, conn = mine & (e % 2 == 0), mine & (e % 2 == 1)
        np.maximum.at(need_p, (k[pair], jj[pair]), g[pair] * (1 + MARGIN))
        np.maximum.at(need_c, (k[conn], jj[conn]), g[conn] * (1 + MARGIN))
        # elsewhere the report's rule for the element holding the sample, for the joints whose
        # acceleration adds to the excess (M_jm qdd_m of its sign) and joint j itself
        other = np.flatnonzero(~mine)
        if other.size:
            sign = np.sign(tau[ss[other], jj[other]])[:, None]
            who = (sign * rows[other] * qdd[other] > 0) | (np.arange(N)[None, :] == jj[other][:, None])
            i_, m = np.nonzero(who)
            em = _elements(edges, m, t[ss[other[i_]]])
            km, f = em // 2, K[other[i_]] * (1 + MARGIN)
            np.maximum.at(need_p, (km, m), f)
            c_ = em % 2 == 1  # a connection: its limits and the pairs on both sides (III.7.2)
            np.maximum.at(need_c, (km[c_], m[c_]), f[c_])
            np.maximum.at(need_v, (km[c_], m[c_]), f[c_])
            np.maximum.at(need_p, (km[c_] + 1, m[c_]), f[c_])
        pair_scale *= need_p
        lim.fa *= need_c
        lim.fv *= need_v
        try:
            out = rebuild(scale_pairs(pairs, pair_scale), lim())
        except InfeasibleProblem:  # no connection under these limits (a moving end's state): the others remain
            return None
    return None
