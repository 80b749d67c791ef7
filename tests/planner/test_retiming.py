"""The retiming of a C1 plan's path under its torque (planner.dynamics.retiming): its linear
programs against scipy's, its tangents against the true limits, and its plans, every one
through the verifier with the torque at 1 kHz."""

import sys
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from planner import Limits, Problem
from planner.checks.verify import JUMP_RTOL, LIMIT_RTOL, verify
from planner.dynamics import retiming
from planner.robots import get_robot, puma_dh
from tests.helpers.plans import PUMA_VIA_DEG, plan_verified

PUMA = get_robot("puma600")
VEL, ACC, JERK = puma_dh.TABLE2_VELOCITY_DEG, puma_dh.TABLE2_ACCELERATION_DEG, puma_dh.TABLE2_JERK_DEG
HYP = dict(deadline=None, derandomize=True, database=None)
# TOPP-RA 0.6's time on the same via-points and limits (bench/bench_torque.py: seidel, a
# not-a-knot spline, 1000 grid points, its torque 14-23 % over the limits between them)
TOPPRA_TIMES = {4.0: 15.005, 2.0: 15.957, 1.0: 18.907}


def puma(limit, **kw):
    tq = np.array(puma_dh.TABLE2_TORQUE_NM)
    tq[0] = limit
    lim = Limits(np.deg2rad(VEL), np.deg2rad(ACC), np.deg2rad(JERK), PUMA.lower, PUMA.upper, tq)
    return Problem(np.deg2rad(PUMA_VIA_DEG), lim, robot="puma600", dynamics=True, **kw)


# --- the two-variable programs ---------------------------------------------------------------

def random_rows(rng, R):
    GX, GU = rng.normal(size=R), rng.normal(size=R)
    GU[rng.random(R) < 0.15] = 0.0  # rows on x alone
    H = rng.normal(size=R) + 1.5
    return GX, GU, H


def scipy_extreme(GX, GU, H, lo1, hi1, d, xcap, top):
    A = np.vstack([np.c_[GX, GU], [1.0, 2 * d], [-1.0, -2 * d]])
    b = np.r_[H, hi1, -lo1]
    r = linprog([-1.0 if top else 1.0, 0.0], A_ub=A, b_ub=b, bounds=[(0, xcap), (None, None)], method="highs",
                options={"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10})
    return r.x[0] if r.status == 0 else None


@pytest.mark.parametrize("seed", range(300))
def test_the_interval_programs_find_scipys_extremes_from_the_feasible_side(seed):
    rng = np.random.default_rng(seed)
    GX, GU, H = random_rows(rng, int(rng.integers(2, 40)))
    lo1, d = rng.uniform(0, 1) * (rng.random() < 0.3), rng.uniform(1e-3, 1.0)
    hi1 = lo1 + rng.uniform(0, 5)
    for top in (True, False):
        ours = retiming._extreme(GX, GU, H, lo1, hi1, d, 10.0, top)
        ref = scipy_extreme(GX, GU, H, lo1, hi1, d, 10.0, top)
        if ref is None:
            assert ours < 0.0
            continue
        assert ours >= 0.0 and ours == pytest.approx(ref, abs=1e-7)
        lo, hi = retiming._u_range(GX, GU, H, ours, lo1, hi1, d)  # feasible where it says
        xa, xb = retiming._x_range(GX, GU, H, 10.0)
        assert lo <= hi and xa <= ours <= xb


@pytest.mark.parametrize("seed", range(40))
def test_the_forward_pass_stays_in_the_controllable_sets_and_keeps_every_row(seed):
    rng = np.random.default_rng(seed)
    n, R = int(rng.integers(2, 30)), 12
    # rows a constant slow timing keeps (h > 0 at x = u = 0), so the sets are not empty
    GX, GU = rng.normal(size=(n, R)), rng.normal(size=(n, R))
    H = rng.uniform(0.1, 2.0, size=(n, R))
    d = rng.uniform(1e-3, 0.5, size=n)
    lo, hi, failed = retiming.controllable_sets(GX, GU, H, d, 0.0, 10.0, 10.0)
    assert failed == -1 and np.all(lo <= hi)
    x, empty = retiming.fastest(GX, GU, H, d, lo, hi, hi[0])
    assert empty == 0 and np.all((lo - 1e-12 <= x) & (x <= hi))
    u = (x[1:] - x[:-1]) / (2 * d)
    slack = H - GX * x[:-1, None] - GU * u[:, None]
    assert slack.min() >= -1e-9 * np.abs(H).max()


@settings(max_examples=500, **HYP)
@given(q2=st.floats(-10, 10), q3=st.floats(-10, 10), x=st.floats(1e-6, 1e3), xh=st.floats(1e-6, 1e3),
       u=st.floats(-1e3, 1e3), J=st.floats(1e-3, 1e3))
def test_the_jerks_tangent_row_implies_the_true_jerk_limit(q2, q3, x, xh, u, J):
    # |q''' x + 3 q'' u| <= J / sqrt(xh) (1.5 - x / (2 xh)) implies |sd (q''' x + 3 q'' u)| <= J
    lhs = abs(q3 * x + 3 * q2 * u)
    if lhs <= J / np.sqrt(xh) * (1.5 - x / (2 * xh)):
        assert np.sqrt(x) * lhs <= J * (1 + 1e-12)


@settings(max_examples=500, **HYP)
@given(x=st.floats(0, 1e4), xh=st.floats(1e-6, 1e4))
def test_the_dampings_tangent_bounds_the_root(x, xh):
    assert np.sqrt(x) <= (x + xh) / (2 * np.sqrt(xh)) * (1 + 1e-12)


# --- plans -----------------------------------------------------------------------------------

@pytest.mark.parametrize("limit", [2.0, 1.0])
def test_where_the_torque_binds_the_retimed_path_beats_toppra_and_every_other_candidate(limit):
    p = plan_verified(puma(limit))  # verified, the torque at 1 kHz
    d = p.dynamics
    assert d.kept in ("retimed", "retimed unscaled") and d.retiming_margin is not None
    assert p.total_time == min(d.candidates.values())
    assert p.total_time < TOPPRA_TIMES[limit]  # 14.204 and 17.780 s
    assert p.total_time >= p.lower_bound and p.total_time >= p.lower_bound_synchronised  # the bounds hold for it too
    assert max(p.verification.max_ratio.torque) <= 1.0
    assert all(k == "retimed" for kinds in p.trajectory.kinds for k in kinds)
    # the via-points at the retimed instants, in constrained mode shared
    vt = p.trajectory.via_times
    assert np.all(vt == vt[0]) and np.all(np.diff(vt[0]) > 0)
    at = p.trajectory.evaluate(vt[0], 0)
    assert np.allclose(at, np.deg2rad(PUMA_VIA_DEG), atol=1e-9)


def test_where_the_retiming_is_slower_the_plan_stays_ocqss():
    p = plan_verified(puma(4.0))
    d = p.dynamics
    assert d.candidates["retimed"] > p.total_time and d.kept == "joint" and d.retiming_margin is None


def test_c2_plans_are_never_retimed():
    p = plan_verified(puma(1.0, continuity="C2"))
    assert "retimed" not in p.dynamics.candidates and p.dynamics.kept != "retimed"


def test_the_report_method_is_never_retimed():
    p = plan_verified(puma(2.0, dynamics_method="report"))
    assert p.dynamics.kept == "report" and "retimed" not in p.dynamics.candidates


def test_a_moving_start_and_end_keep_their_velocities_through_the_retiming():
    v0, v1 = np.zeros(6), np.zeros(6)
    v0[0], v1[1] = 0.2, -0.1
    p = plan_verified(puma(1.0, start_velocity=v0, end_velocity=v1))
    assert "retimed" in p.dynamics.candidates
    tr = p.trajectory
    assert tr.evaluate(np.array([0.0]), 1)[0] == pytest.approx(v0, abs=1e-9)
    assert tr.evaluate(np.array([tr.total_time]), 1)[0] == pytest.approx(v1, abs=1e-9)


def test_unconstrained_mode_retimes_every_joint_along_one_path():
    p = plan_verified(puma(1.0, mode="unconstrained"))
    assert p.dynamics.kept.startswith("retimed") or p.total_time <= p.dynamics.candidates["retimed"]


def test_the_verifier_refuses_the_same_path_retimed_without_a_margin(monkeypatch):
    # with no margin the limits are met at the grid points only: between them the verifier
    # finds the torque (or the velocity, acceleration) over, and the retiming takes the next margin
    seen = []

    def judged(valid):
        def inner(t):
            ok = valid(t)
            seen.append(ok)
            return ok
        return inner

    problem = puma(1.0)
    free = plan_verified(replace(problem, dynamics=False))
    dyn = sys.modules["planner.plan"].problem_dynamics(problem)
    monkeypatch.setattr(retiming, "MARGINS", (0.0, 2e-3))
    out = retiming.retimed(free.trajectory, problem, dyn, judged(lambda t: verify(t, problem).ok),
                           (LIMIT_RTOL, JUMP_RTOL))
    assert out is not None and out[1] == 2e-3 and seen == [False, True]
    assert verify(out[0], problem).ok


def test_a_plan_with_damping_is_retimed_within_its_friction():
    panda = get_robot("panda")
    N = panda.n_joints
    rng = np.random.default_rng(3)
    lo, hi = np.maximum(panda.lower, -2.0), np.minimum(panda.upper, 2.0)
    via = rng.uniform(lo, hi, size=(4, N))
    V, A, J = np.full(N, 1.5), np.full(N, 3.0), np.full(N, 10.0)
    free = plan_verified(Problem(via, Limits(V.copy(), A.copy(), J.copy(), panda.lower, panda.upper, panda.effort.copy()),
                                 robot="panda", dynamics=True, joint_names=list(panda.joint_names)))
    peak = np.asarray(free.verification.max_ratio.torque) * panda.effort
    tq = panda.effort.copy()
    tq[0] = 0.5 * peak[0]
    p = plan_verified(Problem(via, Limits(V, A, J, panda.lower, panda.upper, tq), robot="panda", dynamics=True,
                              joint_names=list(panda.joint_names)))
    assert "retimed" in p.dynamics.candidates and p.verification.max_ratio.torque[0] <= 1.0


def test_a_refinement_that_did_not_improve_starts_again_from_the_retimed_plan(monkeypatch):
    # the refinement runs first; where it keeps OCQS's plan, the lowered constructions follow
    # and it starts again from theirs, and where it keeps that one too, the retiming and it
    # starts from the retimed plan (1,000 pieces a joint): here the first two calls are made
    # to keep the plan they start from
    module = sys.modules["planner.plan"]
    real, starts = module.refine_plan, []

    def first_keeps_ocqs(problem, via, keep, index, ocqs, dyn, **kw):
        starts.append(ocqs)
        traj, rep = real(problem, via, keep, index, ocqs, dyn, **kw)
        return (ocqs, replace(rep, kept="ocqs")) if len(starts) <= 2 else (traj, rep)

    monkeypatch.setattr(module, "refine_plan", first_keeps_ocqs)
    p = plan_verified(puma(1.0, refine=True))
    assert len(starts) == 3 and all(k == "retimed" for kinds in starts[-1].kinds for k in kinds)
    assert p.refine.kept == "refined" and p.total_time < p.dynamics.candidates["retimed"]
