"""Generators of stress problems for tests/planner/test_stress.py: the edges real programs reach.

A :class:`Case` is one planning problem in radians and seconds (via-points, per-joint
limits, position bounds, mode, continuity, refine, search) that can be written as the
request of ``POST /plan`` in rad or in deg (:meth:`Case.request`) or built as a
:class:`planner.problem.Problem` (:meth:`Case.problem`). Every generated problem is
feasible (no torque limits, no dynamics, via-points within the bounds: stopping at every
via-point is a valid trajectory), so the planner owes a verified plan; the one exception is
a program whose rows are all equal (:attr:`Case.no_motion`), an invalid problem.

Two kinds of generator, both reproducible:

- :func:`generate` (seeded numpy): ``generate(seed, size)`` is always the same problem.
  Kinds (``KINDS``): long random walks clipped at the bounds, a joint that moves once and
  then holds still, limits spread over 12 decades, stretches of hours, tiny moves next to
  large ones, the PUMA 600 at its ranges, joints far from zero next to one in a tight
  range; each with joints that never move and repeated rows now and then. ``size`` caps
  the number of via-points: C1 up to 1000 and C2 up to 40 in the full run (C2 up to 200
  in ``LONG_C2``: such a program takes a minute or more to plan), tiny/large moves 300.
- :func:`cases` (a hypothesis strategy): the same ingredients drawn per joint, so that
  hypothesis can shrink a failure to few rows and joints.

``FOUND`` holds the problems these generators found, minimised (rows and joints removed
while the failure stayed), each with what went wrong; :func:`found_case` makes a Case of one.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace

import numpy as np
from hypothesis import strategies as st

from planner.problem import Limits, Problem, SearchOptions
from planner.robots import PUMA600, puma_dh

DEG = 180.0 / math.pi
HUGE = 1e9  # stands for an infinite position bound in a request (the schema wants finite numbers)

# Table 2 of the report (deg/s, deg/s^2, deg/s^3), in rad.
PUMA_V = np.deg2rad(puma_dh.TABLE2_VELOCITY_DEG)
PUMA_A = np.deg2rad(puma_dh.TABLE2_ACCELERATION_DEG)
PUMA_J = np.deg2rad(puma_dh.TABLE2_JERK_DEG)


@dataclass
class Case:
    kind: str
    via: np.ndarray  # (n, N), rad
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    lower: np.ndarray  # rad, -inf allowed
    upper: np.ndarray
    mode: str = "constrained"
    continuity: str = "C1"
    refine: bool = False
    search: bool = True
    robot_ranges: bool = False  # the request leaves limits.position out (the PUMA 600's ranges apply)
    seed: int | None = None
    notes: list[str] = field(default_factory=list)
    may_refuse: bool = False  # an InvalidProblem naming via_points is an answer too (moves below meaning)

    @property
    def n(self) -> int:
        return self.via.shape[0]

    @property
    def N(self) -> int:
        return self.via.shape[1]

    @property
    def no_motion(self) -> bool:
        return bool((self.via == self.via[0]).all())

    @property
    def robot(self) -> str | None:
        """The request's robot: the PUMA 600 for 6 joints, else none (a kinematic plan of any size)."""
        return "puma600" if self.N == 6 else None

    @property
    def via_path(self) -> str:
        """How the problem is planned in rad: 'schema' (PlanRequest + plan_request) for 6
        joints, 'direct' (plan(Problem)) for the others; in deg always through the schema."""
        return "schema" if self.N == 6 else "direct"

    def request(self, units: str = "rad") -> dict:
        """The body of ``POST /plan``: no dynamics, no samples; in deg every angle quantity
        is multiplied by 180/pi; ``search.theta_div`` left at its default (10 deg) either way.
        Infinite bounds are sent as +-1e9 rad (the schema wants finite numbers), or left out
        without a robot when all are infinite."""
        f = DEG if units == "deg" else 1.0
        lim = {"velocity": (self.velocity * f).tolist(), "acceleration": (self.acceleration * f).tolist(),
               "jerk": (self.jerk * f).tolist()}
        if not (self.robot_ranges or (self.robot is None and self.unbounded)):
            lim["position"] = {"lower": (np.maximum(self.lower, -HUGE) * f).tolist(),
                               "upper": (np.minimum(self.upper, HUGE) * f).tolist()}
        # a request may tighten a robot's bounds, never widen them: bounds of its own go without a robot
        robot = self.robot if self.robot_ranges or "position" not in lim else None
        return {"robot": robot, "units": units, "via_points": (self.via * f).tolist(), "limits": lim,
                "mode": self.mode, "continuity": self.continuity, "refine": self.refine,
                "search": {"enabled": self.search}, "dynamics": False, "sample_rate": 0}

    @property
    def unbounded(self) -> bool:
        return bool(np.isinf(self.lower).all() and np.isinf(self.upper).all())

    def bounds(self, huge: bool | None = None):
        """The position bounds as planned: infinite ones as +-1e9 (as the request sends them),
        unless every bound is infinite (the request then leaves them out, or ``huge`` is False)."""
        if huge is None:
            huge = not self.unbounded
        if not huge:
            return self.lower.copy(), self.upper.copy()
        return np.maximum(self.lower, -HUGE), np.minimum(self.upper, HUGE)

    def problem(self, huge: bool | None = None) -> Problem:
        """The Problem of the direct path, with the bounds of :meth:`bounds`."""
        lower, upper = self.bounds(huge)
        lim = Limits(velocity=self.velocity.copy(), acceleration=self.acceleration.copy(), jerk=self.jerk.copy(),
                     lower=lower, upper=upper)
        return Problem(via_points=self.via.copy(), limits=lim, mode=self.mode, continuity=self.continuity,
                       search=SearchOptions(enabled=self.search), refine=self.refine)

    def repro(self) -> str:
        """A reproducer: the request JSON in rad (infinite bounds as +-1e9, as sent)."""
        return json.dumps(self.request())

    def label(self) -> str:
        return (f"{self.kind} seed={self.seed} n={self.n} N={self.N} {self.mode} {self.continuity}"
                f"{' refine' if self.refine else ''}{'' if self.search else ' no-search'} {self.via_path}")

    def with_(self, **kw) -> Case:
        return replace(self, **kw)


# ---- numpy generators -------------------------------------------------------------------


@dataclass(frozen=True)
class Size:
    """Caps of a run: via-points in C1 and in C2, and the largest problem refined."""

    n_c1: int = 1000
    n_c2: int = 40
    refine_n: int = 8
    refine_N: int = 6


FAST = Size(n_c1=40, n_c2=10, refine_n=4, refine_N=2)
FULL = Size()
LONG_C2 = Size(n_c1=1000, n_c2=200)


def _loguniform(rng, lo, hi, size=None):
    return 10.0 ** rng.uniform(math.log10(lo), math.log10(hi), size)


def _n(rng, n_max: int) -> int:
    """Log-uniform in [2, n_max]: mostly short programs, some as long as n_max."""
    return int(min(n_max, max(2, round(_loguniform(rng, 2, n_max + 0.499)))))


def _bounds(rng, N: int, kind: str):
    """Position bounds: infinite, wide, tight around the motion, or the PUMA 600's ranges."""
    choice = rng.integers(3) if kind not in ("hours", "tiny_large") else 0
    if choice == 0:
        return np.full(N, -np.inf), np.full(N, np.inf)
    if choice == 1 and N == 6:
        return PUMA600.lower.copy(), PUMA600.upper.copy()
    lower = rng.uniform(-4.0, -0.1, N)
    return lower, lower + _loguniform(rng, 0.2, 10.0, N)


def _walk(rng, n: int, N: int, step, lower, upper, start=None):
    """Random walks (np.cumsum of normal steps), clipped at the bounds (via-points land on them)."""
    if start is None:
        lo, hi = np.maximum(lower, -1.0), np.minimum(upper, 1.0)
        start = np.where(lo < hi, rng.uniform(0, 1, N) * (hi - lo) + lo, np.clip(0.0, lower, upper))
    steps = rng.normal(0.0, 1.0, (n, N)) * step
    steps[0] = 0.0
    return np.clip(start + np.cumsum(steps, axis=0), lower, upper)


def _edges(rng, via: np.ndarray, notes: list[str]) -> np.ndarray:
    """Now and then: a joint that never moves, repeated rows."""
    n, N = via.shape
    if N > 1 and rng.random() < 0.3:
        j = int(rng.integers(N))
        via[:, j] = via[0, j]
        notes.append(f"joint {j} never moves")
    if n > 2 and rng.random() < 0.3:
        rows = rng.choice(np.arange(1, n), size=max(1, n // 10), replace=False)
        for i in np.sort(rows):
            via[i] = via[i - 1]
        notes.append(f"{len(rows)} repeated rows")
    return via


def _moderate_limits(rng, N):
    return _loguniform(rng, 0.1, 10.0, N), _loguniform(rng, 0.1, 10.0, N), _loguniform(rng, 0.1, 10.0, N)


def _gen_walk(rng, n, N, notes):
    lower, upper = _bounds(rng, N, "walk")
    step = _loguniform(rng, 1e-3, 1.0, N)
    V, A, J = _moderate_limits(rng, N)
    return _walk(rng, n, N, step, lower, upper), V, A, J, lower, upper


def _gen_hold(rng, n, N, notes):
    """Joint 0 moves once (between via-points i and i+1, often 1 and 2) by 1e-9 .. 0.1 rad, then holds still."""
    lower, upper = _bounds(rng, N, "hold")
    step = _loguniform(rng, 1e-3, 0.5, N)
    V, A, J = _moderate_limits(rng, N)
    via = _walk(rng, n, N, step, lower, upper)
    i = 1 if (rng.random() < 0.5 or n < 3) else int(rng.integers(n - 1))
    i = min(i, n - 2)
    move = _loguniform(rng, 1e-9, 0.1) * rng.choice([-1.0, 1.0])
    x0 = float(np.clip(via[0, 0], lower[0], upper[0]))
    x1 = x0 + move if lower[0] <= x0 + move <= upper[0] else x0 - move
    via[: i + 1, 0] = x0
    via[i + 1:, 0] = x1
    notes.append(f"joint 0 moves {x1 - x0:.3g} between via {i} and {i + 1}")
    return via, V, A, J, lower, upper


def _gen_decades(rng, n, N, notes):
    """V, A, J each log-uniform in [1e-6, 1e6], independently per joint."""
    lower, upper = _bounds(rng, N, "decades")
    V, A, J = (_loguniform(rng, 1e-6, 1e6, N) for _ in range(3))
    step = _loguniform(rng, 1e-3, 1.0, N)
    return _walk(rng, n, N, step, lower, upper), V, A, J, lower, upper


def _gen_hours(rng, n, N, notes):
    """Tiny velocity limits against large moves: stretches of hours (C2's Ruckig caps a profile near 7600 s)."""
    lower, upper = _bounds(rng, N, "hours")
    V = _loguniform(rng, 1e-4, 1e-2, N)
    A = _loguniform(rng, 1e-3, 1e1, N)
    J = _loguniform(rng, 1e-3, 1e1, N)
    step = _loguniform(rng, 1.0, 30.0, N)
    return _walk(rng, n, N, step, lower, upper), V, A, J, lower, upper


def _gen_tiny_large(rng, n, N, notes):
    """Moves of 1e-9 .. 1e-6 next to moves of 1 .. 1e3 in the same program (and joint)."""
    lower, upper = _bounds(rng, N, "tiny_large")
    V, A, J = _moderate_limits(rng, N)
    tiny = rng.random((n, N)) < 0.5
    mag = np.where(tiny, _loguniform(rng, 1e-9, 1e-6, (n, N)), _loguniform(rng, 1.0, 1e3, (n, N)))
    steps = mag * rng.choice([-1.0, 1.0], (n, N))
    steps[0] = 0.0
    via = np.clip(np.cumsum(steps, axis=0), lower, upper)
    return via, V, A, J, lower, upper


def _gen_puma(rng, n, N, notes):
    """The PUMA 600 (6 joints) at its ranges, Table 2 limits times one random factor per quantity."""
    lower, upper = PUMA600.lower.copy(), PUMA600.upper.copy()
    V = PUMA_V * _loguniform(rng, 0.1, 10.0)
    A = PUMA_A * _loguniform(rng, 0.1, 10.0)
    J = PUMA_J * _loguniform(rng, 0.1, 10.0)
    step = np.full(6, _loguniform(rng, 0.01, 1.0))
    return _walk(rng, n, 6, step, lower, upper), V, A, J, lower, upper


def _gen_offset(rng, n, N, notes):
    """Joints far from zero (continuous joints that turned many times: 1e2 .. 1e6 rad, no
    bounds) moving ordinary amounts, and a joint in a tight range (1e-6 .. 1e-3 wide) whose
    walk keeps hitting both of its bounds."""
    V, A, J = _moderate_limits(rng, N)
    lower, upper = np.full(N, -np.inf), np.full(N, np.inf)
    start = _loguniform(rng, 1e2, 1e6, N) * rng.choice([-1.0, 1.0], N)
    step = _loguniform(rng, 1e-3, 1.0, N)
    tight = int(rng.integers(N)) if rng.random() < 0.6 else None
    if tight is not None:
        width = _loguniform(rng, 1e-6, 1e-3)
        lower[tight] = rng.uniform(-3.0, 3.0)
        upper[tight] = lower[tight] + width
        start[tight] = lower[tight] + rng.uniform(0, 1) * width
        step[tight] = width * _loguniform(rng, 0.1, 3.0)
        notes.append(f"joint {tight} in a range {width:.3g} wide")
    return _walk(rng, n, N, step, lower, upper, start=start), V, A, J, lower, upper


GENERATORS = {"walk": _gen_walk, "hold": _gen_hold, "decades": _gen_decades, "hours": _gen_hours,
              "tiny_large": _gen_tiny_large, "puma": _gen_puma, "offset": _gen_offset}
KINDS = tuple(GENERATORS)
N_CHOICES = (1, 2, 3, 6, 6, 6, 6, 7)  # half of the problems on the schema path (6 joints)


def generate(seed: int, size: Size = FULL, kind: str | None = None, continuity: str | None = None,
             mode: str | None = None, n: int | None = None) -> Case:
    """The problem of ``seed`` (the kind cycles with the seed unless given; n is drawn
    log-uniform in [2, the size's cap] unless given)."""
    rng = np.random.default_rng([seed, 20240521])
    kind = kind or KINDS[seed % len(KINDS)]
    continuity = continuity or ("C2" if rng.random() < 0.3 else "C1")
    mode = mode or str(rng.choice(["constrained", "unconstrained"]))
    N = 6 if kind == "puma" else int(rng.choice(N_CHOICES))
    n_max = size.n_c2 if continuity == "C2" else size.n_c1
    if kind == "tiny_large":  # a long program of these costs a minute: a few hundred via-points suffice
        n_max = min(n_max, 300)
    n_drawn = _n(rng, n_max)
    n = n_drawn if n is None else n
    notes: list[str] = []
    via, V, A, J, lower, upper = GENERATORS[kind](rng, n, N, notes)
    if kind != "hold" or rng.random() < 0.5:
        via = _edges(rng, via, notes)
    refine = bool(n <= size.refine_n and size.refine_N >= N and rng.random() < 0.4)
    search = bool(rng.random() < 0.85)
    robot_ranges = bool(N == 6 and np.array_equal(lower, PUMA600.lower) and np.array_equal(upper, PUMA600.upper)
                        and rng.random() < 0.7)
    return Case(kind, via, V, A, J, lower, upper, mode, continuity, refine, search, robot_ranges=robot_ranges,
                seed=seed, notes=notes)


def hold_still_case(n: int = 180, mode: str = "constrained", continuity: str = "C1") -> Case:
    """Two joints, joint 0 moves 0.01 rad between via-points 1 and 2 and then holds still,
    joint 1 a random walk; infinite position bounds."""
    via = np.zeros((n, 2))
    via[2:, 0] = 0.01
    via[:, 1] = np.cumsum(np.random.default_rng(0).normal(0, 0.12, n))
    return Case("hold", via, np.array([1.6, 2.2]), np.array([0.7, 1.5]), np.array([1.0, 1.3]),
                np.full(2, -np.inf), np.full(2, np.inf), mode, continuity)


# ---- problems found by this suite, minimised (rows and joints removed while it still failed) -----

FOUND = {
    # C2: the same problem in rad and in deg planned 448.061 s and 447.588 s (a pair choice
    # flipped by the last bit of the input; no tie: 0.47 s apart).
    "c2_rounding_flip": {
        "via_points": [
            [62.613765309402666, -493.4580846374599],
            [62.61376529126432, -1164.5883356239378],
            [32.51690395026549, -1164.5883356077366],
        ],
        "velocity": [0.3244755785854097, 1.9072120182524919],
        "acceleration": [0.5632902694401098, 5.947789641454478],
        "jerk": [0.17907588217994005, 4.27124764502218],
        "mode": "constrained", "continuity": "C2",
    },
    # C1: a connection ended 5.8e-10 rad (7.3e-9 x the joint's range) off the next pair's start.
    "c1_connection_miss": {
        "via_points": [
            [0.5116067013113657, 0.5131612739725748, -1.2779172086488082],
            [0.4841735097341182, 0.5128814516249318, -1.2874268615020938],
            [0.45168752293222714, 0.4793610591841333, -1.2899070417555327],
            [0.4187319694939335, 0.5114441356465239, -1.2922650233161204],
            [0.43976539582800367, 0.4977246598465459, -1.3018085941168465],
            [0.4499506967819946, 0.4941239352060318, -1.2859328673677834],
            [0.44921333424548987, 0.4984268749903495, -1.2853267659083512],
            [0.44932241684926644, 0.4736078532663479, -1.2878672517691838],
            [0.48758815234306757, 0.454843860964636, -1.2929454528794713],
            [0.5022491939796122, 0.4648855974404591, -1.2946003548017186],
            [0.5375888449486745, 0.4603620764616629, -1.2860605312752],
            [0.5297428593684577, 0.47166346217794597, -1.2838016024633685],
            [0.5482802500688149, 0.4935136876526759, -1.280224322323333],
            [0.5094002263376509, 0.4595576594277383, -1.2788033909244299],
            [0.4983694541781144, 0.43687795802820417, -1.2584371351626622],
            [0.5135415551506393, 0.4461120801954878, -1.2578058131800138],
            [0.4995720687631086, 0.45344933275465205, -1.264040507388345],
            [0.5895203207995963, 0.4429992930125071, -1.242732259503136],
            [0.6241601228342378, 0.43665922925079237, -1.2326154752131124],
            [0.6410927695521436, 0.4347803328302393, -1.2225605715671306],
            [0.6321766287890948, 0.4157891139556106, -1.2301872069752018],
            [0.6076994342655414, 0.42028039124813843, -1.2310653992791147],
        ],
        "velocity": [0.017684794884064776, 0.09737137982719077, 102218.3893735454],
        "acceleration": [55197.57459278292, 0.007552153633284663, 0.0002305337604038374],
        "jerk": [0.0008362393649759037, 8.92937325226682e-06, 2292.3815390609952],
        "position": {"lower": [-2.792526803190927, -0.7853981633974483, -4.642575810304916],
                     "upper": [2.792526803190927, 3.9269908169872414, 4.642575810304916]},
        "mode": "constrained", "continuity": "C1",
    },
    # C1: a joint resting on its upper bound (range 2.95e-6) left it by 1.3e-14 rad (60 ulps).
    "c1_bound_resting_joint": {
        "via_points": [
            [-1.045735756681145, -0.985454001404568],
            [-1.045735756681145, -0.9868136768907607],
            [-1.045735756681145, -0.9893650576925014],
            [-1.0457387025324303, -0.9927047451555248],
        ],
        "velocity": [1.0737178594289771, 6.891789085399084],
        "acceleration": [0.30488893519549404, 1.434517564404623],
        "jerk": [0.13468173362161978, 0.2560250835948969],
        "position": {"lower": [-1.8016563043498657, -1.3241812400854016],
                     "upper": [-1.045735756681145, -0.18097985058831179]},
        "mode": "unconstrained", "continuity": "C1", "search": False,
    },
    # A reversal of 4.2e-9 rad inside a joint's range of 918 rad (below the planner's input
    # grid) was erased: the plan, verified, came out 0.5 % below the v+a lower bound.
    "tiny_reversal_in_a_large_range": {
        "via_points": [[42.804102746995824], [45.03034256530043], [45.03034256111352], [67.14810153335532],
                       [-851.2023555799892]],
        "velocity": [2.8851957354230704], "acceleration": [1.2113140793297477], "jerk": [0.7617714061887191],
        "mode": "unconstrained", "continuity": "C1",
    },
    # C1: a joint near -956943 rad went 1.6e-9 over its velocity limit (the same moves near 0 do not).
    "c1_far_from_zero": {
        "via_points": [[-956942.8861459999], [-956943.1373963465], [-956943.203905035]],
        "velocity": [0.10040378231391578], "acceleration": [0.7330111160127455], "jerk": [1.2742481028922878],
        "mode": "constrained", "continuity": "C1",
    },
    # Without position bounds 0.4605 s, with bounds of +-1e9 rad (never near) 0.5911 s.
    "bounds_far_away_change_the_plan": {
        "via_points": [[0.0, 0.0, 0.0], [-0.000579958432354033, -0.0009176202383969212, -0.00805807149527027],
                       [0.0009455468971282244, -0.0021279551947372966, -0.010486437503914203]],
        "velocity": [7.873216160110191, 0.15365271519487955, 4.9940719515293495],
        "acceleration": [3.613633084296662, 0.42217474969699653, 0.221316761469264],
        "jerk": [0.5793645757393238, 1.4802156764528265, 0.7505660094780796],
        "mode": "constrained", "continuity": "C1",
    },
    # Search off, one joint near 221714 rad: 2.60136361 s, the same via-points shifted by an
    # exact -221714 (bit-identical moves) 2.60136366 s. Checked with the shift (shift=True).
    "c1_time_depends_on_where_the_joint_sits": {
        "via_points": [[221714.03357783923], [221714.03720328558], [221714.03846119804], [221714.0537192339],
                       [221714.05467887185], [221714.06162986837], [221714.06392977852], [221714.1327648561],
                       [221714.15862873555]],
        "velocity": [2.997532771050403], "acceleration": [6.180177915466016], "jerk": [5.33655306232698],
        "mode": "unconstrained", "continuity": "C1", "search": False, "shift": True,
    },
    # C1, search off, a joint with A / V = 5.4e6 holding still on its bound after one move
    # (A T / V ~ 9e9): a velocity jump of 5.2e-7 V at t = 1620 s.
    "c1_stiff_joint_velocity_jump": {
        "via_points": [[-1.1027128883559738, -2.0632113905077], [-1.1558565884369156, -2.0294051881561064],
                       [-1.2431260106482833, -2.0294051881561064], [-1.5275355419737404, -2.0294051881561064],
                       [-1.3596634585727583, -2.0294051881561064], [-1.301376675714817, -2.0294051881561064]],
        "velocity": [0.0006024450513909607, 2.8856761759733542e-05],
        "acceleration": [0.0013167382333775055, 155.15262315336386], "jerk": [281609.0165673629, 892.1099540983556],
        "position": {"lower": [-3.7447281663454985, -2.2372641653059313],
                     "upper": [-0.2552537073102559, -2.0294051881561064]},
        "mode": "unconstrained", "continuity": "C1", "search": False,
    },
    # C2: tiny moves next to large ones, a velocity jump of 6.1e-7 V at t = 5.63 s.
    "c2_tiny_next_to_large_velocity_jump": {
        "via_points": [[0.0, 0.0], [-5.937795172444006, 8.780022130299913e-08], [-5.937795177868445, 19.77164376918789],
                       [-1124.1452412759586, 4.579783247792477]],
        "velocity": [1.3247879045401239, 1.7605498182897379], "acceleration": [1.3232254642779124, 5.269377885368356],
        "jerk": [1.0377882235428193, 0.46968560311766644],
        "mode": "constrained", "continuity": "C2",
    },
    # A move of 2.2e-313 rad (subnormal) was refused naming limits.velocity (the joint's
    # position scale overflowed V / s). Such a move means nothing: a verified plan or an
    # InvalidProblem naming via_points are both answers (may_refuse).
    # Drawn by hypothesis (test_drawn_problem) once its steps below 1e-12 became 0: joint 2
    # rests for six rows, then moves 0.01 at V = 1e-3; its connection's last ramp rounds to
    # 5.7e-14 s and the connection ends 1.13e-11 (1.13e-9 of the range) short of the pair.
    "c1_last_ramp_rounds_away": {
        "via_points": [[0.0, 0.0, 0.0, 0.0]] * 6 + [[0.0, 0.01, 0.0, 0.0], [0.0, 0.01, 0.0, 0.5]],
        "velocity": [1.0, 0.001, 1.0, 10000.0], "acceleration": [1.0, 1.0, 1.0, 1.0], "jerk": [1.0, 1.0, 1.0, 1.0],
        "mode": "constrained", "continuity": "C1",
    },
    "subnormal_move": {
        "via_points": [[0.0, 0.0], [0.0, 2.2250738585e-313], [1.0, 2.2250738585e-313]],
        "velocity": [1.0, 1.0], "acceleration": [1.0, 1.0], "jerk": [1.0, 1.0],
        "mode": "constrained", "continuity": "C1", "search": False, "may_refuse": True,
    },
    # C2, search off: a joint with V = 0.01 moving 1000 rad, then 3.2e-8 rad, next to one
    # moving 1 rad: a velocity jump of 2e-7 V at the end (t = 1e5 s). Found by hypothesis.
    "c2_tiny_after_long_move_velocity_jump": {
        "via_points": [[0.0, 0.0], [0.0, 1000.0], [1.0, 1000.0], [1.0, 1000.0000000316228]],
        "velocity": [1.0, 0.01], "acceleration": [1.0, 1.0], "jerk": [1.0, 1.0],
        "mode": "constrained", "continuity": "C2", "search": False,
    },
    # C2, hours-long stretches (V = 1e-5): a connection's jerk correction split a coasting
    # phase in three and then gave up, and the pieces returned were those before the split
    # (5 pieces for 7 phases: a crash). Found by the drawn problems (24 x 12, minimised).
    "c2_split_phases_stale_pieces": {
        "via_points": [
            [0.0, 0.0, 0.0, 0.0],
            [17.09211320871072, -30.0, 1e-09, 0.0],
            [17.09211320871072, -30.0, 1e-09, 23.06214531581834],
            [17.09211320871072, -38.335267048567424, 1e-09, 23.06214531581834],
            [17.09211320871072, -44.67763186583835, 1e-09, 23.06214531581834],
            [5.717686991388289, -74.04941674766759, 1e-09, 23.06214531581834]],
        "velocity": [1e-05, 0.005822667037543819, 1.0, 0.005565556815585032],
        "acceleration": [1.0, 1.0, 1.0, 1.0], "jerk": [1.0, 1.0, 1.0, 1.0],
        "mode": "constrained", "continuity": "C2",
    },
    # C2, the same family: the last of the four jerk corrections was never integrated, so the
    # pieces ended 8.7e-8 (1.9e-9 of the range) off the next one's start at t = 1.4e6 s, and
    # the report's construction did the same. Found by the drawn problems (24 x 12, minimised).
    "c2_last_jerk_correction_not_integrated": {
        "via_points": [
            [0.0, 0.0, 0.0, 0.0],
            [17.09211320871072, -61.38609133619872, 1e-09, -16.269810230120832],
            [28.32646511692631, 4.417980375666826, 1e-09, -35.60518550287289],
            [28.32646511692631, 7.476995850724636, 1e-09, -22.331857045607187],
            [28.32646511692631, -0.8582711978427877, 1e-09, -22.331857045607187],
            [28.32646511692631, -7.200636015113714, 1e-09, -22.331857045607187],
            [16.952038899603878, -26.7313765980991, 1e-09, -22.331857045607187],
            [16.952038899603878, 1.606562694231382, 1e-09, -22.331857045607187]],
        "velocity": [1.1929879349918487e-05, 0.005822667037543819, 1.0, 0.005565556815585032],
        "acceleration": [1.0, 1.0, 1.0, 1.0], "jerk": [1.0, 1.0, 1.0, 1.0],
        "mode": "constrained", "continuity": "C2",
    },
    # C2, the same family: the fourth correction, integrated, missed by more than the third
    # (the corrections moved the miss about under J / A = 5.6e5); the least miss is kept now.
    # Found by the drawn problems (24 x 12, minimised).
    "c2_corrections_that_do_not_converge": {
        "via_points": [
            [0.0, 0.0, 0.0, 0.0, 0.0],
            [0.0, 0.0, -30.0, 1e-09, 0.0],
            [0.0, -29.12413579711782, -20.773329813358973, 1e-09, 0.0],
            [0.0, -29.12413579711782, -24.409548089799543, 1e-09, 0.0],
            [0.0, -12.032022588407099, -51.53789411312921, 1e-09, 0.0],
            [0.0, -12.032022588407099, -65.02230961263929, 1e-09, -15.631351847190704],
            [-20.499540788215597, -12.032022588407099, -65.02230961263929, 1e-09, -15.631351847190704],
            [4.6912556315526, -13.226229180486884, -35.78116787468221, 1e-09, -15.631351847190704],
            [4.6912556315526, -85.63066006579962, -42.32886252842324, 1e-09, -15.631351847190704],
            [4.6912556315526, -79.57669713798677, -55.611908457667596, 1e-09, -15.631351847190704],
            [4.6912556315526, -57.92713817110297, -55.611908457667596, 1e-09, -15.631351847190704]],
        "velocity": [0.00999999999999999, 1.1929879349918487e-05, 0.005822667037543819, 1.0, 1e-05],
        "acceleration": [1.0, 1.0, 1.0, 1.0, 1.0], "jerk": [1.0, 1.0, 1.0, 1.0, 1.0],
        "mode": "constrained", "continuity": "C2",
    },
}


def shifted(case: Case) -> Case:
    """The case with every joint moved by an integer number of radians so that it starts
    within 0.5 of zero: exact in floating point for via values that close together (the
    moves stay bit-identical), so the same problem."""
    s = np.round(case.via[0])
    return case.with_(kind=case.kind + " shifted", via=case.via - s, lower=case.lower - s, upper=case.upper - s)


def found_case(name: str) -> Case:
    """A FOUND problem as a Case (no bounds where the entry gives none)."""
    f = FOUND[name]
    via = np.array(f["via_points"], float)
    N = via.shape[1]
    pos = f.get("position")
    lower = np.array(pos["lower"], float) if pos else np.full(N, -np.inf)
    upper = np.array(pos["upper"], float) if pos else np.full(N, np.inf)
    return Case(name, via, np.array(f["velocity"]), np.array(f["acceleration"]), np.array(f["jerk"]), lower, upper,
                f["mode"], f["continuity"], search=f.get("search", True), may_refuse=f.get("may_refuse", False))


def long_stretch_c2_case(mode: str = "constrained", seconds: float = 1e4) -> Case:
    """One joint, one move lasting ``seconds`` (V = 1e-3): past Ruckig's duration cap (~7600 s)."""
    return Case("hours", np.array([[0.0], [1e-3 * seconds]]), np.array([1e-3]), np.array([1.0]), np.array([1.0]),
                np.array([-np.inf]), np.array([np.inf]), mode, "C2")


# ---- hypothesis strategy ------------------------------------------------------------------

PATTERNS = ("walk", "once", "never", "tiny_large", "hours")


@st.composite
def cases(draw, max_n: int = 12, max_N: int = 7, refine: bool = True, c2: bool = True):
    """A Case drawn joint by joint: each joint's pattern (random walk, moves once then holds,
    never moves, tiny moves next to large ones, hours-long stretches), its limits (log10 in
    [-6, 6] for each of V, A, J) and bounds; some rows repeated."""
    N = draw(st.integers(1, max_N), label="N")
    n = draw(st.integers(2, max_n), label="n")
    exps = st.floats(-6.0, 6.0, allow_nan=False)
    via = np.zeros((n, N))
    V, A, J = np.empty(N), np.empty(N), np.empty(N)
    lower, upper = np.full(N, -np.inf), np.full(N, np.inf)
    for j in range(N):
        pattern = draw(st.sampled_from(PATTERNS), label=f"joint {j} pattern")
        V[j], A[j], J[j] = (10.0 ** draw(exps, label=f"joint {j} log10 {q}") for q in "VAJ")
        if pattern == "hours":
            V[j] = 10.0 ** draw(st.floats(-5.0, -2.0), label=f"joint {j} log10 V (hours)")
        # Fractions below 1e-12 are drawn as 0: hypothesis likes 1e-288 and subnormals, moves no
        # program makes (FOUND["subnormal_move"] keeps one).
        unit = st.floats(-1.0, 1.0, allow_nan=False).map(lambda x: 0.0 if abs(x) < 1e-12 else x)
        steps = draw(st.lists(unit, min_size=n - 1, max_size=n - 1), label=f"joint {j} steps")
        s = np.array([0.0] + steps)
        if pattern == "walk":
            s *= 10.0 ** draw(st.floats(-3.0, 0.5), label=f"joint {j} log10 step")
        elif pattern == "once":
            at = draw(st.integers(1, n - 1), label=f"joint {j} moves at")
            s[:] = 0.0
            s[at] = 10.0 ** draw(st.floats(-9.0, -1.0), label=f"joint {j} log10 move")
        elif pattern == "never":
            s[:] = 0.0
        elif pattern == "tiny_large":
            s = np.sign(s) * np.where(np.abs(s) < 0.5, 10.0 ** (-9 + 6 * np.abs(s)), 10.0 ** (6 * np.abs(s) - 3))
        else:  # hours
            s *= 30.0
        via[:, j] = np.cumsum(s)
        if pattern == "walk" and draw(st.booleans(), label=f"joint {j} bounded"):
            lo, hi = via[:, j].min(), via[:, j].max()
            cut = draw(st.floats(0.0, 0.5), label=f"joint {j} clip fraction")
            lower[j], upper[j] = lo + cut * (hi - lo) - 1e-3, hi - cut * (hi - lo) + 1e-3
            via[:, j] = np.clip(via[:, j], lower[j], upper[j])
    for i in range(1, n):
        if draw(st.integers(0, 5), label=f"row {i} repeats") == 0:
            via[i] = via[i - 1]
    mode = draw(st.sampled_from(["constrained", "unconstrained"]), label="mode")
    continuity = draw(st.sampled_from(["C1", "C2"] if c2 else ["C1"]), label="continuity")
    do_refine = refine and n <= 5 and N <= 3 and draw(st.booleans(), label="refine")
    search = draw(st.booleans(), label="search")
    return Case("hypothesis", via, V, A, J, lower, upper, mode, continuity, do_refine, search)
