"""The search's decisions do not change when the planner is made faster.

The expected numbers below were produced by the planner as of commit d28d9bb (before the
speed-up work), by running these same problems; they are literals on purpose. A search that
accepts a different pair changes the searched paths, the phases, a joint's minimised time
or the total, so any of them failing means a decision changed. Totals are compared to a
relative 1e-9 (a reordered floating-point sum may move the last digits, nothing more).
Every plan also goes through the verifier.
"""

import numpy as np
import pytest

from conftest import plan_verified, puma_problem
from planner.problem import Limits, Problem, SearchOptions

RTOL = 1e-9

# (seed, n, N, mode, tight position bounds): n from 2 to 40, N from 1 to 7, both modes.
CASES = [
    (1, 2, 1, "constrained", False), (2, 3, 2, "unconstrained", False), (3, 5, 7, "constrained", True),
    (4, 8, 3, "unconstrained", True), (5, 12, 6, "constrained", False), (6, 17, 4, "unconstrained", False),
    (7, 25, 5, "constrained", True), (8, 40, 6, "unconstrained", False), (9, 33, 1, "constrained", False),
    (10, 2, 7, "unconstrained", True), (11, 20, 7, "constrained", False), (12, 6, 2, "constrained", True),
]


def random_problem(seed, n, N, mode, tight):
    """Via-points uniform in +-2 rad, limits drawn per joint; tight bounds just outside the
    via-points' range (so that stop pairs and clipped knots occur), else unbounded."""
    rng = np.random.default_rng(seed)
    via = rng.uniform(-2.0, 2.0, size=(n, N))
    v, a, j = rng.uniform(0.5, 2.0, N), rng.uniform(0.3, 2.0, N), rng.uniform(0.3, 3.0, N)
    if tight:
        lo, hi = via.min(0) - rng.uniform(0.01, 0.3, N), via.max(0) + rng.uniform(0.01, 0.3, N)
    else:
        lo, hi = np.full(N, -np.inf), np.full(N, np.inf)
    return Problem(via_points=via, limits=Limits(v, a, j, lo, hi), mode=mode, search=SearchOptions(enabled=True))


# Recorded before the speed-up (see the module docstring):
# total_time, searched_paths, search_phases, minimized_time (per joint, 12 digits), stop_pairs.
PUMA_EXPECTED = {
    ('constrained', True): (13.992159210748706, [53, 69, 69, 57, 61, 61], [10, 9, 9, 10, 9, 9], [11.5144174527, 12.1714906497, 11.8736749698, 13.1507884004, 11.4711904848, 9.77339066556], [1, 1, 3, 4, 2, 1]),
    ('constrained', False): (22.862878926890392, [1, 1, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0], [12.4410301532, 11.4797345517, 18.1619322489, 18.6392584914, 15.5524311919, 11.8871688277], [0, 0, 0, 0, 0, 0]),
    ('unconstrained', True): (11.441501604962943, [145, 73, 89, 45, 37, 45], [6, 6, 6, 5, 4, 5], [8.25107666254, 7.63582714362, 10.8383692141, 11.441501605, 8.86865092486, 6.42735601622], [3, 4, 5, 6, 6, 5]),
    ('unconstrained', False): (18.639258491359787, [1, 1, 1, 1, 1, 1], [0, 0, 0, 0, 0, 0], [12.4410301532, 11.4797345517, 18.1619322489, 18.6392584914, 15.5524311919, 11.8871688277], [0, 0, 0, 0, 0, 0]),
}
RANDOM_EXPECTED = [
    (2.824159544051234, [17], [3], [2.82415954405], [2]),
    (6.6102658227036715, [17, 17], [3, 3], [5.96021863785, 6.6102658227], [3, 3]),
    (11.599090603111755, [29, 33, 29, 29, 29, 33, 33], [3, 4, 5, 6, 5, 4, 4], [9.80362569763, 10.9329977348, 7.41477633357, 8.99852859957, 8.89276041726, 9.01400268515, 10.8075603901], [1, 1, 2, 1, 0, 1, 2]),
    (18.39293625180879, [57, 21, 45], [5, 4, 6], [12.4682192683, 14.586916695, 18.3929362518], [5, 8, 6]),
    (41.46330468859768, [37, 41, 41, 37, 37, 37], [8, 4, 4, 6, 7, 6], [16.6602940975, 39.918261091, 30.3445189505, 28.586785866, 30.5499777319, 23.0085583513], [1, 7, 4, 3, 8, 2]),
    (32.53137603542992, [141, 81, 85, 77], [8, 6, 5, 6], [22.412468143, 32.5313760354, 31.8349789845, 28.7775949515], [12, 13, 12, 14]),
    (90.23219646652261, [85, 93, 57, 89, 65], [9, 6, 9, 6, 9], [60.5272649481, 64.0912993021, 60.9450819574, 79.8632059728, 52.4807439637], [2, 6, 8, 6, 4]),
    (128.8801019138448, [209, 149, 429, 221, 273, 89], [6, 5, 4, 7, 8, 5], [69.1811468153, 89.0697573269, 61.9663117557, 52.2692170322, 94.7903749803, 128.880101914], [26, 30, 28, 28, 23, 30]),
    (71.2934991546442, [145], [8], [71.2934991546], [23]),
    (3.0420726940330467, [17, 17, 17, 17, 17, 17, 17], [3, 3, 3, 3, 3, 3, 3], [1.02191240948, 2.06069223664, 1.08446688675, 3.04207269403, 1.82086443545, 3.00346369316, 0.879280709025], [2, 2, 2, 2, 2, 2, 2]),
    (68.43739737498308, [209, 57, 121, 89, 169, 77, 225], [9, 11, 9, 11, 10, 11, 10], [48.9649631853, 37.7361430489, 55.2574359436, 58.3035255903, 48.086374701, 43.1951370555, 49.3935196365], [3, 1, 2, 5, 3, 0, 2]),
    (16.81770067343197, [49, 53], [5, 5], [13.7051278142, 14.3045018499], [1, 4]),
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
    _check(plan_verified(puma_problem(mode, search)), PUMA_EXPECTED[(mode, search)])


@pytest.mark.parametrize("case, expected", list(zip(CASES, RANDOM_EXPECTED)), ids=[f"seed{c[0]}" for c in CASES])
def test_random_search_accepts_the_recorded_pairs(case, expected):
    _check(plan_verified(random_problem(*case)), expected)
