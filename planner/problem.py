"""The planning problem in internal units (radians, seconds, SI), validated.

Eqs. (1)-(8) of the report: n via-points for N joints, optional intervals h_i, limits on
position, velocity, acceleration and jerk (torque with the dynamics). Construction checks
every field and raises :class:`planner.errors.InvalidProblem` naming it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import InvalidProblem
from .tolerances import POS_RTOL

MODES = ("constrained", "unconstrained")
TINY_MOVE = 1e-290  # a move between via-points below this (near the subnormal range) is refused
CONTINUITIES = ("C1", "C2")
DYNAMICS_METHODS = ("joint", "report")  # planner.dynamics.scaling.METHODS
TINY_STATE = 1e-100  # a boundary velocity or acceleration below this fraction of its limit is refused
RAMP_RESOLUTION = 1e-12  # of the plan's time: a state reached in less is below what break times resolve


def _vector(value, name: str, N: int, positive: bool = False, allow_inf: bool = False) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidProblem("must be a list of numbers", field=name) from None
    if arr.ndim == 0:
        arr = np.full(N, float(arr))
    if arr.shape != (N,):
        raise InvalidProblem(f"must have {N} values (one per joint), got shape {list(arr.shape)}", field=name)
    bad = np.isnan(arr) if allow_inf else ~np.isfinite(arr)
    if bad.any():
        raise InvalidProblem(f"value {int(np.flatnonzero(bad)[0])} is not a finite number", field=name)
    if positive and (arr <= 0).any():
        raise InvalidProblem(f"value {int(np.flatnonzero(arr <= 0)[0])} must be positive", field=name)
    return arr


@dataclass
class Limits:
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    torque: np.ndarray | None = None


@dataclass
class SearchOptions:
    enabled: bool = True
    theta_div: float | np.ndarray = float(np.deg2rad(10.0))  # report, section III.6 (or one per joint)
    tol: float = 0.01  # s, Table 3
    # beyond the report: the states of splines along the search's timing are candidates of the
    # plan too (docs/ALGORITHM.md, "Spline states"); False keeps the report's construction alone
    spline_states: bool = True


@dataclass
class Problem:
    via_points: np.ndarray  # (n, N), rad
    limits: Limits
    intervals: np.ndarray | None = None  # (n-1,), s
    mode: str = "constrained"
    continuity: str = "C1"
    search: SearchOptions = field(default_factory=SearchOptions)
    joint_names: list[str] | None = None
    robot: str | None = None  # a registered robot; needed for the dynamics
    dynamics: bool = False  # torque check and dynamic scaling (section III.7)
    dynamics_method: str = "joint"  # III.7: "joint" (planner.dynamics.scaling) or "report" (as printed)
    payload: bool = False  # the report's "6 (loaded)" link data
    torque_rate: float = 1000.0  # Hz at which the torque is computed and checked
    refine: bool = False  # improve OCQS's plan towards the optimum (planner.refine)
    # The state at the first and the last via-point (N,) each, rad/s and rad/s^2; None: at
    # rest. In C1 the accelerations are not honoured (the acceleration may jump where pieces
    # meet, at t = 0 and T too): only the velocities are.
    start_velocity: np.ndarray | None = None
    start_acceleration: np.ndarray | None = None
    end_velocity: np.ndarray | None = None
    end_acceleration: np.ndarray | None = None

    def __post_init__(self):
        try:
            via = np.asarray(self.via_points, dtype=float)
        except (TypeError, ValueError):
            raise InvalidProblem("must be a rectangular table of numbers", field="via_points") from None
        if via.ndim != 2 or via.shape[0] < 2 or via.shape[1] < 1:
            raise InvalidProblem("needs at least 2 rows of at least 1 joint value", field="via_points")
        if not np.isfinite(via).all():
            i, j = np.argwhere(~np.isfinite(via))[0]
            raise InvalidProblem(f"row {i}, joint {j} is not a finite number", field="via_points")
        n, N = via.shape
        moves = np.abs(np.diff(via, axis=0))
        tiny = (moves > 0) & (moves < TINY_MOVE)
        if tiny.any():
            i, j = (int(x) for x in np.argwhere(tiny)[0])
            raise InvalidProblem(f"joint {j} moves by {moves[i, j]:.3g} between rows {i} and {i + 1}: a move below "
                                 f"{TINY_MOVE:g} cannot be planned in floating point (its arithmetic underflows); "
                                 f"make it 0 or larger", field="via_points")
        self.via_points = via
        lim = self.limits
        lim.velocity = _vector(lim.velocity, "limits.velocity", N, positive=True)
        lim.acceleration = _vector(lim.acceleration, "limits.acceleration", N, positive=True)
        lim.jerk = _vector(lim.jerk, "limits.jerk", N, positive=True)
        lim.lower = _vector(lim.lower, "limits.position.lower", N, allow_inf=True)
        lim.upper = _vector(lim.upper, "limits.position.upper", N, allow_inf=True)
        if (lim.lower >= lim.upper).any():
            j = int(np.flatnonzero(lim.lower >= lim.upper)[0])
            raise InvalidProblem(f"joint {j}: lower bound must be below the upper bound", field="limits.position")
        if lim.torque is not None:
            lim.torque = _vector(lim.torque, "limits.torque", N, positive=True)
        out = (via < lim.lower) | (via > lim.upper)
        if out.any():
            i, j = np.argwhere(out)[0]
            raise InvalidProblem(f"row {i}, joint {j} lies outside the position bounds", field="via_points")
        if self.intervals is not None:
            h = np.asarray(self.intervals, dtype=float)
            if h.shape != (n - 1,):
                raise InvalidProblem(f"must have n-1 = {n - 1} values", field="intervals")
            if not (np.isfinite(h).all() and (h > 0).all()):
                raise InvalidProblem("every interval must be a positive finite number of seconds", field="intervals")
            self.intervals = h
        if self.mode not in MODES:
            raise InvalidProblem(f"must be one of {', '.join(MODES)}", field="mode")
        if self.continuity not in CONTINUITIES:
            raise InvalidProblem(f"must be one of {', '.join(CONTINUITIES)}", field="continuity")
        if self.dynamics_method not in DYNAMICS_METHODS:
            raise InvalidProblem(f"must be one of {', '.join(DYNAMICS_METHODS)}", field="dynamics_method")
        s = self.search
        try:
            theta_div, tol = np.asarray(s.theta_div, dtype=float), np.asarray(s.tol, dtype=float)
        except (TypeError, ValueError):
            raise InvalidProblem("must be numbers", field="search") from None
        if theta_div.shape not in ((), (N,)):
            raise InvalidProblem(f"must be one number, or one per joint ({N})", field="search.theta_div")
        if not (np.all(np.isfinite(theta_div)) and np.all(theta_div > 0)):
            raise InvalidProblem("must be positive", field="search.theta_div")
        if tol.shape != ():
            raise InvalidProblem("must be one number", field="search.tol")
        if not (np.isfinite(tol) and tol > 0):
            raise InvalidProblem("must be positive", field="search.tol")
        if not isinstance(s.spline_states, (bool, np.bool_)):
            raise InvalidProblem("must be true or false", field="search.spline_states")
        if self.dynamics:
            if self.robot is None:
                raise InvalidProblem("the dynamics need a robot model", field="robot")
            if lim.torque is None:
                raise InvalidProblem("the dynamics need torque limits", field="limits.torque")
            if not (np.isfinite(self.torque_rate) and self.torque_rate > 0):
                raise InvalidProblem("must be positive", field="torque_rate")
        self._boundary_states(N)
        if self.joint_names is None:
            self.joint_names = [f"joint{j + 1}" for j in range(N)]
        elif len(self.joint_names) != N:
            raise InvalidProblem(f"must name {N} joints", field="joint_names")

    def _resolvable(self, x: np.ndarray, kind: str, field: str) -> None:
        """Refuse a boundary state no plan can honour: reaching it takes a ramp (v / A, or
        a / J) shorter than RAMP_RESOLUTION of the plan's time scale, which break times
        cannot represent, while the distance it carries (v^2 / 2A, |a|^3 / J^2) is not
        negligible against the joint's range (found by hypothesis: a joint holding still,
        ending at v = 1.5e-36 with A = 3, dipped 9.5e-74 back and could not come again)."""
        lim = self.limits
        via = np.asarray(self.via_points, float)
        R = np.ptp(via, axis=0)
        T = float(np.max(np.abs(np.diff(via, axis=0)).sum(axis=0) / lim.velocity))  # at least this long
        if not T > 0.0:
            return
        if kind == "velocity":
            ramp, carried = np.abs(x) / lim.acceleration, x * x / (2.0 * lim.acceleration)
        else:
            ramp, carried = np.abs(x) / lim.jerk, np.abs(x) ** 3 / lim.jerk ** 2
        bad = np.flatnonzero((x != 0) & (ramp < RAMP_RESOLUTION * T) & (carried > 0.1 * POS_RTOL * R))
        if len(bad):
            j = int(bad[0])
            raise InvalidProblem(f"joint {j}: {x[j]:.3g} is too small for a plan to honour: reaching it takes "
                                 f"{ramp[j]:.3g} s, below {RAMP_RESOLUTION:g} of the plan's {T:.3g} s (its time "
                                 f"resolution), and it carries the joint {carried[j]:.3g} against a range of "
                                 f"{R[j]:.3g}; make it 0", field=field)

    def _boundary_states(self, N: int) -> None:
        """The start and end states: finite, within V and A, in C2 able to keep |v| <= V under
        J (an acceleration pushing the velocity outward is brought to zero at the jerk limit
        first), and able to stop before a position bound (C1's braking distance v^2 / 2A,
        which no plan can beat)."""
        lim = self.limits
        for end in ("start", "end"):
            for kind, L in (("velocity", lim.velocity), ("acceleration", lim.acceleration)):
                name = f"{end}_{kind}"
                x = getattr(self, name)
                x = np.zeros(N) if x is None else _vector(x, f"{end}_state.{kind}", N)
                tiny = np.flatnonzero((x != 0) & (np.abs(x) < TINY_STATE * L))
                if len(tiny):
                    j = int(tiny[0])
                    raise InvalidProblem(f"joint {j}: {x[j]:.3g} is below {TINY_STATE:g} of the joint's {kind} limit: "
                                         f"no plan can resolve it (the distance it carries underflows); make it 0",
                                         field=f"{end}_state.{kind}")
                self._resolvable(x, kind, f"{end}_state.{kind}")
                over = np.flatnonzero(np.abs(x) > L * (1.0 + 1e-9))
                if len(over):
                    j = int(over[0])
                    raise InvalidProblem(f"joint {j}: |{x[j]:.6g}| is above the joint's {kind} limit {L[j]:.6g}",
                                         field=f"{end}_state.{kind}")
                setattr(self, name, np.clip(x, -L, L))  # a state on its limit stays on the planner's (rounded) one
        via = self.via_points
        for end, v, a, p, sgn in (("start", self.start_velocity, self.start_acceleration, via[0], 1.0),
                                  ("end", self.end_velocity, self.end_acceleration, via[-1], -1.0)):
            if self.continuity == "C2":
                # the velocity the acceleration carries it to before it is zero (time-reversed at the end)
                peak = v + sgn * a * np.abs(a) / (2.0 * lim.jerk)
                over = np.flatnonzero(np.abs(peak) > lim.velocity * (1.0 + 1e-9))
                if len(over):
                    j = int(over[0])
                    raise InvalidProblem(f"joint {j}: with acceleration {a[j]:.6g} the velocity {v[j]:.6g} passes the "
                                         f"limit {lim.velocity[j]:.6g} under the jerk limit (it reaches "
                                         f"{peak[j]:.6g})", field=f"{end}_state.acceleration")
            stop = p + sgn * v * np.abs(v) / (2.0 * lim.acceleration)
            out = np.flatnonzero((stop < lim.lower) | (stop > lim.upper))
            if len(out):
                j = int(out[0])
                what = "cannot stop before" if end == "start" else "cannot come from inside"
                raise InvalidProblem(f"joint {j}: at velocity {v[j]:.6g} it {what} a position bound under its "
                                     f"acceleration limit (it needs {stop[j]:.6g})", field=f"{end}_state.velocity")

    @property
    def moving_ends(self) -> bool:
        """Whether a boundary state is not rest."""
        return bool(np.any(self.start_velocity) or np.any(self.end_velocity) or np.any(self.start_acceleration)
                    or np.any(self.end_acceleration))

    @property
    def n(self) -> int:
        return self.via_points.shape[0]

    @property
    def N(self) -> int:
        return self.via_points.shape[1]
