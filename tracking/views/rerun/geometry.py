"""Geometry of the drawn shapes, pure numpy (tested on their own): n-σ covariance ellipses sampled as polylines,
ellipsoid half sizes and orientations, the ego frame → road frame map and the target's outline.
"""

from __future__ import annotations

import math

import numpy as np

from measurement.lazy import lazy_module
from tracking.errors import TrackingError
from tracking.views.rerun.entities import DEFAULT_N_SIGMA, ELLIPSE_POINTS

spatial = lazy_module("scipy.spatial")
"""scipy.spatial (for its ``transform.Rotation``), imported at the first ellipsoid (:mod:`measurement.lazy`)."""


def check_n_sigma(n_sigma: float) -> float:
    """``n_sigma`` as a float, refused unless finite and > 0."""
    n = float(n_sigma)
    if not (math.isfinite(n) and n > 0):
        raise TrackingError(f"n_sigma must be finite and > 0, got {n_sigma!r}")
    return n


def covariance_ellipses(centers, cov, n_sigma: float = DEFAULT_N_SIGMA, n_points: int = ELLIPSE_POINTS
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Closed n-σ ellipses {c + n A u : |u| = 1}, A Aᵀ = C, sampled as polylines.

    Every point p satisfies (p − c)ᵀ C⁻¹ (p − c) = n²: the boundary of the region holding the Gaussian's mass
    1 − exp(−n²/2) (98.9 % for n = 3).

    Parameters
    ----------
    centers : (k, 2) [m]
    cov : (k, 2, 2) [m²]
        Symmetric positive semi-definite (negative eigenvalues from round-off are clipped to 0).
    n_sigma : float
    n_points : int
        Points per ellipse including the repeated first point (>= 4).

    Returns
    -------
    strips : (k', n_points, 2) [m]
        One ellipse per finite row.
    keep : (k,) bool
        Rows with finite center and covariance.
    """
    n = check_n_sigma(n_sigma)
    c = np.asarray(centers, dtype=float)
    C = np.asarray(cov, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or C.shape != (c.shape[0], 2, 2):
        raise TrackingError(f"centers must be (k, 2) and cov (k, 2, 2), got {c.shape} and {C.shape}")
    if int(n_points) < 4:
        raise TrackingError(f"n_points must be >= 4, got {n_points!r}")
    keep = np.all(np.isfinite(c), axis=1) & np.all(np.isfinite(C), axis=(1, 2))
    Cs = 0.5 * (C[keep] + np.swapaxes(C[keep], 1, 2))
    w, V = np.linalg.eigh(Cs)
    A = V * np.sqrt(np.clip(w, 0.0, None))[:, None, :]
    ang = np.linspace(0.0, 2.0 * np.pi, int(n_points))
    ang[-1] = 0.0
    u = np.stack([np.cos(ang), np.sin(ang)], axis=0)            # (2, m)
    strips = c[keep][:, None, :] + n * np.einsum("kij,jm->kmi", A, u)
    return strips, keep


def ellipsoid_axes(cov, n_sigma: float = DEFAULT_N_SIGMA) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half sizes and orientation of n-σ covariance ellipsoids (``rr.Ellipsoids3D``).

    Parameters
    ----------
    cov : (k, 3, 3) or (k, 2, 2) [m²]
        A (k, 2, 2) covariance (known height, 001 eq. 3.11) is padded with a zero z variance (a flat ellipse).
    n_sigma : float

    Returns
    -------
    half_sizes : (k', 3) [m]
        n √λ along the principal axes.
    quaternions : (k', 4)
        Rotation from the ellipsoid's axes to the frame, (x, y, z, w).
    keep : (k,) bool
        Rows with a finite covariance.
    """

    n = check_n_sigma(n_sigma)
    C = np.asarray(cov, dtype=float)
    if C.ndim != 3 or C.shape[1:] not in ((2, 2), (3, 3)):
        raise TrackingError(f"cov must be (k, 3, 3) or (k, 2, 2), got {C.shape}")
    if C.shape[1] == 2:
        C3 = np.zeros((C.shape[0], 3, 3))
        C3[:, :2, :2] = C
        C = C3
    keep = np.all(np.isfinite(C), axis=(1, 2))
    Cs = 0.5 * (C[keep] + np.swapaxes(C[keep], 1, 2))
    w, V = np.linalg.eigh(Cs)
    # a rotation needs det +1: flip the last axis of left-handed eigenbases (an ellipsoid is symmetric)
    V[np.linalg.det(V) < 0, :, 2] *= -1.0
    half = n * np.sqrt(np.clip(w, 0.0, None))
    quat = spatial.transform.Rotation.from_matrix(V).as_quat() if V.shape[0] else np.zeros((0, 4))
    return half, quat, keep


def ego_to_road(points, ego_pose, front: float, L: float) -> np.ndarray:
    """Ego-frame points → road frame, per step.

    The ego frame has its origin at RX1 (the ego's front-left light unit) with +x to its right, r = (sin h, −cos h),
    and +y forward, f = (cos h, sin h) (docs/ARCHITECTURE.md); RX1 = rear axle + front · f + (L/2) · left in the
    road frame (:mod:`scenarios.vehicles`).

    Parameters
    ----------
    points : (n, ..., 2) [m]
    ego_pose : (n, 3) [m, m, rad]
        Rear-axle centre and heading of the ego in the road frame.
    front : float [m]
        Front face ahead of the rear axle (length − rear overhang).
    L : float [m]
        Receiver separation.
    """
    p = np.asarray(points, dtype=float)
    pose = np.asarray(ego_pose, dtype=float)
    h = pose[:, 2]
    f = np.stack([np.cos(h), np.sin(h)], axis=-1)
    r = np.stack([np.sin(h), -np.cos(h)], axis=-1)
    rx1 = pose[:, :2] + front * f - 0.5 * L * r
    shape = (pose.shape[0],) + (1,) * (p.ndim - 2) + (2,)
    return (rx1.reshape(shape) + p[..., :1] * r.reshape(shape) + p[..., 1:2] * f.reshape(shape))


def target_outline(tx: np.ndarray, psi: np.ndarray, length: float) -> np.ndarray:
    """Closed outline (n, 5, 2) of a target whose rear corners are TX1 (left), TX2 (right), in the ego frame.

    The target's forward direction in the ego frame is (−sin ψ, cos ψ) (docs/ARCHITECTURE.md).
    """
    fwd = np.stack([-np.sin(psi), np.cos(psi)], axis=-1)[:, None, :] * length
    t1, t2 = tx[:, 0:1], tx[:, 1:2]
    return np.concatenate([t1, t1 + fwd, t2 + fwd, t2, t1], axis=1)
