"""Parameter checks and constants shared by the SIMO RSS modules (001): FOV, Lambertian order, per-PD values."""

from __future__ import annotations

import math

import numpy as np

from ..errors import MeasurementError, require_finite, require_positive, require_real
from ..presets import KOKDOGAN_ROOM

__all__ = ["DEFAULT_FOV", "FOV_TOLERANCE", "SINGULAR_RTOL", "check_fov", "check_m", "finite_scalar", "per_pd"]


DEFAULT_FOV = KOKDOGAN_ROOM.fov_rad
"""001 Chapter 4: PD field of view θ_FOV = 75° [rad]."""

FOV_TOLERANCE = 1e-12
"""Slack on cos θ_n ≥ cos θ_FOV: the tilt rule (4.2) puts one PD exactly on the FOV edge, which rounding must not
switch off."""

SINGULAR_RTOL = 1e-12
"""A 2×2 or k×k FIM with min eigenvalue (or determinant) ≤ SINGULAR_RTOL · scale counts as singular."""


def check_fov(fov) -> float:
    fov = require_real("fov", fov)
    if not (math.isfinite(fov) and 0.0 < fov <= 0.5 * math.pi):
        raise MeasurementError(f"fov must lie in (0, pi/2] rad, got {fov!r}")
    return fov


def per_pd(name: str, value, N: int) -> np.ndarray:
    """A positive scalar or one positive value per PD, broadcast to (N,)."""
    arr = require_finite(name, value)
    require_positive(name, arr)
    if arr.ndim == 0:
        return np.full(N, float(arr))
    if arr.shape != (N,):
        raise MeasurementError(f"{name} must be a scalar or have shape ({N},) (one per PD), got shape {arr.shape}")
    return arr


def check_m(m) -> float:
    m = require_real("m", m)
    if not (math.isfinite(m) and m >= 0.0):
        raise MeasurementError(f"m (Lambertian order) must be finite and >= 0, got {m!r}")
    return m


def finite_scalar(name: str, value) -> float:
    """A finite real scalar as a float (strings, complex, None, booleans, arrays and NaN / inf refused)."""
    value = require_real(name, value)
    if not math.isfinite(value):
        raise MeasurementError(f"{name} must be a finite real number, got {value!r}")
    return value
