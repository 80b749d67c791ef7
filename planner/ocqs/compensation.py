"""Section III.4: time compensation, for connections of either order.

Constrained mode (III.4.1, the default): every stretch between two consecutive via-points
takes the same time S_k for all joints, so the end-effector really passes the Cartesian
via-poses. A joint's stretch is the rest of pair k after its via-point, the connection,
and the part of pair k+1 before its via-point; only the connection absorbs added time
(eq. 31 equalises quadratics; what must be equal is the stretch). S_k starts at the slowest
joint's minimum and grows past any duration some joint's connection cannot take (the
feasible durations of a connection can have a gap, see planner.connections.c1).

Unconstrained mode (III.4.2): only the totals are equal. A faster joint's extra time is
spread over its connections in proportion to their minimum durations (the report's eq. 35
splits by h_diff, which has no meaning once the quadratic is replaced); what cannot be
placed on a connection (gaps) is spent at rest on the final via-point.

How each order synchronises and builds its connections lives with its connections
(:mod:`planner.connections.c1`, :mod:`planner.connections.c2`: ``synchronise``,
``build_connections``); this module runs either and keeps the result within the position
bounds: a connection that would leave them turns the pairs at both its ends into stop pairs,
whose rest-to-rest connections stay between the via-points, and the joints are
re-synchronised.
"""

from __future__ import annotations

import numpy as np

from ..connections import Order
from ..connections.table import ConnectionTable, NoConnection, Timing, out_of_bounds, over_limits
from ..errors import InfeasibleProblem
from .pairs import PairSet
from .search import Fitter


def compensate(order: Order, fitter: Fitter, pairs: PairSet, mode: str,
               conn_scale=None) -> tuple[PairSet, Timing, ConnectionTable]:
    """Compensation (III.4) and the connection profiles of ``order`` for ``pairs``, kept
    within the position bounds. ``conn_scale`` (n-1,) lowers the connections' limits
    (III.7.2): velocity / K, acceleration / K^2, jerk / K^3."""
    V, A, J = fitter.vlim, fitter.alim, fitter.jlim
    if conn_scale is not None:
        f = np.asarray(conn_scale, float)[:, None]
        V, A, J = V[None, :] / f, A[None, :] / f ** 2, J[None, :] / f ** 3
    timing = conns = None
    memo: dict = {}  # what a round found for connections whose ends the next round keeps
    for _ in range(fitter.n * fitter.N + 1):
        try:
            timing = order.synchronise(pairs, V, A, J, mode, memo)
            conns = order.build_connections(pairs, timing, V, A, J, memo)
        except NoConnection as exc:  # the pairs at both ends stop instead
            k, j = exc.where
            if pairs.stop[k, j] and pairs.stop[k + 1, j]:
                raise InfeasibleProblem(f"{exc} (between via-points {k} and {k + 1})", joint=j, via_point=k) from None
            pairs = pairs.select(_both_ends([(k, j)], pairs.dA.shape), fitter.stops)
            timing = None
            continue
        bad = out_of_bounds(conns, fitter.lower, fitter.upper, fitter.bounds_tol)
        # a connection past V or A (a C2 end correction's few 1e-9) turns its end pairs into
        # stops like one past a bound; between two stops it is a rest-to-rest move, within them
        bad += [kj for kj in over_limits(conns, V, A) if kj not in bad
                and not (pairs.stop[kj[0], kj[1]] and pairs.stop[kj[0] + 1, kj[1]])]
        if not bad:
            return pairs, timing, conns
        if all(pairs.stop[k, j] and pairs.stop[k + 1, j] for k, j in bad):
            k, j = bad[0]
            raise InfeasibleProblem(f"joint {j}: even at rest on both via-points the connection between via-points "
                                    f"{k} and {k + 1} leaves the position bounds", joint=j, via_point=k)
        pairs = pairs.select(_both_ends(bad, pairs.dA.shape), fitter.stops)
    if timing is None:
        raise InfeasibleProblem("no synchronised connections were found")
    return pairs, timing, conns


def _both_ends(where, shape) -> np.ndarray:
    mask = np.zeros(shape, bool)
    for k, j in where:
        mask[k, j] = mask[k + 1, j] = True
    return mask
