"""The report's PUMA 600 case (Tables 1 and 2), shared by the bench scripts."""

import numpy as np

from planner import Limits
from planner.robots import PUMA600, puma_dh

VIA = np.deg2rad(puma_dh.TABLE1_VIA_DEG)
V, A, J = (np.deg2rad(x) for x in (puma_dh.TABLE2_VELOCITY_DEG, puma_dh.TABLE2_ACCELERATION_DEG,
                                   puma_dh.TABLE2_JERK_DEG))
TORQUE = np.array(puma_dh.TABLE2_TORQUE_NM)  # N m, Table 2


def limits(torque=None) -> Limits:
    """A fresh Limits of the case (Problem normalises the Limits it is given in place)."""
    return Limits(V.copy(), A.copy(), J.copy(), PUMA600.lower.copy(), PUMA600.upper.copy(),
                  None if torque is None else np.asarray(torque, float).copy())
