"""The planned trajectory: consecutive polynomial pieces per joint, evaluated exactly."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import poly
from .compiled import njit


@dataclass
class Trajectory:
    """Joint j is ``coeffs[j][p]`` on ``[breaks[j][p], breaks[j][p+1]]``, in local time
    s = t - breaks[j][p], with value sum_k coeffs[k] s^k (radians, seconds)."""

    breaks: list[np.ndarray]
    coeffs: list[np.ndarray]
    kinds: list[list[str]]
    via_times: np.ndarray  # (N, n)
    joint_names: list[str] = field(default_factory=list)

    @property
    def n_joints(self) -> int:
        return len(self.breaks)

    @property
    def total_time(self) -> float:
        return float(max(b[-1] for b in self.breaks))

    def evaluate(self, t, order: int = 0) -> np.ndarray:
        """Position (order 0), velocity (1), acceleration (2) or jerk (3) at the times t,
        shape (len(t), N). Times outside [0, T] are clamped."""
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.total_time).ravel()
        if order not in (0, 1, 2, 3):
            raise ValueError(f"order {order}: 0 (position) to 3 (jerk)")
        out = np.empty((t.size, self.n_joints))
        for j, (b, c) in enumerate(zip(self.breaks, self.coeffs)):
            poly.evaluate_pieces(np.asarray(b, float), np.ascontiguousarray(c, float), t, order, out[:, j])
        return out

    def sample_times(self, rate: float) -> np.ndarray:
        T = self.total_time
        if rate <= 0:
            return np.zeros(0)
        k = int(np.floor(T * rate + 1e-9))
        t = np.arange(k + 1) / rate
        return t if abs(t[-1] - T) < 1e-12 else np.append(t, T)

    def sample(self, rate: float) -> dict[str, np.ndarray]:
        t = self.sample_times(rate)
        return {"t": t, **{name: self.evaluate(t, k) for k, name in
                           enumerate(("position", "velocity", "acceleration", "jerk"))}}


KIND_NAMES = ("cubic", "quadratic", "connection", "dwell")


@njit(cache=True)
def _add(t, c, kd, cnt, duration, c0, c1, c2, c3, kind):
    # Append a piece to one joint's arrays; returns the new piece count. A piece never runs
    # past its own duration: where the sum of breaks rounds up, its end is taken one ulp down.
    if duration <= 0.0:
        return cnt
    t0 = t[cnt]
    t1 = t0 + duration
    if t1 - t0 > duration:
        t1 = np.nextafter(t1, -np.inf)
    if t1 <= t0:
        return cnt
    t[cnt + 1] = t1
    c[cnt, 0], c[cnt, 1], c[cnt, 2], c[cnt, 3] = c0, c1, c2, c3
    kd[cnt] = kind
    return cnt + 1


@njit(cache=True)
def _anchor(t, c, cnt, at):
    # Snap the last break of one joint's arrays to t (removes rounding drift at via-point
    # instants); returns the new piece count. Pieces that would get a negative duration (they
    # lasted less than the drift, a few ulps) are dropped: position and velocity are
    # continuous across them to rounding. The last piece's end state stays exact: its local
    # time origin is shifted by the change of its duration (its start moves a few ulps).
    while cnt + 1 > 2 and at < t[cnt - 1]:
        cnt -= 1
    if cnt + 1 > 1:
        prev = t[cnt - 1]
        new = prev if prev > at else at
        shift = (t[cnt] - prev) - (new - prev)
        if shift != 0.0:
            p = cnt - 1
            a0, a1, a2, a3 = c[p, 0], c[p, 1], c[p, 2], c[p, 3]
            s = shift
            c[p, 0] = a0 + s * (a1 + s * (a2 + s * a3))
            c[p, 1] = a1 + s * (2.0 * a2 + 3.0 * s * a3)
            c[p, 2] = 0.5 * (2.0 * a2 + 6.0 * s * a3)
            c[p, 3] = a3
        t[cnt] = new
    return cnt


@njit(cache=True)
def assemble_kernel(dA, cA, dB, cB, p_last, cdur, ccoef, ccount, cquad, via_times, dwell, total_time):
    """The pieces of a plan, joint by joint, with the operations of :func:`_add` and :func:`_anchor`:
    pair k's two cubics with the connection k between them and pair k+1, anchored at the
    via instants (interior ones after the first cubic of their pair, the last after it),
    the dwell, and the total time. Returns breaks (N, P+1), coefficients (N, P, 4), kind
    codes (N, P) (indices into KIND_NAMES) and the piece count per joint."""
    n, N = dA.shape
    P = 2 * n + cdur.shape[2] * (n - 1) + 1
    breaks = np.zeros((N, P + 1))
    coeffs = np.zeros((N, P, 4))
    kinds = np.zeros((N, P), np.int8)
    counts = np.zeros(N, np.int64)
    for j in range(N):
        t, c, kd = breaks[j], coeffs[j], kinds[j]
        m = 0
        m = _add(t, c, kd, m, dA[0, j], cA[0, j, 0], cA[0, j, 1], cA[0, j, 2], cA[0, j, 3], 0)
        m = _add(t, c, kd, m, dB[0, j], cB[0, j, 0], cB[0, j, 1], cB[0, j, 2], cB[0, j, 3], 0)
        for k in range(n - 1):
            kind = 1 if cquad[k, j] else 2
            for q in range(ccount[k, j]):
                m = _add(t, c, kd, m, cdur[k, j, q], ccoef[k, j, q, 0], ccoef[k, j, q, 1], ccoef[k, j, q, 2],
                         ccoef[k, j, q, 3], kind)
            m = _add(t, c, kd, m, dA[k + 1, j], cA[k + 1, j, 0], cA[k + 1, j, 1], cA[k + 1, j, 2],
                     cA[k + 1, j, 3], 0)
            if k + 1 < n - 1:
                m = _anchor(t, c, m, via_times[j, k + 1])
            m = _add(t, c, kd, m, dB[k + 1, j], cB[k + 1, j, 0], cB[k + 1, j, 1], cB[k + 1, j, 2],
                     cB[k + 1, j, 3], 0)
        m = _anchor(t, c, m, via_times[j, n - 1])
        if dwell[j] > 0:
            m = _add(t, c, kd, m, dwell[j], p_last[j], 0.0, 0.0, 0.0, 3)
        m = _anchor(t, c, m, total_time)
        counts[j] = m
    return breaks, coeffs, kinds, counts
