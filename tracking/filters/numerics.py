"""Numerical safeguards shared by the filters: covariance repair, a robust matrix square root for sigma points,
χ² gate thresholds and the windowed NIS divergence test."""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dpotrf

from tracking.metrics.chi2 import chi2_ppf, chi2_sf


def repair_covariance(P: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    """Nearest-ish symmetric positive-definite matrix: symmetrise, clip eigenvalues at ``floor`` · λ_max."""
    P = 0.5 * (P + P.T)
    w, V = np.linalg.eigh(P)
    top = max(float(w[-1]), np.finfo(float).tiny)
    w = np.maximum(w, floor * top)
    return (V * w) @ V.T


class RobustSqrt:
    """Matrix square root U (upper, Uᵀ U = A) for the sigma points, with a counted, documented fallback.

    1. the upper Cholesky factor by LAPACK ``dpotrf`` (what filterpy's default ``scipy.linalg.cholesky`` computes);
    2. on failure: symmetrise A and retry (``fallbacks`` += 1);
    3. on failure again: clip the eigenvalues of the symmetrised A at ``floor`` · λ_max and return
       diag(√w) Vᵀ (``eigen_clips`` += 1: A was not positive definite).
    """

    def __init__(self, floor: float = 1e-12) -> None:
        self.floor = float(floor)
        self.fallbacks = 0
        self.eigen_clips = 0

    def __call__(self, A: np.ndarray) -> np.ndarray:
        U, info = dpotrf(A, lower=0, clean=1)
        if info == 0:
            return U
        self.fallbacks += 1
        A = 0.5 * (A + A.T)
        U, info = dpotrf(A, lower=0, clean=1)
        if info == 0:
            return U
        self.eigen_clips += 1
        w, V = np.linalg.eigh(A)
        top = max(float(w[-1]), np.finfo(float).tiny)
        w = np.maximum(w, self.floor * top)
        return (V * np.sqrt(w)).T


def gate_thresholds(probability: float | None, m: int) -> np.ndarray:
    """χ²(dof) quantiles at ``probability`` for dof = 0..m (index = dof); +inf everywhere if gating is off."""
    out = np.full(m + 1, np.inf)
    if probability is not None:
        out[1:] = chi2_ppf(probability, np.arange(1, m + 1))
    return out


def nis_divergence(nis: np.ndarray, dof: np.ndarray, window: int, probability: float) -> int:
    """First step where the NIS summed over the last ``window`` attempted updates exceeds its χ² bound, or −1.

    Parameters
    ----------
    nis : (n,)
        NIS per step (NaN where no update was attempted).
    dof : (n,) int
        Its degrees of freedom (0 where no update).
    window : int
        Attempted updates per window.
    probability : float
        Upper-tail probability of the bound: χ²(Σ dof).sf(Σ NIS) < ``probability`` flags divergence.
    """
    attempted = np.flatnonzero(dof > 0)
    if attempted.size < window:
        return -1
    s = np.concatenate([[0.0], np.cumsum(nis[attempted])])
    d = np.concatenate([[0], np.cumsum(dof[attempted])])
    win_nis = s[window:] - s[:-window]
    win_dof = d[window:] - d[:-window]
    bad = chi2_sf(win_nis, win_dof) < probability
    if not np.any(bad):
        return -1
    return int(attempted[window - 1 + int(np.argmax(bad))])
