"""Per-step link geometry between the target's transmitters and the ego's receivers, in the ego frame.

This is the interface between ground truth and the measurement procedures: ``tracking`` builds a
:class:`LinkGeometry` from a scenario (``scenarios`` and ``measurement`` do not import each other).

Ego frame (000 Fig. 1, DESIGN.md): origin at RX1 (front left of the ego), +x towards RX2 at (L, 0), +y forward
(towards the target). TX1 (rear left of the target) at (x11, y11), TX2 at (x12, y12). Angles are mathematical
(counter-clockwise); the relative heading ψ is target heading minus ego heading, so TX2 = TX1 + D (cos ψ, sin ψ)
and the target's tail-light beam axis points along (sin ψ, −cos ψ). Array index ``[k, i, j]`` is step k,
RX i+1, TX j+1 (``d_ij`` in the paper's notation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .angles import wrap_angle
from .errors import MeasurementError, require_finite, require_positive

__all__ = ["MIN_LINK_DISTANCE", "LinkGeometry", "link_geometry", "wrap_angle"]  # wrap_angle: re-export of angles


@dataclass(frozen=True)
class LinkGeometry:
    """Geometry of the 2 × 2 TX→RX links over n steps.

    Attributes
    ----------
    t : (n,) [s]
        Time of each step.
    tx : (n, 2, 2) [m]
        ``tx[k, j] = (x1j, y1j)``, TX j+1 in the ego frame.
    rx : (2, 2) [m]
        Receiver positions, ``[[0, 0], [L, 0]]``.
    relative_heading : (n,) [rad]
        ψ = target heading − ego heading (counter-clockwise).
    distance : (n, 2, 2) [m]
        d_ij from TX j to RX i.
    aoa : (n, 2, 2) [rad]
        θ_ij = atan2(y1j − y_rx_i, x1j − x_rx_i), angle of the RX→TX line from the ego +x axis (000 eq. 3, 10).
    irradiance : (n, 2, 2) [rad]
        Signed angle from the TX beam axis to the TX→RX line.
    incidence : (n, 2, 2) [rad]
        Signed angle from the RX normal (+y) to the RX→TX line, = π/2 − θ_ij.
    ego_step_distance, target_step_distance : (n,) [m]
        Distance each vehicle travelled since the previous step (0 at step 0): the odometry of AoA1 (000 eq. 11).
    """

    t: np.ndarray
    tx: np.ndarray
    rx: np.ndarray
    relative_heading: np.ndarray
    distance: np.ndarray
    aoa: np.ndarray
    irradiance: np.ndarray
    incidence: np.ndarray
    ego_step_distance: np.ndarray
    target_step_distance: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def L(self) -> float:
        return float(self.rx[1, 0] - self.rx[0, 0])

    def select(self, index) -> LinkGeometry:
        """The geometry at a subset of steps (``index`` is a slice, boolean mask or integer array)."""
        return LinkGeometry(
            t=self.t[index], tx=self.tx[index], rx=self.rx, relative_heading=self.relative_heading[index],
            distance=self.distance[index], aoa=self.aoa[index], irradiance=self.irradiance[index],
            incidence=self.incidence[index], ego_step_distance=self.ego_step_distance[index],
            target_step_distance=self.target_step_distance[index])


MIN_LINK_DISTANCE = 1e-6
"""Smallest TX–RX distance [m] accepted by :func:`link_geometry` (a TX at a receiver has no bearing)."""


def link_geometry(t, tx, relative_heading, L, ego_step_distance=None, target_step_distance=None) -> LinkGeometry:
    """Build a :class:`LinkGeometry` from TX positions and relative headings (RX axes along +y).

    Parameters
    ----------
    t : (n,) [s]
    tx : (n, 2, 2) [m]
        TX positions in the ego frame.
    relative_heading : (n,) [rad]
    L : float [m]
        Receiver separation (> 0).
    ego_step_distance, target_step_distance : (n,) [m], optional
        Odometry; zeros if omitted.
    """
    t = require_finite("t", t)
    tx = require_finite("tx", tx)
    psi = require_finite("relative_heading", relative_heading)
    require_positive("L", L)
    if tx.ndim != 3 or tx.shape[1:] != (2, 2) or tx.shape[0] != t.shape[0] or psi.shape != t.shape:
        raise MeasurementError(f"tx must have shape (n, 2, 2) and relative_heading (n,) with n = len(t) = "
                               f"{t.shape[0]}, got {tx.shape} and {psi.shape}")
    rx = np.array([[0.0, 0.0], [float(L), 0.0]])
    rel = tx[:, None, :, :] - rx[None, :, None, :]          # (n, i, j, xy): RX i → TX j
    distance = np.hypot(rel[..., 0], rel[..., 1])
    aoa = np.arctan2(rel[..., 1], rel[..., 0])
    incidence = wrap_angle(0.5 * np.pi - aoa)
    # tail-light beam axis (sin ψ, −cos ψ); the TX→RX direction is −rel
    axis_angle = np.arctan2(-np.cos(psi), np.sin(psi))[:, None, None]
    irradiance = wrap_angle(np.arctan2(-rel[..., 1], -rel[..., 0]) - axis_angle)
    if np.any(distance < MIN_LINK_DISTANCE):
        k = int(np.argmax((distance < MIN_LINK_DISTANCE).any(axis=(1, 2))))
        raise MeasurementError(f"tx: a transmitter lies at a receiver (distance < {MIN_LINK_DISTANCE} m) at step {k}; "
                               "bearings and channel gains are undefined there")
    odometry = []
    for name, value in (("ego_step_distance", ego_step_distance), ("target_step_distance", target_step_distance)):
        arr = np.zeros_like(t) if value is None else require_finite(name, value)
        if arr.shape != t.shape:
            raise MeasurementError(f"{name} must have shape {t.shape} like t, got {arr.shape}")
        odometry.append(arr)
    ego, tgt = odometry
    return LinkGeometry(t=t, tx=tx, rx=rx, relative_heading=psi, distance=distance, aoa=aoa,
                        irradiance=irradiance, incidence=incidence, ego_step_distance=ego,
                        target_step_distance=tgt)
