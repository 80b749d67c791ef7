"""The planner core on the report's PUMA 600 case, and its building blocks."""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from planner import plan, poly, verify
from planner.connections.c1 import is_feasible, min_time, next_feasible, profile
from planner.ocqs.layout import ClampedSpline, knot_positions, knot_times, via_knot
from planner.ocqs.pairs import peak_time
from planner.robots import puma_dh
from planner.wire import PlanRequest, plan_request
from tests.helpers.plans import plan_verified, puma_problem

ROOT = Path(__file__).resolve().parents[2]
VIA_DEG = [list(row) for row in puma_dh.TABLE1_VIA_DEG]
VEL, ACC, JERK = puma_dh.TABLE2_VELOCITY_DEG, puma_dh.TABLE2_ACCELERATION_DEG, puma_dh.TABLE2_JERK_DEG
TOPPRA_TIME = 14.378  # s, TOPP-RA 0.6.10 on a cubic-spline path through the same via-points (issue 2)
VA_BOUND = 11.253  # s, joint 4's five rest-to-rest stretches under v and a limits


@pytest.fixture(scope="module")
def constrained_plan():
    return plan_verified(puma_problem())


@pytest.fixture(scope="module")
def unconstrained_plan():
    return plan_verified(puma_problem("unconstrained"))


def test_puma_constrained_plan_passes_the_verifier(constrained_plan):
    v = constrained_plan.verification
    assert v.ok, v.violations
    for k in ("velocity", "acceleration", "jerk"):
        assert max(v.max_ratio[k]) <= 1 + 1e-9


def test_puma_constrained_plan_hits_via_points_at_shared_instants(constrained_plan):
    traj = constrained_plan.trajectory
    assert np.all(traj.via_times == traj.via_times[0])
    for j in range(6):
        pos = traj.evaluate(traj.via_times[j], 0)[:, j]
        assert np.abs(pos - np.deg2rad(VIA_DEG)[:, j]).max() < 1e-9


def test_puma_constrained_plan_beats_toppra(constrained_plan):
    assert constrained_plan.total_time < TOPPRA_TIME


def test_puma_lower_bound_is_joint4_rest_to_rest_sum(constrained_plan):
    assert max(constrained_plan.lower_bound_per_joint) == pytest.approx(VA_BOUND, abs=1e-3)
    assert constrained_plan.lower_bound >= max(constrained_plan.lower_bound_per_joint)
    assert int(np.argmax(constrained_plan.lower_bound_per_joint)) == 3
    assert constrained_plan.total_time >= constrained_plan.lower_bound


def test_puma_search_improves_on_the_initial_fit(constrained_plan):
    no_search = plan(puma_problem(search=False))
    assert no_search.verification.ok, no_search.verification.violations
    assert constrained_plan.total_time < no_search.total_time
    rows = constrained_plan.per_joint
    assert all(r.search_phases >= 2 and r.searched_paths > 1 for r in rows)
    assert all(r.minimized_time <= r.initial_time + 1e-9 or r.stop_pairs >= 0 for r in rows)


def test_unconstrained_mode_is_verified_and_not_slower(constrained_plan, unconstrained_plan):
    assert unconstrained_plan.verification.ok, unconstrained_plan.verification.violations
    assert unconstrained_plan.total_time <= constrained_plan.total_time
    assert unconstrained_plan.total_time <= 1.05 * unconstrained_plan.lower_bound


def test_trajectory_is_sampled_on_a_grid_that_ends_at_the_total_time(constrained_plan):
    s = constrained_plan.trajectory.sample(100)
    assert s["t"][0] == 0 and s["t"][-1] == pytest.approx(constrained_plan.total_time)
    assert np.all(np.isfinite(s["position"])) and s["position"].shape == (len(s["t"]), 6)
    # dense samples agree with the exact extrema: nothing exceeds the limits
    assert (np.abs(s["velocity"]) <= np.deg2rad(VEL) * (1 + 1e-9)).all()
    assert (np.abs(s["acceleration"]) <= np.deg2rad(ACC) * (1 + 1e-9)).all()


def test_clamped_spline_is_c2_and_at_rest_at_both_ends():
    via = np.deg2rad(np.array(VIA_DEG[:4], float))
    t = knot_times([1.0, 2.0, 1.5])
    pos, c = ClampedSpline(t).fit(knot_positions(via))
    h = np.diff(t)[:, None]
    for d, f in enumerate((lambda c, s: c[..., 0] + s * (c[..., 1] + s * (c[..., 2] + s * c[..., 3])),
                           lambda c, s: c[..., 1] + s * (2 * c[..., 2] + 3 * s * c[..., 3]),
                           lambda c, s: 2 * c[..., 2] + 6 * s * c[..., 3])):
        assert np.abs(f(c[:-1], h[:-1]) - f(c[1:], 0.0)).max() < 1e-12
        if d:
            assert np.abs(f(c[0], 0.0)).max() < 1e-12 and np.abs(f(c[-1], h[-1])).max() < 1e-12
    assert np.abs(pos[via_knot(np.arange(4), 4)] - via).max() < 1e-14


def test_layout_has_3n_knots_for_every_n():
    for n in (2, 3, 8):
        assert len(knot_times(np.ones(n - 1))) == 3 * n


def test_connection_min_time_is_feasible_and_nothing_shorter_is():
    rng = np.random.default_rng(7)
    for _ in range(500):
        V, A = rng.uniform(0.2, 3, 2)
        va, vb = rng.uniform(-V, V, 2)
        pa, pb = rng.uniform(-2, 2, 2)
        T = float(min_time(pa, va, pb, vb, V, A))
        assert is_feasible(T, pa, va, pb, vb, V, A)
        assert T < 1e-9 or not is_feasible(T * 0.99, pa, va, pb, vb, V, A)


def test_fixed_duration_connection_reaches_its_end_state_within_limits():
    rng = np.random.default_rng(8)
    for _ in range(500):
        V, A = rng.uniform(0.2, 3, 2)
        va, vb = rng.uniform(-V, V, 2)
        pa, pb = rng.uniform(-2, 2, 2)
        T = next_feasible(float(min_time(pa, va, pb, vb, V, A)) * rng.uniform(1, 4), pa, va, pb, vb, V, A)
        c = profile(T, pa, va, pb, vb, V, A)
        assert c.durations.sum() == pytest.approx(T, abs=1e-12)
        p, v = pa, va
        for d, cf in zip(c.durations, c.coeffs):
            assert cf[0] == pytest.approx(p, abs=1e-9) and cf[1] == pytest.approx(v, abs=1e-9)
            p, v = cf[0] + cf[1] * d + cf[2] * d * d, cf[1] + 2 * cf[2] * d
            assert abs(2 * cf[2]) <= A * (1 + 1e-12) and max(abs(cf[1]), abs(v)) <= V * (1 + 1e-9)
        assert (p, v) == pytest.approx((pb, vb), abs=1e-9)


def test_a_connection_duration_inside_a_gap_is_refused():
    # v_a = v_b = V = A = 1, D = 0.5: feasible durations are [0.5, 2 - sqrt 2] and [2 + sqrt 2, inf)
    args = (0.0, 1.0, 0.5, 1.0, 1.0, 1.0)
    assert is_feasible(0.55, *args) and not is_feasible(2.0, *args) and is_feasible(3.5, *args)
    assert next_feasible(2.0, *args) == pytest.approx(2 + np.sqrt(2))


def test_verifier_rejects_an_acceleration_above_the_limit(constrained_plan):
    traj = constrained_plan.trajectory
    j = 0
    p = int(np.argmax(np.abs(traj.coeffs[j][:, 2])))
    traj.coeffs[j][p, 2] *= 1.5
    try:
        v = verify(traj, constrained_plan.problem)
        assert not v.ok and any("acceleration" in x for x in v.violations)
    finally:
        traj.coeffs[j][p, 2] /= 1.5


def test_request_in_degrees_round_trips_to_a_verified_response():
    req = PlanRequest.model_validate(json.loads((ROOT / "examples" / "puma600_report.json").read_text()))
    resp = plan_request(req)
    assert resp.report.checks.ok
    assert resp.units == "deg" and len(resp.pieces) == 6
    # pieces are in degrees: joint 1 starts at 10 deg and ends at -50 deg
    assert resp.pieces[0][0].coeffs[0] == pytest.approx(10)
    last = resp.pieces[0][-1]
    s = last.t1 - last.t0
    assert sum(c * s ** k for k, c in enumerate(last.coeffs)) == pytest.approx(-50, abs=1e-7)
    # joint_trajectory is in radians
    assert resp.joint_trajectory.points[0].positions[0] == pytest.approx(np.deg2rad(10))


def test_command_line_prints_the_table():
    out = subprocess.run([sys.executable, "-m", "planner", "plan", str(ROOT / "examples" / "puma600_report.json"),
                          "--table"], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "joint1" in out.stdout and "lower bound" in out.stdout and "checks       ok" in out.stdout


def test_command_line_prints_the_refinement(tmp_path):
    req = json.loads((ROOT / "examples" / "puma600_report.json").read_text())
    req["refine"] = True
    f = tmp_path / "r.json"
    f.write_text(json.dumps(req))
    out = subprocess.run([sys.executable, "-m", "planner", "plan", str(f), "--table"], capture_output=True,
                         text=True, cwd=ROOT, timeout=120)
    assert out.returncode == 0, out.stderr
    line = next(x for x in out.stdout.splitlines() if x.startswith("refinement"))
    m = re.match(r"refinement +(\d+\.\d+) s -> (\d+\.\d+) s", line)
    assert m and float(m.group(1)) > 13.3 and float(m.group(2)) == pytest.approx(13.156, abs=1e-3), line
    assert "checks       ok" in out.stdout


def reference_peak_time(c, h, prefer_end: bool):
    """Section III.3 written out with numpy: the instant of the largest |velocity| of cubic c
    on [0, h], ties (within a relative 1e-12) to the end (``prefer_end``) or to the start,
    i.e. to the via-point side, so that a flat cubic vanishes."""
    h = np.broadcast_to(h, c.shape[:-1])
    tv = poly.velocity_vertex(c)
    tv = np.where((tv > 0.0) & (tv < h), tv, np.where(prefer_end, h, 0.0))
    cands = [h, tv, np.zeros_like(h)] if prefer_end else [np.zeros_like(h), tv, h]
    vals = np.stack([np.abs(poly.velocity(c, t)) for t in cands])
    vmax = vals.max(axis=0)
    first = np.argmax(vals >= vmax * (1.0 - 1e-12), axis=0)
    return np.choose(first, cands)


def test_the_compiled_peak_time_is_the_vectorised_reference():
    """The pairs' compiled kernel contracts every pair at its cubics' velocity peaks
    (section III.3); it agrees with the reference above on random cubics, flat ones (ties)
    and peaks at either end."""
    rng = np.random.default_rng(3)
    c = rng.normal(size=(500, 4))
    c[:50, 2:] = 0.0  # constant velocity: every instant ties
    c[50:100, 1:] = 0.0  # at rest throughout
    h = rng.uniform(0.01, 3.0, 500)
    for prefer_end in (True, False):
        ref = reference_peak_time(c, h, prefer_end)
        got = np.array([peak_time(c[i], h[i], prefer_end) for i in range(len(c))])
        assert np.array_equal(got, ref)
