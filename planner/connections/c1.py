"""Connections between two-cubic pairs: the replacement of sections III.4-III.5.

The report joins consecutive pairs with a quadratic of duration |dv|/a_lim (eq. 29) and,
when that duration differs from the one exact quadratic h* = 2 (theta_b - theta_a) /
(v_a + v_b) (eq. 32), approximates it by the spline of Appendix C, which is wrong as printed
(see docs/ALGORITHM.md, "Connections"). What the step must achieve is the double-integrator
two-point problem: from (theta_a, v_a) to (theta_b, v_b), position and velocity continuous,
|v| <= V and |a| <= A everywhere, in a given duration T or as fast as possible.

Every connection here is a *ramp-coast-ramp* profile: constant acceleration +-A from v_a to
a coast velocity v_c, coast at v_c, constant acceleration +-A to v_b (pieces of zero length
dropped). Its displacement as a function of v_c,

    D(v_c) = v_c T - [(v_c - v_a)|v_c - v_a| + (v_c - v_b)|v_c - v_b|] / (2A),

is non-decreasing (dD/dv_c is the coast time), and its extremes are the largest and the
smallest displacement reachable in time T, Dmax(T) and Dmin(T). Dmax is convex in T and
Dmin concave, so the set of feasible durations is at most two intervals: [T_min, T_1] and
[T_2, inf). When T equals h* and |v_b - v_a| / T <= A the report's single quadratic is used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..compiled import njit
from .table import Connection, ConnectionTable, Timing, connection_limits, ends_moving, no_dwell

if TYPE_CHECKING:
    from ..ocqs.pairs import PairSet

_EPS = 1e-12


def _dmax(T, va, vb, V, A):
    """Largest displacement from velocity va to vb in time T (T >= |vb - va| / A)."""
    vp = 0.5 * (A * T + va + vb)
    Tcap = (2.0 * V - va - vb) / A
    quad = (2.0 * vp * vp - va * va - vb * vb) / (2.0 * A)
    lin = (2.0 * V * V - va * va - vb * vb) / (2.0 * A) + V * (T - Tcap)
    return np.where(vp <= V, quad, lin)


def _dmin(T, va, vb, V, A):
    return -_dmax(T, -va, -vb, V, A)


def min_time(pa, va, pb, vb, V, A):
    """Shortest duration of a connection (closed form, vectorised over all arguments).

    If D = pb - pa lies above the displacement D0 of the single ramp from va to vb, the
    fastest profile accelerates to a peak (capped at V) and decelerates; below, the mirror.
    """
    pa, va, pb, vb, V, A = np.broadcast_arrays(*(np.asarray(x, float) for x in (pa, va, pb, vb, V, A)))
    D = pb - pa
    T0 = np.abs(vb - va) / A
    D0 = 0.5 * (va + vb) * T0
    up = D >= D0
    s = np.where(up, 1.0, -1.0)
    d, ua, ub = s * D, s * va, s * vb
    W = np.maximum((2.0 * A * d + ua * ua + ub * ub) / 2.0, 0.0)
    vp = np.sqrt(W)
    t_peak = (2.0 * vp - ua - ub) / A
    t_cap = (2.0 * V - ua - ub) / A + (d - (2.0 * V * V - ua * ua - ub * ub) / (2.0 * A)) / V
    T = np.where(vp <= V, t_peak, t_cap)
    return np.maximum(T, T0)


def _roots_dmax(D, va, vb, V, A):
    """Durations T >= T0 at which Dmax(T; va, vb) = D (scalar)."""
    out = []
    W = (2.0 * A * D + va * va + vb * vb) / 2.0
    lo = max(va, vb)
    if W >= 0:
        for vp in (np.sqrt(W), -np.sqrt(W)):
            if lo - 1e-12 <= vp <= V + 1e-12:
                out.append((2.0 * vp - va - vb) / A)
    Tcap = (2.0 * V - va - vb) / A
    Dcap = (2.0 * V * V - va * va - vb * vb) / (2.0 * A)
    Tl = Tcap + (D - Dcap) / V
    if Tl >= Tcap:
        out.append(Tl)
    return out


def is_feasible(T, pa, va, pb, vb, V, A, rtol=1e-9):
    """Whether a connection of duration exactly T exists (vectorised)."""
    T, pa, va, pb, vb, V, A = np.broadcast_arrays(*(np.asarray(x, float) for x in (T, pa, va, pb, vb, V, A)))
    D = pb - pa
    # Relative to the move and to the rounding of D itself (4 ulps of the positions): an
    # absolute 1e-13 let a 4e-9 s connection of 1e-11 rad end 3e-14 short, and the linear
    # correction of that miss jumped the velocity by 2.5e-6 V.
    scale = rtol * (np.abs(D) + V * np.maximum(T, 0.0)) + 4.0 * np.spacing(np.maximum(np.abs(pa), np.abs(pb)))
    ok = np.abs(vb - va) / A * (1.0 - rtol) <= T
    Tc = np.maximum(T, np.abs(vb - va) / A)
    return ok & (_dmin(Tc, va, vb, V, A) <= D + scale) & (_dmax(Tc, va, vb, V, A) + scale >= D)


def next_feasible(T, pa, va, pb, vb, V, A) -> float:
    """The smallest feasible duration >= T (scalar). Feasible durations form at most two
    intervals whose left ends are roots of Dmax(T) = D or Dmin(T) = D."""
    T = float(T)
    tmin = float(min_time(pa, va, pb, vb, V, A))
    T = max(T, tmin)
    if is_feasible(T, pa, va, pb, vb, V, A):
        return T
    D = pb - pa
    cands = _roots_dmax(D, va, vb, V, A) + _roots_dmax(-D, -va, -vb, V, A)
    for c in sorted(c for c in cands if c > T):
        if is_feasible(c, pa, va, pb, vb, V, A):
            return float(c)
    # Unreachable in exact arithmetic (both bounds are eventually met); guard anyway.
    raise ArithmeticError("no feasible connection duration found")


def _disp(vc, T, va, vb, A):
    return vc * T - ((vc - va) * abs(vc - va) + (vc - vb) * abs(vc - vb)) / (2.0 * A)


def profile(T, pa, va, pb, vb, V, A) -> Connection:
    """The connection of duration T from (pa, va) to (pb, vb); T must be feasible."""
    T = float(T)
    D = pb - pa
    if T <= 0.0:
        return Connection(np.zeros(0), np.zeros((0, 4)), "ramp")
    # The report's quadratic (eq. 32 / Appendix B) when it fits exactly.
    if abs(va + vb) > 0 and abs(T - 2.0 * D / (va + vb)) <= 1e-12 * T and abs(vb - va) <= A * T * (1 + 1e-12):
        acc = (vb - va) / T
        return Connection(np.array([T]), np.array([[pa, va, acc / 2.0, 0.0]]), "quadratic")
    lo = max(-V, 0.5 * (va + vb - A * T))
    hi = min(V, 0.5 * (va + vb + A * T))
    if hi < lo:  # T shorter than the velocity change needs (rounding only)
        lo = hi = min(max(0.5 * (va + vb), -V), V)
    f = lambda vc: _disp(vc, T, va, vb, A) - D  # noqa: E731
    flo, fhi = f(lo), f(hi)
    if flo >= 0:
        vc = lo
    elif fhi <= 0:
        vc = hi
    else:
        vc = _coast_velocity(f, lo, hi, T, va, vb, A, D)
    t1 = abs(vc - va) / A
    t3 = abs(vb - vc) / A
    t2 = max(T - t1 - t3, 0.0)
    if t1 + t3 > T:  # rounding: shrink the ramps to fit
        s = T / (t1 + t3)
        t1, t3 = t1 * s, t3 * s
    a1 = np.sign(vc - va) * A
    a3 = np.sign(vb - vc) * A
    durs, cfs = [], []
    p, v = pa, va
    for dur, acc in ((t1, a1), (t2, 0.0), (t3, a3)):
        if dur <= 0.0:
            continue
        durs.append(dur)
        cfs.append([p, v, acc / 2.0, 0.0])
        p = p + v * dur + 0.5 * acc * dur * dur
        v = v + acc * dur
    if not durs:
        durs, cfs = [T], [[pa, va, 0.0, 0.0]]
        p = pa + va * T
    durs, cfs = np.array(durs), np.array(cfs)
    # What the coast velocity's rounding leaves of the end position (5.6e-10 rad seen under
    # V / A = 4e8): a linear correction in time puts the end exactly on pb; it adds
    # (pb - p) / T to the velocity, far below the verifier's 1e-7 V.
    # A miss within a few ulps of the positions is their rounding, not the profile's: spread
    # over a short connection it would jump the velocity by far more than it moves the end.
    if abs(pb - p) > 4.0 * np.spacing(max(abs(pa), abs(pb))):
        starts = np.concatenate([[0.0], np.cumsum(durs)[:-1]])
        cfs[:, 0] += (pb - p) * starts / T
        cfs[:, 1] += (pb - p) / T
    return Connection(durs, cfs, "ramp")


def _coast_velocity(f, lo, hi, T, va, vb, A, D):
    """The root of D(v_c) = D on [lo, hi] (f(lo) < 0 < f(hi)). D(v_c) is quadratic between
    its breakpoints v_a and v_b, so the root is that of the quadratic of the segment where
    f changes sign; brentq is the fallback when rounding puts it outside the segment."""
    pts = [lo] + sorted(b for b in (va, vb) if lo < b < hi) + [hi]
    x0, x1 = pts[0], pts[-1]
    for a, b in zip(pts[:-1], pts[1:]):
        if f(b) >= 0.0:
            x0, x1 = a, b
            break
    mid = 0.5 * (x0 + x1)
    sa, sb = (1.0 if mid > va else -1.0), (1.0 if mid > vb else -1.0)
    # f(v) = q v^2 + l v + c on [x0, x1]
    q = -(sa + sb) / (2.0 * A)
    lin = T + (sa * va + sb * vb) / A
    c = -(sa * va * va + sb * vb * vb) / (2.0 * A) - D
    if q == 0.0:
        roots = [-c / lin] if lin != 0.0 else []
    else:
        disc = lin * lin - 4.0 * q * c
        if disc < 0.0:
            disc = 0.0
        r1 = (-lin - np.copysign(np.sqrt(disc), lin)) / (2.0 * q)
        roots = [r1, c / (q * r1)] if r1 != 0.0 else [r1]
    tol = 1e-12 * (abs(x0) + abs(x1) + 1e-300)
    for r in roots:
        if np.isfinite(r) and x0 - tol <= r <= x1 + tol:
            return min(max(r, x0), x1)
    from scipy.optimize import brentq  # rare; imported here to keep scipy out of the import time

    return brentq(f, lo, hi, xtol=1e-15, rtol=4 * np.finfo(float).eps, maxiter=200)


def position_range(conn: Connection) -> tuple[float, float]:
    """Exact smallest and largest position reached by a connection."""
    lo, hi = np.inf, -np.inf
    for d, c in zip(conn.durations, conn.coeffs):
        vals = [c[0], c[0] + c[1] * d + c[2] * d * d]
        if c[2] != 0.0:
            ts = -c[1] / (2.0 * c[2])
            if 0.0 < ts < d:
                vals.append(c[0] + c[1] * ts + c[2] * ts * ts)
        lo, hi = min(lo, *vals), max(hi, *vals)
    return lo, hi


def _roots_dmax_vec(D, va, vb, V, A):
    """Vectorised :func:`_roots_dmax`: three candidate arrays, NaN where not a root."""
    W = (2.0 * A * D + va * va + vb * vb) / 2.0
    lo = np.maximum(va, vb)
    sq = np.sqrt(np.maximum(W, 0.0))
    out = []
    for vp in (sq, -sq):
        ok = (W >= 0) & (vp >= lo - 1e-12) & (vp <= V + 1e-12)
        out.append(np.where(ok, (2.0 * vp - va - vb) / A, np.nan))
    Tcap = (2.0 * V - va - vb) / A
    Dcap = (2.0 * V * V - va * va - vb * vb) / (2.0 * A)
    Tl = Tcap + (D - Dcap) / V
    out.append(np.where(Tl >= Tcap, Tl, np.nan))
    return out


def next_feasible_array(T, pa, va, pb, vb, V, A, tmin=None):
    """Vectorised :func:`next_feasible`. Most durations are feasible as asked; only the
    others are tested against the candidates (the roots of Dmax = D and Dmin = D), in one
    stacked call."""
    T, pa, va, pb, vb, V, A = np.broadcast_arrays(*(np.asarray(x, float) for x in (T, pa, va, pb, vb, V, A)))
    T = np.maximum(T, min_time(pa, va, pb, vb, V, A) if tmin is None else tmin)
    ok = is_feasible(T, pa, va, pb, vb, V, A)
    if ok.all():
        return T
    bad = ~ok
    t, a_, b_, c_, d_, V_, A_ = (x[bad] for x in (T, pa, va, pb, vb, V, A))
    D = c_ - a_
    roots = _roots_dmax_vec(D, b_, d_, V_, A_) + _roots_dmax_vec(-D, -b_, -d_, V_, A_)
    cands = np.stack([np.where(np.isnan(c) | (c <= t), np.inf, c) for c in roots])
    good = is_feasible(np.where(np.isfinite(cands), cands, t), a_, b_, c_, d_, V_, A_) & np.isfinite(cands)
    out = T.copy()
    out[bad] = np.where(good, cands, np.inf).min(axis=0)
    return out


# Scalar kernels of the functions above, compiled with numba for the search's inner loops
# (one connection at a time; numpy's per-call overhead dominates on the small arrays of a
# search iteration). Same operations in the same order as the vectorised versions, so the
# results agree bit for bit.

@njit(cache=True, inline="always")
def dmax_scalar(T, va, vb, V, A):
    vp = 0.5 * (A * T + va + vb)
    if vp <= V:
        return (2.0 * vp * vp - va * va - vb * vb) / (2.0 * A)
    Tcap = (2.0 * V - va - vb) / A
    return (2.0 * V * V - va * va - vb * vb) / (2.0 * A) + V * (T - Tcap)


@njit(cache=True, inline="always")
def min_time_scalar(pa, va, pb, vb, V, A):
    """Scalar :func:`min_time`."""
    D = pb - pa
    T0 = abs(vb - va) / A
    D0 = 0.5 * (va + vb) * T0
    s = 1.0 if D >= D0 else -1.0
    d, ua, ub = s * D, s * va, s * vb
    W = max((2.0 * A * d + ua * ua + ub * ub) / 2.0, 0.0)
    vp = np.sqrt(W)
    if vp <= V:
        T = (2.0 * vp - ua - ub) / A
    else:
        T = (2.0 * V - ua - ub) / A + (d - (2.0 * V * V - ua * ua - ub * ub) / (2.0 * A)) / V
    return max(T, T0)


@njit(cache=True, inline="always")
def is_feasible_scalar(T, pa, va, pb, vb, V, A):
    """Scalar :func:`is_feasible` (rtol 1e-9)."""
    rtol = 1e-9
    D = pb - pa
    scale = rtol * (abs(D) + V * max(T, 0.0)) + 4.0 * np.spacing(max(abs(pa), abs(pb)))
    T0 = abs(vb - va) / A
    if not T0 * (1.0 - rtol) <= T:
        return False
    Tc = max(T, T0)
    return (-dmax_scalar(Tc, -va, -vb, V, A) <= D + scale) and (dmax_scalar(Tc, va, vb, V, A) + scale >= D)


@njit(cache=True, inline="always")
def _first_root_after(t, best, D, va, vb, V, A, pa, pb, sgn):
    # The roots of Dmax(T; va, vb) = D (as _roots_dmax_vec) above t that are feasible
    # durations of the connection (pa, sgn*va) -> (pb, sgn*vb); the smallest so far is best.
    W = (2.0 * A * D + va * va + vb * vb) / 2.0
    lo = max(va, vb)
    sq = np.sqrt(max(W, 0.0))
    for vp in (sq, -sq):
        if W >= 0 and vp >= lo - 1e-12 and vp <= V + 1e-12:
            c = (2.0 * vp - va - vb) / A
            if c > t and c < best and is_feasible_scalar(c, pa, sgn * va, pb, sgn * vb, V, A):
                best = c
    Tcap = (2.0 * V - va - vb) / A
    Dcap = (2.0 * V * V - va * va - vb * vb) / (2.0 * A)
    Tl = Tcap + (D - Dcap) / V
    if Tl >= Tcap and Tl > t and Tl < best and is_feasible_scalar(Tl, pa, sgn * va, pb, sgn * vb, V, A):
        best = Tl
    return best


@njit(cache=True, inline="always")
def next_feasible_scalar(T, pa, va, pb, vb, V, A, tmin):
    """Scalar :func:`next_feasible_array` with the shortest duration ``tmin`` given; inf when
    no candidate is feasible (as the vectorised version)."""
    T = max(T, tmin)
    if is_feasible_scalar(T, pa, va, pb, vb, V, A):
        return T
    D = pb - pa
    best = _first_root_after(T, np.inf, D, va, vb, V, A, pa, pb, 1.0)
    return _first_root_after(T, best, -D, -va, -vb, V, A, pa, pb, -1.0)


@njit(cache=True, inline="always")
def _pymax(a, b):
    # Python's max(a, b): the first argument unless the second is larger
    return b if b > a else a


@njit(cache=True, inline="always")
def _pymin(a, b):
    return b if b < a else a


@njit(cache=True, inline="always")
def _disp_scalar(vc, T, va, vb, A):
    return vc * T - ((vc - va) * abs(vc - va) + (vc - vb) * abs(vc - vb)) / (2.0 * A)


@njit(cache=True)
def _coast_velocity_scalar(lo, hi, T, va, vb, A, D):
    """:func:`_coast_velocity` without its brentq fallback: (v_c, found)."""
    # the breakpoints strictly inside (lo, hi), sorted
    b1, b2 = va, vb
    if b2 < b1:
        b1, b2 = b2, b1
    pts = np.empty(4)
    npts = 1
    pts[0] = lo
    for b in (b1, b2):
        if lo < b and b < hi:
            pts[npts] = b
            npts += 1
    pts[npts] = hi
    npts += 1
    x0, x1 = pts[0], pts[npts - 1]
    for i in range(npts - 1):
        if _disp_scalar(pts[i + 1], T, va, vb, A) - D >= 0.0:
            x0, x1 = pts[i], pts[i + 1]
            break
    mid = 0.5 * (x0 + x1)
    sa = 1.0 if mid > va else -1.0
    sb = 1.0 if mid > vb else -1.0
    q = -(sa + sb) / (2.0 * A)
    lin = T + (sa * va + sb * vb) / A
    c = -(sa * va * va + sb * vb * vb) / (2.0 * A) - D
    roots = np.empty(2)
    nr = 0
    if q == 0.0:
        if lin != 0.0:
            roots[0] = -c / lin
            nr = 1
    else:
        disc = lin * lin - 4.0 * q * c
        if disc < 0.0:
            disc = 0.0
        r1 = (-lin - np.copysign(np.sqrt(disc), lin)) / (2.0 * q)
        roots[0] = r1
        nr = 1
        if r1 != 0.0:
            roots[1] = c / (q * r1)
            nr = 2
    tol = 1e-12 * (abs(x0) + abs(x1) + 1e-300)
    for i in range(nr):
        r = roots[i]
        if np.isfinite(r) and x0 - tol <= r and r <= x1 + tol:
            return _pymin(_pymax(r, x0), x1), True
    return 0.0, False


@njit(cache=True)
def profiles_kernel(T, pa, va, pb, vb, V, A, durs, coeffs):
    """:func:`profile` for every connection of the (n-1, N) arrays, in place into ``durs``
    (n-1, N, 3) and ``coeffs`` (n-1, N, 3, 4), with the same operations. Returns the number
    of pieces (n-1, N) and the kind: 0 ramp, 1 quadratic, -1 where :func:`profile` needs its
    brentq fallback (the caller computes those)."""
    K, N = T.shape
    count = np.zeros((K, N), np.int64)
    kind = np.zeros((K, N), np.int64)
    for k in range(K):
        for j in range(N):
            t, a, u, b, w, Vl, Al = T[k, j], pa[k, j], va[k, j], pb[k, j], vb[k, j], V[k, j], A[k, j]
            D = b - a
            if t <= 0.0:
                continue
            if abs(u + w) > 0 and abs(t - 2.0 * D / (u + w)) <= 1e-12 * t and abs(w - u) <= Al * t * (1 + 1e-12):
                acc = (w - u) / t
                durs[k, j, 0] = t
                coeffs[k, j, 0, 0], coeffs[k, j, 0, 1], coeffs[k, j, 0, 2], coeffs[k, j, 0, 3] = a, u, acc / 2.0, 0.0
                count[k, j], kind[k, j] = 1, 1
                continue
            lo = _pymax(-Vl, 0.5 * (u + w - Al * t))
            hi = _pymin(Vl, 0.5 * (u + w + Al * t))
            if hi < lo:
                lo = _pymin(_pymax(0.5 * (u + w), -Vl), Vl)
                hi = lo
            flo, fhi = _disp_scalar(lo, t, u, w, Al) - D, _disp_scalar(hi, t, u, w, Al) - D
            if flo >= 0:
                vc = lo
            elif fhi <= 0:
                vc = hi
            else:
                vc, found = _coast_velocity_scalar(lo, hi, t, u, w, Al, D)
                if not found:
                    kind[k, j] = -1
                    continue
            t1 = abs(vc - u) / Al
            t3 = abs(w - vc) / Al
            t2 = _pymax(t - t1 - t3, 0.0)
            if t1 + t3 > t:
                s = t / (t1 + t3)
                t1, t3 = t1 * s, t3 * s
            a1 = np.sign(vc - u) * Al
            a3 = np.sign(w - vc) * Al
            p, v = a, u
            c = 0
            for q in range(3):
                dur, acc = (t1, a1) if q == 0 else ((t2, 0.0) if q == 1 else (t3, a3))
                if dur <= 0.0:
                    continue
                durs[k, j, c] = dur
                coeffs[k, j, c, 0], coeffs[k, j, c, 1], coeffs[k, j, c, 2], coeffs[k, j, c, 3] = p, v, acc / 2.0, 0.0
                c += 1
                p = p + v * dur + 0.5 * acc * dur * dur
                v = v + acc * dur
            if c == 0:
                durs[k, j, 0] = t
                coeffs[k, j, 0, 0], coeffs[k, j, 0, 1], coeffs[k, j, 0, 2], coeffs[k, j, 0, 3] = a, u, 0.0, 0.0
                c = 1
                p = a + u * t
            # the end exactly on b: a linear correction in time (see profile), unless the miss
            # is the positions' own rounding
            miss, start = b - p, 0.0
            if abs(miss) <= 4.0 * np.spacing(max(abs(a), abs(b))):
                miss = 0.0
            for q in range(c):
                coeffs[k, j, q, 0] += miss * start / t
                coeffs[k, j, q, 1] += miss / t
                start += durs[k, j, q]
            count[k, j] = c
    return count, kind


# ---- the stretches of a plan with these connections (section III.4) -------------------------

def _shortest(pairs: PairSet, vlim, alim):
    return min_time(pairs.p_end[:-1], pairs.v_end[:-1], pairs.p_start[1:], pairs.v_start[1:], vlim, alim)


def _ends(pairs: PairSet, k: int, j: int):
    return pairs.p_end[k, j], pairs.v_end[k, j], pairs.p_start[k + 1, j], pairs.v_start[k + 1, j]


def constrained(pairs: PairSet, vlim, alim) -> Timing:
    n, N = pairs.dA.shape
    before, after = pairs.before_via(), pairs.after_via()
    cmin = _shortest(pairs, vlim, alim)
    fixed = after[:-1] + before[1:]  # (n-1, N)
    V, A = (np.array(np.broadcast_to(np.asarray(x, float), fixed.shape)) for x in (vlim, alim))
    S = _stretch_times(fixed, cmin, pairs.p_end[:-1], pairs.v_end[:-1], pairs.p_start[1:], pairs.v_start[1:], V, A,
                       4 * N + 4)  # every joint has at most one gap per stretch
    conn = np.maximum(S[:, None] - fixed, cmin)
    via = np.concatenate([[0.0], np.cumsum(S)])
    own = pairs.duration.sum(0) + cmin.sum(0)
    return Timing(conn, np.tile(via, (N, 1)), np.zeros(N), float(via[-1]), own)


@njit(cache=True)
def _stretch_times(fixed, cmin, pa, va, pb, vb, V, A, rounds):
    """The synchronised duration S_k of every stretch k (constrained mode), all (n-1, N): from
    the longest of fixed + cmin, raised to every joint's next feasible duration until none
    raises it (at most ``rounds`` times). Each stretch on its own, with the operations of the
    vectorised loop this replaces (a stretch that stopped moving stayed put there too; see
    :func:`_constrained_total`)."""
    K, N = fixed.shape
    S = np.empty(K)
    for k in range(K):
        s = -np.inf
        for j in range(N):
            x = fixed[k, j] + cmin[k, j]
            s = x if x > s or x != x else s  # numpy's max: a nan wins
        for _ in range(rounds):
            s_new = s
            for j in range(N):
                x = fixed[k, j] + next_feasible_scalar(s - fixed[k, j], pa[k, j], va[k, j], pb[k, j], vb[k, j],
                                                       V[k, j], A[k, j], cmin[k, j])
                s_new = x if x > s_new or x != x else s_new
            if s_new <= s:
                break
            s = s_new
        S[k] = s
    return S


def unconstrained(pairs: PairSet, vlim, alim) -> Timing:
    n, N = pairs.dA.shape
    vlim, alim = connection_limits(vlim, alim, n, N)
    before, after = pairs.before_via(), pairs.after_via()
    cmin = _shortest(pairs, vlim, alim)
    own = pairs.duration.sum(0) + cmin.sum(0)
    T = float(own.max())
    conn = cmin.copy()
    dwell = np.zeros(N)
    moving = ends_moving(pairs)
    for j in range(N):
        extra = T - own[j]
        if extra <= 0 or n < 2:
            continue
        w = cmin[:, j] / cmin[:, j].sum() if cmin[:, j].sum() > 0 else np.full(n - 1, 1.0 / (n - 1))
        left = extra
        for k in np.argsort(-w):
            want = cmin[k, j] + min(left, w[k] * extra)
            got = next_feasible(want, *_ends(pairs, k, j), vlim[k, j], alim[k, j])
            if got - cmin[k, j] <= left * (1 + 1e-12):
                conn[k, j] = got
                left -= got - cmin[k, j]
        if left > 1e-12 * T:
            for k in range(n - 1):
                want = conn[k, j] + left
                if next_feasible(want, *_ends(pairs, k, j), vlim[k, j], alim[k, j]) <= want * (1 + 1e-12):
                    conn[k, j] = want
                    left = 0.0
                    break
        dwell[j] = left if left > 1e-9 * max(T, 1.0) else 0.0
        if dwell[j] and moving[j]:
            raise no_dwell(j, n, left)
    seg = np.vstack([after[:-1] + conn + before[1:]])  # (n-1, N) per-joint stretch times
    via = np.concatenate([np.zeros((1, N)), np.cumsum(seg, axis=0)]).T
    return Timing(conn, via, dwell, T, own)


def synchronise(pairs: PairSet, vlim, alim, jlim, mode: str, memo: dict | None = None) -> Timing:
    """The timing of every stretch (III.4) in ``mode``; ``jlim`` is unused (C1 connections have
    no jerk), and so is ``memo`` (the compiled kernels recompute every stretch faster than a
    lookup would save)."""
    return constrained(pairs, vlim, alim) if mode == "constrained" else unconstrained(pairs, vlim, alim)


def build_connections(pairs: PairSet, timing: Timing, vlim, alim, jlim=None, memo: dict | None = None) -> ConnectionTable:
    """The connection profiles (:func:`planner.connections.c1.profile` for every connection,
    in a compiled kernel; the rare ones that need profile's root-finding fallback are
    computed by profile itself); limits (N,) or per connection (n-1, N)."""
    n, N = pairs.dA.shape
    vlim, alim = connection_limits(vlim, alim, n, N)
    f = np.ascontiguousarray
    T = f(timing.conn_durations, float)
    ends = [f(a) for a in (pairs.p_end[:-1], pairs.v_end[:-1], pairs.p_start[1:], pairs.v_start[1:])]
    durs, coeffs = np.zeros((n - 1, N, 3)), np.zeros((n - 1, N, 4 * 3)).reshape(n - 1, N, 3, 4)
    count, kind = profiles_kernel(T, *ends, f(vlim, float), f(alim, float), durs, coeffs)
    for k, j in zip(*np.nonzero(kind < 0)):
        c = profile(T[k, j], *_ends(pairs, k, j), vlim[k, j], alim[k, j])
        m = len(c.durations)
        durs[k, j, :m], coeffs[k, j, :m], count[k, j] = c.durations, c.coeffs, m
        kind[k, j] = 1 if c.kind == "quadratic" else 0
    return ConnectionTable(durs, coeffs, count, kind == 1)


def constrained_total(pairs: PairSet, vlim, alim) -> float:
    """``constrained(pairs, vlim, alim).total_time`` with the joints' limits (N,), computed
    by a compiled kernel (the search asks for it once per iteration)."""
    return _constrained_total(pairs.dA, pairs.dB, pairs.p_start, pairs.v_start, pairs.p_end, pairs.v_end,
                              np.asarray(vlim, float), np.asarray(alim, float))


@njit(cache=True)
def _constrained_total(dA, dB, ps, vs, pe, ve, V, A):
    # Each stretch's fixed point S_k is found on its own: in :func:`constrained` a stretch
    # that has stopped moving stays put, so the per-stretch loops take the same steps.
    n, N = dA.shape
    total = 0.0
    fixed = np.empty(N)
    cmin = np.empty(N)
    for k in range(n - 1):
        S = -np.inf
        for j in range(N):
            aft = dA[k, j] + dB[k, j] if k == 0 else dB[k, j]
            bef = dA[k + 1, j] + dB[k + 1, j] if k + 1 == n - 1 else dA[k + 1, j]
            fixed[j] = aft + bef
            cmin[j] = min_time_scalar(pe[k, j], ve[k, j], ps[k + 1, j], vs[k + 1, j], V[j], A[j])
            S = max(S, fixed[j] + cmin[j])
        for _ in range(4 * N + 4):
            S_new = S
            for j in range(N):
                got = next_feasible_scalar(S - fixed[j], pe[k, j], ve[k, j], ps[k + 1, j], vs[k + 1, j], V[j], A[j],
                                     cmin[j])
                S_new = max(S_new, fixed[j] + got)
            if S_new <= S:
                break
            S = S_new
        total = total + S
    return total
