"""What a connection order produces: the timing of the stretches and the table of
connection pieces (the same for C1 and C2), and the position bounds check on them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..compiled import njit
from ..errors import InfeasibleProblem
from ..poly import position_range_scalar
from ..tolerances import bounds_tolerance


class NoConnection(InfeasibleProblem):
    """No jerk-limited connection exists between two states (one of them cannot be brought
    within the velocity limit under the jerk limit); ``where`` = (connection, joint)."""

    where: tuple[int, int] | None = None


@dataclass
class Timing:
    conn_durations: np.ndarray  # (n-1, N)
    via_times: np.ndarray  # (N, n)
    dwell: np.ndarray  # (N,) rest at the end (unconstrained mode only)
    total_time: float
    own_totals: np.ndarray  # (N,) each joint's own minimum with these pairs


def ends_moving(pairs, a_last=None) -> np.ndarray:
    """(N,) True for the joints whose last pair is a boundary state that is not rest (a
    moving end: a pair of no duration carrying the velocity, or in C2 with ``a_last`` the
    acceleration): such a joint cannot spend spare time at rest on the last via-point."""
    last = pairs.duration[-1] == 0.0
    moving = pairs.v_start[-1] != 0.0
    if a_last is not None:
        moving = moving | (np.asarray(a_last) != 0.0)
    return last & moving


def no_dwell(j: int, n: int, left: float):
    """The refusal when a joint ending in a moving state would have to wait at rest."""
    return InfeasibleProblem(f"joint {j} ends moving but cannot take {left:.6g} s of the other joints' time on its "
                             f"connections (unconstrained mode: it would have to wait at rest on the last via-point)",
                             joint=j, via_point=n - 2)


def connection_limits(vlim, alim, n: int, N: int):
    """Velocity and acceleration limits of every connection, (n-1, N): the joints' limits
    (N,), or per-connection limits lowered by the dynamic scaling (section III.7)."""
    return (np.broadcast_to(np.asarray(vlim, float), (n - 1, N)),
            np.broadcast_to(np.asarray(alim, float), (n - 1, N)))


@dataclass
class Connection:
    """A connection as pieces: durations (P,) and local coefficients (P, 4)."""

    durations: np.ndarray
    coeffs: np.ndarray
    kind: str  # "quadratic" (the report's exact fit) or "ramp" (ramp-coast-ramp)


@dataclass
class ConnectionTable:
    """All connection profiles of a plan as arrays: connection (k, j) is made of the
    first ``count[k, j]`` pieces, ``durations[k, j, p]`` long with local coefficients
    ``coeffs[k, j, p]``; ``quadratic[k, j]`` when it is the report's exact quadratic.
    ``table[k][j]`` gives it as a :class:`Connection`."""

    durations: np.ndarray  # (n-1, N, 3)
    coeffs: np.ndarray  # (n-1, N, 3, 4)
    count: np.ndarray  # (n-1, N)
    quadratic: np.ndarray  # (n-1, N) bool

    def __len__(self):
        return self.count.shape[0]

    def connection(self, k: int, j: int) -> Connection:
        c = int(self.count[k, j])
        return Connection(self.durations[k, j, :c].copy(), self.coeffs[k, j, :c].copy(),
                          "quadratic" if self.quadratic[k, j] else "ramp")

    def __getitem__(self, k: int) -> list[Connection]:
        return [self.connection(k, j) for j in range(self.count.shape[1])]


def out_of_bounds(conns: ConnectionTable, lower, upper, tol=None) -> list[tuple[int, int]]:
    """(stretch, joint) of every connection that leaves the position bounds."""
    lower, upper = np.asarray(lower, float), np.asarray(upper, float)
    lo, hi = position_ranges_kernel(conns.durations, conns.coeffs, conns.count)
    if tol is None:
        tol = bounds_tolerance(None, lower, upper)
    bad = (lo < lower - tol) | (hi > upper + tol)
    return [(int(k), int(j)) for k, j in zip(*np.nonzero(bad))]


# A connection whose |v| or |a| passes its limit by more than this (relative) is not kept: the
# verifier allows 1e-9 (LIMIT_RTOL) for rounding, and the planner keeps what it passes.
LIMIT_KEEP = 5e-10


def over_limits(conns: ConnectionTable, vlim, alim) -> list[tuple[int, int]]:
    """(stretch, joint) of every connection whose exact |v| or |a| passes its limit by more
    than LIMIT_KEEP (a C2 connection's end correction can: 6e-9 V on a coast at V between
    states at +V and -V, found by the bounds' slow run). ``vlim``, ``alim``: (N,) or (n-1, N)."""
    n1, N, P = conns.durations.shape
    V, A = (np.array(np.broadcast_to(np.asarray(x, float), (n1, N))) for x in (vlim, alim))
    bad = over_limits_kernel(conns.durations, conns.coeffs, np.asarray(conns.count, np.int64), V, A, 1.0 + LIMIT_KEEP)
    return [(int(k), int(j)) for k, j in zip(*np.nonzero(bad))]


@njit(cache=True)
def over_limits_kernel(durs, coeffs, count, V, A, factor):
    """:func:`over_limits` of a table's arrays, (n-1, N) bool: the decisions of
    ``poly.range_of`` over [0, duration] of every piece with its operations (the velocity at
    both ends and at its vertex when inside, the acceleration at both ends), a piece passing
    its limit when the largest magnitude exceeds limit * ``factor`` (never when one is nan:
    numpy's min and max are nan then)."""
    K, N = count.shape
    bad = np.zeros((K, N), np.bool_)
    for k in range(K):
        for j in range(N):
            vmax, amax = V[k, j] * factor, A[k, j] * factor
            for p in range(count[k, j]):
                c1, c2, c3, d = coeffs[k, j, p, 1], coeffs[k, j, p, 2], coeffs[k, j, p, 3], durs[k, j, p]
                v0 = c1 + 0.0 * (2.0 * c2 + 3.0 * 0.0 * c3)
                v1 = c1 + d * (2.0 * c2 + 3.0 * d * c3)
                vm = v0
                if c3 != 0.0:
                    ts = -c2 / (3.0 * c3)
                    if ts > 0.0 and ts < d:
                        vm = c1 + ts * (2.0 * c2 + 3.0 * ts * c3)
                a0 = 2.0 * c2 + 6.0 * 0.0 * c3
                a1 = 2.0 * c2 + 6.0 * d * c3
                v_nan = np.isnan(v0) or np.isnan(v1) or np.isnan(vm)
                a_nan = np.isnan(a0) or np.isnan(a1)
                if (not v_nan and max(abs(v0), abs(v1), abs(vm)) > vmax) or (not a_nan and max(abs(a0), abs(a1)) > amax):
                    bad[k, j] = True
    return bad


@njit(cache=True)
def position_ranges_kernel(durs, coeffs, count):
    """Exact (min, max) position of every connection of a table's arrays (cubic pieces)."""
    K, N = count.shape
    lo, hi = np.full((K, N), np.inf), np.full((K, N), -np.inf)
    for k in range(K):
        for j in range(N):
            a, b = lo[k, j], hi[k, j]
            for p in range(count[k, j]):
                c = coeffs[k, j, p]
                x, y = position_range_scalar(c[0], c[1], c[2], c[3], 0.0, durs[k, j, p])
                a, b = min(a, x), max(b, y)
            lo[k, j], hi[k, j] = a, b
    return lo, hi
