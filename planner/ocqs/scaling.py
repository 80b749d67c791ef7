"""Section III.2: the scale factor of a two-cubic pair.

K1 = max |v| / v_lim over the pair (the velocity of a cubic is quadratic, so its extremum
can be interior; eq. 14), K2 = max |a| / a_lim (a is linear on a cubic, so the knots
suffice; eq. 15), K3 = max |j| / j_lim (constant per cubic; eq. 16), and
K = max(K1, sqrt(K2), cbrt(K3)) (eq. 17). Multiplying the pair's durations by K divides
velocity by K, acceleration by K^2 and jerk by K^3 while positions stay (eqs. 18-27; the
Taylor coefficients of eq. 28 are a/2 and j/6, the law holds).

Departure (docs/ALGORITHM.md, "Scaling the kept part"): the factor is computed over the
part of the pair that survives contraction, since that is the part that is executed.
"""

from __future__ import annotations

import numpy as np

from .. import poly


def scale_factor(cA, loA, hiA, cB, loB, hiB, vlim, alim, jlim):
    """K of eq. (17) for the kept parts [loA, hiA] of cubic A and [loB, hiB] of cubic B.

    All arrays broadcast; a part of zero length contributes only its velocity (it is a
    single instant). Returns K >= 0; K = 0 means the pair does not move at all.
    """
    keepA = hiA > loA
    keepB = hiB > loB
    K1 = np.maximum(poly.max_abs_velocity(cA, loA, hiA), poly.max_abs_velocity(cB, loB, hiB)) / vlim
    accA = np.maximum(np.abs(poly.acceleration(cA, loA)), np.abs(poly.acceleration(cA, hiA)))
    accB = np.maximum(np.abs(poly.acceleration(cB, loB)), np.abs(poly.acceleration(cB, hiB)))
    K2 = np.maximum(np.where(keepA, accA, 0.0), np.where(keepB, accB, 0.0)) / alim
    jA = np.abs(poly.jerk(cA))
    jB = np.abs(poly.jerk(cB))
    K3 = np.maximum(np.where(keepA, jA, 0.0), np.where(keepB, jB, 0.0)) / jlim
    return np.maximum(K1, np.maximum(np.sqrt(K2), np.cbrt(K3)))
