"""Two-cubic pairs: fitted (III.1), contracted (III.3) and scaled (III.2).

A :class:`PairSet` holds, for n pairs and K columns (joints, or joints times search
candidates), the kept and scaled parts of both cubics and the states at their ends. All
fields have leading shape (n, K).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..compiled import njit
from ..poly import position_range_scalar
from ..tolerances import bounds_tolerance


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

    def select(self, mask, other: PairSet) -> PairSet:
        """Take ``other``'s pair where mask (n, K) is True."""
        out = {}
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            m = mask if a.ndim == 2 else mask[..., None]
            out[f.name] = np.where(m, b, a)
        return PairSet(**out)


def stop_pairs(via: np.ndarray, start=None, end=None) -> PairSet:
    """Pairs that stop on their via-point: both intervals vanished, at rest.

    They are always feasible, so they are the fallback wherever a fitted pair is not
    (position bounds) and a candidate of the search (docs/ALGORITHM.md, "Stop pairs").
    With ``start`` / ``end`` = (velocity (N,), acceleration (N,)), the first / last pair is
    the boundary state instead: no duration, on its via-point with that velocity and
    acceleration (docs/ALGORITHM.md, "A moving start or end").
    """
    via = np.asarray(via, float)
    z = np.zeros_like(via)
    c = np.zeros(via.shape + (4,))
    c[..., 0] = via
    v = z.copy()
    for row, state in ((0, start), (-1, end)):
        if state is not None:
            v[row] = state[0]
            c[row, :, 1] = state[0]
            c[row, :, 2] = 0.5 * np.asarray(state[1], float)
    return PairSet(c, z, c.copy(), z.copy(), via, v, via.copy(), v.copy(), via.copy(), via.copy(),
                   np.full(via.shape, 2), np.ones(via.shape, bool))


def build_pairs(coeffs: np.ndarray, h: np.ndarray, vlim, alim, jlim, lower, upper,
                rows: np.ndarray | None = None, via: np.ndarray | None = None) -> tuple[PairSet, np.ndarray]:
    """Contract and scale the pairs of a fitted layout spline (all, or those in ``rows``).

    ``coeffs`` (m-1, K, 4) and ``h`` (m-1,) come from :class:`planner.ocqs.layout.ClampedSpline`;
    the limits and bounds broadcast against (K,). Returns the pairs (len(rows), K) and a
    validity mask: False where the kept part leaves the position bounds or is not finite.
    With ``via`` (n, K), the via-points of the columns, an invalid pair is replaced by its
    stop pair (the values of :func:`stop_pairs`) in the kernel.

    Per pair this is :func:`peak_time` on both cubics (the first pair
    keeps its start, the last its end), :func:`planner.ocqs.scaling.scale_factor` on the kept
    parts and the time scaling of eqs. (18)-(27), computed element by element by a compiled
    kernel (:func:`pair_rows_kernel`) with numpy's operations.
    """
    m1 = coeffs.shape[0]
    n = (m1 + 1) // 3
    rows = np.arange(n) if rows is None else np.asarray(rows)
    rows = rows.astype(np.int64, copy=False)
    pc = np.ascontiguousarray(np.stack([coeffs[3 * rows], coeffs[3 * rows + 1]], axis=1), float)
    return build_pair_rows(pc, h, rows, n, vlim, alim, jlim, lower, upper, via)


def build_pair_rows(pc: np.ndarray, h: np.ndarray, rows: np.ndarray, n: int, vlim, alim, jlim, lower, upper,
                    via: np.ndarray | None = None, need: np.ndarray | None = None,
                    ptol=None) -> tuple[PairSet, np.ndarray]:
    """:func:`build_pairs` on the cubics of the pairs in ``rows`` only: ``pc`` (R, 2, K, 4)
    holds the coefficients of sub-intervals 3k and 3k+1 of every pair k in ``rows`` (see
    :func:`pair_coeffs`). With ``need`` (R, K), only the entries where it is True are
    computed (the others are zero and mean nothing)."""
    R, K = pc.shape[0], pc.shape[2]
    rows = np.asarray(rows).astype(np.int64, copy=False)
    need = np.ones((R, K), bool) if need is None else np.ascontiguousarray(need, bool)
    lim = [np.array(np.broadcast_to(np.asarray(x, float), (K,))) for x in (vlim, alim, jlim, lower, upper)]
    h = np.asarray(h, float)
    stop_via = np.zeros((0, K)) if via is None else np.ascontiguousarray(via, float)
    if ptol is None:
        ptol = bounds_tolerance(None, lim[3], lim[4])
    ptol = np.array(np.broadcast_to(np.asarray(ptol, float), (K,)))
    out = pair_rows_kernel(np.ascontiguousarray(pc, float), h, rows, n, *lim, ptol, stop_via, via is not None, need,
                           EXPONENTS)
    return PairSet(*out[:12]), out[12]


# A pair whose scale factor K (eq. 17) is below this moves by less than 1e-12 of every
# limit: it is taken as not moving (a zero-length pair at rest on its via-point). Far along
# a long program the spline's response to a joint's one move decays geometrically to 1e-300
# and below, and scaling such a pair by K^3 underflowed to a division by zero. The pair at
# rest is always feasible: its connections carry whatever motion there is.
K_MOVING = 1e-12
EXPONENTS = np.arange(4.0)  # K^0 .. K^3: an argument, since LLVM folds pow(s, 2.0) to s * s, which numpy's pow is not


@njit(cache=True)
def pair_rows_kernel(pc, h, rows, n, vlim, alim, jlim, lower, upper, ptol, via, replace, need, exponents):
    """:func:`build_pair_rows` compiled: the contraction, the factor K = max(K1, K2^(1/2),
    K3^(1/3)) (0 below :data:`K_MOVING`: not moving) and the scaling, with numpy's
    operations (NaN propagates through the maxima as in np.maximum); ``exponents`` is
    :data:`EXPONENTS`."""
    loA, hiB, K1, K2, K3 = _contract(pc, h, rows, n, vlim, alim, jlim, need)
    R, K = K1.shape
    Kf, Ks = np.empty((R, K)), np.empty((R, K))
    powers = np.empty((R, K, 4))
    for i in range(R):
        for j in range(K):
            b, c = np.sqrt(K2[i, j]), np.cbrt(K3[i, j])
            m = np.nan if (b != b or c != c) else (b if b >= c else c)
            a = K1[i, j]
            m = np.nan if (a != a or m != m) else (a if a >= m else m)
            f = m if m > K_MOVING else 0.0
            s = f if f > 0.0 else 1.0
            Kf[i, j], Ks[i, j] = f, s
            for q in range(4):
                powers[i, j, q] = s ** exponents[q]
    return _scale(pc, h, rows, n, loA, hiB, Kf, Ks, powers, lower, upper, ptol, via, replace, need)


@njit(cache=True, inline="always")
def _value(c, s):
    return c[0] + s * (c[1] + s * (c[2] + s * c[3]))


@njit(cache=True, inline="always")
def _velocity(c, s):
    return c[1] + s * (2.0 * c[2] + 3.0 * s * c[3])


@njit(cache=True, inline="always")
def _acceleration(c, s):
    return 2.0 * c[2] + 6.0 * s * c[3]


@njit(cache=True, inline="always")
def _vertex(c):
    return -c[2] / (3.0 * c[3]) if c[3] != 0.0 else np.nan


@njit(cache=True, inline="always")
def peak_time(c, h, prefer_end):
    # the contraction's peak (III.3) of one cubic: its velocity peak, ties towards prefer_end
    tv = _vertex(c)
    if not (tv > 0.0 and tv < h):
        tv = h if prefer_end else 0.0
    t0, t2 = (h, 0.0) if prefer_end else (0.0, h)
    a0, a1, a2 = abs(_velocity(c, t0)), abs(_velocity(c, tv)), abs(_velocity(c, t2))
    vmax = max(a0, max(a1, a2))
    thr = vmax * (1.0 - 1e-12)
    if a0 >= thr:
        return t0
    if a1 >= thr:
        return tv
    if a2 >= thr:
        return t2
    return t0


@njit(cache=True, inline="always")
def _max_abs_velocity(c, lo, hi):
    # planner.poly.max_abs_velocity for one cubic
    tv = _vertex(c)
    inside = tv > lo and tv < hi
    m = max(abs(_velocity(c, lo)), abs(_velocity(c, hi)))
    if inside:
        return max(m, abs(_velocity(c, tv)))
    return m


@njit(cache=True)
def _contract(pc, h, rows, n, vlim, alim, jlim, need):
    """Contraction (III.3) and the ratios K1, K2, K3 of eqs. (14)-(16) of the kept parts."""
    R, K = rows.shape[0], pc.shape[2]
    loA, hiB = np.zeros((R, K)), np.zeros((R, K))
    K1, K2, K3 = np.zeros((R, K)), np.zeros((R, K)), np.zeros((R, K))
    for i in range(R):
        k = rows[i]
        hA, hB = h[3 * k], h[3 * k + 1]
        for j in range(K):
            if not need[i, j]:
                continue
            cA, cB = pc[i, 0, j], pc[i, 1, j]
            lo = 0.0 if k == 0 else peak_time(cA, hA, True)
            hi = hB if k == n - 1 else peak_time(cB, hB, False)
            loA[i, j], hiB[i, j] = lo, hi
            keepA, keepB = hA > lo, hi > 0.0
            K1[i, j] = max(_max_abs_velocity(cA, lo, hA), _max_abs_velocity(cB, 0.0, hi)) / vlim[j]
            accA = max(abs(_acceleration(cA, lo)), abs(_acceleration(cA, hA)))
            accB = max(abs(_acceleration(cB, 0.0)), abs(_acceleration(cB, hi)))
            K2[i, j] = max(accA if keepA else 0.0, accB if keepB else 0.0) / alim[j]
            jA, jB = abs(6.0 * cA[3]), abs(6.0 * cB[3])
            K3[i, j] = max(jA if keepA else 0.0, jB if keepB else 0.0) / jlim[j]
    return loA, hiB, K1, K2, K3


@njit(cache=True)
def _scale(pc, h, rows, n, loA, hiB, Kf, Ks, powers, lower, upper, ptol, via, replace, need):
    """The kept parts scaled by K (eqs. 18-27), their end states, position ranges,
    vanished intervals and validity; with ``replace``, invalid pairs become the stop pairs
    on ``via``."""
    R, K = rows.shape[0], pc.shape[2]
    kA, kB = np.zeros((R, K, 4)), np.zeros((R, K, 4))
    dA, dB = np.zeros((R, K)), np.zeros((R, K))
    p_start, v_start, p_end, v_end = np.zeros((R, K)), np.zeros((R, K)), np.zeros((R, K)), np.zeros((R, K))
    pmin, pmax = np.zeros((R, K)), np.zeros((R, K))
    vanished = np.zeros((R, K), np.int64)
    valid = np.ones((R, K), np.bool_)
    stop = np.zeros((R, K), np.bool_)
    for i in range(R):
        k = rows[i]
        hA = h[3 * k]
        for j in range(K):
            if not need[i, j]:
                continue
            cA, cB = pc[i, 0, j], pc[i, 1, j]
            lo, hi, Kij, s = loA[i, j], hiB[i, j], Kf[i, j], Ks[i, j]
            moving = Kij > 0.0
            if moving:
                # Both cubics meet at knot 3k+1, cB[0]. The kept part of the first cubic is
                # taken from that end (a pair's via-point, k > 0), so that it ends on cB[0]
                # to the rounding of its own length: evaluated from its far origin over a
                # long layout interval (1.6e5 s next to 5e-5 s) a cubic's terms of 1e6
                # cancel to 1e-9 of the value, and the pair's start missed its via-point by
                # that much. The first pair keeps its start (its via-point) and the second
                # cubic starts where the first ends.
                if k > 0:
                    ve, ae, j3, u = _velocity(cA, hA), _acceleration(cA, hA), cA[3], lo - hA
                    rb = (cB[0] + u * (ve + u * (0.5 * ae + u * j3)), ve + u * (ae + 3.0 * u * j3),
                          0.5 * ae + 3.0 * u * j3, j3)
                    b0 = cB[0]
                else:
                    rb = (_value(cA, lo), _velocity(cA, lo), 0.5 * _acceleration(cA, lo), cA[3])
                    b0 = _value(cA, hA)
                rB = (b0, cB[1], cB[2], cB[3])
                for q in range(4):
                    kA[i, j, q] = rb[q] / powers[i, j, q]
                    kB[i, j, q] = rB[q] / powers[i, j, q]
                dA[i, j] = Kij * (hA - lo)
                dB[i, j] = Kij * hi
                p_start[i, j], p_end[i, j] = rb[0], _value(rB, hi)
                v_start[i, j] = rb[1] / s
                v_end[i, j] = _velocity(cB, hi) / s
                amin, amax = position_range_scalar(rb[0], rb[1], rb[2], rb[3], 0.0, hA - lo)
                bmin, bmax = position_range_scalar(rB[0], rB[1], rB[2], rB[3], 0.0, hi)
                pmin[i, j], pmax[i, j] = min(amin, bmin), max(amax, bmax)
            else:  # at rest on the via-point: knot 0 (first pair), m-1 (last) or 3k+1
                p = cA[0] if k == 0 else (_value(cB, h[3 * k + 1]) if k == n - 1 else cB[0])
                for q in range(4):
                    kA[i, j, q] = kB[i, j, q] = 0.0
                kA[i, j, 0] = kB[i, j, 0] = p
                p_start[i, j] = p_end[i, j] = pmin[i, j] = pmax[i, j] = p
            va, vb = int(dA[i, j] <= 0.0), int(dB[i, j] <= 0.0)
            vanished[i, j] = vb if k == 0 else (va if k == n - 1 else va + vb)
            finite = np.isfinite(dA[i, j]) and np.isfinite(dB[i, j])
            for q in range(4):
                finite = finite and np.isfinite(kA[i, j, q]) and np.isfinite(kB[i, j, q])
            tol = ptol[j]
            valid[i, j] = finite and pmin[i, j] >= lower[j] - tol and pmax[i, j] <= upper[j] + tol
            if replace and not valid[i, j]:
                p = via[k, j]
                for q in range(4):
                    kA[i, j, q] = kB[i, j, q] = 0.0
                kA[i, j, 0] = kB[i, j, 0] = p
                dA[i, j] = dB[i, j] = v_start[i, j] = v_end[i, j] = 0.0
                p_start[i, j] = p_end[i, j] = pmin[i, j] = pmax[i, j] = p
                vanished[i, j] = 2
                stop[i, j] = True
    return kA, dA, kB, dB, p_start, v_start, p_end, v_end, pmin, pmax, vanished, stop, valid


@njit(cache=True)
def pair_coeffs(th, M, h, rows):
    """The coefficients of the two cubics (sub-intervals 3k and 3k+1) of every pair k in
    ``rows``, (R, 2, K, 4), from the knot positions and accelerations of
    :meth:`planner.ocqs.layout.ClampedSpline.solve`, with the operations of
    :meth:`~planner.ocqs.layout.ClampedSpline.fit`."""
    R, K = rows.shape[0], th.shape[1]
    out = np.empty((R, 2, K, 4))
    for r in range(R):
        for q in range(2):
            i = 3 * rows[r] + q
            hh = h[i]
            for j in range(K):
                out[r, q, j, 0] = th[i, j]
                out[r, q, j, 1] = (th[i + 1, j] - th[i, j]) / hh - hh * (2.0 * M[i, j] + M[i + 1, j]) / 6.0
                out[r, q, j, 2] = M[i, j] / 2.0
                out[r, q, j, 3] = (M[i + 1, j] - M[i, j]) / (6.0 * hh)
    return out
