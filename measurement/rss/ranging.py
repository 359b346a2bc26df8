"""RSS ranging with received-signal shot noise (002): P0(d) (eq. 4), the Fisher information and √CRLB of d
(eq. 12-14, with and without RSN) and the MLE. The derivation and the reproduced claims of 002 are in the package
docstring (:mod:`measurement.rss`, "RSS ranging (002)").
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import MeasurementError, require_finite, require_positive
from ..noise import amini_noise_components
from ..presets import AMINI_TABLE_1, AminiParams

__all__ = ["RANGE_BOUNDS", "RANGE_MAX_DISTANCE", "range_crlb_std",
           "range_fisher_information", "range_mle", "range_received_current",
           "range_received_current_derivative"]


RANGE_BOUNDS = ("rsn", "rsn_variance_only", "constant")

RANGE_MAX_DISTANCE = 1e4
"""Largest d and h [m] accepted by the ranging functions: 10 km, far beyond any VLC link (< 100 m), and small enough
that d^(m+4) stays finite for Lambertian orders up to m ≈ 70; a bound that is still not finite (e.g. a received
current that underflows to 0) is refused, not returned as inf."""


def _range_args(d, h, params):
    p = AMINI_TABLE_1 if params is None else params
    if not isinstance(p, AminiParams):
        raise MeasurementError(f"params must be an AminiParams (002 Table 1), got {type(p).__name__}")
    d = require_finite("d", d)
    h = require_finite("h", h)
    require_positive("h", h)
    for name, value in (("d", d), ("h", h)):
        if np.any(value > RANGE_MAX_DISTANCE):
            raise MeasurementError(f"{name} must be <= RANGE_MAX_DISTANCE = {RANGE_MAX_DISTANCE:g} m, got "
                                   f"{float(np.max(value))!r}")
    d, h = np.broadcast_arrays(d, h)
    if np.any(d < h):
        i = np.argmax(d < h)
        raise MeasurementError(f"d must be >= h (distance at least the vertical distance), got d = "
                               f"{float(d.ravel()[i])!r} m with h = {float(h.ravel()[i])!r} m")
    return d, h, p


def range_received_current(d, h, params: AminiParams | None = None) -> np.ndarray:
    """LoS signal photocurrent P0 = R_p P_t (m+1) S h^{m+1} / (2π d^{m+3}) [A], 002 eq. (4).

    Parameters
    ----------
    d : float or array_like [m]
        LED–receiver distance (>= h).
    h : float or array_like [m]
        Vertical distance (> 0, known); broadcast with ``d``.
    params : AminiParams, optional
        002 Table 1 (m = 1, P_t = 1 W) by default; m and P_t are ``lambertian_order`` and ``tx_power_w``.
    """
    d, h, p = _range_args(d, h, params)
    m = p.lambertian_order
    with np.errstate(all="ignore"):
        P0 = (p.responsivity_a_per_w * p.tx_power_w * (m + 1.0) * p.area_m2 / (2.0 * math.pi)
              * h ** (m + 1.0) / d ** (m + 3.0))
    bad = ~(np.isfinite(P0) & (P0 > 0))
    if np.any(bad):
        i = int(np.argmax(bad.ravel()))
        raise MeasurementError(
            f"d = {float(d.ravel()[i])!r} m, h = {float(h.ravel()[i])!r} m: the received current P0 = "
            f"{float(P0.ravel()[i])!r} A under- or overflows; d and h must give a finite P0 > 0 (002 eq. 4)")
    return P0


def range_received_current_derivative(d, h, params: AminiParams | None = None) -> np.ndarray:
    """∂P0/∂d = −R_p P_t S (m+1)(m+3) h^{m+1} / (2π d^{m+4}) [A/m], 002 eq. (14). Parameters as in
    :func:`range_received_current`."""
    d, h, p = _range_args(d, h, params)
    return -(p.lambertian_order + 3.0) * range_received_current(d, h, p) / d


def _range_moments(d, h, p, rsn: bool):
    """Mean, variance and their d-derivatives of the photocurrent (002 eq. 3-5, 9)."""
    P0 = range_received_current(d, h, p)
    dP0 = -(p.lambertian_order + 3.0) * P0 / d
    comps = amini_noise_components(P0, p)
    if rsn:
        return P0 + p.p_diff_w * p.responsivity_a_per_w, dP0, comps["total"], 2.0 * p.q * p.bandwidth_hz * dP0
    return P0 + p.p_diff_w * p.responsivity_a_per_w, dP0, comps["constant"] * np.ones_like(P0), np.zeros_like(P0)


def range_fisher_information(d, h, params: AminiParams | None = None, bound: str = "rsn") -> np.ndarray:
    """Fisher information of d from one RSS (photocurrent) sample [1/m²], 002 eq. (12) and its comparisons.

    * ``"rsn"``: F = (∂P0/∂d)² [1/σ0² + 2 (qB)² / σ0⁴], 002 eq. (12) — includes ½ (∂σ0²/∂d / σ0²)², the
      ½ tr(C⁻¹ ∂C C⁻¹ ∂C) term of the state-dependent variance;
    * ``"rsn_variance_only"``: (∂P0/∂d)² / σ0² — RSN in σ0², not in its derivative;
    * ``"constant"``: (∂P0/∂d)² / σ_T² — no RSN (constant noise, 002 ref. [20]).

    Parameters
    ----------
    d, h, params
        As in :func:`range_received_current`.
    bound : {"rsn", "rsn_variance_only", "constant"}

    Returns
    -------
    ndarray, broadcast shape of d and h [1/m²]
    """
    if bound not in RANGE_BOUNDS:
        raise MeasurementError(f"bound must be one of {RANGE_BOUNDS}, got {bound!r}")
    d, h, p = _range_args(d, h, params)
    _, dP0, var, _ = _range_moments(d, h, p, rsn=bound != "constant")
    F = dP0**2 / var
    if bound == "rsn":
        F = F + dP0**2 * 2.0 * (p.q * p.bandwidth_hz) ** 2 / var**2
    bad = ~(np.isfinite(F) & (F > 0))
    if np.any(bad):
        i = int(np.argmax(bad.ravel()))
        raise MeasurementError(
            f"d = {float(d.ravel()[i])!r} m, h = {float(h.ravel()[i])!r} m: the Fisher information is "
            f"{float(F.ravel()[i])!r}"
            f" (the received current P0 = {float(range_received_current(d, h, p).ravel()[i])!r} A under- or "
            f"overflows); d and h must give a finite, non-zero ∂P0/∂d")
    return F


def range_crlb_std(d, h, params: AminiParams | None = None, rsn: bool = True, *,
                   variance_derivative: bool = True):
    """√CRLB of the distance from one RSS sample [m], 002 eq. (12)-(14).

    * ``rsn=True`` (default): std ≥ σ0² / (|∂P0/∂d| √(σ0² + 2 (qB)²)) — the inverse square root of eq. (12)
      (eq. 13 as printed misplaces the square root), σ0² = σ_T² + 2qB(P0 + P_diff). The exact CRLB of 002's model:
      RSN in the variance and in the ½ (v'/v)² Fisher term.
    * ``rsn=True, variance_derivative=False``: σ0 / |∂P0/∂d| — RSN in the variance only.
    * ``rsn=False``: σ_T / |∂P0/∂d| — the constant-noise bound (RSN in neither the variance nor its derivative).

    Parameters
    ----------
    d : float or array_like [m]
        Distance LED–receiver (>= h).
    h : float or array_like [m]
        Known vertical distance (> 0).
    params : AminiParams, optional
        002 Table 1 with m = 1, P_t = 1 W by default.
    rsn, variance_derivative : bool
        Which bound (above).

    Returns
    -------
    float or ndarray [m]
    """
    bound = ("rsn" if variance_derivative else "rsn_variance_only") if rsn else "constant"
    out = 1.0 / np.sqrt(range_fisher_information(d, h, params, bound))
    return float(out) if out.ndim == 0 else out


def range_mle(x, h, params: AminiParams | None = None, rsn: bool = True, d0=None, max_iter: int = 200,
              rtol: float = 1e-12) -> np.ndarray:
    """MLE of d from K i.i.d. photocurrent samples per trial (002 model), by vectorised Fisher scoring.

        d ← d + Σ_k ∂ln p(x_k; d)/∂d / (K F(d)),  clipped to d >= h,

    with the score of 002 eq. (8)-(10) and F of :func:`range_fisher_information` (``"rsn"`` if ``rsn`` else
    ``"constant"``, which is also the model the likelihood assumes). Started from the moment estimate
    P0(d) = mean(x) − P_diff unless ``d0`` is given.

    Parameters
    ----------
    x : array_like, shape (..., K) [A]
        Samples; the leading axes are independent trials.
    h : float or array_like broadcastable to x.shape[:-1] [m]
        Known vertical distance.
    params : AminiParams, optional
        002 Table 1 by default.
    rsn : bool
        Likelihood with RSN (002) or with constant noise σ_T².
    d0 : array_like, optional [m]
        Starting distance per trial.

    Returns
    -------
    ndarray, shape x.shape[:-1] [m]
    """
    p = AMINI_TABLE_1 if params is None else params
    x = require_finite("x", x)
    if x.ndim < 1 or x.shape[-1] < 1:
        raise MeasurementError(f"x must have shape (..., K) with K >= 1 samples, got shape {x.shape}")
    h = np.broadcast_to(require_finite("h", h), x.shape[:-1]).astype(float)
    require_positive("h", h)
    K = x.shape[-1]
    m = p.lambertian_order
    c = p.responsivity_a_per_w * p.tx_power_w * (m + 1.0) * p.area_m2 / (2.0 * math.pi)
    offset = p.p_diff_w * p.responsivity_a_per_w
    if d0 is None:
        mean = np.maximum(np.mean(x, axis=-1) - offset, 1e-300)
        d = np.maximum((c * h ** (m + 1.0) / mean) ** (1.0 / (m + 3.0)), h)
    else:
        d = np.broadcast_to(require_finite("d0", d0), h.shape).astype(float).copy()
        d = np.maximum(d, h)
    for _ in range(max_iter):
        mu, dmu, v, dv = _range_moments(d, h, p, rsn)
        r = x - mu[..., None]
        score = np.sum(-0.5 * dv[..., None] / v[..., None] + 0.5 * dv[..., None] * r**2 / v[..., None] ** 2
                       + dmu[..., None] * r / v[..., None], axis=-1)
        info = K * (dmu**2 / v + 0.5 * (dv / v) ** 2)
        step = score / info
        d_new = np.maximum(d + step, h)
        if np.all(np.abs(d_new - d) <= rtol * d):
            return d_new
        d = d_new
    return d
