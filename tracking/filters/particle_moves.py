"""The pieces of the particle filter's update (:mod:`tracking.filters.particle`) on stacks of r runs × N particles:
systematic resampling, the effective sample size, the next tempering exponent, a square root of a possibly singular
covariance, the Metropolis-Hastings move and the regression moments.

Every function works run by run along a leading axis (its numbers for one run do not depend on the other runs of
the stack: one LAPACK call or one reduction per run); the random draws are made by the caller, one generator per
run, so that a run's stream is the same whatever stack it is computed in.

Targets (what each piece leaves invariant)
------------------------------------------
The update at step k turns the predicted Gaussian N(x⁻, P⁻) (prior π₀) into the posterior ∝ ℓ(z | x) π₀(x), with
the Gaussian likelihood of the step's R, ℓ(z | x) = N(z; h(x), R) (angles of z − h(x) wrapped). It goes through
the tempered targets π_φ ∝ ℓ^φ π₀, 0 = φ₀ < φ₁ < … < φ_J = 1 (progressive correction, Oudjane & Musso 2000;
tempered SMC, Del Moral, Doucet & Jasra 2006): reweighting by ℓ^{φ_j − φ_{j−1}} is exact importance sampling from
π_{φ_{j−1}} to π_{φ_j}; each increment is the largest that keeps the effective sample size at least
``ess_fraction`` N (:func:`next_exponent`), so a likelihood far narrower than the prior (AoA1's lens bearings,
65 µrad at 5 m) is taken in several steps instead of one that leaves a single particle.

Resampling (:func:`systematic_resample`, Kitagawa 1996) leaves the weighted law unchanged in expectation but
duplicates particles; the move (:func:`metropolis_move`) restores diversity: a Gaussian random walk
u' = u + s L ε (L Lᵀ the resampled cloud's covariance, s = 2.38/√n, Roberts & Rosenthal 2001), accepted with
probability min(1, π_φ(u') / π_φ(u)). The proposal is symmetric, so the kernel satisfies detailed balance for π_φ and
leaves it invariant; the weights stay equal. This is the move that keeps states without process noise (x11, the
velocities, the heading in matched studies) and weakly observed ones alive: it never shrinks the cloud below the
target's spread, unlike a bootstrap filter's copies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RANK_TOLERANCE = 1e-10
"""Eigenvalues of the correlation matrix below this (relative to the largest) are the exactly-determined
directions of a covariance (the delayed-state clones)."""

ESS_FRACTION = 0.5
"""Each tempering increment keeps ESS ≥ this × N."""

RESAMPLE_FRACTION = 0.5
"""Resample (and move) after the last increment when its ESS is below this × N."""

MH_MOVES = 5
"""Metropolis-Hastings steps after each resampling."""

MAX_STAGES = 60
"""Tempering increments per update at most; the last takes the rest of the exponent at once (a prior so wrong
that 60 increments at ESS = N/2 do not reach φ = 1 would otherwise advance by the search's floor, 1e-16)."""

BISECTIONS = 16
"""Bisections of log δ in :func:`next_exponent` (to a factor exp(36.8 / 2¹⁶) ≈ 1 + 6e-4 of the increment: any
increment is exact importance sampling, the precision only sets how close the ESS comes to its target)."""


def systematic_resample(weights: np.ndarray, uniforms: np.ndarray) -> np.ndarray:
    """Indices of a systematic resample per run (one uniform offset, N strata of width 1/N; Kitagawa 1996), the
    same indices as filterpy's ``systematic_resample`` given the same uniform.

    Parameters
    ----------
    weights : (r, N)
        Normalised weights (each row sums to 1).
    uniforms : (r,)
        One U(0, 1) draw per run (each run's own generator).

    Returns
    -------
    (r, N) int
    """
    r, n = weights.shape
    positions = (uniforms[:, None] + np.arange(n)) / n
    cumulative = np.cumsum(weights, axis=1)
    cumulative[:, -1] = 1.0                      # rounding must not leave the last stratum without a particle
    out = np.empty((r, n), dtype=np.intp)
    for i in range(r):                           # searchsorted is one-dimensional; one call per run
        out[i] = np.searchsorted(cumulative[i], positions[i], side="right")
    return np.minimum(out, n - 1)


def normalised(log_w: np.ndarray) -> np.ndarray:
    """exp(log w) / Σ exp(log w) along the last axis, from its largest entry (no overflow)."""
    w = np.exp(log_w - np.max(log_w, axis=-1, keepdims=True))
    return w / w.sum(axis=-1, keepdims=True)


def effective_sample_size(weights: np.ndarray) -> np.ndarray:
    """ESS = 1 / Σ wᵢ² of normalised weights (…, N) → (…)."""
    return 1.0 / np.einsum("...n,...n->...", weights, weights)


def next_exponent(log_w: np.ndarray, loglik: np.ndarray, phi: np.ndarray, ess_fraction: float) -> np.ndarray:
    """The next tempering exponent φ' ∈ (φ, 1] per run: 1 where the weights w ℓ^{1−φ} keep ESS ≥ ``ess_fraction``
    N, else the largest increment found with ESS ≥ that by :data:`BISECTIONS` bisections of log δ over
    [1e-16 (1 − φ), 1 − φ] (the increment a very wide prior needs is many orders of magnitude below 1, so the search
    is on its logarithm), run by run on the runs whose full increment falls short.

    Parameters
    ----------
    log_w, loglik : (r, N)
    phi : (r,) current exponents, < 1
    """
    target = ess_fraction * log_w.shape[1]

    def ess(lw, ll, delta):
        return effective_sample_size(normalised(lw + delta[:, None] * ll))

    span = 1.0 - phi
    out = np.ones_like(phi)
    todo = np.flatnonzero(ess(log_w, loglik, span) < target)
    if not todo.size:
        return out
    lw, ll, span = log_w[todo], loglik[todo], span[todo]     # the search on the runs that need it only
    lo, hi = np.log(1e-16 * span), np.log(span)
    for _ in range(BISECTIONS):                  # lo stays at the floor where even the floor's ESS is below target
        mid = 0.5 * (lo + hi)
        ok = ess(lw, ll, np.exp(mid)) >= target
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    out[todo] = phi[todo] + np.exp(lo)
    return out


def covariance_factor(P: np.ndarray) -> np.ndarray:
    """A (r, n, n) with A Aᵀ = P on range(P) and zero columns for the exactly-determined directions: A = D V Λ^{1/2}
    from the eigen-decomposition of the correlation matrix D⁻¹ P D⁻¹ (D = diag(P)^{1/2}, so the rank test does not
    depend on the units), eigenvalues below :data:`RANK_TOLERANCE` times the largest set to zero. u ~ N(0, I_n)
    gives x = m + A u ~ N(m, P) exactly on the affine span m + range(P), in which the clones of a delayed state stay
    exact functions of the current state.

    Parameters
    ----------
    P : (r, n, n) symmetric positive semi-definite
    """
    d = np.sqrt(np.maximum(np.diagonal(P, axis1=1, axis2=2), 0.0))
    live = d > 0
    scale = np.where(live, d, 1.0)
    C = P / scale[:, :, None] / scale[:, None, :]
    lam, V = np.linalg.eigh(0.5 * (C + C.swapaxes(1, 2)))
    top = np.maximum(lam[:, -1:], np.finfo(float).tiny)
    lam = np.where(lam > RANK_TOLERANCE * top, lam, 0.0)
    V = V * live[:, :, None]
    return scale[:, :, None] * V * np.sqrt(lam)[:, None, :]


def metropolis_move(U: np.ndarray, current: np.ndarray, log_target, normals: np.ndarray, uniforms: np.ndarray):
    """Random-walk Metropolis-Hastings steps on every particle of every run (module docstring: the kernel leaves
    the density ∝ exp(``log_target``) invariant).

    Parameters
    ----------
    U : (r, N, n)
        Equally weighted clouds (just resampled).
    current : (r, N)
        ``log_target(U)``.
    log_target : callable
        (r, N, n) → (r, N) log density up to a constant.
    normals : (moves, r, N, n)
        N(0, 1) draws of the proposals (each run's own generator).
    uniforms : (moves, r, N)
        U(0, 1) draws of the acceptance tests.

    Returns
    -------
    U : (r, N, n), current : (r, N), acceptance : (r,) mean acceptance rate over the steps
    """
    mean = U.mean(axis=1, keepdims=True)
    d = U - mean
    cov = d.swapaxes(1, 2) @ d / max(U.shape[1] - 1, 1)
    step = (2.38 / np.sqrt(U.shape[2])) * covariance_factor(cov).swapaxes(1, 2)
    accepted = np.zeros(U.shape[0])
    for eps, uni in zip(normals, uniforms):
        proposal = U + eps @ step
        candidate = log_target(proposal)
        ok = np.log(uni) < candidate - current
        U = np.where(ok[:, :, None], proposal, U)
        current = np.where(ok, candidate, current)
        accepted += ok.mean(axis=1)
    return U, current, accepted / max(len(normals), 1)


def regression_moments(U: np.ndarray, w: np.ndarray, g: np.ndarray, step: float = 0.0):
    """Posterior mean and covariance in the whitened prior coordinates (prior N(0, I)) from posterior samples uᵢ
    (weights wᵢ) and the gradients gᵢ = ∇ log ℓ(uᵢ), by Stein's identities, run by run.

    With ū_s = Σ wᵢ uᵢ, C_s = Σ wᵢ (uᵢ − ū_s)(uᵢ − ū_s)ᵀ, M = Σ wᵢ gᵢ (uᵢ − ū_s)ᵀ and ḡ = Σ wᵢ gᵢ::

        J = −sym(M C_s⁻¹),   C = (I + J)⁻¹,   ū = C (ḡ + J ū_s).

    ``step`` > 0: g are forward differences with that step, whose error on the quadratic part of log ℓ is the
    constant −(step/2) diag J; it cancels in M and is added back to ḡ.

    Stein's identities for the exact posterior π ∝ ℓ N(0, I) give E_π[g] = ū and Cov_π = I + E_π[g (u − ū)ᵀ], so
    the estimator is consistent. On a linear-Gaussian model g = b − J u exactly, so M C_s⁻¹ = −J and ḡ + J ū_s = b
    for *any* sample: C, ū are the Kalman filter's to rounding. A direction the likelihood does not see has g = 0
    along it, so its variance is exactly the prior's — where the plain sample covariance would re-estimate it from
    N particles at every step, a random walk that resampling biases down (the collapse of a bootstrap filter on the
    states without process noise).

    Parameters
    ----------
    U, g : (r, N, n)
    w : (r, N) normalised weights

    Returns
    -------
    mean : (r, n), C : (r, n, n)
    """
    n = U.shape[2]
    mean_s = np.einsum("rn,rnx->rx", w, U)
    d = U - mean_s[:, None, :]
    wd = d * w[:, :, None]
    C_s = wd.swapaxes(1, 2) @ d                  # the same weighting as M, so that M C_s⁻¹ = −J exactly
    M = g.swapaxes(1, 2) @ wd
    G = np.linalg.solve(C_s, M.swapaxes(1, 2)).swapaxes(1, 2)
    J = -0.5 * (G + G.swapaxes(1, 2))
    lam, V = np.linalg.eigh(np.eye(n) + J)
    lam = np.maximum(lam, 1e-12 * np.maximum(lam[:, -1:], 1.0))
    C = (V / lam[:, None, :]) @ V.swapaxes(1, 2)
    gbar = np.einsum("rn,rnx->rx", w, g)
    rhs = gbar + 0.5 * step * np.diagonal(J, axis1=1, axis2=2) + (J @ mean_s[:, :, None])[:, :, 0]
    mean = (C @ rhs[:, :, None])[:, :, 0]
    return mean, 0.5 * (C + C.swapaxes(1, 2))


@dataclass(frozen=True)
class TemperedCloud:
    """The result of :func:`tempered_resample_move` for r runs of N particles.

    Attributes
    ----------
    U : (r, N, nx)
        The particles after the last increment (moved where a run resampled).
    log_w : (r, N)
        Their log weights (not normalised; equal after a resampling).
    loglik : (r, N)
        log ℓ at each particle.
    stages : (r,) int
        Tempering increments taken.
    acceptance : (r,)
        Mean acceptance rate of the run's moves (NaN: no move).
    resamples : (r,) int
        Resamplings (each followed by :data:`MH_MOVES` moves).
    """

    U: np.ndarray
    log_w: np.ndarray
    loglik: np.ndarray
    stages: np.ndarray
    acceptance: np.ndarray
    resamples: np.ndarray


def tempered_resample_move(U: np.ndarray, log_w: np.ndarray, ll: np.ndarray, loglik, generators,
                           carried=()) -> TemperedCloud:
    """The tempered update of r runs' weighted clouds in whitened coordinates (module docstring, "Targets"): from
    φ = 0 to 1 in the increments :func:`next_exponent` chooses (ESS ≥ :data:`ESS_FRACTION` N, at most
    :data:`MAX_STAGES`); after every intermediate increment, and after the last when its ESS is below
    :data:`RESAMPLE_FRACTION` N, :func:`systematic_resample` and :data:`MH_MOVES` steps of :func:`metropolis_move`
    for ℓ^φ N(0, I).

    Parameters
    ----------
    U : (r, N, nx)
        The particles, whitened (prior N(0, I) in the moves' target).
    log_w : (r, N)
        Their log weights at φ = 0 (updated in place).
    ll : (r, N)
        log ℓ at U (updated in place).
    loglik : callable (V (k, N, nx), positions (k,)) -> (k, N)
        log ℓ of particles V of the runs at those positions of the stack.
    generators : sequence of r numpy.random.Generator
        Each run's; per increment that resamples, each moving run draws, in this order, one uniform (the
        resampling), its normals and its uniforms of the moves, so its stream does not depend on the other runs.
    carried : sequence of (r, N, ...) arrays
        Arrays resampled with the particles (in place): what a particle carries besides U (its parent).
    """
    r, N, nx = U.shape
    phi = np.zeros(r)
    stages = np.zeros(r, dtype=int)
    resamples = np.zeros(r, dtype=int)
    acc_sum, acc_n = np.zeros(r), np.zeros(r)
    active = np.arange(r)
    while active.size:
        new = next_exponent(log_w[active], ll[active], phi[active], ESS_FRACTION)
        new[stages[active] >= MAX_STAGES - 1] = 1.0
        log_w[active] += (new - phi[active])[:, None] * ll[active]
        phi[active] = new
        stages[active] += 1
        w = normalised(log_w[active])
        move = (new < 1.0) | (effective_sample_size(w) < RESAMPLE_FRACTION * N)
        if move.any():
            mv = active[move]
            gens = [generators[i] for i in mv.tolist()]
            idx = systematic_resample(w[move], np.array([g.random() for g in gens]))
            for a in carried:
                a[mv] = np.take_along_axis(a[mv], idx.reshape(idx.shape + (1,) * (a.ndim - 2)), axis=1)
            Um = np.take_along_axis(U[mv], idx[:, :, None], axis=1)
            f = phi[mv]

            def target(V, f=f, mv=mv):
                return f[:, None] * loglik(V, mv) - 0.5 * np.einsum("rnx,rnx->rn", V, V)

            draws = [g.standard_normal((MH_MOVES, N, nx)) for g in gens]
            tests = [g.random((MH_MOVES, N)) for g in gens]
            Um, _, acc = metropolis_move(Um, target(Um), target, np.stack(draws, axis=1), np.stack(tests, axis=1))
            U[mv] = Um
            acc_sum[mv] += acc
            acc_n[mv] += 1
            resamples[mv] += 1
            log_w[mv] = -np.log(N)
            ll[mv] = loglik(Um, mv)
        active = active[new < 1.0]
    acceptance = np.where(acc_n > 0, acc_sum / np.maximum(acc_n, 1), np.nan)
    return TemperedCloud(U, log_w, ll, stages, acceptance, resamples)
