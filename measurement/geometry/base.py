"""What every observation model shares: the protocol, input checks, the range and bearing primitives, residuals.

The range d and bearing θ of a transmitter at (x, y) seen from a receiver at (x_rx, 0), with their gradients,
are the two primitives from which :mod:`.pdoa`, :mod:`.per_link` and :mod:`.aoa1` build G(P) and ∂G/∂P
(000 eq. 19, 21, 23, 24). They are written once for any stack of points: ``ops`` is the namespace of the
elementwise functions, :data:`ARRAY` (numpy) for arrays of any shape, :data:`SCALAR` (the ``math`` module) for one
point given as Python floats, where numpy's per-call overhead would be most of the cost (the filters' per-step call
on one state, :mod:`tracking.methods.kernels`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar, Protocol, runtime_checkable

import numpy as np

from ..angles import wrap_angle
from ..errors import MeasurementError, as_real_array, require_finite, require_positive

__all__ = ["ARRAY", "BEARING", "MAX_COORDINATE", "MIN_DISTANCE", "RANGE", "SCALAR", "Link", "ModelBase",
           "ObservationModel", "Ops", "as_points", "as_tx", "bearing", "bearing_and_gradient", "check_distance",
           "check_length", "distance", "ops_for", "range_and_gradient"]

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


def _one_unless_zero(v):
    return v if v != 0.0 else 1.0


def _array_one_unless_zero(v):
    return np.where(v != 0.0, v, 1.0)


@dataclass(frozen=True)
class Ops:
    """The elementwise functions an observation kernel uses, for one kind of operand (floats or arrays).

    ``nonzero(v)``: v where v ≠ 0, else 1 (a divisor that keeps a vanishing numerator's quotient at 0 instead of
    0/0: AoA1's α and d_tr gradients at a zero displacement).
    """

    hypot: Callable
    atan2: Callable
    cos: Callable
    sin: Callable
    sqrt: Callable
    nonzero: Callable


SCALAR = Ops(math.hypot, math.atan2, math.cos, math.sin, math.sqrt, _one_unless_zero)
"""One point as Python floats (the ``math`` module)."""

ARRAY = Ops(np.hypot, np.arctan2, np.cos, np.sin, np.sqrt, _array_one_unless_zero)
"""Arrays of any shape, broadcasting (numpy)."""


def ops_for(X: np.ndarray) -> Ops:
    """:data:`SCALAR` for one vector (ndim 1), :data:`ARRAY` for a stack (…, n)."""
    return SCALAR if X.ndim == 1 else ARRAY


def distance(x, y, x_rx: float, ops: Ops = ARRAY):
    """Range from a receiver at (x_rx, 0) to (x, y), d = √((x − x_rx)² + y²) (000 eq. 8)."""
    return ops.hypot(x - x_rx if x_rx else x, y)


def range_and_gradient(x, y, x_rx: float, ops: Ops = ARRAY):
    """Range from a receiver at (x_rx, 0) to (x, y) and its gradient (∂d/∂x, ∂d/∂y) = (x − x_rx, y)/d (000 eq. 21).

    No check: a caller that can meet d = 0 checks the distance first (:func:`check_distance`). At x_rx = 0 the
    subtraction is skipped (it changes no bit, and is a whole array operation on a stack).
    """
    dx = x - x_rx if x_rx else x
    d = ops.hypot(dx, y)
    return d, dx / d, y / d


def bearing(x, y, x_rx: float, ops: Ops = ARRAY):
    """Bearing θ = atan2(y, x − x_rx) of (x, y) from a receiver at (x_rx, 0) (000 eq. 10, with atan2)."""
    return ops.atan2(y, x - x_rx if x_rx else x)


def bearing_and_gradient(x, y, x_rx: float, ops: Ops = ARRAY):
    """Bearing θ = atan2(y, x − x_rx) and its gradient (∂θ/∂x, ∂θ/∂y) = (−y, x − x_rx)/ρ², ρ² = (x − x_rx)² + y²
    (000 eq. 23, (23a) corrected). No check, as :func:`range_and_gradient`."""
    dx = x - x_rx if x_rx else x
    rho2 = dx * dx + y * y
    return ops.atan2(y, dx), -y / rho2, dx / rho2


@dataclass(frozen=True)
class Link:
    """One TX → RX observation: its value, and its value with the gradient w.r.t. the TX position."""

    value: Callable
    with_gradient: Callable


RANGE = Link(distance, range_and_gradient)
"""d_ij (RToF, PDoA's differences)."""

BEARING = Link(bearing, bearing_and_gradient)
"""θ_ij (AoA2, AoA1)."""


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
