"""Bounds and the snapshot fix of the robot's SIMO RSS on its true state: the snapshot CRLB (001 eq. 3.4-3.10 /
3.12) with and without the information the state-dependent variance carries, the PCRLB's measurement information,
and the snapshot MLE (001 eq. 4.5) with its CRLB (:mod:`tracking.methods.rss`).

Both bounds include, unless asked not to, ½ tr(C⁻¹ ∂C/∂θ_i C⁻¹ ∂C/∂θ_j) = ½ Σ_n (∂σ_n²/∂θ_i)(∂σ_n²/∂θ_j) / σ_n⁴
(the exact bound of this Gaussian model; 002 eq. 12 in its SIMO form).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from measurement.rss import simo_fim, simo_mle
from tracking.errors import TrackingError
from tracking.methods.information import measurement_information
from tracking.methods.rss import SimoObservation


@dataclass(frozen=True)
class SnapshotBounds:
    """Snapshot CRLB of l_R at each step (001 eq. 3.4-3.10 / 3.12) on the true state.

    Attributes
    ----------
    crlb : (n, k, k) [m²]
        Inverse of the exact FIM (with ½ tr(C⁻¹∂C C⁻¹∂C)); NaN where singular. k = 2 (known height) or 3.
    crlb_variance_only : (n, k, k) [m²]
        Inverse of 001 eq. (3.6) with σ_n² at the true power (variance treated as known).
    fim, fim_variance_term : (n, k, k) [1/m²]
        The 001 eq. (3.6) FIM and the added variance term.
    """

    crlb: np.ndarray
    crlb_variance_only: np.ndarray
    fim: np.ndarray
    fim_variance_term: np.ndarray

    def sqrt_diag(self, exact: bool = True) -> np.ndarray:
        """√ of the diagonal, (n, k) [m]."""
        C = self.crlb if exact else self.crlb_variance_only
        return np.sqrt(np.diagonal(C, axis1=1, axis2=2))


def safe_inverse(F: np.ndarray) -> np.ndarray:
    """Symmetrised inverse of each (k, k) FIM, NaN where it is singular (λ_min ≤ 1e-12 λ_max)."""
    out = np.full(F.shape, np.nan)
    eig = np.linalg.eigvalsh(F)
    ok = (eig[:, -1] > 0) & (eig[:, 0] > 1e-12 * eig[:, -1])
    if np.any(ok):
        inv = np.linalg.inv(F[ok])
        out[ok] = 0.5 * (inv + np.swapaxes(inv, 1, 2))
    return out


def snapshot_bounds(obs: SimoObservation, L_true) -> SnapshotBounds:
    """Snapshot CRLB on the truth, with and without the variance term (:class:`SnapshotBounds`).

    The 001 eq. (3.6) part is :func:`measurement.rss.simo_fim` with σ_n² at the true power; the variance term
    ½ Σ_n ∂σ_n²/∂θ_i ∂σ_n²/∂θ_j / σ_n⁴ = Σ_n ∂f_n/∂θ_i ∂f_n/∂θ_j · ½ slope² / σ_n⁴ is the same sum with the
    weights ½ slope² / σ_n⁴, i.e. :func:`simo_fim` with σ² → 2 σ_n⁴ / slope². Photodiodes outside their FOV add
    nothing to either.

    Parameters
    ----------
    obs : SimoObservation
    L_true : (n, 3) [m]
        True receiver positions.
    """
    r = obs.receiver
    L_true = np.atleast_2d(np.asarray(L_true, dtype=float))
    v = obs.noise.variance(r.h(L_true))
    args = (L_true, r.l_T, r.offsets, r.normals, r.m, r.P_T, r.areas)
    F1 = simo_fim(*args, v, obs.known_height, r.fov)
    # constant noise (slope 0, 001 Chapter 4): no variance term
    F2 = (simo_fim(*args, 2.0 * v**2 / obs.noise.slope**2, obs.known_height, r.fov) if obs.noise.slope > 0
          else np.zeros_like(F1))
    return SnapshotBounds(crlb=safe_inverse(F1 + F2), crlb_variance_only=safe_inverse(F1), fim=F1,
                          fim_variance_term=F2)


def rss_measurement_information(obs: SimoObservation, X_true, observed, exact: bool = True) -> np.ndarray:
    """J_z,k of the PCRLB on the truth, (n, nx, nx) on the physical state.

    J_z = Hᵀ diag(w) H with H = ∂f/∂x (position columns), w_n = 1/σ_n² (+ ½ slope²/σ_n⁴ if ``exact``), σ_n² at
    the true power; photodiodes not observed at a step (``observed`` False) add nothing
    (:func:`tracking.methods.information.measurement_information`).

    Parameters
    ----------
    obs : SimoObservation
    X_true : (n, nx)
        Physical true states.
    observed : (n, N) bool
    exact : bool
        Include the variance term ½ tr(C⁻¹∂C C⁻¹∂C).
    """
    X_true = np.asarray(X_true, dtype=float)
    nx = X_true.shape[1]
    L = obs.position(X_true)
    f, g, _ = obs.terms(L)
    v = obs.noise.variance(f)
    H = np.zeros(g.shape[:-1] + (nx,))
    H[..., : obs.n_position] = g[..., : obs.n_position]
    var = np.where(observed, v, np.nan)
    J = measurement_information(H, var)
    if exact and obs.noise.slope > 0:
        J = J + measurement_information(H, np.where(observed, 2.0 * v**2 / obs.noise.slope**2, np.nan))
    return J


def snapshot_fix(obs: SimoObservation, z_row, start=(0.0, 0.0, 0.0)) -> tuple[np.ndarray, np.ndarray] | None:
    """Position from one RSS snapshot: the MLE of 001 eq. (4.5) and its CRLB, or None if it fails.

    :func:`measurement.rss.simo_mle` (from ``start``, 001's [0, 0, 0]; the known height if ``obs.known_height``)
    on the photodiodes observed in ``z_row``, weighted by σ_n² at the measured powers; the covariance is the inverse
    of the exact FIM (variance term included) of those photodiodes at the estimate. At this SNR the MLE is
    efficient (:mod:`measurement.rss`, 001 Fig. 4.6), so its error is ≈ N(0, that covariance).

    Parameters
    ----------
    obs : SimoObservation
    z_row : (N,) [W]
        RSS of one step, NaN where not observed.
    start : (3,) [m]
        Initial point of the optimiser.

    Returns
    -------
    (position (k,), covariance (k, k)) [m, m²] with k = obs.n_position, or None (fewer observed photodiodes than
    unknowns, no convergence, or a singular FIM).
    """
    z_row = np.asarray(z_row, dtype=float)
    seen = np.isfinite(z_row)
    k = obs.n_position
    if np.count_nonzero(seen) < k:
        return None
    r = obs.receiver
    sol = simo_mle(z_row[seen], r.l_T, r.offsets[seen], r.normals[seen], r.m, r.P_T, r.areas[seen],
                   obs.noise.variance(np.maximum(z_row[seen], 0.0)), x0=np.asarray(start, dtype=float),
                   height=obs.height if obs.known_height else None, fov=r.fov)
    if not bool(sol.success):
        return None
    x = np.zeros(2 * k)
    x[:k] = sol.estimate[:k]
    try:
        J = rss_measurement_information(obs, x[None], seen[None])[0][:k, :k]
        C = np.linalg.inv(J)
        np.linalg.cholesky(C)
    except (np.linalg.LinAlgError, TrackingError, ValueError):
        return None
    return sol.estimate[:k].copy(), 0.5 * (C + C.T)
