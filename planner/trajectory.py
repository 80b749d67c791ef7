"""The planned trajectory: consecutive polynomial pieces per joint, evaluated exactly."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import poly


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
        t = np.clip(np.atleast_1d(np.asarray(t, float)), 0.0, self.total_time)
        out = np.empty((t.size, self.n_joints))
        f = (poly.value, poly.velocity, poly.acceleration, lambda c, s: poly.jerk(c))[order]
        for j, (b, c) in enumerate(zip(self.breaks, self.coeffs)):
            idx = np.clip(np.searchsorted(b, t, side="right") - 1, 0, len(c) - 1)
            out[:, j] = f(c[idx], t - b[idx])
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


class TrajectoryBuilder:
    """Appends pieces joint by joint, anchoring breaks at given instants exactly."""

    def __init__(self, n_joints: int):
        self._t = [[0.0] for _ in range(n_joints)]
        self._c = [[] for _ in range(n_joints)]
        self._k = [[] for _ in range(n_joints)]

    def add(self, j: int, duration: float, coeffs, kind: str):
        if duration <= 0.0:
            return
        t0 = self._t[j][-1]
        t1 = t0 + float(duration)
        if t1 - t0 > duration:  # never evaluate a piece past its own duration (rounding)
            t1 = float(np.nextafter(t1, -np.inf))
        if t1 <= t0:
            return
        self._t[j].append(t1)
        self._c[j].append(np.asarray(coeffs, float))
        self._k[j].append(kind)

    def anchor(self, j: int, t: float):
        """Snap the last break to t (removes rounding drift at via-point instants).

        Pieces that would end up with a negative duration (they lasted less than the
        drift, a few ulps) are dropped: position and velocity are continuous across them
        to rounding, so nothing is lost."""
        t = float(t)
        tj = self._t[j]
        while len(tj) > 2 and t < tj[-2]:
            tj.pop()
            self._c[j].pop()
            self._k[j].pop()
        if len(tj) > 1:
            new = max(t, tj[-2])
            # Keep the last piece's end state exact: shift its local time origin by the
            # change of its duration (the start moves by a few ulps instead).
            shift = (tj[-1] - tj[-2]) - (new - tj[-2])
            if shift != 0.0:
                self._c[j][-1] = poly.rebase(np.asarray(self._c[j][-1], float), shift)
            tj[-1] = new

    def now(self, j: int) -> float:
        return self._t[j][-1]

    def build(self, via_times, joint_names) -> Trajectory:
        breaks, coeffs, kinds = [], [], []
        for t, c, k in zip(self._t, self._c, self._k):
            if not c:  # a joint that never moves: one constant piece over the whole plan
                c, k = [np.zeros(4)], ["dwell"]
                t = [0.0, 0.0]
            breaks.append(np.array(t))
            coeffs.append(np.array(c))
            kinds.append(list(k))
        return Trajectory(breaks, coeffs, kinds, np.asarray(via_times, float), list(joint_names))
