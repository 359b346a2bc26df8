"""A particle filter that carries its weighted cloud from step to step (no Gaussian re-draw), on stacks of B runs ×
N particles: resample-move on each particle's own transition (Gilks & Berzuini 2001), the moments read off the
cloud.

Why: the Gaussian particle filter ``pf`` (:mod:`tracking.filters.particle`) draws its particles from the Gaussian
prior N(x, P) at every update and projects the posterior back onto a Gaussian, so whatever non-Gaussian shape the
posterior takes along a weakly observed direction (AoA1's range-heading direction, 000 Section III-D) is forgotten
at the next step. Here the particles are the filter's state: the posterior at step k is the weighted cloud itself.
Measured on AoA1 alone (docs/TRACKERS.md, "What was tried for AoA1: a particle filter that carries its cloud"): with
no process noise on ψ and ω (matched truth) the cloud collapses onto a few headings unless regularised, and
regularised it is more over-confident than the EKF at N ≤ 4000; it is not in the default registry.

One step (a sequential importance resampling filter with tempered resample-move updates), run by run
-----------------------------------------------------------------------------------------------------------------
predict
    Every particle through the process model exactly, x_k^i = F x_{k−1}^i (+ u) + A_Q ε^i, ε^i ~ N(0, I),
    A_Q A_Qᵀ = Q on range(Q) (:func:`tracking.filters.particle_moves.covariance_factor`): noise only where Q has
    some. On a delayed state (:mod:`tracking.models.delayed_state`) the clone rows of F copy the particle's current
    block and Q is zero there, so each particle's clones are its own past values, exactly (no sampling of the
    augmented state). The weights are carried.
update(z, R)
    The target is the path posterior's marginal at k, ∝ Σ_i w_i N(ε; 0, I) ℓ(z | m_i + A ε) over the pairs
    (parent i, noise ε) with m_i = F x_{k−1}^i (+ u) and ℓ(z | x) = N(z; h(x), R) (angles of z − h wrapped, the
    loop's R, diagonal or full, the ``offsets`` forwarded to ``h_batch``). Tempered from φ = 0 to 1 by ``pf``'s
    :func:`~tracking.filters.particle_moves.tempered_resample_move`: increments that keep ESS ≥ half of N; after
    each intermediate increment, and after the last if its ESS is below half of N, systematic resampling of the
    pairs and five random-walk Metropolis-Hastings steps on each particle's ε with its parent held, which leave
    N(ε; 0, I) ℓ^φ(z | m_i + A ε) invariant: the move targets p(x_k | x_{k−1}^i, z_k), the current block only
    (Gilks & Berzuini, "Following a moving target — Monte Carlo inference for dynamic Bayesian models", JRSS B
    2001). ``y``, ``S``: the predicted cloud's weighted measurement mean and covariance, plus R (NIS, the χ² gate
    and the recordings read the names of the Kalman filters).
``x``, ``P``
    The cloud's weighted mean and covariance (angles of the state, ``process.angular_state``, averaged on the
    circle about the heaviest particle), for NEES, NIS, the gate and an initiator. The loop's gate keeps the prior
    by not applying an update: the prior cloud stays. Any assignment other than the update's own moments (a track
    (re)initiation, a covariance repair) re-draws the cloud from N(x, P) with equal weights; its first update then
    moves in that Gaussian's whitened coordinates (m_i = x, A Aᵀ = P).

Regularisation (optional, :attr:`StackCloudParticleFilter.jitter` h² > 0, 0 by default; :func:`cloud_filter`):
after an update that resampled, the current blocks are shrunk to the cloud's weighted mean and jittered,
x' = a x + (1 − a) x̄ + h Σ^{1/2} η with a = √(1 − h²) (Liu & West, "Combined parameter and state estimation in
simulation-based filtering", 2001), which keeps the cloud's weighted mean and covariance in expectation and gives
particles without process noise distinct values. A particle's clones are moved by the same shift back-propagated
without noise (S F^{−j} Δ), so it stays one trajectory.

Randomness: one ``numpy.random.Generator`` per run from ``seeds[b]``
(:func:`tracking.filters.particle.seed_generators`); every draw, reduction and factorisation of run b is its own,
so a run's numbers do not depend on the stack it is computed in, bit for bit.
"""

from __future__ import annotations

import numpy as np

from measurement.angles import wrap_angle
from tracking.errors import TrackingError
from tracking.filters.kalman import ALL, Update, as_index, inverse
from tracking.filters.particle import ParticleFilter, ParticleStack
from tracking.filters.particle_moves import (
    covariance_factor,
    effective_sample_size,
    normalised,
    tempered_resample_move,
)


def cloud_moments(X: np.ndarray, w: np.ndarray, angular) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean and covariance of clouds X (r, N, nx) with normalised weights w (r, N); the ``angular``
    entries (nx,) bool or None are averaged on the circle about each run's heaviest particle."""
    at = np.arange(X.shape[0])
    ref = X[at, np.argmax(w, axis=1)]
    d = X - ref[:, None, :]
    if angular is not None and angular.any():
        d[..., angular] = wrap_angle(d[..., angular])
    mean_d = np.einsum("rn,rnx->rx", w, d)
    c = d - mean_d[:, None, :]
    P = (c * w[:, :, None]).swapaxes(1, 2) @ c
    return ref + mean_d, 0.5 * (P + P.swapaxes(1, 2))


def clone_back_map(process, nx: int) -> np.ndarray | None:
    """(nx, n) T with T Δ the shift of a whole delayed state whose current block moves by Δ as if it always had
    (clones S F^{−j} Δ: ``process.back_map()``); None for a plain state (T = I)."""
    back = getattr(process, "back_map", None)
    return None if back is None or getattr(process, "n_base", nx) == nx else np.asarray(back(), dtype=float)


class StackCloudParticleFilter(ParticleStack):
    """The cloud-carrying particle filter on stacks (module docstring), with the stack interface of
    :mod:`tracking.filters.kalman` and the seeds of :class:`tracking.filters.particle.StackParticleFilter`.

    Parameters
    ----------
    obs
        Observation function: ``n_obs``, ``angular`` (m,), ``h_batch(X, offsets=None)`` on (k, nx) stacks.
    process
        ``F`` (nx, nx), ``Q`` (nx, nx) positive semi-definite; ``angular_state`` (nx,) optional; a delayed state's
        ``n_base`` and ``back_map()`` (the regularisation's clone shift).
    config : tracking.filters.protocol.FilterConfig
        ``particles`` N.
    x0 : (B, nx), P0 : (B, nx, nx)
        The priors (P0 may be singular to rounding: delayed-state clones); the first cloud is drawn from them.
    seeds : sequence of B seeds, optional
        Each run's generator.
    """

    jitter = 0.0
    """h² of the Liu-West regularisation after each resampling (module docstring); 0: none. A subclass sets it."""

    def __init__(self, obs, process, config, x0, P0, seeds=None) -> None:
        if not 0.0 <= self.jitter < 1.0:
            raise TrackingError(f"jitter must lie in [0, 1), got {self.jitter!r}")
        super().__init__(obs, process, config, x0, P0, seeds)
        nx, B, N = self.nx, self.B, self.N
        self.FT = np.ascontiguousarray(np.asarray(process.F, dtype=float).T)
        self.AQ = covariance_factor(np.asarray(process.Q, dtype=float)[None])[0]
        ang = getattr(process, "angular_state", None)
        self.state_angular = None if ang is None else np.asarray(ang, dtype=bool)
        self.back = clone_back_map(process, nx)
        self.n_current = nx if self.back is None else self.back.shape[1]
        self.ess = np.full(B, float(N))
        self.resamples = np.zeros(B, dtype=int)
        # the predicted cloud as base + ε Aᵀ: base the parents' predictions, A the noise factor, ε its whitened draw
        self.base = np.empty((B, N, nx))
        self.factor = np.empty((B, nx, nx))
        self.eps = np.empty((B, N, nx))
        self.X = np.empty((B, N, nx))
        self.log_w = np.full((B, N), -np.log(N))
        self.redraw(np.arange(B))

    def redraw(self, rows: np.ndarray) -> None:
        """The clouds of the runs ``rows`` (index array) drawn from their Gaussians N(x, P), equal weights."""
        A = covariance_factor(self.P[rows])
        for i, b in enumerate(rows.tolist()):
            self.base[b] = self.x[b]
            self.factor[b] = A[i]
            self.eps[b] = self.rngs[b].standard_normal((self.N, self.nx))
            self.X[b] = self.x[b] + self.eps[b] @ A[i].T
            self.log_w[b] = -np.log(self.N)

    def predict(self, rows, u=None) -> dict:
        """Each particle of the runs ``rows`` through F (+ u (r, nx)) plus its own process noise; returns {}."""
        rows = as_index(rows, self.B)
        if not rows.size:                                   # every run stopped
            return {}
        base = self.X[rows] @ self.FT
        if u is not None:
            base = base + u[:, None, :]
        eps = np.stack([self.rngs[b].standard_normal((self.N, self.nx)) for b in rows.tolist()])
        self.base[rows], self.eps[rows], self.factor[rows] = base, eps, self.AQ
        self.X[rows] = base + eps @ self.AQ.T
        self.x[rows], self.P[rows] = cloud_moments(self.X[rows], normalised(self.log_w[rows]), self.state_angular)
        for b in rows.tolist():
            self.pending[b] = None
        return {}

    def set_state(self, rows, x: np.ndarray, P: np.ndarray) -> None:
        """x[rows], P[rows] = x, P: the update's own moments keep its posterior cloud; anything else (a
        re-initiation, a repaired P) re-draws the cloud from N(x, P)."""
        rows = as_index(rows, self.B)
        self.x[rows], self.P[rows] = x, P
        fresh = []
        for i, b in enumerate(rows.tolist()):
            pend = self.pending[b]
            if pend is not None and np.array_equal(pend[0], x[i]) and np.array_equal(pend[1], P[i]):
                self.X[b], self.log_w[b] = pend[2], pend[3]
                # a second update of the same step would only reweight: the noise of this step is spent
                self.base[b], self.eps[b], self.factor[b] = pend[2], 0.0, 0.0
            else:
                fresh.append(b)
            self.pending[b] = None
        if fresh:
            self.redraw(np.array(fresh))

    def particle_cloud(self) -> np.ndarray:
        """(B, k, nx): a systematic thinning of each run's current cloud (weights not shown)."""
        return self.X[:, self.thin].copy()

    def regularise(self, X: np.ndarray, w: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Liu-West shrinkage and jitter of the current blocks of clouds X (r, N, nx) with normalised weights w
        (r, N), the clones shifted with them (module docstring); the weighted mean and covariance are kept in
        expectation (a² + h² = 1). Draws from each run's generator."""
        n, h2 = self.n_current, self.jitter
        cur = X[:, :, :n]
        mean = np.einsum("rn,rnx->rx", w, cur)[:, None, :]
        c = cur - mean
        L = covariance_factor((c * w[:, :, None]).swapaxes(1, 2) @ c)
        eta = np.stack([self.rngs[b].standard_normal((self.N, n)) for b in rows.tolist()])
        shift = (np.sqrt(1.0 - h2) - 1.0) * c + np.sqrt(h2) * eta @ L.swapaxes(1, 2)
        return X + (shift if self.back is None else shift @ self.back.T)

    def update(self, rows, z: np.ndarray, R: np.ndarray, cols, offsets=None) -> Update:
        """The tempered resample-move update (module docstring) of the runs ``rows`` with z (r, q) and R
        (variances (r, q) or matrices (r, q, q)) on the observations ``cols`` (None: all).

        Returns
        -------
        Update
            The posterior moments of each run, not applied (the loop's gate decides; :meth:`set_state`).
        """
        rows = as_index(rows, self.B)
        r, N = rows.size, self.N
        angular = self.angular if cols is None else self.angular[cols]
        Rm = np.einsum("rq,qp->rqp", R, np.eye(R.shape[1])) if R.ndim == 2 else R
        failed: dict[int, Exception] = {}
        LiT = np.linalg.inv(np.linalg.cholesky(Rm)).swapaxes(1, 2)   # R = L Lᵀ: ‖L⁻¹ (z − h)‖² the Mahalanobis
        base, eps = self.base[rows].copy(), self.eps[rows].copy()
        AT = self.factor[rows].swapaxes(1, 2)

        def states(E, at):
            return base[at] + E @ AT[at]

        def loglik_of(Z, at):
            e = self.residual(z[at][:, None, :] - Z, angular) @ LiT[at]
            return -0.5 * np.einsum("rnq,rnq->rn", e, e)

        def loglik(E, at):
            return loglik_of(self.observe(states(E, at), None if offsets is None else offsets[at], cols), at)

        at = np.arange(r)
        lw = self.log_w[rows]
        top = lw.max(axis=1, keepdims=True)
        log_w = lw - top - np.log(np.exp(lw - top).sum(axis=1, keepdims=True))     # normalised prior weights
        w0 = np.exp(log_w)
        Z = self.observe(states(eps, at), offsets, cols)
        x_prior = self.x[rows]
        z0 = self.observe(x_prior[:, None, :], offsets, cols)[:, 0]
        dz = self.residual(Z - z0[:, None, :], angular)
        dbar = np.einsum("rn,rnq->rq", w0, dz)
        d = dz - dbar[:, None, :]
        S = (d * w0[:, :, None]).swapaxes(1, 2) @ d + Rm
        S = 0.5 * (S + S.swapaxes(1, 2))
        y = self.residual(z - (z0 + dbar), angular)
        SI = inverse(S, failed)

        ll = loglik_of(Z, at)
        done = tempered_resample_move(eps, log_w, ll, loglik, [self.rngs[b] for b in rows.tolist()], (base,))
        stages, resamples = done.stages, done.resamples
        w = normalised(log_w)
        X = states(eps, at)
        if self.jitter > 0.0:                               # the runs whose update resampled
            jit = np.flatnonzero(resamples > 0)
            if jit.size:
                X[jit] = self.regularise(X[jit], w[jit], rows[jit])
        x_new, P_new = cloud_moments(X, w, self.state_angular)
        bad = ~(np.isfinite(x_new).all(axis=1) & np.isfinite(P_new).all(axis=(1, 2)))
        for i in np.flatnonzero(bad).tolist():
            failed[i] = TrackingError(f"cloud particle update gave a non-finite posterior (N = {N})")
        self.posterior = (rows, X, w)
        self.stages[rows] = stages
        self.resamples[rows] += resamples
        self.ess[rows] = effective_sample_size(w)
        self.acceptance[rows] = done.acceptance
        for i, b in enumerate(rows.tolist()):
            self.pending[b] = (x_new[i].copy(), P_new[i].copy(), X[i], np.log(np.maximum(w[i], 1e-300)))
        return Update(y, S, SI, x_new, P_new, failed)


class CloudParticleFilter(ParticleFilter):
    """The cloud particle filter of one run with filterpy's names (``x``, ``P``, ``predict(u)``, ``update(z, R,
    mask, offset)``, then ``y``, ``S``, ``SI``): a :class:`StackCloudParticleFilter` of one, the factory to
    register; the one loop runs the stacked class (``stack_class``, :func:`tracking.filters.registry.stack_factory`).
    As ``pf``'s per-run filter (:class:`tracking.filters.particle.ParticleFilter`, and its parameters), except that
    an assigned mean or covariance re-draws the cloud from N(x, P).
    """

    stack_class = StackCloudParticleFilter
    """The class on stacks that :func:`tracking.filters.registry.stack_factory` returns for this factory."""

    @property
    def x(self) -> np.ndarray:
        return self.stack.x[0]

    @x.setter
    def x(self, value) -> None:
        """An assigned mean: the cloud is re-drawn from N(x, P)."""
        self.stack.set_state(ALL, np.asarray(value, dtype=float).reshape(1, -1), self.stack.P[:1].copy())

    @property
    def P(self) -> np.ndarray:
        return self.stack.P[0]

    @P.setter
    def P(self, value) -> None:
        """An assigned covariance: the cloud is re-drawn from N(x, P)."""
        self.stack.set_state(ALL, self.stack.x[:1].copy(), np.asarray(value, dtype=float)[None])


def cloud_filter(jitter: float = 0.0) -> type:
    """The per-run factory to register for the cloud particle filter with Liu-West regularisation h² = ``jitter``
    (module docstring; Liu & West's discount δ gives a = (3δ − 1) / (2δ), h² = 1 − a²: δ = 0.99 → h² ≈ 0.010)."""
    if isinstance(jitter, bool) or not isinstance(jitter, (int, float, np.integer, np.floating)) \
            or not 0.0 <= float(jitter) < 1.0:
        raise TrackingError(f"jitter must be a number in [0, 1), got {jitter!r}")
    stack = type("StackCloudParticleFilter", (StackCloudParticleFilter,), {"jitter": float(jitter)})
    return type("CloudParticleFilter", (CloudParticleFilter,), {"stack_class": stack})
