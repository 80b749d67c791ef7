"""Any number of joints without a robot model (`robot: null`): a 7-joint move planned
kinematically, through the same request the service takes.

    .venv/bin/python examples/05_any_arm_without_a_robot_model.py
"""

import numpy as np

from planner.wire import PlanRequest, plan_request

rng = np.random.default_rng(7)
request = PlanRequest.model_validate({
    "robot": None,
    "units": "deg",
    "via_points": np.round(rng.uniform(-90, 90, (5, 7)), 1).tolist(),
    "limits": {"velocity": [90] * 7, "acceleration": [180] * 7, "jerk": [720] * 7},
    "continuity": "C2",
    "sample_rate": 0,
})
response = plan_request(request)
print(f"{len(response.joint_names)} joints, {response.total_time:.3f} s, lower bound "
      f"{response.report.lower_bound:.3f} s, verified {response.report.checks.ok}")
