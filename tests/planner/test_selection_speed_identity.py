"""The compiled fast paths against the Python and numpy code they replace, bit for bit.

- ``selection._select_c1``: C1's pair selection in one kernel, against ``select_pairs``'
  Python sweeps (taken when the connections are C1's but not :data:`C1_CONNECTIONS` itself);
- ``c1._stretch_times`` in ``c1.constrained``: against the vectorised fixed-point loop it
  replaced (:func:`_constrained_reference`);
- ``table.over_limits_kernel``: against ``poly.range_of``'s decisions (:func:`_over_limits_reference`).

Each is compared inside real plans (the report's case and generated problems, every plan
verified) and the last one also on synthetic tables near the limits, with nan and cubic pieces.
"""

from __future__ import annotations

import importlib
from dataclasses import fields

import numpy as np
import pytest

from planner import poly
from planner.connections import c1, table
from planner.connections.c1 import next_feasible_array
from planner.connections.table import LIMIT_KEEP, ConnectionTable, Timing
from planner.ocqs import selection
from planner.ocqs.selection import C1_CONNECTIONS, Connections
from tests.helpers import stress as sg
from tests.helpers.plans import plan_verified, puma_problem

plan_module = importlib.import_module("planner.plan")
compensation = importlib.import_module("planner.ocqs.compensation")


def _constrained_reference(pairs, vlim, alim) -> Timing:
    """c1.constrained as it was before its compiled loop: numpy over every stretch at once."""
    n, N = pairs.dA.shape
    before, after = pairs.before_via(), pairs.after_via()
    cmin = c1._shortest(pairs, vlim, alim)
    fixed = after[:-1] + before[1:]
    ends = (pairs.p_end[:-1], pairs.v_end[:-1], pairs.p_start[1:], pairs.v_start[1:], vlim, alim)
    S = (fixed + cmin).max(axis=1)
    for _ in range(4 * N + 4):
        got = next_feasible_array(S[:, None] - fixed, *ends)
        S_new = np.maximum(S, (fixed + got).max(axis=1))
        if np.all(S_new <= S):
            break
        S = S_new
    conn = np.maximum(S[:, None] - fixed, cmin)
    via = np.concatenate([[0.0], np.cumsum(S)])
    own = pairs.duration.sum(0) + cmin.sum(0)
    return Timing(conn, np.tile(via, (N, 1)), np.zeros(N), float(via[-1]), own)


def _over_limits_reference(conns: ConnectionTable, vlim, alim) -> list[tuple[int, int]]:
    """table.over_limits as it was before its kernel: poly.range_of on every piece."""
    n1, N, P = conns.durations.shape
    mask = np.arange(P)[None, None, :] < conns.count[..., None]
    kj = np.argwhere(mask)[:, :2]
    c, d = conns.coeffs[mask], conns.durations[mask]
    bad = np.zeros((n1, N), bool)
    for order, L in ((1, vlim), (2, alim)):
        if len(d) == 0:
            break
        lim = np.broadcast_to(np.asarray(L, float), (n1, N))[kj[:, 0], kj[:, 1]]
        with np.errstate(invalid="ignore"):
            lo, hi = poly.range_of(c, 0.0, d, order)
            over = np.maximum(np.abs(lo), np.abs(hi)) > lim * (1.0 + LIMIT_KEEP)
        bad[kj[over, 0], kj[over, 1]] = True
    return [(int(k), int(j)) for k, j in zip(*np.nonzero(bad))]


def _same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.dtype == b.dtype and a.tobytes() == b.tobytes()


def _same_pairs(a, b) -> bool:
    return all(_same_bits(getattr(a, f.name), getattr(b, f.name)) for f in fields(a))


class _Checks:
    """Wraps the three fast paths in the planner with a comparison against their references."""

    def __init__(self, monkeypatch):
        self.counts = {"select": 0, "constrained": 0, "over_limits": 0}
        select, constrained, over = plan_module.select_pairs, c1.constrained, compensation.over_limits

        def checked_select(start, candidates, vlim, alim, jlim, mode, extra=(), connections=selection.C2_CONNECTIONS):
            got = select(start, candidates, vlim, alim, jlim, mode, extra=extra, connections=connections)
            if connections is C1_CONNECTIONS:
                python = Connections(*C1_CONNECTIONS)  # equal, not the same object: the Python sweeps
                want = select(start, candidates, vlim, alim, jlim, mode, extra=extra, connections=python)
                assert _same_pairs(got, want)
                self.counts["select"] += 1
            return got

        def checked_constrained(pairs, vlim, alim):
            got = constrained(pairs, vlim, alim)
            want = _constrained_reference(pairs, vlim, alim)
            for f in fields(Timing):
                assert _same_bits(getattr(got, f.name), getattr(want, f.name)), f.name
            self.counts["constrained"] += 1
            return got

        def checked_over(conns, vlim, alim):
            got = over(conns, vlim, alim)
            assert got == _over_limits_reference(conns, vlim, alim)
            self.counts["over_limits"] += 1
            return got

        monkeypatch.setattr(plan_module, "select_pairs", checked_select)
        monkeypatch.setattr(c1, "constrained", checked_constrained)
        monkeypatch.setattr(compensation, "over_limits", checked_over)


@pytest.mark.parametrize("mode", ["constrained", "unconstrained"])
@pytest.mark.parametrize("continuity", ["C1", "C2"])
def test_the_report_case_takes_the_same_steps(monkeypatch, mode, continuity):
    checks = _Checks(monkeypatch)
    plan_verified(puma_problem(mode, continuity=continuity))
    assert checks.counts["over_limits"] > 0
    if continuity == "C1":
        assert checks.counts["select"] >= 1
        assert checks.counts["constrained"] > 0 or mode == "unconstrained"


@pytest.mark.parametrize("seed", range(24))
def test_generated_problems_take_the_same_steps(monkeypatch, seed):
    case = sg.generate(seed, sg.FAST, continuity="C1", mode="constrained" if seed % 3 else "unconstrained")
    checks = _Checks(monkeypatch)
    if case.no_motion:
        return
    plan_verified(case.with_(refine=False, search=True).problem())
    assert checks.counts["over_limits"] > 0


def _random_table(rng, K: int, N: int) -> tuple[ConnectionTable, np.ndarray, np.ndarray]:
    P = 3
    count = rng.integers(0, P + 1, (K, N)).astype(np.int64)
    durs = rng.uniform(0.0, 2.0, (K, N, P)) * (rng.random((K, N, P)) < 0.9)
    coeffs = rng.normal(size=(K, N, P, 4))
    coeffs[..., 3] *= rng.random((K, N, P)) < 0.5  # quadratic pieces (C1) next to cubic ones (C2)
    V, A = rng.uniform(0.5, 3.0, N), rng.uniform(0.5, 3.0, N)
    # pieces whose largest |v| or |a| sits on the limit, a rounding either side of it
    for _ in range(K * N):
        k, j, p = rng.integers(K), rng.integers(N), rng.integers(P)
        which = rng.integers(3)
        f = (1.0 + LIMIT_KEEP) * (1.0 + rng.choice([-1, 0, 1]) * np.finfo(float).eps * rng.integers(0, 3))
        c = coeffs[k, j, p]
        if which == 0:
            c[1], c[2], c[3] = V[j] * f * rng.choice([-1.0, 1.0]), 0.0, 0.0
        elif which == 1:
            c[2], c[3] = A[j] * f / 2.0 * rng.choice([-1.0, 1.0]), 0.0
        else:
            c[1] = np.nan if rng.random() < 0.5 else np.inf
    return ConnectionTable(durs, coeffs, count, np.zeros((K, N), bool)), V, A


@pytest.mark.parametrize("seed", range(40))
def test_over_limits_decides_as_the_ranges_do(seed):
    rng = np.random.default_rng([seed, 77])
    K, N = int(rng.integers(1, 9)), int(rng.integers(1, 7))
    conns, V, A = _random_table(rng, K, N)
    assert table.over_limits(conns, V, A) == _over_limits_reference(conns, V, A)
    per_connection = (V[None, :] * rng.uniform(0.5, 1.0, (K, 1)), A[None, :] * rng.uniform(0.5, 1.0, (K, 1)))
    assert table.over_limits(conns, *per_connection) == _over_limits_reference(conns, *per_connection)
