"""Two-cubic pairs: fitted (III.1), contracted (III.3) and scaled (III.2).

A :class:`PairSet` holds, for n pairs and K columns (joints, or joints times search
candidates), the kept and scaled parts of both cubics and the states at their ends. All
fields have leading shape (n, K).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from . import poly
from .contraction import peak_time
from .scaling import scale_factor


@dataclass
class PairSet:
    cA: np.ndarray  # (n, K, 4) scaled kept part of the first cubic, local time
    dA: np.ndarray  # (n, K) its duration
    cB: np.ndarray  # (n, K, 4) scaled kept part of the second cubic
    dB: np.ndarray
    p_start: np.ndarray
    v_start: np.ndarray
    p_end: np.ndarray
    v_end: np.ndarray
    pmin: np.ndarray  # position range of the kept parts (exact)
    pmax: np.ndarray
    vanished: np.ndarray  # number of cubic intervals that vanished (0, 1, 2)
    stop: np.ndarray  # True for a stop pair (at rest on the via-point, no duration)

    @property
    def duration(self):
        return self.dA + self.dB

    def before_via(self):
        """Time from the pair's start to its via-point (pair k is around via-point k)."""
        n = self.dA.shape[0]
        b = self.dA.copy()
        b[0] = 0.0
        b[n - 1] = self.dA[n - 1] + self.dB[n - 1]
        return b

    def after_via(self):
        n = self.dA.shape[0]
        a = self.dB.copy()
        a[0] = self.dA[0] + self.dB[0]
        a[n - 1] = 0.0
        return a

    def select(self, mask, other: "PairSet") -> "PairSet":
        """Take ``other``'s pair where mask (n, K) is True."""
        out = {}
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            m = mask if a.ndim == 2 else mask[..., None]
            out[f.name] = np.where(m, b, a)
        return PairSet(**out)

    def take_rows(self, idx) -> "PairSet":
        return PairSet(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})

    def take_columns(self, idx) -> "PairSet":
        return PairSet(**{f.name: getattr(self, f.name)[:, idx] for f in fields(self)})


def stop_pairs(via: np.ndarray) -> PairSet:
    """Pairs that stop on their via-point: both intervals vanished, at rest.

    They are always feasible, so they are the fallback wherever a fitted pair is not
    (position bounds) and a candidate of the search (docs/ALGORITHM.md, "Stop pairs").
    """
    via = np.asarray(via, float)
    z = np.zeros_like(via)
    c = np.zeros(via.shape + (4,))
    c[..., 0] = via
    return PairSet(c, z, c.copy(), z.copy(), via, z, via.copy(), z.copy(), via.copy(), via.copy(),
                   np.full(via.shape, 2), np.ones(via.shape, bool))


def build_pairs(coeffs: np.ndarray, h: np.ndarray, vlim, alim, jlim, lower, upper,
                rows: np.ndarray | None = None) -> tuple[PairSet, np.ndarray]:
    """Contract and scale the pairs of a fitted layout spline (all, or those in ``rows``).

    ``coeffs`` (m-1, K, 4) and ``h`` (m-1,) come from :class:`planner.layout.ClampedSpline`;
    the limits and bounds broadcast against (K,). Returns the pairs (len(rows), K) and a
    validity mask: False where the kept part leaves the position bounds or is not finite.
    """
    m1 = coeffs.shape[0]
    n = (m1 + 1) // 3
    rows = np.arange(n) if rows is None else np.asarray(rows)
    first, last = rows == 0, rows == n - 1
    iA = 3 * rows
    cA, cB = coeffs[iA], coeffs[iA + 1]
    hA = np.broadcast_to(h[iA][:, None], cA.shape[:-1])
    hB = np.broadcast_to(h[iA + 1][:, None], cB.shape[:-1])
    loA = peak_time(cA, hA, prefer_end=True)
    hiB = peak_time(cB, hB, prefer_end=False)
    loA[first] = 0.0  # the first pair keeps its start (rest)
    hiB[last] = hB[last]  # the last pair keeps its end (rest)
    zero = np.zeros_like(hA)
    K = scale_factor(cA, loA, hA, cB, zero, hiB, vlim, alim, jlim)
    moving = K > 0.0
    Ks = np.where(moving, K, 1.0)
    kA = poly.time_scale(poly.rebase(cA, loA), Ks)
    kB = poly.time_scale(cB, Ks)
    dA = np.where(moving, K * (hA - loA), 0.0)
    dB = np.where(moving, K * hiB, 0.0)
    p_start, p_end = poly.value(cA, loA), poly.value(cB, hiB)
    v_start = np.where(moving, poly.velocity(cA, loA) / Ks, 0.0)
    v_end = np.where(moving, poly.velocity(cB, hiB) / Ks, 0.0)
    aminA, amaxA = poly.position_range(cA, loA, hA)
    bminB, bmaxB = poly.position_range(cB, zero, hiB)
    pmin, pmax = np.minimum(aminA, bminB), np.maximum(amaxA, bmaxB)
    vanished = (dA <= 0.0).astype(int) + (dB <= 0.0).astype(int)
    vanished[first] = (dB[first] <= 0.0).astype(int)
    vanished[last] = (dA[last] <= 0.0).astype(int)
    pairs = PairSet(kA, dA, kB, dB, p_start, v_start, p_end, v_end, pmin, pmax, vanished,
                    np.zeros(dA.shape, bool))
    tol = 1e-12 * (1.0 + np.abs(upper - lower))
    finite = np.isfinite(kA).all(-1) & np.isfinite(kB).all(-1) & np.isfinite(dA) & np.isfinite(dB)
    valid = finite & (pmin >= lower - tol) & (pmax <= upper + tol)
    return pairs, valid
