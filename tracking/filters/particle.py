"""The particle filter ``pf`` on stacks of B runs × N particles: a Gaussian particle filter whose measurement update
is a tempered resample-move sampler of the exact likelihood, the posterior's moments from the particles
(:mod:`tracking.filters.particle_moves` states what each piece leaves invariant).

Why: every Gaussian filter of this package linearises (or places sigma points) about the estimate; here the
likelihood N(z; h(x), R) is evaluated exactly at every particle (000 eq. (6)-(13) through the observation
function's ``h_batch``), nothing is linearised.

One step (Kotecha & Djurić, "Gaussian particle filtering", IEEE TSP 2003, with the update of a tempered SMC
sampler), run by run on (B, N, nx) particle stacks
---------------------------------------------------------------------------------------------------------------
predict
    x = F x (+ u), P = F P Fᵀ + Q (exact: the process models are linear).
update(z, R)
    N draws of the prior N(x, P) in its whitened coordinates u (x = x⁻ + A u, A Aᵀ = P on range(P): the clones of a
    delayed state are exact functions of the current state), standardised to sample mean 0 and covariance I.
    ℓ(u) = N(z; h(x(u)), R) with the R the loop passes (diagonal or full, AoA1's correlated α̂, d̂_tr), angular
    entries of z − h wrapped, the known previous-state ``offsets`` forwarded to ``h_batch``. Tempered from φ = 0 to
    1 by :func:`~tracking.filters.particle_moves.tempered_resample_move` (increments that keep the ESS ≥ half of N;
    after each intermediate increment, and after the last if its ESS is below half of N, systematic resampling and
    five random-walk Metropolis-Hastings steps that leave ℓ^φ N(0, I) invariant: the move that keeps static and
    weakly observed states alive). ``y``, ``S``: the predicted measurement's mean and covariance under the prior
    draws, plus R, so NIS, the χ² gate and the recordings read the same names as for the Kalman filters.
moments
    From the posterior particles and ∇ log ℓ at each (the observation's ``h_and_jacobian_batch`` where it has one,
    else forward differences in u), by Stein's identities for the N(0, I) prior
    (:func:`tracking.filters.particle_moves.regression_moments`): consistent, exact on a linear-Gaussian model for
    any sample, and exactly the prior's along a direction the likelihood does not see. Why: such a direction without
    process noise keeps its variance from step to step; re-estimating it from N particles at every step makes it a
    random walk (relative step √(2/N)) that resampling biases down — the collapse of a bootstrap filter.
``x``, ``P``
    The Gaussian's mean and covariance (B, nx), (B, nx, nx): NEES, NIS, the gate (which restores the prior by
    not applying an update) and an initiator (which assigns a state) work on them unchanged, and the next update
    draws from the assigned Gaussian.

Randomness: one ``numpy.random.Generator`` per run, seeded from ``seeds[b]`` (the run's filter child of its
``SeedSequence``, :func:`tracking.studies.seeds.filter_seed`, passed through
:func:`tracking.filters.loop.run_filters`); every draw of run b comes from its own generator in an order that
depends on run b alone, and every reduction and factorisation is one per run, so a run's numbers do not depend on
the stack (the Monte Carlo chunk) it is computed in, bit for bit.

The particle cloud: ``particle_cloud()`` (B, :data:`CLOUD_POINTS`, nx), a thinned subset of the last accepted
posterior particles (or, after a predict-only or gated step, points of the Gaussian the next update draws from), for
the recordings of a single tracked run; ``posterior`` (rows, particles (r, N, nx), weights (r, N)) the last
update's whole weighted cloud, for inspection (the Gaussian's moments are its regression moments, not its sample
moments).
"""

from __future__ import annotations

import numpy as np

from measurement.angles import wrap_angle
from tracking.errors import TrackingError
from tracking.filters.forwarding import first_row
from tracking.filters.kalman import ALL, Update, as_index, check_priors, inverse
from tracking.filters.particle_moves import (
    covariance_factor,
    normalised,
    regression_moments,
    tempered_resample_move,
)

GRADIENT_STEP = 1e-6
"""Forward-difference step of ∇ log ℓ in the whitened prior coordinates (prior standard deviations)."""

CLOUD_POINTS = 100
"""Particles kept per step for a recording (a systematic thinning of the posterior cloud)."""


def seed_generators(seeds, B: int) -> list[np.random.Generator]:
    """One generator per run from ``seeds`` (B ints or SeedSequences); None: children of SeedSequence(0) by
    position in the stack (a direct call; the studies pass each run's own seed)."""
    if seeds is None:
        seeds = np.random.SeedSequence(0).spawn(B)
    seeds = list(seeds)
    if len(seeds) != B:
        raise TrackingError(f"seeds must hold one seed per run ({B}), got {len(seeds)}")
    return [np.random.default_rng(s) for s in seeds]


class ParticleStack:
    """What the particle filters on stacks share (``pf``'s :class:`StackParticleFilter`, the cloud filter of
    :mod:`tracking.filters.particle_cloud`): the checked priors as the Gaussian ``x`` (B, nx), ``P`` (B, nx, nx),
    N particles per run, one generator per run from ``seeds`` (:func:`seed_generators`), the counters the loop
    reads, the thinning of a recorded cloud, and h and the wrapped residual on (r, K, nx) particle stacks.
    """

    takes_seeds = True
    """:func:`tracking.filters.loop.run_filters` passes its ``seeds``."""

    stacked_observation = True
    """The particles are a stack whatever B: the loop's single-state linearisation does not apply."""

    def __init__(self, obs, process, config, x0, P0, seeds=None) -> None:
        self.nx = int(np.shape(process.F)[0])
        x0 = np.array(x0, dtype=float)
        P0 = np.array(P0, dtype=float)
        check_priors(self.nx, x0, P0)
        self.B = B = x0.shape[0]
        self.obs = obs
        self.N = int(config.particles)
        self.angular = np.asarray(obs.angular, dtype=bool)
        self.rngs = seed_generators(seeds, B)
        self.x, self.P = x0, 0.5 * (P0 + P0.swapaxes(1, 2))
        self.cholesky_fallbacks = np.zeros(B, dtype=int)
        self.eigen_clips = np.zeros(B, dtype=int)
        self.stages = np.zeros(B, dtype=int)
        self.acceptance = np.full(B, np.nan)
        self.thin = np.linspace(0, self.N - 1, min(CLOUD_POINTS, self.N)).round().astype(int)
        self.pending: list = [None] * B
        self.posterior = None

    def observe(self, X: np.ndarray, offsets, cols) -> np.ndarray:
        """h at particles X (r, K, nx) → (r, K, q); ``offsets`` (r, nx) of each run, or None."""
        r, K, nx = X.shape
        flat = X.reshape(r * K, nx)
        h = self.obs.h_batch(flat) if offsets is None else self.obs.h_batch(flat, np.repeat(offsets, K, axis=0))
        h = np.asarray(h, dtype=float).reshape(r, K, -1)
        return h if cols is None else h[:, :, cols]

    def residual(self, d: np.ndarray, angular: np.ndarray) -> np.ndarray:
        """d with its ``angular`` entries wrapped to (−π, π], in place."""
        if angular.any():
            d[..., angular] = wrap_angle(d[..., angular])
        return d


class StackParticleFilter(ParticleStack):
    """The ``pf`` filter on stacks (module docstring), with the stack interface of :mod:`tracking.filters.kalman`.

    Parameters
    ----------
    obs
        Observation function: ``n_obs``, ``angular`` (m,), ``h_batch(X, offsets=None)`` on (k, nx) stacks;
        ``h_and_jacobian_batch`` optional (the gradient; else forward differences).
    process
        ``F`` (nx, nx), ``Q`` (nx, nx) positive semi-definite.
    config : tracking.filters.protocol.FilterConfig
        ``particles`` N.
    x0 : (B, nx), P0 : (B, nx, nx)
        The priors (P0 may be singular to rounding: delayed-state clones).
    seeds : sequence of B seeds, optional
        Each run's generator (:func:`seed_generators`).
    """

    def __init__(self, obs, process, config, x0, P0, seeds=None) -> None:
        super().__init__(obs, process, config, x0, P0, seeds)
        self.F = np.asarray(process.F, dtype=float)
        self.FT = np.ascontiguousarray(self.F.T)
        self.Q = np.asarray(process.Q, dtype=float)
        self.jacobian = getattr(obs, "h_and_jacobian_batch", None)
        # the recorded cloud: the last accepted posterior particles, or None (then the Gaussian's points)
        self.cloud_units = np.random.default_rng(0).standard_normal((self.thin.size, self.nx))   # from no run's stream
        self.cloud: list = [None] * self.B

    def predict(self, rows, u=None) -> dict:
        """x = F x (+ u (r, nx)), P = F P Fᵀ + Q for the runs ``rows``; returns {} (nothing fails)."""
        x = (self.x[rows][:, None, :] @ self.FT)[:, 0]
        if u is not None:
            x = x + u
        self.x[rows] = x
        P = (self.F @ self.P[rows]) @ self.FT + self.Q
        self.P[rows] = 0.5 * (P + P.swapaxes(1, 2))
        for b in as_index(rows, self.B).tolist():
            self.cloud[b] = None
        return {}

    def set_state(self, rows, x: np.ndarray, P: np.ndarray) -> None:
        """x[rows], P[rows] = x, P: an accepted update (its posterior cloud becomes the recorded one) or a
        re-initiation (a Gaussian without particles)."""
        self.x[rows], self.P[rows] = x, P
        for i, b in enumerate(as_index(rows, self.B).tolist()):
            pend = self.pending[b]
            self.cloud[b] = pend[1] if pend is not None and np.array_equal(pend[0], x[i]) else None
            self.pending[b] = None

    def particle_cloud(self) -> np.ndarray:
        """(B, k, nx): per run the thinned posterior particles of its last accepted update since the last predict,
        else k fixed points of its Gaussian N(x, P) (what the next update draws from)."""
        out = np.empty((self.B, self.thin.size, self.nx))
        gauss = [b for b in range(self.B) if self.cloud[b] is None]
        if gauss:
            A = covariance_factor(self.P[gauss])
            out[gauss] = self.x[gauss][:, None, :] + self.cloud_units @ A.swapaxes(1, 2)
        for b in range(self.B):
            if self.cloud[b] is not None:
                out[b] = self.cloud[b]
        return out

    def update(self, rows, z: np.ndarray, R: np.ndarray, cols, offsets=None) -> Update:
        """The tempered resample-move update and the regression moments (module docstring) of the runs ``rows``
        with z (r, q) and R (variances (r, q) or matrices (r, q, q)) on the observations ``cols`` (None: all).

        Returns
        -------
        Update
            The posterior of each run, not applied (the loop's gate decides; :meth:`set_state`).
        """
        rows = as_index(rows, self.B)
        m, P = self.x[rows], self.P[rows]
        r, nx, N = rows.size, self.nx, self.N
        angular = self.angular if cols is None else self.angular[cols]
        Rm = np.einsum("rq,qp->rqp", R, np.eye(R.shape[1])) if R.ndim == 2 else R
        failed: dict[int, Exception] = {}
        Li = np.linalg.inv(np.linalg.cholesky(Rm))             # R = L Lᵀ: e = L⁻¹ (z − h), ‖e‖² the Mahalanobis
        LiT = Li.swapaxes(1, 2)
        A = covariance_factor(P)
        AT = A.swapaxes(1, 2)
        at = np.arange(r)

        def states(U, at):
            return m[at][:, None, :] + U @ AT[at]

        def loglik(U, at):
            e = self.residual(z[at][:, None, :] - self.observe(states(U, at), None if offsets is None
                                                               else offsets[at], cols), angular) @ LiT[at]
            return -0.5 * np.einsum("rnq,rnq->rn", e, e)

        U = np.stack([self.rngs[b].standard_normal((N, nx)) for b in rows.tolist()])
        U -= U.mean(axis=1, keepdims=True)
        C = U.swapaxes(1, 2) @ U / N
        U = U @ np.linalg.inv(np.linalg.cholesky(C)).swapaxes(1, 2)   # sample mean 0, covariance I exactly
        Z = self.observe(states(U, at), offsets, cols)
        z0 = self.observe(m[:, None, :], offsets, cols)[:, 0]
        dz = self.residual(Z - z0[:, None, :], angular)
        dbar = dz.mean(axis=1)
        d = dz - dbar[:, None, :]
        S = d.swapaxes(1, 2) @ d / N + Rm
        S = 0.5 * (S + S.swapaxes(1, 2))
        y = self.residual(z - (z0 + dbar), angular)
        SI = inverse(S, failed)

        e = self.residual(z[:, None, :] - Z, angular) @ LiT
        ll = -0.5 * np.einsum("rnq,rnq->rn", e, e)
        log_w = np.full((r, N), -np.log(N))
        done = tempered_resample_move(U, log_w, ll, loglik, [self.rngs[b] for b in rows.tolist()])
        w = normalised(log_w)
        X = states(U, at)
        if self.jacobian is not None:                       # ∇_u log ℓ = Aᵀ Hᵀ R⁻¹ (z − h), H at each particle
            flat = X.reshape(r * N, nx)
            hX, HX = self.jacobian(flat, None if offsets is None else np.repeat(offsets, N, axis=0))
            hX, HX = hX.reshape(r, N, -1), HX.reshape(r, N, -1, nx)
            if cols is not None:
                hX, HX = hX[:, :, cols], HX[:, :, cols]
            e = self.residual(z[:, None, :] - hX, angular) @ LiT @ Li
            g, step = np.einsum("rnq,rnqx->rnx", e, HX) @ A, 0.0
        else:
            g, step = np.empty_like(U), GRADIENT_STEP
            for j in range(nx):                             # forward differences of log ℓ in the whitened coordinates
                V = U.copy()
                V[:, :, j] += GRADIENT_STEP
                g[:, :, j] = (loglik(V, at) - ll) / GRADIENT_STEP
        mean_u, C_u = regression_moments(U, w, g, step)
        x_new = m + (A @ mean_u[:, :, None])[:, :, 0]
        P_new = A @ C_u @ AT
        P_new = 0.5 * (P_new + P_new.swapaxes(1, 2))
        bad = ~(np.isfinite(x_new).all(axis=1) & np.isfinite(P_new).all(axis=(1, 2)))
        for i in np.flatnonzero(bad).tolist():
            failed[i] = TrackingError(f"particle update gave a non-finite posterior (N = {N})")
        self.posterior = (rows, X, w)                      # the last update's whole cloud, for inspection
        self.stages[rows] = done.stages
        self.acceptance[rows] = done.acceptance
        for i, b in enumerate(rows.tolist()):
            self.pending[b] = (x_new[i].copy(), X[i, self.thin].copy())
        return Update(y, S, SI, x_new, P_new, failed)


class ParticleFilter:
    """The ``pf`` filter of one run with filterpy's names (``x``, ``P``, ``predict(u)``, ``update(z, R, mask,
    offset)``, then ``y``, ``S``, ``SI``): a :class:`StackParticleFilter` of one. The registered per-run factory;
    the one loop runs the stacked class directly (:data:`tracking.filters.registry.STACK_FILTERS`).

    Parameters
    ----------
    obs, process, config
        As for :class:`StackParticleFilter`.
    x0 : (nx,), P0 : (nx, nx)
    seed : int or numpy.random.SeedSequence, optional
        The run's generator (None: as :func:`seed_generators`).
    """

    stack_class = StackParticleFilter
    """The class on stacks (:func:`tracking.filters.registry.stack_factory`); a subclass names its own."""

    def __init__(self, obs, process, config, x0, P0, seed=None) -> None:
        self.stack = self.stack_class(obs, process, config, np.asarray(x0, dtype=float)[None],
                                      np.asarray(P0, dtype=float)[None], None if seed is None else [seed])
        self.y = self.S = self.SI = None

    x = first_row("stack", "x")
    P = first_row("stack", "P")

    def predict(self, u=None) -> None:
        """x = F x (+ u), P = F P Fᵀ + Q."""
        self.stack.predict(ALL, None if u is None else np.asarray(u, dtype=float)[None])

    def update(self, z, R=None, mask=None, offset=None) -> None:
        """The particle update with z (m,) and R (m, m) (restricted to ``mask``); ``offset`` (nx,) the known
        previous-state offset (AoA1). Raises where the run's linear algebra fails."""
        z = np.asarray(z, dtype=float)
        R = np.atleast_2d(np.asarray(R, dtype=float))
        cols = None if mask is None else np.flatnonzero(np.asarray(mask, dtype=bool))
        up = self.stack.update(ALL, z[None], R[None], cols, None if offset is None else np.asarray(offset)[None])
        if up.failed:
            raise up.failed[0]
        self.y, self.S, self.SI = up.y[0], up.S[0], up.SI[0]
        self.stack.set_state(ALL, up.x, up.P)
