"""Fisher information and Cramér-Rao lower bounds for observations in independent Gaussian noise (000 eq. 14-17).

For M = G(P) + W with W ~ N(0, diag(σ²)) (000 eq. 14) and σ² independent of P, the Fisher information is

    F = Jᵀ diag(1/σ²) J,   J = ∂G/∂P                                        (000 eq. 17)

and the CRLB is var(P̂_m) ≥ (F⁻¹)_mm (000 eq. 15). 000 eq. (17) prints a leading minus sign: that is a typo
(it would make F negative semi-definite; the (16) form E[∇ ln p ∇ ln pᵀ] is positive semi-definite). This module
computes the constant-variance bound only: where σ² depends on P (signal shot noise), the extra term
½ tr(C⁻¹ ∂C/∂P_i C⁻¹ ∂C/∂P_j) is not included (000 does not include it either; 000 samples σ_w² per step).

Rank / conditioning rule of :func:`crlb`: with λ the eigenvalues of the symmetric F, an eigenvalue counts as zero
when λ ≤ ``rcond`` · λ_max (default ``rcond`` = 1e-12, i.e. a condition number above 1e12, where the inverse
has lost about 4 of double precision's 16 digits). F is singular when fewer than p eigenvalues survive; the
error message gives the numerical rank. Eigenvalues below −1e-8 · λ_max mean F is not a Fisher information.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import MeasurementError, SingularGeometryError, as_real_array, require_finite, require_positive

__all__ = ["DEFAULT_RCOND", "MIN_INVERTIBLE", "SingularGeometryError", "crlb", "crlb_std", "fim_rank",
           "fisher_information", "fused_fisher_information", "position_crlb_std"]

DEFAULT_RCOND = 1e-12
"""Relative eigenvalue threshold of the rank check: λ ≤ DEFAULT_RCOND · λ_max counts as zero."""

MIN_INVERTIBLE = 1.0 / np.finfo(float).max
"""Smallest eigenvalue (or variance) whose reciprocal is finite in double precision (≈ 5.6e-309): below it the
inverse overflows, so such an eigenvalue counts as zero whatever ``rcond`` says (the rank check is scale-aware)."""

_SYMMETRY_RTOL = 1e-9
_PSD_RTOL = 1e-8


def fisher_information(J, variances) -> np.ndarray:
    """F = Jᵀ diag(1/σ²) J, 000 eq. (17) without its sign typo.

    Parameters
    ----------
    J : array_like, (m, p) or (n, m, p)
        Jacobian ∂G/∂P of m observations with respect to p parameters [obs unit / param unit].
    variances : array_like, (m,) or (n, m) [obs unit²]
        σ_w² of each observation (finite, > 0); (m,) broadcasts over a stack of Jacobians.

    Returns
    -------
    ndarray, (p, p) or (n, p, p) [1 / param unit²]
        Symmetric positive semi-definite Fisher information.
    """
    J = require_finite("J", J)
    if J.ndim not in (2, 3):
        raise MeasurementError(f"J must have shape (m, p) or (n, m, p), got shape {J.shape}")
    var = as_real_array("variances", variances)
    try:
        var = np.broadcast_to(var, J.shape[:-1])
    except ValueError:
        raise MeasurementError(f"variances must have shape {J.shape[-2:-1]} or {J.shape[:-1]} to match J of shape "
                               f"{J.shape}, got shape {var.shape}") from None
    require_positive("variances", var)
    small = var < MIN_INVERTIBLE
    if np.any(small):
        raise MeasurementError(f"variances must be >= {MIN_INVERTIBLE:.3g} (1/σ² must be finite), got "
                               f"{float(var[small].ravel()[0])!r}")
    F = np.einsum("...hm,...h,...hn->...mn", J, 1.0 / var, J)
    if not np.all(np.isfinite(F)):
        raise MeasurementError(f"J and variances give a Fisher information Jᵀ diag(1/σ²) J that overflows (max |J| = "
                               f"{float(np.max(np.abs(J)))!r}, min variance = {float(np.min(var))!r}); every "
                               f"|J|² / σ² must stay below {np.finfo(float).max:.3g}")
    return 0.5 * (F + np.swapaxes(F, -1, -2))


def _as_fim(F, name: str = "F") -> np.ndarray:
    F = require_finite(name, F)
    if F.ndim not in (2, 3) or F.shape[-1] != F.shape[-2]:
        raise MeasurementError(f"{name} must have shape (p, p) or (n, p, p), got shape {F.shape}")
    scale = np.max(np.abs(F), axis=(-2, -1), keepdims=True)
    asym = np.max(np.abs(F - np.swapaxes(F, -1, -2)), axis=(-2, -1), keepdims=True)
    if np.any(asym > _SYMMETRY_RTOL * scale):
        worst = float(np.max(asym / np.where(scale > 0, scale, 1.0)))
        raise MeasurementError(f"{name} must be symmetric: max |F − Fᵀ| / max |F| = {worst:.3g} > "
                               f"{_SYMMETRY_RTOL:g}")
    return 0.5 * (F + np.swapaxes(F, -1, -2))


def _rank_from_eigenvalues(w: np.ndarray, rcond: float) -> np.ndarray:
    wmax = w[..., -1]
    keep = (w > rcond * np.maximum(wmax, 0.0)[..., None]) & (w >= MIN_INVERTIBLE)
    return np.sum(keep, axis=-1) * (wmax > 0)


def fim_rank(F, rcond: float = DEFAULT_RCOND):
    """Numerical rank of a Fisher information: the number of eigenvalues > ``rcond`` · λ_max.

    Parameters
    ----------
    F : array_like, (p, p) or (n, p, p)
        Symmetric Fisher information.
    rcond : float
        Relative eigenvalue threshold (see the module docstring).

    Returns
    -------
    int or ndarray of int, (n,)
    """
    require_positive("rcond", rcond)
    F = _as_fim(F)
    rank = _rank_from_eigenvalues(np.linalg.eigvalsh(F), rcond)
    return int(rank) if F.ndim == 2 else rank


def crlb(F, rcond: float = DEFAULT_RCOND) -> np.ndarray:
    """CRLB matrix F⁻¹ (000 eq. 15), refusing rank-deficient or ill-conditioned F.

    Parameters
    ----------
    F : array_like, (p, p) or (n, p, p) [1 / param unit²]
        Symmetric positive semi-definite Fisher information (e.g. from :func:`fisher_information`).
    rcond : float
        Eigenvalues ≤ ``rcond`` · λ_max count as zero (default 1e-12: condition number > 1e12 is singular).

    Returns
    -------
    ndarray, (p, p) or (n, p, p) [param unit²]
        Symmetric positive-definite bound on the estimator covariance.

    Raises
    ------
    SingularGeometryError
        If any F has numerical rank < p (the message gives the rank, the condition number and the step).
    MeasurementError
        If F is not square, not symmetric, not finite, or has clearly negative eigenvalues.
    """
    require_positive("rcond", rcond)
    F = _as_fim(F)
    w, V = np.linalg.eigh(F)
    wmax = w[..., -1]
    if np.any(w[..., 0] < -_PSD_RTOL * np.abs(wmax)):
        k = int(np.argmax((w[..., 0] < -_PSD_RTOL * np.abs(wmax)).ravel()))
        raise MeasurementError(f"F must be positive semi-definite; it has eigenvalues {np.atleast_2d(w)[k].tolist()!r}"
                               + (f" at step {k}" if F.ndim == 3 else ""))
    p = F.shape[-1]
    rank = np.atleast_1d(_rank_from_eigenvalues(w, rcond))
    if np.any(rank < p):
        k = int(np.argmax(rank < p))
        wk = np.atleast_2d(w)[k]
        cond = wk[-1] / wk[0] if wk[0] > 0 else np.inf
        where = f" at step {k} ({int(np.sum(rank < p))} of {rank.size} steps singular)" if F.ndim == 3 else ""
        raise SingularGeometryError(
            f"F is rank-deficient: numerical rank {int(rank[k])} of {p}{where}; condition number {cond:.3g} > "
            f"1/rcond = {1.0 / rcond:.3g} or an eigenvalue below {MIN_INVERTIBLE:.3g} (its inverse overflows); "
            f"no finite CRLB exists")
    with np.errstate(over="ignore", invalid="ignore"):
        C = np.einsum("...ik,...k,...jk->...ij", V, 1.0 / w, V)
    if not np.all(np.isfinite(C)):
        raise SingularGeometryError(f"F is numerically singular: its inverse overflows (smallest eigenvalue "
                                    f"{float(np.min(w))!r}); no finite CRLB exists")
    return 0.5 * (C + np.swapaxes(C, -1, -2))


def crlb_std(F, rcond: float = DEFAULT_RCOND) -> np.ndarray:
    """√diag(F⁻¹) [param unit], shape (p,) or (n, p): the bound on each parameter's standard deviation."""
    return np.sqrt(np.diagonal(crlb(F, rcond), axis1=-2, axis2=-1))


def position_crlb_std(model, P, variances, rcond: float = DEFAULT_RCOND) -> np.ndarray:
    """√CRLB of every parameter of ``model`` at P for observation variances σ².

    Parameters
    ----------
    model : measurement.geometry.ObservationModel
        e.g. ``RToF(L)``.
    P : array_like, (p,) or (n, p) [m]
        True parameters (paper ordering, ``model.parameter_names``).
    variances : array_like, (m,) or (n, m) [obs unit²]
        σ_w² per observation (``model.observation_names``).

    Returns
    -------
    ndarray, (p,) or (n, p) [m]
    """
    return crlb_std(fisher_information(model.jacobian(P), variances), rcond)


def fused_fisher_information(fims: Sequence) -> np.ndarray:
    """Fisher information of several independent methods observing the same parameter vector: Σ_k F_k.

    With independent noise the log-likelihoods add, so the FIMs add; F_sum − F_k = Σ_{l≠k} F_l is positive
    semi-definite, hence CRLB_sum ≤ CRLB_k (Loewner order) for every method k.

    Parameters
    ----------
    fims : sequence of array_like, each (p, p) or (n, p, p)
        FIMs on the same parameter vector (same shapes), e.g. RToF and AoA2, both on [x11, y11, x12, y12].

    Returns
    -------
    ndarray, (p, p) or (n, p, p)
    """
    mats = [_as_fim(F, f"fims[{k}]") for k, F in enumerate(fims)]
    if not mats:
        raise MeasurementError("fims must hold at least one Fisher information, got an empty sequence")
    shapes = {F.shape for F in mats}
    if len(shapes) != 1:
        raise MeasurementError(f"fims must all have the same shape (same parameter vector), got shapes "
                               f"{[F.shape for F in mats]}")
    return np.sum(mats, axis=0)
