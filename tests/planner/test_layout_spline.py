"""The spline states' interpolating spline (planner.ocqs.layout.interpolating_states) against
scipy's CubicSpline, which it stands in for: bit for bit at the interior knots."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from planner.ocqs.layout import interpolating_states


def _case(seed: int):
    rng = np.random.default_rng(seed)
    m = int(rng.choice([2, 3, 4, 5, 8, 20, 100]))
    K = int(rng.integers(1, 7))
    steps = rng.uniform(0.01, 3, m) * (10 ** rng.uniform(-3, 3, m) if seed % 3 == 0 else 1.0)
    t = np.cumsum(steps) * 10 ** rng.uniform(-4, 4)
    y = rng.normal(size=(m, K)) * 10 ** rng.uniform(-6, 3)
    if seed % 4 == 0:  # joints that hold still between some via-points
        y[rng.random((m, K)) < 0.3] = 0.0
    v0 = rng.normal(size=K) * (seed % 2)
    v1 = rng.normal(size=K) * (seed % 3 == 1)
    return t, y, v0, v1


def test_a_zero_slope_is_positive_zero():
    # found by a differential review: the slope solve gives -0.0 here, scipy's evaluation +0.0
    t, y = np.array([0.0, 3.0, 6.0]), np.array([[-1.0], [0.5], [-0.5]])
    v0, v1 = np.array([1.0]), np.array([-0.5])
    v, _ = interpolating_states(t, y, v0, v1)
    sp = CubicSpline(t, y, bc_type=((1, v0), (1, v1)))
    assert v[1, 0] == 0.0 and not np.signbit(v[1, 0]) and not np.signbit(sp(t, 1)[1, 0])


@pytest.mark.parametrize("seed", range(300))
def test_interior_knot_states_are_scipys(seed):
    t, y, v0, v1 = _case(seed)
    sp = CubicSpline(t, y, bc_type=((1, v0), (1, v1)))
    v, a = interpolating_states(t, y, v0, v1)
    np.testing.assert_array_equal(v[1:-1], sp(t, 1)[1:-1])
    np.testing.assert_array_equal(a[1:-1], sp(t, 2)[1:-1])
    # the sign of a zero too (a -0.0 would reach the pairs' coefficients and the response)
    np.testing.assert_array_equal(np.signbit(v[1:-1]), np.signbit(sp(t, 1)[1:-1]))
    np.testing.assert_array_equal(np.signbit(a[1:-1]), np.signbit(sp(t, 2)[1:-1]))
    # the first knot bit for bit too; the last knot's to the rounding (the spline's values there
    # are its last interval's polynomial at its far end)
    np.testing.assert_array_equal(v[0], sp(t, 1)[0])
    np.testing.assert_array_equal(a[0], sp(t, 2)[0])
    h = np.diff(t).min()
    v_scale = np.ptp(y) / h + np.abs(np.r_[v0, v1]).max() + 1e-300  # what a velocity here can be
    for mine, theirs, scale in ((v, sp(t, 1), v_scale), (a, sp(t, 2), v_scale / h)):
        np.testing.assert_allclose(mine[-1], theirs[-1], rtol=1e-9, atol=1e-9 * scale)

