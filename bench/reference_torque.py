"""The refinement's torque-constrained answer checked against a free-step transcription.

The refinement (``refine: true`` with the dynamics, constrained mode, C1) cuts every stretch
into M = 20 steps of equal duration and puts |tau| <= tau_lim into its IPOPT program
(docs/ALGORITHM.md, "Torque inside the refinement"). This script solves, independently of
``planner/refine/transcription.py``, the same kind of program with every step's duration a
variable of its own (shared by all joints), and compares the two times:

- per step i a constant acceleration u_i (N joints), node states (p, v) tied by the exact
  integration p_{i+1} = p_i + h_i v_i + h_i^2 u_i / 2, v_{i+1} = v_i + h_i u_i;
- every step duration h_i a variable, h_i >= ``H_MIN`` x the starting step (so the program
  does not degenerate), objective sum h;
- the via-points at the stretch boundaries (nodes 0, M, 2M, ...), rest at both ends, the
  position bounds, |v| <= V at the nodes and |u| <= A (C1: the acceleration is the control);
- |tau(q, v, a)| <= tau_lim at every node with both adjacent controls (the acceleration
  jumps there) and at the middle of every step, tau from ``planner.dynamics.symbolic``'s
  RNEA of the robot's Pinocchio model;
- started from the refined plan: its states sampled at its nodes, its step durations.

Solved by IPOPT (casadi, exact Hessian). For joint 1's torque limit at 4, 2 and 1 N m on the
report's case (bench/puma.py, the cases of bench/bench_torque.py) it prints the refined
plan's time and the planner's verification of it (torque at 1 kHz), the free-step
reference's time, their ratio, IPOPT's status, iterations and wall time, and the reference
solution's own largest |tau| / tau_lim (``pinocchio.rnea``) at its nodes and midpoints and,
for information, at 1 kHz along its pieces.

    .venv/bin/python bench/reference_torque.py [--limits 4 2 1] [--max-iter 3000]
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin

sys.path.insert(0, str(Path(__file__).resolve().parent))
from puma import TORQUE, VIA, limits  # noqa: E402  (the bench scripts' shared case)

from planner import Plan, Problem, plan  # noqa: E402
from planner.dynamics.symbolic import rnea_function  # noqa: E402
from planner.robots import load_model  # noqa: E402

ROBOT = "puma600"
H_MIN = 1e-3  # lower bound of every step duration, relative to the starting step
TORQUE_TOL = 1e-6  # relative: the reference's torque "holds" at its points within this
STEPS = 20  # steps per stretch of the start: the refinement's (planner.refine.STEPS, 20)
RATE = 1000.0  # Hz, the informational dense check of the reference's pieces
ACCEPTED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def torque_limits(t1: float) -> np.ndarray:
    """Table 2's torque limits with joint 1's set to t1 (N m), as bench_torque.py's cases."""
    tau = TORQUE.copy()
    tau[0] = t1
    return tau


def problem(tau_lim, refine: bool = True, payload: bool = False) -> Problem:
    return Problem(VIA, limits(tau_lim), robot=ROBOT, dynamics=True, payload=payload, refine=refine)


def refined_plan(tau_lim, payload: bool = False) -> Plan:
    """The planner's answer with ``refine: true`` (its verification included)."""
    return plan(problem(tau_lim, True, payload))


@lru_cache(maxsize=4)
def _program(K: int, N: int, payload: bool, max_iter: int, tol: float, interior: int = 1):
    """The free-step transcription for K steps and N joints; limits, via-points and torque
    limits enter through the bounds only, so one program serves every case of a shape.

    x = [h (K), P (K+1, N), V (K+1, N), U (K, N)], each matrix stored row by row (node by node).
    g = [position equalities (K N), velocity equalities (K N), torque at the start of every
    step (K N), at its end (K N), at ``interior`` equally spaced points inside it (K N each:
    the middle for 1)]."""
    rnea = rnea_function(load_model(ROBOT, payload))
    h = ca.SX.sym("h", K)
    P = ca.SX.sym("p", N, K + 1)  # column i: node i
    V = ca.SX.sym("v", N, K + 1)
    U = ca.SX.sym("u", N, K)
    H = ca.repmat(h.T, N, 1)
    p0, v0, p1, v1 = P[:, :-1], V[:, :-1], P[:, 1:], V[:, 1:]
    eq_p = p1 - (p0 + H * v0 + H * H * U / 2)
    eq_v = v1 - (v0 + H * U)
    many = rnea.map(K)
    taus = [many(p0, v0, U), many(p1, v1, U)]
    for f in np.arange(1, interior + 1) / (interior + 1):
        s = f * H
        taus.append(many(p0 + s * v0 + s * s * U / 2, v0 + s * U, U))
    x = ca.vertcat(h, ca.vec(P), ca.vec(V), ca.vec(U))
    g = ca.vertcat(*(ca.vec(e) for e in [eq_p, eq_v, *taus]))
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": max_iter,
            "ipopt.tol": tol, "ipopt.constr_viol_tol": 1e-10, "ipopt.mu_strategy": "adaptive",
            "ipopt.warm_start_init_point": "yes", "ipopt.mu_init": 1e-4}
    return ca.nlpsol("free_steps", "ipopt", {"x": x, "f": ca.sum1(h), "g": g}, opts)


def _pack(h, P, V, U) -> np.ndarray:
    # casadi's vec is column-major: the (N, K+1) matrices go node by node, i.e. P (K+1, N) row by row
    return np.concatenate([h, P.ravel(), V.ravel(), U.ravel()])


def _unpack(x, K, N):
    x = np.asarray(x, float).ravel()
    h = x[:K]
    o = K
    P = x[o:o + (K + 1) * N].reshape(K + 1, N)
    o += (K + 1) * N
    V = x[o:o + (K + 1) * N].reshape(K + 1, N)
    o += (K + 1) * N
    U = x[o:o + K * N].reshape(K, N)
    return h, P, V, U


def nodes_of(ref: Plan, steps: int = STEPS):
    """The starting nodes: the plan's via instants (shared by the joints in constrained mode),
    every stretch cut into ``steps`` equal steps, the plan's states there. For a refined plan
    these are its own step nodes (its breaks); when the planner kept OCQS's plan (at its lower
    bound, say) they are samples of OCQS's pieces, as the refinement's warm start takes them.
    Returns the node instants, positions and velocities and the node index of every via-point."""
    tr = ref.trajectory
    vt = np.asarray(tr.via_times, float)
    assert np.allclose(vt, vt[0]), "the joints' via instants differ (constrained mode expected)"
    vt = vt[0]
    t = np.concatenate([np.linspace(vt[k], vt[k + 1], steps + 1)[:-1] for k in range(vt.size - 1)] + [vt[-1:]])
    return t, tr.evaluate(t, 0), tr.evaluate(t, 1), np.arange(vt.size) * steps


@dataclass
class Reference:
    time: float  # s, sum of the step durations
    status: str
    iterations: int
    wall_s: float
    h: np.ndarray
    P: np.ndarray
    V: np.ndarray
    U: np.ndarray
    torque_points: np.ndarray  # per joint, largest |tau| / tau_lim at its nodes (both controls) and midpoints
    torque_dense: np.ndarray  # the same at RATE along its exact pieces (information)
    start_time: float  # s, the starting point's total (the refined plan's)
    h_min_active: int  # steps at their lower bound

    @property
    def converged(self) -> bool:
        return self.status in ACCEPTED

    @property
    def torque_ok(self) -> bool:
        return bool(np.max(self.torque_points) <= 1.0 + TORQUE_TOL)


def free_step_reference(ref: Plan, tau_lim, payload: bool = False, max_iter: int = 3000,
                        tol: float = 1e-9, interior: int = 1) -> Reference:
    """The free-step transcription started from the refined plan ``ref``; the torque at the
    nodes (both controls) and at ``interior`` equally spaced points inside every step (1: the
    middle, the refinement's choice)."""
    lim = ref.problem.limits
    via = np.asarray(ref.problem.via_points, float)
    t, P0, V0, vn = nodes_of(ref)
    h0 = np.diff(t)
    K, N = h0.size, P0.shape[1]
    U0 = np.diff(V0, axis=0) / h0[:, None]
    solver = _program(K, N, payload, max_iter, tol, interior)
    inf = np.inf
    # bounds of x
    h_lo, h_hi = H_MIN * h0, np.full(K, inf)
    p_lo = np.tile(lim.lower, (K + 1, 1)).astype(float)
    p_hi = np.tile(lim.upper, (K + 1, 1)).astype(float)
    p_lo[vn], p_hi[vn] = via, via
    v_hi = np.tile(lim.velocity, (K + 1, 1)).astype(float)
    v_lo = -v_hi
    v_lo[[0, -1]] = v_hi[[0, -1]] = 0.0  # rest at both ends
    u_hi = np.tile(lim.acceleration, (K, 1)).astype(float)
    lbx = _pack(h_lo, p_lo, v_lo, -u_hi)
    ubx = _pack(h_hi, p_hi, v_hi, u_hi)
    # the start: the refined plan's nodes; the controls from its velocities (exact for its pieces)
    P0[vn], V0[[0, -1]] = via, 0.0  # exact already for a refined plan; OCQS's samples to rounding
    x0 = np.clip(_pack(h0, P0, V0, U0), lbx, ubx)
    tau = np.asarray(tau_lim, float)
    tl = np.tile(tau, (2 + interior) * K)
    lbg = np.concatenate([np.zeros(2 * K * N), -tl])
    ubg = np.concatenate([np.zeros(2 * K * N), tl])
    t0 = time.perf_counter()
    res = solver(x0=x0, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    wall = time.perf_counter() - t0
    st = solver.stats()
    h, P, V, U = _unpack(res["x"], K, N)
    pts, dense = _torque_check(h, P, V, U, tau, payload, interior)
    return Reference(float(h.sum()), str(st.get("return_status", "")), int(st.get("iter_count", 0)), wall,
                     h, P, V, U, pts, dense, float(h0.sum()), int(np.sum(h <= h_lo * (1 + 1e-6))))


def _torque_check(h, P, V, U, tau_lim, payload, interior=1):
    """Per joint, the largest |tau| / tau_lim by ``pinocchio.rnea`` (independent of the
    program's RNEA): at every node with both adjacent controls and at the program's points
    inside every step (the middle for ``interior`` = 1); and at RATE along the pieces
    p(s) = p_i + s v_i + s^2 u_i / 2 (the exact integration of the solver's controls from
    each node, so it shows the solver's equality residuals too)."""
    model = load_model(ROBOT, payload)
    data = model.createData()

    def ratio(i, s):
        q, v, a = P[i] + s * V[i] + s * s * U[i] / 2, V[i] + s * U[i], U[i]
        return np.abs(pin.rnea(model, data, q, v, a)) / tau_lim

    fractions = np.concatenate([[0.0, 1.0], np.arange(1, interior + 1) / (interior + 1)])
    worst = np.max([ratio(i, f * h[i]) for i in range(h.size) for f in fractions], axis=0)
    edges = np.concatenate([[0.0], np.cumsum(h)])
    ts = np.append(np.arange(0.0, edges[-1], 1.0 / RATE), edges[-1])
    steps = np.clip(np.searchsorted(edges, ts, side="right") - 1, 0, h.size - 1)
    dense = np.max([ratio(i, t - edges[i]) for i, t in zip(steps, ts)], axis=0)
    return worst, dense


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limits", type=float, nargs="+", default=[4.0, 2.0, 1.0], help="joint 1's torque limits (N m)")
    ap.add_argument("--via", type=int, default=len(VIA), help="plan through the first VIA via-points only (default all 8)")
    ap.add_argument("--interior", type=int, default=1,
                    help="torque points inside every step of the reference, equally spaced (default 1: the middle)")
    ap.add_argument("--max-iter", type=int, default=3000, help="IPOPT's iteration limit (default 3000)")
    args = ap.parse_args()
    via = VIA[:args.via]
    inside = "midpoints" if args.interior == 1 else f"{args.interior} equally spaced points inside every step"
    print(f"PUMA 600, report case (n = {len(via)} via-points, N = 6), Table 2 limits, joint 1's torque limit "
          "lowered; C1, constrained")
    print("refined: plan(refine=True), 20 equal steps per stretch (kept: the plan the planner answered with); "
          "checks.ok: the planner's verifier (torque at 1 kHz)")
    print(f"free: every step's duration a variable (>= {H_MIN:g} x its start), torque at the nodes (both controls) "
          f"and {inside}, started from the refined plan, IPOPT exact Hessian (wall: the solve, not the build)")
    print("tau/lim: the free-step solution's largest |tau| / limit (pinocchio.rnea), joint 1 and all joints, at the "
          "program's points (holds: within 1e-6) and at 1 kHz along its pieces")
    head = (f"{'tau1 [N m]':>10s} {'refined [s]':>11s} {'kept':>7s} {'checks.ok':>9s} {'free [s]':>9s} {'ref/free':>8s}"
            f" {'IPOPT status':>15s} {'iter':>5s} {'wall [s]':>8s} {'tau1 pts':>8s} {'all pts':>8s} {'holds':>5s}"
            f" {'tau1 1kHz':>9s} {'all 1kHz':>9s}")
    print(head)
    for t1 in args.limits:
        tau = torque_limits(t1)
        ref = plan(Problem(via, limits(tau), robot=ROBOT, dynamics=True, refine=True))
        r = free_step_reference(ref, tau, max_iter=args.max_iter, interior=args.interior)
        print(f"{t1:10g} {ref.total_time:11.4f} {ref.refine.kept:>7s} {str(ref.verification.ok):>9s} {r.time:9.4f}"
              f" {ref.total_time / r.time:8.5f} {r.status:>15s} {r.iterations:5d} {r.wall_s:8.1f}"
              f" {r.torque_points[0]:8.4f} {r.torque_points.max():8.4f} {str(r.torque_ok):>5s}"
              f" {r.torque_dense[0]:9.4f} {r.torque_dense.max():9.4f}", flush=True)


if __name__ == "__main__":
    main()
