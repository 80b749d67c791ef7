"""The live viewer: a viser server on its own port that animates the latest plan.

Load the robot, add the controls, animate: one thread (``ocqs-viewer``) owns the scene. It
takes new plans from an inbox (``submit`` returns at once, so ``POST /plan`` never waits for
the viewer), poses the arm at most 30 times a second, and moves the time slider and the
profile cursors a few times a second. GUI callbacks only set fields under the lock.
"""

from __future__ import annotations

import json
import logging
import queue
import threading
import time
from collections import OrderedDict

import numpy as np
import viser
import viser.uplot

from .plan_data import PROFILES, ViewerPlan, load_plan
from .robot import RobotView
from .scene import add_plan_geometry, setup_scene
from .text import escape_label

log = logging.getLogger("ocqs.viewer")

MAX_FPS = 30.0
MAX_ROBOTS = 8  # robots kept in the scene (hidden but one)
_SLIDER_HZ = 10.0  # time slider updates while playing
_PLOT_HZ = 4.0  # profile cursor updates while playing
_NO_PLAN = "(no plan yet)"
_UNITS = {"position": "{u}", "velocity": "{u}/s", "acceleration": "{u}/s²", "jerk": "{u}/s³", "torque": "N m"}
_COLORS = {"position": "#1f77b4", "velocity": "#2ca02c", "acceleration": "#ff7f0e", "jerk": "#9467bd",
           "torque": "#8c564b"}


def with_cursor(t: np.ndarray, y: np.ndarray, band, now: float) -> tuple[np.ndarray, ...]:
    """uPlot data of one profile: (t, y, upper limit, lower limit, cursor).

    The cursor is a vertical line at ``now``: two points inserted at t = now, NaN elsewhere
    (uPlot draws no line through NaN). The other series get their value at ``now`` there.
    """
    now = float(np.clip(now, t[0], t[-1]))
    k = int(np.searchsorted(t, now))
    x = np.insert(t, k, [now, now])
    yv = np.insert(y, k, [np.interp(now, t, y)] * 2)
    lo, hi = band if band is not None else (np.nan, np.nan)
    # No bound (a continuous joint's position, a limit nobody gave): no line, NaN for uPlot.
    lo, hi = (float(v) if np.isfinite(v) else np.nan for v in (lo, hi))
    finite = [v for v in (lo, hi) if np.isfinite(v)]
    span = (min([y.min(), *finite]), max([y.max(), *finite]))
    cursor = np.full(x.shape, np.nan)
    cursor[k], cursor[k + 1] = span
    return x, yv, np.full(x.shape, hi), np.full(x.shape, lo), cursor


def profile_title(plan: ViewerPlan, profile: str, j: int) -> str:
    """A profile panel's title: the profile, its unit (m and N for a prismatic joint), the joint (escaped)."""
    unit = "N" if profile == "torque" and plan.linear[j] else _UNITS[profile].format(u=plan.joint_unit(j))
    return f"{profile} ({unit}) · {escape_label(plan.joint_names[j])}"


class PlanViewer:
    """``PlanViewer(port=8080)`` starts the viewer; ``submit(response)`` shows a plan."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, max_plans: int = 32, fps: float = MAX_FPS,
                 robot: str | None = "puma600"):
        self.fps = min(float(fps), MAX_FPS)
        self.max_plans = max(1, max_plans)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.server.gui.configure_theme(control_width="large", dark_mode=False)
        setup_scene(self.server)

        self._lock = threading.Lock()
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._plans: OrderedDict[str, ViewerPlan] = OrderedDict()  # oldest first
        self._robots: OrderedDict[str, RobotView] = OrderedDict()  # by key, least recently shown first
        self._geometry: list = []
        self._plan: ViewerPlan | None = None
        self._t = 0.0
        self._playing = True
        self._want_plan: str | None = None  # picked in the dropdown
        self._redraw = False  # plots and slider need an update now (scrub, joint change)
        self._plotted: tuple | None = None  # (plan id, joint) the plots' axes are set for
        self._stop = threading.Event()

        self._add_controls()
        if robot is not None:  # None: an empty scene until the first plan
            self._show_robot(robot)
        self._thread = threading.Thread(target=self._run, name="ocqs-viewer", daemon=True)
        self._thread.start()

    # ---- public ------------------------------------------------------------------------

    @property
    def port(self) -> int:
        """The port really bound (viser takes the next free one when the asked one is busy)."""
        return self.server.get_port()

    @property
    def host(self) -> str:
        return self.server.get_host()

    def submit(self, response, request=None, plan_id: str | None = None, robot: str | None = None) -> None:
        """Queue a plan (the response as JSON bytes, text or a dict) for the viewer; returns at once.

        ``request``: the request it answers (a PlanRequest or a dict), for the limits drawn.
        """
        self._inbox.put(("plan", response, request, plan_id, robot))

    def show(self, plan_id: str) -> None:
        """Show a plan already submitted (queued after it, so a plan just submitted works)."""
        self._inbox.put(("show", plan_id))

    def plan_ids(self) -> list[str]:
        """Ids of the plans the viewer holds, newest first."""
        with self._lock:
            return list(reversed(self._plans))

    @property
    def current(self) -> ViewerPlan | None:
        return self._plan

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.server.stop()

    # ---- controls ----------------------------------------------------------------------

    def _add_controls(self) -> None:
        gui = self.server.gui
        with gui.add_folder("Plan"):
            self.gui_plan = gui.add_dropdown("plan", options=(_NO_PLAN,), initial_value=_NO_PLAN)
            self.gui_follow = gui.add_checkbox("follow latest", initial_value=True,
                                               hint="show every new plan as it arrives")
            self.gui_info = gui.add_markdown("No plan yet: `POST /plan` one, or start with the example.")
        with gui.add_folder("Playback"):
            self.gui_play = gui.add_button("Pause", icon=viser.Icon.PLAYER_PAUSE)
            self.gui_loop = gui.add_checkbox("loop", initial_value=True)
            self.gui_speed = gui.add_slider("speed", min=0.1, max=4.0, step=0.1, initial_value=1.0)
            self.gui_time = gui.add_slider("time (s)", min=0.0, max=1.0, step=0.01, initial_value=0.0)
        with gui.add_folder("Profiles"):
            self.gui_joint = gui.add_dropdown("joint", options=("joint1",), initial_value="joint1")
            self.gui_plots = {}
            for name in PROFILES:
                self.gui_plots[name] = gui.add_uplot(
                    data=(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)),
                    series=(
                        viser.uplot.Series(label="t (s)"),
                        viser.uplot.Series(label=name, stroke=_COLORS[name], width=2,
                                           points={"show": False}),
                        viser.uplot.Series(label="limit", stroke="#d62728", width=1, dash=[6, 4],
                                           points={"show": False}),
                        viser.uplot.Series(label="-limit", stroke="#d62728", width=1, dash=[6, 4],
                                           points={"show": False}),
                        viser.uplot.Series(label="now", stroke="#222222", width=1.5, points={"show": False}),
                    ),
                    title=name, scales={"x": viser.uplot.Scale(time=False, auto=True)},
                    legend=viser.uplot.Legend(show=False), height=150,
                )

        @self.gui_plan.on_update
        def _(event) -> None:
            if event.client is None:  # set by the viewer itself
                return
            with self._lock:
                label = self.gui_plan.value
                ids = [pid for pid, p in self._plans.items() if p.label == label]
                if ids:
                    self._want_plan = ids[0]
                    newest = next(reversed(self._plans))
                    if ids[0] != newest:
                        self.gui_follow.value = False

        @self.gui_play.on_click
        def _(event) -> None:
            with self._lock:
                self._playing = not self._playing
                if self._playing and self._plan is not None and self._t >= self._plan.total_time:
                    self._t = 0.0
            self._label_play()

        @self.gui_time.on_update
        def _(event) -> None:
            if event.client is None:
                return
            with self._lock:  # scrubbing pauses the animation
                self._t = float(self.gui_time.value)
                self._playing = False
                self._redraw = True
            self._label_play()

        @self.gui_joint.on_update
        def _(event) -> None:
            with self._lock:
                self._redraw = True

    def _show_time(self, t: float, force: bool = False) -> None:
        value = round(t, 2)
        if force and self.gui_time.value == value:
            # The setter sends nothing for an unchanged value, but after a scrub the client may
            # still show a time sent just before the user's: send the value again.
            self.gui_time.value = value + 1e-6
        self.gui_time.value = value

    def _label_play(self) -> None:
        playing = self._playing
        self.gui_play.label = "Pause" if playing else "Play"
        self.gui_play.icon = viser.Icon.PLAYER_PAUSE if playing else viser.Icon.PLAYER_PLAY

    # ---- the scene (viewer thread only) ------------------------------------------------

    def _show_robot(self, robot: str) -> RobotView:
        if robot not in self._robots:
            self._robots[robot] = RobotView(self.server, robot)
            # A robot per URDF a request sent: keep the scene bounded (plans of one removed
            # bring it back when shown again).
            while len(self._robots) > MAX_ROBOTS:
                self._robots.popitem(last=False)[1].remove()
        self._robots.move_to_end(robot)
        for name, view in self._robots.items():
            view.visible = name == robot
        return self._robots[robot]

    def _show(self, plan: ViewerPlan) -> None:
        view = self._show_robot(plan.robot)
        for h in self._geometry:
            h.remove()
        self._geometry = add_plan_geometry(self.server, plan, view.lift)
        # The panels first, then the plan becomes current: whoever sees ``current`` sees them.
        self.gui_time.max = round(plan.total_time, 2)
        joints = self._joint_labels(plan)
        if tuple(self.gui_joint.options) != joints:
            self.gui_joint.options = joints
        self.gui_info.content = plan.summary_markdown()
        with self._lock:
            if self.gui_plan.value != plan.label:
                self.gui_plan.value = plan.label
            self._plan = plan
            self._t = 0.0
            self._playing = True  # a new plan plays from its start
            self._redraw = True
        self._label_play()

    def _take(self) -> None:
        """Handle what arrived in the inbox."""
        newest = None
        while True:
            try:
                item = self._inbox.get_nowait()
            except queue.Empty:
                break
            if item[0] == "show":
                newest = self._plans.get(item[1], newest)
                continue
            _, response, request, plan_id, robot = item
            try:
                if isinstance(response, (bytes, str)):
                    response = json.loads(response)
                plan = load_plan(response, request, plan_id, robot)
            except Exception:  # a plan the viewer cannot draw must not stop the viewer
                log.exception("the viewer cannot show plan %s", plan_id)
                continue
            with self._lock:
                self._plans[plan.plan_id] = plan
                while len(self._plans) > self.max_plans:
                    self._plans.popitem(last=False)
                options = tuple(p.label for p in reversed(self._plans.values()))
            self.gui_plan.options = options
            if self.gui_follow.value or self._plan is None:
                newest = plan
        with self._lock:
            want, self._want_plan = self._want_plan, None
            if want is not None:
                newest = self._plans.get(want, newest)
        if newest is not None:
            self._show(newest)

    @staticmethod
    def _joint_labels(plan: ViewerPlan) -> tuple[str, ...]:
        """The joint dropdown's options: the names escaped (a request's URDF names them)."""
        return tuple(escape_label(name) for name in plan.joint_names)

    def _draw_plots(self, plan: ViewerPlan, t: float) -> None:
        joint = self.gui_joint.value
        labels = self._joint_labels(plan)
        j = labels.index(joint) if joint in labels else 0
        fresh = self._plotted != (plan.plan_id, j)  # axes and titles change only with the plan or joint
        self._plotted = (plan.plan_id, j)
        for name, handle in self.gui_plots.items():
            y = plan.profiles.get(name)
            if y is None:
                continue
            data = with_cursor(plan.t, y[:, j], plan.limits.band(name, j), t)
            if fresh:
                lo, hi = np.nanmin(data[4]), np.nanmax(data[4])
                pad = 0.05 * (hi - lo) if hi > lo else 1.0
                # Explicit ranges: uPlot's auto range does not skip the cursor's NaN.
                handle.scales = {"x": viser.uplot.Scale(time=False, range=(0.0, float(plan.total_time))),
                                 "y": viser.uplot.Scale(auto=False, range=(float(lo - pad), float(hi + pad)))}
                handle.title = profile_title(plan, name, j)
            handle.data = data

    def _run(self) -> None:
        period = 1.0 / self.fps
        last = time.monotonic()
        last_slider = last_plot = 0.0
        while not self._stop.is_set():
            started = time.monotonic()
            try:
                self._take()
                with self._lock:
                    plan, dt = self._plan, started - last
                    if plan is not None and self._playing:
                        self._t += dt * float(self.gui_speed.value)
                        if self._t > plan.total_time:
                            if self.gui_loop.value:
                                self._t %= plan.total_time
                            else:
                                self._t, self._playing = plan.total_time, False
                                self._redraw = True
                    t, redraw, self._redraw = self._t, self._redraw, False
                    playing = self._playing
                last = started
                # Nobody watching: keep the clock, send nothing (a new client gets the scene as it is).
                if plan is not None and self.server.get_clients():
                    self._robots[plan.robot].set_q(plan.joint_names, plan.q(t))
                    if redraw or started - last_slider >= 1.0 / _SLIDER_HZ:
                        self._show_time(t, force=redraw)
                        last_slider = started
                    if redraw or started - last_plot >= 1.0 / _PLOT_HZ:
                        self._draw_plots(plan, t)
                        last_plot = started
                    if redraw and not playing:
                        self._label_play()
            except Exception:  # keep animating whatever one frame did
                log.exception("viewer frame failed")
            self._stop.wait(max(0.0, period - (time.monotonic() - started)))
