"""A plan as one self-contained HTML file that plays offline (viser's scene serializer).

Build the scene on a throwaway viser server bound to a free loopback port, start a
recording (``get_scene_serializer``), pose the arm frame by frame with ``insert_sleep``
between the frames, and embed the recording in viser's client page (``as_html``). The file
needs no server and no network: open it from disk. The client replays the recording in a
loop with its own play/pause and time bar; GUI panels are not part of a recording.

Any robot the viewer can draw is exported the same way (:class:`viewer.robot.RobotView`:
meshes that resolve under the allowed roots, capsules otherwise). The page's title names
the plan, the robot and its flange link, escaped; the recording holds none of a request's names (the
viewer's copy of a URDF renames its links and joints).
"""

from __future__ import annotations

import contextlib
import re
import sys
import threading

import numpy as np
import viser

from .plan_data import ViewerPlan
from .robot import RobotView
from .scene import add_plan_geometry, setup_scene
from .text import escape_label

EXPORT_FPS = 20.0  # frames per second of the recording (the browser interpolates nothing)
_ONE_AT_A_TIME = threading.Lock()  # redirect_stdout swaps the process's stdout: never two at once


def _titled(page: str, plan: ViewerPlan) -> str:
    """The page's title names the plan and its robot (escaped: a request's URDF names it)."""
    flange = f" · flange {escape_label(plan.flange)}" if plan.flange else ""
    title = f"<title>ocqs · {escape_label(plan.robot_name)}{flange} · {escape_label(plan.plan_id[:8])} · " \
            f"{plan.total_time:.2f} s</title>"
    page, n = re.subn(r"<title>.*?</title>", lambda _: title, page, count=1, flags=re.S)
    if not n:
        head = page.index("</head>")
        page = page[:head] + title + page[head:]
    return page


def export_html(plan: ViewerPlan, fps: float = EXPORT_FPS) -> str:
    """The HTML document of ``plan``'s animation (a few MB for a plan of a few seconds)."""
    # viser prints its banner to stdout; keep stdout for the command's own output.
    with _ONE_AT_A_TIME, contextlib.redirect_stdout(sys.stderr):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        try:
            setup_scene(server)
            robot = RobotView(server, plan.robot)
            add_plan_geometry(server, plan, robot.lift)
            robot.set_q(plan.joint_names, plan.q(0.0))
            recording = server.get_scene_serializer()
            dt = 1.0 / min(float(fps), 30.0)
            for t in np.arange(0.0, plan.total_time + dt, dt):
                robot.set_q(plan.joint_names, plan.q(t))
                recording.insert_sleep(dt)
            return _titled(recording.as_html(), plan)
        finally:
            server.stop()
