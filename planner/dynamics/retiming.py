"""A time-optimal retiming of a C1 plan's own path under every limit with its torque (method
"joint"'s candidate "retimed"; docs/ALGORITHM.md, "Dynamics (III.7)", "Retiming").

The plan's positions q(s), s in [0, T] its own time, are a path; a new timing s(t) with
sd = ds/dt, x = sd^2 and u = sdd gives

    qd = q' sd,   qdd = q'' x + q' u,   jerk = sd (q''' x + 3 q'' u),
    tau = a u + b x + c (+ damping q' sd, friction sign(q')),

with a = M(q) q', b = rnea(q, q', q'') - c and c = g(q) from Pinocchio. On a grid of the
path (every break of every joint, plus POINTS uniform points) u is constant on each interval,
so x is linear in s there (x_{i+1} = x_i + 2 d_i u_i) and s(t) is quadratic in t. Every limit
is imposed at both ends of every interval, the end one with x_{i+1}, so in (x_i, u_i) all of
them are linear (the jerk's sd and the damping's sd through a tangent of the square root,
below): each interval is a two-variable linear program. The controllable sets
K_i = [lo_i, hi_i] come from a backward pass, the fastest timing from a forward pass taking
the largest u_i that keeps x_{i+1} in K_{i+1} (the reachability analysis of TOPP-RA, Pham and
Pham 2018, here with both ends and the jerk). The limits are taken times (1 - margin) for what
lies between the grid points; the verifier judges the result.

Jerk: |sd (q''' x + 3 q'' u)| <= J is |q''' x + 3 q'' u| <= J / sqrt(x), and J / sqrt(x) is
convex in x, so above its tangent at any xh > 0: J / sqrt(x) >= J / sqrt(xh) (1.5 - x / (2 xh)).
The constraint with the tangent is linear and implies the true one for every x. Damping:
sqrt(x) <= (x + xh) / (2 sqrt(xh)) (the concave root below its tangent), so the damping's
torque is bounded by a linear term too. The tangent points xh start at 1 (the plan's own
timing, whose jerk keeps its limit) and are the last pass's x afterwards: every pass is
feasible under the true limits, and the passes stop when the duration stops falling.

The retimed trajectory is written back as cubic pieces on the grid's instants: on each
interval the cubic Hermite interpolant of the exact composition q(s(t)) (its positions and
velocities at both ends, so position and velocity are continuous), or, on an interval so
short that the Hermite formulas' rounding would dominate, the composition's own Taylor cubic
at the interval's start where its remainder is below a thousandth of the verifier's
tolerances. C1 only: u jumps between intervals, so the acceleration jumps at the grid points.
"""

from __future__ import annotations

import numpy as np

from .. import poly
from ..compiled import njit
from ..tolerances import excursion, position_tolerance
from ..trajectory import Trajectory

POINTS = 1000  # uniform grid points on the path, besides every break of every joint
MARGINS = (2e-3, 1e-2, 5e-2)  # the limits times (1 - margin), the next when the verifier refuses
PASSES = 4  # passes of the tangent points (the jerk's and the damping's)
# Intervals next to a moving start or end whose rows take the limits without the margin, the
# next when the sets come out empty: a C1 plan often reaches its moving state with two joints
# at their acceleration limits, and x = 1 there leaves the interval before it no room for a
# margin (found by the adversarial review: 29 of 36 moving cases had no retimed candidate).
WINDOWS = (1, 4, 16, 64)
X_CAP = 1e4  # sd^2 at most: the path at most 100 x faster than its own timing
X_FLOOR = 1e-6  # least tangent point
BISECTIONS = 200  # enough to reach adjacent floats on [0, X_CAP]
KIND = "retimed"


# ---------------------------------------------------------------------------------------------
# The two-variable programs: rows gx x + gu u <= h of one interval, and the next point's
# controllable set [lo1, hi1] through x_{i+1} = x + 2 d u.

@njit(cache=True)
def _u_range(gx, gu, h, x, lo1, hi1, d):
    """(least, largest) u at x (least > largest: none) under the rows with gu != 0 and the
    next point's set; the rows with gu == 0 are the caller's (:func:`_x_range`)."""
    lo = -np.inf
    hi = np.inf
    for r in range(h.shape[0]):
        g = gu[r]
        if g > 0.0:
            v = (h[r] - gx[r] * x) / g
            if v < hi:
                hi = v
        elif g < 0.0:
            v = (h[r] - gx[r] * x) / g
            if v > lo:
                lo = v
    v = (hi1 - x) / (2.0 * d)
    if v < hi:
        hi = v
    v = (lo1 - x) / (2.0 * d)
    if v > lo:
        lo = v
    return lo, hi


@njit(cache=True)
def _x_range(gx, gu, h, xcap):
    """The x interval of the rows with gu == 0 within [0, xcap] (least > largest: none)."""
    lo = 0.0
    hi = xcap
    for r in range(h.shape[0]):
        if gu[r] != 0.0:
            continue
        if gx[r] > 0.0:
            v = h[r] / gx[r]
            if v < hi:
                hi = v
        elif gx[r] < 0.0:
            v = h[r] / gx[r]
            if v > lo:
                lo = v
        elif h[r] < 0.0:
            return 1.0, -1.0
    return lo, hi


@njit(cache=True)
def _slack(gx, gu, h, x, lo1, hi1, d):
    lo, hi = _u_range(gx, gu, h, x, lo1, hi1, d)
    return hi - lo


@njit(cache=True)
def _extreme(gx, gu, h, lo1, hi1, d, xcap, top):
    """The largest (``top``) or least x of the interval's feasible set, or -1 when it is empty.
    The set is an interval (the projection of a convex polygon); the slack hi(x) - lo(x) of
    :func:`_u_range` is concave, so a golden-section search finds a feasible point when the ends
    are not, and a bisection the end, from the feasible side."""
    a, b = _x_range(gx, gu, h, xcap)
    if a > b:
        return -1.0
    sa = _slack(gx, gu, h, a, lo1, hi1, d)
    sb = _slack(gx, gu, h, b, lo1, hi1, d)
    if top and sb >= 0.0:
        return b
    if not top and sa >= 0.0:
        return a
    if top and sa >= 0.0:
        xf = a
    elif not top and sb >= 0.0:
        xf = b
    else:  # neither end: the concave slack's maximum, if it is >= 0
        r = 0.5 * (np.sqrt(5.0) - 1.0)
        p, q = a, b
        x1 = q - r * (q - p)
        x2 = p + r * (q - p)
        f1 = _slack(gx, gu, h, x1, lo1, hi1, d)
        f2 = _slack(gx, gu, h, x2, lo1, hi1, d)
        for _ in range(BISECTIONS):
            if f1 >= 0.0 or f2 >= 0.0 or q - p <= 0.0:
                break
            if f1 < f2:
                p, x1, f1 = x1, x2, f2
                x2 = p + r * (q - p)
                f2 = _slack(gx, gu, h, x2, lo1, hi1, d)
            else:
                q, x2, f2 = x2, x1, f1
                x1 = q - r * (q - p)
                f1 = _slack(gx, gu, h, x1, lo1, hi1, d)
        if f1 >= 0.0:
            xf = x1
        elif f2 >= 0.0:
            xf = x2
        else:
            return -1.0
    lo, hi = (xf, b) if top else (a, xf)  # feasible at xf, not at the other end
    for _ in range(BISECTIONS):
        m = 0.5 * (lo + hi)
        if m <= lo or m >= hi:
            break
        if (_slack(gx, gu, h, m, lo1, hi1, d) >= 0.0) == top:
            lo = m
        else:
            hi = m
    return lo if top else hi


@njit(cache=True)
def controllable_sets(GX, GU, H, d, lo_end, hi_end, xcap):
    """The backward pass: K_i = [lo_i, hi_i], the x_i from which the rest of the path can be
    followed within the rows of intervals i, i+1, ... (rows (n, R) each, d (n,)); K_n =
    [lo_end, hi_end]. Returns lo, hi (n+1,) and the first interval (from the end) whose set is
    empty, or -1."""
    n = d.shape[0]
    lo = np.zeros(n + 1)
    hi = np.zeros(n + 1)
    lo[n] = lo_end
    hi[n] = hi_end
    for i in range(n - 1, -1, -1):
        top = _extreme(GX[i], GU[i], H[i], lo[i + 1], hi[i + 1], d[i], xcap, True)
        if top < 0.0:
            return lo, hi, i
        bot = _extreme(GX[i], GU[i], H[i], lo[i + 1], hi[i + 1], d[i], xcap, False)
        hi[i] = top
        lo[i] = bot if bot <= top else top
    return lo, hi, -1


@njit(cache=True)
def fastest(GX, GU, H, d, lo, hi, x0):
    """The forward pass from x_0 = x0: on each interval the largest u that keeps the rows and
    x_{i+1} in K_{i+1}. Returns x (n+1,) and the number of intervals where the rows' u range
    came out empty by rounding (the largest u was taken)."""
    n = d.shape[0]
    x = np.zeros(n + 1)
    x[0] = x0
    empty = 0
    for i in range(n):
        a, b = _u_range(GX[i], GU[i], H[i], x[i], lo[i + 1], hi[i + 1], d[i])
        if b < a:
            empty += 1
        nxt = x[i] + 2.0 * d[i] * b
        if nxt > hi[i + 1]:
            nxt = hi[i + 1]
        if nxt < lo[i + 1]:
            nxt = lo[i + 1]
        x[i + 1] = nxt
    return x, empty


# ---------------------------------------------------------------------------------------------
# The path

def path_grid(traj: Trajectory, points: int = POINTS) -> np.ndarray:
    """Every break of every joint and ``points`` uniform points on [0, T], sorted, distinct."""
    T = traj.total_time
    s = np.unique(np.concatenate([np.asarray(b, float) for b in traj.breaks] + [np.linspace(0.0, T, points + 1)]))
    return s[(s >= 0.0) & (s <= T)]


def path_derivatives(traj: Trajectory, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """q, q', q'', q''' at the start and at the end of every interval of the grid s, each
    (4, n, N), from the piece holding the interval (one piece per joint: s has every break),
    so that a junction's two sides are both seen."""
    n, N = len(s) - 1, traj.n_joints
    mid = 0.5 * (s[:-1] + s[1:])
    start, end = np.zeros((4, n, N)), np.zeros((4, n, N))
    for j in range(N):
        b, c = np.asarray(traj.breaks[j], float), np.asarray(traj.coeffs[j], float)
        p = np.clip(np.searchsorted(b, mid, side="right") - 1, 0, len(c) - 1)
        for out, at in ((start, s[:-1]), (end, s[1:])):
            for k in range(4):
                out[k, :, j] = poly.derivative(c[p], at - b[p], k)
    return start, end


def torque_terms(dyn, D: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """a = M(q) q', b = rnea(q, q', q'') - g(q) and c = g(q) at the points of D (4, n, N),
    without the friction (its own terms, :meth:`Path.rows`)."""
    from .torque import friction_torques  # Pinocchio: only with the dynamics

    q, q1, q2 = D[0], D[1], D[2]
    z = np.zeros_like(q1)
    g = dyn.gravity(q)
    a = dyn.torques(q, z, q1) - g
    b = dyn.torques(q, q1, q2) - g
    if np.any(dyn.model.damping) or np.any(dyn.model.friction):
        b = b - friction_torques(dyn.model, q1)
    return a, b, g


class Path:
    """The path of a plan on its grid: one-sided derivatives and torque terms at both ends of
    every interval (computed once; every pass and margin reuses them)."""

    def __init__(self, traj: Trajectory, dyn, points: int = POINTS):
        self.traj = traj
        self.s = path_grid(traj, points)
        self.d = np.diff(self.s)
        self.start, self.end = path_derivatives(traj, self.s)
        self.tau_start, self.tau_end = torque_terms(dyn, self.start), torque_terms(dyn, self.end)
        self.damping = np.asarray(dyn.model.damping, float)
        self.friction = np.asarray(dyn.model.friction, float)
        s1, e1 = np.sign(self.start[1]), np.sign(self.end[1])
        self.coulomb_sign = np.where((s1 == e1) & (s1 != 0.0), s1, 0.0)  # one sign on the interval, else none

    def rows(self, V, A, J, L, xh_start, xh_end):
        """The rows gx x_i + gu u_i <= h of every interval, (n, R) each, with the limits given
        per interval, (n, N) (the margin applied), and the tangent points at both ends."""
        n, N = self.d.shape[0], self.start.shape[2]
        GX, GU, H = [], [], []
        for D, (a, b, c), xh, end in ((self.start, self.tau_start, xh_start, False),
                                      (self.end, self.tau_end, xh_end, True)):
            q1, q2, q3 = D[1], D[2], D[3]
            ex = np.ones((n, 1))  # x at this end = ex x_i + eu u_i
            eu = (2.0 * self.d)[:, None] if end else np.zeros((n, 1))
            root = np.sqrt(np.maximum(xh, X_FLOOR))[:, None]
            xh2 = root * root
            fric_c = self.friction * self.coulomb_sign  # Coulomb of a known sign, with gravity
            fric_w = self.friction * (self.coulomb_sign == 0.0)  # of either sign: off both sides
            visc = self.damping * np.abs(q1) / (2.0 * root)  # damping q' sd <= visc (x + xh)
            for sg in (1.0, -1.0):
                # acceleration: sg (q'' x + q' u) <= A
                GX.append(sg * q2 * ex)
                GU.append(sg * (q2 * eu + q1))
                H.append(np.broadcast_to(A, (n, N)))
                # torque: sg (b x + a u + c) + visc (x + xh) + worst Coulomb <= L
                GX.append(sg * b * ex + visc * ex)
                GU.append(sg * (b * eu + a) + visc * eu)
                H.append(L - sg * (c + fric_c) - visc * xh2 - fric_w)
                # jerk through the tangent at xh: sg (q''' x + 3 q'' u) <= J / root (1.5 - x / (2 xh))
                slope = J / (2.0 * root * xh2)
                GX.append(sg * q3 * ex + slope * ex)
                GU.append(sg * (q3 * eu + 3.0 * q2) + slope * eu)
                H.append(np.broadcast_to(1.5 * J / root, (n, N)))
            # velocity: x <= (V / |q'|)^2, the tightest joint
            with np.errstate(divide="ignore"):
                cap = np.min(np.where(q1 != 0.0, (V / np.abs(q1)) ** 2, np.inf), axis=1)
            cap = np.minimum(cap, X_CAP)
            GX.append(ex)
            GU.append(eu)
            H.append(cap[:, None])
            GX.append(-ex)  # x >= 0 at this end
            GU.append(-eu)
            H.append(np.zeros((n, 1)))
        f = np.ascontiguousarray
        return (f(np.concatenate([np.broadcast_to(g, (n, g.shape[1])) for g in GX], axis=1)),
                f(np.concatenate([np.broadcast_to(g, (n, g.shape[1])) for g in GU], axis=1)),
                f(np.concatenate([np.broadcast_to(g, (n, g.shape[1])) for g in H], axis=1)))


def timing(path: Path, limits, margin: float, moving_start: bool, moving_end: bool, allowance: float = 0.0,
           window: int = 1, passes: int = PASSES):
    """The fastest x on the grid under ``limits`` (V, A, J, L) times (1 - margin), or None
    when a set comes out empty; the tangent points pass by pass. A moving start or end keeps
    the plan's own state there (sd = 1): where that state is at a limit, the rows of the
    ``window`` intervals next to it take the limits themselves (times 1 + ``allowance``,
    within the verifier's rounding allowance), not the margin."""
    n = path.d.shape[0]
    xh = np.ones(n + 1)
    best, best_T = None, np.inf
    near = np.zeros((n, 1), bool)  # the intervals whose rows take the limits themselves
    if moving_start:
        near[:window] = True
    if moving_end:
        near[max(n - window, 0):] = True
    # per interval (n, N): the limits times (1 - margin), or near a moving state themselves
    per = [np.where(near, x * (1.0 + allowance), x * (1.0 - margin)) for x in (np.asarray(y, float) for y in limits)]
    for _ in range(passes):
        GX, GU, H = path.rows(*per, xh[:-1], xh[1:])
        if not (np.isfinite(GX).all() and np.isfinite(GU).all() and np.isfinite(H).all()):
            return best
        lo_end, hi_end = (1.0, 1.0) if moving_end else (0.0, X_CAP)
        lo, hi, failed = controllable_sets(GX, GU, H, path.d, lo_end, hi_end, X_CAP)
        if failed >= 0:
            return best
        if moving_start:
            if not (lo[0] <= 1.0 <= hi[0] * (1.0 + 1e-12)):
                return best
            x0 = 1.0
        else:
            x0 = hi[0]
        x, _ = fastest(GX, GU, H, path.d, lo, hi, x0)
        if moving_end:
            x[-1] = 1.0
        T = _duration(path, x)
        if not best_T * (1.0 - 1e-9) > T:
            break
        best, best_T = x, T
        xh = x
    return best


def _intervals(path: Path, x: np.ndarray):
    """Each interval's duration (0 where no joint moves: the retiming drops it) and whether it
    is kept."""
    sd = np.sqrt(np.maximum(x, 0.0))
    D0, D1 = path.start, path.end
    still = ~(np.any(D0[1:] != 0.0, axis=(0, 2)) | np.any(D1[1:] != 0.0, axis=(0, 2)))
    with np.errstate(divide="ignore", invalid="ignore"):
        dt = 2.0 * path.d / (sd[:-1] + sd[1:])
    dt = np.where(still, 0.0, dt)
    return dt, ~still, sd


def _duration(path: Path, x: np.ndarray) -> float:
    dt, _, _ = _intervals(path, x)
    return float(dt.sum()) if np.all(np.isfinite(dt)) else np.inf


def trajectory(path: Path, x: np.ndarray, pos_tol: np.ndarray, vel_tol: np.ndarray) -> Trajectory | None:
    """The retimed plan as cubic pieces (the module's docstring), or None if a duration is not
    finite and positive."""
    dt, kept, sd = _intervals(path, x)
    if not (np.all(np.isfinite(dt)) and np.all(dt[kept] > 0.0)):
        return None
    D0, D1 = path.start, path.end
    p0, p1 = D0[0][kept], D1[0][kept]
    q1, q2, q3 = D0[1][kept], D0[2][kept], D0[3][kept]
    s0, s1 = sd[:-1][kept][:, None], sd[1:][kept][:, None]
    u = ((x[1:] - x[:-1]) / (2.0 * path.d))[kept][:, None]
    x0 = x[:-1][kept][:, None]
    h = dt[kept][:, None]
    v0, v1 = q1 * s0, D1[1][kept] * s1
    # the composition q(s_i + w(tau)), w = sd tau + u tau^2 / 2, of the cubic in w: degree 6
    w1, w2 = s0, 0.5 * u
    e4 = 0.5 * q2 * w2 ** 2 + 0.5 * q3 * w1 ** 2 * w2
    e5 = 0.5 * q3 * w1 * w2 ** 2
    e6 = q3 / 6.0 * w2 ** 3
    perr = np.abs(h ** 4 * (e4 + h * (e5 + h * e6)))
    verr = np.abs(h ** 3 * (4.0 * e4 + h * (5.0 * e5 + 6.0 * h * e6)))
    taylor = (perr <= 1e-3 * pos_tol) & (verr <= 1e-3 * vel_tol)
    with np.errstate(divide="ignore", invalid="ignore"):
        hermite = (p0, v0, (3.0 * (p1 - p0) / h - 2.0 * v0 - v1) / h, (2.0 * (p0 - p1) / h + v0 + v1) / (h * h))
    own = (p0, v0, 0.5 * (q2 * x0 + q1 * u), s0 * (q3 * x0 + 3.0 * q2 * u) / 6.0)
    c = np.stack([np.where(taylor, t_, h_) for t_, h_ in zip(own, hermite)], axis=2)  # (m, N, 4)
    if not np.all(np.isfinite(c)):
        return None
    t = np.concatenate([[0.0], np.cumsum(dt)])
    tk = np.concatenate([[0.0], np.cumsum(dt[kept])])
    if not np.all(np.diff(tk) > 0.0):  # an interval shorter than an ulp of its instant: none is
        return None
    N = c.shape[1]
    # via instants: each is a break, so a grid point; its new instant is that point's
    via = np.asarray(path.traj.via_times, float)
    idx = np.clip(np.searchsorted(path.s, via), 0, len(path.s) - 1)
    left = np.clip(idx - 1, 0, len(path.s) - 1)
    idx = np.where(np.abs(path.s[left] - via) < np.abs(path.s[idx] - via), left, idx)
    breaks = [tk.copy() for _ in range(N)]
    coeffs = [np.ascontiguousarray(c[:, j, :]) for j in range(N)]
    kinds = [[KIND] * len(h) for _ in range(N)]
    return Trajectory(breaks, coeffs, kinds, t[idx], list(path.traj.joint_names))


def retimed(traj: Trajectory, problem, dyn, valid, verifier, points: int = POINTS):
    """The plan ``traj``'s path retimed (the module's docstring) under ``problem``'s limits,
    the first margin of MARGINS whose plan ``valid`` (the verifier) passes, or None.
    ``verifier`` = (limit_rtol, jump_rtol): the verifier's relative allowance on a limit and
    on a velocity jump (planner.checks.verify), which the pieces keep a thousandth of.
    Returns (trajectory, margin)."""
    lim = problem.limits
    V, A, J = (np.asarray(x, float) for x in (lim.velocity, lim.acceleration, lim.jerk))
    L = np.asarray(lim.torque, float)
    path = Path(traj, dyn, points)
    if path.d.size == 0:
        return None
    moving_start, moving_end = (v is not None and bool(np.any(np.asarray(v, float) != 0.0))
                                for v in (problem.start_velocity, problem.end_velocity))
    limit_rtol, jump_rtol = verifier
    pos_tol = position_tolerance(problem.via_points, excursion(problem))
    vel_tol = jump_rtol * V
    windows = WINDOWS if moving_start or moving_end else WINDOWS[:1]
    for m in MARGINS:
        for w in windows:  # the fewest intervals next to a moving state without the margin
            x = timing(path, (V, A, J, L), m, moving_start, moving_end, 0.1 * limit_rtol, w)
            if x is not None:
                break
        if x is None:
            continue
        out = trajectory(path, x, pos_tol, vel_tol)
        if out is not None and valid(out):
            return out, m
    return None
