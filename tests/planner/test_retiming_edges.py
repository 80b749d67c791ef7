"""Edge cases of the retiming (planner.dynamics.retiming, method "joint", C1) through the whole
planner: long programs, joints that hold still, limits decades apart across the joints, tiny
moves beside large ones, moving start and end velocities, unconstrained mode, repeated
via-points, the PUMA 600 with its payload and the Panda (its damping: the friction rows).

Every problem binds its torque: the torque limit of joint 1 (about the vertical: no gravity)
at 0.3-0.95 of the unscaled plan's peak, in some cases a second joint's too, never below 1.2 x
the gravity torque along the unscaled path (as in test_dynamic_scaling_random.py). Each is
planned with the retiming and without it (``_retimed_candidates`` replaced by the identity),
both through the verifier gate, and the plan with the retiming must be

- verified, with its torque within the limits;
- never slower than the plan without it, nor than any candidate that is not a retiming;
- the fastest of its report's candidates when it is a retiming, and its own kept candidate;
- keeping the moving start and end velocities;
- refused (if at all) exactly as the plan without it is, never with an internal error;
- not much slower to compute (10 x the time without the retiming, plus a few seconds).

A handful of cases in the default run; the many-cases versions with ``--runslow``.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner import InfeasibleProblem, InvalidProblem, Limits, Problem
from planner.dynamics import gravity_torques, retiming
from planner.errors import InternalError
from planner.robots import get_robot, load_model
from tests.helpers.plans import plan_verified
from tests.planner.test_dynamic_scaling_random import ARMS as RANDOM_ARMS
from tests.planner.test_dynamic_scaling_random import HYP

# the random torque tests' settings and arms, and the Panda
ARMS = {**RANDOM_ARMS, "panda": (np.full(7, 1.5), np.full(7, 3.0), np.full(7, 10.0))}
KINDS = ("long", "still", "decades", "tiny", "moving", "unconstrained", "repeated", "payload", "panda", "mixed")
SLOWDOWN, SLOWDOWN_SLACK = 10.0, 5.0  # the retiming's planning time at most 10 x without it, plus 5 s


# --- the problems ----------------------------------------------------------------------------

def case(seed: int, kind: str) -> dict:
    """One problem's ingredients of the given ``kind`` (KINDS), from a seeded generator; its
    torque limits are set from its unscaled plan (:func:`torque_bound`)."""
    rng = np.random.default_rng([seed, KINDS.index(kind)])
    robot = {"panda": "panda", "payload": "puma600"}.get(kind) or str(rng.choice(sorted(ARMS)))
    info = get_robot(robot)
    N = info.n_joints
    V, A, J = (x.copy() for x in ARMS[robot])
    lo, hi = np.maximum(info.lower, -2.5), np.minimum(info.upper, 2.5)
    kw = {}
    if kind == "long":  # a walk of 20-60 via-points with moderate steps
        via = [rng.uniform(lo, hi)]
        for _ in range(int(rng.integers(20, 61)) - 1):
            via.append(np.clip(via[-1] + rng.normal(scale=0.4, size=N), lo, hi))
        via = np.array(via)
        if rng.random() < 0.3:
            kw["mode"] = "unconstrained"
    else:
        via = rng.uniform(lo, hi, size=(int(rng.integers(3, 7)), N))
    n = len(via)
    if kind in ("still", "mixed"):  # some joints hold still (joint 1 keeps moving: its torque binds)
        cols = rng.choice(np.arange(1, N), size=int(rng.integers(1, N - 1)), replace=False)
        via[:, cols] = via[0, cols]
    if kind in ("decades", "mixed"):  # V, A, J from 1e-2 to 1e2 of the arm's; the slow joints move as far as they can
        f = 10.0 ** rng.uniform(-2.0, 2.0, size=N)
        f[rng.integers(N)], f[rng.integers(N)] = 1e-2, 1e2
        V, A, J = V * f, A * f * rng.uniform(0.5, 2.0), J * f * rng.uniform(0.5, 2.0)
        via = np.clip(via[0] + (via - via[0]) * np.minimum(f, 1.0), lo, hi)
    if kind in ("tiny", "mixed"):  # one stretch of 1e-7 to 1e-3 rad per joint beside the large ones
        i = int(rng.integers(0, n - 1))
        step = rng.choice([-1.0, 1.0], size=N) * 10.0 ** rng.uniform(-7.0, -3.0, size=N)
        via[i + 1] = np.clip(via[i] + step, lo, hi)
    if kind in ("moving", "mixed"):  # towards the next via-point at the start, from the last one at the end
        toward = (np.sign(via[1] - via[0]), np.sign(via[-1] - via[-2]))
        for end, sign in zip(("start_velocity", "end_velocity"), toward):
            if rng.random() < 0.8:
                kw[end] = rng.uniform(0.05, 0.5, size=N) * np.minimum(V, 1.0) * sign
    if kind == "unconstrained" or (kind == "mixed" and rng.random() < 0.5):
        kw["mode"] = "unconstrained"
    if kind in ("repeated", "mixed"):  # repeats anywhere, the first and last rows too
        for i in rng.choice([0, len(via) - 1, int(rng.integers(0, len(via)))], size=int(rng.integers(1, 3))):
            via = np.insert(via, i, via[i], axis=0)
    payload = kind == "payload" or (robot == "puma600" and rng.random() < 0.3)
    frac = float(rng.uniform(0.3, 0.95))
    second = (int(rng.integers(1, N)), float(rng.uniform(0.3, 0.95))) if rng.random() < 0.5 else None
    return dict(robot=robot, via=via, vaj=(V, A, J), payload=payload, kw=kw, frac=frac, second=second)


def problem(c: dict, torque=None) -> Problem:
    info = get_robot(c["robot"])
    V, A, J = (np.array(x, float) for x in c["vaj"])
    tq = info.effort.copy() if torque is None else np.array(torque, float)
    kw = {k: np.array(v, float) for k, v in c["kw"].items() if k != "mode"}
    return Problem(np.array(c["via"], float), Limits(V, A, J, info.lower.copy(), info.upper.copy(), tq),
                   mode=c["kw"].get("mode", "constrained"), robot=c["robot"], dynamics=True, payload=c["payload"],
                   joint_names=list(info.joint_names), **kw)


def refused_clearly(exc: Exception, c: dict) -> None:
    """A refusal is one of the planner's two, an InvalidProblem naming its field (with a
    moving state: that state's)."""
    assert not isinstance(exc, InternalError), exc
    assert isinstance(exc, (InvalidProblem, InfeasibleProblem)), exc
    if isinstance(exc, InvalidProblem):
        assert exc.field, exc
        assert exc.field.split(".")[0] in ("start_state", "end_state", "dynamics_method"), exc


def torque_bound(c: dict) -> Problem | None:
    """The problem of ``c`` with its torque binding, from its plan at the robot's own limits
    (None when that plan is refused: the refusal is then checked to be a clear one)."""
    info = get_robot(c["robot"])
    try:
        free = plan_verified(problem(c))
    except (InvalidProblem, InfeasibleProblem, InternalError) as exc:
        refused_clearly(exc, c)
        return None
    model = load_model(c["robot"], c["payload"])
    tr = free.trajectory
    gravity = np.abs(gravity_torques(model, model.createData(), tr.evaluate(tr.sample_times(1000.0), 0))).max(axis=0)
    peak = np.asarray(free.verification.max_ratio.torque) * info.effort
    tq = info.effort.copy()
    tq[0] = max(c["frac"] * peak[0], 1.2 * gravity[0])
    if c["second"] is not None:
        j, f = c["second"]
        tq[j] = min(info.effort[j], max(f * peak[j], 1.2 * gravity[j]))
    return problem(c, tq)


# --- the check -------------------------------------------------------------------------------

def planned(prob: Problem, retime: bool):
    """(plan or the exception it raised, seconds); without the retiming ``_retimed_candidates``
    is the identity (planner.plan, the module: the name planner.plan is the function)."""
    module = sys.modules["planner.plan"]
    with pytest.MonkeyPatch.context() as mp:
        if not retime:
            mp.setattr(module, "_retimed_candidates", lambda problem, index, built, unscaled, **kw: built)
        t = time.perf_counter()
        try:
            out = plan_verified(prob)
        except (InvalidProblem, InfeasibleProblem, InternalError) as exc:
            out = exc
        return out, time.perf_counter() - t


def check(c: dict) -> dict:
    """The assertions of the module's docstring on the case ``c``; returns what was seen."""
    prob = torque_bound(c)
    if prob is None:
        return {"refused": "setup"}
    p, t_ret = planned(prob, True)
    q, t_no = planned(prob, False)
    assert t_ret <= SLOWDOWN * t_no + SLOWDOWN_SLACK, (t_ret, t_no)
    if isinstance(p, Exception) or isinstance(q, Exception):  # the retiming refuses nothing the plan without it plans
        for exc in (p, q):
            if isinstance(exc, Exception):
                refused_clearly(exc, c)
        assert type(p) is type(q), (p, q)
        return {"refused": type(p).__name__}
    d = p.dynamics
    assert d.method == "joint"
    assert max(p.verification.max_ratio.torque) <= 1.0 + 1e-6
    assert p.total_time <= q.total_time  # never slower than without the retiming
    others = [v for k, v in d.candidates.items() if not k.startswith("retimed")]
    assert others and p.total_time <= min(others) * (1.0 + 1e-12)
    assert "retimed" not in q.dynamics.candidates and q.dynamics.retiming_margin is None
    if d.kept.startswith("retimed"):
        assert d.retiming_margin in retiming.MARGINS
        assert p.total_time == d.candidates[d.kept] == min(d.candidates.values())
        assert p.total_time < q.total_time
        assert all(k == retiming.KIND for kinds in p.trajectory.kinds for k in kinds)
        # the via-points at their retimed instants
        vt = np.asarray(p.trajectory.via_times)
        assert np.all(np.diff(vt, axis=1) >= 0.0) and vt[:, 0].max() == 0.0
        for j in range(prob.N):
            at = p.trajectory.evaluate(vt[j], 0)[:, j]
            scale = max(np.ptp(prob.via_points[:, j]), 1e-300)
            assert np.allclose(at, prob.via_points[:, j], rtol=0.0, atol=1e-8 * max(scale, 1.0)), j
    else:
        assert d.retiming_margin is None and p.total_time == q.total_time
        assert all(v >= p.total_time for k, v in d.candidates.items() if k.startswith("retimed"))
    tr = p.trajectory
    for name, at in (("start_velocity", 0.0), ("end_velocity", tr.total_time)):
        v = getattr(prob, name)
        want = np.zeros(prob.N) if v is None else np.asarray(v, float)
        got = tr.evaluate(np.array([at]), 1)[0]
        assert got == pytest.approx(want, abs=1e-9 * max(1.0, float(np.abs(want).max()))), name
    return {"kept": d.kept, "candidates": sorted(d.candidates), "time": p.total_time,
            "without": q.total_time, "t_ret": t_ret, "t_no": t_no}


# --- the default run: a handful ----------------------------------------------------------------

FAST = [(3, "still"), (0, "decades"), (1, "tiny"), (1, "moving"), (1, "repeated"), (7, "payload"), (6, "panda"),
        (4, "unconstrained"), (6, "mixed")]


@pytest.mark.parametrize("seed, kind", FAST)
def test_a_retimed_plan_is_verified_and_never_slower(seed, kind):
    check(case(seed, kind))


def test_a_long_program_is_retimed_verified_and_never_slower():
    seen = check(case(3, "long"))
    assert seen.get("kept", "").startswith("retimed")


def test_a_stretch_of_a_nanometre_beside_radians():
    # one joint's step of 1e-9 rad next to the others' radians: grid intervals of a few ulps
    c = case(0, "tiny")
    via = np.array(c["via"], float)
    via[1, 2] = via[0, 2] + 1e-9
    check(dict(c, via=via))


# --- with --runslow: many -------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(1, 13))
def test_retimed_plans_many(seed, kind):
    check(case(seed, kind))


@st.composite
def drawn(draw):
    c = case(draw(st.integers(0, 2 ** 32 - 1)), draw(st.sampled_from(KINDS)))
    c["frac"] = draw(st.floats(0.3, 0.95))
    c["second"] = draw(st.one_of(st.none(), st.tuples(st.integers(1, len(c["vaj"][0]) - 1), st.floats(0.3, 0.95))))
    return c


@pytest.mark.slow
@settings(max_examples=120, **HYP)
@given(c=drawn())
def test_retimed_plans_hypothesis(c):
    check(c)


# --- the retiming with a moving end: its own state at the limits ---------------------------

@pytest.mark.parametrize("seed", [2, 3, 4, 6, 8])
def test_a_plan_ending_in_motion_at_its_acceleration_limits_is_retimed(seed):
    # a C1 plan often reaches its moving state with two joints at their acceleration limits:
    # with x = 1 there, the interval before it had no room for the margin, and 29 of 36 moving
    # cases had no retimed candidate; the intervals next to the state (retiming.WINDOWS) take
    # the limits themselves
    p = plan_verified(torque_bound(case(seed, "moving")))
    assert "retimed" in p.dynamics.candidates or "retimed unscaled" in p.dynamics.candidates


def test_the_moving_cases_keep_their_states_when_retimed():
    # the moving case of the default run is retimed: its start and end velocities are the problem's
    c = case(1, "moving")
    prob = torque_bound(c)
    assert prob.start_velocity is not None and prob.end_velocity is not None
    seen = check(c)
    assert seen["kept"].startswith("retimed")

