"""The edge cases a new user reached, each through the command line and the service.

Each request below once crashed, was refused although feasible, passed a violation, flagged
a correct plan, or reported a "lower bound" above a verified plan. Every plan here is judged
by the verifier: the service's and the command line's ``report.checks``, and the verifier run
again on the pieces of the response.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner.checks.verify import verify
from planner.errors import InternalError, PlannerError
from planner.robots import PUMA600
from planner.trajectory import Trajectory
from planner.wire import PUMA_EXAMPLE, PlanRequest, plan_request
from tests.helpers.browser import app_with_client
from tests.helpers.responses import assert_pieces_verified

ZEROS = [0, 0, 0, 0, 0, 0]


def six(first, rest=1):
    return [first] + [rest] * 5


CASES = {
    # 1: the C2 bound came out above a verified refined plan (7.175 s against 6.238 s)
    "c2_bound": {"via_points": [ZEROS, six(1, 0), six(-1, 0)], "continuity": "C2", "refine": True,
                 "dynamics": False, "limits": {"velocity": six(1), "acceleration": six(100), "jerk": six(1)}},
    # 2: a C2 stretch longer than Ruckig's duration cap (10,000 s): ValueError -101
    "c2_long": {"via_points": [ZEROS, six(1, 0)], "continuity": "C2", "dynamics": False, "sample_rate": 0,
                "limits": {"velocity": six(1e-4, 1e-4), "acceleration": six(1), "jerk": six(1)}},
    # 5: a correct C2 plan at high jerk flagged for an acceleration jump of 1.4e-8 A
    "c2_high_jerk": {"units": "deg", "via_points": [ZEROS, six(6, 0), six(15, 0)], "continuity": "C2",
                     "dynamics": False, "limits": {"velocity": [100, 50, 50, 50, 50, 50],
                                                   "acceleration": [20, 50, 50, 50, 50, 50],
                                                   "jerk": [300000, 50, 50, 50, 50, 50]}},
    # 6: a feasible unconstrained C2 problem refused ("no jerk-limited connection")
    "c2_unconstrained": {"via_points": [[0.0148, 0.0112, 0, 0, 0, 0], [0.0147, 0.0228, 0, 0, 0, 0],
                                        [0.0101, -0.0107, 0, 0, 0, 0]],
                         "mode": "unconstrained", "continuity": "C2", "dynamics": False,
                         "limits": {"velocity": [1, 20, 1, 1, 1, 1], "acceleration": [100, 1e5, 1, 1, 1, 1],
                                    "jerk": [1e5, 2000, 1, 1, 1, 1]}},
    # 7: a velocity jump from +V to -V passed the verifier (V = 1e-6, A = 1e6, 9e5 s)
    "velocity_jump": {"via_points": [ZEROS, six(0.5, 0), six(0.1, 0)], "dynamics": False, "sample_rate": 0,
                      "limits": {"velocity": six(1e-6), "acceleration": six(1e6), "jerk": six(1)}},
}


def long_program(n: int = 180) -> dict:
    """3: two joints, joint 1 moves 0.01 rad between via-points 1 and 2 and then holds still,
    joint 2 a random walk; infinite position bounds (given as huge finite ones on the wire)."""
    j2 = np.cumsum(np.random.default_rng(0).normal(0, 0.12, n))
    j1 = np.zeros(n)
    j1[2:] = 0.01
    return {"robot": None, "via_points": np.c_[j1, j2].tolist(), "dynamics": False, "sample_rate": 0,
            "limits": {"velocity": [1.6, 2.2], "acceleration": [0.7, 1.5], "jerk": [1.0, 1.3],
                       "position": {"lower": [-1e9, -1e9], "upper": [1e9, 1e9]}}}


def puma_walk(n: int, seed: int = 1) -> dict:
    """A 6-joint random walk clipped at the PUMA's ranges, Table 2 limits (rad)."""
    rng = np.random.default_rng(seed)
    lo, hi = PUMA600.lower, PUMA600.upper
    via = np.clip(np.cumsum(rng.normal(0, 0.3, (n, 6)), axis=0), lo, hi)
    lim = {k: (np.deg2rad(PUMA_EXAMPLE["limits"][k])).tolist() for k in ("velocity", "acceleration", "jerk")}
    return {"via_points": via.tolist(), "dynamics": False, "sample_rate": 0, "limits": lim}


def verified_response(body: dict):
    """The response of ``body`` through the library's request path, verified twice: its
    own checks and the verifier on the pieces as the response gives them (request units)."""
    req = PlanRequest.model_validate(body)
    resp = plan_request(req)
    assert resp.report.checks.ok, resp.report.checks.violations
    assert_pieces_verified(resp.model_dump(mode="json"), req)
    return resp


def run_cli(tmp_path, body: dict, *args: str) -> subprocess.CompletedProcess:
    path = tmp_path / "request.json"
    path.write_text(json.dumps(body))
    return subprocess.run([sys.executable, "-m", "planner", "plan", str(path), *args], capture_output=True,
                          text=True, timeout=600)


def cli_plan(tmp_path, body: dict) -> dict:
    proc = run_cli(tmp_path, body)
    assert proc.returncode == 0, proc.stderr[-2000:]
    out = json.loads(proc.stdout)
    assert out["report"]["checks"]["ok"], out["report"]["checks"]["violations"]
    assert_pieces_verified(out, PlanRequest.model_validate(body))
    return out


async def api_plan(body: dict) -> dict:
    async with app_with_client() as (_app, client):
        r = await client.post("/plan", json=body)
    assert r.status_code == 200, r.text[:2000]
    out = r.json()
    assert out["report"]["checks"]["ok"], out["report"]["checks"]["violations"]
    assert_pieces_verified(out, PlanRequest.model_validate(body))
    return out


@pytest.fixture
def anyio_backend():
    return "asyncio"


# ---- 1. the C2 lower bound is a bound --------------------------------------------------


def test_c2_bound_is_below_the_verified_refined_plan():
    resp = verified_response(CASES["c2_bound"])
    assert resp.report.refine.kept == "refined"
    assert resp.report.lower_bound <= resp.total_time * (1 + 1e-12)
    assert resp.report.gap >= 1.0 - 1e-12


def test_c2_bound_without_refine_does_not_claim_an_optimality_the_refinement_disproves():
    body = dict(CASES["c2_bound"], refine=False)
    plain = verified_response(body)
    refined = verified_response(CASES["c2_bound"])
    assert plain.report.lower_bound <= refined.total_time * (1 + 1e-12)


def test_c2_bound_never_rises_when_a_limit_is_loosened():
    tight = dict(CASES["c2_bound"], refine=False, limits=dict(CASES["c2_bound"]["limits"], acceleration=six(10)))
    loose = dict(CASES["c2_bound"], refine=False)  # joint 1's acceleration limit 100
    b_tight = verified_response(tight).report.lower_bound
    b_loose = verified_response(loose).report.lower_bound
    assert b_loose <= b_tight * (1 + 1e-12)


def test_c2_bound_case_through_the_cli(tmp_path):
    out = cli_plan(tmp_path, CASES["c2_bound"])
    assert out["report"]["lower_bound"] <= out["total_time"] * (1 + 1e-12)


@pytest.mark.anyio
async def test_c2_bound_case_through_the_service():
    out = await api_plan(CASES["c2_bound"])
    assert out["report"]["lower_bound"] <= out["total_time"] * (1 + 1e-12)


# ---- 2. C2 stretches beyond Ruckig's duration range ------------------------------------


def test_c2_stretch_of_hours_plans_and_verifies():
    resp = verified_response(CASES["c2_long"])
    assert resp.total_time >= 1e4  # 1 rad at 1e-4 rad/s
    assert resp.total_time <= 1e4 * (1 + 1e-4)


def test_c2_stretch_of_hours_through_the_cli(tmp_path):
    out = cli_plan(tmp_path, CASES["c2_long"])
    assert out["total_time"] >= 1e4


@pytest.mark.anyio
async def test_c2_stretch_of_hours_through_the_service():
    out = await api_plan(CASES["c2_long"])
    assert out["total_time"] >= 1e4


@pytest.mark.anyio
async def test_c2_stretch_of_hours_sampled_at_100_hz_is_a_422_naming_sample_rate():
    body = dict(CASES["c2_long"], sample_rate=100)
    async with app_with_client() as (_app, client):
        r = await client.post("/plan", json=body)
    assert r.status_code == 422, r.text[:500]
    assert "sample_rate" in r.text


# ---- 3. long C1 programs with a joint that holds still ---------------------------------


def test_long_c1_program_with_a_joint_that_holds_still_plans_and_verifies():
    resp = verified_response(long_program(180))
    assert resp.total_time >= resp.report.lower_bound


def test_long_c1_program_through_the_cli(tmp_path):
    cli_plan(tmp_path, long_program(180))


@pytest.mark.anyio
async def test_six_joint_random_walk_clipped_at_the_puma_ranges_through_the_service():
    await api_plan(puma_walk(200))


# ---- 4. theta_div defaults to 10 degrees whatever the units ----------------------------


def puma_in_rad() -> dict:
    body = json.loads(json.dumps(PUMA_EXAMPLE))
    f = math.pi / 180
    body["units"] = "rad"
    body["via_points"] = [[x * f for x in row] for row in body["via_points"]]
    for k in ("velocity", "acceleration", "jerk"):
        body["limits"][k] = [x * f for x in body["limits"][k]]
    body["search"] = {"enabled": True, "tol": 0.01, "spline_states": False}  # the search's own plan
    body["dynamics"] = False
    body["sample_rate"] = 0
    return body


def test_default_theta_div_is_ten_degrees_in_rad_and_in_deg():
    rad = verified_response(puma_in_rad())
    deg_body = dict(PUMA_EXAMPLE, dynamics=False, sample_rate=0,
                    search={"enabled": True, "tol": 0.01, "spline_states": False})
    deg = verified_response(deg_body)
    assert abs(rad.total_time - deg.total_time) <= 1e-9 * deg.total_time
    assert rad.total_time == pytest.approx(13.921, abs=5e-4)  # the report's case (docs/REPRODUCTION.md)


def test_default_theta_div_through_the_cli(tmp_path):
    out = cli_plan(tmp_path, puma_in_rad())
    assert out["total_time"] == pytest.approx(13.921, abs=5e-4)


@pytest.mark.anyio
async def test_default_theta_div_through_the_service():
    out = await api_plan(puma_in_rad())
    assert out["total_time"] == pytest.approx(13.921, abs=5e-4)


# ---- 5. no false alarm at high jerk ----------------------------------------------------


def test_c2_plan_at_high_jerk_is_not_flagged():
    verified_response(CASES["c2_high_jerk"])


def test_c2_plan_at_high_jerk_through_the_cli(tmp_path):
    cli_plan(tmp_path, CASES["c2_high_jerk"])


@pytest.mark.anyio
async def test_c2_plan_at_high_jerk_through_the_service():
    await api_plan(CASES["c2_high_jerk"])


# ---- 6. a feasible kinematic problem is never refused ----------------------------------


def test_unconstrained_c2_problem_plans_no_slower_than_constrained():
    un = verified_response(CASES["c2_unconstrained"])
    con = verified_response(dict(CASES["c2_unconstrained"], mode="constrained"))
    assert un.total_time <= con.total_time * (1 + 1e-9)
    assert con.total_time == pytest.approx(0.1317, abs=1e-3)


def test_unconstrained_c2_problem_through_the_cli(tmp_path):
    cli_plan(tmp_path, CASES["c2_unconstrained"])


@pytest.mark.anyio
async def test_unconstrained_c2_problem_through_the_service():
    await api_plan(CASES["c2_unconstrained"])


# ---- 7. a velocity jump of the size of V is caught; the plan has none -------------------


def velocity_jumps(out: dict, joint: int) -> np.ndarray:
    """|v| changes at the junctions of one joint's pieces, from the response itself."""
    ps = out["pieces"][joint]
    ends = [p["coeffs"][1] + (p["t1"] - p["t0"]) * (2 * p["coeffs"][2] + 3 * (p["t1"] - p["t0"]) * p["coeffs"][3])
            for p in ps[:-1]]
    starts = [p["coeffs"][1] for p in ps[1:]]
    return np.abs(np.array(ends) - np.array(starts))


def test_extreme_limit_ratio_plans_without_a_velocity_jump():
    resp = verified_response(CASES["velocity_jump"])
    out = resp.model_dump(mode="json")
    assert velocity_jumps(out, 0).max() <= 1e-7 * 1e-6  # a tiny fraction of V
    assert resp.total_time <= resp.report.lower_bound * (1 + 1e-4)


def test_extreme_limit_ratio_through_the_cli(tmp_path):
    out = cli_plan(tmp_path, CASES["velocity_jump"])
    assert velocity_jumps(out, 0).max() <= 1e-13


@pytest.mark.anyio
async def test_extreme_limit_ratio_through_the_service():
    out = await api_plan(CASES["velocity_jump"])
    assert velocity_jumps(out, 0).max() <= 1e-13


def test_verifier_catches_a_reversal_without_its_ramp_at_that_scale():
    """The plan of case 7 with its reversal ramp cut out (the velocity steps from +V to -V):
    the verifier must say so."""
    resp = verified_response(CASES["velocity_jump"])
    req = PlanRequest.model_validate(CASES["velocity_jump"])
    out = resp.model_dump(mode="json")
    j = out["pieces"][0]
    t_rev = out["via_times"][0][1]
    breaks = np.array([j[0]["t0"]] + [p["t1"] for p in j])
    coeffs = np.array([p["coeffs"] for p in j])
    # joint 1 at +V until the via-point, at -V from there, positions matching at t_rev
    V = 1e-6
    new_b = np.array([0.0, t_rev, breaks[-1]])
    c0 = np.array([0.0, V, 0.0, 0.0])
    c1 = np.array([0.5, -V, 0.0, 0.0])
    others = [(np.array([p["t0"] for p in pj] + [pj[-1]["t1"]]), np.array([p["coeffs"] for p in pj]))
              for pj in out["pieces"][1:]]
    del coeffs
    traj = Trajectory([new_b] + [b for b, _ in others], [np.array([c0, c1])] + [c for _, c in others],
                      [["cubic", "cubic"]] + [["dwell"] * len(c) for _, c in others],
                      np.array(out["via_times"]), out["joint_names"])
    check = verify(traj, req.to_problem())
    assert not check.ok
    assert any("velocity jumps" in v for v in check.violations), check.violations


# ---- 8. wrong types are refused, not coerced -------------------------------------------


BAD_TYPES = [
    ("via_points", lambda b: b["via_points"][1].__setitem__(0, "0.1")),
    ("via_points", lambda b: b["via_points"][1].__setitem__(0, True)),
    ("limits", lambda b: b["limits"]["velocity"].__setitem__(2, "1")),
    ("limits", lambda b: b["limits"]["jerk"].__setitem__(0, False)),
    ("sample_rate", lambda b: b.__setitem__("sample_rate", "100")),
    ("refine", lambda b: b.__setitem__("refine", "true")),
    ("search", lambda b: b["search"].__setitem__("theta_div", "10")),
]


def bad_body(mutate) -> dict:
    body = json.loads(json.dumps(PUMA_EXAMPLE))
    body["dynamics"] = False
    mutate(body)
    return body


@pytest.mark.parametrize("field,mutate", BAD_TYPES)
def test_wrong_types_are_refused_naming_the_field_by_the_cli(tmp_path, field, mutate):
    proc = run_cli(tmp_path, bad_body(mutate))
    assert proc.returncode == 2, proc.stdout[-500:]
    assert field in proc.stderr


@pytest.mark.anyio
@pytest.mark.parametrize("field,mutate", BAD_TYPES)
async def test_wrong_types_are_refused_naming_the_field_by_the_service(field, mutate):
    async with app_with_client() as (_app, client):
        r = await client.post("/plan", json=bad_body(mutate))
    assert r.status_code == 422, r.text[:500]
    locs = [e["loc"] for e in r.json()["detail"]]
    assert any(len(loc) > 1 and loc[1] == field for loc in locs), locs


# ---- no valid-schema request gets a 500 -------------------------------------------------


def edge_bodies():
    """Valid-schema requests at the edges: limits over decades, tiny and huge moves, holds,
    both modes and continuities; robot null so any joint count goes."""
    decade = st.floats(-6, 6).map(lambda e: float(10.0 ** e))

    @st.composite
    def body(draw):
        N = draw(st.integers(1, 4))
        n = draw(st.integers(2, 7))
        scale = draw(st.sampled_from([1e-9, 1e-3, 1.0, 1e3]))
        via = draw(st.lists(st.lists(st.floats(-1, 1), min_size=N, max_size=N), min_size=n, max_size=n))
        via = (np.asarray(via) * scale)
        if draw(st.booleans()):  # one joint holds still after its first move
            via[2:, 0] = via[min(2, n - 1), 0]
        return {"robot": None, "via_points": via.tolist(), "dynamics": False, "sample_rate": 0,
                "mode": draw(st.sampled_from(["constrained", "unconstrained"])),
                "continuity": draw(st.sampled_from(["C1", "C2"])),
                "search": {"enabled": draw(st.booleans())},
                "limits": {k: draw(st.lists(decade, min_size=N, max_size=N)) for k in ("velocity", "acceleration",
                                                                                     "jerk")}}
    return body()


@pytest.mark.anyio
async def test_no_valid_schema_request_at_the_edges_gets_a_500():
    seen = []
    async with app_with_client(plan_time_budget=20.0) as (_app, client):
        @settings(max_examples=25, deadline=None, derandomize=True,
                  suppress_health_check=list(HealthCheck))
        @given(edge_bodies())
        def collect(body):
            seen.append(body)

        collect()
        for body in seen:
            r = await client.post("/plan", json=body)
            assert r.status_code in (200, 422, 503), (r.status_code, r.text[:1000], body)
            if r.status_code == 200:
                assert r.json()["report"]["checks"]["ok"], (r.json()["report"]["checks"]["violations"], body)
            elif r.status_code == 422:
                assert "the planner failed" not in r.text, (r.text[:1000], body)  # an InternalError is a bug


def test_an_exception_inside_the_planner_is_an_internal_error_not_a_crash(monkeypatch):
    import importlib

    plan_module = importlib.import_module("planner.plan")

    def broken(*_a, **_k):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(plan_module, "run_search", broken)
    req = PlanRequest.model_validate(dict(PUMA_EXAMPLE, dynamics=False, sample_rate=0))
    with pytest.raises(InternalError) as info:
        plan_request(req)
    assert isinstance(info.value, PlannerError)
    assert "ZeroDivisionError" in str(info.value)
