"""Closed-form inversions of one TX's ranges or bearings: the first step of the two-step estimator (000 Fig. 2).

Each model's ``initial_guess`` (:mod:`.per_link`, :mod:`.pdoa`, :mod:`.aoa1`) builds on these two:
:func:`trilaterate` (a TX from its ranges to both receivers, 000 eq. 8) and :func:`intersect_rays` (a TX from two
bearings, 000 eq. 10). They are exact for noise-free observations; :func:`measurement.estimators.position_fix`
refines them by least squares.
"""

from __future__ import annotations

import numpy as np

from ..errors import MeasurementError

__all__ = ["intersect_rays", "trilaterate"]


def intersect_rays(p1, theta1: float, p2, theta2: float, what: str) -> np.ndarray:
    """Point p1 + t1 u(θ1) = p2 + t2 u(θ2) with t1, t2 > 0 (rays from p1 and p2 [m] at bearings θ [rad]).

    Raises
    ------
    MeasurementError
        If the rays are parallel or do not meet in front of both origins (``what`` names the TX).
    """
    u1 = np.array([np.cos(theta1), np.sin(theta1)])
    u2 = np.array([np.cos(theta2), np.sin(theta2)])
    A = np.column_stack([u1, -u2])
    det = np.linalg.det(A)
    if abs(det) < 1e-12:
        raise MeasurementError(f"z: the bearings of {what} are parallel (det {det:.3g}); cannot triangulate an "
                               "initial guess, pass P0")
    t1, t2 = np.linalg.solve(A, np.asarray(p2, dtype=float) - np.asarray(p1, dtype=float))
    if t1 <= 0 or t2 <= 0:
        raise MeasurementError(f"z: the bearings of {what} do not intersect in front of the receivers "
                               f"(ray parameters {t1:.3g}, {t2:.3g}); cannot triangulate an initial guess, pass P0")
    return np.asarray(p1, dtype=float) + t1 * u1


def trilaterate(d1: float, d2: float, L: float) -> np.ndarray:
    """TX position (2,) [m] from its ranges d1, d2 [m] to RX1 = (0, 0) and RX2 = (L, 0), on the y > 0 side (the
    mirror image y < 0 gives the same ranges)."""
    x = (d1 * d1 - d2 * d2 + L * L) / (2.0 * L)
    y2 = d1 * d1 - x * x
    # noise can make the two circles miss each other; the closest point of the baseline direction is then y = 0,
    # where ∂d/∂y = 0, so start a little ahead instead
    y = np.sqrt(y2) if y2 > 0 else 0.5 * max(d1, d2)
    return np.array([x, y])
