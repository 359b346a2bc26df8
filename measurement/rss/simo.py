"""SIMO RSS observation model f_n (001 eq. 2.1, 3.3), its Jacobian (3.7)-(3.9), the generic FIM (3.6)-(3.10) and
CRLB (3.4), the received-power-dependent noise variant (002 eq. 5) and the tracker-facing :class:`SimoReceiver`.

Units, the state-dependent σ_n² and the extra ½ tr(C⁻¹ ∂C C⁻¹ ∂C) Fisher term: see the package docstring
(:mod:`measurement.rss`, "Noise and units").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import MeasurementError, SingularGeometryError, require_bool, require_finite, require_positive
from ..layouts import custom
from ..noise import amini_noise_components
from ..presets import AMINI_TABLE_1, AminiParams
from .checks import DEFAULT_FOV, FOV_TOLERANCE, SINGULAR_RTOL, check_fov, check_m, per_pd

__all__ = ["SimoModel", "SimoReceiver", "simo_core", "simo_crlb", "simo_crlb_signal_dependent", "simo_fim",
           "simo_fim_signal_dependent", "simo_in_fov", "simo_model", "simo_noise_variance", "simo_rss",
           "simo_rss_jacobian"]


@dataclass(frozen=True)
class SimoModel:
    """Validated LED / layout / PD parameters of (3.3) (internal)."""

    l_T: np.ndarray
    offsets: np.ndarray
    normals: np.ndarray
    m: float
    c: np.ndarray                    # c_n = (m+1) P_T S_n / (2π) of (3.10), per PD [W·m²]
    cos_fov: float


def simo_model(l_T, offsets, normals, m, P_T, areas, fov) -> SimoModel:
    l_T = require_finite("l_T", l_T)
    if l_T.shape != (3,):
        raise MeasurementError(f"l_T must have shape (3,) [m], got shape {l_T.shape}")
    offsets, normals = custom(offsets, normals)
    m = check_m(m)
    require_positive("P_T", P_T)
    areas = per_pd("areas", areas, offsets.shape[0])
    fov = check_fov(fov)
    c = (m + 1.0) * float(P_T) * areas / (2.0 * math.pi)
    return SimoModel(l_T, offsets, normals, m, c, math.cos(fov) - FOV_TOLERANCE)


def simo_core(l_R: np.ndarray, M: SimoModel):
    """f_n (3.3) with the FOV indicator, its gradient (3.7)-(3.9) and the indicator, for l_R of shape (..., 3).

    The one place these are written: the validated functions below and the tracker's per-step call
    (:meth:`SimoReceiver.kernel`, :mod:`tracking.methods.rss`) both evaluate it. It refuses a PD at or above the
    LED; the callers that need finite outputs check them (:func:`_finite_terms`).
    """
    u = M.l_T - l_R[..., None, :] - M.offsets                            # (..., N, 3), u_n of (3.10)
    u3 = u[..., 2]
    if np.any(u3 <= 0.0):
        idx = np.argwhere(u3 <= 0.0)[0]
        where = f"l_R[{', '.join(str(int(i)) for i in idx[:-1])}]" if l_R.ndim > 1 else "l_R"
        point = l_R[tuple(idx[:-1])] if l_R.ndim > 1 else l_R
        raise MeasurementError(
            f"{where} = {point.tolist()!r}: PD {int(idx[-1])} is at or above the LED (l_R(3) + a_n(3) = "
            f"{float(point[2] + M.offsets[idx[-1], 2])!r} m must be < l_T(3) = {float(M.l_T[2])!r} m)")
    m = M.m
    d2 = np.einsum("...ij,...ij->...i", u, u)
    nu = np.einsum("...ij,ij->...i", u, M.normals)                       # n_{R,n}ᵀ u_n
    visible = nu >= M.cos_fov * np.sqrt(d2)
    # c u3^m / d^(m+3), zero outside the FOV; then f = that · nᵀu and ∂f/∂l_R = −∂f/∂u (3.7-3.9)
    cu = (M.c * (u3 if m == 1.0 else u3**m)) * d2 ** (-0.5 * (m + 3.0)) * visible
    f = cu * nu
    grad = (cu / d2)[..., None] * ((m + 3.0) * nu[..., None] * u - d2[..., None] * M.normals)
    if m > 0:
        grad[..., 2] -= (m / u3) * f
    return f, grad, visible


def _finite_terms(terms, l_R: np.ndarray):
    """Refuse an RSS or gradient that overflowed (far-away or extreme inputs) instead of returning inf / NaN; a PD
    outside its FOV receives exactly 0 with a zero gradient, even where the formula overflowed (0 · ∞)."""
    f, grad, visible = terms
    f = np.where(visible, f, 0.0)
    grad = np.where(visible[..., None], grad, 0.0)
    if not (np.all(np.isfinite(f)) and np.all(np.isfinite(grad))):
        raise MeasurementError(f"l_R = {np.asarray(l_R).tolist()!r} [m] (with these LED / PD parameters) makes the RSS "
                               f"f_n or its gradient overflow; l_R must keep d_n^(m+5) and u_n(3)^m finite")
    return f, grad, visible


def _simo_terms(l_R, l_T, offsets, normals, m, P_T, areas, fov):
    l_R = require_finite("l_R", l_R)
    if l_R.shape[-1:] != (3,):
        raise MeasurementError(f"l_R must have shape (3,) or (n, 3) [m], got shape {l_R.shape}")
    with np.errstate(over="ignore", invalid="ignore"):
        terms = simo_core(l_R, simo_model(l_T, offsets, normals, m, P_T, areas, fov))
    return _finite_terms(terms, l_R)


def simo_rss(l_R, l_T, offsets, normals, m, P_T, areas, fov=DEFAULT_FOV) -> np.ndarray:
    """Noise-free RSS of every PD, f_n(l_R) · 1{θ_n ≤ θ_FOV}: 001 eq. (3.3) with the indicator of (2.1).

    Parameters
    ----------
    l_R : array_like, shape (3,) or (n, 3) [m]
        Receiver reference point(s); every PD must be strictly below the LED.
    l_T : array_like, shape (3,) [m]
        LED position (facing down, n_T = [0, 0, −1], 001 eq. 2.4).
    offsets, normals : array_like, shape (N, 3)
        PD offsets a_n [m] and normals n_{R,n} (normalised here); see :mod:`measurement.layouts`.
    m : float
        Lambertian order of the LED (>= 0).
    P_T : float [W]
        LED transmit power (> 0).
    areas : float or array_like, shape (N,) [m²]
        PD areas S_n (> 0).
    fov : float [rad]
        PD field of view θ_FOV in (0, π/2] (default 75°, 001 Chapter 4). A PD with θ_n > θ_FOV receives 0.

    Returns
    -------
    ndarray, shape (N,) or (n, N) [W]
        Received optical powers.
    """
    return _simo_terms(l_R, l_T, offsets, normals, m, P_T, areas, fov)[0]


def simo_rss_jacobian(l_R, l_T, offsets, normals, m, P_T, areas, fov=DEFAULT_FOV) -> np.ndarray:
    """∂f_n/∂l_R(i), 001 eq. (3.7)-(3.9) (zero for a PD outside its FOV).

    Parameters are those of :func:`simo_rss`.

    Returns
    -------
    ndarray, shape (N, 3) or (n, N, 3) [W/m]
        Columns x, y, z; a known-height tracker uses the first two.
    """
    return _simo_terms(l_R, l_T, offsets, normals, m, P_T, areas, fov)[1]


def simo_in_fov(l_R, l_T, offsets, normals, fov=DEFAULT_FOV) -> np.ndarray:
    """The indicator 1{θ_n ≤ θ_FOV} of 001 eq. (2.1), shape (N,) or (n, N) bool (geometry only)."""
    return _simo_terms(l_R, l_T, offsets, normals, 1.0, 1.0, 1.0, fov)[2]


def _fim_from_gradient(grad, weights, known_height: bool) -> np.ndarray:
    g = grad[..., :2] if known_height else grad
    return np.einsum("...ni,...n,...nj->...ij", g, weights, g)


def simo_fim(l_R, l_T, offsets, normals, m, P_T, areas, sigma2, known_height, fov=DEFAULT_FOV) -> np.ndarray:
    """Fisher information of l_R from the N RSS observations, 001 eq. (3.6)-(3.10).

        [J]_ij = Σ_n (1/σ_n²) ∂f_n/∂l_R(i) ∂f_n/∂l_R(j)

    with σ_n² fixed (not a function of l_R). With ``known_height`` the height is not estimated and the FIM is the
    upper-left 2×2 block (001 eq. 3.12). PDs outside their FOV contribute nothing.

    Parameters
    ----------
    l_R, l_T, offsets, normals, m, P_T, areas, fov
        As in :func:`simo_rss`.
    sigma2 : float or array_like, shape (N,) or (n, N) [W²]
        Noise variance σ_n² of each PD's RSS (> 0).
    known_height : bool
        True: 2×2 FIM of (x, y); False: 3×3 FIM of (x, y, z).

    Returns
    -------
    ndarray, shape (k, k) or (n, k, k) [1/m²], k = 2 or 3
    """
    _, grad, _ = _simo_terms(l_R, l_T, offsets, normals, m, P_T, areas, fov)
    sigma2 = require_finite("sigma2", sigma2)
    require_positive("sigma2", sigma2)
    N = grad.shape[-2]
    if sigma2.ndim > 0 and sigma2.shape[-1] != N:
        raise MeasurementError(f"sigma2 must be a scalar or have N = {N} entries per point, got shape {sigma2.shape}")
    known_height = require_bool("known_height", known_height)
    with np.errstate(over="ignore", divide="ignore"):
        inv = 1.0 / sigma2
    if not np.all(np.isfinite(inv)):
        raise MeasurementError(f"sigma2 must be >= {1.0 / np.finfo(float).max:.3g} W² (1/σ² finite), got "
                               f"{float(np.min(sigma2))!r}")
    weights = np.broadcast_to(inv, grad.shape[:-1])
    F = _fim_from_gradient(grad, weights, known_height)
    if not np.all(np.isfinite(F)):
        raise MeasurementError(f"l_R, sigma2: the FIM Σ_n ∇f_n ∇f_nᵀ / σ_n² overflows (min sigma2 = "
                               f"{float(np.min(sigma2))!r} W²); |∇f_n|² / σ_n² must stay below "
                               f"{np.finfo(float).max:.3g}")
    return F


def _crlb_trace(F: np.ndarray, l_R) -> np.ndarray:
    """trace(F⁻¹) per matrix, raising :class:`SingularGeometryError` for a rank-deficient F (001 eq. 3.4)."""
    eig = np.linalg.eigvalsh(F)
    bad = ~(eig[..., -1] > 0) | (eig[..., 0] <= SINGULAR_RTOL * eig[..., -1])
    if np.any(bad):
        idx = np.argwhere(np.atleast_1d(bad))[0]
        l_R = np.asarray(l_R, dtype=float)
        point = l_R[tuple(idx)] if l_R.ndim > 1 else l_R
        e = eig[tuple(idx)] if eig.ndim > 1 else eig
        raise SingularGeometryError(
            f"l_R = {point.tolist()!r}: the Fisher information is singular (eigenvalues {e.tolist()!r}, need "
            f"min > {SINGULAR_RTOL:g} · max > 0): too few PDs see the LED, or the layout cannot resolve the position")
    return np.trace(np.linalg.inv(F), axis1=-2, axis2=-1)


def simo_crlb(l_R, l_T, offsets, normals, m, P_T, areas, sigma2, known_height, fov=DEFAULT_FOV):
    """CRLB = trace(J(l_R)⁻¹) [m²], 001 eq. (3.4), with J from :func:`simo_fim` (same parameters).

    Returns
    -------
    float, or ndarray (n,) for a stack of l_R [m²]
        Bound on E‖l̂_R − l_R‖² (over x, y with ``known_height``, over x, y, z otherwise).

    Raises
    ------
    SingularGeometryError
        If J is rank-deficient (e.g. fewer PDs in the FOV than unknowns).
    """
    F = simo_fim(l_R, l_T, offsets, normals, m, P_T, areas, sigma2, known_height, fov)
    out = _crlb_trace(F, l_R)
    return float(out) if out.ndim == 0 else out


# ---------------------------------------------------------------------------------------------------------------
# Received-power-dependent noise (002 eq. 5) for the SIMO RSS
# ---------------------------------------------------------------------------------------------------------------

def simo_noise_variance(powers, params: AminiParams | None = None) -> np.ndarray:
    """σ_n² [W²] of an optical-power RSS observation from 002 eq. (5), received-signal shot noise included.

    Units chain: the RSS P [W] (001 eq. 2.1) is measured as the photocurrent I = R_p P [A]; 002 eq. (5) gives
    σ_I² = σ_TH² + σ_BG² + σ_DC² + 2 q B (I + R_p P_diff) [A²]; the variance of the RSS in W is σ_I² / R_p² [W²].
    The noise is therefore state-dependent: ∂σ_n²/∂P = 2 q B / R_p [W] (see :func:`simo_fim_signal_dependent`).

    Parameters
    ----------
    powers : array_like [W]
        Received optical powers f_n (>= 0), any shape.
    params : AminiParams, optional
        Receiver noise parameters; 002 Table 1 by default (its PD area S = 0.2 cm² enters σ_TH² and σ_BG²; pass
        ``params.with_(area_m2=...)`` for another PD).

    Returns
    -------
    ndarray, shape of ``powers`` [W²]
    """
    p = AMINI_TABLE_1 if params is None else params
    powers = require_finite("powers", powers)
    require_positive("powers", powers, allow_zero=True)
    comps = amini_noise_components(p.responsivity_a_per_w * powers, p)
    return np.asarray(comps["total"], dtype=float) / p.responsivity_a_per_w**2


def simo_fim_signal_dependent(l_R, l_T, offsets, normals, m, P_T, areas, known_height, params=None,
                              fov=DEFAULT_FOV, variance_derivative: bool = True) -> np.ndarray:
    """FIM of l_R when σ_n² = σ_n²(f_n(l_R)) follows 002 eq. (5) (:func:`simo_noise_variance`).

    For independent Gaussian observations with mean f_n(θ) and variance v_n(θ),

        J_ij = Σ_n ∂f_n/∂θ_i ∂f_n/∂θ_j / v_n  +  ½ Σ_n ∂v_n/∂θ_i ∂v_n/∂θ_j / v_n²,

    the second sum being ½ tr(C⁻¹ ∂C/∂θ_i C⁻¹ ∂C/∂θ_j) for C = diag(v_n). Here ∂v_n/∂θ = (2qB/R_p) ∂f_n/∂θ, so
    J_ij = Σ_n ∂f_n/∂θ_i ∂f_n/∂θ_j [1/v_n + 2 (qB/R_p)² / v_n²] — the SIMO form of 002 eq. (12).

    Parameters
    ----------
    l_R, l_T, offsets, normals, m, P_T, areas, known_height, fov
        As in :func:`simo_fim`.
    params : AminiParams, optional
        Noise parameters (002 Table 1 by default).
    variance_derivative : bool
        True: the exact FIM above. False: only the first sum (001 eq. 3.6 evaluated with the state-dependent v_n,
        i.e. the variance treated as known).

    Returns
    -------
    ndarray, shape (k, k) or (n, k, k) [1/m²]
    """
    p = AMINI_TABLE_1 if params is None else params
    f, grad, visible = _simo_terms(l_R, l_T, offsets, normals, m, P_T, areas, fov)
    v = simo_noise_variance(f, p)
    weights = 1.0 / v
    if variance_derivative:
        slope = 2.0 * p.q * p.bandwidth_hz / p.responsivity_a_per_w          # ∂v/∂f [W]
        weights = weights + 0.5 * slope**2 / v**2
    return _fim_from_gradient(grad, np.where(visible, weights, 0.0), require_bool("known_height", known_height))


def simo_crlb_signal_dependent(l_R, l_T, offsets, normals, m, P_T, areas, known_height, params=None,
                               fov=DEFAULT_FOV, variance_derivative: bool = True):
    """trace(J⁻¹) [m²] (001 eq. 3.4) with J from :func:`simo_fim_signal_dependent` (same parameters)."""
    F = simo_fim_signal_dependent(l_R, l_T, offsets, normals, m, P_T, areas, known_height, params, fov,
                                  variance_derivative)
    out = _crlb_trace(F, l_R)
    return float(out) if out.ndim == 0 else out


@dataclass(frozen=True)
class SimoReceiver:
    """A SIMO RSS observation model for trackers: the LED, the layout and the photodiodes (001 Chapter 2).

    Attributes
    ----------
    l_T : ndarray (3,) [m]
        LED position.
    offsets, normals : ndarray (N, 3)
        Layout (:mod:`measurement.layouts`).
    m : float
        Lambertian order.
    P_T : float [W]
        Transmit power.
    areas : ndarray (N,) [m²]
        PD areas.
    fov : float [rad]
        PD field of view.
    """

    l_T: np.ndarray
    offsets: np.ndarray
    normals: np.ndarray
    m: float
    P_T: float
    areas: np.ndarray
    fov: float = DEFAULT_FOV

    _model: SimoModel = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        model = simo_model(self.l_T, self.offsets, self.normals, self.m, self.P_T, self.areas, self.fov)
        object.__setattr__(self, "_model", model)
        object.__setattr__(self, "l_T", model.l_T)
        object.__setattr__(self, "offsets", model.offsets)
        object.__setattr__(self, "normals", model.normals)
        object.__setattr__(self, "areas", per_pd("areas", self.areas, model.offsets.shape[0]))

    @property
    def n_pd(self) -> int:
        return int(self.offsets.shape[0])

    def _terms(self, l_R):
        l_R = require_finite("l_R", l_R)
        if l_R.shape[-1:] != (3,):
            raise MeasurementError(f"l_R must have shape (3,) or (n, 3) [m], got shape {l_R.shape}")
        with np.errstate(over="ignore", invalid="ignore"):
            terms = simo_core(l_R, self._model)
        return _finite_terms(terms, l_R)

    def kernel(self, l_R: np.ndarray):
        """(f (…, N) [W], ∂f/∂l_R (…, N, 3) [W/m], visible (…, N)) at l_R (…, 3) [m] by :func:`simo_core`, without
        the input and finiteness checks of :meth:`h` (a tracker's per-step call on its own states).

        Raises
        ------
        MeasurementError
            If a PD is at or above the LED.
        """
        return simo_core(l_R, self._model)

    def h(self, l_R) -> np.ndarray:
        """RSS f_n [W], shape (N,) or (n, N) (:func:`simo_rss`)."""
        return self._terms(l_R)[0]

    def jacobian(self, l_R) -> np.ndarray:
        """∂f/∂l_R [W/m], shape (N, 3) or (n, N, 3) (:func:`simo_rss_jacobian`)."""
        return self._terms(l_R)[1]

    def in_fov(self, l_R) -> np.ndarray:
        """1{θ_n ≤ θ_FOV}, shape (N,) or (n, N) bool."""
        return self._terms(l_R)[2]

    def noise_variance(self, l_R, params: AminiParams | None = None) -> np.ndarray:
        """Per-PD σ_n² [W²] at l_R from 002 eq. (5) (:func:`simo_noise_variance`)."""
        return simo_noise_variance(self.h(l_R), params)
