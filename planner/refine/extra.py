"""The refinement's optional extra: casadi with IPOPT (``pip install 'ocqs[refine]'``).

Checked here, by the refinement's own package (as toppra checks its solver backends),
never by the problem: a request asking for ``refine`` without it is refused naming the
field, and nothing else needs it.
"""

MISSING = "refinement needs the optional 'refine' extra (casadi with IPOPT): pip install 'ocqs[refine]'"


def available() -> bool:
    """True when casadi (with IPOPT) can be imported."""
    try:
        import casadi  # noqa: F401
    except ImportError:
        return False
    return True
