"""The pieces of the particle filter's update (:mod:`tracking.filters.particle`): systematic resampling, the effective
sample size, the next tempering exponent, a square root of a possibly singular covariance, and the Metropolis-Hastings
move.

Targets (what each piece leaves invariant)
------------------------------------------
The update at step k turns the predicted cloud {x_i, w_i} (prior π₀) into the posterior ∝ ℓ(z | x) π₀(x), with the
Gaussian likelihood of the step's R, ℓ(z | x) = N(z; h(x), R) (angles of z − h(x) wrapped). It goes through the
tempered targets π_φ ∝ ℓ^φ π₀, 0 = φ₀ < φ₁ < … < φ_J = 1 (progressive correction, Oudjane & Musso 2000; tempered SMC,
Del Moral, Doucet & Jasra 2006): reweighting by ℓ^{φ_j − φ_{j−1}} is exact importance sampling from π_{φ_{j−1}} to
π_{φ_j}; the increment is the largest that keeps the effective sample size at least ``ess_fraction`` N
(:func:`next_exponent`), so a likelihood far narrower than the cloud (AoA1's lens bearings, 65 µrad at 5 m) is taken
in several steps instead of one that leaves a single particle.

Resampling (:func:`systematic_resample`) leaves the weighted law unchanged in expectation but duplicates particles;
the move (:func:`metropolis_move`) restores diversity: a Gaussian random walk x' = x + s L ε (L Lᵀ the resampled
cloud's covariance, s = 2.38/√r for its rank r, Roberts & Rosenthal 2001), accepted with probability
min(1, π_φ(x') / π_φ(x)). The proposal is symmetric, so the kernel satisfies detailed balance for π_φ and leaves it
invariant; the weights stay equal. In :mod:`tracking.filters.particle` the prior π₀ is the Gaussian N(x⁻, P⁻) of the
prediction (its density is exact, not an approximation of a cloud) in whitened coordinates, so π_φ ∝ ℓ^φ N(0, I).
P⁻ is singular where the model makes some states exact functions of others (the delayed-state clones,
:mod:`tracking.models.delayed`): the density is then the one on the affine span x⁻ + range(P⁻), in which the cloud
and every proposal lie (:func:`covariance_factor`).
"""

from __future__ import annotations

import numpy as np

RANK_TOLERANCE = 1e-10
"""Eigenvalues of the correlation matrix below this are the exactly-determined directions of a covariance."""


def systematic_resample(weights: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Indices of a systematic resample (one uniform offset, N strata of width 1/N; Kitagawa 1996).

    filterpy's ``systematic_resample`` draws from numpy's global generator; this one takes ``rng``.

    Parameters
    ----------
    weights : (N,)
        Normalised weights (sum 1).
    rng : numpy.random.Generator

    Returns
    -------
    (N,) int
    """
    n = weights.shape[0]
    positions = (rng.random() + np.arange(n)) / n
    cumulative = np.cumsum(weights)
    cumulative[-1] = 1.0
    return np.searchsorted(cumulative, positions, side="right")


def effective_sample_size(weights: np.ndarray) -> float:
    """ESS = 1 / Σ wᵢ² of normalised weights."""
    return float(1.0 / np.dot(weights, weights))


def normalised(log_w: np.ndarray) -> np.ndarray:
    """exp(log w) / Σ exp(log w), computed from the largest entry (no overflow)."""
    w = np.exp(log_w - np.max(log_w))
    return w / w.sum()


def next_exponent(log_w: np.ndarray, loglik: np.ndarray, phi: float, ess_fraction: float) -> float:
    """The next tempering exponent φ' ∈ (φ, 1]: 1 if the weights w ℓ^{1−φ} keep ESS ≥ ``ess_fraction`` N, else the
    largest increment found with ESS ≥ that by 24 bisections of log δ over [1e-16 (1 − φ), 1 − φ] (to a factor
    exp(36.8 / 2²⁴) ≈ 1 + 2e-6: the increment needed by a very wide prior is many orders of magnitude below 1, so
    the search is on its logarithm; any φ' is exact importance sampling, the precision only decides how close the
    ESS comes to its target)."""
    n = log_w.shape[0]
    target = ess_fraction * n

    def ess(delta):
        return effective_sample_size(normalised(log_w + delta * loglik))

    span = 1.0 - phi
    if ess(span) >= target:
        return 1.0
    lo, hi = np.log(1e-16 * span), np.log(span)
    if ess(np.exp(lo)) < target:
        return phi + np.exp(lo)
    for _ in range(24):
        mid = 0.5 * (lo + hi)
        if ess(np.exp(mid)) >= target:
            lo = mid
        else:
            hi = mid
    return phi + float(np.exp(lo))


def covariance_factor(P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, A⁺) with A Aᵀ = P on range(P) and A⁺ A = I_r: A = D V Λ^{1/2} from the eigen-decomposition of the
    correlation matrix D⁻¹ P D⁻¹ (D = diag(P)^{1/2}, so the rank test does not depend on the units), keeping the
    eigenvalues above :data:`RANK_TOLERANCE` times the largest. A⁺ = Λ^{−1/2} Vᵀ D⁻¹ whitens: u = A⁺ (x − m) is
    N(0, I_r) under N(m, P).

    Parameters
    ----------
    P : (n, n) symmetric positive semi-definite

    Returns
    -------
    A : (n, r), A⁺ : (r, n)
    """
    d = np.sqrt(np.maximum(np.diagonal(P), 0.0))
    live = d > 0
    scale = np.where(live, d, 1.0)
    C = P / scale[:, None] / scale[None, :]
    lam, V = np.linalg.eigh(0.5 * (C + C.T))
    keep = lam > RANK_TOLERANCE * max(float(lam[-1]), np.finfo(float).tiny)
    lam, V = lam[keep], V[:, keep]
    V = V * live[:, None]
    A = scale[:, None] * V * np.sqrt(lam)
    A_plus = (V / np.sqrt(lam)).T / scale[None, :]
    return A, A_plus


def metropolis_move(X: np.ndarray, log_target, moves: int, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """``moves`` random-walk Metropolis-Hastings steps on every particle (module docstring: the kernel leaves the
    density ∝ exp(``log_target``) invariant).

    Parameters
    ----------
    X : (N, n)
        An equally weighted cloud (just resampled).
    log_target : callable
        (N, n) → (N,) log density up to a constant; −inf outside its support.
    moves : int
        Number of MH steps (>= 1).
    rng : numpy.random.Generator

    Returns
    -------
    X : (N, n)
        The moved cloud.
    acceptance : float
        Mean acceptance rate over the steps.
    """
    mean = X.mean(axis=0)
    A, _ = covariance_factor((X - mean).T @ (X - mean) / max(X.shape[0] - 1, 1))
    r = A.shape[1]
    step = 2.38 / np.sqrt(max(r, 1)) * A.T
    current = log_target(X)
    accepted = 0.0
    for _ in range(moves):
        proposal = X + rng.standard_normal((X.shape[0], r)) @ step
        candidate = log_target(proposal)
        ok = np.log(rng.random(X.shape[0])) < candidate - current
        X = np.where(ok[:, None], proposal, X)
        current = np.where(ok, candidate, current)
        accepted += float(np.mean(ok))
    return X, accepted / moves
