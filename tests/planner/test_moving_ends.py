"""A robot already moving: start and end states (``start_state`` / ``end_state``).

The splice: plan the report's case, take its state at t = 2, 5 and 9 s and plan the
remaining via-points from it; every plan verified (the verifier checks the boundary states);
the lower bound with moving ends below every verified plan; random boundary states planned
or refused naming the field, never a plan that leaves a limit."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

import planner.refine as refine_pkg
from planner.errors import InvalidProblem, PlannerError
from planner.plan import plan
from planner.wire import PUMA_EXAMPLE, PlanRequest, plan_request
from tests.helpers.plans import assert_verified
from tests.helpers.responses import assert_pieces_verified


def _original(continuity: str):
    body = copy.deepcopy(PUMA_EXAMPLE)
    body.update(continuity=continuity, sample_rate=0, dynamics=False)
    req = PlanRequest.model_validate(body)
    return req, plan(req.to_problem())


def _splice(req, result, ts: float) -> tuple[dict, np.ndarray]:
    """The request of the remaining via-points from the state of ``result`` at ts (rad)."""
    tr, problem = result.trajectory, req.to_problem()
    t = np.array([ts])
    q, v, a = (tr.evaluate(t, k)[0] for k in range(3))
    rest = np.flatnonzero(tr.via_times[0] > ts)
    lim = problem.limits
    body = {"robot": "puma600", "units": "rad", "continuity": req.continuity, "dynamics": False, "sample_rate": 0,
            "via_points": np.vstack([q, problem.via_points[rest]]).tolist(),
            "limits": {"velocity": lim.velocity.tolist(), "acceleration": lim.acceleration.tolist(),
                       "jerk": lim.jerk.tolist()},
            "start_state": {"velocity": v.tolist(), "acceleration": a.tolist()}}
    return body, np.stack([q, v, a])


@pytest.mark.parametrize("continuity", ["C1", "C2"])
@pytest.mark.parametrize("ts", [2.0, 5.0, 9.0])
def test_a_plan_spliced_at_a_moving_state_is_continuous_and_verified(continuity, ts):
    req, original = _original(continuity)
    assert_verified(original)
    body, state = _splice(req, original, ts)
    spliced_req = PlanRequest.model_validate(body)
    resp = plan_request(spliced_req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert_pieces_verified(resp.model_dump(mode="json"), spliced_req)
    # at the splice: position and velocity (and, in C2, the acceleration) continuous to 1e-9
    start = np.array([[p.coeffs[k] * (1 if k < 2 else 2) for k in range(3)] for p in (j[0] for j in resp.pieces)]).T
    scale = np.maximum(np.abs(state), 1.0)
    rows = 3 if continuity == "C2" else 2
    np.testing.assert_array_less(np.abs(start[:rows] - state[:rows]) / scale[:rows], 1e-9)
    # the bound with a moving start is below the plan (a theorem; the plan is verified)
    assert resp.report.lower_bound <= resp.total_time
    remaining = original.trajectory.total_time - ts
    # finishing the original plan is itself a plan from this state: the bound is below it too
    assert resp.report.lower_bound <= remaining * (1 + 1e-12)


def test_the_moving_bound_is_the_rest_bound_at_rest():
    req, original = _original("C1")
    body, _ = _splice(req, original, 0.0)
    body["via_points"] = body["via_points"][1:]
    body["via_points"].insert(0, req.to_problem().via_points[0].tolist())
    rest = plan_request(PlanRequest.model_validate({**body, "start_state": None}))
    zero = plan_request(PlanRequest.model_validate({**body, "start_state": {"velocity": [0.0] * 6}}))
    assert zero.total_time == rest.total_time and zero.report.lower_bound == rest.report.lower_bound


@pytest.mark.parametrize("state, field", [
    ({"start_state": {"velocity": [2.0, 0, 0, 0, 0, 0]}}, "start_state.velocity"),  # above V (1.745 rad/s)
    ({"start_state": {"acceleration": [0, 0, 0, 0, 0, 50.0]}}, "start_state.acceleration"),
    ({"end_state": {"velocity": [0, 0, 0, 1.0]}}, "end_state.velocity"),  # 4 values for 6 joints
])
def test_a_state_beyond_a_limit_is_a_422_naming_it(state, field):
    body = {**_rad_example(), **state}
    with pytest.raises((ValidationError, InvalidProblem)) as exc:
        PlanRequest.model_validate(body).to_problem()
    assert field in str(exc.value)


def test_a_state_that_cannot_stop_before_a_bound_is_a_422_naming_it():
    # 0.05 rad above the lower bound, moving down at 1 rad/s under A = 1: it needs 0.5 rad to stop
    body = {"robot": None, "via_points": [[0.0], [1.0]], "sample_rate": 0,
            "limits": {"velocity": [1.0], "acceleration": [1.0], "jerk": [10.0],
                       "position": {"lower": [-0.05], "upper": [2.0]}},
            "start_state": {"velocity": [-1.0]}}
    with pytest.raises(InvalidProblem, match="cannot stop") as exc:
        PlanRequest.model_validate(body).to_problem()
    assert exc.value.field == "start_state.velocity"
    body["start_state"]["velocity"] = [-0.3]  # 0.045 rad to stop: it plans, and dips below 0 first
    req = PlanRequest.model_validate(body)
    resp = plan_request(req)
    assert resp.report.checks.ok and resp.report.checks.position_range[0][0] < 0.0
    assert_pieces_verified(resp.model_dump(mode="json"), req)


def _rad_example() -> dict:
    req = PlanRequest.model_validate(PUMA_EXAMPLE)
    p = req.to_problem()
    return {"robot": "puma600", "units": "rad", "via_points": p.via_points.tolist(), "dynamics": False,
            "sample_rate": 0, "limits": {"velocity": p.limits.velocity.tolist(),
                                         "acceleration": p.limits.acceleration.tolist(),
                                         "jerk": p.limits.jerk.tolist()}}


needs_casadi = pytest.mark.skipif(not refine_pkg.available(), reason="the optional 'refine' extra (casadi) is missing")


@needs_casadi
@pytest.mark.parametrize("continuity", ["C1", "C2"])
@pytest.mark.parametrize("ts", [2.0, 5.0])
def test_refine_from_a_moving_state_keeps_the_state_and_is_never_slower(continuity, ts):
    req, original = _original(continuity)
    body, state = _splice(req, original, ts)
    ocqs = plan_request(PlanRequest.model_validate(body))
    refined_req = PlanRequest.model_validate({**body, "refine": True})
    refined = plan_request(refined_req)
    assert refined.report.checks.ok, refined.report.checks.violations
    assert_pieces_verified(refined.model_dump(mode="json"), refined_req)  # the verifier checks the start state
    rep = refined.report.refine
    assert refined.total_time <= ocqs.total_time
    # refined, or OCQS's plan already at the lower bound (C1 from t = 5 s: 8.389826 s against
    # 8.389826 s, the spline states' plan)
    assert rep.kept == "refined" or ocqs.total_time <= ocqs.report.lower_bound * (1 + 1e-6), rep.reason
    assert rep.dilation == 1.0  # a moving state is never dilated
    start = np.array([[p.coeffs[k] * (1 if k < 2 else 2) for k in range(3)] for p in (j[0] for j in refined.pieces)]).T
    rows = 3 if continuity == "C2" else 2
    np.testing.assert_array_less(np.abs(start[:rows] - state[:rows]) / np.maximum(np.abs(state[:rows]), 1.0), 1e-9)
    assert refined.report.lower_bound <= refined.total_time


@needs_casadi
def test_refine_to_a_moving_end_state_arrives_in_that_state():
    body = {**_rad_example(), "refine": True, "continuity": "C2",
            "end_state": {"velocity": [0.2, -0.1, 0.0, 0.3, 0.0, -0.2], "acceleration": [0.5, 0, 0, -0.5, 0, 0]}}
    req = PlanRequest.model_validate(body)
    resp = plan_request(req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert resp.report.refine.kept == "refined"
    assert_pieces_verified(resp.model_dump(mode="json"), req)
    end = np.array([[np.polyval(np.polyder(np.asarray(p.coeffs)[::-1], k), p.t1 - p.t0) for k in (1, 2)]
                    for p in (j[-1] for j in resp.pieces)]).T
    np.testing.assert_allclose(end[0], body["end_state"]["velocity"], atol=1e-9)
    np.testing.assert_allclose(end[1], body["end_state"]["acceleration"], atol=1e-9)


@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_unconstrained_to_a_moving_end_ends_every_joint_at_once_in_its_state(continuity):
    # unconstrained: each joint's via instants are its own, but none may wait at rest at the
    # end when its end state moves: the spare time goes onto its connections
    body = {**_rad_example(), "mode": "unconstrained", "continuity": continuity,
            "end_state": {"velocity": [0.2, -0.1, 0.0, 0.3, 0.0, -0.2],
                          "acceleration": [0.5, 0, 0, -0.5, 0, 0] if continuity == "C2" else None}}
    req = PlanRequest.model_validate(body)
    resp = plan_request(req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert_pieces_verified(resp.model_dump(mode="json"), req)
    moving = np.array(body["end_state"]["velocity"]) != 0
    assert not any(j[-1].kind == "dwell" for j, m in zip(resp.pieces, moving) if m)
    assert len({round(j[-1].t1, 9) for j in resp.pieces}) == 1
    end_v = [np.polyval(np.polyder(np.asarray(j[-1].coeffs)[::-1]), j[-1].t1 - j[-1].t0) for j in resp.pieces]
    np.testing.assert_allclose(end_v, body["end_state"]["velocity"], atol=1e-9)
    assert not np.allclose(np.asarray(resp.via_times)[:, 1], np.asarray(resp.via_times)[0, 1])  # unconstrained


def _random_states_case(data, continuity, mode, refine=False):
    N = 3
    V, A, J = np.array([1.0, 2.0, 0.5]), np.array([2.0, 1.0, 3.0]), np.array([10.0, 5.0, 20.0])
    via = np.array(data.draw(st.lists(st.lists(st.floats(-2, 2), min_size=N, max_size=N), min_size=2, max_size=5)))
    frac = st.floats(-1.0, 1.0)
    v0 = np.array(data.draw(st.lists(frac, min_size=N, max_size=N))) * V
    a0 = np.array(data.draw(st.lists(frac, min_size=N, max_size=N))) * A
    v1 = np.array(data.draw(st.lists(frac, min_size=N, max_size=N))) * V
    a1 = np.array(data.draw(st.lists(frac, min_size=N, max_size=N))) * A
    body = {"robot": None, "via_points": via.tolist(), "mode": mode, "continuity": continuity, "sample_rate": 0,
            "limits": {"velocity": V.tolist(), "acceleration": A.tolist(), "jerk": J.tolist(),
                       "position": {"lower": [-3.0] * N, "upper": [3.0] * N}},
            "start_state": {"velocity": v0.tolist(), "acceleration": a0.tolist()},
            "end_state": {"velocity": v1.tolist(), "acceleration": a1.tolist()}, "refine": refine}
    try:
        req = PlanRequest.model_validate(body)
        resp = plan_request(req)
    except (ValidationError, PlannerError) as exc:
        text = str(exc)
        assert any(f in text for f in ("start_state", "end_state", "via_points")), text
        return
    assert resp.report.checks.ok, resp.report.checks.violations
    assert_pieces_verified(resp.model_dump(mode="json"), req)
    assert resp.report.lower_bound <= resp.total_time
    if refine:  # never slower than OCQS's own plan of the same request
        assert resp.report.refine.refined_time > 0.0 or resp.report.refine.reason
        assert resp.total_time <= resp.report.refine.ocqs_time


STATES = dict(data=st.data(), continuity=st.sampled_from(["C1", "C2"]),
              mode=st.sampled_from(["constrained", "unconstrained"]))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**STATES)
def test_random_boundary_states_plan_verified_or_are_refused_naming_the_field(data, continuity, mode):
    _random_states_case(data, continuity, mode)


@needs_casadi
@settings(max_examples=6, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**STATES)
def test_random_boundary_states_refined_are_verified_and_never_slower(data, continuity, mode):
    _random_states_case(data, continuity, mode, refine=True)


@needs_casadi
@pytest.mark.slow
@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**STATES)
def test_many_random_boundary_states_refined(data, continuity, mode):
    _random_states_case(data, continuity, mode, refine=True)


@pytest.mark.parametrize("timing", [{"min_duration": 30.0}, {"duration_quantum": 0.004}])
def test_a_timing_from_a_moving_start_holds_the_end_and_keeps_the_start_state(timing):
    # a uniform slow-down (t -> c t) would divide the start velocity by c: the plan holds its
    # last via-point at rest instead
    req, original = _original("C1")
    body, state = _splice(req, original, 2.0)
    timed_req = PlanRequest.model_validate({**body, "timing": timing})
    resp = plan_request(timed_req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert_pieces_verified(resp.model_dump(mode="json"), timed_req)
    rep = resp.report.timing
    assert rep.dilation == 1.0 and rep.dwell > 0.0
    if "min_duration" in timing:
        assert resp.total_time == 30.0
    else:
        k = round(resp.total_time / 0.004)
        assert abs(resp.total_time - k * 0.004) <= 1e-12 and k * 0.004 >= rep.planned_time
    assert all(j[-1].kind == "dwell" for j in resp.pieces)


def test_a_timing_with_a_moving_end_is_a_422_naming_timing():
    body = {**_rad_example(), "end_state": {"velocity": [0.1] * 6}, "timing": {"min_duration": 30.0}}
    with pytest.raises((ValidationError, InvalidProblem)) as exc:
        PlanRequest.model_validate(body)
    assert "timing" in str(exc.value) and "end at rest" in str(exc.value)


@pytest.mark.slow
@settings(max_examples=2000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(**STATES)
def test_many_random_boundary_states(data, continuity, mode):
    _random_states_case(data, continuity, mode)


def test_a_state_below_the_plans_time_resolution_is_a_422_naming_it():
    # found by hypothesis: joint 3 holds still and ends at v = 1.5e-36 (A = 3): the ramp to
    # it lasts 5e-37 s, which no break time near t = 2 s resolves; the plan dipped 9.5e-74
    # back and ended there, a miss of the whole distance the state carries
    body = {"robot": None, "via_points": [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]], "sample_rate": 0,
            "limits": {"velocity": [1.0, 2.0, 0.5], "acceleration": [2.0, 1.0, 3.0], "jerk": [10.0, 5.0, 20.0],
                       "position": {"lower": [-3.0] * 3, "upper": [3.0] * 3}},
            "end_state": {"velocity": [0.0, 0.0, 1.5137799775496582e-36]}}
    with pytest.raises((ValidationError, InvalidProblem)) as exc:
        plan_request(PlanRequest.model_validate(body))
    assert "end_state.velocity" in str(exc.value) and "too small" in str(exc.value)
    # the same state on a joint that moves is negligible against its range: planned and verified
    body["via_points"] = [[0.0, 0.0, 0.0], [0.0, 1.0, 1.0]]
    req = PlanRequest.model_validate(body)
    resp = plan_request(req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert_pieces_verified(resp.model_dump(mode="json"), req)


# ---- a reversal within the via tolerance of a moving end (docs/ALGORITHM.md, "Lower bound") ------

def _moving_case(via, v0, v1, continuity, V=None, A=None):
    N = len(via[0])
    V = [1.0] * N if V is None else V
    A = [1.0] * N if A is None else A
    body = {"robot": None, "via_points": via, "continuity": continuity, "sample_rate": 0,
            "limits": {"velocity": V, "acceleration": A, "jerk": [10.0] * N,
                       "position": {"lower": [-3.0] * N, "upper": [3.0] * N}},
            "start_state": {"velocity": v0}, "end_state": {"velocity": v1}}
    req = PlanRequest.model_validate(body)
    resp = plan_request(req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert_pieces_verified(resp.model_dump(mode="json"), req)
    return resp


@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_a_reversal_within_the_tolerance_of_a_moving_start_gives_no_stop(continuity):
    # 0 -> 1e-12 -> -1 from v0 = -0.5: the plan runs straight down (1.625 s in C1), while the
    # bounds took the 1e-12 reversal as a stop and claimed 3.207 s
    resp = _moving_case([[0.0], [1e-12], [-1.0]], [-0.5], [0.0], continuity)
    assert resp.report.lower_bound <= resp.total_time
    if continuity == "C1":
        assert resp.total_time == pytest.approx(1.625, abs=1e-6)
        assert resp.report.lower_bound == pytest.approx(1.625, rel=1e-6)  # still tight


def test_a_window_that_can_take_no_time_claims_none():
    # found by the slow random boundary states: joint 2 passes 0 then 1.6e-82 (within its
    # tolerance) and joint 3 ends moving at its via value; a plan that passes the last two
    # via-points at one instant takes 2.0 s, the coupled windows claimed 2.055 s (joint 3's
    # last window "stops first", as if its end lay ahead)
    resp = _moving_case([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 1.5571987252187962e-82, 0.0]],
                        [0.0, 0.0, 0.0], [0.0, 0.0, -0.5], "C1", V=[1.0, 2.0, 0.5], A=[2.0, 1.0, 3.0])
    assert resp.total_time == pytest.approx(2.0, abs=1e-9)
    assert resp.report.lower_bound <= resp.total_time


@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_a_joint_whose_via_points_barely_differ_keeps_the_speed_of_its_moving_start(continuity):
    # found by the random torque-binding problems: joint 6 spans 5e-7 rad between its
    # via-points and starts at 0.75 rad/s; the planner's representable limits took its range
    # as 5e-7 rad (V -> 0.018 rad/s) and refused its own start state, naming start_state.
    # Its range is what the start carries it too (v^2 / A and more).
    resp = _moving_case([[-2.5, -2.5], [2.5, -2.4999995], [-2.5, -2.5]], [0.75, 0.75], [0.0, 0.0], continuity,
                        V=[1.5, 1.5], A=[3.0, 3.0])
    assert resp.report.checks.max_ratio.velocity[1] <= 1.0
