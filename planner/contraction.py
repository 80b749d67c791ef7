"""Section III.3: interval contraction.

Each cubic of a pair is cut back at the instant of its largest |velocity|: the pair keeps
the part between the velocity peak of its first cubic and that of its second. A peak at the
via-point side makes that interval vanish, a peak at the outer end keeps it whole, an
interior peak (where the acceleration is zero) truncates it. The first pair keeps its
start and the last pair its end, where the trajectory is at rest.

The peak instants are invariant under time scaling, so contraction is done on the fitted
spline before scaling (docs/ALGORITHM.md, "Scaling the kept part").
"""

from __future__ import annotations

import numpy as np

from . import poly


def peak_time(c, h, prefer_end: bool):
    """Instant of the largest |velocity| of cubic c on [0, h].

    Ties (within a relative 1e-12) go to the end (``prefer_end``) or to the start, i.e.
    to the via-point side, so that a flat cubic vanishes.
    """
    h = np.broadcast_to(h, c.shape[:-1])
    tv = poly.velocity_vertex(c)
    tv = np.where((tv > 0.0) & (tv < h), tv, np.where(prefer_end, h, 0.0))
    cands = [h, tv, np.zeros_like(h)] if prefer_end else [np.zeros_like(h), tv, h]
    vals = np.stack([np.abs(poly.velocity(c, t)) for t in cands])
    vmax = vals.max(axis=0)
    first = np.argmax(vals >= vmax * (1.0 - 1e-12), axis=0)
    return np.choose(first, cands)
