"""The refinement (``Problem(..., refine=True)``, request field ``"refine": true``).

planner.refine transcribes the problem (20 steps per stretch, constant acceleration in C1,
constant jerk in C2), solves it with IPOPT from OCQS's plan, makes the answer exact, dilates
it onto the limits, and keeps it only if the verifier passes it and it is faster than
OCQS's plan. Tested here:

- the report's PUMA case, C1 and C2, both modes: the refined plans reach the reference
  optimum of a general NLP (13.151 s C1, 16.032 s C2), are verified, and the report says so;
- never worse than OCQS: the refined plan is kept only when it is verified and faster, and
  otherwise the response is OCQS's plan exactly (also when the solver's answer is sabotaged
  or the solver fails);
- the torque: a refined plan is checked at the verifier's rate and re-solved with lowered
  limits where a torque limit is broken;
- random problems (hypothesis): a PlannerError or a verified plan no slower than OCQS's;
- the public internals: ``dilate`` and ``solve`` (cold and warm starts);
- the API: ``POST /plan`` with ``"refine": true``, and the 422 naming ``refine`` when the
  optional extra is missing.

The command line is tested in tests/test_planner_core.py. Every plan goes through
:func:`conftest.assert_verified`.
"""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, note, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import planner.refine as refine_pkg
import planner.refine.transcription as refine_mod
from planner.checks.verify import verify
from planner.errors import InfeasibleProblem, InvalidProblem, PlannerError
from planner.plan import plan
from planner.problem import Limits, Problem
from planner.refine import RefineReport, dilate, solve
from planner.robots import puma_dh
from planner.wire import PUMA_EXAMPLE, PlanRequest, plan_request
from tests.helpers.plans import PUMA_VIA_DEG, assert_verified, limits, puma_limits, puma_problem
from tests.helpers.plans import plan_verified as planned

needs_casadi = pytest.mark.skipif(not refine_pkg.available(), reason="the optional 'refine' extra (casadi) is missing")

# The reference optimum of a general NLP on the report's case (s), constrained mode.
REFERENCE = {"C1": 13.151, "C2": 16.032}
# Measured OCQS totals of the report's case without refinement (s): the refinement's start.
OCQS_TOTAL = {("C1", "constrained"): 13.418, ("C2", "constrained"): 16.954,
              ("C1", "unconstrained"): 11.271, ("C2", "unconstrained"): 13.890}
# The report's torque limits (N m), PUMA 600 joints 1-6.
PUMA_TORQUE = list(puma_dh.TABLE2_TORQUE_NM)
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


def puma_case(continuity="C1", mode="constrained", refine=True, **kw) -> Problem:
    return puma_problem(mode, continuity=continuity, refine=refine, **kw)


@pytest.fixture(scope="module")
def refine_plans():
    """The report's case planned once per (continuity, mode, refine), each plan verified."""
    cache = {}

    def get(continuity="C1", mode="constrained", refine=True):
        key = (continuity, mode, refine)
        if key not in cache:
            cache[key] = planned(puma_case(continuity, mode, refine))
        return cache[key]

    return get


def assert_report_consistent(p, plain):
    """The refinement's report agrees with the plan it came with and with OCQS's plan
    ``plain`` (the same problem without refine); the plan is never slower than OCQS's."""
    r = p.refine
    assert isinstance(r, RefineReport)
    RefineReport(**dataclasses.asdict(r))  # its own fields validate again
    assert plain.refine is None
    if plain.dynamics is not None and plain.dynamics.lowered_acceleration is not None:
        # alone, OCQS kept a construction under lowered limits; the refinement started from
        # the plan under the joints' own limits and, improving on it, needed no other
        assert r.kept == "refined" and p.dynamics.lowered_acceleration is None
        assert r.ocqs_time == p.dynamics.final_time >= plain.total_time
    else:
        assert r.ocqs_time == plain.total_time  # the same deterministic OCQS plan it started from
    assert r.kept in ("refined", "ocqs")
    assert r.dilation >= 1.0
    assert r.steps == (refine_mod.WINDOW_STEPS if r.solver_status.endswith("windows refined") else refine_mod.STEPS)
    assert p.total_time <= plain.total_time
    kinds = {k for ks in p.trajectory.kinds for k in ks}
    if r.kept == "refined":
        assert r.reason == ""
        assert r.refined_time == p.total_time < plain.total_time
        assert r.gain == pytest.approx(r.ocqs_time - p.total_time, abs=1e-12)
        assert r.gain > 0
        # windows that were not faster keep OCQS's pieces
        assert "refined" in kinds and (r.windows > 0 or kinds <= {"refined", "dwell"})
        # a solve happened; its status may be a failure's (IPOPT stopped early): the answer,
        # made exact and verified, is kept on its merits
        assert r.solver_status and r.iterations > 0
    else:
        assert r.reason, "OCQS's plan kept without a reason"
        assert r.gain == 0.0
        # OCQS's plan itself, unchanged
        assert p.total_time == plain.total_time
        assert "refined" not in kinds
        for b0, b1, c0, c1 in zip(plain.trajectory.breaks, p.trajectory.breaks, plain.trajectory.coeffs,
                                  p.trajectory.coeffs):
            np.testing.assert_array_equal(b0, b1)
            np.testing.assert_array_equal(c0, c1)
        np.testing.assert_array_equal(plain.trajectory.via_times, p.trajectory.via_times)


def max_ratio(p, what):
    return max(p.verification.max_ratio[what])


# ---- 1. the report's case, constrained mode --------------------------------------------------


@needs_casadi
@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_puma_constrained_reaches_the_reference_optimum(refine_plans, continuity):
    p = refine_plans(continuity, "constrained", True)
    plain = refine_plans(continuity, "constrained", False)
    ref = REFERENCE[continuity]
    assert plain.total_time == pytest.approx(OCQS_TOTAL[(continuity, "constrained")], abs=1e-3)
    # within 0.5 % of the optimum, and not below it (no plan within the limits is)
    assert ref * (1 - 1e-3) <= p.total_time <= ref * (1 + 5e-3), p.total_time
    r = p.refine
    assert r.kept == "refined", r.reason
    assert r.solver_status in SOLVED, r.solver_status
    assert r.ocqs_time == plain.total_time
    assert r.gain == pytest.approx(r.ocqs_time - p.total_time, abs=1e-12) and r.gain > 0
    assert r.iterations > 0 and r.compute_ms > 0
    assert_report_consistent(p, plain)
    for what in ("velocity", "acceleration", "jerk"):
        assert max_ratio(p, what) <= 1.0, (what, p.verification.max_ratio[what])
    # limits are used: some joint is on its acceleration limit somewhere
    assert max_ratio(p, "acceleration") > 0.999
    # constrained: one set of via instants, the last at the end
    vt = np.asarray(p.trajectory.via_times)
    assert (vt == vt[0]).all() and vt[0, -1] == pytest.approx(p.total_time, abs=1e-12)
    # every joint is the transcription's steps, exactly integrated
    S = len(PUMA_VIA_DEG) - 1
    assert all(len(c) == S * r.steps for c in p.trajectory.coeffs)


@needs_casadi
def test_puma_c2_refined_plan_is_c2_and_within_the_jerk_limit(refine_plans):
    p = refine_plans("C2", "constrained", True)
    assert p.refine.kept == "refined"
    assert max(p.verification.max_acceleration_jump) < 1e-9  # rad/s^2: continuous acceleration
    assert max_ratio(p, "jerk") <= 1.0
    assert max_ratio(p, "jerk") > 0.999  # the jerk limit is what holds the C2 plan back
    # at rest with zero acceleration at both ends
    T = p.total_time
    for order in (1, 2):
        np.testing.assert_allclose(p.trajectory.evaluate([0.0, T], order), 0.0, atol=1e-12)


@needs_casadi
def test_puma_c1_refined_plan_is_piecewise_quadratic(refine_plans):
    """C1: constant acceleration per step, the report's |v|, |a| model (the acceleration may
    jump between steps)."""
    p = refine_plans("C1", "constrained", True)
    assert all(np.all(c[:, 3] == 0.0) for c in p.trajectory.coeffs)
    assert max_ratio(p, "jerk") == 0.0
    assert max(p.verification.max_acceleration_jump) > 0.1


# ---- 2. unconstrained mode ---------------------------------------------------------------------


@needs_casadi
@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_puma_unconstrained_refined_between_the_bound_and_constrained(refine_plans, continuity):
    p = refine_plans(continuity, "unconstrained", True)
    plain = refine_plans(continuity, "unconstrained", False)
    constrained = refine_plans(continuity, "constrained", True)
    assert plain.total_time == pytest.approx(OCQS_TOTAL[(continuity, "unconstrained")], abs=1e-3)
    assert p.refine.kept == "refined", p.refine.reason
    assert_report_consistent(p, plain)
    assert p.total_time >= p.lower_bound  # a rigorous lower bound of any plan under the limits
    assert p.gap >= 1.0
    assert p.total_time <= constrained.total_time
    if continuity == "C1":  # the joints are independent: the slowest one's bound is reached
        assert p.total_time <= p.lower_bound * (1 + 1e-4)
    else:
        assert p.total_time < plain.total_time - 0.2  # 13.890 -> 13.610 s


# ---- 3. never worse ----------------------------------------------------------------------------


@needs_casadi
@pytest.mark.parametrize("mode", ["constrained", "unconstrained"])
@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_puma_refined_never_slower_than_ocqs(refine_plans, continuity, mode):
    p, plain = refine_plans(continuity, mode, True), refine_plans(continuity, mode, False)
    assert p.total_time <= plain.total_time
    assert_report_consistent(p, plain)


@needs_casadi
def test_refinement_is_deterministic(refine_plans):
    p = refine_plans("C1", "constrained", True)
    again = planned(puma_case("C1", "constrained", True))
    assert again.total_time == p.total_time
    for c0, c1 in zip(p.trajectory.coeffs, again.trajectory.coeffs):
        np.testing.assert_array_equal(c0, c1)


# Small cases where OCQS's plan is already time-optimal (a rest-to-rest move, bang-bang),
# or where via-points sit on the position bounds (the transcription bounds the position at
# its nodes, with a margin; a refined plan that still leaves the bounds between them is
# refused), or with a repeated row.
SMALL = [
    pytest.param(dict(via=[0.0, 1.0]), "C1", "constrained", id="rest-to-rest-C1"),
    pytest.param(dict(via=[0.0, 1.0]), "C2", "constrained", id="rest-to-rest-C2"),
    pytest.param(dict(via=[0.0, 3.0]), "C1", "unconstrained", id="rest-to-rest-cruise"),
    pytest.param(dict(via=[0.0, 1.0, 0.0], upper=1.0), "C1", "constrained", id="on-bound-C1"),
    pytest.param(dict(via=[0.0, 1.0, 0.0], upper=1.0), "C2", "constrained", id="on-bound-C2"),
    pytest.param(dict(via=[0.0, 1.0, -1.0, 1.0], lower=-1.0, upper=1.0), "C2", "constrained", id="between-bounds-C2"),
    pytest.param(dict(via=[[0.0, 0.0], [1.0, 2.0], [0.5, -1.0]], lower=[-1.0, -1.0], upper=[1.0, 2.0]), "C1",
                 "constrained", id="two-joints-on-bounds"),
    pytest.param(dict(via=[[0.0, 0.0], [1.0, 2.0], [1.0, 2.0], [0.5, 2.0]]), "C2", "unconstrained",
                 id="repeated-row-static-end"),
]


def small_problem(spec, continuity, mode, refine):
    via = np.asarray(spec["via"], float)
    via = via[:, None] if via.ndim == 1 else via
    kw = {k: v for k, v in spec.items() if k != "via"}
    return Problem(via, limits(via.shape[1], **kw), continuity=continuity, mode=mode, refine=refine)


@needs_casadi
@pytest.mark.parametrize(("spec", "continuity", "mode"), SMALL)
def test_small_cases_never_slower_than_ocqs(spec, continuity, mode):
    plain = planned(small_problem(spec, continuity, mode, False))
    p = planned(small_problem(spec, continuity, mode, True))
    assert_report_consistent(p, plain)


@needs_casadi
@pytest.mark.parametrize("continuity", ["C1", "C2"])
@pytest.mark.parametrize("via", [[0.0, 1.0], [0.0, 1.0, 3.0]], ids=["rest-to-rest", "monotone"])
def test_a_plan_at_the_lower_bound_is_kept_without_a_solve(monkeypatch, continuity, via):
    """OCQS's plan of a monotone move is at the lower bound (a theorem in C1 and in C2:
    docs/ALGORITHM.md, "Lower bound"): it is optimal, the transcription is not even solved,
    and OCQS's plan is answered."""
    calls = []
    real = refine_mod.solve
    monkeypatch.setattr(refine_mod, "solve", lambda *a, **kw: calls.append(1) or real(*a, **kw))
    spec = dict(via=via)
    plain = planned(small_problem(spec, continuity, "constrained", False))
    p = planned(small_problem(spec, continuity, "constrained", True))
    assert plain.total_time == pytest.approx(plain.lower_bound, rel=1e-8)
    assert p.refine.kept == "ocqs"
    assert "lower bound" in p.refine.reason
    assert calls == []
    assert p.refine.iterations == 0 and p.refine.refined_time == 0.0 and p.refine.solver_status == ""
    assert_report_consistent(p, plain)


@needs_casadi
@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_refinement_reaches_a_tight_bound_ocqs_misses(continuity):
    """Two joints that tie as the slowest (each alone is a 2 s rest-to-rest move in C1):
    whatever OCQS answers, the refined plan is at the lower bound, where it is tight. (OCQS's
    constrained search stalls on the tie at 3.786 s in C1; one joint alone gets 2 s.)"""
    spec = dict(via=[[0.0, 1.0], [1.0, 0.0]])
    plain = planned(small_problem(spec, continuity, "constrained", False))
    p = planned(small_problem(spec, continuity, "constrained", True))
    assert_report_consistent(p, plain)
    assert p.lower_bound <= p.total_time <= p.lower_bound * (1 + 1e-6)


@needs_casadi
@pytest.mark.parametrize(("factor", "why"), [(0.9, "failed the verifier"), (1.2, "not faster")])
def test_the_solver_answer_is_not_trusted(monkeypatch, refine_plans, factor, why):
    """A solver answer made faster than the limits allow is refused by the verifier; one
    made slower than OCQS's plan is refused for being slower. Either way OCQS's plan is
    answered exactly."""
    real = refine_mod.solve

    def sabotaged(*args, **kw):
        sol = real(*args, **kw)
        sol.trajectory = dilate(sol.trajectory, factor)
        return sol

    monkeypatch.setattr(refine_mod, "solve", sabotaged)
    p = planned(puma_case("C1", "constrained", True))
    plain = refine_plans("C1", "constrained", False)
    assert p.refine.kept == "ocqs"
    assert why in p.refine.reason, p.refine.reason
    assert p.refine.refined_time == pytest.approx(factor * refine_plans("C1", "constrained", True).total_time,
                                                  rel=1e-12)
    assert_report_consistent(p, plain)


@needs_casadi
def test_a_failing_solver_keeps_the_ocqs_plan(monkeypatch):
    def broken(*args, **kw):
        raise RuntimeError("no licence for the imaginary solver")

    monkeypatch.setattr(refine_mod, "solve", broken)
    spec = dict(via=[[0.0, 0.0], [1.0, 2.0], [0.0, -1.0]])
    plain = planned(small_problem(spec, "C2", "constrained", False))
    assert plain.total_time > plain.lower_bound * (1 + 1e-6)  # so the refinement is tried (8.0913 against 8.0833 s)
    p = planned(small_problem(spec, "C2", "constrained", True))
    assert p.refine.kept == "ocqs"
    assert p.refine.reason.startswith("the solver failed") and "imaginary solver" in p.refine.reason
    assert p.refine.refined_time == 0.0
    assert_report_consistent(p, plain)


@needs_casadi
def test_a_problem_over_the_size_cap_keeps_ocqs_without_a_solve(monkeypatch):
    calls = []
    monkeypatch.setattr(refine_mod, "solve", lambda *a, **kw: calls.append(1))
    monkeypatch.setattr(refine_mod, "MAX_STEPS", 2 * 2 * refine_mod.STEPS - 1)  # 2 stretches x 20 steps x 2 joints
    spec = dict(via=[[0.0, 0.0], [1.0, 2.0], [0.0, -1.0]])
    plain = planned(small_problem(spec, "C2", "constrained", False))
    p = planned(small_problem(spec, "C2", "constrained", True))
    assert calls == []
    assert p.refine.kept == "ocqs" and "too large" in p.refine.reason
    assert_report_consistent(p, plain)


@needs_casadi
def test_a_via_point_on_its_position_bound_is_refined():
    """A margin on the position bounds computed from OCQS's (long) steps once made this
    refinement slower than OCQS; the bounds now hold at the nodes first, with the
    via-point on its bound at rest and curving inward, a margin only if the pieces
    bulge."""
    spec = dict(via=[0.0, 1.0, 0.0], upper=1.0)
    plain = planned(small_problem(spec, "C2", "constrained", False))
    p = planned(small_problem(spec, "C2", "constrained", True))
    assert_report_consistent(p, plain)
    # the refined plan: 5.494 s against 6.350 s with the bound's margin; OCQS's spline states
    # now reach 5.489 s (at the bound), and the faster plan is kept
    assert 0.0 < p.refine.refined_time < 5.5, p.refine.reason
    assert p.total_time <= min(p.refine.refined_time, plain.total_time)


# ---- 4. the torque -----------------------------------------------------------------------------


def puma_dynamic_case(torque, continuity="C1", refine=True) -> Problem:
    lim = puma_limits()
    lim.torque = np.asarray(torque, float)
    return Problem(np.deg2rad(PUMA_VIA_DEG), lim, continuity=continuity, robot="puma600", dynamics=True,
                   refine=refine)


@needs_casadi
@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_a_torque_limited_joint_is_refined_within_its_torque(continuity):
    torque = [2.0] + PUMA_TORQUE[1:]  # joint 1 limited to 2 N m: OCQS's plan gets dynamically scaled
    plain = planned(puma_dynamic_case(torque, continuity, refine=False))
    p = planned(puma_dynamic_case(torque, continuity, refine=True))  # the verifier checks torque at 1 kHz
    assert plain.dynamics is not None
    assert "torque" in p.verification.max_ratio
    assert p.verification.max_ratio["torque"][0] <= 1.0
    assert p.verification.max_ratio["torque"][0] > 0.75  # joint 1 works near its limit (0.92 in C1, 0.80 in C2)
    assert p.refine.kept == "refined", p.refine.reason
    assert p.total_time < plain.total_time
    assert_report_consistent(p, plain)
    # The torque is inside the program (constrained mode): the arm folds while joint 1
    # accelerates, so 2 N m costs almost nothing. The best-known optimum with the torque (a
    # direct transcription, 40 steps per stretch, synchronised) is 13.152 s in C1.
    if continuity == "C1":
        assert p.total_time <= 13.152 * 1.01


@needs_casadi
def test_the_report_torque_limits_need_no_torque_round(refine_plans):
    p = planned(puma_dynamic_case(PUMA_TORQUE, "C1", refine=True))
    assert p.refine.torque_rounds == 0
    assert max(p.verification.max_ratio["torque"]) < 1.0
    # the same plan as without the dynamics, to IPOPT's rounding (the program with the torque
    # rows takes another path to it: a limited-memory Hessian)
    assert p.total_time == pytest.approx(refine_plans("C1", "constrained", True).total_time, rel=1e-7)


@needs_casadi
def test_a_via_point_that_gravity_alone_breaks_is_infeasible_with_refine():
    torque = PUMA_TORQUE[:2] + [18.0] + PUMA_TORQUE[3:]  # joint 3: 21.95 N m of gravity at via-point 1
    with pytest.raises(InfeasibleProblem) as info:
        plan(puma_dynamic_case(torque, "C1", refine=True))
    assert info.value.joint == 2 and info.value.via_point == 1
    assert "gravity" in str(info.value)


# ---- 5. random problems (hypothesis) -----------------------------------------------------------

SOMETIMES = st.sampled_from([False, False, False, False, True])  # about one in five
# Via-points on a grid of 1e-3 rad: sub-micro-radian moves hit a bug of OCQS's C2
# connections (see test_c2_unconstrained_nano_move_plan_is_verified), not the refinement's.
VIA_VALUES = st.integers(-2000, 2000).map(lambda k: k / 1000.0)


@st.composite
def random_problems(draw, max_n=6, max_N=4):
    """Keyword arguments of a random problem: n via-points in [-2, 2] rad (some rows
    repeating their predecessor, some joints that never move), limits in [0.3, 5], wide
    position bounds or (sometimes) bounds through the extreme via-points, C1 or C2,
    constrained or unconstrained."""
    n = draw(st.integers(2, max_n), label="n")
    N = draw(st.integers(1, max_N), label="N")
    via = draw(hnp.arrays(float, (n, N), elements=VIA_VALUES, fill=st.nothing()), label="via-points")
    repeat = draw(hnp.arrays(bool, n - 1, elements=SOMETIMES, fill=st.nothing()), label="row repeats its predecessor")
    for i in np.flatnonzero(repeat) + 1:
        via[i] = via[i - 1]
    static = draw(hnp.arrays(bool, N, elements=SOMETIMES, fill=st.nothing()), label="joint never moves")
    via[:, static] = via[0, static]
    lims = {k: draw(hnp.arrays(float, N, elements=st.floats(0.3, 5.0), fill=st.nothing()), label=k)
            for k in ("velocity", "acceleration", "jerk")}
    if draw(SOMETIMES, label="via-points on the position bounds"):  # position bounds through them
        lower, upper = via.min(axis=0), via.max(axis=0)
        upper = np.where(upper > lower, upper, lower + 1.0)
    else:
        lower, upper = np.full(N, -10.0), np.full(N, 10.0)
    return dict(via=via, lower=lower, upper=upper, **lims,
                continuity=draw(st.sampled_from(["C1", "C2"]), label="continuity"),
                mode=draw(st.sampled_from(["constrained", "unconstrained"]), label="mode"))


def random_problem(d, refine) -> Problem:
    lim = Limits(d["velocity"].copy(), d["acceleration"].copy(), d["jerk"].copy(), d["lower"].copy(),
                 d["upper"].copy())
    return Problem(d["via"].copy(), lim, continuity=d["continuity"], mode=d["mode"], refine=refine)


def check_random_problem(d):
    note(repr(d))
    try:
        plain = plan(random_problem(d, False))
    except PlannerError as exc:  # a clear refusal, and the same one with refine
        assert str(exc)
        with pytest.raises(type(exc)):
            plan(random_problem(d, True))
        event(f"refused: {type(exc).__name__}")
        return
    assert_verified(plain)
    p = plan(random_problem(d, True))
    assert_verified(p)
    assert_report_consistent(p, plain)
    assert p.total_time >= p.lower_bound * (1 - 1e-12)  # both bounds are theorems
    if p.refine.kept == "refined":
        event(f"solver status {p.refine.solver_status}")
    # repeated rows share their instant
    same = np.all(np.diff(d["via"], axis=0) == 0.0, axis=1)
    vt = np.asarray(p.trajectory.via_times)
    np.testing.assert_array_equal(vt[:, 1:][:, same], vt[:, :-1][:, same])
    event(f"kept {p.refine.kept}")


HYPOTHESIS = dict(deadline=None, derandomize=True, database=None, print_blob=True,
                  suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])


@needs_casadi
@settings(max_examples=40, **HYPOTHESIS)
@given(random_problems())
def test_random_problems_refined_verified_and_never_slower(d):
    check_random_problem(d)


@needs_casadi
@pytest.mark.slow
@settings(max_examples=200, **HYPOTHESIS)
@given(random_problems(max_n=10, max_N=6))
def test_random_problems_refined_verified_and_never_slower_many(d):
    check_random_problem(d)


@needs_casadi
def test_c2_lower_bound_is_below_a_verified_refined_plan():
    """Found here: an 11-point grid of reversal accelerations put the bound at 10.817 s,
    above this verified plan (10.779 s); the polished minimum is 10.751 s."""
    spec = dict(via=[0.0, 1.0, -1.0, 1.0], velocity=3.0, acceleration=4.0, jerk=0.6)
    p = planned(small_problem(spec, "C2", "constrained", True))
    assert p.refine.kept == "refined"
    assert p.total_time >= p.lower_bound, (p.total_time, p.lower_bound)


def test_c2_unconstrained_nano_move_plan_is_verified():
    """Found by the property test: a 1e-9 rad connection missed its target by Ruckig's
    absolute precision (~7e-9), and the linear correction over its 7 ms put a 1e-6 rad/s
    velocity jump in the plan. Small moves are now solved scaled up to a unit move."""
    via = np.array([[1.4, 1.7], [-1.5, 0.6], [0.01, 1e-9], [0.0, 0.0], [1.8, 1.4]])
    lim = Limits(np.array([1.0, 2.0]), np.array([2.0, 2.0]), np.array([0.3, 1.0]), np.full(2, -10.0), np.full(2, 10.0))
    planned(Problem(via, lim, continuity="C2", mode="unconstrained"))


# ---- 6. the public internals: dilate and solve -------------------------------------------------


@needs_casadi
@pytest.mark.parametrize(("continuity", "refine"), [("C1", False), ("C2", True)])
def test_dilate_is_the_same_path_slower(refine_plans, continuity, refine):
    """t -> c t: positions at the scaled times, velocity / c, acceleration / c^2, jerk / c^3
    (on OCQS's cubics and on the refined C2 plan's constant-jerk steps)."""
    p = refine_plans(continuity, "constrained", refine)
    traj, c = p.trajectory, 1.37
    slow = dilate(traj, c)
    assert slow.total_time == pytest.approx(c * traj.total_time, rel=1e-14)
    np.testing.assert_allclose(slow.via_times, c * np.asarray(traj.via_times), rtol=1e-14)
    assert slow.kinds == traj.kinds and slow.joint_names == traj.joint_names
    t = np.linspace(0.0, traj.total_time, 1999)[1:-1] + 1e-7  # not on a break
    for order in range(4):
        want = traj.evaluate(t, order) / c ** order
        got = slow.evaluate(c * t, order)
        scale = np.abs(want).max()
        assert scale > 0 or order == 3 and continuity == "C1"
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-11 * (1 + scale), err_msg=f"order {order}")
    # limits scaled like the derivatives give the same ratios, and the dilated plan passes
    V, A, J = p.problem.limits.velocity, p.problem.limits.acceleration, p.problem.limits.jerk
    scaled = Problem(p.problem.via_points, Limits(V / c, A / c ** 2, J / c ** 3, puma_limits().lower,
                                                  puma_limits().upper), continuity=continuity)
    check = verify(slow, scaled)
    assert check.ok, check.violations
    for what in ("velocity", "acceleration", "jerk"):
        np.testing.assert_allclose(check.max_ratio[what], p.verification.max_ratio[what], rtol=1e-9, atol=1e-15)
    # and slower is never faster: within the original limits the ratios drop by c^k
    check = verify(slow, p.problem)
    assert check.ok
    np.testing.assert_allclose(check.max_ratio["acceleration"], np.asarray(p.verification.max_ratio["acceleration"])
                               / c ** 2, rtol=1e-9)
    assert dilate(traj, 1.0) is traj


def puma_args():
    lim = puma_limits()
    return np.deg2rad(PUMA_VIA_DEG), lim.velocity, lim.acceleration, lim.jerk, lim.lower, lim.upper


@needs_casadi
@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_solve_cold_and_warm_reach_the_same_optimum(refine_plans, continuity):
    plain = refine_plans(continuity, "constrained", False)
    args = puma_args()
    S = len(PUMA_VIA_DEG) - 1
    warm = solve(*args, continuity=continuity, start=plain.trajectory)
    cold = solve(*args, continuity=continuity, T_guess=np.full(S, plain.total_time / S))
    prob = puma_case(continuity, refine=False)
    for sol in (warm, cold):
        assert sol.status in SOLVED, sol.status
        assert sol.iterations > 0 and sol.dilation >= 1.0
        check = verify(sol.trajectory, prob)
        assert check.ok, check.violations
        assert sol.durations.shape == (S, 6)
        assert sol.trajectory.total_time == pytest.approx(sol.dilation * sol.durations[:, 0].sum(), rel=1e-12)
    assert cold.trajectory.total_time == pytest.approx(warm.trajectory.total_time, abs=1e-3)
    # the warm start is the one plan() uses
    assert warm.trajectory.total_time == pytest.approx(refine_plans(continuity, "constrained", True).total_time,
                                                       abs=1e-7)  # IPOPT's tolerance (tol 1e-6) apart
    assert warm.trajectory.total_time < plain.total_time


@needs_casadi
def test_solve_with_limits_lowered_everywhere_is_the_same_plan_slower():
    """stretch_scale K on every stretch (velocity / K, acceleration / K^2) is the problem
    dilated by K: the optimum scales by K."""
    args = puma_args()
    S = len(PUMA_VIA_DEG) - 1
    guess = np.full(S, 2.0)
    base = solve(*args, T_guess=guess)
    slow = solve(*args, T_guess=2.5 * guess, stretch_scale=np.full(S, 2.5))
    assert base.status in SOLVED and slow.status in SOLVED
    assert slow.trajectory.total_time == pytest.approx(2.5 * base.trajectory.total_time, rel=1e-6)
    lim = puma_limits()
    scaled = Problem(args[0], Limits(lim.velocity / 2.5, lim.acceleration / 2.5 ** 2, lim.jerk / 2.5 ** 3,
                                     lim.lower, lim.upper))
    check = verify(slow.trajectory, scaled)
    assert check.ok, check.violations


# ---- 7. the API --------------------------------------------------------------------------------


@pytest.fixture
def anyio_backend():
    return "asyncio"


def puma_request(**changes) -> dict:
    req = copy.deepcopy(PUMA_EXAMPLE)
    req.update(changes)
    return req


@needs_casadi
@pytest.mark.anyio
async def test_api_plans_the_refined_puma_case():
    from tests.helpers.browser import app_with_client

    req = puma_request(refine=True)
    async with app_with_client() as (_app, client):
        resp = await client.post("/plan", json=req)
        plain = await client.post("/plan", json=puma_request())
    assert resp.status_code == 200, resp.text
    body = resp.json()
    report = body["report"]
    assert report["checks"]["ok"] is True, report["checks"]["violations"]
    assert body["units"] == "deg"
    assert body["total_time"] == pytest.approx(13.156, abs=1e-3)
    r = report["refine"]
    assert set(r) == {f.name for f in dataclasses.fields(RefineReport)}
    assert r["kept"] == "refined" and r["reason"] == ""
    assert r["ocqs_time"] == pytest.approx(OCQS_TOTAL[("C1", "constrained")], abs=1e-3)
    assert r["gain"] == pytest.approx(r["ocqs_time"] - body["total_time"], abs=1e-9)
    assert r["refined_time"] == body["total_time"]
    assert {piece["kind"] for pieces in body["pieces"] for piece in pieces} == {"refined"}
    assert max(report["checks"]["max_ratio"]["torque"]) <= 1.0  # the example has the dynamics on
    # the pieces are in degrees and hit the via-points at the via times
    via = np.asarray(req["via_points"], float)
    for j, (pieces, times) in enumerate(zip(body["pieces"], body["via_times"], strict=True)):
        for i, t in enumerate(times):
            piece = next(pc for pc in pieces if pc["t0"] - 1e-12 <= t <= pc["t1"] + 1e-12)
            value = sum(c * (t - piece["t0"]) ** k for k, c in enumerate(piece["coeffs"]))
            assert value == pytest.approx(via[i, j], abs=1e-6), (i, j)
    # the service answers what the library plans
    assert body["total_time"] == plan_request(PlanRequest.model_validate(req)).total_time
    # without refine: no refinement report, and OCQS's (slower) plan
    assert plain.status_code == 200, plain.text
    assert plain.json()["report"]["refine"] is None
    assert plain.json()["total_time"] == r["ocqs_time"]


def test_the_request_field_reaches_the_problem():
    assert PlanRequest.model_validate(PUMA_EXAMPLE).refine is False
    assert PlanRequest.model_validate(PUMA_EXAMPLE).to_problem().refine is False
    if refine_pkg.available():
        assert PlanRequest.model_validate(puma_request(refine=True)).to_problem().refine is True


def test_without_casadi_a_refine_problem_is_invalid_naming_refine(monkeypatch):
    monkeypatch.setattr(refine_pkg, "available", lambda: False)
    with pytest.raises(InvalidProblem) as info:
        plan(puma_case("C1", refine=True))
    assert info.value.field == "refine"
    assert "casadi" in str(info.value)
    # without refine nothing needs casadi
    assert puma_case("C1", refine=False).refine is False


@pytest.mark.anyio
async def test_api_without_casadi_is_422_naming_refine(monkeypatch):
    from tests.helpers.browser import app_with_client

    monkeypatch.setattr(refine_pkg, "available", lambda: False)
    quick = dict(search={"enabled": False}, sample_rate=0, dynamics=False)
    async with app_with_client() as (_app, client):
        resp = await client.post("/plan", json=puma_request(refine=True, **quick))
        fine = await client.post("/plan", json=puma_request(**quick))
    assert resp.status_code == 422, resp.text
    detail = resp.json()["detail"]
    if isinstance(detail, str):  # the planner's refusal: "field: message"
        assert detail.startswith("refine: "), detail
    else:  # a validation error list
        assert any(tuple(e["loc"])[:2] == ("body", "refine") for e in detail), detail
    assert fine.status_code == 200, fine.text
    assert fine.json()["report"]["refine"] is None


@needs_casadi
def test_refinements_in_parallel_threads_do_not_crash_and_agree():
    """Two threads in one casadi solver crashed the process (a segmentation fault); the
    solves now take turns, and every thread gets the same plan."""
    from tests.helpers.plans import in_threads

    ref = planned(puma_case("C2"))
    assert in_threads(lambda: planned(puma_case("C2")).total_time) == [ref.total_time] * 3


# ---- windows: a long program refined by windows of consecutive stretches -----------------


def walk_problem(n: int, continuity: str, refine: bool, seed: int = 7) -> Problem:
    """n via-points of a seeded 6-joint random walk inside the PUMA 600's ranges (5 % from
    its bounds), Table 2's limits, no dynamics."""
    lim = puma_limits()
    rng = np.random.default_rng(seed)
    span = lim.upper - lim.lower
    lo, hi = lim.lower + 0.05 * span, lim.upper - 0.05 * span
    x, rows = rng.uniform(lo, hi), []
    for _ in range(n):
        rows.append(x)
        x = x + rng.normal(0.0, 0.1 * span)
        x = np.clip(np.where(x < lo, 2 * lo - x, np.where(x > hi, 2 * hi - x, x)), lo, hi)
    return Problem(np.array(rows), puma_limits(), continuity=continuity, refine=refine, dynamics=False)


@needs_casadi
@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_a_long_program_is_refined_by_windows_verified_and_never_slower(continuity, monkeypatch):
    monkeypatch.setattr(refine_mod, "WINDOW", 4)  # 9 stretches: windows of 4, 4, 1 then 2 across the seams
    plain = planned(walk_problem(10, continuity, False))
    p = planned(walk_problem(10, continuity, True))  # verified: the seams are continuous to the verifier
    assert_report_consistent(p, plain)
    r = p.refine
    assert r.windows == 5 and 0 < r.windows_refined <= r.windows
    assert r.kept == "refined" and p.total_time < plain.total_time
    assert p.total_time >= p.lower_bound
    via_instants = np.asarray(p.trajectory.via_times)
    assert (via_instants == via_instants[0]).all() and np.all(np.diff(via_instants[0]) > 0)


@needs_casadi
def test_windows_come_within_a_percent_of_refining_the_whole_program(monkeypatch):
    whole = planned(walk_problem(13, "C1", True))  # 12 stretches: one program (WINDOW = 12)
    assert whole.refine.windows == 0
    monkeypatch.setattr(refine_mod, "WINDOW", 4)
    windows = planned(walk_problem(13, "C1", True))
    assert windows.refine.windows > 0
    assert windows.total_time <= whole.total_time * 1.01


@needs_casadi
def test_warm_up_builds_the_window_programs_ahead_and_changes_no_plan(monkeypatch):
    monkeypatch.setattr(refine_mod, "WINDOW", 4)  # windows of 4 stretches; across the seams 4 too
    before = planned(walk_problem(10, "C1", True))
    refine_mod._solver.cache_clear()
    refine_pkg.warm_up(6, ("C1",))
    info = refine_mod._solver.cache_info()
    refine_mod._solver(4, 6, refine_mod.WINDOW_STEPS, False, True, True, None)
    assert refine_mod._solver.cache_info().hits == info.hits + 1  # built by warm_up
    assert refine_mod._solver.cache_info().misses == info.misses
    after = planned(walk_problem(10, "C1", True))
    assert after.total_time == before.total_time and after.refine.windows == before.refine.windows


@needs_casadi
def test_windows_past_the_budget_keep_ocqs_pieces(monkeypatch):
    monkeypatch.setattr(refine_mod, "WINDOW", 4)
    monkeypatch.setattr(refine_mod, "REFINE_BUDGET", 0.0)  # no window may start
    plain = planned(walk_problem(10, "C1", False))
    p = planned(walk_problem(10, "C1", True))
    assert p.refine.windows == 0 and p.refine.kept == "ocqs" and "no window was solved" in p.refine.reason
    assert_report_consistent(p, plain)


@needs_casadi
@pytest.mark.slow
@pytest.mark.parametrize("seed", range(60))
def test_many_windowed_refinements_are_verified_and_never_slower(seed, monkeypatch):
    rng = np.random.default_rng(seed)
    window = int(rng.integers(2, 6))
    monkeypatch.setattr(refine_mod, "WINDOW", window)
    n, continuity = int(rng.integers(window + 2, 25)), ("C1", "C2")[seed % 2]
    plain = planned(walk_problem(n, continuity, False, seed=seed))
    p = planned(walk_problem(n, continuity, True, seed=seed))
    assert_report_consistent(p, plain)
    assert p.refine.windows > 0


@needs_casadi
def test_a_program_in_a_short_time_unit_is_solved_in_seconds():
    """The planner's own time unit makes a long program's stretches ~1e-3 long (a 1000-via-point
    walk): the solve runs in a unit near its stretches' durations, so the report's C2 case
    written in a unit 1024 times shorter reaches the same plan (in the unit of 1 s it left a
    1000-via-point window at 1e7 of primal infeasibility until IPOPT's time ran out)."""
    u = 1.0 / 1024
    plain = planned(puma_case("C2", refine=False))
    via, V, A, J, lo, hi = puma_args()
    ref = solve(via, V, A, J, lo, hi, continuity="C2", start=plain.trajectory)
    short = solve(via, V / u, A / u ** 2, J / u ** 3, lo, hi, continuity="C2", start=dilate(plain.trajectory, u))
    back = dilate(short.trajectory, 1.0 / u)
    check = verify(back, puma_case("C2", refine=False))
    assert check.ok, check.violations
    assert back.total_time == pytest.approx(ref.trajectory.total_time, rel=1e-6)
    assert short.durations[:, 0].sum() * short.dilation == pytest.approx(short.trajectory.total_time, rel=1e-12)
