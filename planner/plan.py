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

import copy
import logging
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np
from pydantic import Field
from pydantic.dataclasses import dataclass as pydantic_dataclass

from . import refine as refinement
from .checks.bounds import synchronised_lower_bound, va_lower_bound, va_lower_bound_moving, vaj_lower_bound
from .checks.verify import JUMP_RTOL, LIMIT_RTOL, Verification, verify
from .connections import Order, c1, c2
from .connections.table import ConnectionTable, Timing
from .dynamics.scaling import DynamicsReport, torque_scaling
from .errors import InfeasibleProblem, InternalError, InvalidProblem, PlannerError, UnholdablePose
from .ocqs.compensation import compensate
from .ocqs.layout import ClampedSpline, knot_positions, knot_times
from .ocqs.pairs import PairSet
from .ocqs.scaling import scale_factor
from .ocqs.search import Fitter, SearchStats, run_search
from .ocqs.selection import (
    C1_CONNECTIONS,
    C1_VELOCITY_SCALES,
    FLYING,
    SPLINE_EXTRAS,
    SPLINE_EXTRAS_C1,
    SPLINE_FACTORS_C1,
    SPLINE_SLOWDOWNS,
    flying_pairs,
    select_pairs,
    spline_candidates,
    state_pairs,
)
from .problem import Problem
from .refine import RefineReport, refine_plan
from .tolerances import excursion
from .trajectory import KIND_NAMES, Trajectory, assemble_kernel
from .units import Scales, representable, rounded_input, stop_and_go_time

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
    lower_bound_synchronised: float | None = None  # constrained mode: the joints share their via instants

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
    steps of planner.trajectory's compiled kernel, over all joints)."""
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


def _spline_starts(fitter: Fitter, searched: PairSet, problem: Problem, order, slowdowns, mode: str) -> list:
    """(total, pairs) of the spline states along the C1 timing of the searched pairs times each
    slowdown, each timed whole with ``order``'s connections, fastest first ([] when the C1
    timing has none). See docs/ALGORITHM.md, "Spline states"."""
    V, A, J = fitter.vlim, fitter.alim, fitter.jlim
    try:
        c1_times = c1.synchronise(searched, V, A, J, mode).via_times
    except InfeasibleProblem:
        return []
    ends = tuple(np.zeros(problem.N) if st is None or st[0] is None else np.asarray(st[0], float)
                 for st in (fitter.start, fitter.end))

    def total_of(p: PairSet) -> float:  # C2: ranked by the minimum durations alone (half the cost)
        if order is c2:
            return c2.shortest_total(p, V, A, J, mode)
        if mode == "constrained":  # the same total, by the search's compiled kernel
            return c1.constrained_total(p, V, A)
        return c1.synchronise(p, V, A, J, mode).total_time

    return spline_candidates(fitter.via, c1_times, V, A, J if order is c2 else np.inf, total_of, ends,
                             (fitter.moving, fitter.stops), slowdowns)


def _choose_pairs_c1(fitter: Fitter, searched: PairSet, problem: Problem, search_mode: str,
                     compensated: list) -> PairSet:
    """C1: the pairs chosen again (planner.ocqs.selection, with the acceleration-limited
    connections) from the fastest spline states along the searched pairs' timing, among the
    other spline states, those velocities scaled, the stop pairs and the searched pairs; kept
    only when that makes a faster plan than the searched pairs, both compensated as the plan
    will be (docs/ALGORITHM.md, "Spline states"). The pairs returned have the boundary
    states in place, and their compensation in ``search_mode`` is appended to
    ``compensated`` as (mode, pairs, result), so that it is not computed again."""
    if not (problem.search.enabled and problem.search.spline_states):  # the report's construction
        return searched
    V, A, J = fitter.vlim, fitter.alim, fitter.jlim
    states = [p for t, p in _spline_starts(fitter, searched, problem, c1, SPLINE_FACTORS_C1, search_mode) if np.isfinite(t)]
    if not states:
        return searched
    best = states[0]
    scaled = [state_pairs(fitter.via, np.clip(best.v_start * f, -(1 - 1e-3) * V, (1 - 1e-3) * V),
                          np.zeros_like(best.v_start)) for f in C1_VELOCITY_SCALES]
    chosen = select_pairs(best, [searched], V, A, J, search_mode,
                          extra=states[1:1 + SPLINE_EXTRAS_C1] + [fitter.stops] + scaled, connections=C1_CONNECTIONS)
    fastest, fastest_time, done = searched, np.inf, None
    for pairs in (searched, chosen):
        pairs = pairs.select(fitter.moving, fitter.stops)
        try:
            result = compensate(c1, fitter, pairs, search_mode)
        except InfeasibleProblem:
            continue
        if result[1].total_time < fastest_time:
            fastest, fastest_time, done = pairs, result[1].total_time, result
    if done is not None:
        compensated.append((search_mode, fastest, done))
    return fastest


def _choose_pairs_c2(fitter: Fitter, searched: PairSet, problem: Problem, search_mode: str,
                     compensated: list) -> PairSet:
    """C2: the pairs chosen again with jerk-limited connections in mind (planner.ocqs.selection)
    among the searched ones, the first fit's, the stop pairs, flying pairs and the states of
    splines along the C1 timing of the searched pairs, starting from the fastest of the
    spline states and the stop pairs (docs/ALGORITHM.md, "Spline states")."""
    s = problem.search
    V, A, J = fitter.vlim, fitter.alim, fitter.jlim
    first = run_search(fitter, False, s.theta_div, s.tol, search_mode)[0]
    extra = [flying_pairs(fitter.via, V, f) for f in FLYING]
    start = fitter.stops
    splines = _spline_starts(fitter, searched, problem, c2, SPLINE_SLOWDOWNS, search_mode) if s.spline_states else []
    if splines:
        try:
            stopping = c2.shortest_total(start, V, A, J, search_mode)
        except InfeasibleProblem:
            stopping = np.inf
        if splines[0][0] < stopping:
            extra.append(start)
            start, splines = splines[0][1], splines[1:]
        extra += [p for t, p in splines[:SPLINE_EXTRAS] if np.isfinite(t)]
    return select_pairs(start, [searched, first], V, A, J, search_mode, extra=extra)


def _bound_c1(problem: Problem) -> np.ndarray:
    lim = problem.limits
    return va_lower_bound(problem.via_points, lim.velocity, lim.acceleration)


def _bound_c2(problem: Problem) -> np.ndarray:
    lim = problem.limits
    return vaj_lower_bound(problem.via_points, lim.velocity, lim.acceleration, lim.jerk)


@dataclass(frozen=True)
class Continuity:
    """Everything the pipeline does differently in C1 and C2, chosen once per plan."""

    connections: Order  # planner.connections.c1 or .c2
    choose_pairs: object  # (fitter, searched pairs, problem, search mode, compensated) -> pairs, or None
    stopping_is_a_candidate: bool  # C1: stop-and-go against the searched plan (C2's choice starts from it)
    bound: object  # problem -> per-joint lower bounds (planner.checks.bounds)


CONTINUITY = {
    "C1": Continuity(c1, _choose_pairs_c1, True, _bound_c1),
    "C2": Continuity(c2, _choose_pairs_c2, False, _bound_c2),
}


def problem_dynamics(problem: Problem):
    """The robot's dynamics (Pinocchio), cached per robot and payload."""
    return _dynamics(problem.robot, problem.payload)


@lru_cache(maxsize=8)
def _dynamics(robot: str, payload: bool):
    from .dynamics.torque import Dynamics  # Pinocchio, only when the dynamics are asked for
    from .robots import load_model

    return Dynamics(load_model(robot, payload))


def plan(problem: Problem) -> Plan:
    """Plan ``problem``: OCQS, on request its refinement, the verification and the bounds.

    The planner works with limits lowered where the user's could not be represented by
    pieces between absolute break times (planner.units: only at extreme ratios such as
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
        result = _judged(_plan_within_resolution(work, t_start), scales, problem, t_start)
        if not result.verification.ok and problem.search.enabled and problem.search.spline_states:
            # the spline states go beyond the report: a plan of theirs that the verifier
            # refuses gives way to the report's construction (docs/ALGORITHM.md, "Spline
            # states"; found: an hour-long C2 connection from a spline state that missed its
            # end by 1.2e-8 of the joint's range)
            plain = plan(replace(problem, search=replace(problem.search, spline_states=False)))
            if plain.verification.ok:
                plain.notes.append("planned with the report's construction: the plan from the spline states did "
                                   f"not pass the verifier ({'; '.join(result.verification.violations[:2])})")
                return plain
        if not result.verification.ok and problem.intervals is not None:
            # intervals given that lay the spline out over a plan beyond what pieces at absolute
            # times resolve (found: intervals from 3e-6 to 2e5 s, a plan of 1.2e8 s whose junction
            # missed by 1.07e-9 of the range): the planner's own intervals
            own = plan(replace(problem, intervals=None))
            if own.verification.ok:
                own.notes.append("planned with the planner's own intervals: the plan from the intervals given did "
                                 f"not pass the verifier ({'; '.join(result.verification.violations[:2])})")
                return own
        return result
    except InfeasibleProblem as exc:
        # a moving boundary state with no connection to the rest (it cannot brake, or keep
        # its velocity limit, or stay within the bounds): the state is what is refused
        last = len(_merge_repeated(problem.via_points)[0]) - 2
        if problem.moving_ends and exc.via_point in (0, last) and not isinstance(exc, UnholdablePose):
            end = "start" if exc.via_point == 0 and np.any(problem.start_velocity) | np.any(
                problem.start_acceleration) else "end"
            raise InvalidProblem(f"no plan leaves this state within the limits: {exc}", field=f"{end}_state") from None
        raise
    except PlannerError:
        raise
    except Exception as exc:  # a bug: named, logged and answered as an error of the planner
        log.exception("planning failed")
        raise InternalError(f"the planner failed on this request ({type(exc).__name__}: {exc}); this is a bug, "
                            f"please report it with the request") from exc


def _judged(inner: Plan, scales: Scales, problem: Problem, t_start: float) -> Plan:
    """The plan of the planner's own problem (planner.units: rounded input, scaled units)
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
    lb, sync, best = bounds_of(problem)
    check = verify(traj, problem)
    ms = (time.perf_counter() - t_start) * 1e3
    return Plan(problem, traj, check, rows, best, lb, inner.intervals * tau, ms, inner.notes,
                dynamics=inner.dynamics, refine=refined, lower_bound_synchronised=sync)


def lower_bounds(problem: Problem) -> np.ndarray:
    """Per-joint lower bounds on the total time (planner.checks.bounds): v+a in C1,
    jerk-aware in C2."""
    return CONTINUITY[problem.continuity].bound(problem)


def bounds_of(problem: Problem) -> tuple[np.ndarray, float | None, float]:
    """The per-joint bounds, the synchronised bound (constrained mode: every joint passes
    via-point i at one instant; None in unconstrained mode) and the best of them. A plan asks
    twice for its problem's (for the refinement and for the report): the last few are kept."""
    lim = problem.limits
    key = tuple(np.ascontiguousarray(x, float).tobytes() if x is not None else None for x in (
        problem.via_points, lim.velocity, lim.acceleration, lim.jerk, problem.start_velocity,
        problem.start_acceleration, problem.end_velocity, problem.end_acceleration)) + (
        problem.via_points.shape, problem.mode, problem.continuity, problem.moving_ends)
    hit = _BOUNDS_SEEN.get(key)
    if hit is None:
        hit = _bounds(problem)
        _BOUNDS_SEEN[key] = hit
        while len(_BOUNDS_SEEN) > 8:
            _BOUNDS_SEEN.pop(next(iter(_BOUNDS_SEEN)), None)
    per_joint, sync, best = hit
    return per_joint.copy(), sync, best


_BOUNDS_SEEN: dict = {}


def _bounds(problem: Problem) -> tuple[np.ndarray, float | None, float]:
    lim = problem.limits
    jerk = lim.jerk if problem.continuity == "C2" else None
    start = end = None
    if problem.moving_ends:
        # from and to a moving state: the v+a bound with the boundary velocities (valid in C2
        # too, whose plans keep the same V and A); the synchronised bound takes the states
        per_joint = va_lower_bound_moving(problem.via_points, lim.velocity, lim.acceleration,
                                          problem.start_velocity, problem.end_velocity, excursion(problem))
        zero = np.zeros(problem.N)
        state = lambda x: zero if x is None else np.asarray(x, float)  # noqa: E731
        start = (state(problem.start_velocity), state(problem.start_acceleration))
        end = (state(problem.end_velocity), state(problem.end_acceleration))
    else:
        per_joint = lower_bounds(problem)
    sync = None
    if problem.mode == "constrained":
        # on the via-points with repeats merged: every plan of the problem is one of the merged
        # problem (it passes a repeat where it passes its predecessor or later), so that bound is
        # valid here too; the windows' junctions assume a stretch between distinct rows (found by
        # hypothesis: a repeated via-point bounded 3.93 s against a verified 3.59 s plan)
        via = _merge_repeated(problem.via_points)[0]
        sync = synchronised_lower_bound(via, lim.velocity, lim.acceleration, jlim=jerk,
                                        start=start, end=end, excursion=excursion(problem) if start else None)
    return per_joint, sync, max(float(per_joint.max()), sync or 0.0)


def _plan_within_resolution(problem: Problem, t_start: float) -> Plan:
    lim = problem.limits
    # the range a joint's plan spans: its via-points' and, from or to a moving state, how far
    # that state carries it (a joint moving 5e-7 rad between its via-points from 0.75 rad/s
    # was limited to 0.018 rad/s as if it spanned 5e-7 rad, and its own start refused)
    ex = excursion(problem)
    R = np.ptp(problem.via_points, axis=0) + (0.0 if ex is None else ex)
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
    V, A, J = lim.velocity, lim.acceleration, lim.jerk
    via, index, keep = _merge_repeated(problem.via_points)
    if len(via) < 2:
        raise InvalidProblem("all via-points are the same: there is no motion to plan", field="via_points")
    limits = (V, A, J)
    built = _construct(problem, via, keep, index, limits, [], judge=user)
    lb_joint, lb_sync, lb = bounds_of(user)  # the user's limits (the planner's are never above them)
    lowering = problem.dynamics and problem.dynamics_method == "joint" and built.dynamics.iterations > 0

    def refined_from(b: _Built):  # towards the optimum from OCQS's plan; the better verified plan is kept
        return refine_plan(problem, via, keep, index, b.traj, problem_dynamics(problem) if problem.dynamics else None,
                           lower_bound=lb, started=t_start)

    built.traj.via_times = built.traj.via_times[:, index]  # repeated via-points share an instant
    unscaled = built.unscaled
    traj, refined = built.traj, None
    if problem.refine:
        traj, refined = refined_from(built)
    # The lowered constructions (method "joint"): with the refinement only when it did not
    # improve on the plan it started from (its torque is in its own program: a faster OCQS
    # start rarely changes its answer, and costs as much again).
    if lowering and (refined is None or refined.kept != "refined"):
        lowered = _lowered_candidates(problem, via, keep, index, limits, built, judge=user)
        if lowered is not built:
            built = lowered
            built.traj.via_times = built.traj.via_times[:, index]
            traj, refined = (built.traj, None) if not problem.refine else refined_from(built)
    # The retiming of the kept plan's path and of the unscaled plan's (method "joint", C1):
    # kept when faster and verified, under the same rule for the refinement.
    if lowering and problem.continuity == "C1" and (refined is None or refined.kept != "refined"):
        retimed = _retimed_candidates(problem, index, built, unscaled, judge=user)
        if retimed is not built:
            built = retimed
            traj, refined = (built.traj, None) if not problem.refine else refined_from(built)
    pairs, stats, timing, dyn_report = built.pairs, built.stats, built.timing, built.dynamics
    intervals, assumed, notes = built.intervals, built.assumed, built.notes
    check = None  # judged in the user's units and numbers (_judged)
    rows = _table(stats, pairs, timing, assumed, problem.N)
    ms = (time.perf_counter() - t_start) * 1e3
    return Plan(user, traj, check, rows, lb, lb_joint, intervals, ms, notes, dynamics=dyn_report,
                refine=refined)


@dataclass
class _Built:
    """One OCQS construction under given limits, with its dynamic scaling when asked for."""

    pairs: PairSet
    stats: SearchStats
    timing: Timing
    conns: object
    traj: Trajectory
    dynamics: DynamicsReport | None
    intervals: np.ndarray
    assumed: float
    notes: list[str]
    verified: bool = False  # ``traj`` passed the verifier already (in the dynamic scaling's choice)
    unscaled: Trajectory | None = None  # with the dynamics: the plan before its dynamic scaling


def _construct(problem: Problem, via: np.ndarray, keep, index, limits, notes: list[str],
               judge: Problem, lowered: bool = False) -> _Built:
    """Sections III.1-III.6 (and III.7 with the dynamics) under the velocity, acceleration and
    jerk limits ``limits``: the joints' own, or ``lowered`` ones (:func:`_lowered_candidates`,
    whose III.7 is the per-joint rule's alone). The candidates of III.7 are judged against
    ``judge`` (the user's problem; the planner's limits of ``problem`` are never above its
    own, and lowered ones are no reason to refuse a plan within the user's: found, a UR5 joint
    moving by a few ulps, its velocity limit lowered to 1.7e-10 rad/s and its rounding judged
    by it, left no candidate of the per-joint method where the report's method planned)."""
    lim = problem.limits
    cont = CONTINUITY[problem.continuity]
    V, A, J = limits
    notes = list(notes)
    if problem.intervals is not None:
        intervals = problem.intervals[keep[1:]]
        assumed = float(problem.intervals.sum())
    else:
        intervals = assumed_intervals(via, V, A, J)
        assumed = float(intervals.sum())
    fitter = Fitter(via, intervals, V, A, J, lim.lower, lim.upper, start=(problem.start_velocity,
                    problem.start_acceleration), end=(problem.end_velocity, problem.end_acceleration))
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
            compensated = []  # (mode, pairs, compensation) the choice of pairs computed already
            if cont.choose_pairs is not None:
                pairs = cont.choose_pairs(fitter, pairs, problem, search_mode, compensated)
            done = [r for mode, p, r in compensated if p is pairs and mode == problem.mode]
            if done:
                pairs, timing, conns = done[0]
            else:
                if fitter.moving.any():  # the boundary states stay the first and last pairs
                    pairs = pairs.select(fitter.moving, fitter.stops)
                pairs, timing, conns = compensate(cont.connections, fitter, pairs, problem.mode)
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
        p_s, t_s, c_s = compensate(cont.connections, fitter, fitter.stops, problem.mode)
        best = (p_s, SearchStats(z.astype(int), z.astype(int), z, z), t_s, c_s)
        notes.append(f"stopped at every via-point: the OCQS construction failed ({failure})")
    elif cont.stopping_is_a_candidate and s.enabled:
        # Stopping at every via-point is always a candidate of the search: the search changes one joint's
        # pair at a time, so joints tied as the slowest can hold each other back (two joints
        # moving 1 rad each: 3.79 s searched, 2.00 s stopping), and the answer is then never
        # worse than stop-and-go. (C2's pair selection starts from the stop pairs already.
        # Without the search the plan stays the report's construction: 22.86 s on its case,
        # where stopping everywhere would take 16.19 s.)
        p_s, t_s, c_s = compensate(cont.connections, fitter, fitter.stops, problem.mode)
        if t_s.total_time < best[2].total_time:
            best = (p_s, best[1], t_s, c_s)
    pairs, stats, timing, conns = best
    dyn_report = None
    if problem.dynamics:
        from .dynamics.torque import check_boundary_torque, check_holdable

        dyn = problem_dynamics(problem)
        # the via-point poses the arm takes: every one in constrained mode; in unconstrained
        # mode the first and the last only (its joints pass their other via values at their
        # own instants, and the torque check at every sample judges the poses it does take)
        n_via = len(problem.via_points)
        check_holdable(dyn.model, dyn.data, problem.via_points, lim.torque, problem.joint_names,
                       rows=None if problem.mode == "constrained" else sorted({0, n_via - 1}))
        for which, v, a, row in (("start", problem.start_velocity, problem.start_acceleration, 0),
                                 ("end", problem.end_velocity, problem.end_acceleration, -1)):
            if np.any(v) or np.any(a):  # a moving boundary state: its own torque is the caller's
                z = np.zeros(problem.N)
                check_boundary_torque(dyn.model, dyn.data, problem.via_points[row], z if v is None else v,
                                      z if a is None else a, lim.torque, which, problem.joint_names)

        def rebuild(p, conn_limits):  # the connections' limits (n-1, N) each, as III.7 lowered them
            f = copy.copy(fitter)
            f.vlim, f.alim, f.jlim = conn_limits
            p, tm, cs = compensate(cont.connections, f, p, problem.mode)
            return p, tm, cs, _assemble(p, tm, cs, problem.joint_names)

        unscaled = _assemble(pairs, timing, conns, problem.joint_names)
        passed = []  # the plans the verifier passed

        def valid(traj):
            ok = _valid(traj, index, judge)
            if ok:
                passed.append(traj)
            return ok

        (pairs, timing, conns, traj), dyn_report = torque_scaling(
            dyn, lim.torque, problem.torque_rate, pairs, rebuild, problem.joint_names,
            (fitter.vlim, fitter.alim, fitter.jlim), problem.dynamics_method, valid, others=not lowered)
        verified = any(t is traj for t in passed)
    else:
        traj = unscaled = _assemble(pairs, timing, conns, problem.joint_names)
        verified = False
    return _Built(pairs, stats, timing, conns, traj, dyn_report, intervals, assumed, notes, verified, unscaled)


# Method "joint": the construction again under lowered acceleration (and jerk) limits of the
# joints whose torque the unscaled plan exceeds, A_j / K_j^e (J_j / K_j^(3e/2)) for these e
# (docs/ALGORITHM.md, "Dynamics (III.7)": lowered limits).
LOWERED_EXPONENTS = (2.0, 1.0)
# Each lowered construction costs about what the first one and its rounds cost, which grows
# with the torque samples: above this many (the unscaled plan's duration times the torque
# rate) they are not built, and a note says so (a 100-via-point walk at 2 N m, 166,000
# samples, took 6.6 s without them and 13.6 s with both; the service's budget is 30 s). A
# count, not a clock: the same request gets the same plan on any machine.
LOWERED_MAX_SAMPLES = 60_000


def _lowered_candidates(problem: Problem, via: np.ndarray, keep, index, limits, built: _Built,
                        judge: Problem) -> _Built:
    """The fastest verified of ``built`` and the constructions under lowered limits, each
    with its own dynamic scaling (none above LOWERED_MAX_SAMPLES); the report names them all
    (``candidates``)."""
    V, A, J = limits
    rep = built.dynamics
    K = np.maximum(np.asarray(rep.joint_scales, float), 1.0)
    if not (K > 1.0).any():
        return built
    samples = rep.unscaled_time * problem.torque_rate
    if samples > LOWERED_MAX_SAMPLES:
        built.notes = built.notes + [f"dynamics: no construction under lowered limits: the unscaled plan has "
                                     f"{samples:,.0f} torque samples, more than {LOWERED_MAX_SAMPLES:,}"]
        return built
    best = built
    times = dict(rep.candidates)
    # never below the boundary states' accelerations (a moving start or end keeps its own)
    ends = [np.abs(np.asarray(a, float)) / A for a in (problem.start_acceleration, problem.end_acceleration)
            if a is not None]
    floor = np.minimum(np.max(ends, axis=0), 1.0) if ends else 0.0
    for e in LOWERED_EXPONENTS:
        f = np.maximum(K ** -e, floor)
        name = f"lowered {e:g}"
        try:
            cand = _construct(problem, via, keep, index, (V, A * f, J * f ** 1.5), built.notes, judge=judge,
                              lowered=True)
        except InfeasibleProblem:  # a gravity the lowered plan's path cannot hold: the others remain
            continue
        times[name] = cand.traj.total_time
        if cand.traj.total_time < best.traj.total_time and (cand.verified or _valid(cand.traj, index, judge)):
            cand.dynamics.lowered_acceleration = f.tolist()
            best = cand
    best.dynamics.candidates = times
    best.dynamics.unscaled_time = rep.unscaled_time  # the joints' own limits' plan, as without them
    best.dynamics.global_scale, best.dynamics.global_time = rep.global_scale, rep.global_time
    best.dynamics.joint_scales = rep.joint_scales
    return best


def _retimed_candidates(problem: Problem, index, built: _Built, unscaled: Trajectory | None,
                        judge: Problem) -> _Built:
    """``built`` or, when faster and verified, the retiming of its path or of the unscaled
    plan's (planner.dynamics.retiming; C1 only: the retimed acceleration jumps at its grid
    points). The report names both (``candidates``: "retimed", "retimed unscaled")."""
    from .dynamics import retiming

    dyn = problem_dynamics(problem)
    rep = replace(built.dynamics, candidates=dict(built.dynamics.candidates))
    best, best_time, margin, name = None, built.traj.total_time, None, None
    paths = [("retimed", built.traj)]
    if unscaled is not None:
        paths.append(("retimed unscaled", replace(unscaled, via_times=np.asarray(unscaled.via_times)[:, index])))
    checks = {}  # the verifier's word on each plan it was asked about (its torque ratios)

    def valid(t):
        checks[id(t)] = check = verify(t, judge)
        return check.ok

    for label, path in paths:
        found = retiming.retimed(path, problem, dyn, valid, (LIMIT_RTOL, JUMP_RTOL))
        if found is None:
            continue
        rep.candidates[label] = found[0].total_time
        if found[0].total_time < best_time:
            best, best_time, margin, name = found[0], found[0].total_time, found[1], label
            ratios = list(checks[id(best)].max_ratio.torque)
    if best is None:
        built.dynamics = rep
        return built
    rep.kept, rep.final_time, rep.retiming_margin, rep.max_ratio = name, best.total_time, margin, ratios
    return replace(built, traj=best, dynamics=rep, verified=True)


def _valid(traj: Trajectory, index, problem: Problem) -> bool:
    """The verifier on a candidate plan, with the repeated via-points."""
    return verify(replace(traj, via_times=traj.via_times[:, index]), problem).ok


def _table(stats: SearchStats, pairs: PairSet, timing: Timing, assumed: float, N: int) -> list[JointReport]:
    vanished = (pairs.dA <= 0).sum(0) + (pairs.dB <= 0).sum(0)
    return [JointReport(assumed, float(stats.initial_total[j]), int(stats.phases[j]), int(stats.paths[j]),
                        float(stats.final_total[j]), float(timing.total_time), int(vanished[j]),
                        int(pairs.stop[:, j].sum())) for j in range(N)]
