"""Iterated extended Kalman filter (IEKF) on filterpy's ``ExtendedKalmanFilter`` state: the measurement update is the
Gauss-Newton maximum a posteriori step instead of one linearisation at the prior.

Update (Bell & Cathey 1993; Bar-Shalom, Li & Kirubarajan 2001, §10.3.2), prior N(x⁻, P⁻), measurement z with R::

    x_{i+1} = x⁻ + K_i (z − h(x_i) − H_i (x⁻ − x_i)),   K_i = P⁻ H_iᵀ S_i⁻¹,   S_i = H_i P⁻ H_iᵀ + R,
    H_i = ∂h/∂x (x_i),  x_0 = x⁻,

until the step is below ``tol`` prior standard deviations in every component (at most ``iterations``), then
P⁺ = (I − K H) P⁻ (I − K H)ᵀ + K R Kᵀ (Joseph form) at the last iterate. The first iterate is the EKF. The
innovation reported for the NIS and the χ² gate is the one linearised at the last iterate,
y = z − h(x_N) − H_N (x⁻ − x_N), with S = S_N: where h is linear over the prior they are the EKF's.

Angles are wrapped in the residual (the observation's ``angular`` mask). Everything else (predict, shapes, the
protocol's names) is :class:`tracking.filters.filterpy_adapter.FilterpyEKF`'s.

Why: AoA1's bearings and displacement (000 eq. 12-13) are nonlinear in the state; after a predict-only gap (the
first d steps of a delayed-state filter with a baseline of d steps, :mod:`tracking.models.delayed_state`) the prior is
wide enough that a single linearisation is off by more than the measurement noise.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from tracking.filters.filterpy_adapter import FilterpyEKF, residual_function

IEKF_ITERATIONS = 10
"""Largest number of Gauss-Newton iterations per update."""

IEKF_TOLERANCE = 1e-6
"""Stop when every component of the step is below this many prior standard deviations."""


class IteratedEKF(FilterpyEKF):
    """The IEKF (module docstring), with :class:`FilterpyEKF`'s prediction and names."""

    def update(self, z, R=None, mask=None, offset=None) -> None:
        f = self.f
        x_prior = np.asarray(f.x, dtype=float).copy()
        P = np.asarray(f.P, dtype=float)
        residual = self.residual_full if mask is None else residual_function(self.angular[mask])
        z = np.asarray(z, dtype=float)
        R = np.asarray(R, dtype=float)
        scale = np.sqrt(np.maximum(np.diagonal(P), np.finfo(float).tiny))
        xi = x_prior
        converged = False
        # one linearisation per pass; the last pass (converged, or after IEKF_ITERATIONS steps) linearises at the
        # final iterate for the gain, P and the reported innovation, and takes no step
        for k in range(IEKF_ITERATIONS + 1):
            h, H = self.obs.h_and_jacobian(xi, offset)
            if mask is not None:
                h, H = h[mask], H[mask]
            PHt = P @ H.T
            S = H @ PHt + R
            c = cho_factor(S)
            y = residual(z, h) - H @ (x_prior - xi)
            if converged or k == IEKF_ITERATIONS:
                break
            x_new = x_prior + PHt @ cho_solve(c, y)
            converged = bool(np.all(np.abs(x_new - xi) <= IEKF_TOLERANCE * scale))
            xi = x_new
        SI = cho_solve(c, np.eye(S.shape[0]))
        K = PHt @ SI
        I_KH = self._eye - K @ H
        f.x = x_prior + K @ y
        f.P = I_KH @ P @ I_KH.T + K @ R @ K.T
        f.y, f.S, f.SI, f.K = y, S, SI, K
