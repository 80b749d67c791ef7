"""The verifier's tolerances are relative to the limits they guard: a mutation test at limit
scales 1e-6, 1 and 1e6.

For every scale, C1 and C2, the project's own plans pass, and small physically honest
defects injected into copies of their trajectories are caught and named: a velocity jump
of 1e-5 V at an interior junction, an acceleration jump of 1e-5 A (C2), an acceleration
of 1e-5 A at the start or the end (C2), a jerk and a velocity excess of 1e-5 of the
limit, a position 1e-5 of the range past a bound, a via-point missed by 1e-5 of the
range, a start 1e-5 V from rest. Plain rounding (the same pieces with their breaks moved
by one ulp) is never flagged.

Scales: ``scaled`` multiplies the limits and the positions by s (the plan's times stay
those of s = 1); ``limits`` multiplies the limits only, so the plans last from milliseconds
to weeks.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest

from planner.checks.verify import verify
from planner.plan import plan
from planner.problem import SearchOptions
from planner.trajectory import Trajectory
from planner.wire import PlanRequest, plan_request
from tests.helpers.plans import assert_verified, problem

DEFECT = 1e-5  # every injected defect, as a fraction of the limit or range it breaks

PROBLEMS = {
    "one joint": ([[0.0], [1.0], [-0.5], [0.3]],
                  dict(velocity=1.0, acceleration=2.0, jerk=5.0, lower=-1.2, upper=1.2)),
    "three joints": ([[0.0, 0.2, -0.3], [1.0, -0.4, 0.5], [0.4, 0.6, 0.5], [-0.2, 0.1, 1.2]],
                     dict(velocity=[1.0, 0.8, 1.5], acceleration=[2.0, 1.0, 3.0], jerk=[4.0, 3.0, 6.0],
                          lower=-2.0, upper=2.0)),
}
SCALES = [("scaled", 1e-6), ("scaled", 1.0), ("scaled", 1e6), ("limits", 1e-6), ("limits", 1e6)]
CASES = [(how, s, cont, name) for how, s in SCALES for cont in ("C1", "C2") for name in PROBLEMS]
IDS = [f"{how}-{s:g}-{cont}-{name.replace(' ', '_')}" for how, s, cont, name in CASES]


def scaled_problem(how, s, cont, name):
    via, lk = PROBLEMS[name]
    ps = s if how == "scaled" else 1.0  # positions scaled too, or only the limits
    lk = {k: np.asarray(v, float) * (s if k in ("velocity", "acceleration", "jerk") else ps) for k, v in lk.items()}
    p = problem(np.asarray(via) * ps, **lk)
    # the search's via-point grid is in position units: scaled with the positions
    return dataclasses.replace(p, continuity=cont, search=SearchOptions(theta_div=float(np.deg2rad(10.0)) * ps))


@pytest.fixture(scope="module", params=CASES, ids=IDS)
def case(request):
    """(plan, problem) of one case, planned once and verified: the project's own plans at
    these scales are not flagged."""
    p = plan(scaled_problem(*request.param))
    assert_verified(p)
    return p, p.problem


# --------------------------------------------------------------------------- helpers

def shifted(c, h):
    """The same cubic with its local time origin moved to s = h."""
    c0, c1, c2, c3 = c
    return np.array([c0 + h * (c1 + h * (c2 + h * c3)), c1 + h * (2 * c2 + 3 * h * c3), c2 + 3 * h * c3, c3])


def split(tr: Trajectory, j: int, k: int) -> tuple[float, float]:
    """Cut piece k of joint j at its middle (the same function on two pieces); the two
    durations."""
    b, c = tr.breaks[j], tr.coeffs[j]
    mid = b[k] + (b[k + 1] - b[k]) / 2
    tr.breaks[j] = np.insert(b, k + 1, mid)
    tr.coeffs[j] = np.insert(c, k + 1, shifted(c[k], mid - b[k]), axis=0)
    tr.kinds[j].insert(k + 1, tr.kinds[j][k])
    return mid - b[k], b[k + 1] - mid


def acceleration_step(alpha, h1, h2):
    """A bump of two cubics, on [0, h1] and [0, h2]: zero in position and velocity at its
    outer ends, continuous in position, velocity and acceleration where the two meet, and
    of acceleration alpha at both outer ends. Added to a piece cut in two, it makes the
    acceleration jump by alpha where the piece starts and where it ends and keeps position
    and velocity continuous."""
    return (np.array([0.0, 0.0, alpha / 2, -alpha / (3 * h1)]),
            np.array([alpha * h1 * h1 / 6, 0.0, -alpha / 2, alpha / (3 * h2)]))


def velocity_kick(delta, d):
    """delta s (1 - s/d)^2 on [0, d]: zero at both ends, velocity delta at s = 0 and 0 at d."""
    return np.array([0.0, delta, -2 * delta / d, delta / (d * d)])


def longest_interior_piece(tr, j):
    """A piece of joint j that starts at an interior junction, the longest (the smaller the
    side effects of a bump on it)."""
    dur = np.diff(tr.breaks[j])
    assert len(dur) >= 2
    return 1 + int(np.argmax(dur[1:]))


def moving_joint(prob):
    R = np.ptp(prob.via_points, axis=0)
    return int(np.argmax(R > 0)), R


def compressed(tr: Trajectory, c: float) -> Trajectory:
    """The same path traversed c times faster: velocities times c, accelerations c^2,
    jerks c^3."""
    out = copy.deepcopy(tr)
    out.breaks = [b / c for b in tr.breaks]
    out.coeffs = [k * c ** np.arange(4) for k in tr.coeffs]
    out.via_times = tr.via_times / c
    return out


def caught(tr, prob, *expected):
    v = verify(tr, prob)
    assert not v.ok, "the verifier accepted a damaged trajectory"
    text = " | ".join(v.violations)
    for e in expected:
        assert e in text, f"{e!r} not named in: {text}"
    return v


# --------------------------------------------------------------------------- the plans pass

def test_the_plan_passes_and_its_copy_too(case):
    p, prob = case
    v = verify(copy.deepcopy(p.trajectory), prob)
    assert v.ok, v.violations


def test_breaks_moved_by_one_ulp_with_the_pieces_re_expressed_are_not_flagged(case):
    p, prob = case
    rng = np.random.default_rng(0)
    tr = copy.deepcopy(p.trajectory)
    for j in range(tr.n_joints):
        b, c = tr.breaks[j], tr.coeffs[j]
        for k in range(1, len(b) - 1):
            new = np.nextafter(b[k], np.inf if rng.random() < 0.5 else -np.inf)
            if not b[k - 1] < new < b[k + 1]:
                continue
            c[k] = shifted(c[k], new - b[k])  # the same function of absolute time
            b[k] = new
    v = verify(tr, prob)
    assert v.ok, v.violations


def test_breaks_moved_by_one_ulp_with_the_pieces_kept_are_not_flagged(case):
    # as the builder leaves them: a piece starts one ulp early or late with its own
    # coefficients, so position, velocity and acceleration jump by the rate times an ulp
    p, prob = case
    rng = np.random.default_rng(1)
    tr = copy.deepcopy(p.trajectory)
    for j in range(tr.n_joints):
        b = tr.breaks[j]
        for k in range(1, len(b) - 1):
            new = np.nextafter(b[k], np.inf if rng.random() < 0.5 else -np.inf)
            if b[k - 1] < new < b[k + 1] and not np.isin(b[k], tr.via_times[j]):  # via instants are anchored
                b[k] = new
    v = verify(tr, prob)
    assert v.ok, v.violations


# --------------------------------------------------------------------------- injected defects

def test_a_velocity_jump_of_1e_5_v_at_an_interior_junction_is_caught(case):
    p, prob = case
    j, _ = moving_joint(prob)
    tr = copy.deepcopy(p.trajectory)
    k = longest_interior_piece(tr, j)
    d = tr.breaks[j][k + 1] - tr.breaks[j][k]
    tr.coeffs[j][k] += velocity_kick(DEFECT * prob.limits.velocity[j], d)
    v = caught(tr, prob, f"{prob.joint_names[j]}: velocity jumps")
    assert v.max_velocity_jump == pytest.approx(DEFECT * prob.limits.velocity[j], rel=1e-3)
    assert not any("misses via-point" in x or "position jumps" in x for x in v.violations)


def test_an_acceleration_jump_of_1e_5_a_at_an_interior_junction_is_caught_in_c2(case):
    p, prob = case
    j, _ = moving_joint(prob)
    tr = copy.deepcopy(p.trajectory)
    k = longest_interior_piece(tr, j)
    h1, h2 = split(tr, j, k)
    alpha = DEFECT * prob.limits.acceleration[j]
    g1, g2 = acceleration_step(alpha, h1, h2)
    tr.coeffs[j][k] += g1
    tr.coeffs[j][k + 1] += g2
    v = verify(tr, prob)
    assert max(v.max_acceleration_jump) >= alpha * 0.999
    assert not any("velocity jumps" in x or "position jumps" in x or "misses via-point" in x for x in v.violations)
    if prob.continuity == "C1":  # C1 allows acceleration jumps (report, section IV)
        assert not any("acceleration jumps" in x for x in v.violations), v.violations
    else:
        caught(tr, prob, f"{prob.joint_names[j]}: C2: acceleration jumps")


def test_an_acceleration_of_1e_5_a_at_the_start_is_caught_in_c2(case):
    p, prob = case
    j, _ = moving_joint(prob)
    tr = copy.deepcopy(p.trajectory)
    h1, h2 = split(tr, j, 0)
    g1, g2 = acceleration_step(DEFECT * prob.limits.acceleration[j], h1, h2)
    tr.coeffs[j][0] += g1
    tr.coeffs[j][1] += g2
    v = verify(tr, prob)
    assert not any("not at rest" in x for x in v.violations), v.violations
    if prob.continuity == "C1":  # C1 plans may start with any acceleration
        assert not any("acceleration" in x and "at t = 0" in x for x in v.violations), v.violations
    else:
        caught(tr, prob, f"{prob.joint_names[j]}: C2: acceleration", "at t = 0,")


def test_an_acceleration_of_1e_5_a_at_the_end_is_caught_in_c2(case):
    p, prob = case
    j, _ = moving_joint(prob)
    tr = copy.deepcopy(p.trajectory)
    last = len(tr.coeffs[j]) - 1
    h1, h2 = split(tr, j, last)
    g1, g2 = acceleration_step(DEFECT * prob.limits.acceleration[j], h1, h2)
    tr.coeffs[j][last] += g1
    tr.coeffs[j][last + 1] += g2
    v = verify(tr, prob)
    end = f"at t = {tr.breaks[j][-1]:.6g}"
    assert not any("not at rest" in x for x in v.violations), v.violations
    if prob.continuity == "C1":  # C1 plans may end with any acceleration
        assert not any("acceleration" in x and end in x for x in v.violations), v.violations
    else:
        caught(tr, prob, f"{prob.joint_names[j]}: C2: acceleration", end + ",")


def test_a_start_that_is_not_at_rest_by_1e_5_v_is_caught(case):
    p, prob = case
    j, _ = moving_joint(prob)
    tr = copy.deepcopy(p.trajectory)
    d = tr.breaks[j][1] - tr.breaks[j][0]
    direction = np.sign(prob.via_points[1, j] - prob.via_points[0, j]) or 1.0
    tr.coeffs[j][0] += velocity_kick(direction * DEFECT * prob.limits.velocity[j], d)
    v = caught(tr, prob, f"{prob.joint_names[j]}: not at rest at t = 0")
    assert not any("velocity jumps" in x or "misses via-point" in x for x in v.violations)


def test_a_velocity_excess_of_1e_5_v_is_caught(case):
    p, prob = case
    r = max(p.verification.max_ratio["velocity"])
    tr = compressed(p.trajectory, (1 + DEFECT) / r)  # the fastest joint at 1 + 1e-5 of its limit
    caught(tr, prob, "|velocity| reaches 1.00001")


def test_a_jerk_excess_of_1e_5_j_is_caught(case):
    p, prob = case
    r = max(p.verification.max_ratio["jerk"])
    if r == 0:
        pytest.skip("every piece of this plan is a quadratic: no jerk to exceed")
    tr = compressed(p.trajectory, ((1 + DEFECT) / r) ** (1 / 3))
    caught(tr, prob, "|jerk| reaches 1.00001")


def test_a_position_1e_5_of_the_range_past_a_bound_is_caught(case):
    p, prob = case
    j, R = moving_joint(prob)
    # the highest position reached, from samples (below or at the exact maximum)
    t = np.union1d(np.linspace(0.0, p.total_time, 200001), p.trajectory.breaks[j])
    top = float(p.trajectory.evaluate(t)[:, j].max())
    bounded = copy.deepcopy(prob)
    bounded.limits.upper[j] = top - DEFECT * R[j]
    caught(p.trajectory, bounded, f"{prob.joint_names[j]}: position range")
    # and a bound at the plan's exact reach is kept
    exact = copy.deepcopy(prob)
    exact.limits.upper[j] = p.verification.position_range[j][1]
    exact.limits.lower[j] = p.verification.position_range[j][0]
    assert verify(p.trajectory, exact).ok


def test_a_via_point_missed_by_1e_5_of_the_range_is_caught(case):
    p, prob = case
    j, R = moving_joint(prob)
    tr = copy.deepcopy(p.trajectory)
    b = tr.breaks[j]
    i = 1  # the first interior via-point, passed at a junction
    k = int(np.flatnonzero(b == tr.via_times[j, i])[0])
    eps = DEFECT * R[j]
    d0, d1 = b[k] - b[k - 1], b[k + 1] - b[k]
    # a smooth step of eps up to the via instant and back: position and velocity continuous
    tr.coeffs[j][k - 1] += [0.0, 0.0, 3 * eps / d0 ** 2, -2 * eps / d0 ** 3]
    tr.coeffs[j][k] += [eps, 0.0, -3 * eps / d1 ** 2, 2 * eps / d1 ** 3]
    v = caught(tr, prob, f"{prob.joint_names[j]}: misses via-point {i}")
    assert v.max_via_error == pytest.approx(eps, rel=1e-3)
    assert not any("velocity jumps" in x or "position jumps" in x for x in v.violations)


# --------------------------------------------------------------------------- regressions

def test_a_c2_request_with_a_stiff_jerk_limit_is_verified():
    # J / A = 1.5e4 / s on joint 1: the junctions of Ruckig's short jerk phases leave an
    # acceleration jump of 4.8e-9 rad/s^2 (1.4e-8 of A), flagged when the tolerance was
    # 1e-9 (1 + A) in absolute terms
    req = PlanRequest.model_validate({
        "units": "deg", "via_points": [[0, 0, 0, 0, 0, 0], [6, 0, 0, 0, 0, 0], [15, 0, 0, 0, 0, 0]],
        "continuity": "C2", "dynamics": False,
        "limits": {"velocity": [100, 50, 50, 50, 50, 50], "acceleration": [20, 50, 50, 50, 50, 50],
                   "jerk": [300000, 50, 50, 50, 50, 50]}})
    report = plan_request(req).report
    assert report.checks.ok, report.checks.violations


def plateau(V, a, tc, reversal):
    """One joint from rest up to a cruise at +V, accelerating at a, then back to rest at
    the start: through a velocity jump from +V to -V (reversal) or by stopping and
    accelerating back. The trajectory and its via-points (start, farthest, end)."""
    ta = V / a
    p1 = V * ta / 2
    p2 = p1 + V * tc
    up = [(ta, [0.0, 0.0, a / 2, 0.0]), (tc, [p1, V, 0.0, 0.0])]
    if reversal:
        pieces, far = up + [(tc, [p2, -V, 0.0, 0.0]), (ta, [p1, -V, a / 2, 0.0])], (p2, 2)
    else:
        pieces = up + [(ta, [p2, V, -a / 2, 0.0]), (ta, [p2 + p1, 0.0, -a / 2, 0.0]), (tc, [p2, -V, 0.0, 0.0]),
                       (ta, [p1, -V, a / 2, 0.0])]
        far = (p2 + p1, 3)
    breaks = np.concatenate([[0.0], np.cumsum([d for d, _ in pieces])])
    coeffs = np.array([c for _, c in pieces])
    via_times = np.array([[0.0, breaks[far[1]], breaks[-1]]])
    tr = Trajectory([breaks], [coeffs], [["quadratic"] * len(pieces)], via_times, ["joint1"])
    return tr, [0.0, far[0], 0.0]


def test_a_velocity_reversal_at_a_junction_of_a_week_long_plan_with_tiny_limits_is_caught():
    # V = 1e-6, A = 1e6 over 9e5 s: the old tolerance, 1e-9 (1 + V) + A * 8 ulp(T), was
    # 9e-4, far above V, and a jump from +V to -V passed
    V, A = 1e-6, 1e6
    tr, via = plateau(V, 1e-6, 4.5e5, reversal=True)
    prob = problem(via, velocity=V, acceleration=A, jerk=1.0, lower=-1.0, upper=1.0)
    v = caught(tr, prob, "joint1: velocity jumps", f"t = {tr.breaks[0][2]:.6g}")
    assert v.max_velocity_jump == pytest.approx(2 * V)
    assert len(v.violations) == 1, v.violations
    # stopping and starting again instead, at an acceleration whose junctions the breaks
    # can represent (A ulp(T) = 1e-4 V would not be), passes
    tr, via = plateau(V, 1e-6, 4.5e5, reversal=False)
    prob = problem(via, velocity=V, acceleration=A, jerk=1.0, lower=-1.0, upper=1.0)
    v = verify(tr, prob)
    assert v.ok, v.violations
