"""Section III.7: dynamic scaling, local to the pairs and connections that break a torque
limit.

The torque along the plan is computed with Pinocchio (RNEA, eq. 52) at a fixed rate. Where
a joint's torque exceeds its limit, the element of that joint's trajectory holding the
sample (a pair, or a connection) is slowed *for all joints at once* by the least factor K*
of eqs. (54)-(57) with the sign-correct bound (planner.dynamics.required_scale):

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
from ..ocqs.pairs import PairSet

MAX_ITERATIONS = 30
MARGIN = 1e-3  # relative: the factor is raised by this so that torque between samples holds too


@dataclass
class ScaledSegment:
    """A pair or a connection slowed by the dynamic scaling, and its factor K* (eq. 57)."""

    factor: float
    pair: int | None = None
    connection: int | None = None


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


def scale_pairs(pairs: PairSet, factors: np.ndarray) -> PairSet:
    """Time-scale pair k of every joint by factors[k] (eqs. 18-27)."""
    K = np.asarray(factors, float)[:, None] * np.ones_like(pairs.dA)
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


def torque_scaling(dyn, tau_lim: np.ndarray, rate: float, pairs: PairSet, rebuild, joint_names):
    """Scale pairs and connections until the torque holds at every sample.

    ``rebuild(pairs, conn_scale)`` returns (pairs, timing, conns, trajectory) for scaled
    pairs and per-connection scale factors. Returns the final (pairs, timing, conns,
    trajectory) and a :class:`DynamicsReport`.
    """
    from .torque import required_scale

    n, N = pairs.dA.shape
    pair_scale = np.ones(n)
    conn_scale = np.ones(n - 1)
    rep = DynamicsReport()
    out = rebuild(pairs, conn_scale)
    for it in range(MAX_ITERATIONS + 1):
        ps, timing, conns, traj = out
        t, tau = dyn.profile(traj, rate)
        c = dyn.gravity(traj.evaluate(t, 0))
        rs = required_scale(tau, c, tau_lim, joint_names)
        if it == 0:
            rep.unscaled_time = traj.total_time
            rep.global_scale = rs.overall
            rep.global_time = traj.total_time * rs.overall
        rep.max_ratio = (np.abs(tau).max(axis=0) / tau_lim).tolist() if len(t) else [0.0] * N
        if rs.overall <= 1.0:
            break
        if it == MAX_ITERATIONS:
            # global fallback: the same path, slowed everywhere by the worst factor
            f = rs.overall * (1 + MARGIN)
            pair_scale *= f
            conn_scale *= f
            rep.fallback_global = True
            out = rebuild(scale_pairs(pairs, pair_scale), conn_scale)
            continue
        edges = element_edges(ps, timing)
        need: dict[int, float] = {}
        for s, j in zip(*np.nonzero(rs.factors > 1.0)):
            e = int(np.clip(np.searchsorted(edges[j], t[s], side="right") - 1, 0, 2 * n - 2))
            need[e] = max(need.get(e, 1.0), float(rs.factors[s, j]))
        for e, f in need.items():
            f *= 1 + MARGIN
            k = e // 2
            if e % 2 == 0:
                pair_scale[k] *= f
            else:
                conn_scale[k] *= f
                pair_scale[k] *= f
                pair_scale[k + 1] *= f
        out = rebuild(scale_pairs(pairs, pair_scale), conn_scale)
        rep.iterations = it + 1
    ps, timing, conns, traj = out
    rep.final_time = traj.total_time
    rep.scaled_pairs = [ScaledSegment(float(f), pair=int(k)) for k, f in enumerate(pair_scale) if f > 1.0]
    rep.scaled_connections = [ScaledSegment(float(f), connection=int(k)) for k, f in enumerate(conn_scale) if f > 1.0]
    return out, rep
