"""Trajectory.evaluate (compiled, planner.poly.evaluate_pieces) against planner.poly's numpy
formulas on the piece np.searchsorted picks: the same values bit for bit, on plans of
every kind and at times inside, at and beyond the breaks."""

import numpy as np
import pytest

from planner import plan, poly
from tests.helpers import stress


def _numpy_evaluate(traj, t, order):
    t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, traj.total_time)
    out = np.empty((t.size, traj.n_joints))
    f = (poly.value, poly.velocity, poly.acceleration, lambda c, s: poly.jerk(c) + 0.0 * s)[order]
    for j, (b, c) in enumerate(zip(traj.breaks, traj.coeffs)):
        idx = np.clip(np.searchsorted(b, t, side="right") - 1, 0, len(c) - 1)
        out[:, j] = f(c[idx], t - b[idx])
    return out


@pytest.mark.parametrize("seed", range(12))
def test_evaluate_is_the_numpy_formulas(seed):
    case = stress.generate(seed, stress.FAST).with_(refine=False)
    p = plan(case.problem())
    assert p.verification.ok, p.verification.violations
    traj = p.trajectory
    T = traj.total_time
    rng = np.random.default_rng(seed)
    breaks = np.concatenate(traj.breaks)
    t = np.concatenate([np.linspace(0.0, T, 997), rng.uniform(-0.1 * T, 1.1 * T, 500), breaks,
                        np.nextafter(breaks, np.inf), np.nextafter(breaks, -np.inf)])
    for order in range(4):
        np.testing.assert_array_equal(traj.evaluate(t, order), _numpy_evaluate(traj, t, order))
    np.testing.assert_array_equal(traj.evaluate(0.5 * T, 1), _numpy_evaluate(traj, 0.5 * T, 1))


def test_an_order_beyond_the_jerk_is_refused():
    p = plan(stress.generate(0, stress.FAST).with_(refine=False).problem())
    with pytest.raises(ValueError, match="order 4"):
        p.trajectory.evaluate([0.0], 4)
