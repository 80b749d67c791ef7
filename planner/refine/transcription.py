"""Refinement: from OCQS's plan towards the time-optimal one, under the same limits.

A direct transcription (docs/ALGORITHM.md, "Refinement"): every stretch between two
via-points is cut into M steps of equal duration T_k / M, and the control is constant on
each step: the acceleration in C1 (so the pieces are quadratics, the report's |v|, |a|
limits), the jerk in C2 (cubics, |v|, |a|, |j| limits and acceleration continuous). The
states at the step nodes are variables too, tied by the exact integration of the control,
so the program is sparse; the stretch durations T_k (shared by all joints in constrained
mode, one set per joint in unconstrained mode) are variables, and the objective is their
sum. IPOPT (through casadi, the optional ``refine`` extra) solves it from OCQS's plan
sampled at the nodes.

The solver's answer is not trusted. With its durations fixed, the via-point and rest
conditions are linear in the controls: the controls are projected onto them (least
norm), the pieces are integrated exactly, and the whole plan is dilated in time by the
least factor that brings every exact extremum (:mod:`planner.poly`'s evaluation) within
its limit. The caller keeps the refined plan only if the verifier passes it and it is
faster than OCQS's.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from functools import lru_cache
from typing import Literal

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as pydantic_dataclass

from .. import poly
from ..checks.verify import verify
from ..dynamics.scaling import MARGIN
from ..errors import InvalidProblem
from ..trajectory import Trajectory
from .extra import MISSING

STEPS = 20  # steps per stretch: 0.04 % (C1) and 0.09 % (C2) above the optimum on the report's case
TIGHTEN = 1e-7  # relative margin on every limit inside the program; the dilation takes the rest
MAX_ITER = 3000
WALL_TIME = 8.0  # s of IPOPT per solve; its last iterate is then made exact like a converged one
# One solve at a time per process: two threads in the same casadi solver crash the
# process (a test does it), and IPOPT's MUMPS keeps global state.
_LOCK = threading.Lock()
MAX_STEPS = 12000  # stretches x steps x joints; a larger problem keeps OCQS's plan (the reason says so)


@pydantic_dataclass
class RefineReport:
    """What the refinement did (``report.refine``, with ``refine: true``)."""

    ocqs_time: float = Field(0.0, description="total time of the OCQS plan it started from (s): with the "
                                              "dynamics, the one under the joints' own limits (docs/ALGORITHM.md, "
                                              "\"Lowered limits\")")
    refined_time: float = Field(0.0, description="total time of the refined plan, kept or not (s); 0 if none was made")
    gain: float = Field(0.0, description="seconds saved against the OCQS plan (0 when the OCQS plan is kept)")
    compute_ms: float = 0.0
    steps: int = Field(STEPS, description="steps per stretch of the transcription")
    solver_status: str = ""
    iterations: int = 0
    dilation: float = Field(1.0, description="time factor (>= 1) applied to the solver's answer to meet every "
                                             "limit exactly")
    kept: Literal["refined", "ocqs"] = Field("ocqs", description="which plan the response carries")
    windows: int = Field(0, description="a long program is refined by windows of consecutive stretches (two "
                                        "passes, the second straddling the first's seams): how many were solved")
    windows_refined: int = Field(0, description="of those, how many were faster and kept")
    reason: str = Field("", description="why the OCQS plan was kept, when it was")
    torque_rounds: int = Field(0, description="re-solves with lowered limits on stretches over a torque limit")


def _casadi():
    try:
        import casadi
    except ImportError:
        raise InvalidProblem(MISSING, field="refine") from None
    return casadi


# From a plan (OCQS's, or the previous solve of a torque round): IPOPT's warm-start
# initialisation and a lower initial barrier with the probing oracle. IPOPT is not very
# sensitive to its start on these programs (docs/ALGORITHM.md, "Refinement"); these
# settings took the fewest iterations from OCQS's plans of those tried.
# tol 1e-6 and constr_viol_tol 1e-8 (were 1e-10, 1e-11): the answer is projected exactly and its
# limits carry TIGHTEN anyway; 7-10 % fewer iterations, the objective moved by at most 1e-6 s a window
# (most iterations follow the barrier down, so looser still buys little: 1e-4 saved 13 %). mu_init has
# no effect with the adaptive strategy (the same iterations for 1e-2 .. 1e-5); monotone, the loqo and
# quality-function oracles, no warm start, MUMPS's orderings (AMD, AMF, PORD, METIS, QAMD) and one
# OpenBLAS thread were all measured even or slower on the windows of a 100-via-point walk.
IPOPT = {"ipopt.tol": 1e-6, "ipopt.constr_viol_tol": 1e-8, "ipopt.bound_relax_factor": 0.0,
         "ipopt.mu_strategy": "adaptive"}
WARM = {"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4, "ipopt.mu_oracle": "probing"}


@lru_cache(maxsize=8)
def _torque_model(robot: str, payload):
    """The robot's RNEA as a casadi Function (planner.dynamics.symbolic), once per model, with
    its URDF's friction smoothed (damping * v + friction * tanh(v / 1e-3); nothing without)."""
    from ..dynamics.symbolic import rnea_function  # casadi: the optional extra
    from ..robots import load_model

    return rnea_function(load_model(robot, payload), friction="smooth")


def _torque_points(ca, P, V, A, U, h, c2: bool):
    """The states (K', N) at which the torque is constrained: every node, in C1 with the
    controls of both steps it joins (the acceleration jumps there), and the middle of every
    step (the pieces are exact polynomials in the step's own time)."""
    p0, v0 = P[:-1, :], V[:-1, :]
    s = h / 2
    if c2:
        a0 = A[:-1, :]
        mid = (p0 + s * (v0 + s * (a0 / 2 + s * U / 6)), v0 + s * (a0 + s * U / 2), a0 + s * U)
        return [(P, V, A)] + ([mid] if TORQUE_MID else [])
    mid = (p0 + s * (v0 + s * U / 2), v0 + s * U, U)
    return [(P[:-1, :], V[:-1, :], U), (P[1:, :], V[1:, :], U)] + ([mid] if TORQUE_MID else [])


@lru_cache(maxsize=32)
def _solver(S: int, N: int, M: int, c2: bool, shared: bool, warm: bool = False, torque: tuple | None = None):
    """The transcription for S stretches, N joints, M steps per stretch, built once per
    shape: the limits and via-points enter through the variable bounds only. With
    ``torque`` = (robot, payload) (constrained mode), |tau| at the points of
    :func:`_torque_points` is constrained too (the rows after the dynamics' equalities, their
    bounds the torque limits)."""
    ca = _casadi()
    # With the torque: on SX (TORQUE_SX), the RNEA expanded at every point. Its Jacobian is what each
    # iteration evaluates (no Hessian: limited-memory); on MX, one mapped Function node, it was 57 ms an
    # iteration (2.0 of 3.2 s CPU at 4 N m on the report's case), on SX 14 ms; the build takes ~3 s
    # more, once per shape.
    sym = ca.MX.sym if torque is not None and not TORQUE_SX else ca.SX.sym
    nT = S if shared else S * N
    K = S * M
    T = sym("T", nT)
    P = sym("p", K + 1, N)
    V = sym("v", K + 1, N)
    A = sym("a", K + 1, N) if c2 else None
    U = sym("u", K, N)
    if shared:
        h = ca.repmat(ca.kron(T / M, ca.DM.ones(M, 1)), 1, N)
    else:
        h = ca.kron(ca.reshape(T, S, N) / M, ca.DM.ones(M, 1))
    p0, v0 = P[:-1, :], V[:-1, :]
    if c2:
        a0 = A[:-1, :]
        g = [P[1:, :] - (p0 + h * (v0 + h * (a0 / 2 + h * U / 6))),
             V[1:, :] - (v0 + h * (a0 + h * U / 2)),
             A[1:, :] - (a0 + h * U)]
    else:
        g = [P[1:, :] - (p0 + h * (v0 + h * U / 2)), V[1:, :] - (v0 + h * U)]
    rows = [ca.vec(e) for e in g]
    if torque is not None:
        rnea = _torque_model(*torque)
        for q, v, a in _torque_points(ca, P, V, A, U, h, c2):
            rows.append(ca.vec(rnea.map(q.shape[0])(q.T, v.T, a.T)))  # (N, points), column-major
    blocks = [T, ca.vec(P), ca.vec(V)] + ([ca.vec(A)] if c2 else []) + [ca.vec(U)]
    x = ca.vertcat(*blocks)
    nlp = {"x": x, "f": ca.sum1(T), "g": ca.vertcat(*rows)}
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": MAX_ITER,
            **IPOPT, "ipopt.max_wall_time": WALL_TIME, **(WARM if warm else {}),
            **(TORQUE_OPTS if torque is not None else {})}
    return ca.nlpsol("ocqs_refine", "ipopt", nlp, opts), x.shape[0]


class _Layout:
    """Index bookkeeping of the decision vector: T, P, V, (A), U, column-major blocks."""

    def __init__(self, S, N, M, c2, shared):
        self.S, self.N, self.M, self.c2, self.shared = S, N, M, c2, shared
        K = S * M
        self.nT = S if shared else S * N
        sizes = [self.nT, (K + 1) * N, (K + 1) * N] + ([(K + 1) * N] if c2 else []) + [K * N]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)])
        self.size = int(self.offsets[-1])

    def block(self, x, i, rows):
        return x[self.offsets[i]:self.offsets[i + 1]].reshape(self.N, rows).T  # casadi vec is column-major

    def pack(self, T, P, V, Aa, U):
        parts = [np.ravel(T, order="F"), P.T.ravel(), V.T.ravel()] + ([Aa.T.ravel()] if self.c2 else []) + [U.T.ravel()]
        return np.concatenate(parts)

    def unpack(self, x):
        K = self.S * self.M
        T = x[:self.nT]
        T = T if self.shared else T.reshape(self.N, self.S).T  # (S, N), casadi reshape is column-major
        P, V = self.block(x, 1, K + 1), self.block(x, 2, K + 1)
        Aa = self.block(x, 3, K + 1) if self.c2 else None
        U = self.block(x, 4 if self.c2 else 3, K)
        return T, P, V, Aa, U


@dataclass(frozen=True)
class Ends:
    """The boundary states (N,) each: velocity and acceleration at the start (v0, a0) and
    at the end (v1, a1); rest by default. In C1 the accelerations are not states (the
    control may jump at both ends) and stay zero here."""

    v0: np.ndarray
    a0: np.ndarray
    v1: np.ndarray
    a1: np.ndarray

    @classmethod
    def rest(cls, N: int) -> Ends:
        z = np.zeros(N)
        return cls(z, z, z, z)

    @property
    def moving(self) -> bool:
        return bool(np.any(self.v0) or np.any(self.a0) or np.any(self.v1) or np.any(self.a1))

    def joint(self, j: int) -> tuple[float, float, float, float]:
        return float(self.v0[j]), float(self.a0[j]), float(self.v1[j]), float(self.a1[j])


def _durations(T, S, N, shared):
    """Stretch durations as an (S, N) array."""
    return np.repeat(np.asarray(T, float)[:, None], N, axis=1) if shared else np.asarray(T, float)


def _bounds(lay: _Layout, via, V, A, J, lower, upper, T_min, stretch_scale, h_est, ends):
    """Variable bounds: limits tightened by TIGHTEN and divided per stretch by
    ``stretch_scale`` (velocity / K, acceleration / K^2, jerk / K^3), via-points and the
    boundary states ``ends`` (:class:`Ends`) fixed.

    Position bounds hold at the nodes only, so they are pulled in by A h^2 / 8, the most a
    path with |p''| <= A can bulge beyond the chord of a step of duration h (h_est (K, N),
    the expected step durations)."""
    S, N, M, c2 = lay.S, lay.N, lay.M, lay.c2
    K = S * M
    f = 1.0 - TIGHTEN
    ks = np.repeat(np.asarray(stretch_scale, float), M)[:, None]  # (K, 1) per step
    # a node ends one step and starts the next: it takes the stricter of their factors
    node_k = np.maximum(np.concatenate([ks, ks[-1:]]), np.concatenate([ks[:1], ks]))
    inf = 1e20
    lo = [np.ravel(T_min, order="F")]  # (S,) or (S, N), as the T block is laid out
    hi = [np.full(lay.nT, inf)]
    lower, upper = np.where(np.isfinite(lower), lower, -inf), np.where(np.isfinite(upper), upper, inf)
    pl = lower * np.ones((K + 1, N))
    pu = upper * np.ones((K + 1, N))
    bulge = A[None, :] * np.asarray(h_est, float) ** 2 / 8.0
    bulge = np.maximum(np.concatenate([bulge, bulge[-1:]]), np.concatenate([bulge[:1], bulge]))
    pl, pu = pl + bulge, pu - bulge
    pl, pu = np.minimum(pl, pu), np.maximum(pl, pu)
    nodes = np.arange(0, K + 1, M)
    pl[nodes], pu[nodes] = via, via
    vb = f * V[None, :] / node_k * np.ones((K + 1, N))
    # A via-point on a position bound: the path touches the bound there, so it is at rest
    # and curves inward: v = 0, and the acceleration (C2: at the node; C1: the controls
    # of both adjacent steps) points away from the bound.
    on_hi = np.zeros((K + 1, N), bool)
    on_lo = np.zeros((K + 1, N), bool)
    on_hi[nodes] = via >= upper[None, :]
    on_lo[nodes] = via <= lower[None, :]
    vb[on_hi | on_lo] = 0.0
    v_lo, v_hi = -vb, vb.copy()
    v_lo[0] = v_hi[0] = ends.v0  # the boundary states are the problem's (rest by default)
    v_lo[-1] = v_hi[-1] = ends.v1
    lo += [pl.T.ravel(), v_lo.T.ravel()]
    hi += [pu.T.ravel(), v_hi.T.ravel()]
    if c2:
        ab = f * A[None, :] / node_k ** 2 * np.ones((K + 1, N))
        ab_lo, ab_hi = -ab, ab.copy()
        ab_hi[on_hi] = 0.0
        ab_lo[on_lo] = 0.0
        ab_lo[0] = ab_hi[0] = ends.a0
        ab_lo[-1] = ab_hi[-1] = ends.a1
        ub = f * J[None, :] / ks ** 3 * np.ones((K, N))
        lo += [ab_lo.T.ravel(), (-ub).T.ravel()]
        hi += [ab_hi.T.ravel(), ub.T.ravel()]
    else:
        ub = f * A[None, :] / ks ** 2 * np.ones((K, N))
        u_lo, u_hi = -ub, ub.copy()
        for on, bound in ((on_hi, u_hi), (on_lo, u_lo)):
            step = on[:-1] | on[1:]  # the steps before and after such a node
            bound[step] = 0.0
        lo.append(u_lo.T.ravel())
        hi.append(u_hi.T.ravel())
    return np.concatenate(lo), np.concatenate(hi)


def _initial(lay: _Layout, traj: Trajectory | None, via, T_guess, ends: Ends):
    """The starting point: a trajectory sampled at the nodes of its own via instants
    (OCQS's plan), or straight lines at constant speed over the given durations (cold)."""
    S, N, M, c2 = lay.S, lay.N, lay.M, lay.c2
    K = S * M
    D = _durations(T_guess, S, N, lay.shared)
    P = np.empty((K + 1, N))
    Vv = np.zeros((K + 1, N))
    Aa = np.zeros((K + 1, N))
    sampled: dict = {}  # the nodes' times of a joint's via instants -> every joint there (shared ones: once)
    for j in range(N):
        if traj is not None:
            vt = traj.via_times[j]
            key = vt.tobytes()
            if key not in sampled:
                t = np.concatenate([np.linspace(vt[k], vt[k + 1], M + 1)[:-1] for k in range(S)] + [[vt[-1]]])
                sampled[key] = [traj.evaluate(t, order) for order in range(3)]
            for arr, x in zip((P, Vv, Aa), sampled[key]):
                arr[:, j] = x[:, j]
        else:
            for k in range(S):
                s = np.linspace(0.0, 1.0, M + 1)[:-1]
                P[k * M:(k + 1) * M, j] = via[k, j] + s * (via[k + 1, j] - via[k, j])
                Vv[k * M:(k + 1) * M, j] = (via[k + 1, j] - via[k, j]) / D[k, j]
            P[-1, j] = via[-1, j]
            Vv[0, j], Vv[-1, j] = ends.v0[j], ends.v1[j]
    h = np.repeat(D / M, M, axis=0)
    U = np.diff(Aa, axis=0) / h if c2 else np.diff(Vv, axis=0) / h
    T0 = np.asarray(T_guess, float)
    if traj is not None:
        # the controls made exact (via-points, rest) and the states integrated from them:
        # the start satisfies the transcription's equalities
        U = _exact_controls_joints(U, h, via, c2, ends)
        c = _pieces(U, h, via, c2, (ends.v0, ends.a0, ends.v1, ends.a1))
        P[:-1], Vv[:-1], Aa[:-1] = c[..., 0], c[..., 1], 2 * c[..., 2]
        P[-1], Vv[-1], Aa[-1] = via[-1], ends.v1, ends.a1
    elif c2:
        Aa[0], Aa[-1] = ends.a0, ends.a1  # straight lines: no acceleration but the boundary states
    return lay.pack(T0, P, Vv, Aa, U)


def _exact_controls(u0, h, via_j, c2, ends=(0.0, 0.0, 0.0, 0.0)):
    """The controls nearest u0 (least norm) meeting joint j's via-points exactly, with the
    step durations h fixed: position at every stretch end, the end state (v1, a1) at the end
    (C1: the velocity), from the start state (v0, a0) of ``ends`` = (v0, a0, v1, a1).
    Linear in the controls: E u = b. E depends on h only: u0 (K, m) and via_j (n, m) are m
    joints at once, sharing h (constrained mode), with ``ends`` four (m,) arrays."""
    K = len(u0)
    M = K // (len(via_j) - 1)
    # From rest, control i (held over step i, of duration h_i, ending tau before node m)
    # moves the state at node m by: C1 (acceleration) p += h^2/2 + h tau, v += h;
    # C2 (jerk) p += h^3/6 + h^2 tau/2 + h tau^2/2, v += h^2/2 + h tau, a += h.
    t = np.concatenate([[0.0], np.cumsum(h)])
    m = np.concatenate([np.arange(M, K + 1, M), [K]])  # via nodes 1..n-1, then the end again
    tau = t[m][:, None] - t[1:][None, :]
    before = np.arange(K)[None, :] < m[:, None]
    hh = h[None, :]
    if c2:
        P = hh ** 3 / 6 + hh ** 2 * tau / 2 + hh * tau ** 2 / 2
        rest = [hh ** 2 / 2 + hh * tau, hh * np.ones_like(tau)]
    else:
        P = hh ** 2 / 2 + hh * tau
        rest = [hh * np.ones_like(tau)]
    S = len(m) - 1
    E = np.vstack([P[:S]] + [r[-1:] for r in rest]) * np.vstack([before[:S]] + [before[-1:]] * len(rest))
    v0, a0, v1, a1 = (np.asarray(e, float) for e in ends)
    a0 = a0 if c2 else np.zeros_like(a0)
    tm = t[m[:S]]  # the via instants 1..n-1: what the start state alone carries the joint to
    if np.ndim(u0) == 1:
        tm_, one = tm, np.ones(1)
    else:
        tm_, one = tm[:, None], np.ones((1, 1))
    free = np.concatenate([via_j[0] + v0 * tm_ + a0 * tm_ ** 2 / 2, one * (v0 + a0 * t[-1])]
                          + ([one * a0] if c2 else []))
    b = np.concatenate([via_j[1:], one * v1] + ([one * a1] if c2 else [])) - free
    EEt = E @ E.T
    r = b - E @ u0
    for _ in range(2):  # one more pass removes what rounding left of the first
        u0 = u0 + E.T @ np.linalg.lstsq(EEt, r, rcond=None)[0]
        r = b - E @ u0
    return u0


def _exact_controls_joints(U, h, via, c2, ends: Ends, moving=None):
    """:func:`_exact_controls` of every joint j (the columns of U, h (K, N), via (n, N)), the
    joints with the same step durations in one projection (constrained mode: all); the
    joints with ``moving[j]`` false hold still exactly (zero controls)."""
    K, N = U.shape
    out = np.zeros((K, N))
    groups: dict = {}
    for j in range(N):
        if moving is None or moving[j]:
            groups.setdefault(h[:, j].tobytes(), []).append(j)
    for js in groups.values():
        out[:, js] = _exact_controls(U[:, js], h[:, js[0]], via[:, js], c2,
                                     (ends.v0[js], ends.a0[js], ends.v1[js], ends.a1[js]))
    return out


def _pieces(u, h, via_j, c2, ends=(0.0, 0.0, 0.0, 0.0)):
    """Exact integration of joint j's controls from its start state (``ends`` = (v0, a0,
    v1, a1)): the step pieces as cubic coefficients, the start of every stretch snapped to
    its via-point (it is there to rounding). With u, h (K, m), via_j (n, m) and ``ends``
    four (m,) arrays, m joints at once: (K, m, 4)."""
    u, h, via_j = np.asarray(u, float), np.asarray(h, float), np.asarray(via_j, float)
    K, S = len(u), len(via_j) - 1
    M = K // S
    c = np.zeros(u.shape + (4,))
    v0 = np.asarray(ends[0], float) * np.ones(u.shape[1:])
    # the states at the steps' starts, summed step by step as a loop would (np.cumsum adds in
    # order): the velocity (and acceleration) run on across the stretches, the position
    # restarts on every stretch's via-point
    if c2:
        a = np.cumsum(np.concatenate([(np.asarray(ends[1], float) * np.ones(u.shape[1:]))[None], h * u]), axis=0)[:-1]
        v = np.cumsum(np.concatenate([v0[None], h * (a + h * u / 2)]), axis=0)[:-1]
        dp = h * (v + h * (a / 2 + h * u / 6))
        c[..., 2], c[..., 3] = a / 2, u / 6
    else:
        v = np.cumsum(np.concatenate([v0[None], h * u]), axis=0)[:-1]
        dp = h * (v + h * u / 2)
        c[..., 2] = u / 2
    dp = dp.reshape((S, M) + u.shape[1:])
    p = np.cumsum(np.concatenate([via_j[:-1, None], dp[:, :-1]], axis=1), axis=1)
    c[..., 0], c[..., 1] = p.reshape(u.shape), v
    return c


def _trajectory(D, U, via, M, c2, names, ends: Ends) -> Trajectory:
    """The exact plan of fixed stretch durations D (S, N) and controls U (K, N)."""
    S, N = D.shape
    # a joint that never moves holds still exactly, not to 1e-17
    moving = [bool(np.ptp(via[:, j]) != 0.0 or any(ends.joint(j))) for j in range(N)]
    u = _exact_controls_joints(U, np.repeat(D / M, M, axis=0), via, c2, ends, moving)
    vts = np.concatenate([np.zeros((1, N)), np.cumsum(D, axis=0)])  # (n, N)
    b = (vts[:-1, None, :] + np.arange(M)[None, :, None] * D[:, None, :] / M).reshape(S * M, N)
    b = np.concatenate([b, vts[-1:]])
    c = _pieces(u, np.diff(b, axis=0), via, c2, (ends.v0, ends.a0, ends.v1, ends.a1))
    breaks = [np.ascontiguousarray(b[:, j]) for j in range(N)]
    coeffs = [np.ascontiguousarray(c[:, j]) for j in range(N)]
    kinds = [["refined"] * (S * M) for _ in range(N)]
    T = float(vts[-1].max())
    for j in range(N):  # joints done early hold their last via-point (unconstrained mode)
        if breaks[j][-1] < T:
            breaks[j] = np.append(breaks[j], T)
            coeffs[j] = np.vstack([coeffs[j], [via[-1, j], 0.0, 0.0, 0.0]])
            kinds[j].append("dwell")
    return Trajectory(breaks, coeffs, kinds, vts.T.copy(), list(names))


def _dilation(traj: Trajectory, V, A, J, steps: int | None = None):
    """The least time factor c >= 1 that brings every exact |v|, |a|, |j| within its limit:
    t -> c t divides them by c, c^2, c^3. With ``steps``, one factor per stretch (S,)
    instead: the pieces of stretch k are the joint's pieces k M .. k M + M - 1 (a dwell
    after them is at rest)."""
    S = traj.via_times.shape[1] - 1
    c = np.ones(S)
    for js, cj, dur in _joint_groups(traj):
        k = np.broadcast_to(np.minimum(np.arange(dur.shape[1]) // (steps or dur.shape[1]), S - 1), dur.shape)
        for d, L, p in ((1, V, 1), (2, A, 2), (3, J, 3)):
            lo, hi = poly.range_of(cj, 0.0, dur, d)
            r = np.maximum(np.abs(lo), np.abs(hi)) / np.asarray(L, float)[js][:, None]
            over = r > 1.0
            if steps is None:
                if over.any():
                    c[0] = max(c[0], r.max() ** (1.0 / p))
            else:
                np.maximum.at(c, k[over], r[over] ** (1.0 / p))
    c = np.where(c > 1.0, c * (1 + 4e-15), 1.0)
    return c if steps is not None else float(c[0])


def _joint_groups(traj: Trajectory):
    """The joints of ``traj`` grouped by their number of pieces (constrained mode: one group),
    each as (joints, coefficients (m, P, 4), durations (m, P)): one vectorised pass a group."""
    groups: dict = {}
    for j, b in enumerate(traj.breaks):
        groups.setdefault(len(b), []).append(j)
    for js in groups.values():
        yield (js, np.stack([np.asarray(traj.coeffs[j], float) for j in js]),
               np.stack([np.diff(np.asarray(traj.breaks[j], float)) for j in js]))


def dilate(traj: Trajectory, c: float) -> Trajectory:
    """The same path traversed c times slower: t -> c t on every piece (eqs. 18-27)."""
    if c == 1.0:
        return traj

    return Trajectory([np.asarray(b) * c for b in traj.breaks], [poly.time_scale(np.asarray(x), c) for x in traj.coeffs],
                      [list(k) for k in traj.kinds], np.asarray(traj.via_times) * c, list(traj.joint_names))


@dataclass
class Solution:
    trajectory: Trajectory
    status: str
    iterations: int
    dilation: float
    durations: np.ndarray  # (S, N) before the dilation
    x: np.ndarray  # the solver's decision vector (a warm start for a re-solve)
    excess: float | None = None  # the largest per-stretch dilation its exact pieces need (moving ends), if computed
    leaves: bool | None = None  # whether its exact pieces leave a position bound, if checked


def solve(via, V, A, J, lower, upper, *, continuity="C1", mode="constrained", start: Trajectory | None = None,
          T_guess=None, steps: int = STEPS, stretch_scale=None, x0=None, names=None, margin: float = 0.0,
          torque: tuple | None = None, torque_limit=None, ends: Ends | None = None, _rounds: int = 0,
          _unit: float | None = None) -> Solution:
    """One transcription solve and its exact, dilated plan.

    via (n, N) rad; V, A, J, lower, upper (N,). ``start``: a plan to start from (its via
    instants give the durations); otherwise ``T_guess`` (S,) or (S, N), straight lines.
    ``stretch_scale`` (S,): per-stretch factors K >= 1 lowering the limits there
    (velocity / K, acceleration / K^2, jerk / K^3), the dynamic scaling's lever.
    ``margin`` scales the step durations of the start (of ``x0`` when given) for which the
    position bounds are pulled in between nodes (0: the bounds hold at the nodes only).
    ``torque`` = (robot, payload) with ``torque_limit`` (N,): the torque constrained inside
    the program (constrained mode only), at the nodes and mid-steps.
    ``ends``: the boundary states (rest when None). A moving state is not dilated (t -> c t
    would divide it by c): a stretch whose exact pieces leave a limit gets its limits lowered
    by its own factor instead and the program is solved again from the answer.
    """
    via = np.asarray(via, float)
    n, N = via.shape
    ends = Ends.rest(N) if ends is None else ends
    if _unit is None and torque is None:
        unit = _time_unit(start, T_guess, x0, n - 1, N, continuity == "C2", mode == "constrained", steps)
        if unit != 1.0:
            return _solve_in_unit(unit, via, V, A, J, lower, upper, continuity=continuity, mode=mode, start=start,
                                  T_guess=T_guess, steps=steps, stretch_scale=stretch_scale, x0=x0, names=names,
                                  margin=margin, ends=ends)
    S, c2, shared = n - 1, continuity == "C2", mode == "constrained"
    lay = _Layout(S, N, steps, c2, shared)
    warm = start is not None or x0 is not None
    scale = np.ones(S) if stretch_scale is None else np.asarray(stretch_scale, float)
    # no stretch can be faster than its largest displacement at top speed
    T_min = np.abs(np.diff(via, axis=0)) / (V[None, :] / scale[:, None]) * (1 - 1e-12)
    T_min = np.maximum(T_min.max(axis=1) if shared else T_min, 1e-9)
    if x0 is None:
        if start is not None:
            vt = np.asarray(start.via_times, float)
            D0 = np.diff(vt, axis=1).T  # (S, N)
            T0 = D0[:, 0] if shared else D0
        else:
            T0 = np.asarray(T_guess, float)
            if not shared and T0.ndim == 1:
                T0 = np.repeat(T0[:, None], N, axis=1)
        T0 = np.maximum(T0, T_min)
        x0 = _initial(lay, start, via, T0, ends)
    D_est = _durations(lay.unpack(x0)[0], S, N, shared)
    h_est = margin * np.repeat(D_est / steps, steps, axis=0)
    lbx, ubx = _bounds(lay, via, V, A, J, lower, upper, T_min, scale, h_est, ends)
    x0 = np.clip(x0, lbx, ubx)
    torque = torque if shared else None
    lbg = ubg = 0.0
    if torque is not None:
        K = S * steps
        n_eq = (3 if c2 else 2) * K * N
        n_pts = ((K + 1) + K * TORQUE_MID) if c2 else (2 + TORQUE_MID) * K  # see _torque_points
        lim = np.tile(np.asarray(torque_limit, float) * (1.0 - TORQUE_TIGHTEN), n_pts)
        lbg, ubg = np.concatenate([np.zeros(n_eq), -lim]), np.concatenate([np.zeros(n_eq), lim])
    with _LOCK:
        solver, size = _solver(S, N, steps, c2, shared, warm, torque)
        assert size == lay.size
        res = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        stats = solver.stats()
    x = np.asarray(res["x"]).ravel()
    T, _, _, _, U = lay.unpack(x)
    D = _durations(T, S, N, shared)
    traj = _trajectory(D, U, via, steps, c2, names or [f"joint{j + 1}" for j in range(N)], ends)
    status, iters = str(stats.get("return_status", "")), int(stats.get("iter_count", 0))
    if ends.moving:
        ck = _dilation(traj, V, A, J, steps)
        if ck.max() > 1.0 and _rounds < EXCESS_ROUNDS:
            sol = solve(via, V, A, J, lower, upper, continuity=continuity, mode=mode, steps=steps,
                        stretch_scale=scale * np.where(ck > 1.0, ck * (1 + 1e-6), 1.0), x0=x, names=names,
                        margin=margin, torque=torque, torque_limit=torque_limit, ends=ends, _rounds=_rounds + 1,
                        _unit=1.0)
            sol.iterations += iters
            return sol
        # (still over after the rounds: the verifier refuses it)
        return Solution(traj, status, iters, 1.0, D, x, excess=float(ck.max()))
    c = _dilation(traj, V, A, J)
    return Solution(dilate(traj, c), status, iters, c, D, x)


# Stretch durations far from 1 s (the planner's own time unit makes them ~1e-3 for a program of 1000
# via-points) leave IPOPT a badly scaled program: the first window of a 1000-via-point C2 walk started at
# 1.4e7 of primal infeasibility, made 17 iterations in 8 s (MUMPS reallocating) and ran out of time, seven
# times over. The solve then runs in a time unit of a power of two near the median stretch duration
# (exact: the limits times 2^k, 2^2k, 2^3k and back), unless that is within TIME_UNIT_KEPT of 1.
TIME_UNIT_KEPT = 8.0


def _time_unit(start, T_guess, x0, S, N, c2, shared, steps) -> float:
    if x0 is not None:
        T = np.asarray(x0, float)[:S if shared else S * N]
    elif start is not None:
        T = np.diff(np.asarray(start.via_times, float), axis=1)
    elif T_guess is not None:
        T = np.asarray(T_guess, float)
    else:
        return 1.0
    med = float(np.median(T))
    if not np.isfinite(med) or med <= 0 or 1 / TIME_UNIT_KEPT <= med <= TIME_UNIT_KEPT:
        return 1.0
    return float(2.0 ** np.round(np.log2(med)))


def _x_in_unit(x, unit, S, N, M, c2, shared):
    """A decision vector in time units of ``unit`` seconds (T / unit, v * unit, a * unit^2, u * unit^(2|3))."""
    lay = _Layout(S, N, M, c2, shared)
    T, P, Vv, Aa, U = lay.unpack(np.asarray(x, float))
    return lay.pack(T / unit, P, Vv * unit, Aa * unit ** 2 if c2 else None, U * unit ** (3 if c2 else 2))


class _InUnit:
    """A plan (or a :class:`_View`) read in time units of ``unit`` seconds: what :func:`_initial` samples."""

    def __init__(self, traj, unit: float):
        self.traj, self.unit = traj, unit
        self.via_times = np.asarray(traj.via_times, float) / unit

    def evaluate(self, t, order=0):
        return self.traj.evaluate(np.asarray(t, float) * self.unit, order) * self.unit ** order


def _solve_in_unit(unit, via, V, A, J, lower, upper, *, continuity, mode, start, T_guess, steps, stretch_scale, x0,
                   names, margin, ends: Ends) -> Solution:
    """:func:`solve` with time measured in ``unit`` seconds (a power of two: every scaling exact), its
    answer back in seconds; the decision vector returned in seconds too (a re-solve's start)."""
    S, N = via.shape[0] - 1, via.shape[1]
    c2, shared = continuity == "C2", mode == "constrained"
    e = Ends(ends.v0 * unit, ends.a0 * unit ** 2, ends.v1 * unit, ends.a1 * unit ** 2)
    sol = solve(via, V * unit, A * unit ** 2, J * unit ** 3, lower, upper, continuity=continuity, mode=mode,
                start=None if start is None else _InUnit(start, unit),
                T_guess=None if T_guess is None else np.asarray(T_guess, float) / unit, steps=steps,
                stretch_scale=stretch_scale, x0=None if x0 is None else _x_in_unit(x0, unit, S, N, steps, c2, shared),
                names=names, margin=margin, ends=e, _unit=unit)
    x = _x_in_unit(sol.x, 1.0 / unit, S, N, steps, c2, shared)
    # (a power of two: the exact pieces' ratios to their limits are the same in seconds)
    return Solution(dilate(sol.trajectory, unit), sol.status, sol.iterations, sol.dilation, sol.durations * unit, x,
                    excess=sol.excess)


EXCESS_ROUNDS = 3  # re-solves with a moving state, lowering the limits of a stretch whose exact pieces leave one


TORQUE_ROUNDS = 10
# With the torque, IPOPT's limited-memory Hessian: the exact one of the RNEA at every point
# made each iteration 0.2 s (24 iterations, 5.5 s at 2 N m on the report's case); L-BFGS takes
# more iterations (35-63) at a fraction of the cost (1.6-4.4 s), to the same plans.
# With L-BFGS the last iterations creep: at 1 N m on the report's case iterations 32-49 of 49 moved the
# objective by 9e-7 s in all, the primal infeasibility stuck near 4e-7 and the dual one 1e-4..1e-3 (L-BFGS
# cannot drive it to tol). So a torque solve also stops at three consecutive iterates feasible to 1e-6,
# with a dual infeasibility under 1e-3 and the objective moving less than 1e-7 of itself an iteration
# (IPOPT's "acceptable" point; the answer is projected exactly and its torque limits carry TORQUE_TIGHTEN
# anyway): 1 N m 34 iterations and 13.5063343 s (was 49 and 13.5063334 s), 26 % less CPU for plan();
# 2 and 4 N m and the payload case stop where they did (27, 25, 24 iterations, the same plans). The same
# rule on the windows without torque saved 1-4 % of their iterations: not used there.
TORQUE_OPTS = {"ipopt.hessian_approximation": "limited-memory", "ipopt.acceptable_iter": 3,
               "ipopt.acceptable_tol": 1e-3, "ipopt.acceptable_constr_viol_tol": 1e-6,
               "ipopt.acceptable_obj_change_tol": 1e-7}
PROGRAM_TORQUE_ROUNDS = 3  # re-solves with the program's torque limits lowered where samples between its points exceed
TORQUE_STEPS = STEPS  # 10 steps: 13.693 s at 1 N m (1.7 % over the best known), 12: 13.587 s and no faster
# the torque at the middle of every step too: without (2/3 of the points) 4 and 2 N m took 0.6-0.9 s less
# CPU for the same plans, but 1 N m overshot between the nodes, took 2 rounds and 13.554 s (13.496 with)
TORQUE_MID = True
TORQUE_SX = True  # the torque rows expanded on SX (see _solver)
# relative: the program's torque limits, so that the torque between its points holds too. 1e-2 (was 2e-3):
# joint 1 at 1 N m on the report's case needs no re-solve round (35 iterations, was 35 + 21), 13.506 s
# against 13.496 s; 4 and 2 N m unchanged (13.156 s)
TORQUE_TIGHTEN = 1e-2


def refine_plan(problem, via, keep, index, ocqs: Trajectory, dyn=None, steps: int = STEPS, lower_bound: float = 0.0,
                started: float | None = None):
    """The refinement step of :func:`planner.plan.plan`: OCQS's final plan ``ocqs`` (its
    via instants over all original rows) in, (trajectory, RefineReport) out, the better
    verified of the two plans.

    ``via`` are the merged rows (``keep`` marks them among the original rows, ``index``
    maps every original row to its merged one). A plan at ``lower_bound`` (a theorem in C1
    and C2) is optimal and kept as it is. With ``dyn``, the torque is checked along
    the refined plan like section III.7 does along OCQS's: the stretches holding a sample
    over its limit get their limits lowered by the factor K* of eqs. (54)-(57) (velocity /
    K*, acceleration / K*^2, jerk / K*^3) and the program is solved again from the last
    answer, up to TORQUE_ROUNDS times; then one global time scaling by the worst K*.
    """
    t0 = time.perf_counter()
    deadline = (t0 if started is None else started) + REFINE_BUDGET  # the windows' solves stop there
    lim = problem.limits
    rep = RefineReport(ocqs_time=ocqs.total_time, steps=steps)
    names = problem.joint_names
    size = (via.shape[0] - 1) * steps * via.shape[1]
    # Both bounds are theorems (docs/ALGORITHM.md, "Lower bound"): a plan within 1e-8 of its bound (the
    # bound allows a few 1e-9 for the verifier's own tolerances) is optimal to that and kept.
    at_bound = ocqs.total_time <= lower_bound * (1 + 1e-8)
    if problem.mode == "unconstrained" and (np.any(problem.end_velocity) or np.any(problem.end_acceleration)):
        # its program lets every joint finish at its own time and wait at rest: not to a moving end
        rep.reason = "not refined: unconstrained mode to a moving end state (the refinement's joints would finish " \
                     "at their own times and wait at rest)"
        rep.compute_ms = (time.perf_counter() - t0) * 1e3
        return ocqs, rep
    windowed = problem.mode == "constrained" and via.shape[0] - 1 > WINDOW
    if at_bound or (size > MAX_STEPS and not windowed):
        rep.reason = ("OCQS's plan is at the lower bound: it is optimal already" if size <= MAX_STEPS else
                      f"too large to refine: {via.shape[0] - 1} stretches x {steps} steps x {via.shape[1]} joints "
                      f"= {size} steps, over {MAX_STEPS}")
        rep.compute_ms = (time.perf_counter() - t0) * 1e3
        return ocqs, rep
    start = Trajectory(ocqs.breaks, ocqs.coeffs, ocqs.kinds, np.asarray(ocqs.via_times)[:, keep], names)
    args = (via, lim.velocity, lim.acceleration, lim.jerk, lim.lower, lim.upper)
    c2 = problem.continuity == "C2"
    N = via.shape[1]
    acc = (lambda a: np.asarray(a, float)) if c2 else (lambda a: np.zeros(N))  # C1: no acceleration state
    ends = Ends(np.asarray(problem.start_velocity, float), acc(problem.start_acceleration),
                np.asarray(problem.end_velocity, float), acc(problem.end_acceleration))
    kw = dict(continuity=problem.continuity, mode=problem.mode, steps=steps, names=names, ends=ends)
    if dyn is not None and problem.mode == "constrained" and problem.robot is not None:
        # the torque inside the program: the arm can fold while a joint accelerates
        kw.update(torque=(problem.robot, problem.payload), torque_limit=np.asarray(lim.torque, float),
                  steps=min(steps, TORQUE_STEPS))
        rep.steps = kw["steps"]
    if windowed:
        rep.steps = WINDOW_STEPS
    try:
        if windowed:
            traj = _refine_windows(start, args, kw, lim, rep, deadline)
            rep.solver_status = f"{rep.windows_refined} of {rep.windows} windows refined"
        else:
            traj = _refine_whole(problem, args, kw, start, dyn, lim, rep)
    except InvalidProblem:
        raise
    except Exception as exc:  # the solver's failure keeps OCQS's plan; the report says why
        rep.reason = f"the solver failed: {exc}"
        rep.compute_ms = (time.perf_counter() - t0) * 1e3
        return ocqs, rep
    traj.via_times = np.asarray(traj.via_times)[:, index]
    rep.refined_time = traj.total_time
    check = verify(traj, problem)
    if not check.ok:
        rep.reason = "the refined plan failed the verifier: " + "; ".join(check.violations[:3])
    elif windowed and rep.windows == 0:
        rep.reason = (f"no window was solved: the plan had used the refinement's {REFINE_BUDGET:g} s from its start "
                      f"before the first")
    elif windowed and rep.windows_refined == 0:
        rep.reason = f"none of the {rep.windows} windows refined was faster within every limit"
    elif traj.total_time >= ocqs.total_time:
        rep.reason = "the refined plan is not faster (the optimum lies off the refinement's grid)"
    else:
        rep.kept, rep.gain = "refined", ocqs.total_time - traj.total_time
    rep.compute_ms = (time.perf_counter() - t0) * 1e3
    return (traj if rep.kept == "refined" else ocqs), rep


def _solve_within_bounds(args, kw, lim, start, deadline: float = np.inf) -> Solution:
    """A solve from ``start``, then, where the exact pieces bulge past a position bound
    between nodes, again from its answer with the bounds pulled in (twice at most, none
    started after ``deadline``; ``kw`` keeps the margin for what follows)."""
    sol = solve(*args, start=start, **kw)
    for _ in range(2):
        sol.leaves = _leaves_bounds(sol.trajectory, lim)
        if not sol.leaves or time.perf_counter() >= deadline:
            break
        kw["margin"] = 1.5
        sol = solve(*args, x0=sol.x, **kw)
    return sol


def _refine_whole(problem, args, kw, start: Trajectory, dyn, lim, rep: RefineReport) -> Trajectory:
    """One transcription of the whole program from OCQS's plan, its position-bound
    re-solves and its torque rounds."""
    sol = _solve_within_bounds(args, kw, lim, start)
    rep.solver_status, rep.iterations, rep.dilation = sol.status, sol.iterations, sol.dilation
    if dyn is not None:
        return _torque_rounds(dyn, lim.torque, problem.torque_rate, sol, args, kw, rep)
    return sol.trajectory


WINDOW = 12  # stretches: a constrained program with more is refined by windows of this many
# steps per stretch in a window: 8 against 20 cost 0.26 % (C1) and 0.56 % (C2) of the refined time on a
# 100-via-point walk, for 2.5-3.5 x less compute (the cost of an iteration is linear in the steps)
WINDOW_STEPS = 8
# the second pass's windows, one centred on each seam of the first, this fraction of WINDOW long (0: no second pass)
SEAM = 0.5
# s from the plan's start after which no window's solve starts; the windows after it keep OCQS's pieces
# (the service's budget is 30 s by default: this leaves room for the last solve and the verification)
REFINE_BUDGET = 20.0


class _View:
    """The part of a plan between its via-points a and b, in local time: what
    :func:`_initial` samples a window's start from."""

    def __init__(self, traj: Trajectory, a: int, b: int):
        self.traj, self.t0 = traj, float(traj.via_times[0, a])
        self.via_times = np.asarray(traj.via_times[:, a:b + 1], float) - self.t0

    def evaluate(self, t, order=0):
        return self.traj.evaluate(np.asarray(t, float) + self.t0, order)


def _cut(traj: Trajectory, t0: float, t1: float) -> list:
    """Joint by joint, the pieces of ``traj`` on [t0, t1] in local time (from t0): (breaks,
    coeffs, kinds); a piece across t0 or t1 is rebased and cut there."""
    out = []
    for b, c, k in zip(traj.breaks, traj.coeffs, traj.kinds):
        b, c = np.asarray(b, float), np.asarray(c, float)
        i0 = int(np.clip(np.searchsorted(b, t0, side="right") - 1, 0, len(c) - 1))
        i1 = int(np.clip(np.searchsorted(b, t1, side="left"), i0 + 1, len(c)))
        cc = c[i0:i1].copy()
        cc[0] = poly.rebase(cc[0], t0 - b[i0])
        bb = np.concatenate([[t0], b[i0 + 1:i1], [t1]]) - t0
        keep = np.diff(bb) > 0
        if not keep.any():  # a window of no duration: one piece of none
            keep[0] = True
        out.append((np.concatenate([bb[:-1][keep], bb[-1:]]), cc[keep], [k[i0 + i] for i in np.flatnonzero(keep)]))
    return out


def _stitch(parts: list, via_times: list, names) -> Trajectory:
    """Consecutive windows (each :func:`_cut`'s form, with its local via instants) as one plan."""
    N = len(parts[0])
    breaks, coeffs, kinds = [[] for _ in range(N)], [[] for _ in range(N)], [[] for _ in range(N)]
    vts, t = [np.zeros(1)], 0.0
    for part, vt in zip(parts, via_times):
        for j, (b, c, k) in enumerate(part):
            breaks[j].append(b[:-1] + t)
            coeffs[j].append(c)
            kinds[j] += list(k)
        vts.append(np.asarray(vt[1:], float) + t)
        t += float(part[0][0][-1])
    br = [np.concatenate(b + [[t]]) for b in breaks]
    vt = np.concatenate(vts)
    vt[-1] = t
    return Trajectory(br, [np.vstack(c) for c in coeffs], kinds, np.tile(vt, (N, 1)), list(names))


def _as_part(traj: Trajectory) -> list:
    return [(np.asarray(b, float), np.asarray(c, float), list(k))
            for b, c, k in zip(traj.breaks, traj.coeffs, traj.kinds)]


def _passes(S: int) -> list:
    """The windows' passes over S stretches: each a list of (a, b, solved) covering 0..S."""
    seams = list(range(WINDOW, S, WINDOW))
    out = [[(a, b, True) for a, b in zip([0] + seams, seams + [S])]]
    if SEAM:
        h = _seam_half()
        edges = sorted({0, S, *(e for s in seams for e in (max(s - h, 0), min(s + h, S)))})
        wins = {(max(s - h, 0), min(s + h, S)) for s in seams}
        out.append([(a, b, (a, b) in wins) for a, b in zip(edges[:-1], edges[1:])])
    return out


def _seam_half() -> int:
    """Stretches on each side of a seam in the second pass's windows: at least 2 (4-stretch windows:
    2-stretch ones lost 1.4 % against the whole program)."""
    return max(int(WINDOW * SEAM) // 2, 2)


def warm_up(n_joints: int = 6, continuity=("C1", "C2")) -> None:
    """Builds the compiled programs every long constrained program's windows use, whatever its
    length (WINDOW stretches, and the second pass's windows across the seams), for arms of
    ``n_joints`` joints, without the torque: a process that calls this before its first request
    (a service's worker, a benchmark before it forks) does not pay their build in a plan (C1
    about 0.15 s, C2 0.35 s on a 6-joint arm). The last window of a pass, shorter, depends on the
    program's length and is built on first use."""
    sizes = {WINDOW} | ({2 * _seam_half()} if SEAM else set())
    for c in continuity:
        for S in sorted(sizes):
            _solver(S, n_joints, WINDOW_STEPS, c == "C2", True, True, None)


def _refine_windows(start: Trajectory, args, kw, lim, rep: RefineReport, deadline: float) -> Trajectory:
    """A long constrained program refined by windows of WINDOW consecutive stretches, each a
    transcription between the plan's own states at its first and last via-point (the
    problem's boundary states at the ends), kept where it is faster and within every limit:
    the seams stay continuous, so the plan stays one. A second pass of windows straddling
    the first's seams lets the states there improve. No solve starts after ``deadline``
    (perf_counter); the windows after it keep their pieces. Linear in the program's length."""
    via, V, A, J = args[:4]
    S = via.shape[0] - 1
    kw = {**kw, "steps": WINDOW_STEPS}
    ends, steps, c2 = kw["ends"], kw["steps"], kw["continuity"] == "C2"
    cur = start
    for pieces in _passes(S):
        parts, vts = [], []
        for a, b, solve_it in pieces:
            vt = np.asarray(cur.via_times[0], float)
            part, local = _cut(cur, vt[a], vt[b]), vt[a:b + 1] - vt[a]
            if solve_it and time.perf_counter() < deadline:
                sa, sb = (cur.evaluate(np.array([vt[i]]), 1)[0] for i in (a, b))
                aa, ab = ((cur.evaluate(np.array([vt[i]]), 2)[0] if c2 else np.zeros(len(V))) for i in (a, b))
                e = Ends(ends.v0 if a == 0 else sa, ends.a0 if a == 0 else aa,
                         ends.v1 if b == S else sb, ends.a1 if b == S else ab)
                rep.windows += 1
                try:
                    sol = _solve_within_bounds((via[a:b + 1], *args[1:]), {**kw, "ends": e}, lim, _View(cur, a, b),
                                               deadline)
                    win = sol.trajectory
                    rep.iterations += sol.iterations
                    excess = sol.excess if sol.excess is not None else _dilation(win, V, A, J, steps).max()
                    if (win.total_time < local[-1] and excess <= 1.0
                            and not (sol.leaves if sol.leaves is not None else _leaves_bounds(win, lim))):
                        part, local = _as_part(win), np.asarray(win.via_times[0], float)
                        rep.windows_refined += 1
                except InvalidProblem:
                    raise
                except Exception:  # this window keeps its pieces
                    pass
            parts.append(part)
            vts.append(local)
        cur = _stitch(parts, vts, kw["names"])
    return cur


def _leaves_bounds(traj: Trajectory, lim) -> bool:
    for js, cj, dur in _joint_groups(traj):
        lo, hi = poly.range_of(cj, 0.0, dur, 0)
        if np.any(lo.min(axis=1) < np.asarray(lim.lower, float)[js]) or \
                np.any(hi.max(axis=1) > np.asarray(lim.upper, float)[js]):
            return True
    return False


def _torque_rounds(dyn, tau_lim, rate, sol: Solution, args, kw, rep: RefineReport) -> Trajectory:
    from ..dynamics.torque import required_scale  # Pinocchio: only with the dynamics

    via = args[0]
    S = via.shape[0] - 1
    scale = np.ones(S)
    traj = sol.trajectory
    if kw.get("torque") is not None:
        # The torque is in the program at its points; where the 1 kHz check finds it over
        # between them, that joint's limit in the program is lowered by the overshoot and
        # the program solved again from its answer (the arm keeps its folding).
        for _ in range(PROGRAM_TORQUE_ROUNDS):
            t, tau = dyn.profile(traj, rate)
            ratio = np.abs(tau).max(axis=0) / np.asarray(tau_lim, float)
            if ratio.max() <= 1.0:
                return traj
            kw["torque_limit"] = np.where(ratio > 1.0, kw["torque_limit"] / ratio * (1 - MARGIN), kw["torque_limit"])
            sol = solve(*args, x0=sol.x, **kw)
            traj = sol.trajectory
            rep.torque_rounds += 1
    for it in range(TORQUE_ROUNDS + 1):
        t, tau = dyn.profile(traj, rate)
        rs = required_scale(tau, dyn.gravity(traj.evaluate(t, 0)), tau_lim, kw["names"])
        if rs.overall <= 1.0:
            return traj
        if it == TORQUE_ROUNDS:  # the same path, slowed everywhere by the worst factor
            # (not from a moving state, which the dilation would change: the verifier then refuses the plan)
            return traj if kw["ends"].moving else dilate(traj, rs.overall * (1 + MARGIN))
        vt = np.asarray(traj.via_times)
        need = np.ones(S)
        for s_, j in zip(*np.nonzero(rs.factors > 1.0)):
            k = int(np.clip(np.searchsorted(vt[j], t[s_], side="right") - 1, 0, S - 1))
            need[k] = max(need[k], float(rs.factors[s_, j]))
        scale *= np.where(need > 1.0, need * (1 + MARGIN), 1.0)
        sol = solve(*args, x0=sol.x, stretch_scale=scale, **kw)
        traj = sol.trajectory
        rep.torque_rounds += 1
    return traj
