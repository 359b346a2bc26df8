"""A Gaussian particle filter with a tempered resample-move update (``pf``): the exact likelihood at every particle,
the posterior's moments from the particles (:mod:`tracking.filters.particle_moves` states the targets).

Why: every Gaussian filter of this package linearises (or places sigma points) about the estimate, and AoA1 alone has
a weakly or exactly unobservable range-heading direction (δy11 = −D δψ in the centred platoon) along states without
process noise; information gathered at the estimate along it is spurious and never washes out (docs/TRACKERS.md).
Here the likelihood 000 eq. (12)-(13) is evaluated exactly at every particle; nothing is linearised.

One step (Kotecha & Djurić, "Gaussian particle filtering", IEEE TSP 2003, with the update of a tempered SMC sampler)
-------------------------------------------------------------------------------------------------------------------
predict
    x = F x (+ u), P = F P Fᵀ + Q (exact: the process is linear).
update(z, R)
    N draws of the prior N(x, P) in its whitened coordinates u (x = x⁻ + A u, A Aᵀ = P on range(P): the clones of
    a delayed state are exact functions of the current state), standardised to sample mean 0 and covariance I.
    ℓ(u) = N(z; h(x(u)), R), angular entries of z − h wrapped. Tempered from φ = 0 to 1 in increments that keep the
    ESS ≥ N/2; after each intermediate increment, and after the last if its ESS is below ``RESAMPLE_FRACTION`` N,
    systematic resampling and ``MH_MOVES`` random-walk Metropolis-Hastings steps that leave ℓ^φ N(0, I) invariant.
    ``y``, ``S``: the predicted measurement's mean and covariance under the prior draws, plus R, so NIS, the χ² gate
    and the recordings read the same names as for the Kalman filters.
moments
    From the posterior particles and ∇ log ℓ at each (the observation's ``h_and_jacobian_batch`` where it has one,
    else forward differences in u), by Stein's identities for the
    N(0, I) prior (:func:`regression_moments`): consistent, exact on a linear-Gaussian model whatever the sample,
    and exactly the prior's along a direction the likelihood does not see. Why: a direction without information
    and without process noise keeps its variance from step to step; re-estimating it from N particles at every step
    makes it a random walk (relative step √(2/N)) that resampling biases down, which collapsed a bootstrap and a
    plain resample-move filter (σ 0.5-0.7 of the EKF's after 300 steps in ``join``).
``x``, ``P``
    The Gaussian's mean and covariance (plain attributes): the loop's gate restores the prior and an initiator starts
    a track by assigning them, and the next update draws from the assigned Gaussian. ``X`` holds the last posterior
    cloud (the moved particles), for inspection.

Randomness: ``config.seed`` (int or ``numpy.random.SeedSequence``; a run passes its filter child,
:func:`tracking.studies.common.filter_seed`) seeds the filter's own generator, so a run is reproducible serially
and on any scheduler.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_factor, cho_solve

from measurement.angles import wrap_angle
from tracking.errors import TrackingError
from tracking.filters.numerics import psd_to_rounding
from tracking.filters.particle_moves import (
    covariance_factor,
    effective_sample_size,
    metropolis_move,
    next_exponent,
    normalised,
    systematic_resample,
)

ESS_FRACTION = 0.5
"""Each tempering increment keeps ESS ≥ this × N."""

RESAMPLE_FRACTION = 0.5
"""Resample (and move) after the last increment when its ESS is below this × N."""

MH_MOVES = 5
"""Metropolis-Hastings steps after each resampling."""

GRADIENT_STEP = 1e-6
"""Forward-difference step of ∇ log ℓ in the whitened prior coordinates (prior standard deviations)."""


class ParticleFilter:
    """The ``pf`` filter (module docstring); ``factory(obs, process, config, x0, P0)`` like the Kalman adapters.

    Parameters
    ----------
    obs
        Observation function: ``n_obs``, ``angular`` (m,), ``h_batch(X, offset=None)`` on (N, nx) stacks.
    process
        ``F`` (nx, nx), ``Q`` (nx, nx) positive semi-definite.
    config : tracking.filters.protocol.FilterConfig
        ``particles`` N and ``seed``.
    x0 : (nx,), P0 : (nx, nx)
        The prior (P0 may be singular: delayed-state clones).
    """

    def __init__(self, obs, process, config, x0, P0) -> None:
        x0 = np.asarray(x0, dtype=float)
        P0 = np.asarray(P0, dtype=float)
        self.F = np.asarray(process.F, dtype=float)
        self.Q = np.asarray(process.Q, dtype=float)
        nx = self.nx = self.F.shape[0]
        if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
            raise TrackingError(f"x0 must be a finite vector of shape ({nx},), got {x0.tolist()!r}")
        if P0.shape != (nx, nx) or not np.all(np.isfinite(P0)) or not psd_to_rounding(P0):
            raise TrackingError(f"P0 must be a finite symmetric positive semi-definite ({nx}, {nx}) matrix")
        self.obs = obs
        self.angular = np.asarray(obs.angular, dtype=bool)
        self.n = int(config.particles)
        self.rng = np.random.default_rng(0 if config.seed is None else config.seed)
        self.moves = MH_MOVES
        self.acceptance = np.nan
        self.ess = float(self.n)
        self.stages = 0
        self.x, self.P = x0.copy(), 0.5 * (P0 + P0.T)
        self.X = None
        self.y = self.S = self.SI = None

    def predict(self, u=None) -> None:
        """x = F x (+ u), P = F P Fᵀ + Q: exact for the linear process (the Gaussian the cloud is drawn from)."""
        self.x = self.F @ self.x if u is None else self.F @ self.x + u
        P = self.F @ self.P @ self.F.T + self.Q
        self.P = 0.5 * (P + P.T)

    def update(self, z, R=None, mask=None, offset=None) -> None:
        """The tempered resample-move update and the regression moments (module docstring), z and R restricted to
        ``mask``; ``offset`` is the observation's known previous-state offset (AoA1)."""
        z = np.asarray(z, dtype=float)
        R = np.asarray(R, dtype=float)
        angular = self.angular if mask is None else self.angular[mask]
        m, P = np.asarray(self.x, dtype=float), np.asarray(self.P, dtype=float)
        A, _ = covariance_factor(P)
        r = A.shape[1]
        L_inv_T = np.ascontiguousarray(np.linalg.inv(np.linalg.cholesky(R)).T)
        AT = np.ascontiguousarray(A.T)

        def h(U):
            H = self.obs.h_batch(m + U @ AT, offset)
            return H if mask is None else H[:, mask]

        def residual(zh):
            d = z - zh
            if angular.any():
                d[..., angular] = wrap_angle(d[..., angular])
            return d

        def loglik(U):
            e = residual(h(U)) @ L_inv_T
            return -0.5 * np.einsum("ij,ij->i", e, e)

        U = standard_normal_cloud(self.n, r, self.rng)
        Z = h(U)
        self.y, self.S = innovation_moments(Z, h(np.zeros((1, r)))[0], z, R, angular)
        self.SI = cho_solve(cho_factor(self.S), np.eye(self.S.shape[0]))

        e = residual(Z) @ L_inv_T
        ll = -0.5 * np.einsum("ij,ij->i", e, e)
        log_w = np.full(self.n, -np.log(self.n))
        phi, stages, acc = 0.0, 0, []
        while phi < 1.0:
            new = next_exponent(log_w, ll, phi, ESS_FRACTION)
            log_w = log_w + (new - phi) * ll
            phi = new
            stages += 1
            w = normalised(log_w)
            self.ess = effective_sample_size(w)
            if phi < 1.0 or self.ess < RESAMPLE_FRACTION * self.n:
                U = U[systematic_resample(w, self.rng)]

                def target(V, f=phi):
                    return f * loglik(V) - 0.5 * np.einsum("ij,ij->i", V, V)

                U, a = metropolis_move(U, target, self.moves, self.rng)
                acc.append(a)
                log_w = np.full(self.n, -np.log(self.n))
                ll = loglik(U)
        w = normalised(log_w)
        jacobian = getattr(self.obs, "h_and_jacobian_batch", None)
        if jacobian is not None:                     # ∇_u log ℓ = Aᵀ Hᵀ R⁻¹ (z − h), H at each particle
            X = m + U @ AT
            hX, HX = jacobian(X, None if offset is None else np.broadcast_to(offset, X.shape))
            if mask is not None:
                hX, HX = hX[:, mask], HX[:, mask]
            e = residual(hX) @ L_inv_T @ L_inv_T.T
            g, step = np.einsum("nm,nmx->nx", e, HX) @ A, 0.0
        else:
            g, step = np.empty_like(U), GRADIENT_STEP
            for j in range(r):                       # forward differences of log ℓ in the whitened coordinates
                V = U.copy()
                V[:, j] += GRADIENT_STEP
                g[:, j] = (loglik(V) - ll) / GRADIENT_STEP
        mean_u, C_u = regression_moments(U, w, g, step)
        if not (np.all(np.isfinite(mean_u)) and np.all(np.isfinite(C_u))):
            raise TrackingError(f"particle update gave a non-finite posterior (rank of the prior {r} of {self.nx})")
        self.x = m + A @ mean_u
        P = A @ C_u @ A.T
        self.P = 0.5 * (P + P.T)
        self.X = m + U @ AT
        self.stages = stages
        self.acceptance = float(np.mean(acc)) if acc else np.nan


def standard_normal_cloud(n: int, r: int, rng: np.random.Generator) -> np.ndarray:
    """n draws of N(0, I_r) transformed to sample mean exactly 0 and sample covariance exactly I (so the prior's
    moments carry no Monte Carlo error into the posterior's)."""
    U = rng.standard_normal((n, r))
    U -= U.mean(axis=0)
    C = U.T @ U / n
    return U @ np.linalg.inv(np.linalg.cholesky(C)).T


def innovation_moments(Z, z0, z, R, angular) -> tuple[np.ndarray, np.ndarray]:
    """(y, S): the predicted measurement ẑ = z₀ + mean wrap(Zᵢ − z₀) of the prior cloud, y = wrap(z − ẑ) and
    S = cov(Zᵢ) + R (wrapped differences)."""
    dz = Z - z0
    if angular.any():
        dz[:, angular] = wrap_angle(dz[:, angular])
    dbar = dz.mean(axis=0)
    d = dz - dbar
    S = d.T @ d / Z.shape[0] + R
    y = z - (z0 + dbar)
    if angular.any():
        y[angular] = wrap_angle(y[angular])
    return y, 0.5 * (S + S.T)


def regression_moments(U, w, g, step: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and covariance in the whitened prior coordinates (prior N(0, I)) from posterior samples uᵢ
    (weights wᵢ) and the gradients gᵢ = ∇ log ℓ(uᵢ), by Stein's identities (module docstring).

    With ū_s = Σ wᵢ uᵢ, C_s = Σ wᵢ (uᵢ − ū_s)(uᵢ − ū_s)ᵀ, M = Σ wᵢ gᵢ (uᵢ − ū_s)ᵀ and ḡ = Σ wᵢ gᵢ::

        J = −sym(M C_s⁻¹),   C = (I + J)⁻¹,   ū = C (ḡ + J ū_s).

    ``step`` > 0: g are forward differences with that step, whose error on the quadratic part of log ℓ is the
    constant −(step/2) diag J; it cancels in M and is added back to ḡ.

    Stein's identities for the exact posterior π ∝ ℓ N(0, I) give E_π[g] = ū and Cov_π = I + E_π[g (u − ū)ᵀ], so
    with the exact moments J = C⁻¹ − I and both formulas return them: the estimator is consistent. Its Monte Carlo
    error is what the regression of g on u leaves: on a linear-Gaussian model g = b − J u exactly, so M C_s⁻¹ = −J
    and ḡ + J ū_s = b for *any* sample, and C, ū are the Kalman filter's to rounding. A direction the likelihood does
    not see has g = 0 along it, so J is exactly zero there and its variance is the prior's — where the plain sample
    covariance would re-estimate it from N particles at every step, a random walk that resampling biases down (a
    plain resample-move filter: σ 0.5-0.7 of the EKF's after 300 steps of ``join``, 0.54 of the Kalman filter's after
    400 steps of a linear model with an unobserved static state at N = 500).
    """
    r = U.shape[1]
    mean_s = w @ U
    d = U - mean_s
    C_s = (d.T * w) @ d                                # the same weighting as M, so that M C_s⁻¹ = −J exactly
    M = (g.T * w) @ d
    G = np.linalg.solve(C_s, M.T).T                   # M C_s⁻¹
    J = -0.5 * (G + G.T)
    lam, V = np.linalg.eigh(np.eye(r) + J)
    lam = np.maximum(lam, 1e-12 * max(float(lam[-1]), 1.0))
    C = (V / lam) @ V.T
    mean = C @ (w @ g + 0.5 * step * np.diagonal(J) + J @ mean_s)
    return mean, 0.5 * (C + C.T)
