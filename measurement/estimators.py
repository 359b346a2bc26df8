"""Second step of the two-step VLP estimator (000 Fig. 2): position from measured parameters.

:func:`position_fix` solves the weighted least-squares problem

    P̂ = argmin_P Σ_h (r_h(P) / σ_h)²,   r = z − G(P) (angles wrapped to (−π, π])

with :func:`scipy.optimize.least_squares` and the model's analytic Jacobian. Under the AWGN model of 000 eq. (14)
this is the maximum-likelihood estimate; where G is locally linear over the noise spread, it is unbiased with
covariance F⁻¹ (the CRLB of 000 eq. 15), which the returned ``cov`` evaluates at P̂.

Without ``P0``, :func:`initial_guess` inverts the noisy observations directly from the geometry, by the model's own
``initial_guess`` (:mod:`measurement.geometry`, from the closed forms of :mod:`measurement.geometry.inverse`):

* RToF: trilateration of each TX from its two ranges (the solution with y > 0, in front of the receivers; the
  mirror image y < 0 gives the same ranges);
* AoA2: triangulation of each TX from its two bearings;
* PDoA: far-field bearings cos θ ≈ −Δd/D of the TX midpoint from each receiver (Δd_A = d11 − d12 =
  −D cos θ_mid + O(D³/d²), the even-order terms cancel about the midpoint), triangulated, then TX1 = midpoint −
  (D/2, 0);
* AoA1: the relative displacement (d_x, d_y) = d_tr (sin α, cos α) is the baseline that triangulates TX1 from its
  bearings at t and t + Δt, and TX2 likewise.

These are exact for noise-free observations (PDoA: only in the far field) and good enough for least squares to
converge from; when the rays do not intersect in front of the receiver, :class:`MeasurementError` asks for P0.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .angles import wrap_angle
from .bounds import crlb, fisher_information
from .errors import MeasurementError, SingularGeometryError, require_finite, require_positive
from .lazy import lazy_module

optimize = lazy_module("scipy.optimize")
"""scipy.optimize, imported at the first fix (:mod:`measurement.lazy`)."""


class PositionFix(NamedTuple):
    """Result of :func:`position_fix` (unpacks as ``P_hat, cov, success``).

    Attributes
    ----------
    P_hat : (p,) [m]
        Estimated parameters (model ordering); NaN if the solver failed.
    cov : (p, p) [m²]
        (Jᵀ W J)⁻¹ at P̂: the Gauss-Newton covariance, equal to the CRLB at P̂; NaN when that FIM is singular.
    success : bool
        The solver converged and ``cov`` is finite.
    """

    P_hat: np.ndarray
    cov: np.ndarray
    success: bool


def initial_guess(model, z) -> np.ndarray:
    """Closed-form starting point for :func:`position_fix` from observations ``z`` (see the module docstring).

    Parameters
    ----------
    model : observation model with ``initial_guess(z)``
        PDoA, RToF, AoA2 or AoA1 (each inverts its own G: :mod:`measurement.geometry.inverse`), or a user's model.
    z : array_like, (m,)
        Measured parameters (model ordering) [m or rad].

    Returns
    -------
    ndarray, (p,) [m]
    """
    z = require_finite("z", z)
    m = len(model.observation_names)
    if z.shape != (m,):
        raise MeasurementError(f"z must have shape ({m},) for {type(model).__name__}, got {z.shape}")
    guess = getattr(model, "initial_guess", None)
    if guess is None:
        raise MeasurementError(f"model: no closed-form initial guess for {type(model).__name__}; pass P0")
    return guess(z)


def position_fix(model, z, variances, P0=None, *, max_nfev: int = 200) -> PositionFix:
    """Weighted least-squares position fix from one measured parameter vector (000 Fig. 2, second step).

    Parameters
    ----------
    model : measurement.geometry.ObservationModel
        ``PDoA``, ``RToF``, ``AoA2``, ``AoA1`` or any model with ``h``, ``jacobian``, ``angular``.
    z : array_like, (m,) [m or rad]
        Measured parameters, model ordering.
    variances : array_like, (m,) [m² or rad²]
        σ_w² of each observation (> 0): the weights.
    P0 : array_like, (p,) [m], optional
        Starting point; :func:`initial_guess` when omitted.
    max_nfev : int
        Function evaluations allowed to the solver.

    Returns
    -------
    PositionFix
        ``(P_hat, cov, success)``.
    """
    m = len(model.observation_names)
    p = len(model.parameter_names)
    if m < p:
        raise MeasurementError(f"model: {type(model).__name__} has {m} observations for {p} parameters; a position "
                               "fix needs at least as many observations as parameters")
    z = require_finite("z", z)
    if z.shape != (m,):
        raise MeasurementError(f"z must have shape ({m},) for {type(model).__name__}, got {z.shape}")
    var = np.asarray(variances, dtype=float)
    if var.shape != (m,):
        raise MeasurementError(f"variances must have shape ({m},), got {var.shape}")
    require_positive("variances", var)
    if P0 is None:
        P0 = initial_guess(model, z)
    P0 = require_finite("P0", P0)
    if P0.shape != (p,):
        raise MeasurementError(f"P0 must have shape ({p},), got {P0.shape}")
    inv_sigma = 1.0 / np.sqrt(var)
    ang = np.asarray(model.angular, dtype=bool)

    def fun(P):
        r = z - model.h(P)
        r[ang] = wrap_angle(r[ang])
        return -r * inv_sigma            # G(P) − z, so that its Jacobian is +J/σ

    def jac(P):
        return model.jacobian(P) * inv_sigma[:, None]

    nan_fix = PositionFix(np.full(p, np.nan), np.full((p, p), np.nan), False)
    try:
        res = optimize.least_squares(fun, P0, jac=jac, method="lm", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                                     max_nfev=max_nfev)
    except MeasurementError:
        # an iterate hit a degenerate point (TX at the receiver, zero AoA1 displacement)
        return nan_fix
    if not res.success or not np.all(np.isfinite(res.x)):
        return PositionFix(res.x, np.full((p, p), np.nan), False)
    try:
        cov = crlb(fisher_information(model.jacobian(res.x), var))
    except (SingularGeometryError, MeasurementError):
        return PositionFix(res.x, np.full((p, p), np.nan), False)
    return PositionFix(res.x, cov, True)


def position_fixes(model, Z, variances, P0=None, *, max_nfev: int = 200) -> PositionFix:
    """:func:`position_fix` for each row of ``Z`` (n, m); ``variances`` and ``P0`` are (m,) / (p,) or per row.

    A row whose automatic initial guess fails (rays not intersecting in front) is reported as
    ``success = False`` with NaN, instead of aborting the whole batch.

    Returns
    -------
    PositionFix
        ``P_hat`` (n, p), ``cov`` (n, p, p), ``success`` (n,) bool.
    """
    Z = require_finite("Z", Z)
    m = len(model.observation_names)
    p = len(model.parameter_names)
    if Z.ndim != 2 or Z.shape[1] != m:
        raise MeasurementError(f"Z must have shape (n, {m}), got {Z.shape}")
    n = Z.shape[0]
    var = np.broadcast_to(np.asarray(variances, dtype=float), (n, m)) if np.ndim(variances) <= 1 else \
        np.asarray(variances, dtype=float)
    if var.shape != (n, m):
        raise MeasurementError(f"variances must have shape ({m},) or ({n}, {m}), got {np.shape(variances)}")
    require_positive("variances", var)
    starts = [None] * n if P0 is None else np.broadcast_to(np.asarray(P0, dtype=float), (n, p))
    nan_fix = PositionFix(np.full(p, np.nan), np.full((p, p), np.nan), False)
    fixes = []
    for k in range(n):
        start = starts[k]
        if start is None:
            try:
                start = initial_guess(model, Z[k])
            except MeasurementError:
                fixes.append(nan_fix)
                continue
        fixes.append(position_fix(model, Z[k], var[k], start, max_nfev=max_nfev))
    return PositionFix(np.array([f.P_hat for f in fixes]), np.array([f.cov for f in fixes]),
                       np.array([f.success for f in fixes], dtype=bool))
