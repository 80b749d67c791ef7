"""The same case jerk-limited everywhere (C2) and refined towards the optimum.

C2 keeps the acceleration continuous and |jerk| within its limit everywhere; `refine` takes
OCQS's plan as the start of a time-optimal transcription (IPOPT through casadi, the optional
`refine` extra) and keeps the refined plan only when it is verified and faster.

    .venv/bin/python examples/02_jerk_limited_and_refined.py
"""

import numpy as np

from planner import Limits, Problem, plan
from planner.robots import PUMA600, puma_dh


def report_case(**options) -> Problem:
    return Problem(
        via_points=np.deg2rad(puma_dh.TABLE1_VIA_DEG),
        limits=Limits(np.deg2rad(puma_dh.TABLE2_VELOCITY_DEG), np.deg2rad(puma_dh.TABLE2_ACCELERATION_DEG),
                      np.deg2rad(puma_dh.TABLE2_JERK_DEG), PUMA600.lower.copy(), PUMA600.upper.copy()),
        **options)


for continuity in ("C1", "C2"):
    ocqs = plan(report_case(continuity=continuity))
    refined = plan(report_case(continuity=continuity, refine=True))
    r = refined.refine
    print(f"{continuity}: OCQS {ocqs.total_time:.3f} s, refined {refined.total_time:.3f} s "
          f"(kept: {r.kept}, {r.compute_ms:.0f} ms), lower bound {refined.lower_bound:.3f} s, "
          f"verified {ocqs.verification.ok and refined.verification.ok}")
