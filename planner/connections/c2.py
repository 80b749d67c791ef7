"""Jerk-limited connections for ``continuity: "C2"`` (beyond the report).

The report lets the acceleration jump where pairs meet their connections (section IV). In
C2 mode a connection goes from the end state (theta, v, a) of pair k to the start state of
pair k+1 with position, velocity and acceleration continuous and |v| <= V, |a| <= A,
|jerk| <= J everywhere. That is the 1-DOF state-to-state problem that Ruckig solves
time-optimally, and with a minimum duration for synchronisation (Ruckig picks the
shortest feasible duration not below it, stepping over blocked intervals). Its profiles
are up to seven phases of constant jerk, i.e. cubic pieces.
"""

from __future__ import annotations

import atexit
import math
import threading
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from .. import poly
from .table import ConnectionTable, NoConnection, Timing, ends_moving, no_dwell

if TYPE_CHECKING:
    from ..ocqs.pairs import PairSet

MAX_PIECES = 7
P_MAX = MAX_PIECES + 4  # Ruckig's seven phases and, at most, two brake and two accel phases
SMALL = 1e-2  # a move shorter than this (in position units) is solved scaled up to a unit move


_OK = (Result.Working, Result.Finished)
_IN = 1.0 - 1e-12
_INSIDE = 1.0 - 1e-6  # of V: a state this far inside cannot make Ruckig brake first (see _Solver.solve)


class Profile(NamedTuple):
    """A Ruckig profile in the caller's units: seven phases of constant jerk (Python floats:
    the scalar code that uses them runs several times slower on numpy arrays of seven)."""

    duration: float
    t: list  # phase durations
    j: list  # phase jerks


class _Solver:
    """One Ruckig instance and its buffers, reused for every call (1 DoF)."""

    def __init__(self):
        self.otg = Ruckig(1)
        self.inp = InputParameter(1)
        self.inp.current_position = [0.0]  # every connection is solved from the origin
        self.traj = Trajectory(1)  # overwritten by every calculation; what is kept is copied out
        self.V = self.A = self.J = None  # the limits and whether a minimum duration is set in inp
        self.timed = False

    def solve(self, pa, va, aa, pb, vb, ab, V, A, J, T=None, full: bool = True) -> Profile | float:
        """Ruckig's profile (``full``) or only its duration (no lists built: what the
        minimum durations and the synchronisation ask for, the same solve)."""
        # Ruckig rejects a state on its limit by a rounding error; pull such states inside
        # by 1e-12 relative (far below the verifier's continuity tolerance).
        vi, ai = V * _IN, A * _IN  # (conditional expressions: a third of the cost of min / max here)
        va = vi if va > vi else (-vi if va < -vi else float(va))
        vb = vi if vb > vi else (-vi if vb < -vi else float(vb))
        aa = ai if aa > ai else (-ai if aa < -ai else float(aa))
        ab = ai if ab > ai else (-ai if ab < -ai else float(ab))
        # Ruckig's precision is absolute (about 1e-8 in position): solve from the origin,
        # and a small move scaled up to a unit one. Scaling every position, velocity,
        # acceleration, jerk and limit by the same s leaves the durations as they are.
        # The size of a move is its distance or, when that is smaller, how far the end
        # states alone carry it (a connection back to its own start, d = 0, from v = 2.5
        # and a = 1200 spans 1e-2: solved unscaled it missed by 3e-9, 1.7e-7 V over 6 ms).
        # How far a state carries the joint while A and J bring it to rest, to a factor of a
        # few: v^2 / A + |a|^3 / J^2 (written out, without max() or calls: they were a third
        # of a solve's cost beside Ruckig's own).
        d = pb - pa if pb >= pa else pa - pb
        ua = aa if aa >= 0.0 else -aa
        ub = ab if ab >= 0.0 else -ab
        if d >= SMALL:  # (the size is at least d: no scaling)
            s = 1.0
        else:
            JJ = J * J
            ea = va * va / A + ua ** 3 / JJ
            eb = vb * vb / A + ub ** 3 / JJ
            size = d if d >= ea and d >= eb else (ea if ea >= eb else eb)
            s = 1.0 / size if 0.0 < size < SMALL else 1.0
        # Ruckig refuses profiles longer than about 7,600 s (its Result -101, which its
        # Python enum does not even name): a long connection is solved in a faster time
        # frame. With time t = sigma t', velocities scale by sigma, accelerations by sigma^2
        # and jerks by sigma^3 in that frame, and the profile maps back exactly.
        # The time scale of the connection: the longest of the times the velocity,
        # acceleration and jerk limits alone need for the distance, plus what the end states
        # cost. (A cruise term such as 2 V / A would be wrong by orders when V is never
        # reached: a 3e-11 move under V / A = 1e6 was put in a frame a million times too
        # slow, and Ruckig failed there.)
        x, y, z = d / V, 2.0 * math.sqrt(d / A), 2.0 * (d / (2.0 * J)) ** (1.0 / 3.0)
        est = ((x if x >= y and x >= z else (y if y >= z else z))
               + ((va if va >= 0.0 else -va) + (vb if vb >= 0.0 else -vb)) / A + (ua + ub) / J)
        if T and est < T:
            est = T
        # A short connection is solved in a time frame where it lasts about one unit: of the
        # connections of a 1000-via-point walk estimated at 1e-4 to 1e-3 s, Ruckig failed a
        # third in the caller's frame (and solved every one in that frame on the retry below).
        sigma = est if 0.0 < est < SHORT else (est / LONG if est > LONG else 1.0)
        # Ruckig brakes first (the start state drives the velocity past V under the jerk
        # limit; there is then no connection within the limits) only when |v| + a^2 / (2 J)
        # exceeds V (its BrakeProfile): a state clearly inside needs no look at its profile.
        # (The target's side is held to the same, as Ruckig's "accel" profile would be.)
        vm = V * _INSIDE
        inside = (va if va >= 0.0 else -va) + aa * aa / (2.0 * J) <= vm and \
            (vb if vb >= 0.0 else -vb) + ab * ab / (2.0 * J) <= vm
        for _ in range(4):
            try:
                return self._solve(pa, va, aa, pb, vb, ab, V, A, J, T, s, sigma, full, inside)
            except _TooLong:
                sigma *= 100.0
            except _Numerical as exc:
                # Ruckig's synchronisation step fails now and then at a fixed duration far
                # above the shortest (a rest-to-rest move of 1e-4 in 0.0235 s under J = 1e5):
                # the same problem in time frames where it lasts about one unit is solved.
                for frame in (f for f in (est, 10.0 * est, 0.1 * est) if f != sigma):
                    try:
                        return self._solve(pa, va, aa, pb, vb, ab, V, A, J, T, s, frame, full, inside)
                    except (_Numerical, _TooLong):
                        continue
                raise NoConnection(str(exc)) from None
        raise NoConnection(f"no jerk-limited connection: Ruckig cannot represent a profile of "
                           f"{est:.3g} s even in a time frame {sigma:.3g} x faster")

    def _solve(self, pa, va, aa, pb, vb, ab, V, A, J, T, s, sigma, full=True, inside=False) -> Profile | float:
        inp = self.inp
        if s == 1.0 and sigma == 1.0:  # the caller's frame (x * 1.0 is x: the same numbers)
            inp.current_velocity, inp.current_acceleration = [va], [aa]
            inp.target_position, inp.target_velocity, inp.target_acceleration = [pb - pa], [vb], [ab]
            Vs, As, Js = V, A, J
        else:
            sv, sa, sj = s * sigma, s * sigma ** 2, s * sigma ** 3
            inp.current_velocity, inp.current_acceleration = [va * sv], [aa * sa]
            inp.target_position, inp.target_velocity, inp.target_acceleration = [(pb - pa) * s], [vb * sv], [ab * sa]
            Vs, As, Js = V * sv, A * sa, J * sj
        if Vs != self.V or As != self.A or Js != self.J:  # (consecutive calls are mostly one joint's)
            inp.max_velocity, inp.max_acceleration, inp.max_jerk = [Vs], [As], [Js]
            self.V, self.A, self.J = Vs, As, Js
        if T is not None:
            inp.minimum_duration = float(T) / sigma
            self.timed = True
        elif self.timed:
            inp.minimum_duration = None
            self.timed = False
        traj = self.traj
        try:
            r = self.otg.calculate(inp, traj)
        except RuckigError as exc:
            raise _Numerical(f"no jerk-limited connection: {exc}".strip()) from None
        except ValueError as exc:  # a Result code the Python enum lacks: -101 is the duration cap
            if "-101" in str(exc):
                raise _TooLong from None
            raise _Numerical(f"no jerk-limited connection: Ruckig: {exc}") from None
        if r not in _OK:
            raise _Numerical(f"no jerk-limited connection from (p={pa:.6g}, v={va:.6g}, a={aa:.6g}) to "
                             f"(p={pb:.6g}, v={vb:.6g}, a={ab:.6g}) under V={V:.6g}, A={A:.6g}, J={J:.6g} "
                             f"({r})")
        if full or not inside:
            prof = traj.profiles[0][0]
            if prof.brake.duration > 0 or prof.accel.duration > 0:
                # Ruckig had to brake first: the start (or target) state drives the velocity
                # past its limit under the jerk limit, so no connection within the limits exists
                raise NoConnection(f"no jerk-limited connection from (v={va:.6g}, a={aa:.6g}) to (v={vb:.6g}, "
                                   f"a={ab:.6g}) within V={V:.6g} under J={J:.6g}")
        if not full:
            return float(traj.duration) * sigma
        if s == 1.0 and sigma == 1.0:
            return Profile(float(traj.duration), list(prof.t), list(prof.j))
        g = (1.0 / s) / sigma ** 3
        return Profile(float(traj.duration) * sigma, [x * sigma for x in prof.t], [x * g for x in prof.j])


class _TooLong(Exception):
    """Ruckig's Result -101: the profile is longer than it computes."""


class _Numerical(Exception):
    """Ruckig failed to compute a profile that exists (or that may exist)."""


LONG = 1000.0  # s: profiles estimated longer than this are solved in a faster time frame
SHORT = 1e-2  # s: profiles estimated shorter than this are solved in a frame where they last about 1 s


_local = threading.local()  # one Ruckig instance per thread: its buffers are reused per call
_all: list = []  # every thread's solver, to release at exit


def _solver() -> _Solver:
    s = getattr(_local, "solver", None)
    if s is None:
        s = _local.solver = _Solver()
        _all.append(s)
    return s


@atexit.register
def _release():
    """Drop the Ruckig objects before the interpreter tears the extension down (nanobind
    reports objects still alive at exit as leaks)."""
    for s in _all:
        s.otg = s.inp = None
    _all.clear()
    _local.__dict__.clear()


def _end_position(prof: Profile, pa, va, aa) -> float:
    """End position of a profile integrated from the start state with its phase durations
    and jerks."""
    p, v, a = pa, va, aa
    for t, j in zip(prof.t, prof.j):
        p, v, a = p + t * (v + t * (a / 2.0 + t * j / 6.0)), v + t * (a + t * j / 2.0), a + t * j
    return p


def min_time(pa, va, aa, pb, vb, ab, V, A, J) -> float:
    """Shortest duration of a jerk-limited connection."""
    return _solver().solve(pa, va, aa, pb, vb, ab, V, A, J, None, full=False)


def _profile(T, pa, va, aa, pb, vb, ab, V, A, J) -> Profile:
    if T > 0 and va == vb == aa == ab == 0.0:
        # Rest to rest: the shortest move slowed down to T (t -> c t divides v, a, j by c,
        # c^2, c^3 and keeps both ends at rest). It is monotone, so it stays between its
        # via-points; Ruckig's own profile at a long fixed duration need not be (under
        # J = 0.004 one swung 24,000 rad out and back).
        fast = _solver().solve(pa, va, aa, pb, vb, ab, V, A, J, None)
        c = T / fast.duration if fast.duration > 0 else 1.0
        if c <= 1.0:
            return fast
        c3 = c ** 3
        return Profile(T, [t * c for t in fast.t], [j / c3 for j in fast.j])
    return _solver().solve(pa, va, aa, pb, vb, ab, V, A, J, T if T > 0 else None)


def duration(T, pa, va, aa, pb, vb, ab, V, A, J) -> float:
    """The duration :func:`profile` would give the connection asked for T (T, or past a
    blocked interval the next feasible one), without building its pieces: what the
    synchronisation and the pair selection need."""
    if T > 0 and pa == pb and va == vb == aa == ab == 0.0:
        return float(T)
    if T > 0 and va == vb == aa == ab == 0.0:  # rest to rest: the shortest move slowed down (_profile)
        d = max(float(T), min_time(pa, va, aa, pb, vb, ab, V, A, J))
    else:
        d = _solver().solve(pa, va, aa, pb, vb, ab, V, A, J, T if T > 0 else None, full=False)
    return float(T) if T > 0 and abs(d - T) <= 1e-9 * T else float(d)


def profile(T, pa, va, aa, pb, vb, ab, V, A, J):
    """The connection of duration >= T (exactly T unless T lies in a blocked interval):
    returns (durations (P,), coeffs (P, 4), duration)."""
    if T > 0 and pa == pb and va == vb == aa == ab == 0.0:  # at rest throughout
        return np.array([float(T)]), np.array([[pa, 0.0, 0.0, 0.0]]), float(T)
    prof = _profile(T, pa, va, aa, pb, vb, ab, V, A, J)
    # Ruckig meets the target position to its own precision (~1e-8); aiming at the target
    # shifted by the miss and solving again brings the miss down to rounding.
    aim = pb
    miss = pb - _end_position(prof, pa, va, aa)
    for _ in range(3):
        if abs(miss) <= 1e-13 * (1.0 + abs(pb)):
            break
        try:
            again = _profile(T, pa, va, aa, aim + miss, vb, ab, V, A, J)
        except NoConnection:
            break
        miss2 = pb - _end_position(again, pa, va, aa)
        if abs(miss2) >= abs(miss) or abs(again.duration - prof.duration) > 1e-9 * (1.0 + prof.duration):
            break
        prof, aim, miss = again, aim + miss, miss2
    # (The phases are lists of Python floats down to the returned arrays: numpy's per-call
    # cost on seven numbers was most of a connection's, and its sums are reproduced by _sum.)
    durs = [t for t in prof.t if t > 0]
    if not durs:
        return np.array([0.0]), np.array([[pa, va, aa / 2.0, 0.0]]), prof.duration
    jerks = [j for t, j in zip(prof.t, prof.j) if t > 0]
    # The phases must add up to the duration the synchronisation uses: the trajectory's
    # builder anchors the last piece at the via instant and would take up a difference
    # (1e-12 s from Ruckig) by shifting that piece's origin, i.e. a jump of J x 1e-12 in
    # acceleration. The longest phase absorbs it (preferably one of constant acceleration).
    flat = [i for i, j in enumerate(jerks) if j == 0.0]
    i_long = flat[_argmax([durs[i] for i in flat])] if flat else _argmax(durs)
    total = float(T) if T > 0 and abs(prof.duration - T) <= 1e-9 * T else prof.duration
    durs[i_long] += total - _sum(durs)
    while len(durs) < 3:
        # the longest halved until there are at least three phases (three jerks are what the
        # end state's three components need)
        durs, jerks = _split(durs, jerks, _argmax(durs), 2)
    # Ruckig's phase durations are exact to about 1e-12 s and its positions to about 1e-8
    # absolutely, so the pieces integrated exactly from the start state end off the target
    # state: by J x 1e-12 in acceleration (a stiff jerk limit, J / A of 1e5 and more, showed
    # jumps of 1e-7 A), and in position by up to Ruckig's precision. The miss in position,
    # velocity and acceleration is taken up by the smallest change of the phases' jerks that
    # removes it (ALGORITHM.md, "C2 connections end exactly"): every piece stays a cubic,
    # position, velocity and acceleration stay continuous inside the connection, and it ends
    # on the target state to rounding. (A linear correction of the position miss jumped the
    # velocity by miss / T at both ends: 1.7e-7 V on a 6 ms connection.)
    best = None  # (size of the miss against its rounding, phases, jerks, pieces): the least kept
    for _ in range(5):
        cfs, end = _integrate(durs, jerks, pa, va, aa)
        miss = (pb - end[0], vb - end[1], ab - end[2])
        size = _miss_size(miss, cfs, durs, jerks)
        if best is None or size < best[0]:
            best = (size, durs, jerks, cfs)
        if size <= 1.0:
            break
        dj = _jerk_change(np.array(durs), np.array(jerks), J, miss, aa)
        if dj is None and len(durs) <= P_MAX - 2:
            # fewer than three phases with room below the jerk limit (a profile at the limit
            # but for one coasting phase): that phase, split in three, takes the change
            durs, jerks = _split_roomiest(durs, jerks, J)
            dj = _jerk_change(np.array(durs), np.array(jerks), J, miss, aa)
        if dj is None:
            dj = _jerk_change(np.array(durs), np.array(jerks), J, miss, aa, limit=False)
        if dj is None:
            break  # degenerate phases: the verifier judges what is left
        jerks = [j + d for j, d in zip(jerks, dj.tolist())]
    # The corrections do not always converge where the state's own rounding is coarse (J / A
    # of 5e5: each change moved the miss about, never below): the iterate that missed least is
    # returned, its pieces integrated from its own phases (pieces from before a split came
    # back with the phases after it, 5 for 7: a crash found by the drawn problems).
    _, durs, jerks, cfs = best
    return np.array(durs, float), np.array(cfs, float), total


def _argmax(xs) -> int:
    """The index of the first largest of xs (np.argmax)."""
    i, m = 0, xs[0]
    for k in range(1, len(xs)):
        if xs[k] > m:
            i, m = k, xs[k]
    return i


def _sum(xs) -> float:
    """np.sum of xs to the bit: numpy adds fewer than 8 numbers in order from 0 and more in
    8 interleaved partial sums (its pairwise summation, one block of up to 128)."""
    n = len(xs)
    if n < 8:
        r = 0.0
        for x in xs:
            r += x
        return r
    r0, r1, r2, r3, r4, r5, r6, r7 = xs[:8]
    i, m = 8, n - n % 8
    while i < m:
        r0 += xs[i]
        r1 += xs[i + 1]
        r2 += xs[i + 2]
        r3 += xs[i + 3]
        r4 += xs[i + 4]
        r5 += xs[i + 5]
        r6 += xs[i + 6]
        r7 += xs[i + 7]
        i += 8
    r = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    for x in xs[m:]:
        r += x
    return r


def _split(durs, jerks, i: int, k: int):
    """The phases with phase i split in k pieces of equal length and the same jerk (the last
    takes the rounding, so that the durations add up as before)."""
    t = durs[i]
    parts = [t / k] * (k - 1) + [t - (k - 1) * (t / k)]
    return durs[:i] + parts + durs[i + 1:], jerks[:i] + [jerks[i]] * k + jerks[i + 1:]


def _split_roomiest(durs, jerks, J):
    """The phase with the most room below the jerk limit (the longest of those) split in
    three."""
    lim = J * (1.0 - 1e-6)
    room = [abs(j) < lim for j in jerks]
    i = _argmax([t if r else -1.0 for t, r in zip(durs, room)]) if any(room) else _argmax(durs)
    return _split(durs, jerks, i, 3)


def _integrate(durs, jerks, pa, va, aa):
    """Pieces (P rows of 4 coefficients) integrated exactly from the start state, and the
    end state."""
    cfs = []
    p, v, a = pa, va, aa
    for t, j in zip(durs, jerks):
        cfs.append((p, v, a / 2.0, j / 6.0))
        p, v, a = p + t * (v + t * (a / 2.0 + t * j / 6.0)), v + t * (a + t * j / 2.0), a + t * j
    return cfs, (p, v, a)


_EPS8 = 8.0 * float(np.finfo(float).eps)


def _miss_size(miss, cfs, durs, jerks) -> float:
    """The end's miss in units of the rounding of the sums (beyond it when above 1): a few
    eps of the terms the pieces add up (|v| t, |a| t^2 / 2, |j| t^3 / 6 for the position, and
    so on) and of the largest state; the largest of the three components' ratios."""
    p = [abs(c[0]) for c in cfs]
    v = [abs(c[1]) for c in cfs]
    a = [abs(2.0 * c[2]) for c in cfs]
    j = [abs(x) for x in jerks]
    t = durs
    scale_a = max(a) + _sum([ji * ti for ji, ti in zip(j, t)])
    scale_v = max(v) + _sum([ai * ti + ji * ti * ti / 2.0 for ai, ji, ti in zip(a, j, t)])
    scale_p = max(p) + _sum([vi * ti + ai * ti * ti / 2.0 + ji * ti ** 3 / 6.0 for vi, ai, ji, ti in zip(v, a, j, t)])

    def ratio(m, scale):
        return abs(m) / (_EPS8 * scale) if scale > 0 else (0.0 if m == 0 else np.inf)

    return max(ratio(miss[0], scale_p), ratio(miss[1], scale_v), ratio(miss[2], scale_a))


def _jerk_change(durs, jerks, J, miss, a0=0.0, limit=True):
    """The change of the phases' jerks, of least weighted norm, that moves the end state by
    miss = (dp, dv, da) and pushes no phase past the jerk limit; None when the phases left
    below the limit cannot (with limit=False: the change ignoring the limit).

    A jerk change dj on phase i (duration t, r = T - s - t after it) moves the end
    acceleration by dj t, the velocity by dj t (t / 2 + r) and the position by
    dj t (t^2 / 6 + t r / 2 + r^2 / 2): three linear equations. Rows are scaled by T^-3,
    T^-2, T^-1 so that the system is dimensionless. The weight of a phase is its share of
    the duration (a long phase needs a smaller change for the same effect) times its room
    below the limit; a phase the solution pushes past the limit keeps its jerk and the rest
    are solved again (an active set)."""
    T = float(durs.sum())
    t = durs / T
    r = np.maximum(1.0 - np.cumsum(t), 0.0)
    M = np.vstack([t * (t * t / 6.0 + t * r / 2.0 + r * r / 2.0), t * (t / 2.0 + r), t])
    rhs = np.array([miss[0] / T ** 3, miss[1] / T ** 2, miss[2] / T])
    room = np.clip(1.0 - np.abs(jerks) / J, 0.0, 1.0) + 1e-3
    # the acceleration at each phase's ends (from a0): a change that moves a phase's end
    # acceleration by less than its resolution there is lost in the integration
    a_ends = a0 + np.concatenate([[0.0], np.cumsum(jerks * durs)])
    a_size = np.maximum(np.abs(a_ends[:-1]), np.abs(a_ends[1:]))
    free = np.ones(len(t), bool)
    while True:
        w = np.sqrt(t * room * free)
        y, _, rank, _ = np.linalg.lstsq(M * w, rhs, rcond=None)
        dj = y * w
        if rank < 3:
            return None
        if not limit:
            return dj
        after = np.abs(jerks + dj)
        over = free & (after > J) & (after > np.abs(jerks))
        # a change below the resolution of the phase's jerk (a phase at J = 5.6e7 changed by
        # 1e-16 relative) is rounded away: the miss would stay, so that phase is held too; so
        # is one whose effect on the acceleration is below the acceleration's resolution there
        # (a 2.9e-5 s coast between ramps to 2.4e9 under J = 6.8e14: its change of 1.7e-3
        # moved the acceleration by 5e-8, under one ulp, and the miss of an hour-long C2
        # connection stayed 1.5e-9 of the range, seed 3138)
        lost = free & (dj != 0.0) & ((np.abs(dj) < 64.0 * np.spacing(np.abs(jerks)))
                                     | (np.abs(dj) * durs < 64.0 * np.spacing(a_size)))
        if not (over | lost).any():
            return dj
        free &= ~(over | lost)


# ---- the stretches of a plan with these connections (section III.4) -------------------------

def pair_accelerations(pairs: PairSet):
    """Acceleration at the start and at the end of every kept pair, (n, N) each."""
    return poly.acceleration(pairs.cA, 0.0), poly.acceleration(pairs.cB, pairs.dB)


def _limits(x, n, N) -> list[list[float]]:
    """The connections' limits (n-1, N) as nested lists of Python floats: the scalar code of
    a connection runs several times slower on numpy scalars."""
    return np.broadcast_to(np.asarray(x, float), (n - 1, N)).tolist()


class _Ends:
    """The end states of every connection, (pa, va, aa, pb, vb, ab) of connection k of joint j."""

    def __init__(self, pairs: PairSet):
        a_start, a_end = pair_accelerations(pairs)
        self.pe, self.ve, self.ae = (np.asarray(x, float).tolist() for x in (pairs.p_end, pairs.v_end, a_end))
        self.ps, self.vs, self.as_ = (np.asarray(x, float).tolist() for x in (pairs.p_start, pairs.v_start, a_start))

    def __call__(self, k, j):
        return self.pe[k][j], self.ve[k][j], self.ae[k][j], self.ps[k + 1][j], self.vs[k + 1][j], self.as_[k + 1][j]


def _duration(T, ends, V, A, J) -> float:
    return duration(T, *ends, V, A, J)


def _tagged(f, k, j, *args, memo: dict | None = None):
    """f(*args), with the (connection, joint) recorded on a NoConnection; with ``memo``,
    computed once per arguments (the compensation's rounds after a change of pairs ask again
    for every connection whose ends did not change)."""
    key = None
    if memo is not None:
        key = (f, *args)
        got = memo.get(key)
        if got is not None:
            return got
    try:
        got = f(*args)
    except NoConnection as exc:
        exc.where = (k, j)
        raise
    if key is not None:
        memo[key] = got
    return got


def shortest_total(pairs: PairSet, vlim, alim, jlim, mode: str) -> float:
    """At most :func:`synchronise`'s total time, from the connections' minimum durations alone
    (no fixed-duration solve: blocked intervals ignored): half the cost, enough to rank
    candidate pairs."""
    n, N = pairs.dA.shape
    V, A, J = (_limits(x, n, N) for x in (vlim, alim, jlim))
    ends = _Ends(pairs)
    cmin = np.array([[_tagged(min_time, k, j, *ends(k, j), V[k][j], A[k][j], J[k][j]) for j in range(N)]
                     for k in range(n - 1)]).reshape(n - 1, N)
    if mode == "constrained":
        before, after = pairs.before_via(), pairs.after_via()
        return float(np.sum(np.max(after[:-1] + cmin + before[1:], axis=1)))
    return float(np.max(pairs.duration.sum(0) + cmin.sum(0)))


def synchronise(pairs: PairSet, vlim, alim, jlim, mode: str, memo: dict | None = None) -> Timing:
    """The timing of every stretch (III.4) in ``mode``; ``memo`` (a dict kept by the caller
    across calls for one set of limits) holds the connections' durations already found."""
    n, N = pairs.dA.shape
    V, A, J = (_limits(x, n, N) for x in (vlim, alim, jlim))
    ends = _Ends(pairs)
    before, after = pairs.before_via(), pairs.after_via()
    cmin = np.array([[_tagged(min_time, k, j, *ends(k, j), V[k][j], A[k][j], J[k][j], memo=memo) for j in range(N)]
                     for k in range(n - 1)]).reshape(n - 1, N)
    own = pairs.duration.sum(0) + cmin.sum(0)
    if mode == "constrained":
        conn = np.zeros((n - 1, N))
        S = np.zeros(n - 1)
        for k in range(n - 1):
            fixed = after[k] + before[k + 1]
            s = float(np.max(fixed + cmin[k]))
            for _ in range(10 * N + 10):
                moved = False
                for j in range(N):
                    want = s - fixed[j]
                    got = _tagged(_duration, k, j, want, ends(k, j), V[k][j], A[k][j], J[k][j], memo=memo)
                    if got > want * (1 + 1e-12) + 1e-12:
                        s = fixed[j] + got
                        moved = True
                if not moved:
                    break
            S[k] = s
            conn[k] = np.maximum(s - fixed, cmin[k])
        via = np.concatenate([[0.0], np.cumsum(S)])
        return Timing(conn, np.tile(via, (N, 1)), np.zeros(N), float(via[-1]), own)
    T = float(own.max())
    conn = cmin.copy()
    dwell = np.zeros(N)
    moving = ends_moving(pairs, ends.as_[-1])
    for j in range(N):
        extra = T - own[j]
        if extra <= 0:
            continue
        w = cmin[:, j] / cmin[:, j].sum() if cmin[:, j].sum() > 0 else np.full(n - 1, 1.0 / (n - 1))
        left = extra
        for k in np.argsort(-w):
            want = cmin[k, j] + min(left, w[k] * extra)
            got = _tagged(_duration, k, j, want, ends(k, j), V[k][j], A[k][j], J[k][j])
            if got - cmin[k, j] <= left * (1 + 1e-12):
                conn[k, j] = got
                left -= got - cmin[k, j]
        if moving[j] and left > 1e-9 * max(T, 1.0):  # it cannot wait at rest at the end: all on one connection
            for k in range(n - 2, -1, -1):
                want = conn[k, j] + left
                if _tagged(_duration, k, j, want, ends(k, j), V[k][j], A[k][j], J[k][j]) <= want * (1 + 1e-12):
                    conn[k, j] = want
                    left = 0.0
                    break
        dwell[j] = left if left > 1e-9 * max(T, 1.0) else 0.0
        if dwell[j] and moving[j]:
            raise no_dwell(j, n, left)
    seg = after[:-1] + conn + before[1:]
    via = np.concatenate([np.zeros((1, N)), np.cumsum(seg, axis=0)]).T
    return Timing(conn, via, dwell, T, own)


def build_connections(pairs: PairSet, timing: Timing, vlim, alim, jlim, memo: dict | None = None) -> ConnectionTable:
    """Every connection's profile at the durations of ``timing``; ``memo`` as in
    :func:`synchronise` (the profiles are not modified here, so they can be shared)."""
    n, N = pairs.dA.shape
    V, A, J = (_limits(x, n, N) for x in (vlim, alim, jlim))
    ends = _Ends(pairs)
    durs = np.zeros((n - 1, N, P_MAX))
    coeffs = np.zeros((n - 1, N, P_MAX, 4))
    count = np.zeros((n - 1, N), np.int64)
    for k in range(n - 1):
        for j in range(N):
            d, c, _ = _tagged(profile, k, j, timing.conn_durations[k, j], *ends(k, j), V[k][j], A[k][j], J[k][j],
                              memo=memo)
            m = len(d)
            durs[k, j, :m], coeffs[k, j, :m], count[k, j] = d, c, m
    return ConnectionTable(durs, coeffs, count, np.zeros((n - 1, N), bool))
