"""The search's decisions do not change when the planner is made faster.

The expected numbers below were produced by the planner by running these same problems,
first as of commit d28d9bb (before the speed-up work), recorded again when the constrained
search learned its tie-break (a candidate that keeps the synchronised time and shortens the
joint's own stretches is taken: docs/ALGORITHM.md, "The search"); they are literals on
purpose. A search that
accepts a different pair changes the searched paths, the phases, a joint's minimised time
or the total, so any of them failing means a decision changed. Totals are compared to a
relative 1e-9 (a reordered floating-point sum may move the last digits, nothing more).
These plans are the report's construction (``spline_states`` off); the spline states that
follow the search by default are judged at the end of the module. Every plan also goes
through the verifier.
"""

import numpy as np
import pytest

from planner.problem import Limits, Problem, SearchOptions
from tests.helpers.plans import plan_verified, puma_problem

RTOL = 1e-9

# (seed, n, N, mode, tight position bounds): n from 2 to 40, N from 1 to 7, both modes.
CASES = [
    (1, 2, 1, "constrained", False), (2, 3, 2, "unconstrained", False), (3, 5, 7, "constrained", True),
    (4, 8, 3, "unconstrained", True), (5, 12, 6, "constrained", False), (6, 17, 4, "unconstrained", False),
    (7, 25, 5, "constrained", True), (8, 40, 6, "unconstrained", False), (9, 33, 1, "constrained", False),
    (10, 2, 7, "unconstrained", True), (11, 20, 7, "constrained", False), (12, 6, 2, "constrained", True),
]


def random_problem(seed, n, N, mode, tight, spline_states=False):
    """Via-points uniform in +-2 rad, limits drawn per joint; tight bounds just outside the
    via-points' range (so that stop pairs and clipped knots occur), else unbounded."""
    rng = np.random.default_rng(seed)
    via = rng.uniform(-2.0, 2.0, size=(n, N))
    v, a, j = rng.uniform(0.5, 2.0, N), rng.uniform(0.3, 2.0, N), rng.uniform(0.3, 3.0, N)
    if tight:
        lo, hi = via.min(0) - rng.uniform(0.01, 0.3, N), via.max(0) + rng.uniform(0.01, 0.3, N)
    else:
        lo, hi = np.full(N, -np.inf), np.full(N, np.inf)
    return Problem(via_points=via, limits=Limits(v, a, j, lo, hi), mode=mode,
                   search=SearchOptions(enabled=True, spline_states=spline_states))


# Recorded with the tie-break (see the module docstring):
# total_time, searched_paths, search_phases, minimized_time (per joint, 12 digits), stop_pairs.
PUMA_EXPECTED = {
    ('constrained', True): (13.92094300951536, [133, 141, 61, 97, 121, 89], [9, 9, 8, 9, 8, 9], [9.26881730712, 8.61757876604, 10.8373652515, 12.378852429, 9.10622800976, 6.35039228084], [3, 4, 5, 5, 5, 5]),
    ('constrained', False): (22.862878926890392, [1, 1, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0], [12.4410301532, 11.4797345517, 18.1619322489, 18.6392584914, 15.5524311919, 11.8871688277], [0, 0, 0, 0, 0, 0]),
    ('unconstrained', True): (11.441501604962943, [145, 73, 89, 45, 37, 45], [6, 6, 6, 5, 4, 5], [8.25107666254, 7.63582714362, 10.8383692141, 11.441501605, 8.86865092486, 6.42735601622], [3, 4, 5, 6, 6, 5]),
    ('unconstrained', False): (18.639258491359787, [1, 1, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0], [12.4410301532, 11.4797345517, 18.1619322489, 18.6392584914, 15.5524311919, 11.8871688277], [0, 0, 0, 0, 0, 0]),
}
RANDOM_EXPECTED = [
    (2.824159544051234, [17], [3], [2.82415954405], [2]),
    (6.6102658227036715, [17, 17], [3, 3], [5.96021863785, 6.6102658227], [3, 3]),
    (12.068804335028588, [61, 41, 77, 41, 57, 57, 41], [3, 5, 8, 6, 8, 4, 8], [7.81950258715, 9.99445814075, 6.37746519809, 6.79946007591, 5.19123404376, 7.29963928658, 9.1440691797], [4, 2, 4, 4, 4, 3, 4]),
    (18.39293625180879, [57, 21, 45], [5, 4, 6], [12.4682192683, 14.586916695, 18.3929362518], [5, 8, 6]),
    (40.553904234686804, [89, 81, 81, 137, 85, 117], [6, 6, 6, 6, 8, 6], [12.4349705987, 38.5024524176, 25.4579785318, 20.9397371883, 23.7639290403, 18.5584387669], [6, 7, 9, 10, 10, 8]),
    (32.53137603542992, [141, 81, 85, 77], [8, 6, 5, 6], [22.412468143, 32.5313760354, 31.8349789845, 28.7775949515], [12, 13, 12, 14]),
    (90.17457643916704, [197, 165, 185, 229, 149], [8, 8, 8, 8, 9], [53.6705412312, 61.2327440711, 53.851915797, 76.0869704026, 45.2215922648], [11, 12, 15, 11, 16]),
    (128.8801019138448, [209, 149, 429, 221, 273, 89], [6, 5, 4, 7, 8, 5], [69.1811468153, 89.0697573269, 61.9663117557, 52.2692170322, 94.7903749803, 128.880101914], [26, 30, 28, 28, 23, 30]),
    (71.2934991546442, [145], [8], [71.2934991546], [23]),
    (3.0420726940330467, [17, 17, 17, 17, 17, 17, 17], [3, 3, 3, 3, 3, 3, 3], [1.02191240948, 2.06069223664, 1.08446688675, 3.04207269403, 1.82086443545, 3.00346369316, 0.879280709025], [2, 2, 2, 2, 2, 2, 2]),
    (68.54383762868383, [233, 277, 341, 121, 121, 301, 221], [9, 10, 8, 8, 10, 10, 8], [44.9981298514, 29.4155893939, 48.9021917581, 53.3509848733, 39.931044726, 34.0122441458, 40.4413404727], [7, 12, 6, 11, 10, 13, 8]),
    (16.81770067343197, [49, 53], [5, 5], [13.0888859955, 13.8613029655], [2, 5]),
]


def _check(p, expected):
    total, paths, phases, minimized, stops = expected
    assert p.total_time == pytest.approx(total, rel=RTOL, abs=0.0)
    assert [r.searched_paths for r in p.per_joint] == paths
    assert [r.search_phases for r in p.per_joint] == phases
    assert [r.minimized_time for r in p.per_joint] == pytest.approx(minimized, rel=1e-10)
    assert [r.stop_pairs for r in p.per_joint] == stops


@pytest.mark.parametrize("mode, search", list(PUMA_EXPECTED))
def test_puma_search_accepts_the_recorded_pairs(mode, search):
    _check(plan_verified(puma_problem(mode, search, spline_states=False)), PUMA_EXPECTED[(mode, search)])


@pytest.mark.parametrize("case, expected", list(zip(CASES, RANDOM_EXPECTED)), ids=[f"seed{c[0]}" for c in CASES])
def test_random_search_accepts_the_recorded_pairs(case, expected):
    _check(plan_verified(random_problem(*case)), expected)


# ---- the spline states after the search (docs/ALGORITHM.md, "Spline states") --------------------

@pytest.mark.parametrize("mode", ["constrained", "unconstrained"])
def test_puma_spline_states_shorten_the_searched_plan(mode):
    searched = plan_verified(puma_problem(mode, spline_states=False))
    p = plan_verified(puma_problem(mode))
    assert p.total_time < searched.total_time
    if mode == "constrained":  # 13.921 -> 13.418 s (the refined plan: 13.156 s)
        assert p.total_time == pytest.approx(13.418, abs=1e-3)
    # the search's own figures are the report's construction's either way
    assert [r.searched_paths for r in p.per_joint] == [r.searched_paths for r in searched.per_joint]


@pytest.mark.parametrize("case", CASES, ids=[f"seed{c[0]}" for c in CASES])
def test_spline_states_never_slow_a_c1_plan(case):
    """C1 takes the spline states only when they make the faster plan, compensated as the plan is."""
    searched = plan_verified(random_problem(*case))
    p = plan_verified(random_problem(*case, spline_states=True))
    assert p.total_time <= searched.total_time * (1 + 1e-12)


@pytest.mark.parametrize("N", [1, 2, 3, 6])
@pytest.mark.parametrize("n", [1, 2, 7, 8, 9, 15, 16, 17, 127, 128, 129, 200, 257, 1000, 1027])
def test_the_compiled_search_sums_a_joints_times_as_numpy_does(n, N):
    # the unconstrained search's per-joint totals, once numpy's sum(axis=0): in order over the
    # rows for several joints, pairwise along the column for one (found by a differential
    # review of the compiled search: a one-joint tol between the two sums' gains ran one more phase)
    from planner.ocqs.search import _axis0_sum

    x = np.random.default_rng(n * 10 + N).normal(size=n) * 10.0 ** np.random.default_rng(n).uniform(-6, 6, n)
    assert _axis0_sum(x, N) == np.ascontiguousarray(np.tile(x[:, None], (1, N))).sum(axis=0)[0]


def test_one_joint_tol_between_two_summation_orders_keeps_numpys_decision():
    # the case the review found: tol placed between the phase-6 gain of numpy's pairwise sum and
    # that of an in-order sum; numpy's (the search before it was compiled) stops after 7 phases
    rng = np.random.default_rng(0)
    via = np.array([-0.7251805046864832, -0.9328549149811252, -0.9474173317936855, 0.48135169259581645,
                    0.17239633201259152, -0.06316137260747712, -0.6381277005715666, -0.5865667661264147,
                    -0.5984863542939551, -1.2730002043189255, -2.362850779389259, -3.4971250112123258,
                    -2.0738235666442915, -0.5323267369633264, -1.8566428040463714, -1.403025593159717,
                    0.21163926146054335, 0.26319569244472546, -0.35652605621236316, -1.7358313096472437,
                    -2.7810399091359415, -2.9154911091154343, -2.8919739576920476, -3.4753165975793348,
                    -4.553634691443112, -4.915431677550998, -5.372647303004202, -5.715205584234778,
                    -5.160849207986615, -4.475507793469382, -3.5058622578312972, -3.9175604780795092,
                    -3.130343783793759, -3.27485993003226, -3.7320343487397185, -3.8890062703033363,
                    -5.224835907122363, -5.758033065700913, -5.073162635838237, -4.266600782127309,
                    -2.9744435697778124, -3.7605622835708106, -1.8700049265837846, -1.2589812682128998,
                    -0.326474102224925, -0.3955191993866163, 0.9836564333071927, 1.1349461775843954,
                    0.3512893592581271, 0.9375700611923222, 1.1008547693208859, 0.8929891013988585,
                    0.017706833975241976, -0.26562322308671577, 0.026186429250922072, 0.4534910267315966,
                    -0.4213944715771262, 0.5263144640337019, 2.08057797275947])[:, None]
    del rng
    lim = Limits(velocity=[0.826191381375508], acceleration=[1.1206281274103744], jerk=[3.7839923144069627],
                 lower=[-np.inf], upper=[np.inf])
    p = plan_verified(Problem(via_points=via, limits=lim, mode="unconstrained", search=SearchOptions(
        tol=1.2949600922e-05, theta_div=0.30973573263414206, spline_states=False)))
    row = p.per_joint[0]
    assert (row.search_phases, row.searched_paths) == (7, 189)
