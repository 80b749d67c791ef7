"""Torque limits on the report's PUMA 600 case: OCQS, OCQS + refinement, TOPP-RA, in one run.

Cases: the report's via-points (Table 1) and Table 2 limits with joint 1's torque limit
lowered to 4, 2 and 1 N m (the other torque limits Table 2's), and the PUMA with its loaded
link 6 (``payload=True``) under Table 2's torque limits.

Rows per case:

- OCQS: ``plan(Problem(VIA, limits(torque), robot="puma600", dynamics=True, payload=...))``
  with ``refine=False`` and the default ``dynamics_method="joint"`` (III.7 per joint,
  planner.dynamics.scaling, with its constructions under lowered limits): total time, the
  planner's verifier (torque at 1 kHz), joint 1's largest |tau| / limit, ``plan()`` time
  (minimum of the repeats), whose plan the method kept (``report.dynamics.kept``: "retimed"
  when the time-optimal retiming of the kept plan's path won, with its margin) and the
  factor of joint 1's acceleration limit it (or the retimed path) was constructed under, when
  lowered;
- OCQS, report's III.7: the same with ``dynamics_method="report"`` (section III.7 as
  printed);
- OCQS + refine: the default with ``refine=True`` (constrained mode: the torque inside the
  refinement's program), plus ``report.refine``'s kept plan, IPOPT iterations and torque
  rounds;
- TOPP-RA 0.6.x: ``SplineInterpolator`` (scipy's not-a-knot cubic) through the via-points
  over s_i = i, ``JointVelocityConstraint`` + ``JointAccelerationConstraint`` +
  ``JointTorqueConstraint`` (inverse dynamics ``pinocchio.rnea`` of
  ``planner.robots.load_model("puma600", payload)``, dry friction zero), 1000 uniform grid
  points, ``compute_trajectory(0, 0)``; solver ``seidel`` if it accepts the torque
  constraint, otherwise toppra's default. Its duration, time (path, constraints, algorithm
  and ``compute_trajectory``), and its output trajectory sampled at 1 kHz: largest
  |tau| / limit over all joints (``pinocchio.rnea`` on the sampled q, qd, qdd) and largest
  |qdd| / limit (TOPP-RA's constraints hold at its grid points only);
- TOPP-RA, torque held at 1 kHz: the same, its torque limits divided by each joint's
  overshoot at 1 kHz (times 0.999) and solved again until no joint is over: the time
  TOPP-RA needs for a trajectory that keeps the limits as ocqs's verifier checks them.

Reference: the best-known optimum under the same limits, from a direct transcription with
the torque constraints, 40 steps per stretch, verified: 13.156 s (4 N m), 13.152 s (2 N m),
13.463 s (1 N m). Ratios printed: refined / best known (target: within 1 %, i.e. at most
13.29 s at 2 N m and 13.60 s at 1 N m), OCQS / TOPP-RA durations for both III.7 methods
(target: OCQS alone at most 1) and the new method against the report's (at most 1 by
construction: it keeps the report's plan when that is faster).

    .venv/bin/python bench/bench_torque.py [--repeats 3]
"""

import argparse
import time

import numpy as np
import pinocchio as pin
import toppra as ta
import toppra.algorithm as algo
import toppra.constraint as constraint
from puma import TORQUE, VIA, A, V, limits

from planner import Problem, plan
from planner.robots import load_model

RATE = 1000.0  # Hz, the torque check's rate (the verifier's default)
GRID = 1000  # TOPP-RA grid points
# Best-known optimum: direct transcription with torque constraints, 40 steps per stretch, verified.
BEST_KNOWN = {4.0: 13.156, 2.0: 13.152, 1.0: 13.463}
TARGET = {2.0: 13.29, 1.0: 13.60}  # within 1 % of the best known


def cases():
    """(label, torque limits, payload, joint-1 limit or None)."""
    out = []
    for t1 in (4.0, 2.0, 1.0):
        tau = TORQUE.copy()
        tau[0] = t1
        out.append((f"joint 1 at {t1:g} N m", tau, False, t1))
    out.append(("payload (loaded link 6), Table 2", TORQUE.copy(), True, None))
    return out


def best_of(fn, repeats):
    out, ts = None, []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return out, min(ts) * 1e3


def toppra_run(tau_lim, payload, solver):
    model = load_model("puma600", payload)
    data = model.createData()

    def inv_dyn(q, v, a):
        return pin.rnea(model, data, np.asarray(q, float), np.asarray(v, float), np.asarray(a, float))

    path = ta.SplineInterpolator(np.arange(len(VIA), dtype=float), VIA)  # bc_type "not-a-knot"
    cons = [constraint.JointVelocityConstraint(V), constraint.JointAccelerationConstraint(A),
            constraint.JointTorqueConstraint(inv_dyn, np.column_stack([-tau_lim, tau_lim]),
                                             np.zeros(len(tau_lim)))]
    grid = np.linspace(0.0, path.duration, GRID)
    kw = {} if solver is None else {"solver_wrapper": solver}
    return algo.TOPPRA(cons, path, gridpoints=grid, **kw).compute_trajectory(0, 0)


def toppra_solver(tau_lim):
    """'seidel' if it takes the torque constraint (and gives a trajectory), else the default."""
    try:
        traj = toppra_run(tau_lim, False, "seidel")
        if traj is not None:
            return "seidel"
    except Exception as exc:  # any refusal means: use the default
        print(f"(TOPP-RA seidel refused the torque constraint: {type(exc).__name__}: {exc})")
    return None


def _sampled(traj, payload):
    """A TOPP-RA trajectory's torque (pinocchio.rnea) and acceleration, sampled at RATE."""
    model = load_model("puma600", payload)
    data = model.createData()
    t = np.append(np.arange(0.0, traj.duration, 1.0 / RATE), traj.duration)
    q, qd, qdd = traj(t), traj(t, 1), traj(t, 2)
    return np.array([pin.rnea(model, data, q[i], qd[i], qdd[i]) for i in range(len(t))]), qdd


def toppra_overshoot(traj, tau_lim, payload):
    """Largest |tau| / limit over all joints and largest |qdd| / limit, sampled at RATE."""
    tau, qdd = _sampled(traj, payload)
    return float(np.max(np.abs(tau) / tau_lim)), float(np.max(np.abs(qdd) / A))


def toppra_held(tau_lim, payload, solver, rounds: int = 8):
    """TOPP-RA made to hold the torque at RATE: its torque limits lowered by each joint's
    overshoot at RATE and solved again, until no joint is over (or ``rounds`` solves).
    Returns (trajectory, rounds used, overshoot) or (None, rounds, None) when a lowered
    limit leaves it no trajectory."""
    lim = np.asarray(tau_lim, float).copy()
    for k in range(1, rounds + 1):
        traj = toppra_run(lim, payload, solver)
        if traj is None:
            return None, k, None
        over = _joint_overshoot(traj, tau_lim, payload)
        if over.max() <= 1.0:
            return traj, k, float(over.max())
        lim = lim / np.maximum(over, 1.0) * (1 - 1e-3)
    return traj, rounds, float(over.max())


def _joint_overshoot(traj, tau_lim, payload):
    """Per joint, the largest |tau| / limit of a TOPP-RA trajectory sampled at RATE."""
    return np.abs(_sampled(traj, payload)[0]).max(axis=0) / np.asarray(tau_lim, float)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="runs per plan, the minimum time is shown (default 3)")
    args = ap.parse_args()

    solver = toppra_solver(TORQUE)
    sname = solver or "default"
    print(f"PUMA 600, report case (n = 8, N = 6), Table 2 limits; plan times: minimum of {args.repeats} runs; "
          f"torque at {RATE:g} Hz; TOPP-RA {GRID} grid points, solver {sname}")
    head = (f"{'':34s} {'T [s]':>8s} {'ok':>5s} {'tau1/lim':>9s} {'tau/lim':>8s} {'a/alim':>7s} {'ms':>8s}"
            f"  {'refine (kept, iter, torque rounds)'}")
    print(head)
    summary = []
    for label, tau, payload, t1 in cases():
        def problem(r, method="joint", tau=tau, payload=payload):
            return Problem(VIA, limits(tau), robot="puma600", dynamics=True, payload=payload, refine=r,
                           dynamics_method=method)

        plan(problem(True))  # build and cache the refinement's program for this case
        base, ms0 = best_of(lambda: plan(problem(False)), args.repeats)
        rep, ms3 = best_of(lambda: plan(problem(False, "report")), args.repeats)
        ref, ms1 = best_of(lambda: plan(problem(True)), args.repeats)
        tp, ms2 = best_of(lambda tau=tau, payload=payload: toppra_run(tau, payload, solver), args.repeats)

        def row(name, p, ms, extra=""):
            tr = p.verification.max_ratio.torque
            print(f"{name:34s} {p.total_time:8.3f} {str(p.verification.ok):>5s} {tr[0]:9.4f} {max(tr):8.4f}"
                  f" {max(p.verification.max_ratio.acceleration):7.4f} {ms:8.1f}  {extra}")
            for msg in p.verification.violations[:5]:
                print(f"    violation: {msg}")

        best = BEST_KNOWN.get(t1)
        print(f"-- {label}" + (f": best known {best:.3f} s" if best else ""))
        low = base.dynamics.lowered_acceleration
        d = base.dynamics
        retimed = d.retiming_margin is not None
        row("OCQS (III.7 per joint)", base, ms0, f"kept: {d.kept}"
            + (f" (margin {d.retiming_margin:g})" if retimed else "")
            + (f", {'its path constructed' if retimed else 'constructed'} under joint 1's acceleration x {low[0]:.3f}"
               if low is not None else ""))
        row("OCQS (report's III.7)", rep, ms3)
        r = ref.refine
        row("OCQS + refine", ref, ms1, f"{r.kept}, {r.iterations}, {r.torque_rounds}"
            + (f" ({r.reason})" if r.reason else ""))
        if tp is None:
            print(f"{'TOPP-RA (' + sname + ')':34s} {'failed':>8s}  (no trajectory: infeasible on its grid)")
            t_tp = None
        else:
            tau_r, acc_r = toppra_overshoot(tp, tau, payload)
            t_tp = tp.duration
            print(f"{'TOPP-RA (' + sname + ')':34s} {t_tp:8.3f} {'-':>5s} {'':9s} {tau_r:8.4f} {acc_r:7.4f} {ms2:8.1f}")
        held, rounds, over = toppra_held(tau, payload, solver)
        t_held = None if held is None else held.duration
        if held is None:
            print(f"{'TOPP-RA, torque held at 1 kHz':34s} {'failed':>8s}  (no trajectory after {rounds} rounds)")
        else:
            print(f"{'TOPP-RA, torque held at 1 kHz':34s} {t_held:8.3f} {'-':>5s} {'':9s} {over:8.4f} {'':7s} {'':8s}"
                  f"  ({rounds} solves, its limits lowered by its overshoot)")
        summary.append((label, ref.total_time, best, t1, base.total_time, rep.total_time, t_tp, t_held))

    print("\nRatios (targets: refined / best known <= 1.01; OCQS (per joint) / TOPP-RA <= 1; per joint / report's"
          " <= 1)")
    print(f"{'':34s} {'ref/best':>9s} {'target':>8s} {'OCQS/TOPP-RA':>13s} {'report/TOPP-RA':>15s}"
          f" {'joint/report':>13s} {'ref/TOPP-RA':>12s} {'OCQS/TOPP-RA held':>18s}")
    for label, t_ref, best, t1, t_ocqs, t_rep, t_tp, t_held in summary:
        rb = f"{t_ref / best:9.4f}" if best else f"{'-':>9s}"
        tg = f"{'<= ' + format(TARGET[t1], '.2f'):>8s}" if t1 in TARGET else f"{'':8s}"
        ot = f"{t_ocqs / t_tp:13.3f}" if t_tp else f"{'-':>13s}"
        rt0 = f"{t_rep / t_tp:15.3f}" if t_tp else f"{'-':>15s}"
        rt = f"{t_ref / t_tp:12.3f}" if t_tp else f"{'-':>12s}"
        th = f"{t_ocqs / t_held:18.3f}" if t_held else f"{'-':>18s}"
        print(f"{label:34s} {rb} {tg} {ot} {rt0} {t_ocqs / t_rep:13.3f} {rt} {th}")


if __name__ == "__main__":
    main()
