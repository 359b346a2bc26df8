"""Closed-form CRLBs of 001 Sections 3.1-3.3: known height with vertical PDs (3.13)-(3.17), the uniform circular
layout (3.26)-(3.32), Lemma 1 / 2, Corollary 1 / 2 and Proposition 1 (several concentric circles).

The typesetting problems of 001 that these functions correct are listed in the package docstring
(:mod:`measurement.rss`).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..errors import (
    MeasurementError,
    SingularGeometryError,
    as_real_array,
    require_finite,
    require_positive,
    require_real,
)
from .checks import SINGULAR_RTOL, check_m, finite_scalar, per_pd

__all__ = ["crlb_circular_far_from_axis", "crlb_circular_near_axis", "crlb_known_height_vertical",
           "crlb_uniform_circular", "crlb_vertical_circular_far_from_axis", "crlb_vertical_circular_near_axis",
           "crlb_vertical_concentric_far_from_axis", "crlb_vertical_concentric_radius_gradient",
           "fim_circular_far_from_axis", "fim_uniform_circular"]


def crlb_known_height_vertical(l_R, l_T, offsets, m, P_T, areas, sigma2) -> float:
    """Closed-form 2-D CRLB for vertical PDs at one known height, 001 eq. (3.13)-(3.17).

        CRLB = (β₁ + β₂) / (α (β₁β₂ − γ²)),   α = (m+1)² P_T² (m+3)² (l_T(3) − l_R(3))^{2m+2} / (4π²)

    Assumes every PD points up (n = [0, 0, 1]), a_n(3) = 0 and the LED in every FOV (no indicator).

    Parameters
    ----------
    l_R : array_like (3,) [m]
        Receiver position (its height l_R(3) is known).
    l_T : array_like (3,) [m]
        LED position, above l_R.
    offsets : array_like (N, 3) [m]
        PD offsets, third column zero.
    m, P_T, areas, sigma2
        As in :func:`simo_fim` (σ_n² [W²] scalar or (N,)).

    Returns
    -------
    float [m²]
    """
    l_R = require_finite("l_R", l_R)
    l_T = require_finite("l_T", l_T)
    offsets = require_finite("offsets", offsets)
    if offsets.ndim != 2 or offsets.shape[1] != 3:
        raise MeasurementError(f"offsets must have shape (N, 3), got shape {offsets.shape}")
    if np.any(np.abs(offsets[:, 2]) > 1e-12):
        raise MeasurementError(f"offsets[:, 2] must be 0 (PDs at one height) for eq. (3.17), got {offsets[:, 2]!r}")
    N = offsets.shape[0]
    m = check_m(m)
    require_positive("P_T", P_T)
    S = per_pd("areas", areas, N)
    s2 = per_pd("sigma2", sigma2, N)
    H = float(l_T[2] - l_R[2])
    if H <= 0:
        raise MeasurementError(f"l_R = {l_R.tolist()!r} is at or above the LED (l_R(3) must be < l_T(3) = {l_T[2]})")
    rel = l_R + offsets - l_T                                                  # l_{R_n} − l_T
    w = S**2 / (s2 * np.sum(rel**2, axis=1) ** (m + 5.0))
    beta1 = np.sum(w * rel[:, 0] ** 2)
    beta2 = np.sum(w * rel[:, 1] ** 2)
    gamma = np.sum(w * rel[:, 0] * rel[:, 1])
    alpha = (m + 1.0) ** 2 * float(P_T) ** 2 * (m + 3.0) ** 2 * H ** (2.0 * m + 2.0) / (4.0 * math.pi**2)
    det = beta1 * beta2 - gamma**2
    if not det > SINGULAR_RTOL * max(beta1, beta2) ** 2:
        raise SingularGeometryError(f"l_R = {l_R.tolist()!r}: β₁β₂ − γ² = {det!r}, the 2×2 FIM (3.12) is singular")
    return float((beta1 + beta2) / (alpha * det))


class CircularArgs(NamedTuple):
    """The checked arguments of a uniform circular layout and its ã of 001 eq. (3.29)."""

    H: float
    N: int
    R: float
    beta: float
    m: float
    a_tilde: float


class ConcentricTerms(NamedTuple):
    """The terms of Proposition 1, 001 eq. (3.68)-(3.78): radii R_k, counts N_k, ĉ, G = N D², F = ½ Σ R_k² N_k."""

    radii: np.ndarray
    counts: np.ndarray
    c_hat: float
    G: float
    F: float


def _circular_args(H, N, R, beta, m, P_T, S, sigma2, n_min=3) -> CircularArgs:
    H = require_real("H", H)
    if not (math.isfinite(H) and H > 0):
        raise MeasurementError(f"H (LED height above the receiver) must be finite and > 0 m, got {H!r}")
    if isinstance(N, bool) or int(N) != N or int(N) < n_min:
        raise MeasurementError(f"N must be an integer >= {n_min} for this closed form (Table 3.1), got {N!r}")
    R = require_real("R", R)
    if not (math.isfinite(R) and R >= 0):
        raise MeasurementError(f"R must be finite and >= 0 m, got {R!r}")
    beta = require_real("beta", beta)
    if not (math.isfinite(beta) and abs(beta) < 0.5 * math.pi):
        raise MeasurementError(f"beta must lie in (-pi/2, pi/2) rad, got {beta!r}")
    m = check_m(m)
    for name, value in (("P_T", P_T), ("S", S), ("sigma2", sigma2)):
        require_positive(name, value)
    a_tilde = (m + 1.0) ** 2 * float(P_T) ** 2 * float(S) ** 2 * H ** (2.0 * m) / (4.0 * math.pi**2 * float(sigma2))
    return CircularArgs(H, int(N), R, beta, m, a_tilde)                         # ã of (3.29)


def fim_uniform_circular(d_x, d_y, H, N, R, beta, m, P_T, S, sigma2, shift=0.0) -> np.ndarray:
    """Exact 2×2 FIM of a uniform circular layout at known height, 001 eq. (3.26)-(3.31).

    Parameters
    ----------
    d_x, d_y : float [m]
        l_R(1) − l_T(1), l_R(2) − l_T(2) (3.22)-(3.23).
    H : float [m]
        l_T(3) − l_R(3) > 0 (3.18).
    N : int
        Number of PDs (>= 1).
    R : float [m]
        Layout radius.
    beta : float [rad]
        Elevation angle (3.25).
    m, P_T, S, sigma2
        Lambertian order, transmit power [W], PD area [m²], noise variance [W²] (identical PDs).
    shift : float [rad]
        ψ̄ of (3.20).

    Returns
    -------
    ndarray (2, 2) [1/m²]
        ã [[Σ A_n², Σ A_n B_n], [Σ A_n B_n, Σ B_n²]]. No FOV indicator: the LED is assumed in every FOV.
    """
    H, N, R, beta, m, a_tilde = _circular_args(H, N, R, beta, m, P_T, S, sigma2, n_min=1)
    d_x = finite_scalar("d_x", d_x)
    d_y = finite_scalar("d_y", d_y)
    psi = finite_scalar("shift", shift) + 2.0 * np.pi * np.arange(N) / N
    u1, u2, u3 = -d_x - R * np.cos(psi), -d_y - R * np.sin(psi), H
    d = np.sqrt(u1**2 + u2**2 + u3**2)                                            # (3.21)
    nu = math.sin(beta) * (np.cos(psi) * u1 + np.sin(psi) * u2) + math.cos(beta) * u3
    A = -math.sin(beta) * np.cos(psi) / d ** (m + 3) + (m + 3) * u1 * nu / d ** (m + 5)      # (3.30)
    B = -math.sin(beta) * np.sin(psi) / d ** (m + 3) + (m + 3) * u2 * nu / d ** (m + 5)      # (3.31)
    return a_tilde * np.array([[np.sum(A * A), np.sum(A * B)], [np.sum(A * B), np.sum(B * B)]])


def _crlb_2x2(J: np.ndarray, what: str) -> float:
    det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    if not det > SINGULAR_RTOL * max(abs(J[0, 0]), abs(J[1, 1])) ** 2:
        raise SingularGeometryError(f"{what}: the 2×2 FIM is singular (det = {det!r})")
    return float((J[0, 0] + J[1, 1]) / det)


def crlb_uniform_circular(d_x, d_y, H, N, R, beta, m, P_T, S, sigma2, shift=0.0) -> float:
    """Exact 2-D CRLB [m²] of a uniform circular layout at known height, 001 eq. (3.32).

    Parameters are those of :func:`fim_uniform_circular`.
    """
    J = fim_uniform_circular(d_x, d_y, H, N, R, beta, m, P_T, S, sigma2, shift)
    return _crlb_2x2(J, f"uniform circular layout at d = ({d_x}, {d_y})")


def crlb_circular_near_axis(H, N, R, beta, m, P_T, S, sigma2) -> float:
    """Lemma 1 (D/R → 0): CRLB ≈ 2 / J₁₁ [m²], 001 eq. (3.33)-(3.35).

        J₁₁ = (c̃/2) N [(H²+R²)² sin²β − 2(H²+R²)(m+3) R sin β (R sin β − H cos β)
                       + (m+3)² R² (R² sin²β + H² cos²β − H R sin 2β)],   c̃ = ã / (H²+R²)^{m+5}

    Exact at D = 0 (then every PD is at horizontal distance R from the LED axis). Parameters as in
    :func:`fim_uniform_circular` (N >= 3), without d_x, d_y.
    """
    H, N, R, beta, m, a_tilde = _circular_args(H, N, R, beta, m, P_T, S, sigma2)
    s, c, k = math.sin(beta), math.cos(beta), m + 3.0
    q = H * H + R * R
    c_tilde = a_tilde / q ** (m + 5.0)                                              # (3.35)
    J11 = 0.5 * c_tilde * N * (q * q * s * s - 2.0 * q * k * R * s * (R * s - H * c)
                               + k * k * R * R * (R * R * s * s + H * H * c * c - H * R * math.sin(2.0 * beta)))
    if not J11 > 0:
        raise SingularGeometryError(f"Lemma 1: J11 = {J11!r} (R = {R}, beta = {beta}): no information")
    return float(2.0 / J11)


def fim_circular_far_from_axis(d_x, d_y, H, N, R, beta, m, P_T, S, sigma2) -> np.ndarray:
    """Lemma 2 (R/D → 0): approximate 2×2 FIM, 001 eq. (3.44)-(3.46), c̄ = ã / (H² + D²)^{m+5} (3.48).

    Equal to the exact sums (3.26)-(3.31) with every d_n replaced by d = √(H² + D²) (verified numerically).
    N >= 7 (the sixth-order identities of Table 3.1); other parameters as in :func:`fim_uniform_circular`.

    Returns
    -------
    ndarray (2, 2) [1/m²]
    """
    H, N, R, beta, m, a_tilde = _circular_args(H, N, R, beta, m, P_T, S, sigma2, n_min=7)
    dx = finite_scalar("d_x", d_x)
    dy = finite_scalar("d_y", d_y)
    s, c, s2b, k = math.sin(beta), math.cos(beta), math.sin(2.0 * beta), m + 3.0
    D2 = dx * dx + dy * dy
    d2 = H * H + D2
    c_bar = a_tilde / d2 ** (m + 5.0)

    def diag(a, b):
        return c_bar * N / 8.0 * (
            4.0 * d2 * d2 * s * s - 8.0 * d2 * s * s * k * (a * a + R * R) + 4.0 * d2 * s2b * k * H * R
            + s * s * k * k * (4.0 * (a**4 + a * a * b * b + R**4) + R * R * (27.0 * a * a + b * b))
            - 4.0 * s2b * k * k * H * R * (4.0 * a * a + R * R) + 4.0 * c * c * k * k * H * H * (2.0 * a * a + R * R))

    J12 = c_bar / 4.0 * k * N * dx * dy * (s * s * (k * (13.0 * R * R + 2.0 * D2) - 4.0 * d2)
                                           - 8.0 * s2b * H * k * R + 4.0 * c * c * k * H * H)
    return np.array([[diag(dx, dy), J12], [J12, diag(dy, dx)]])


def crlb_circular_far_from_axis(d_x, d_y, H, N, R, beta, m, P_T, S, sigma2) -> float:
    """Lemma 2: CRLB ≈ (J₁₁ + J₂₂) / (J₁₁J₂₂ − J₁₂²) [m²], 001 eq. (3.43) with (3.44)-(3.46)."""
    J = fim_circular_far_from_axis(d_x, d_y, H, N, R, beta, m, P_T, S, sigma2)
    return _crlb_2x2(J, f"Lemma 2 at d = ({d_x}, {d_y})")


def crlb_vertical_circular_near_axis(H, N, R, m, P_T, S, sigma2) -> float:
    """Corollary 1 (β = 0, D ≪ R), 001 eq. (3.55) [m²]:

        CRLB ≈ 16 π² σ² (H² + R²)^{m+5} / (S² (m+1)² (m+3)² P_T² H^{2m+2} N R²)

    Parameters as in :func:`fim_uniform_circular` (N >= 3, R > 0).
    """
    H, N, R, _, m, _ = _circular_args(H, N, R, 0.0, m, P_T, S, sigma2)
    if R <= 0:
        raise MeasurementError(f"R must be > 0 m for Corollary 1, got {R!r}")
    return float(16.0 * math.pi**2 * sigma2 * (H * H + R * R) ** (m + 5.0)
                 / (S**2 * (m + 1.0) ** 2 * (m + 3.0) ** 2 * P_T**2 * H ** (2.0 * m + 2.0) * N * R * R))


def crlb_vertical_circular_far_from_axis(D, H, N, R, m, P_T, S, sigma2) -> float:
    """Corollary 2 (β = 0, D ≫ R), 001 eq. (3.64) [m²]:

        CRLB ≈ 8 π² σ² (H² + D²)^{m+5} / (S² (m+1)² (m+3)² P_T² H^{2m+2} N R²)

    (the R/D → 0 limit of (3.62), which keeps the factor 2 (D² + R²) / (2D² + R²)).

    Parameters
    ----------
    D : float [m]
        Horizontal distance of l_R from the point under the LED (3.24), >= 0.
    H, N, R, m, P_T, S, sigma2
        As in :func:`fim_uniform_circular` (N >= 3, R > 0).
    """
    H, N, R, _, m, _ = _circular_args(H, N, R, 0.0, m, P_T, S, sigma2)
    D = require_real("D", D)
    if not (math.isfinite(D) and D >= 0):
        raise MeasurementError(f"D must be finite and >= 0 m, got {D!r}")
    if R <= 0:
        raise MeasurementError(f"R must be > 0 m for Corollary 2, got {R!r}")
    return float(8.0 * math.pi**2 * sigma2 * (H * H + D * D) ** (m + 5.0)
                 / (S**2 * (m + 1.0) ** 2 * (m + 3.0) ** 2 * P_T**2 * H ** (2.0 * m + 2.0) * N * R * R))


def _concentric_terms(d_x, d_y, H, radii, per_circle, m, P_T, S, sigma2) -> ConcentricTerms:
    radii = require_finite("radii", radii).ravel()
    counts = np.broadcast_to(as_real_array("per_circle", per_circle), radii.shape)
    if np.any(counts < 3) or np.any(counts != np.round(counts)):
        raise MeasurementError(f"per_circle must be integers >= 3 (Table 3.1), got {np.asarray(per_circle)!r}")
    if np.any(radii < 0):
        raise MeasurementError(f"radii must be >= 0 m, got {radii.tolist()!r}")
    args = _circular_args(H, 3, 0.0, 0.0, m, P_T, S, sigma2)
    H, m = args.H, args.m
    dx = finite_scalar("d_x", d_x)
    dy = finite_scalar("d_y", d_y)
    N = float(np.sum(counts))
    alpha = (m + 1.0) ** 2 * P_T**2 * (m + 3.0) ** 2 * H ** (2.0 * m + 2.0) / (4.0 * math.pi**2)   # (3.16)
    c_hat = alpha * S**2 / sigma2 / (H * H + dx * dx + dy * dy) ** (m + 5.0)                       # (3.68), (3.73)
    G = N * (dx * dx + dy * dy)                                                                       # (3.77)
    F = 0.5 * float(np.sum(radii**2 * counts))                            # (3.78), corrected: N_k, not N_k²
    return ConcentricTerms(radii, counts, c_hat, G, F)


def crlb_vertical_concentric_far_from_axis(d_x, d_y, H, radii, per_circle, m, P_T, S, sigma2) -> float:
    """Proposition 1 (β = 0, D ≫ R, K uniform circles), 001 eq. (3.79) [m²]:

        CRLB ≈ (G + 2F) / (ĉ (G F + F²)),   G = N D²,  F = ½ Σ_k R_k² N_k,  ĉ = α S² / (σ² (H² + D²)^{m+5})

    (F corrected from the printed ½ Σ R_k² N_k²; see the module docstring). Decreasing in every R_k
    (:func:`crlb_vertical_concentric_radius_gradient`).

    Parameters
    ----------
    d_x, d_y : float [m]
        Horizontal offset of l_R from the LED.
    H : float [m]
        LED height above the receiver.
    radii : sequence of float [m]
        R_k.
    per_circle : int or sequence of int
        N_k (>= 3).
    m, P_T, S, sigma2
        As in :func:`fim_uniform_circular`.
    """
    c_hat, G, F = _concentric_terms(d_x, d_y, H, radii, per_circle, m, P_T, S, sigma2)[2:]
    if not F > 0:
        raise SingularGeometryError("Proposition 1: all radii are 0, the FIM is singular")
    return float((G + 2.0 * F) / (c_hat * (G * F + F * F)))


def crlb_vertical_concentric_radius_gradient(d_x, d_y, H, radii, per_circle, m, P_T, S, sigma2) -> np.ndarray:
    """∂CRLB/∂R_k of Proposition 1, 001 eq. (3.80) with ∂F/∂R_k = R_k N_k [m²/m], shape (K,); all ≤ 0."""
    radii, counts, c_hat, G, F = _concentric_terms(d_x, d_y, H, radii, per_circle, m, P_T, S, sigma2)
    if not F > 0:
        raise SingularGeometryError("Proposition 1: all radii are 0, the FIM is singular")
    return -(G * G + 2.0 * G * F + 2.0 * F * F) * radii * counts / (c_hat * (G * F + F * F) ** 2)
