"""Connections between two-cubic pairs, one module per order, one protocol.

The report joins consecutive pairs by a quadratic (III.4-III.5, Appendix C, wrong as
printed); here a connection is the time-optimal or fixed-duration two-point move between
the pairs' end states under the limits:

- :mod:`~planner.connections.c1`: acceleration-limited (C1, the report's continuity):
  ramp-coast-ramp profiles in closed form (docs/ALGORITHM.md, "Connections");
- :mod:`~planner.connections.c2`: jerk-limited (C2): Ruckig's seven-phase profiles,
  acceleration continuous at the pairs (docs/ALGORITHM.md, "C2 mode");
- :mod:`~planner.connections.table`: what both produce: ``Timing``, ``ConnectionTable``,
  ``NoConnection`` and the position bounds check.

Both modules have the same names for the same jobs (as Ruckig's variants do): ``min_time``,
``profile``, ``synchronise`` (the stretches of section III.4) and ``build_connections``;
:func:`order` picks one by the continuity, once per plan.
"""

from __future__ import annotations

from typing import Protocol

from . import c1, c2
from .table import ConnectionTable, NoConnection, Timing, out_of_bounds


class Order(Protocol):
    """What the compensation needs of a connection order (a module of this package)."""

    def synchronise(self, pairs, vlim, alim, jlim, mode: str, memo: dict | None = None) -> Timing: ...

    def build_connections(self, pairs, timing: Timing, vlim, alim, jlim, memo: dict | None = None) -> ConnectionTable: ...


ORDERS = {"C1": c1, "C2": c2}


def order(continuity: str) -> Order:
    """The connections of ``continuity`` ("C1" or "C2")."""
    return ORDERS[continuity]


__all__ = ["ORDERS", "ConnectionTable", "NoConnection", "Order", "Timing", "c1", "c2", "order", "out_of_bounds"]
