"""The refinement's torque-constrained answer against the same transcription with free step
durations (bench/reference_torque.py, written independently of planner/refine/transcription.py).

The refinement (constrained mode, C1, with the dynamics) solves over 20 equal steps per
stretch with |tau| <= tau_lim inside its program; the reference lets every step's duration
(shared by the joints) be a variable of its own, the torque constrained at the nodes (both
adjacent controls) and the step middles, started from the refined plan. Asserted: the
reference converged, it is not worse than its start (a worse reference would be a failed
one), and the refined time is within 0.5 % of it. Every refined plan goes through the
verifier (torque at 1 kHz).
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("casadi")
pytest.importorskip("pinocchio")

from tests.helpers.plans import assert_verified  # noqa: E402

BENCH = Path(__file__).resolve().parents[2] / "bench"


@pytest.fixture(scope="module")
def ref():
    """bench/reference_torque.py as a module (bench/ is not a package; the script puts
    bench/ on the path for bench/puma.py, the report's case)."""
    spec = importlib.util.spec_from_file_location("reference_torque", BENCH / "reference_torque.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault(spec.name, mod)  # its dataclass looks its module up there
    spec.loader.exec_module(sys.modules[spec.name])
    return sys.modules[spec.name]


def _check(refined, r, slack=1.005):
    assert r.converged, f"the free-step reference did not converge: {r.status} after {r.iterations} iterations"
    assert r.torque_ok, f"the reference's own torque exceeds its limit at its points: {r.torque_points:.6f}"
    assert r.time <= refined.total_time + 1e-3, \
        f"the reference ({r.time:.6f} s) is worse than the refined plan it started from ({refined.total_time:.6f} s)"
    assert refined.total_time <= slack * r.time, \
        f"refined {refined.total_time:.6f} s is more than {slack} x the free-step reference's {r.time:.6f} s"


@pytest.mark.slow
def test_refined_within_half_a_percent_of_free_steps_at_2_nm(ref):
    """The report's case, joint 1 at 2 N m (the others Table 2's): 13.1556 s refined against
    13.1508 s with free steps (ratio 1.00036; IPOPT about 400-500 iterations, 45-110 s)."""
    tau = ref.torque_limits(2.0)
    refined = ref.refined_plan(tau)
    assert_verified(refined)
    assert refined.refine.kept == "refined", refined.refine.reason
    r = ref.free_step_reference(refined, tau)
    _check(refined, r)


def test_refined_within_half_a_percent_of_free_steps_one_stretch(ref):
    """The report's first stretch alone (its first two via-points, 20 steps), joint 1 at 2 N m:
    the same checks on a program small enough for the default run (2.6842 s refined against
    2.6833 s with free steps, about 30 iterations)."""
    tau = ref.torque_limits(2.0)
    refined = ref.plan(ref.Problem(ref.VIA[:2], ref.limits(tau), robot=ref.ROBOT, dynamics=True, refine=True))
    assert_verified(refined)
    assert refined.refine.kept == "refined", refined.refine.reason
    r = ref.free_step_reference(refined, tau)
    _check(refined, r)
    assert np.all(r.h > 0)
