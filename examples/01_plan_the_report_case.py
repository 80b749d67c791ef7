"""Plan the report's case with the library: the PUMA 600 through Table 1's via-points under
Table 2's limits, constrained mode, the search on (Zalzala & Morris 1988, Table 3).

Prints the total time, the rigorous lower bound and the verifier's word, then the time and
the joint angles at a few instants of the exact trajectory.

    .venv/bin/python examples/01_plan_the_report_case.py
"""

import numpy as np

from planner import Limits, Problem, plan
from planner.robots import PUMA600, puma_dh

problem = Problem(
    via_points=np.deg2rad(puma_dh.TABLE1_VIA_DEG),  # radians inside, always
    limits=Limits(velocity=np.deg2rad(puma_dh.TABLE2_VELOCITY_DEG),
                  acceleration=np.deg2rad(puma_dh.TABLE2_ACCELERATION_DEG),
                  jerk=np.deg2rad(puma_dh.TABLE2_JERK_DEG),
                  lower=PUMA600.lower.copy(), upper=PUMA600.upper.copy()),
)
result = plan(problem)

print(f"total time   {result.total_time:.3f} s")
print(f"lower bound  {result.lower_bound:.3f} s (gap {result.gap:.3f})")
print(f"verified     {result.verification.ok}")
for t in np.linspace(0.0, result.total_time, 5):
    q = np.rad2deg(result.trajectory.evaluate([t])[0])
    print(f"  t = {t:6.3f} s  q = {np.array2string(q, precision=1, suppress_small=True)} deg")
