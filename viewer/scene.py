"""What a plan adds to the 3D scene: via-point markers at the flange and the flange path.

Shared by the live viewer and the HTML export. Colours are kept away from the links' own
(orange, blue, green, yellow, purple, greys) so that a render check can tell them apart.
"""

from __future__ import annotations

import numpy as np
import viser

MARKER_COLOR = (220, 20, 60)  # crimson: the via-points
PATH_COLOR = (30, 30, 30)  # near black: the flange path
START_COLOR = (20, 160, 160)  # teal: the first via-point


def setup_scene(server: viser.ViserServer) -> None:
    """Grid on the floor, plain lights, and a camera that frames an arm of about a metre."""
    server.scene.set_up_direction("+z")
    # No dynamic shadows: they double the cost of a frame, which software WebGL feels most.
    server.scene.configure_default_lights(enabled=True, cast_shadow=False)
    server.scene.add_grid("/grid", width=2.5, height=2.5, cell_size=0.25)
    server.initial_camera.position = (1.55, -1.45, 1.35)
    server.initial_camera.look_at = (0.0, 0.1, 0.55)


def add_plan_geometry(server: viser.ViserServer, plan, lift: float) -> list:
    """Markers at the flange positions of the via-points and the sampled flange path.

    ``lift``: the robot's root height, added to the base-frame positions. Returns the handles
    (to remove them when another plan is shown).
    """
    offset = np.array([0.0, 0.0, lift])
    handles = []
    for i, p in enumerate(plan.flange_via + offset):
        handles.append(server.scene.add_icosphere(f"/plan/via/{i}", radius=0.025,
                                                  color=START_COLOR if i == 0 else MARKER_COLOR, position=p))
    path = plan.flange_path + offset
    segments = np.stack([path[:-1], path[1:]], axis=1)
    handles.append(server.scene.add_line_segments("/plan/path", segments, PATH_COLOR, thickness=0.006))
    return handles
