"""The optimal refinement (``refine: true``): OCQS's plan refined towards the time-optimal
one under the same limits and continuity (docs/ALGORITHM.md, "Refinement").

- :mod:`~planner.refine.extra`: the optional extra (casadi with IPOPT): ``available()``,
  ``MISSING``;
- :mod:`~planner.refine.transcription`: the direct transcription, its exact projection and
  dilation, the torque rounds, ``refine_plan`` (never worse than OCQS's plan) and the
  report type ``RefineReport``; ``warm_up``, the long programs' window solvers built ahead of a
  first request.
"""

from .extra import MISSING, available
from .transcription import MAX_STEPS, STEPS, RefineReport, dilate, refine_plan, solve, warm_up

__all__ = ["MAX_STEPS", "MISSING", "STEPS", "RefineReport", "available", "dilate", "refine_plan", "solve", "warm_up"]
