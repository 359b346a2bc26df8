"""FOV condition (001 eq. 4.1) and the tilt rules (4.2), (4.3) of a circular layout in 001's room (Section 4.3)."""

from __future__ import annotations

import math

import numpy as np

from ..errors import MeasurementError, require_finite, require_positive
from .checks import DEFAULT_FOV, check_fov

__all__ = ["fov_tilt_interval", "room_max_horizontal_distance", "tilt_for_position", "tilt_for_room"]


def fov_tilt_interval(D, R, H, fov=DEFAULT_FOV) -> tuple[np.ndarray, np.ndarray]:
    """Elevation angles for which the LED is in the FOV of every PD of a circular layout, 001 eq. (4.1):

        atan((D − R)/H) − θ_FOV ≤ β ≤ θ_FOV − atan((D + R)/H)

    Parameters
    ----------
    D : float or array_like [m]
        Horizontal distance from the point under the LED (>= 0).
    R : float [m]
        Layout radius (>= 0).
    H : float [m]
        LED height above the layout (> 0).
    fov : float [rad]
        PD field of view.

    Returns
    -------
    (beta_min, beta_max) : ndarray [rad]
        The interval is empty where beta_min > beta_max.
    """
    D = require_finite("D", D)
    require_positive("D", D, allow_zero=True)
    require_positive("R", R, allow_zero=True)
    require_positive("H", H)
    fov = check_fov(fov)
    return np.arctan2(D - R, H) - fov, fov - np.arctan2(D + R, H)


def tilt_for_position(D, R, H, fov=DEFAULT_FOV):
    """β*_D = θ_FOV − atan((D + R)/H) [rad], 001 eq. (4.2): the largest tilt keeping the LED in every FOV at D.

    Parameters as in :func:`fov_tilt_interval`; returns a float or an array shaped like ``D``.
    """
    out = fov_tilt_interval(D, R, H, fov)[1]
    return float(out) if np.ndim(out) == 0 else out


def room_max_horizontal_distance(half_width, R) -> float:
    """D_max = √2 (w − R) [m] for a square room of half-width w whose receiver keeps its PDs inside
    (001 Section 4.3: D_max = 2√2 − R√2 = 2.758 m for w = 2 m, R = 0.05 m)."""
    require_positive("half_width", half_width)
    require_positive("R", R, allow_zero=True)
    if R >= half_width:
        raise MeasurementError(f"R must be < half_width = {half_width} m, got {R!r}")
    return float(math.sqrt(2.0) * (half_width - R))


def tilt_for_room(D_max, R, H, fov=DEFAULT_FOV) -> float:
    """β* = θ_FOV − atan((D_max + R)/H) [rad], 001 eq. (4.3): one tilt valid at every position up to D_max
    (26.68° for D_max = 2.758 m, R = 0.05 m, H = 2.5 m, θ_FOV = 75°)."""
    return float(tilt_for_position(float(D_max), R, H, fov))
