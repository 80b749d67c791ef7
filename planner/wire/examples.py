"""Example requests: the report's PUMA 600 case, the OpenAPI document's example."""

from __future__ import annotations

from ..robots import puma_dh

PUMA_EXAMPLE = {
    "robot": "puma600",
    "units": "deg",
    "via_points": [list(row) for row in puma_dh.TABLE1_VIA_DEG],
    "intervals": None,
    "limits": {
        "velocity": list(puma_dh.TABLE2_VELOCITY_DEG),
        "acceleration": list(puma_dh.TABLE2_ACCELERATION_DEG),
        "jerk": list(puma_dh.TABLE2_JERK_DEG),
        "torque": list(puma_dh.TABLE2_TORQUE_NM),
    },
    "mode": "constrained",
    "continuity": "C1",
    "search": {"enabled": True, "theta_div": 10, "tol": 0.01},
    "sample_rate": 100,
}
