"""Section III.1: the cubic-quadratic layout and the C2 cubic spline of Appendix A.

The n via-points are expanded to m = 3n knots (eqs. 9-13): interior original intervals are
split in three equal sub-intervals, the first and the last in four. Sub-intervals then follow
the pattern C C Q C C Q ... C C: each via-point is the middle knot of a two-cubic *pair*
(the first and last via-points are the outer ends of the first and last pair) and each
stretch between two via-points holds exactly one quadratic.

With n = 2 the single interval is both the first and the last one; it is split in five
(C C Q C C), which keeps m = 3n (see docs/ALGORITHM.md, "Layout for n = 2").

Knot indices (0-based): via-point k sits at knot ``via_knot(k)``; pair k is made of the
sub-intervals 3k and 3k+1 (knots 3k .. 3k+2), the quadratic after it is sub-interval 3k+2.
"""

from __future__ import annotations

import numpy as np

from ..compiled import njit


def via_knot(k: np.ndarray | int, n: int):
    """Knot index of via-point k (0-based) in the m = 3n layout."""
    k = np.asarray(k)
    return np.where(k == 0, 0, np.where(k == n - 1, 3 * n - 1, 3 * k + 1))


def subdivision(n: int) -> list[int]:
    """Number of sub-intervals each original interval is split into (eqs. 10-13)."""
    if n < 2:
        raise ValueError("the layout needs at least two via-points")
    if n == 2:
        return [5]
    return [4] + [3] * (n - 3) + [4]


def knot_times(intervals: np.ndarray) -> np.ndarray:
    """Times of the m = 3n knots for the original intervals h_i (eqs. 12-13)."""
    intervals = np.asarray(intervals, dtype=float)
    parts = subdivision(len(intervals) + 1)
    steps = np.concatenate([np.full(p, h / p) for p, h in zip(parts, intervals)])
    return np.concatenate([[0.0], np.cumsum(steps)])


def knot_positions(via: np.ndarray) -> np.ndarray:
    """Positions of the m knots, equally spaced along each original interval (eqs. 10-11).

    ``via`` is (n, N); the result is (m, N). Knots 1 and m-2 are placeholders: the spline
    of Appendix A treats them as free (eqs. A.10-A.11).
    """
    via = np.asarray(via, dtype=float)
    parts = subdivision(via.shape[0])
    rows = [via[:1]]
    for i, p in enumerate(parts):
        frac = (np.arange(1, p + 1) / p)[:, None]
        rows.append(via[i] + frac * (via[i + 1] - via[i]))
    return np.vstack(rows)


class ClampedSpline:
    """The C2 cubic spline of Appendix A through knots at fixed times, with preset
    velocity and acceleration at both ends, for many joints (columns) at once.

    The accelerations M_1..M_{m-2} at the interior knots solve the tridiagonal system
    (A.8); the second and the second-to-last knot positions are free and follow from
    (A.10) and (A.11), which keeps the system tridiagonal once substituted. The matrix
    depends on the knot times only, so it is built once and reused for every right-hand
    side (the search refits the spline many times with shifted knots).
    """

    def __init__(self, times: np.ndarray):
        t = np.asarray(times, dtype=float)
        h = np.diff(t)
        if len(t) < 6 or np.any(h <= 0) or not np.all(np.isfinite(h)):
            raise ValueError("knot times must be increasing, with at least 6 knots")
        self.t, self.h = t, h
        m = len(t)
        self.m = m
        u = m - 2  # unknowns M_1 .. M_{m-2}
        sub = np.zeros(u)  # coefficient of M_{i-1} in row i
        diag = np.zeros(u)
        sup = np.zeros(u)  # coefficient of M_{i+1} in row i
        for r in range(u):
            i = r + 1
            sub[r] = h[i - 1]
            diag[r] = 2.0 * (h[i - 1] + h[i])
            sup[r] = h[i]
        # Free knot 1: theta_1 = c1 + beta1 * M_1 (A.10); it appears in rows i = 1 and 2.
        b1 = h[0] ** 2 / 6.0
        diag[0] -= -6.0 * (1.0 / h[1] + 1.0 / h[0]) * b1
        if u > 1:
            sub[1] -= 6.0 / h[1] * b1
        # Free knot m-2: theta_{m-2} = c2 + beta2 * M_{m-2} (A.11); rows m-3 and m-2.
        b2 = h[-1] ** 2 / 6.0
        diag[u - 1] -= -6.0 * (1.0 / h[-1] + 1.0 / h[-2]) * b2
        if u > 1:
            sup[u - 2] -= 6.0 / h[-2] * b2
        ab = np.zeros((3, u))
        ab[0, 1:] = sup[:-1]
        ab[1] = diag
        ab[2, :-1] = sub[1:]
        self._ab = ab
        self._b1, self._b2 = b1, b2
        self._lu = _gtsv_factor(ab[2, :-1].copy(), ab[1].copy(), ab[0, 1:].copy())
        h0, h1 = h[0], h[-1]
        self._ends = np.array([h0, h0 ** 2 / 3.0, h1, h1 ** 2 / 3.0, b1, b2])

    def fit(self, theta: np.ndarray, v0=0.0, a0=0.0, v1=0.0, a1=0.0):
        """Fit the spline to knot positions ``theta`` (m, K) (rows 1 and m-2 ignored).

        Returns ``(positions, coeffs)``: the knot positions with the free ones filled in,
        (m, K), and per sub-interval the local cubic coefficients (m-1, K, 4) such that
        theta(t) = c0 + c1 s + c2 s^2 + c3 s^3 with s = t - t_i.
        """
        th = np.array(theta, dtype=float, copy=True)
        if th.ndim == 1:
            th = th[:, None]
        K = th.shape[1]
        v0, a0, v1, a1 = (np.ascontiguousarray(np.broadcast_to(np.asarray(x, float), (K,))) for x in (v0, a0, v1, a1))
        M = _solve_kernel(th, self.h, self._ends, *self._lu, v0, a0, v1, a1)
        coeffs = np.empty((self.m - 1, K, 4))
        _coeffs_kernel(th, M, self.h, coeffs)
        return th, coeffs

    def solve(self, theta: np.ndarray, overwrite: bool = False, ends=None):
        """The knot positions with the free ones filled in and the knot accelerations M,
        both (m, K), for the velocity and acceleration ``ends`` = (v0, a0, v1, a1) (K,)
        each at both ends, zero by default (the search's fits): :meth:`fit` without the
        coefficients, which :func:`planner.ocqs.pairs.pair_coeffs` computes for the pairs
        it needs (same operations). With ``overwrite`` the free knots are filled in
        ``theta`` itself (a C-contiguous float array)."""
        th = theta if overwrite else np.array(theta, dtype=float, copy=True)
        if ends is None:
            z = np.zeros(th.shape[1])
            ends = (z, z, z, z)
        return th, _solve_kernel(th, self.h, self._ends, *self._lu, *ends)


def _gtsv_factor(dl, d, du):
    """The elimination of LAPACK's dgtsv (Gaussian elimination with partial pivoting, as
    called by ``scipy.linalg.solve_banded`` for a tridiagonal matrix) on the matrix alone:
    the pivots taken, the multipliers and the final U. Applied to right-hand sides by
    :func:`_gtsv_apply`, it does dgtsv's operations on them in dgtsv's order, so the
    solution is the same bit for bit (the matrix depends on the knot times only)."""
    out = _gtsv_factor_kernel(*(np.array(x, float) for x in (dl, d, du)))
    if not out[0]:
        raise np.linalg.LinAlgError("singular spline matrix")
    return out[1:]


@njit(cache=True)
def _gtsv_factor_kernel(dl, d, du):
    """:func:`_gtsv_factor` on copies of the diagonals; (False, ...) for a singular matrix."""
    n = len(d)
    swap = np.zeros(n, np.bool_)
    fact = np.zeros(n)
    for i in range(n - 1):
        if abs(d[i]) >= abs(dl[i]):
            if d[i] == 0.0:
                return False, swap, fact, d, du, dl
            fact[i] = dl[i] / d[i]
            d[i + 1] = d[i + 1] - fact[i] * du[i]
            if i < n - 2:
                dl[i] = 0.0
        else:
            swap[i] = True
            fact[i] = d[i] / dl[i]
            d[i] = dl[i]
            temp = d[i + 1]
            d[i + 1] = du[i] - fact[i] * temp
            if i < n - 2:
                dl[i] = du[i + 1]
                du[i + 1] = -fact[i] * dl[i]
            du[i] = temp
    return d[n - 1] != 0.0, swap, fact, d, du, dl


@njit(cache=True)
def _gtsv_apply(B, swap, fact, d, du, dl):
    """Solve in place for the columns of B (n, K), with the factors of :func:`_gtsv_factor`."""
    n, K = B.shape
    for i in range(n - 1):
        f = fact[i]
        if swap[i]:
            for j in range(K):
                temp = B[i, j]
                B[i, j] = B[i + 1, j]
                B[i + 1, j] = temp - f * B[i + 1, j]
        else:
            for j in range(K):
                B[i + 1, j] = B[i + 1, j] - f * B[i, j]
    # (dgtsv runs the back substitution column by column; the columns are independent, so
    # running it row by row does the same operations)
    for j in range(K):
        B[n - 1, j] = B[n - 1, j] / d[n - 1]
    for j in range(K):
        B[n - 2, j] = (B[n - 2, j] - du[n - 2] * B[n - 1, j]) / d[n - 2]
    for i in range(n - 3, -1, -1):
        for j in range(K):
            B[i, j] = (B[i, j] - du[i] * B[i + 1, j] - dl[i] * B[i + 2, j]) / d[i]


@njit(cache=True)
def _solve_kernel(th, h, ends, swap, fact, d, du, dl, v0, a0, v1, a1):
    """:meth:`ClampedSpline.fit` on ``th`` (m, K) up to the accelerations M (returned; the
    free knots are filled in ``th``), element by element with the operations of the numpy
    version (which it replaced)."""
    m, K = th.shape
    h0, h0s, h1, h1s, b1, b2 = ends[0], ends[1], ends[2], ends[3], ends[4], ends[5]
    c1, c2 = np.empty(K), np.empty(K)
    for j in range(K):
        c1[j] = th[0, j] + h0 * v0[j] + h0s * a0[j]
        c2[j] = th[m - 1, j] - h1 * v1[j] + h1s * a1[j]
        th[1, j] = c1[j]
        th[m - 2, j] = c2[j]
    M = np.empty((m, K))
    for i in range(1, m - 1):
        for j in range(K):
            M[i, j] = 6.0 * ((th[i + 1, j] - th[i, j]) / h[i] - (th[i, j] - th[i - 1, j]) / h[i - 1])
    for j in range(K):
        M[1, j] = M[1, j] - h0 * a0[j]
        M[m - 2, j] = M[m - 2, j] - h1 * a1[j]
        M[0, j], M[m - 1, j] = a0[j], a1[j]
    _gtsv_apply(M[1:m - 1], swap, fact, d, du, dl)
    for j in range(K):
        th[1, j] = c1[j] + b1 * M[1, j]
        th[m - 2, j] = c2[j] + b2 * M[m - 2, j]
    return M


@njit(cache=True)
def _coeffs_kernel(th, M, h, coeffs):
    m, K = th.shape
    for i in range(m - 1):
        hh = h[i]
        for j in range(K):
            coeffs[i, j, 0] = th[i, j]
            coeffs[i, j, 1] = (th[i + 1, j] - th[i, j]) / hh - hh * (2.0 * M[i, j] + M[i + 1, j]) / 6.0
            coeffs[i, j, 2] = M[i, j] / 2.0
            coeffs[i, j, 3] = (M[i + 1, j] - M[i, j]) / (6.0 * hh)


def interpolating_states(t: np.ndarray, y: np.ndarray, v0: np.ndarray, v1: np.ndarray):
    """The velocities and accelerations at the knots ``t`` (m,) of the cubic spline through
    ``y`` (m, K) with the end velocities ``v0``, ``v1`` (K,): the interior knots' as
    ``scipy.interpolate.CubicSpline(t, y, bc_type=((1, v0), (1, v1)))(t, 1)`` and ``(t, 2)``
    give them, bit for bit (the same tridiagonal system for the knot slopes, solved with
    dgtsv's operations as ``scipy.linalg.solve_banded`` does; the acceleration at knot i is
    twice the quadratic coefficient of interval i, which is what its polynomial gives at
    its left end). At the end knots: the end velocities, and the end intervals' own
    accelerations, to the rounding (the pair selection takes both ends at their boundary
    states). Without the spline object and its checks this costs a fraction of it, and
    scipy.interpolate stays out of the planner's import time."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    m = len(t)
    dx = np.diff(t)
    dxr = dx[:, None]
    slope = np.diff(y, axis=0) / dxr
    if m == 2:
        s = np.array([v0, v1], float)
    else:
        d = np.ones(m)
        d[1:-1] = 2 * (dx[:-1] + dx[1:])
        du = np.zeros(m - 1)
        du[1:] = dx[:-1]
        dl = np.zeros(m - 1)
        dl[:-1] = dx[1:]
        b = np.empty_like(y)
        b[1:-1] = 3 * (dxr[1:] * slope[:-1] + dxr[:-1] * slope[1:])
        b[0], b[-1] = v0, v1
        _gtsv_apply(b, *_gtsv_factor(dl, d, du))
        s = b
    tt = (s[:-1] + s[1:] - 2 * slope) / dxr
    c1 = (slope - s[:-1]) / dxr - tt
    a = np.empty_like(y)
    a[:-1] = 2.0 * c1
    a[-1] = 6.0 * (tt[-1] / dxr[-1]) * dx[-1] + 2.0 * c1[-1]
    # (the spline's polynomial evaluation starts from 0.0 + ...: a zero comes out as +0.0)
    return 0.0 + s, 0.0 + a
