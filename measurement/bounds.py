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

Singular F: bounds of the estimable components (:func:`estimable_crlb`, :func:`function_crlb`). Where F is
rank-deficient no unbiased estimator of the whole θ has finite variance, but a function g(θ) = Uᵀθ whose U lies in
the range of F is still estimable, and its CRLB is Uᵀ F⁺ U with F⁺ the Moore-Penrose pseudo-inverse (P. Stoica and
T. L. Marzetta, "Parameter estimation problems with singular information matrices", IEEE Trans. Signal Process.
49(1), 2001). A single parameter θ_i is estimable when e_i is orthogonal to the null space N of F. Numerically:

- the null space N is spanned by the eigenvectors whose eigenvalues the rank rule above counts as zero
  (λ ≤ δ = ``rcond`` · λ_max), and F⁺ = V_r diag(1/λ_r) V_rᵀ over the others (what :func:`crlb` inverts);
- the computed null-space basis is not exact: eigh is backward stable, so it returns the eigenvectors of some
  F + E with ‖E‖ ≲ p · ε · λ_max (ε = 2.2e-16), and by the Davis-Kahan sin θ theorem the computed null space is
  within an angle sin ∠ ≤ ‖E‖ / gap of the exact one, gap = λ_r,min − λ_n,max the distance between the smallest
  retained and the largest dropped eigenvalue. A parameter is estimable when ‖Nᵀ e_i‖ ≤ τ = p · ε · λ_max / gap:
  its component in the null space is what rounding alone leaves in a vector orthogonal to it. Anything larger is a
  real component along a direction the rank rule counts as zero, whose information may be arbitrarily small, so
  its bound is reported as unbounded (NaN): the rule never turns a possibly infinite bound into a number. (A
  tolerance built from ``rcond`` instead, δ / gap with δ = ``rcond`` · λ_max, tends to 1 when a retained eigenvalue
  sits just above δ, and would call a parameter with half its norm in the null space estimable.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .errors import MeasurementError, SingularGeometryError, as_real_array, require_finite, require_positive

__all__ = ["DEFAULT_RCOND", "MIN_INVERTIBLE", "EstimableBound", "SingularGeometryError", "crlb", "crlb_std",
           "estimable_crlb", "estimable_crlb_std", "fim_rank", "fisher_information", "function_crlb",
           "fused_fisher_information", "position_crlb_std"]

DEFAULT_RCOND = 1e-12
"""Relative eigenvalue threshold of the rank check: λ ≤ DEFAULT_RCOND · λ_max counts as zero."""

MIN_INVERTIBLE = 1.0 / np.finfo(float).max
"""Smallest eigenvalue (or variance) whose reciprocal is finite in double precision (≈ 5.6e-309): below it the
inverse overflows, so such an eigenvalue counts as zero whatever ``rcond`` says (the rank check is scale-aware)."""

_EPS = np.finfo(float).eps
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
    if F.shape[-1] == 0:
        # numpy's reductions below would fail with an anonymous ValueError; a bound on no parameter is no bound
        raise MeasurementError(f"{name} must have shape (p, p) or (n, p, p) with p >= 1 parameters, got shape "
                               f"{F.shape}")
    scale = np.max(np.abs(F), axis=(-2, -1), keepdims=True)
    asym = np.max(np.abs(F - np.swapaxes(F, -1, -2)), axis=(-2, -1), keepdims=True)
    if np.any(asym > _SYMMETRY_RTOL * scale):
        worst = float(np.max(asym / np.where(scale > 0, scale, 1.0)))
        raise MeasurementError(f"{name} must be symmetric: max |F − Fᵀ| / max |F| = {worst:.3g} > "
                               f"{_SYMMETRY_RTOL:g}")
    return 0.5 * (F + np.swapaxes(F, -1, -2))


def _require_psd(w: np.ndarray, ndim: int) -> None:
    wmax = w[..., -1]
    if np.any(w[..., 0] < -_PSD_RTOL * np.abs(wmax)):
        k = int(np.argmax((w[..., 0] < -_PSD_RTOL * np.abs(wmax)).ravel()))
        raise MeasurementError(f"F must be positive semi-definite; it has eigenvalues {np.atleast_2d(w)[k].tolist()!r}"
                               + (f" at step {k}" if ndim == 3 else ""))


def _keep_mask(w: np.ndarray, rcond: float) -> np.ndarray:
    """Eigenvalues the rank rule keeps (the complement spans the null space), same shape as ``w``."""
    wmax = w[..., -1]
    return (w > rcond * np.maximum(wmax, 0.0)[..., None]) & (w >= MIN_INVERTIBLE) & (wmax > 0)[..., None]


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
    _require_psd(w, F.ndim)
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


@dataclass(frozen=True)
class EstimableBound:
    """CRLB of the estimable components of a possibly singular Fisher information (:func:`estimable_crlb`).

    Attributes
    ----------
    crlb : ndarray, (p, p) or (n, p, p) [param unit²]
        F⁻¹ where F has full rank (exactly :func:`crlb`); F⁺ where it is singular, with NaN in the rows and columns of
        the parameters that are not estimable (entry (i, j) bounds the covariance of θ̂_i, θ̂_j when both are).
    estimable : ndarray of bool, (p,) or (n, p)
        θ_i orthogonal to the null space of F within ``tolerance`` (all True at full rank).
    rank : int or ndarray of int, (n,)
        Numerical rank (:func:`fim_rank`).
    tolerance : float or ndarray, (n,)
        τ = p · ε · λ_max / (λ_r,min − λ_n,max), the largest ‖Nᵀ e_i‖ of an estimable θ_i (0 at full rank; at rank 0
        nothing is estimable).
    leak : ndarray, (p,) or (n, p)
        ‖Nᵀ e_i‖, the norm of each parameter's component in the numerical null space (0 at full rank).
    """

    crlb: np.ndarray
    estimable: np.ndarray
    rank: np.ndarray
    tolerance: np.ndarray
    leak: np.ndarray


def _pseudo_inverse_parts(F: np.ndarray, rcond: float):
    """For a stack of singular F (n, p, p): F⁺, the null-space leak ‖Nᵀ e_i‖ (n, p) and τ (n,)."""
    w, V = np.linalg.eigh(F)
    _require_psd(w, 3)
    keep = _keep_mask(w, rcond)
    inv_w = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    Fp = np.einsum("...ik,...k,...jk->...ij", V, inv_w, V)
    leak = np.sqrt(np.einsum("...ik,...k->...i", V * V, (~keep).astype(float)))
    wmin_kept = np.min(np.where(keep, w, np.inf), axis=-1)
    wmax_null = np.max(np.where(keep, -np.inf, np.maximum(w, 0.0)), axis=-1)
    gap = wmin_kept - wmax_null
    p = F.shape[-1]
    with np.errstate(divide="ignore", invalid="ignore"):
        tol = np.where(np.isfinite(gap) & (gap > 0), p * _EPS * np.maximum(w[..., -1], 0.0) / gap, 0.0)
    return 0.5 * (Fp + np.swapaxes(Fp, -1, -2)), leak, tol


def estimable_crlb(F, rcond: float = DEFAULT_RCOND) -> EstimableBound:
    """CRLB of every parameter that is estimable: F⁻¹ at full rank, F⁺ restricted to the estimable ones otherwise.

    Stoica & Marzetta (2001): for g(θ) = Uᵀθ with U in the range of F the CRLB is Uᵀ F⁺ U; with U = e_i this bounds
    var(θ̂_i) by (F⁺)_ii. The null space and the estimability tolerance follow the rank rule (module docstring).

    Parameters
    ----------
    F : array_like, (p, p) or (n, p, p) [1 / param unit²]
        Symmetric positive semi-definite Fisher information.
    rcond : float
        Eigenvalues ≤ ``rcond`` · λ_max count as zero (as in :func:`crlb`).

    Returns
    -------
    EstimableBound
        Full-rank steps carry exactly :func:`crlb`'s F⁻¹ (same arithmetic, bit for bit).
    """
    require_positive("rcond", rcond)
    F = _as_fim(F)
    stack = F if F.ndim == 3 else F[None]
    n, p = stack.shape[0], stack.shape[-1]
    rank = np.atleast_1d(fim_rank(stack, rcond))
    full = rank == p
    C = np.full((n, p, p), np.nan)
    estimable = np.ones((n, p), dtype=bool)
    tol = np.zeros(n)
    leak = np.zeros((n, p))
    if np.any(full):
        C[full] = crlb(stack[full], rcond)
    if np.any(~full):
        Fp, lk, tl = _pseudo_inverse_parts(stack[~full], rcond)
        est = (lk <= tl[:, None]) & (rank[~full] > 0)[:, None]      # rank 0: gap undefined, tolerance 0
        both = est[:, :, None] & est[:, None, :]
        C[~full] = np.where(both, Fp, np.nan)
        estimable[~full], tol[~full], leak[~full] = est, tl, lk
    if F.ndim == 2:
        return EstimableBound(crlb=C[0], estimable=estimable[0], rank=int(rank[0]), tolerance=float(tol[0]),
                              leak=leak[0])
    return EstimableBound(crlb=C, estimable=estimable, rank=rank, tolerance=tol, leak=leak)


def estimable_crlb_std(F, rcond: float = DEFAULT_RCOND) -> np.ndarray:
    """√diag of :func:`estimable_crlb` [param unit], (p,) or (n, p): NaN for the parameters that are not estimable."""
    return np.sqrt(np.diagonal(estimable_crlb(F, rcond).crlb, axis1=-2, axis2=-1))


def function_crlb(F, U, rcond: float = DEFAULT_RCOND) -> np.ndarray:
    """CRLB of the linear function g(θ) = Uᵀθ: Uᵀ F⁺ U (Stoica & Marzetta 2001), Uᵀ F⁻¹ U at full rank.

    Parameters
    ----------
    F : array_like, (p, p)
        Symmetric positive semi-definite Fisher information.
    U : array_like, (p,) or (p, k)
        Columns u_j of the functions g_j = u_jᵀθ.
    rcond : float
        As in :func:`crlb`.

    Returns
    -------
    ndarray, (k, k) (a (1, 1) array for U of shape (p,))

    Raises
    ------
    SingularGeometryError
        If a column of U has a component in the null space of F above the tolerance τ of the module docstring
        (relative to its norm): that function is not estimable.
    """
    require_positive("rcond", rcond)
    F = _as_fim(F)
    if F.ndim != 2:
        raise MeasurementError(f"F must have shape (p, p), got shape {F.shape}")
    U = require_finite("U", U)
    U = U[:, None] if U.ndim == 1 else U
    if U.ndim != 2 or U.shape[0] != F.shape[0]:
        raise MeasurementError(f"U must have shape ({F.shape[0]},) or ({F.shape[0]}, k), got shape {U.shape}")
    if fim_rank(F, rcond) == F.shape[0]:
        return U.T @ crlb(F, rcond) @ U
    Fp, _, tol = _pseudo_inverse_parts(F[None], rcond)
    w, V = np.linalg.eigh(F)
    N = V[:, ~_keep_mask(w, rcond)]
    norms = np.linalg.norm(U, axis=0)
    rel = np.linalg.norm(N.T @ U, axis=0) / np.where(norms > 0, norms, 1.0)
    if np.any(rel > tol[0]) or fim_rank(F, rcond) == 0:
        j = int(np.argmax(rel))
        raise SingularGeometryError(f"U[:, {j}] is not estimable: its component in the null space of F is "
                                    f"{rel[j]:.3g} of its norm > tolerance {tol[0]:.3g} (p·ε·λ_max / eigenvalue gap)")
    G = U.T @ Fp[0] @ U
    return 0.5 * (G + G.T)
