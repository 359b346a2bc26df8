"""Posterior Cramér-Rao lower bound (PCRLB) of the tracking problem (Tichavský, Muravchik & Nehorai 1998).

For x_{k+1} = f(x_k) + w_k, z_k = h(x_k) + v_k with w_k ~ N(0, Q), v_k ~ N(0, R_k), the information matrix J_k of
the posterior bound E[(x̂_k − x_k)(x̂_k − x_k)ᵀ] ≥ J_k⁻¹ obeys (Tichavský et al. 1998, eq. 21)

    J_{k+1} = D22_k − D21_k (J_k + D11_k)⁻¹ D12_k,
    D11 = E[F̃ᵀ Q⁻¹ F̃],  D12 = D21ᵀ = −E[F̃ᵀ] Q⁻¹,  D22 = Q⁻¹ + E[H̃ᵀ R⁻¹ H̃]

with F̃ = ∂f/∂x and H̃ = ∂h/∂x at the true state. For the linear process of :mod:`tracking.models.vehicle` (F̃ = F
constant)
the matrix-inversion lemma turns this into the covariance form used here, which also holds for a singular Q
(e.g. q_yaw = 0):

    J_{k+1} = (Q + F J_k⁻¹ Fᵀ)⁻¹ + J_z,k+1,    J_z,k = E[H̃_kᵀ R_k⁻¹ H̃_k].

J_z,k is the per-step measurement information, evaluated on the truth with the time-varying R_k = diag(σ_w²) of
that step (:func:`tracking.methods.information.measurement_information`); a step without a valid measurement
(predict-only) adds none. The expectation over the truth is approximated by the truth of the run (a conditional
bound) or by the average over the Monte Carlo truths (pass the mean J_z). The recursion starts from the prior
J_0⁻ = P_0⁻¹ and applies J_z,0 at step 0 without a prediction, exactly as :func:`tracking.filters.loop.run_filters`
does, so that on a linear-Gaussian model the bound equals the Kalman filter's covariance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv, dpotrf, dpotri

from tracking.errors import TrackingError
from tracking.filters.structure import CopyPredict, clone_rows


@dataclass(frozen=True)
class PosteriorBound:
    """PCRLB per step.

    Attributes
    ----------
    information : (n, nx, nx)
        J_k.
    bound : (n, nx, nx)
        J_k⁻¹, the bound on the error covariance.
    """

    information: np.ndarray
    bound: np.ndarray

    def std(self, index) -> np.ndarray:
        """√(J_k⁻¹)_ii per step for state index (or indices) ``index``, shape (n,) or (n, len(index))."""
        d = np.diagonal(self.bound, axis1=1, axis2=2)
        return np.sqrt(d[:, index])


def _solve(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, int]:
    """A⁻¹ B by LAPACK dgesv (LU with partial pivoting), without numpy's per-call checks."""
    _, _, x, info = dgesv(A, B)
    if info != 0:
        raise TrackingError(f"singular matrix in the PCRLB recursion (LAPACK dgesv info = {info})")
    return x, info


def _sym_inv(A: np.ndarray) -> np.ndarray:
    """Inverse of a symmetric positive-definite matrix (LAPACK Cholesky dpotrf + dpotri), symmetric."""
    c, info = dpotrf(A, lower=0, clean=0)
    if info == 0:
        inv, info = dpotri(c, lower=0)
        if info == 0:
            return np.triu(inv) + np.triu(inv, 1).T
    Ai = np.linalg.inv(A)                 # not numerically SPD: general inverse, symmetrised
    return 0.5 * (Ai + Ai.T)


def pcrlb(F, Q, P0, Jz) -> PosteriorBound:
    """The PCRLB recursion for a linear-Gaussian process (module docstring).

    Parameters
    ----------
    F : (nx, nx)
        State transition.
    Q : (nx, nx)
        Process noise covariance (positive semi-definite).
    P0 : (nx, nx)
        Prior covariance at step 0 (positive definite).
    Jz : (n, nx, nx)
        Measurement information per step (:func:`tracking.methods.information.measurement_information`).

    Returns
    -------
    PosteriorBound
    """
    try:
        np.linalg.cholesky(np.asarray(P0, dtype=float))
    except np.linalg.LinAlgError:
        raise TrackingError("P0 must be positive definite") from None
    B = pcrlb_covariance(F, Q, P0, Jz)
    J = np.linalg.inv(B)
    return PosteriorBound(information=0.5 * (J + np.swapaxes(J, 1, 2)), bound=B)


def pcrlb_covariance(F, Q, P0, Jz) -> np.ndarray:
    """The bound B_k of :func:`pcrlb` alone, in covariance form, (n, nx, nx).

    B_k = (I + B⁻_k J_z,k)⁻¹ B⁻_k with B⁻_k = F B_{k−1} Fᵀ + Q is (B⁻⁻¹ + J_z)⁻¹ without inverting B⁻, so P0 (and
    B) may be singular: a delayed-state model (:mod:`tracking.models.delayed_state`) has clones that are exact functions
    of the current state. Its information matrix is then not defined; take the bound of the blocks of interest.

    A model with clones (rows of F copying another entry, :func:`tracking.filters.structure.clone_rows`) is
    computed on its structure (:func:`pcrlb_structured`); any other by the dense products above.
    """
    F = np.asarray(F, dtype=float)
    Q = np.asarray(Q, dtype=float)
    P0 = np.asarray(P0, dtype=float)
    Jz = np.asarray(Jz, dtype=float)
    nx = F.shape[0]
    if F.shape != (nx, nx) or Q.shape != (nx, nx) or P0.shape != (nx, nx) or Jz.ndim != 3 or Jz.shape[1:] != (nx, nx):
        raise TrackingError(f"F, Q, P0 must be ({nx}, {nx}) and Jz (n, {nx}, {nx}), got {F.shape}, {Q.shape}, "
                            f"{P0.shape}, {Jz.shape}")
    rows, sources = clone_rows(F, Q)
    if rows.size:
        return pcrlb_structured(CopyPredict(F, Q, rows, sources), P0, Jz)
    n = Jz.shape[0]
    B = np.empty((n, nx, nx))
    eye = np.eye(nx)
    # B_k = (P⁻¹ + J_z)⁻¹ = (I + P J_z)⁻¹ P with P the predicted bound: one linear solve per step
    pred = P0
    FT = F.T
    informative = np.any(Jz != 0, axis=(1, 2)).tolist()
    for k in range(n):
        if k:
            pred = F @ B[k - 1] @ FT + Q
        if informative[k]:
            Bk, _ = _solve(eye + pred @ Jz[k], pred)
            B[k] = 0.5 * (Bk + Bk.T)
        else:                                    # predict-only step: no information
            B[k] = pred
    return B


def pcrlb_structured(predict: CopyPredict, P0: np.ndarray, Jz: np.ndarray) -> np.ndarray:
    """:func:`pcrlb_covariance` with the prediction on F's copy rows (``predict``) and the update on the columns c
    where J_z is nonzero (J_z = E J_c Eᵀ, E the columns c of I). By (I + U V)⁻¹ = I − U (I + V U)⁻¹ V with
    U = B⁻ E, V = J_c Eᵀ,

        B_k = (I + B⁻ J_z)⁻¹ B⁻ = B⁻ − B⁻_{:c} (I + J_c B⁻_cc)⁻¹ J_c B⁻_{c:},

    a solve of |c| unknowns instead of n_x (I + J_c B⁻_cc is singular exactly when I + B⁻ J_z is)."""
    nz = Jz != 0
    informative = nz.any(axis=(1, 2)).tolist()
    cols = np.flatnonzero(nz.any(axis=(0, 1)) | nz.any(axis=(0, 2)))
    Jc = Jz[:, cols][:, :, cols]
    eye = np.eye(cols.size)
    n, nx = Jz.shape[0], Jz.shape[1]
    B = np.empty((n, nx, nx))
    x = np.zeros((1, nx))
    pred = P0
    for k in range(n):
        if k:
            pred = predict(x, B[k - 1:k])[1][0]
        if informative[k]:
            G, _ = _solve(eye + Jc[k] @ pred[np.ix_(cols, cols)], Jc[k] @ pred[cols])
            Bk = pred - pred[:, cols] @ G
            B[k] = 0.5 * (Bk + Bk.T)
        else:                                    # predict-only step: no information
            B[k] = pred
    return B


def pcrlb_batched(F, Q, P0, Jz) -> list[PosteriorBound]:
    """:func:`pcrlb` for B runs of one process model at once: the same recursion on (B, nx, nx) stacks (one
    stacked LU solve per step), one :class:`PosteriorBound` per run, equal to :func:`pcrlb` run by run to rounding.

    Parameters
    ----------
    F, Q : (nx, nx)
    P0 : (B, nx, nx)
    Jz : (B, n, nx, nx)
    """
    F = np.asarray(F, dtype=float)
    Q = np.asarray(Q, dtype=float)
    P0 = np.asarray(P0, dtype=float)
    Jz = np.asarray(Jz, dtype=float)
    if Jz.ndim != 4 or P0.shape != (Jz.shape[0],) + Jz.shape[2:]:
        raise TrackingError(f"P0 must be (B, nx, nx) and Jz (B, n, nx, nx), got {P0.shape} and {Jz.shape}")
    runs, n, nx = Jz.shape[0], Jz.shape[1], F.shape[0]
    for b in range(runs):
        try:
            np.linalg.cholesky(P0[b])
        except np.linalg.LinAlgError:
            raise TrackingError("P0 must be positive definite") from None
    Bs = np.empty((runs, n, nx, nx))
    eye = np.eye(nx)
    FT = F.T
    informative = np.any(Jz != 0, axis=(2, 3))
    pred = P0
    try:
        for k in range(n):
            if k:
                pred = (F @ Bs[:, k - 1]) @ FT + Q
            rows = np.flatnonzero(informative[:, k])
            Bs[:, k] = pred
            if rows.size:
                Bk = np.linalg.solve(eye + pred[rows] @ Jz[rows, k], pred[rows])
                Bs[rows, k] = 0.5 * (Bk + np.swapaxes(Bk, 1, 2))
        J = np.linalg.inv(Bs)
    except np.linalg.LinAlgError:
        return [pcrlb(F, Q, P0[b], Jz[b]) for b in range(runs)]      # the per-run error, run by run
    J = 0.5 * (J + np.swapaxes(J, 2, 3))
    return [PosteriorBound(information=J[b], bound=Bs[b]) for b in range(runs)]


def pcrlb_information_form(F, Q, P0, Jz) -> PosteriorBound:
    """Tichavský et al. (1998) eq. (21) in its D11 / D12 / D22 form (needs an invertible Q); for cross-checks."""
    F = np.asarray(F, dtype=float)
    Qi = _sym_inv(np.asarray(Q, dtype=float))
    Jz = np.asarray(Jz, dtype=float)
    n, nx = Jz.shape[0], F.shape[0]
    D11 = F.T @ Qi @ F
    D12 = -F.T @ Qi
    D21 = D12.T
    J = np.empty((n, nx, nx))
    J[0] = _sym_inv(np.asarray(P0, dtype=float)) + Jz[0]
    for k in range(1, n):
        Jk = (Qi + Jz[k]) - D21 @ np.linalg.solve(J[k - 1] + D11, D12)
        J[k] = 0.5 * (Jk + Jk.T)
    return PosteriorBound(information=J, bound=np.stack([_sym_inv(Jk) for Jk in J]))
