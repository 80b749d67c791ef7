"""``plan(problem)``: the OCQS algorithm end to end (sections III.1-III.6).

1. Intervals: the caller's, or the global scaling of one spline (Table 3's "assumed time").
2. Layout and spline (III.1), contraction and scaling of every pair (III.2-III.3).
3. Search over the pairs' outer knots (III.6).
4. Compensation (III.4) with exact connections (replacing III.5), in the chosen mode;
   connections that would leave the position bounds make their pairs stop pairs.
5. The trajectory; on request its refinement towards the optimum (planner.refine);
   its verification and the report.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as pydantic_dataclass

from . import refine as refinement
from .bounds import va_lower_bound, vaj_lower_bound
from .compensation import ConnectionTable, Timing, build_connections, out_of_bounds, synchronise
from .compensation_c2 import build_connections_c2, synchronise_c2
from .connection_c2 import NoConnection
from .dynamic_scaling import DynamicsReport, torque_scaling
from .errors import InfeasibleProblem, InternalError, InvalidProblem, PlannerError
from .layout import ClampedSpline, knot_positions, knot_times
from .normalise import Scales, rounded_input
from .pairs import PairSet
from .problem import Problem
from .refine import RefineReport
from .resolution import representable, stop_and_go_time
from .scaling import scale_factor
from .search import Fitter, SearchStats, run_search
from .search_c2 import FLYING, flying_pairs, select_pairs_c2
from .trajectory import KIND_NAMES, Trajectory, assemble_kernel
from .verify import Verification, verify

log = logging.getLogger(__name__)


@pydantic_dataclass
class JointReport:
    """One row of the report's Table 3 (``report.per_joint``)."""

    assumed_time: float = Field(description="the assumed time: the intervals' total before the layout (s)")
    initial_time: float = Field(description="the joint's own time with the first fit (s)")
    search_phases: int = Field(description="search phases (section III.6)")
    searched_paths: int = Field(description="searched paths (section III.6)")
    minimized_time: float = Field(description="the joint's own time after the search (s)")
    compensated_time: float = Field(description="the total time after the compensation (III.4), shared (s)")
    vanished_intervals: int = Field(description="cubic intervals that vanished in the contraction (III.3)")
    stop_pairs: int = Field(0, description="pairs at rest on their via-point")


@dataclass
class Plan:
    problem: Problem
    trajectory: Trajectory
    verification: Verification
    per_joint: list[JointReport]
    lower_bound: float
    lower_bound_per_joint: np.ndarray
    intervals: np.ndarray  # the initial intervals used for the layout
    compute_ms: float
    notes: list[str] = field(default_factory=list)
    dynamics: DynamicsReport | None = None  # section III.7, when the torque was checked
    refine: RefineReport | None = None  # the refinement, when asked for

    @property
    def total_time(self) -> float:
        return self.trajectory.total_time

    @property
    def gap(self) -> float:
        return self.total_time / self.lower_bound if self.lower_bound > 0 else 1.0


def _merge_repeated(via: np.ndarray):
    """Drop via-points equal to their predecessor for every joint; return the kept rows
    and, for every original row, the index of the kept row it maps to."""
    same = np.concatenate([[False], np.all(np.diff(via, axis=0) == 0.0, axis=1)])
    keep = ~same
    index = np.cumsum(keep) - 1
    return via[keep], index, keep


def assumed_intervals(via, vlim, alim, jlim) -> np.ndarray:
    """Initial intervals by global scaling of one spline (Lin, Chang & Luh 1983).

    Start from h_i = max_j |dtheta_ij| / v_j (each stretch at the slowest joint's top
    speed), fit the layout spline, and multiply every interval by the one factor K of
    eq. (17) taken over all pieces of all joints, which brings the worst joint's worst
    ratio to 1 (docs/ALGORITHM.md, "Assumed time").
    """
    d = np.abs(np.diff(via, axis=0)) / vlim
    h0 = d.max(axis=1)
    h0 = np.maximum(h0, 1e-6 * h0.max())
    t = knot_times(h0)
    _, coeffs = ClampedSpline(t).fit(knot_positions(via))
    h = np.diff(t)[:, None]
    z = np.zeros_like(h)
    K = scale_factor(coeffs, z, h, coeffs, z, z, vlim, alim, jlim)
    return h0 * float(K.max())


def _assemble(pairs: PairSet, timing: Timing, conns: ConnectionTable, names) -> Trajectory:
    """Pair k's cubics, connection k, pair k+1's ..., anchored at the via instants (the
    steps of :class:`TrajectoryBuilder`, run by a compiled kernel over all joints)."""
    n, N = pairs.dA.shape
    f = np.ascontiguousarray
    breaks, coeffs, kinds, counts = assemble_kernel(
        f(pairs.dA, float), f(pairs.cA, float), f(pairs.dB, float), f(pairs.cB, float), f(pairs.p_end[n - 1], float),
        conns.durations, conns.coeffs, conns.count, conns.quadratic, f(timing.via_times, float),
        f(timing.dwell, float), float(timing.total_time))
    bs, cs, ks = [], [], []
    for j in range(N):
        m = int(counts[j])
        if m == 0:  # a joint that never moves: one constant piece over the whole plan
            bs.append(np.zeros(2))
            cs.append(np.zeros((1, 4)))
            ks.append(["dwell"])
            continue
        bs.append(breaks[j, :m + 1].copy())
        cs.append(coeffs[j, :m].copy())
        ks.append([KIND_NAMES[x] for x in kinds[j, :m].tolist()])
    return Trajectory(bs, cs, ks, np.asarray(timing.via_times, float), list(names))


def _compensate(fitter: Fitter, pairs: PairSet, mode: str, conn_scale=None, continuity: str = "C1"):
    """Compensation (III.4) and the connection profiles; a connection that would leave
    the position bounds turns the pairs at both its ends into stop pairs (whose
    rest-to-rest connections stay between the via-points), and the joints are
    re-synchronised. ``conn_scale`` (n-1,) lowers the connections' limits (III.7.2):
    velocity / K, acceleration / K^2, jerk / K^3. In C2 mode the connections are
    jerk-limited and match the pairs' accelerations (planner.connection_c2)."""
    V, A, J = fitter.vlim, fitter.alim, fitter.jlim
    if conn_scale is not None:
        f = np.asarray(conn_scale, float)[:, None]
        V, A, J = V[None, :] / f, A[None, :] / f ** 2, J[None, :] / f ** 3
    timing = conns = None
    for _ in range(fitter.n * fitter.N + 1):
        if continuity == "C2":
            try:
                timing = synchronise_c2(pairs, V, A, J, mode)
                conns = build_connections_c2(pairs, timing, V, A, J)
            except NoConnection as exc:  # the pairs at both ends stop instead
                k, j = exc.where
                if pairs.stop[k, j] and pairs.stop[k + 1, j]:
                    raise InfeasibleProblem(f"{exc} (between via-points {k} and {k + 1})") from None
                mask = np.zeros(pairs.dA.shape, bool)
                mask[k, j] = mask[k + 1, j] = True
                pairs = pairs.select(mask, fitter.stops)
                timing = None
                continue
        else:
            timing = synchronise(pairs, V, A, mode)
            conns = build_connections(pairs, timing, V, A)
        bad = out_of_bounds(conns, fitter.lower, fitter.upper)
        if not bad:
            break
        mask = np.zeros(pairs.dA.shape, bool)
        for k, j in bad:
            mask[k, j] = mask[k + 1, j] = True
        pairs = pairs.select(mask, fitter.stops)
    if timing is None:
        raise InfeasibleProblem("no synchronised jerk-limited connections were found")
    return pairs, timing, conns


def problem_dynamics(problem: Problem):
    """The robot's dynamics (Pinocchio), cached per robot and payload."""
    return _dynamics(problem.robot, problem.payload)


@lru_cache(maxsize=8)
def _dynamics(robot: str, payload: bool):
    from .dynamics import Dynamics
    from .robots import load_model

    return Dynamics(load_model(robot, payload))


def check_holdable(model, data, via, tau_lim, names):
    from .dynamics import check_holdable as _check

    return _check(model, data, via, tau_lim, names)


def plan(problem: Problem) -> Plan:
    """Plan ``problem``: OCQS, on request its refinement, the verification and the bounds.

    The planner works with limits lowered where the user's could not be represented by
    pieces between absolute break times (planner.resolution: only at extreme ratios such as
    A T / V of 1e8); the verification and the lower bound use the user's limits. When the
    plan comes out longer than the time those limits were set for, it is planned again."""
    if problem.refine and not refinement.available():  # the optional extra is checked by its own package
        raise InvalidProblem(refinement.MISSING, field="refine")
    try:
        t_start = time.perf_counter()
        inner = rounded_input(problem)
        lim = inner.limits
        scales = Scales.of(inner, stop_and_go_time(inner.via_points, lim.velocity, lim.acceleration, lim.jerk))
        work = inner if scales.identity else scales.problem(inner)
        return _judged(_plan_within_resolution(work, t_start), scales, problem, t_start)
    except PlannerError:
        raise
    except Exception as exc:  # a bug: named, logged and answered as an error of the planner
        log.exception("planning failed")
        raise InternalError(f"the planner failed on this request ({type(exc).__name__}: {exc}); this is a bug, "
                            f"please report it with the request") from exc


def _judged(inner: Plan, scales: Scales, problem: Problem, t_start: float) -> Plan:
    """The plan of the planner's own problem (planner.normalise: rounded input, scaled units)
    as a plan of the user's ``problem``: the trajectory and every time of the report mapped
    back, verified against the user's numbers, with the user's lower bounds."""
    tau = scales.time
    traj, rows, refined = inner.trajectory, inner.per_joint, inner.refine
    if not scales.identity:
        traj = scales.trajectory(traj)
        rows = [replace(r, assumed_time=r.assumed_time * tau, initial_time=r.initial_time * tau,
                        minimized_time=r.minimized_time * tau, compensated_time=r.compensated_time * tau)
                for r in rows]
        if refined is not None:
            refined = replace(refined, ocqs_time=refined.ocqs_time * tau, refined_time=refined.refined_time * tau,
                              gain=refined.gain * tau)
    lb = lower_bounds(problem)
    check = verify(traj, problem)
    ms = (time.perf_counter() - t_start) * 1e3
    return Plan(problem, traj, check, rows, float(lb.max()), lb, inner.intervals * tau, ms, inner.notes,
                dynamics=inner.dynamics, refine=refined)


def lower_bounds(problem: Problem) -> np.ndarray:
    """Per-joint lower bounds on the total time (planner.bounds): v+a in C1, jerk-aware in C2."""
    U = problem.limits
    if problem.continuity == "C2":  # jerk limited everywhere: the jerk-aware bound applies
        return vaj_lower_bound(problem.via_points, U.velocity, U.acceleration, U.jerk)
    return va_lower_bound(problem.via_points, U.velocity, U.acceleration)


def _plan_within_resolution(problem: Problem, t_start: float) -> Plan:
    lim = problem.limits
    R = np.ptp(problem.via_points, axis=0)
    T_for = 2.0 * stop_and_go_time(problem.via_points, lim.velocity, lim.acceleration, lim.jerk)
    used = None
    for _ in range(3):
        V2, A2, J2 = representable(lim.velocity, lim.acceleration, lim.jerk, R, T_for)
        if used is not None and all(np.array_equal(a, b) for a, b in zip(used, (V2, A2, J2))):
            break
        used = (V2, A2, J2)
        work = problem
        if not (np.array_equal(V2, lim.velocity) and np.array_equal(A2, lim.acceleration)
                and np.array_equal(J2, lim.jerk)):
            work = replace(problem, limits=replace(lim, velocity=V2, acceleration=A2, jerk=J2))
        result = _plan(problem, work, t_start)
        if result.total_time <= T_for:
            break
        T_for = 2.0 * result.total_time
    return result


def _plan(problem: Problem, work: Problem, t_start: float) -> Plan:
    """One planning run with the planner's limits of ``work``; the verification is left to
    :func:`_judged` (the plan is in the planner's units here)."""
    user = problem
    problem = work
    lim = problem.limits
    notes: list[str] = []
    V, A, J = lim.velocity, lim.acceleration, lim.jerk
    via, index, keep = _merge_repeated(problem.via_points)
    if len(via) < 2:
        raise InvalidProblem("all via-points are the same: there is no motion to plan", field="via_points")
    if problem.intervals is not None:
        intervals = problem.intervals[keep[1:]]
        assumed = float(problem.intervals.sum())
    else:
        intervals = assumed_intervals(via, V, A, J)
        assumed = float(intervals.sum())
    fitter = Fitter(via, intervals, V, A, J, lim.lower, lim.upper)
    s = problem.search
    # Unconstrained mode also tries the pairs the constrained search found: with the same
    # pairs the unconstrained total is never above the constrained one, so the better of
    # the two keeps unconstrained mode never slower than constrained mode.
    modes = [problem.mode] + (["constrained"] if problem.mode == "unconstrained" and s.enabled else [])
    best = None
    failure = None
    for search_mode in modes:
        try:
            pairs, stats = run_search(fitter, s.enabled, s.theta_div, s.tol, search_mode)
            if problem.continuity == "C2":
                first = run_search(fitter, False, s.theta_div, s.tol, search_mode)[0]
                flying = [flying_pairs(via, V, f) for f in FLYING]
                pairs = select_pairs_c2(fitter.stops, [pairs, first], V, A, J, problem.mode, extra=flying)
            pairs, timing, conns = _compensate(fitter, pairs, problem.mode, None, problem.continuity)
        except InfeasibleProblem as exc:
            # A kinematic problem is never refused: stopping at every via-point solves it
            # (below). With the dynamics an infeasible torque is the answer.
            if problem.dynamics:
                raise
            failure = exc
            continue
        if best is None or timing.total_time < best[2].total_time:
            best = (pairs, stats, timing, conns)
    if best is None:  # every construction failed: stop at every via-point
        z = np.zeros(problem.N)
        p_s, t_s, c_s = _compensate(fitter, fitter.stops, problem.mode, None, problem.continuity)
        best = (p_s, SearchStats(z.astype(int), z.astype(int), z, z), t_s, c_s)
        notes.append(f"stopped at every via-point: the OCQS construction failed ({failure})")
    elif problem.continuity == "C1" and s.enabled:
        # Stopping at every via-point is always a candidate of the search: the search changes one joint's
        # pair at a time, so joints tied as the slowest can hold each other back (two joints
        # moving 1 rad each: 3.79 s searched, 2.00 s stopping), and the answer is then never
        # worse than stop-and-go. (C2's pair selection starts from the stop pairs already.
        # Without the search the plan stays the report's construction: 22.86 s on its case,
        # where stopping everywhere would take 16.19 s.)
        p_s, t_s, c_s = _compensate(fitter, fitter.stops, problem.mode, None, problem.continuity)
        if t_s.total_time < best[2].total_time:
            best = (p_s, best[1], t_s, c_s)
    pairs, stats, timing, conns = best
    dyn_report = None
    if problem.dynamics:
        dyn = problem_dynamics(problem)
        check_holdable(dyn.model, dyn.data, problem.via_points, lim.torque, problem.joint_names)

        def rebuild(p, conn_scale):
            p, tm, cs = _compensate(fitter, p, problem.mode, conn_scale, problem.continuity)
            return p, tm, cs, _assemble(p, tm, cs, problem.joint_names)

        (pairs, timing, conns, traj), dyn_report = torque_scaling(dyn, lim.torque, problem.torque_rate, pairs,
                                                                  rebuild, problem.joint_names)
    else:
        traj = _assemble(pairs, timing, conns, problem.joint_names)
    traj.via_times = traj.via_times[:, index]  # repeated via-points share an instant
    lb_joint = lower_bounds(user)  # the user's limits (the planner's are never above them)
    refined = None
    if problem.refine:  # towards the optimum from OCQS's plan; the better verified plan is kept
        from .refine import refine_plan

        traj, refined = refine_plan(problem, via, keep, index, traj,
                                    problem_dynamics(problem) if problem.dynamics else None,
                                    lower_bound=float(lb_joint.max()))
    check = None  # judged in the user's units and numbers (_judged)
    rows = _table(stats, pairs, timing, assumed, problem.N)
    ms = (time.perf_counter() - t_start) * 1e3
    return Plan(user, traj, check, rows, float(lb_joint.max()), lb_joint, intervals, ms, notes, dynamics=dyn_report,
                refine=refined)


def _table(stats: SearchStats, pairs: PairSet, timing: Timing, assumed: float, N: int) -> list[JointReport]:
    vanished = (pairs.dA <= 0).sum(0) + (pairs.dB <= 0).sum(0)
    return [JointReport(assumed, float(stats.initial_total[j]), int(stats.phases[j]), int(stats.paths[j]),
                        float(stats.final_total[j]), float(timing.total_time), int(vanished[j]),
                        int(pairs.stop[:, j].sum())) for j in range(N)]
