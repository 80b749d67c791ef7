"""The checks beside every plan: the independent verifier and the rigorous lower bounds.

- :mod:`~planner.checks.verify`: every limit, continuity and via-point judged on the exact
  pieces (``verify``, the report type ``Verification``), tolerances relative to what they
  guard;
- :mod:`~planner.checks.bounds`: the lower bounds on the total time (v+a in C1, the
  jerk-aware theorem in C2), valid for every plan the verifier passes.

Both read the pieces' exact extrema from :mod:`planner.poly`, the planner's own code for them.
"""

from ..tolerances import position_tolerance
from .bounds import rest_to_rest_time, stretch_time_c2, turning_values, va_lower_bound, vaj_lower_bound
from .verify import Ratios, Verification, verify

__all__ = ["Ratios", "Verification", "position_tolerance", "rest_to_rest_time", "stretch_time_c2", "turning_values",
           "va_lower_bound", "vaj_lower_bound", "verify"]
