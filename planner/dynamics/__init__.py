"""The dynamics (report section III.7), by Pinocchio.

- :mod:`~planner.dynamics.torque`: joint torques by RNEA (eq. 52) with the URDF's friction, gravity, the holdable
  via-points, the sign-correct scale factor K* (eqs. 54-57), the ``Dynamics`` bundle;
- :mod:`~planner.dynamics.scaling`: the local dynamic scaling of pairs and connections
  (III.7.1, III.7.2), the report's and the per-joint method (``METHODS``), and its report
  type ``DynamicsReport``;
- :mod:`~planner.dynamics.retiming`: a time-optimal retiming of a C1 plan's path under every limit with the
  torque (method "joint"'s candidates "retimed" and "retimed unscaled");
- :mod:`~planner.dynamics.symbolic`: the RNEA as a CasADi expression, for the refinement.

Robot models are loaded by :mod:`planner.robots`.
"""

from .scaling import MARGIN, METHODS, DynamicsReport, ScaledSegment, torque_scaling

# The torques need Pinocchio, whose import takes a few tenths of a second: loaded on first use,
# so that planning without the dynamics never pays for it.
_TORQUE = ("Dynamics", "RequiredScale", "check_holdable", "coulomb_torques", "friction_torques", "gravity_torques",
           "joint_torques", "required_scale", "scaled_torques", "torque_profile", "torque_ratios")


def __getattr__(name: str):
    if name in _TORQUE:
        from . import torque

        return getattr(torque, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = ["MARGIN", "METHODS", "DynamicsReport", "ScaledSegment", "torque_scaling", *_TORQUE]
