"""The outputs a controller takes, made from a response of ``POST /plan``.

- :func:`trajectory_of`: the exact trajectory (radians and SI) back from a response's JSON
  (its ``pieces`` in the response's units);
- :func:`trajectory_csv`: one row per sample instant, ``t`` then per joint position,
  velocity, acceleration and jerk (and effort with the plan's own torque samples), always
  radians and SI, evaluated from the exact pieces;
- :func:`ros2_message`: ``joint_trajectory`` as a ROS 2 ``trajectory_msgs/msg/JointTrajectory``
  (a plain dict, field for field).
"""

from __future__ import annotations

import csv
import io
import math
from typing import Any

import numpy as np

from ..errors import InvalidProblem
from ..trajectory import Trajectory
from .request import MAX_SAMPLES
from .response import PlanResponse, sample_times

CSV_QUANTITIES = ("position", "velocity", "acceleration", "jerk")
CSV_UNITS = "t in s; positions in rad, velocities in rad/s, accelerations in rad/s^2, jerks in rad/s^3, effort in N m"
DEFAULT_CSV_RATE = 100.0  # Hz, for a plan made without samples


def trajectory_of(body: dict[str, Any]) -> Trajectory:
    """The exact trajectory of a response (its JSON as a dict), in radians and seconds."""
    f = math.pi / 180.0 if body.get("units") == "deg" else 1.0
    breaks, coeffs, kinds = [], [], []
    for joint in body["pieces"]:
        breaks.append(np.array([p["t0"] for p in joint] + [joint[-1]["t1"]], float))
        coeffs.append(np.array([p["coeffs"] for p in joint], float) * f)
        kinds.append([p["kind"] for p in joint])
    return Trajectory(breaks, coeffs, kinds, np.asarray(body["via_times"], float), list(body["joint_names"]))


def csv_columns(joint_names: list[str], effort: bool = False) -> list[str]:
    cols = ["t"] + [f"{name}_{q}" for name in joint_names for q in CSV_QUANTITIES]
    return cols + [f"{name}_effort" for name in joint_names] if effort else cols


def trajectory_csv(body: dict[str, Any], rate: float | None = None, max_rows: int = MAX_SAMPLES) -> str:
    """The plan as CSV (radians and SI, whatever the request's units): a header row, then one
    row per instant. The instants are the plan's own samples (``samples.t``) unless ``rate``
    (Hz) is given, at 100 Hz for a plan made without samples; the effort columns come with
    the plan's own torque samples only. Every value is evaluated from the exact pieces."""
    traj = trajectory_of(body)
    T = traj.total_time
    samples = body.get("samples") or None
    if rate is None and samples is not None:
        t = np.asarray(samples["t"], float)
        tau = samples.get("torque")
    else:
        rate = DEFAULT_CSV_RATE if rate is None else rate
        if T * rate > max_rows:
            raise InvalidProblem(f"{T:.6g} s at {rate:g} Hz would be {T * rate:.3g} rows, over the limit of "
                                 f"{max_rows}", field="rate")
        t, tau = sample_times(T, rate), None
    values = [traj.evaluate(t, k) for k in range(len(CSV_QUANTITIES))]
    out = io.StringIO()
    w = csv.writer(out, lineterminator="\n")
    w.writerow(csv_columns(traj.joint_names, tau is not None))
    for i, ti in enumerate(t):
        row = [repr(float(ti))]
        for j in range(traj.n_joints):
            row += [repr(float(v[i, j])) for v in values]
        if tau is not None:
            row += [repr(float(x)) for x in tau[i]]
        w.writerow(row)
    return out.getvalue()


def ros2_message(resp: PlanResponse) -> dict[str, Any]:
    """``joint_trajectory`` as a ROS 2 ``trajectory_msgs/msg/JointTrajectory``: header (stamp,
    frame_id), joint_names and points, radians and SI. A response without one (samples asked
    for with ``sample_rate`` 0) has none to give: that raises, naming ``sample_rate``."""
    if resp.joint_trajectory is None:
        raise InvalidProblem("the plan has no joint_trajectory: ask for samples (sample_rate > 0) or "
                             "trajectory_points: via_points", field="sample_rate")
    return resp.joint_trajectory.model_dump(mode="json")
