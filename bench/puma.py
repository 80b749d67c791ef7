"""The report's PUMA 600 case (Tables 1 and 2), shared by the bench scripts."""

import numpy as np

from planner import Limits
from planner.robots import PUMA600

VIA = np.deg2rad([[10, 15, 45, 5, 10, 6], [60, 25, 180, 20, 30, 40], [75, 30, 200, 60, -40, 80],
                  [130, -45, 120, 110, -60, 70], [110, -55, 15, 20, 10, -10], [100, -70, -10, 60, 50, 10],
                  [-10, -10, 100, -100, -40, 30], [-50, 10, 50, -30, 10, 20]])
V, A, J = (np.deg2rad(x) for x in ([100, 95, 100, 150, 130, 110], [45, 40, 75, 70, 90, 80], [60, 60, 55, 70, 75, 70]))
TORQUE = np.array([97.6, 186.4, 89.4, 24.2, 20.1, 21.3])  # N m, Table 2


def limits(torque=None) -> Limits:
    """A fresh Limits of the case (Problem normalises the Limits it is given in place)."""
    return Limits(V.copy(), A.copy(), J.copy(), PUMA600.lower.copy(), PUMA600.upper.copy(),
                  None if torque is None else np.asarray(torque, float).copy())
