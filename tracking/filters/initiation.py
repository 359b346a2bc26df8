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
* **a track starts** or **after a gap** (steps without an accepted update): the prior is useless when it is much
  wider than the fix in some direction the fix observes. With F the fix's information (J ᵀ diag(1/σ_w²) J at the
  predicted P) and Σ = H P⁻ Hᵀ the prior covariance of the parameters, the generalised eigenvalue
  λ = λ_max(F Σ) is the largest ratio of the measurement's information to the prior's along one direction. A
  Kalman update there gives the prior the weight 1/(1 + λ): for λ > κ = 100 the prior contributes under 1 % of
  the estimate, yet the EKF / UKF linearise the strongly nonlinear bearings / ranges at a point that may be
  √λ = 10 σ_fix away — the failure of ``--start 0`` in ``join``. So for λ > κ the track is initiated from the
  fix. The prior is kept in the iterated update (P_b = P⁻): nothing is thrown away, the result is the Bayesian
  posterior without the linearisation error. After a short gap λ stays ≪ κ (P⁻ grows by Q Δt per step) and the
  ordinary update runs.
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

PRIOR_RATIO = 100.0
"""κ: initiate from the fix when the prior is κ times wider (in variance) than the fix along some direction."""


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
    ratio : float
        κ of the rule (> 1).
    """

    def __init__(self, obs, divergence_sigma, ratio: float = PRIOR_RATIO, gate_probability: float = 0.9999) -> None:
        if not (np.isfinite(ratio) and ratio > 1.0):
            raise TrackingError(f"ratio must be finite and > 1, got {ratio!r}")
        self.obs = obs
        self.divergence_var = np.square(np.asarray(divergence_sigma, dtype=float))
        self.ratio = float(ratio)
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

    def prior_ratio(self, x, P, variances, usable) -> float:
        """λ = max over the complete members of λ_max(F Σ) (module docstring); 0 if no member is complete."""
        best = 0.0
        for model, sl, parameters in self.members:
            if not usable[sl].all():
                continue
            Pm, dP = parameters(np.asarray(x, dtype=float)[None, :])
            J = model.jacobian(Pm)[0]
            F = J.T @ (J / variances[sl][:, None])
            Sigma = dP[0] @ P @ dP[0].T
            best = max(best, float(np.max(np.linalg.eigvals(F @ Sigma).real)))
        return best

    def __call__(self, k, x, P, z, variances, usable, forced):
        if not forced and self.prior_ratio(x, P, variances, usable) <= self.ratio:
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
