"""Helpers of the planner's tests: the report's PUMA 600 case and the verifier gate.

Every plan a test makes goes through :func:`assert_verified` (house style), which checks the
plan's own verification and, independently, runs :func:`planner.checks.verify` again on the
trajectory, so a plan that skipped or short-circuited its verification cannot pass.
"""

from __future__ import annotations

import numpy as np

from planner.checks.verify import verify
from planner.plan import plan
from planner.problem import Limits, Problem, SearchOptions
from planner.robots import PUMA600, puma_dh

# The report's case (Table 1 via-points, Table 2 limits, deg): one source, planner.robots.puma_dh.
PUMA_VIA_DEG = [list(row) for row in puma_dh.TABLE1_VIA_DEG]
PUMA_VELOCITY_DEG = list(puma_dh.TABLE2_VELOCITY_DEG)
PUMA_ACCELERATION_DEG = list(puma_dh.TABLE2_ACCELERATION_DEG)
PUMA_JERK_DEG = list(puma_dh.TABLE2_JERK_DEG)
PUMA_TORQUE = list(puma_dh.TABLE2_TORQUE_NM)


def puma_limits() -> Limits:
    """A fresh Limits of the report's case (Problem mutates the Limits it is given)."""
    return Limits(
        velocity=np.deg2rad(PUMA_VELOCITY_DEG),
        acceleration=np.deg2rad(PUMA_ACCELERATION_DEG),
        jerk=np.deg2rad(PUMA_JERK_DEG),
        lower=PUMA600.lower.copy(),
        upper=PUMA600.upper.copy(),
    )


def puma_problem(mode: str = "constrained", search: bool = True, spline_states: bool = True, **kw) -> Problem:
    return Problem(
        via_points=np.deg2rad(PUMA_VIA_DEG),
        limits=puma_limits(),
        mode=mode,
        search=SearchOptions(enabled=search, spline_states=spline_states),
        **kw,
    )


def limits(N: int, velocity=1.0, acceleration=1.0, jerk=1.0, lower=-10.0, upper=10.0) -> Limits:
    """Limits with the same value for every joint (scalars broadcast) or per joint."""
    full = lambda x: np.broadcast_to(np.asarray(x, float), (N,)).copy()  # noqa: E731
    return Limits(velocity=full(velocity), acceleration=full(acceleration), jerk=full(jerk),
                  lower=full(lower), upper=full(upper))


def problem(via, mode="constrained", search=True, intervals=None, **limit_kw) -> Problem:
    via = np.asarray(via, float)
    if via.ndim == 1:
        via = via[:, None]
    return Problem(via_points=via, limits=limits(via.shape[1], **limit_kw), intervals=intervals,
                   mode=mode, search=SearchOptions(enabled=search))


def assert_verified(p):
    """The plan passes its verifier, an independent re-run of the verifier, and is finite."""
    v = p.verification
    assert v.ok, "planner's verification failed:\n  " + "\n  ".join(v.violations)
    again = verify(p.trajectory, p.problem)
    assert again.ok, "re-verification failed:\n  " + "\n  ".join(again.violations)
    assert np.isfinite(p.total_time) and p.total_time > 0, f"total_time = {p.total_time}"
    for b, c in zip(p.trajectory.breaks, p.trajectory.coeffs):
        assert np.isfinite(b).all() and np.isfinite(c).all(), "non-finite breaks or coefficients"
    assert np.isfinite(p.trajectory.via_times).all(), "non-finite via_times"
    assert np.isfinite(p.lower_bound), f"lower_bound = {p.lower_bound}"


def plan_verified(prob: Problem):
    """plan(prob), asserted verified; the plan is returned for further checks."""
    p = plan(prob)
    assert_verified(p)
    return p


def in_threads(fn, threads: int = 3, repeats: int = 1) -> list:
    """fn() called ``repeats`` times in each of ``threads`` threads at once; the results,
    or the first exception any call raised."""
    import threading

    out, errors = [], []

    def run():
        try:
            for _ in range(repeats):
                out.append(fn())
        except Exception as exc:  # noqa: BLE001 - re-raised below
            errors.append(exc)

    ts = [threading.Thread(target=run) for _ in range(threads)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    if errors:
        raise errors[0]
    return out
