"""Maximum-likelihood SIMO RSS position, 001 eq. (4.4)-(4.5) (``scipy.optimize.least_squares``)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import MeasurementError, require_finite
from ..layouts import custom
from ..lazy import lazy_module
from .checks import DEFAULT_FOV, finite_scalar, per_pd
from .simo import simo_core, simo_model

optimize = lazy_module("scipy.optimize")
"""scipy.optimize, imported at the first fix (:mod:`measurement.lazy`)."""

__all__ = ["SimoMLEResult", "simo_mle"]


@dataclass(frozen=True)
class SimoMLEResult:
    """Result of :func:`simo_mle`.

    Attributes
    ----------
    estimate : ndarray (3,) or (K, 3) [m]
        l̂_R (with a known height, its third entry is that height).
    cost : ndarray () or (K,)
        ½ Σ_n (P_{R_n} − f_n(l̂_R))² / σ_n² at the solution.
    success : ndarray () or (K,) bool
        ``least_squares`` reported convergence.
    nfev : ndarray () or (K,) int
        Residual evaluations.
    """

    estimate: np.ndarray
    cost: np.ndarray
    success: np.ndarray
    nfev: np.ndarray


def simo_mle(P_R, l_T, offsets, normals, m, P_T, areas, sigma2, x0=(0.0, 0.0, 0.0), height=None,
             fov=DEFAULT_FOV, tol=1e-12) -> SimoMLEResult:
    """Maximum-likelihood position from the RSS of every PD, 001 eq. (4.5):

        l̂_R = argmin Σ_n (P_{R_n} − f_n(l_R))² / σ_n²

    solved with ``scipy.optimize.least_squares`` (Levenberg-Marquardt, analytic Jacobian (3.7)-(3.9)) — the
    counterpart of the thesis's MATLAB ``lsqnonlin`` — from x0 = [0, 0, 0] as in 001 Section 4.5. A trial step
    that puts a PD at or above the LED gets a large residual, so it is rejected and (3.3) stays defined.
    f_n carries the FOV indicator of (2.1).

    Parameters
    ----------
    P_R : array_like, shape (N,) or (K, N) [W]
        Measured RSS (one row per independent draw).
    l_T, offsets, normals, m, P_T, areas, fov
        As in :func:`simo_rss`.
    sigma2 : float or array_like (N,) [W²]
        Noise variances (weights of 4.5).
    x0 : array_like (3,) [m]
        Initial point (its third entry is ignored when ``height`` is given).
    height : float, optional [m]
        Known l_R(3): estimate (x, y) only. Default: unknown height, 3-D (as in 001 Fig. 4.6).
    tol : float
        ``ftol = xtol = gtol`` of ``least_squares``.

    Returns
    -------
    SimoMLEResult
    """
    P_R = require_finite("P_R", P_R)
    offsets, normals = custom(offsets, normals)
    N = offsets.shape[0]
    if P_R.shape[-1:] != (N,) or P_R.ndim > 2:
        raise MeasurementError(f"P_R must have shape ({N},) or (K, {N}), got shape {P_R.shape}")
    sigma = np.sqrt(per_pd("sigma2", sigma2, N))
    l_T = require_finite("l_T", l_T)
    x0 = require_finite("x0", x0)
    if x0.shape != (3,):
        raise MeasurementError(f"x0 must have shape (3,), got shape {x0.shape}")
    z_max = float(l_T[2] - np.max(offsets[:, 2])) - 1e-6
    if height is not None:
        height = finite_scalar("height", height)
        if height >= z_max:
            raise MeasurementError(f"height must be < {z_max} m (PDs below the LED), got {height!r}")
    M = simo_model(l_T, offsets, normals, m, P_T, areas, fov)
    n_par = 3 if height is None else 2
    if height is None and not x0[2] < z_max:
        raise MeasurementError(f"x0 = {x0.tolist()!r}: its height must be < {z_max} m (every PD below the LED)")
    start = x0[:n_par].copy()

    def lift(x):
        return x if height is None else np.array([x[0], x[1], height])

    cache: dict = {}

    def evaluate(x):
        # least_squares asks for fun and jac at the same x: compute (3.3) and (3.7)-(3.9) once
        key = x.tobytes()
        if cache.get("key") != key:
            point = lift(x)
            if point[2] >= z_max:
                # a trial step at or above the LED: a large residual makes Levenberg-Marquardt reject it
                cache.update(key=key, f=np.full(N, -1e6 * float(np.max(sigma))), jac=np.zeros((N, n_par)))
            else:
                f, grad, _ = simo_core(point, M)
                cache.update(key=key, f=f, jac=-grad[:, :n_par] / sigma[:, None])
        return cache

    rows = np.atleast_2d(P_R)
    estimates = np.empty((rows.shape[0], 3))
    cost = np.empty(rows.shape[0])
    success = np.empty(rows.shape[0], dtype=bool)
    nfev = np.empty(rows.shape[0], dtype=int)
    for k, row in enumerate(rows):
        def residual(x, row=row):
            return (row - evaluate(x)["f"]) / sigma

        sol = optimize.least_squares(residual, start, jac=lambda x: evaluate(x)["jac"], method="lm", ftol=tol, xtol=tol,
                            gtol=tol)
        estimates[k] = lift(sol.x)
        cost[k], nfev[k] = sol.cost, sol.nfev
        success[k] = sol.success and estimates[k, 2] < z_max
    if P_R.ndim == 1:
        return SimoMLEResult(estimates[0], cost[0], success[0], nfev[0])
    return SimoMLEResult(estimates, cost, success, nfev)
