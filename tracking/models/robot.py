"""The robot's state and process model: the receiver reference point of 001's SIMO receiver, nearly constant
velocity.

Known height (``robot``, ``robot-loop``; 001 eq. 3.11-3.17): x = [x, y, vx, vy] [m, m, m/s, m/s], the receiver
reference point l_R = (x, y, h) with h the scenario's (constant) height. Unknown height (``robot-3d``; 001 eq.
3.4-3.10, Fig. 4.6): x = [x, y, z, vx, vy, vz]. The filters take the state as it is (4 or 6 entries; nothing is
padded)::

    x_{k+1} = F x_k (+ u_k) + w_k,   F = [[I, dt I], [0, I]],   Q = [[dt³/3 Σ, dt²/2 Σ], [dt²/2 Σ, dt Σ]]

with Σ = diag(q_h, q_h[, q_z]) [m²/s³] (isotropic horizontally: the robot turns; the blocks are those of
:mod:`tracking.models.white_noise`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tracking.errors import TrackingError, require_nonnegative
from tracking.models.white_noise import cwna_block, cwna_block_cholesky

MATCHED_Q_ROBOT = 1e-5
"""Default q_h = q_z of matched studies [m²/s³] (:mod:`tracking.studies.robot_run`)."""


@dataclass(frozen=True)
class RobotProcessModel:
    """Nearly-constant-velocity model of the receiver reference point (module docstring).

    Parameters
    ----------
    dim : int
        2 (known height: [x, y, vx, vy]) or 3 ([x, y, z, vx, vy, vz]).
    q_h : float [m²/s³]
        PSD of the horizontal acceleration, each axis (>= 0).
    q_z : float [m²/s³]
        PSD of the vertical acceleration (3-D only, >= 0).
    dt : float [s]
        Step (> 0).
    """

    dim: int = 2
    q_h: float = MATCHED_Q_ROBOT
    q_z: float = MATCHED_Q_ROBOT
    dt: float = 1.0 / 200.0

    def __post_init__(self) -> None:
        if self.dim not in (2, 3):
            raise TrackingError(f"dim must be 2 (known height) or 3, got {self.dim!r}")
        dt = float(self.dt)
        if not (math.isfinite(dt) and dt > 0):
            raise TrackingError(f"dt must be finite and > 0 s, got {self.dt!r}")
        object.__setattr__(self, "dt", dt)
        object.__setattr__(self, "q_h", require_nonnegative("q_h", self.q_h))
        object.__setattr__(self, "q_z", require_nonnegative("q_z", self.q_z))

    @property
    def nx(self) -> int:
        return 2 * self.dim

    @property
    def state_names(self) -> tuple[str, ...]:
        return ("x", "y", "vx", "vy") if self.dim == 2 else ("x", "y", "z", "vx", "vy", "vz")

    @property
    def accel_psd(self) -> np.ndarray:
        """Σ = diag(q_h, q_h[, q_z]) [m²/s³]."""
        return np.diag([self.q_h, self.q_h] + ([self.q_z] if self.dim == 3 else []))

    @property
    def F(self) -> np.ndarray:
        """(nx, nx) transition."""
        return np.kron(np.array([[1.0, self.dt], [0.0, 1.0]]), np.eye(self.dim))

    @property
    def Q(self) -> np.ndarray:
        """(nx, nx) process noise covariance [m², m²/s, m²/s²]."""
        return np.kron(cwna_block(self.dt), self.accel_psd)

    def noise_factor(self) -> np.ndarray:
        """G with G Gᵀ = Q, exact for zero q's too (closed-form Cholesky blocks)."""
        return np.kron(cwna_block_cholesky(self.dt), np.sqrt(self.accel_psd))

    def sample(self, x0, n: int, rng: np.random.Generator) -> np.ndarray:
        """A trajectory x_0 = ``x0``, x_{k+1} = F x_k + w_k, w_k ~ N(0, Q), shape (n, nx)."""
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (self.nx,) or not np.all(np.isfinite(x0)):
            raise TrackingError(f"x0 must be a finite vector of shape ({self.nx},), got {x0.tolist()!r}")
        if not isinstance(n, (int, np.integer)) or n < 1:
            raise TrackingError(f"n must be an integer >= 1, got {n!r}")
        d = self.dim
        W = rng.standard_normal((n - 1, self.nx)) @ self.noise_factor().T
        X = np.empty((n, self.nx))
        X[0] = x0
        # velocities are random walks; positions integrate the previous velocity plus their own noise
        X[1:, d:] = x0[d:] + np.cumsum(W[:, d:], axis=0)
        X[1:, :d] = x0[:d] + np.cumsum(self.dt * X[:-1, d:] + W[:, :d], axis=0)
        return X
