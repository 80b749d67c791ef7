"""The planner's exception hierarchy.

Both classes derive from ``ValueError`` so that callers who only know "bad input" can catch
that; the server maps both to HTTP 422 with the message.
"""


class PlannerError(ValueError):
    """Base class of every error the planner raises on purpose."""


class InvalidProblem(PlannerError):
    """The request is malformed: wrong shapes, non-finite or non-positive numbers, a
    via-point outside the position bounds, a capability that is not available."""

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message if field is None else f"{field}: {message}")
        self.field = field
        self.reason = message


class InfeasibleProblem(PlannerError):
    """The request is well formed but no trajectory can satisfy it (for example a
    via-point whose gravity torque alone exceeds a joint's torque limit)."""

    def __init__(self, message: str, joint: int | None = None, via_point: int | None = None):
        super().__init__(message)
        self.joint = joint
        self.via_point = via_point


class UnholdablePose(InfeasibleProblem):
    """A via-point pose the arm takes whose gravity torque alone reaches a joint's limit: no
    timing can hold it (``joint`` and ``via_point`` name it). Not a fault of a moving start or
    end state, even at the first or the last via-point."""


class InternalError(PlannerError):
    """An exception escaped the planner: a bug (please report it with the request). The
    service answers it as a 422 with this message, never a 500; the original exception is
    chained as ``__cause__`` and logged."""
