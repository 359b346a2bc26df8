"""What every observation model shares: the protocol, input checks, the range and bearing primitives, residuals.

The range d and bearing θ of a transmitter at (x, y) seen from a receiver at (x_rx, 0), with their gradients,
are the two primitives from which :mod:`.pdoa`, :mod:`.per_link` and :mod:`.aoa1` build G(P) and ∂G/∂P
(000 eq. 19, 21, 23, 24).
"""

from __future__ import annotations

from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from ..angles import wrap_angle
from ..errors import MeasurementError, as_real_array, require_finite, require_positive

__all__ = ["MAX_COORDINATE", "MIN_DISTANCE", "ModelBase", "ObservationModel", "as_points", "as_tx",
           "bearing_and_gradient", "check_distance", "check_length", "range_and_gradient"]

MIN_DISTANCE = 1e-9
"""Smallest TX–RX distance (and AoA1 relative displacement) [m] accepted by the models; below it the bearing
and the range are not differentiable. The far-field limit of 000 (1 m, A4) is a validity question for the
procedures, not a mathematical singularity of G, and is not enforced here."""

MAX_COORDINATE = 1e9
"""Largest |coordinate| and receiver / light separation [m] accepted by the models. Up to it the squared range
ρ² ≤ ~1e19 m² and its reciprocal stay far from overflow and underflow, so G and ∂G/∂P are computed without loss;
at ~1e154 m ρ² overflows and 1/ρ² silently became 0 (a zero Jacobian). VLC links are shorter than 1 km."""


def check_length(name: str, value) -> float:
    """A separation such as L or D [m]: finite, > 0 and <= :data:`MAX_COORDINATE`, as a float."""
    require_positive(name, value)
    value = float(value)
    if value > MAX_COORDINATE:
        raise MeasurementError(f"{name} must be finite, > 0 and <= {MAX_COORDINATE:g} m, got {value!r}")
    return value


def _check_coordinates(name: str, arr: np.ndarray) -> None:
    big = np.abs(arr) > MAX_COORDINATE
    if np.any(big):
        raise MeasurementError(f"{name} coordinates must satisfy |x| <= {MAX_COORDINATE:g} m (MAX_COORDINATE), got "
                               f"{float(arr[big].ravel()[0])!r}")


@runtime_checkable
class ObservationModel(Protocol):
    """What a tracker or a bound needs from an observation model."""

    parameter_names: tuple[str, ...]
    observation_names: tuple[str, ...]
    angular: tuple[bool, ...]

    def h(self, P) -> np.ndarray:
        """G(P), shape (m,) or (n, m)."""

    def jacobian(self, P) -> np.ndarray:
        """∂G/∂P, shape (m, p) or (n, m, p)."""


def as_points(P, n_params: int, name: str = "P") -> tuple[np.ndarray, bool]:
    """``P`` as an (n, p) float array and whether it was a single vector (finite, |P| <= MAX_COORDINATE)."""
    arr = as_real_array(name, P)
    if arr.ndim == 1 and arr.shape[0] == n_params:
        single = True
        arr = arr[None, :]
    elif arr.ndim == 2 and arr.shape[1] == n_params:
        single = False
    else:
        raise MeasurementError(f"{name} must have shape ({n_params},) or (n, {n_params}), got shape {arr.shape}")
    require_finite(name, arr)
    _check_coordinates(name, arr)
    return arr, single


def check_distance(distance: np.ndarray, P: np.ndarray, what: str, name: str = "P") -> None:
    """Raise if any distance (n, ...) is below MIN_DISTANCE, naming the row of P."""
    bad = distance < MIN_DISTANCE
    if np.any(bad):
        k = int(np.argwhere(bad)[0][0])
        raise MeasurementError(
            f"{name} puts {what} (distance {float(distance[bad].ravel()[0])!r} m, must be >= {MIN_DISTANCE} m); "
            f"row {k}: {name} = {P[k].tolist()!r}")


def range_and_gradient(x, y, x_rx: float):
    """Range from a receiver at (x_rx, 0) to (x, y) and its gradient (∂d/∂x, ∂d/∂y) = (x − x_rx, y)/d."""
    dx = x - x_rx
    d = np.hypot(dx, y)
    with np.errstate(divide="ignore", invalid="ignore"):    # d = 0 is rejected by the caller's distance check
        return d, dx / d, y / d


def bearing_and_gradient(x, y, x_rx: float):
    """Bearing θ = atan2(y, x − x_rx) and its gradient (∂θ/∂x, ∂θ/∂y) = (−y, x − x_rx)/ρ², ρ² = (x − x_rx)² + y²."""
    dx = x - x_rx
    rho2 = dx * dx + y * y
    with np.errstate(divide="ignore", invalid="ignore"):    # ρ = 0 is rejected by the caller's distance check
        return np.arctan2(y, dx), -y / rho2, dx / rho2


class ModelBase:
    """Shared helpers; subclasses are frozen dataclasses with the ClassVars below."""

    parameter_names: ClassVar[tuple[str, ...]]
    observation_names: ClassVar[tuple[str, ...]]
    angular: ClassVar[tuple[bool, ...]]

    @property
    def n_parameters(self) -> int:
        return len(self.parameter_names)

    @property
    def n_observations(self) -> int:
        return len(self.observation_names)

    def residual(self, z, G) -> np.ndarray:
        """z − G with the angular entries wrapped to (−π, π]; shapes (..., m) broadcast.

        Parameters
        ----------
        z, G : array_like, (..., m) [m or rad]
            Measured and predicted observations.
        """
        z = as_real_array("z", z)
        G = as_real_array("G", G)
        m = self.n_observations
        if z.shape[-1:] != (m,) or G.shape[-1:] != (m,):
            raise MeasurementError(f"z and G must end in dimension {m}, got shapes {z.shape} and {G.shape}")
        r = np.array(z - G, dtype=float)
        ang = np.asarray(self.angular, dtype=bool)
        if ang.any():
            r[..., ang] = wrap_angle(r[..., ang])
        return r


def as_tx(tx, name: str = "tx") -> tuple[np.ndarray, bool]:
    arr = as_real_array(name, tx)
    single = arr.ndim == 2
    if single:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (2, 2):
        raise MeasurementError(f"{name} must have shape (2, 2) or (n, 2, 2) [TX j, (x, y)], got {np.shape(tx)}")
    require_finite(name, arr)
    _check_coordinates(name, arr)
    return arr, single
