"""Track initiation and re-initiation from the two-step position fix (000 Fig. 2) of the measured parameters.

:class:`FixInitiator` is the initiator hook of :func:`tracking.filters.run.run_filter` for the vehicle methods:
each member of the method whose observations are all usable at the step gives a position fix P̂ with covariance
C = F(P̂)⁻¹ (:func:`measurement.estimators.position_fix`, the same two-step estimator as
:mod:`tracking.filters.loose`, started from its own geometric guess, not from the filter), and the new state is the
maximum a posteriori estimate of the prior N(x⁻, P_b) and the fixes P̂_j ~ N(P_j(x), C_j), found by Gauss-Newton
(the iterated update)::

    x_{i+1} = x⁻ + K_i (P̂ − P(x_i) − H_i (x⁻ − x_i)),   K_i = P_b H_iᵀ (H_i P_b H_iᵀ + C)⁻¹,   H_i = ∂P/∂x (x_i),
    P⁺ = (I − K H) P_b (I − K H)ᵀ + K C Kᵀ   at the last iterate.

P(x) is the method's state → parameter map (TX positions: linear in x11, y11, nonlinear only through ψ), so the
iterations converge in a few steps from any prior, where a single EKF linearisation at a distant prior does not.

When (the rule)
---------------
* **a track starts** or **after a gap** (steps without an accepted update): the prior is useless *for a Kalman
  update* when the measurement function is no longer linear over it. The EKF predicts the measurement by
  h(x⁻) and the UKF by its unscented mean; both neglect (EKF) or only partly capture the second-order term
  b_j = ½ tr(∇²h_j P⁻), the mean linearisation error of observation j over the prior's spread. With the
  eigen-decomposition P⁻ = Σ_i λ_i v_i v_iᵀ, b_j = ½ Σ_i v_iᵀ ∇²h_j v_i λ_i is evaluated by central differences
  at the prior's own scale, ½ Σ_i (h_j(x⁻ + √λ_i v_i) − 2 h_j(x⁻) + h_j(x⁻ − √λ_i v_i)) (exact for a quadratic h,
  the second-order sigma-point estimate otherwise; one batched call of ``h_batch`` on 2 n_x + 1 points). The
  track is initiated from the fix when η = max_j |b_j| / σ_w,j > 1: the predicted measurement is then off by
  more than the measurement's noise, the innovation is dominated by the linearisation, and a single update at
  the prior point is not the Bayesian one (the failure of ``--start 0`` in ``join``: after the initial gap the
  lateral σ is metres at a few metres' range). A well-tracked filter has η ≪ 1 (P ≪ the fix, 10 cm of lateral
  prior at 10 m gives b = 0.5 mm on a range); it grows with the gap as σ², so short gaps (dropouts, a gated
  outlier) do not re-initiate. The prior is kept in the iterated update (P_b = P⁻): nothing is thrown away, the
  result is the posterior without the linearisation error.
* **after the divergence test fired** (``forced``): the prior is wrong, not merely wide; P_b = P⁻ + diag(s²)
  with s = ``divergence_sigma`` (by default ten times the initial σ of the study), so that the fix decides the
  observed directions.

The fix is the better (smaller weighted residual) of the least-squares solutions started from 000's geometric
guess and from the prior's parameters (close to the receivers the ranges' least squares has a second minimum a
metre away). Except after a divergence, a fix outside the prior's χ² gate (the squared Mahalanobis distance of
P̂ − P(x⁻) under Σ + C above the gate quantile) is refused: a wide prior still excludes a wrong minimum.
A step where no member has a complete observation set (or every fix fails) gives no fix: the filter's own
update runs (a partial update), and the initiator is asked again at the next step.

Limits: the known previous-state offset of AoA1 in matched studies (:func:`tracking.filters.run.run_filter`'s
``offsets``, ~5e-5 m) is not applied to the fix's parameter map, as in :mod:`tracking.filters.loose`.
"""

from __future__ import annotations

import numpy as np

from measurement.angles import wrap_angle
from measurement.errors import MeasurementError
from measurement.estimators import position_fix
from tracking.errors import TrackingError
from tracking.filters.numerics import gate_thresholds

MAX_LINEARISATION_ERROR = 1.0
"""Initiate from the fix when the mean linearisation error over the prior exceeds this many σ_w (module docstring)."""


def iterated_fix_update(x, P_b, fixes, iterations: int = 20, tol: float = 1e-10):
    """MAP state of the prior N(x, P_b) and the fixes (module docstring), by Gauss-Newton.

    Parameters
    ----------
    x : (nx,)
    P_b : (nx, nx)
    fixes : sequence of (parameters, P_hat (p,), C (p, p))
        ``parameters(X (1, nx)) -> (P (1, p), ∂P/∂x (1, p, nx))`` and the fix with its covariance.

    Returns
    -------
    (x (nx,), P (nx, nx))
    """
    x_prior = np.asarray(x, dtype=float)
    P_b = np.asarray(P_b, dtype=float)
    z = np.concatenate([f[1] for f in fixes])
    sizes = [f[2].shape[0] for f in fixes]
    C = np.zeros((z.size, z.size))
    a = 0
    for (_, _, Cj), p in zip(fixes, sizes):
        C[a:a + p, a:a + p] = Cj
        a += p
    xi = x_prior.copy()
    for _ in range(iterations):
        hs, Hs = zip(*(f[0](xi[None, :]) for f in fixes))
        h = np.concatenate([v[0] for v in hs])
        H = np.concatenate([v[0] for v in Hs], axis=0)
        S = H @ P_b @ H.T + C
        K = np.linalg.solve(S, H @ P_b).T
        x_new = x_prior + K @ (z - h - H @ (x_prior - xi))
        done = np.max(np.abs(x_new - xi)) <= tol * (1.0 + np.max(np.abs(xi)))
        xi = x_new
        if done:
            break
    hs, Hs = zip(*(f[0](xi[None, :]) for f in fixes))
    H = np.concatenate([v[0] for v in Hs], axis=0)
    K = np.linalg.solve(H @ P_b @ H.T + C, H @ P_b).T
    A = np.eye(xi.size) - K @ H
    P = A @ P_b @ A.T + K @ C @ K.T
    return xi, 0.5 * (P + P.T)


class FixInitiator:
    """Initiator hook (:func:`tracking.filters.run.run_filter`) from per-member position fixes (module docstring).

    Parameters
    ----------
    obs : ObservationFunction
        The vehicle method or fusion (``specs``, ``models``, ``slices``, ``D``, ``dt``).
    divergence_sigma : (nx,) [SI]
        σ added to the prior after a divergence.
    max_error : float
        Threshold of η, the linearisation error over the prior in units of σ_w (> 0; module docstring).
    """

    def __init__(self, obs, divergence_sigma, max_error: float = MAX_LINEARISATION_ERROR,
                 gate_probability: float = 0.9999) -> None:
        if not (np.isfinite(max_error) and max_error > 0.0):
            raise TrackingError(f"max_error must be finite and > 0, got {max_error!r}")
        self.obs = obs
        self.divergence_var = np.square(np.asarray(divergence_sigma, dtype=float))
        self.max_error = float(max_error)
        self.gate = gate_thresholds(gate_probability, max(len(m.parameter_names) for m in obs.models))
        D, dt = obs.D, obs.dt
        self.members = [(model, sl, (lambda X, s=spec: s.parameters(X, D, dt)))
                        for spec, model, sl in zip(obs.specs, obs.models, obs.slices)]

    @staticmethod
    def _best_fix(model, z, variances, guess):
        """The position fix from 000's geometric guess and from the prior's P, whichever has the smaller weighted
        residual (least squares has local minima near the receivers); None if both fail."""
        best, best_cost = None, np.inf
        for P0 in (None, guess):
            try:
                fix = position_fix(model, z, variances, P0=P0)
            except MeasurementError:
                continue
            if not (fix.success and np.all(np.isfinite(fix.cov)) and np.all(np.linalg.eigvalsh(fix.cov) > 0)):
                continue
            r = np.asarray(z, dtype=float) - model.h(fix.P_hat[None, :])[0]
            ang = np.asarray(model.angular, dtype=bool)
            if ang.any():
                r[ang] = wrap_angle(r[ang])
            cost = float(np.sum(r * r / variances))
            if cost < best_cost - 1e-9:
                best, best_cost = fix, cost
        return best

    def linearisation_error(self, x, P, variances, usable, offset=None) -> float:
        """η = max_j |½ tr(∇²h_j P)| / σ_w,j over the usable observations (module docstring)."""
        x = np.asarray(x, dtype=float)
        w, V = np.linalg.eigh(0.5 * (P + P.T))
        S = V * np.sqrt(np.maximum(w, 0.0))
        X = np.concatenate([x[None, :], x + S.T, x - S.T], axis=0)
        h = self.obs.h_batch(X, offset)
        nx = x.size
        d_plus, d_minus = h[1:nx + 1] - h[0], h[nx + 1:] - h[0]
        ang = np.asarray(self.obs.angular, dtype=bool)
        if ang.any():
            d_plus[:, ang], d_minus[:, ang] = wrap_angle(d_plus[:, ang]), wrap_angle(d_minus[:, ang])
        b = 0.5 * np.sum(d_plus + d_minus, axis=0)
        sig = np.sqrt(np.where(usable, variances, np.nan))
        with np.errstate(invalid="ignore"):
            eta = np.abs(b[usable]) / sig[usable]
        return float(np.max(eta)) if eta.size and np.all(np.isfinite(eta)) else float("inf")

    def __call__(self, k, x, P, z, variances, usable, forced):
        if not forced and not self.linearisation_error(x, P, variances, usable) > self.max_error:
            return None
        fixes = []
        x = np.asarray(x, dtype=float)
        for model, sl, parameters in self.members:
            if not usable[sl].all():
                continue
            Pm, dP = parameters(x[None, :])
            fix = self._best_fix(model, z[sl], variances[sl], Pm[0])
            if fix is None:
                continue
            if not forced:
                # a fix that the (wide but valid) prior excludes is a wrong local minimum, not a measurement
                d = fix.P_hat - Pm[0]
                d2 = float(d @ np.linalg.solve(dP[0] @ P @ dP[0].T + fix.cov, d))
                if not d2 <= self.gate[d.size]:
                    continue
            fixes.append((parameters, fix.P_hat, fix.cov))
        if not fixes:
            return None
        P_b = P + np.diag(self.divergence_var) if forced else P
        return iterated_fix_update(x, P_b, fixes)
