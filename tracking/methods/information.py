"""The Fisher information of one step's observations, J_z = Hᵀ diag(1/σ²) H (000 eq. 17 on the state through the
chain rule, H = ∂G/∂P · ∂P/∂x): the snapshot bounds of the methods and the J_z of the posterior CRLB
(:mod:`tracking.metrics.pcrlb`)."""

from __future__ import annotations

import numpy as np

from tracking.errors import TrackingError


def measurement_information(H, variances) -> np.ndarray:
    """J_z = Hᵀ diag(1/σ²) H per step; steps or observations with non-finite or non-positive σ² add nothing.

    Parameters
    ----------
    H : (n, m, nx)
        Jacobian of the measurement function at the true state [obs unit / state unit].
    variances : (n, m) [obs unit²]
        σ_w² (NaN where a step or an observation is invalid).

    Returns
    -------
    ndarray, (n, nx, nx)
    """
    H = np.asarray(H, dtype=float)
    var = np.asarray(variances, dtype=float)
    if H.ndim != 3 or var.shape != H.shape[:2]:
        raise TrackingError(f"H must have shape (n, m, nx) and variances (n, m), got {H.shape} and {var.shape}")
    ok = np.isfinite(var) & (var > 0) & np.all(np.isfinite(H), axis=2)
    w = np.where(ok, 1.0 / np.where(ok, var, 1.0), 0.0)
    Hs = np.where(ok[..., None], H, 0.0)
    J = np.einsum("nmi,nm,nmj->nij", Hs, w, Hs)
    return 0.5 * (J + np.swapaxes(J, 1, 2))
