"""Helpers of the tests that read plans as JSON (the service's, the batch's): the verifier
run again on the pieces a response carries, so a response passes only if its trajectory does."""

from __future__ import annotations

import numpy as np

from planner.checks.verify import verify
from planner.trajectory import Trajectory
from planner.wire import PlanRequest


def assert_pieces_verified(out: dict, req: PlanRequest) -> Trajectory:
    """The verifier on the pieces a response carries (converted back to SI units with the
    request's unit factors: a prismatic joint is in m whatever the units) against the
    request's problem; returns that trajectory."""
    breaks, coeffs, kinds = [], [], []
    for joint, fj in zip(out["pieces"], req.unit_factors):
        breaks.append(np.array([joint[0]["t0"]] + [p["t1"] for p in joint]))
        coeffs.append(np.array([p["coeffs"] for p in joint]) * fj)
        kinds.append([p["kind"] for p in joint])
    traj = Trajectory(breaks, coeffs, kinds, np.array(out["via_times"]), out["joint_names"])
    check = verify(traj, req.to_problem())
    assert check.ok, check.violations
    return traj


def assert_response_verified(out: dict, body: dict) -> None:
    """The response ``out`` of request ``body``: its own checks ok, and the verifier on its
    pieces ok against the request's problem."""
    assert out["report"]["checks"]["ok"], out["report"]["checks"]["violations"]
    traj = assert_pieces_verified(out, PlanRequest.model_validate(body))
    assert np.isclose(traj.breaks[0][-1], out["total_time"]), (traj.breaks[0][-1], out["total_time"])
