"""ocqs viewer: the plan's robot moving along a plan, in the browser.

- :class:`PlanViewer`: a viser server on its own port that animates the latest plan (or one
  picked from the recent ones), with the via-points, the flange path, the profiles of a
  joint against their limits (uPlot) and the plan's summary. The HTTP service starts one in
  its lifespan (``OCQS_VIEWER``); ``ocqs view PLAN.json`` starts one on its own.
- :func:`export_html`: one self-contained HTML file that plays a plan without any server
  (``ocqs plan FILE --html OUT.html``).
- :func:`load_plan`: the arrays the viewer draws, from a response of ``POST /plan``.

Any robot of the registry is drawn (:mod:`viewer.robot`): a built-in arm, or a URDF from a
request, with its meshes where their ``package://`` names resolve inside the installed
example-robot-data package, and capsules along its kinematic tree otherwise. Nothing
outside those folders is opened; names from a URDF are shown escaped (:mod:`viewer.text`).

The planner library never imports this package; this package imports the planner.
"""

from .app import PlanViewer
from .export import export_html
from .plan_data import ViewerPlan, load_plan

__all__ = ["PlanViewer", "ViewerPlan", "export_html", "load_plan"]
