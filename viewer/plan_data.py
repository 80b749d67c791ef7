"""A plan as the viewer draws it: the response JSON of ``POST /plan`` turned into arrays.

Everything is computed once, when a plan arrives: the exact joint trajectory (from the
response's polynomial ``pieces``, never from the sampled convenience arrays), the profiles of
the report's figures 8 to 15 on a plot grid, the limits to draw against them, the via-point
configurations and the flange positions at them and along the path (Pinocchio forward
kinematics on the robot's model). No viser here: this module is plain numpy + planner.

The robot is a registry key (a built-in name, or the ``urdf:...`` key of a URDF robot) or a
name a resolver knows. Units are per joint: an angle in the plan's ``units``, a prismatic
joint always in metres (the request's ``unit_factors``). A continuous joint has no position
bounds (infinite): nothing is drawn for them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.robots import RobotInfo, get_robot, load_model, robot_names
from planner.robots.model import flange_frame
from planner.wire import PlanRequest

from .text import escape_label, escape_markdown

PROFILES = ("position", "velocity", "acceleration", "jerk", "torque")
_DERIVATIVE = {"position": 0, "velocity": 1, "acceleration": 2, "jerk": 3}
PLOT_POINTS = 300  # per profile: enough for the figures, small enough to resend at a few Hz
PATH_POINTS = 240  # flange path samples


@dataclass(frozen=True)
class JointPieces:
    """One joint's trajectory: value(t) = sum_k coeffs[p, k] (t - breaks[p])^k on piece p."""

    breaks: np.ndarray  # (P+1,)
    coeffs: np.ndarray  # (P, K), zero-padded to the longest piece

    def evaluate(self, t, derivative: int = 0) -> np.ndarray:
        t = np.atleast_1d(np.asarray(t, float))
        p = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, len(self.coeffs) - 1)
        dt = t - self.breaks[p]
        c = self.coeffs[p]
        out = np.zeros_like(t)
        for k in range(self.coeffs.shape[1] - 1, derivative - 1, -1):  # Horner on the derivative
            out = out * dt + c[:, k] * (math.factorial(k) / math.factorial(k - derivative))
        return out


@dataclass(frozen=True)
class ProfileLimits:
    """Limits drawn on the profiles, in the plan's units; ``inferred`` when no request came
    with the plan and the limits were read back from ``report.checks.max_ratio``."""

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    torque: np.ndarray | None
    inferred: bool = False

    def band(self, profile: str, joint: int) -> tuple[float, float] | None:
        if profile == "position":
            return float(self.lower[joint]), float(self.upper[joint])
        values = getattr(self, profile)
        if values is None:
            return None
        return -float(values[joint]), float(values[joint])


@dataclass
class ViewerPlan:
    plan_id: str
    robot: str  # the registry's key
    units: str
    mode: str
    total_time: float
    joint_names: list[str]
    pieces: list[JointPieces]
    via_times: np.ndarray  # (N, n)
    via_q: np.ndarray  # (n, N) rad: the via-point configurations
    t: np.ndarray  # plot grid (s)
    profiles: dict[str, np.ndarray]  # name -> (len(t), N), plan units (torque N m)
    limits: ProfileLimits
    flange_via: np.ndarray  # (n, 3) m, in the robot's base frame
    flange_path: np.ndarray  # (PATH_POINTS, 3)
    report: dict = field(repr=False)
    torque_note: str = ""
    continuity: str = "C1"
    robot_name: str = ""  # as the robot calls itself (from a request: shown escaped)
    unit_factors: np.ndarray | None = None  # per joint, SI per plan unit (None: all angles)
    linear: np.ndarray | None = None  # per joint, True for a prismatic joint (m)
    flange: str = ""  # the frame whose path is drawn (a link of a request's URDF: shown escaped)

    def __post_init__(self):
        n = len(self.joint_names)
        if self.linear is None:
            self.linear = np.zeros(n, bool)
        if self.unit_factors is None:
            self.unit_factors = np.where(self.linear, 1.0, self.unit_factor)
        self.robot_name = self.robot_name or self.robot

    @property
    def unit_factor(self) -> float:
        """SI per plan unit of an angle (a prismatic joint's is 1: see ``unit_factors``)."""
        return math.pi / 180.0 if self.units == "deg" else 1.0

    def joint_unit(self, j: int) -> str:
        return "m" if self.linear[j] else self.units

    def start_moving(self) -> list[tuple[str, float]]:
        """The joints whose plan starts moving (a start_state), with their velocity at t = 0 in
        the plan's units: those beyond the verifier's rest tolerance (1e-7 of the limit)."""
        out = []
        for j, (name, jp) in enumerate(zip(self.joint_names, self.pieces)):
            v = float(jp.evaluate(0.0, 1)[0])
            V = self.limits.velocity[j] if self.limits.velocity is not None else np.nan
            if abs(v) > 1e-7 * (V if np.isfinite(V) and V > 0 else 1.0):
                out.append((name, v))
        return out

    @property
    def label(self) -> str:
        """The plan in the viewer's dropdown (the robot's name HTML-escaped)."""
        return f"{self.plan_id[:8]} · {escape_label(self.robot_name)} · {self.total_time:.2f} s"

    def q(self, t: float) -> np.ndarray:
        """Joint positions (rad, m) at time t, from the exact pieces."""
        t = min(max(float(t), 0.0), self.total_time)
        return np.array([jp.evaluate(t)[0] for jp in self.pieces]) * self.unit_factors

    def summary_markdown(self) -> str:
        rep = self.report
        checks = rep["checks"]
        worst = {k: max(v) for k, v in checks["max_ratio"].items() if v}
        names = {"velocity": "v", "acceleration": "a", "jerk": "j", "torque": "τ"}
        ratios = ", ".join(f"{names.get(k, k)} {v:.3f}" for k, v in worst.items())
        refine = rep.get("refine") or {}  # absent or null without "refine": true
        refined = f"refined ({refine.get('gain', 0.0):.3f} s saved) · " if refine.get("kept") == "refined" else ""
        lines = [
            f"**Plan** `{self.plan_id[:8]}` · {escape_markdown(self.robot_name)} · {self.mode} · {self.continuity} · "
            f"{refined}"
            f"{len(self.via_q)} via-points",
            "",
            "| | |",
            "|---|---|",
            f"| total time | **{self.total_time:.3f} s** |",
            *([f"| flange path | {escape_markdown(self.flange)} |"] if self.flange else []),
            f"| lower bound | {rep['lower_bound']:.3f} s |",
            f"| gap | {rep['gap']:.3f} |",
            f"| checks | {'ok' if checks['ok'] else 'FAILED'} |",
            f"| max \\|x\\|/limit | {ratios} |",
            f"| computed in | {rep['compute_ms']:.0f} ms |",
        ]
        dyn = rep.get("dynamics") or {}  # absent or null without the dynamics
        if dyn.get("kept"):
            margin = dyn.get("retiming_margin")
            lines.append(f"| III.7 kept | {escape_markdown(str(dyn['kept']))}"
                         + (f" (limits x {1 - margin:g} between its grid points)" if margin is not None else "") + " |")
        for v in checks.get("violations", [])[:5]:  # they name joints: escaped
            lines.append(f"\n- violation: {escape_markdown(v)}")
        if self.limits.inferred:
            lines.append("\n_Limits read back from report.checks.max_ratio (no request given)._")
        moving = self.start_moving()
        if moving:
            lines.append("\n▶ **starts moving**: " + "; ".join(f"{escape_markdown(n)} v = {v:.4g}" for n, v in moving))
        if self.torque_note:
            lines.append(f"\n_{self.torque_note}_")
        return "\n".join(lines)


def robot_for_joints(joint_names) -> str:
    """The built-in robot whose joint names are these (a saved response names no robot).

    A URDF robot cannot be found this way: its plans come with its key (``robot=``).
    """
    for name in robot_names():
        try:
            info = get_robot(name)
        except Exception:  # a built-in whose files are missing cannot be the one
            continue
        if tuple(info.joint_names) == tuple(joint_names):
            return name
    raise ValueError(f"no built-in robot has the joints {list(joint_names)}; pass the robot's name or key")


def flange_positions(robot: str, q: np.ndarray) -> np.ndarray:
    """Flange positions (m, base frame) at the configurations ``q`` (K, N) in rad:
    Pinocchio forwardKinematics + updateFramePlacements on the robot's model."""
    import pinocchio as pin

    model = load_model(robot)
    data = model.createData()
    frame = model.getFrameId(flange_frame(robot))
    out = np.empty((len(q), 3))
    for i, qi in enumerate(np.asarray(q, float)):
        pin.forwardKinematics(model, data, qi)
        pin.updateFramePlacements(model, data)
        out[i] = data.oMf[frame].translation
    return out


def _torques(robot: str, q, qd, qdd) -> np.ndarray:
    """Inverse dynamics (RNEA) of the unloaded model, rad and SI in, N m out."""
    import pinocchio as pin

    model = load_model(robot)
    data = model.createData()
    return np.array([pin.rnea(model, data, a, b, c).copy() for a, b, c in zip(q, qd, qdd)])


def _request_limits(req: PlanRequest) -> ProfileLimits:
    """The limits the request planned against (its own, else its robot's), in its units."""
    f = req.unit_factors
    lower, upper = req.position_bounds_rad()
    v = req.resolved_limits()  # SI; a limit the request left out is the robot's
    lim, info = req.limits, req.robot_info
    torque = lim.torque if lim.torque is not None else (info.effort if info is not None else None)
    return ProfileLimits(lower / f, upper / f, v["velocity"] / f, v["acceleration"] / f, v["jerk"] / f,
                         None if torque is None else np.asarray(torque, float))


def _inferred_limits(info: RobotInfo, factors: np.ndarray, profiles: dict, max_ratio: dict) -> ProfileLimits:
    """limit = max |x| / (max |x| / limit), per joint, from the verifier's ratios."""
    f = factors

    def back(name):
        ratio = max_ratio.get(name)
        if ratio is None or name not in profiles:
            return None
        peak = np.abs(profiles[name]).max(axis=0)
        ratio = np.asarray(ratio, float)
        return np.where(ratio > 1e-9, peak / np.maximum(ratio, 1e-9), np.nan)

    return ProfileLimits(info.lower / f, info.upper / f, back("velocity"), back("acceleration"), back("jerk"),
                         back("torque"), inferred=True)


def load_plan(response: dict, request: PlanRequest | dict | None = None, plan_id: str | None = None,
              robot: str | None = None) -> ViewerPlan:
    """The viewer's arrays for one response of ``POST /plan`` (a dict of its JSON).

    ``request``: the request it answers, for the limits; without it they are read back from
    the verifier's ratios. ``robot``: the robot's key or name (the response names only its
    joints; without either, a built-in robot with these joint names).
    """
    if isinstance(request, dict):
        request = PlanRequest.model_validate(request)
    if robot is None:
        robot = request.robot_key if request is not None else robot_for_joints(response["joint_names"])
    info = get_robot(robot)
    robot = info.key
    units = response["units"]
    if request is not None:
        f = np.asarray(request.unit_factors, float)
    else:  # a prismatic joint is in metres whatever the units
        f = np.where(info.linear, 1.0, math.pi / 180.0 if units == "deg" else 1.0)
    T = float(response["total_time"])
    pieces = []
    for row in response["pieces"]:
        K = max(len(p["coeffs"]) for p in row)
        coeffs = np.zeros((len(row), K))
        for i, p in enumerate(row):
            coeffs[i, :len(p["coeffs"])] = p["coeffs"]
        breaks = np.array([row[0]["t0"]] + [p["t1"] for p in row], float)
        pieces.append(JointPieces(breaks, coeffs))
    N = len(pieces)
    via_times = np.asarray(response["via_times"], float)
    via_q = np.array([[pieces[j].evaluate(via_times[j, i])[0] for j in range(N)]
                      for i in range(via_times.shape[1])]) * f

    t = np.linspace(0.0, T, PLOT_POINTS)
    profiles = {name: np.stack([jp.evaluate(t, d) for jp in pieces], axis=1) for name, d in _DERIVATIVE.items()}
    samples = response.get("samples") or {}
    torque_note = ""
    if samples.get("torque"):
        st = np.asarray(samples["t"], float)
        tau = np.asarray(samples["torque"], float)
        profiles["torque"] = np.stack([np.interp(t, st, tau[:, j]) for j in range(N)], axis=1)
    elif not info.has_dynamics:
        torque_note = "No torque: the plan carries none and the robot has no inertial data."
    else:
        try:
            profiles["torque"] = _torques(robot, *(profiles[k] * f for k in ("position", "velocity", "acceleration")))
            torque_note = "Torque computed by the viewer (RNEA, unloaded model): the plan carries none."
        except Exception:  # a robot without a dynamic model: no torque panel data
            torque_note = "No torque: the plan carries none and the robot has no dynamic model."

    limits = _request_limits(request) if request is not None else \
        _inferred_limits(info, f, profiles, response["report"]["checks"]["max_ratio"])
    path_t = np.linspace(0.0, T, PATH_POINTS)
    path_q = np.stack([jp.evaluate(path_t) for jp in pieces], axis=1) * f
    return ViewerPlan(
        plan_id=plan_id or response.get("id") or "plan", robot=robot, units=units, mode=response["mode"],
        total_time=T, joint_names=list(response["joint_names"]), pieces=pieces, via_times=via_times, via_q=via_q,
        t=t, profiles=profiles, limits=limits, flange_via=flange_positions(robot, via_q),
        flange_path=flange_positions(robot, path_q), report=response["report"], torque_note=torque_note,
        continuity=response.get("continuity", "C1"), robot_name=info.name, unit_factors=f, linear=info.linear.copy(),
        flange=flange_frame(robot))
