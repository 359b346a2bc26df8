"""Loosely coupled tracking: a two-step position fix per step, fed to the filter with R = its CRLB (issue 5 option).

The tightly coupled trackers (:mod:`tracking.filters.loop`) update with the measured parameters G themselves. The
loose
alternative runs 000's two-step estimator (Fig. 2) at every step — a weighted least-squares position fix
P̂ from the measured G with weights 1/σ_w² (:func:`measurement.estimators.position_fix`) — and hands the filter
P̂ as a measurement of P(x) with covariance R = F(P̂)⁻¹, the CRLB of 000 eq. (15)/(17) from the same sampled σ_w².

A full R (the CRLB couples x and y) is passed through the shared adapter by whitening: with F = L Lᵀ (Cholesky) and
W = Lᵀ, the measurement z' = W P̂ of h'(x) = W P(x) has covariance W F⁻¹ Wᵀ = I. The adapter's gating, divergence
detection and UKF sigma-point handling then apply unchanged; its NIS is the NIS of the fix, with p degrees of
freedom (p = len(P)).

Where the fix is efficient (locally linear geometry, 000's premise for eq. 17), its information equals that of G,
so the loose filter matches the tight one (the test shows it); where it is not, loose coupling loses information
(e.g. a singular or ill-conditioned snapshot FIM: that step becomes predict-only, while the tight filter still uses
the observations that the state's prior makes informative — AoA1 in ``platoon`` is an example).

Limits: one method at a time (a fusion would need a joint fix over the members' parameter vectors); the known
previous-state offset of AoA1 in matched studies (:func:`tracking.filters.loop.run_filters`' ``offsets``) is not
used.
"""

from __future__ import annotations

import time

import numpy as np

from measurement.errors import MeasurementError
from measurement.estimators import position_fix
from tracking.errors import TrackingError
from tracking.filters.numerics import gate_thresholds, nis_divergence
from tracking.filters.protocol import FilterConfig, FilterRun
from tracking.filters.registry import get_filter


class _WhitenedFix:
    """h'(x) = W P(x) with the step's whitening W (set by :func:`run_loose_filter` before each update)."""

    def __init__(self, obs) -> None:
        if len(obs.specs) != 1:
            raise TrackingError(f"loose coupling takes one method, got the fusion {obs.name!r}")
        self.spec = obs.specs[0]
        self.model = obs.models[0]
        self.D, self.dt = obs.D, obs.dt
        p = len(self.model.parameter_names)
        self.n_obs = p
        self.angular = np.zeros(p, dtype=bool)
        self.any_angular = False
        self.W = np.eye(p)

    def parameters(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.spec.parameters(np.atleast_2d(X), self.D, self.dt)

    def h_and_jacobian(self, x, offset=None):
        P, dP = self.parameters(x)
        return self.W @ P[0], self.W @ dP[0]

    def h_batch(self, X, offset=None):
        return self.parameters(X)[0] @ self.W.T


def run_loose_filter(obs, process, config: FilterConfig, x0, P0, z, variances, inputs=None) -> FilterRun:
    """Filter a measurement sequence through per-step position fixes (module docstring).

    Parameters are those of :func:`tracking.filters.loop.run_filter` (``z``, ``variances``: (n, m) measured G and
    σ_w²).
    Returns a :class:`~tracking.filters.protocol.FilterRun` whose ``innovation`` / ``innovation_var`` hold the whitened
    fix residuals (n, p) and whose ``nis_dof`` is p at updated steps. A step whose fix fails (no convergence, a
    singular FIM) is predict-only.
    """
    wobs = _WhitenedFix(obs)
    p = wobs.n_obs
    z = np.asarray(z, dtype=float)
    variances = np.asarray(variances, dtype=float)
    n = z.shape[0]
    tracker = get_filter(config.kind)(wobs, process, config, x0, P0)
    gate = gate_thresholds(config.gate_probability, p)
    usable = (np.isfinite(z) & np.isfinite(variances) & (variances > 0)).all(axis=1)
    nx = tracker.nx
    xs, Ps = np.full((n, nx), np.nan), np.full((n, nx, nx), np.nan)
    innov, innov_var, nis = np.full((n, p), np.nan), np.full((n, p), np.nan), np.full(n, np.nan)
    dof = np.zeros(n, dtype=int)
    updated, gated, not_pd = (np.zeros(n, dtype=bool) for _ in range(3))
    eye = np.eye(p)
    failed_fixes = 0
    t0 = time.perf_counter()
    for k in range(n):
        if k:
            tracker.predict(None if inputs is None else inputs[k])
        if usable[k]:
            guess = wobs.parameters(tracker.x)[0][0]
            try:
                fix = position_fix(wobs.model, z[k], variances[k], P0=guess)
                L = np.linalg.cholesky(np.linalg.inv(fix.cov)) if fix.success else None
            except (MeasurementError, np.linalg.LinAlgError):
                L = None
            if L is None or not np.all(np.isfinite(L)):
                failed_fixes += 1
            else:
                wobs.W = L.T
                x_prior, P_prior = tracker.x, tracker.P
                tracker.update(wobs.W @ fix.P_hat, R=eye)
                y = tracker.y
                value = float(y @ tracker.SI @ y)
                ok = value <= gate[p]
                if not ok:
                    tracker.x, tracker.P = x_prior, P_prior
                nis[k], dof[k] = value, p
                innov[k] = y
                innov_var[k] = np.diagonal(tracker.S)
                updated[k], gated[k] = ok, not ok
                if ok and np.any(np.linalg.eigvalsh(tracker.P) <= 0):
                    not_pd[k] = True
        xs[k], Ps[k] = tracker.x, tracker.P
    wall = time.perf_counter() - t0
    k_div = nis_divergence(nis, dof, config.divergence_window, config.divergence_probability)
    reason = ""
    if k_div >= 0:
        reason = (f"NIS of the position fixes persistently excessive over {config.divergence_window} updates "
                  f"({failed_fixes} fixes failed)")
    elif not_pd.any():
        k_div = int(np.argmax(not_pd))
        reason = "covariance P lost positive definiteness"
    return FilterRun(
        x=xs, P=Ps, innovation=innov, innovation_var=innov_var, nis=nis, nis_dof=dof, updated=updated,
        gated=gated, not_pd=not_pd,
        cholesky_fallbacks=tracker.cholesky_fallbacks, eigen_clips=tracker.eigen_clips,
        diverged=k_div >= 0, divergence_step=k_div, divergence_reason=reason, wall_time=wall)
