"""The vehicle methods' fast kernels vectorised over a stack of states: h (n, m) and H = ∂h/∂x (n, m, 6) at once.

Same formulas as the single-state kernels of :mod:`tracking.methods.vehicle` (000 eq. 8/21, 10/23, 6/19,
12-13/24), evaluated on numpy arrays with a leading stack axis: the batched filter path
(:mod:`tracking.filters.loop`) linearises all Monte Carlo runs of a step with one call.
``tests/tracking/test_batched.py`` checks them against the single-state kernels and finite differences.
"""

from __future__ import annotations

import numpy as np

from tracking.models.vehicle import IOMEGA, IPSI, IVX, IVY, IX, IY, NX


def range_rows(xj, yj, xr):
    """d = |(xj − xr, yj)| and ∂d/∂(xj, yj) on arrays (000 eq. 21)."""
    dx = xj - xr
    d = np.hypot(dx, yj)
    return d, dx / d, yj / d


def bearing_rows(xj, yj, xr):
    """θ = atan2(yj, xj − xr) and ∂θ/∂(xj, yj) on arrays (000 eq. 23)."""
    dx = xj - xr
    rho2 = dx * dx + yj * yj
    return np.arctan2(yj, dx), -yj / rho2, dx / rho2


def two_tx_batch_kernel(row_fn):
    """(X (n, 6), L, D, dt) → (h (n, 4), H (n, 4, 6)) for the rows [TX1→RX1, TX2→RX1, TX1→RX2, TX2→RX2]."""
    def kernel(X, L, D, dt):
        x11, y11 = X[:, IX], X[:, IY]
        c, s = np.cos(X[:, IPSI]), np.sin(X[:, IPSI])
        x12, y12 = x11 + D * c, y11 + D * s
        n = X.shape[0]
        h = np.empty((n, 4))
        H = np.zeros((n, 4, NX))
        k = 0
        for xr in (0.0, L):
            g, gx, gy = row_fn(x11, y11, xr)
            h[:, k] = g
            H[:, k, IX], H[:, k, IY] = gx, gy
            k += 1
            g, gx, gy = row_fn(x12, y12, xr)
            h[:, k] = g
            H[:, k, IX], H[:, k, IY], H[:, k, IPSI] = gx, gy, D * (gy * c - gx * s)
            k += 1
        return h, H
    return kernel


rtof_batch_kernel = two_tx_batch_kernel(range_rows)
aoa2_batch_kernel = two_tx_batch_kernel(bearing_rows)


def pdoa_batch_kernel(X, L, D, dt):
    """Δd_A, Δd_B and their Jacobian on a stack (000 eq. 6, 19), TX2 = (x11 + D, y11)."""
    x11, y11 = X[:, IX], X[:, IY]
    n = X.shape[0]
    h = np.empty((n, 2))
    H = np.zeros((n, 2, NX))
    for k, xr in enumerate((0.0, L)):
        d1, gx1, gy1 = range_rows(x11, y11, xr)
        d2, gx2, gy2 = range_rows(x11 + D, y11, xr)
        h[:, k] = d1 - d2
        H[:, k, IX], H[:, k, IY] = gx1 - gx2, gy1 - gy2
    return h, H


def aoa1_batch_kernel(X, L, D, dt, offset=None):
    """AoA1 (000 eq. 12-13, 24) on a stack through the back-step map; ``offset`` (6,) or (n, 6) is subtracted from
    the back-stepped previous state (:func:`tracking.methods.vehicle.aoa1_kernel`)."""
    x11, y11, vx, vy = X[:, IX], X[:, IY], X[:, IVX], X[:, IVY]
    psi_p = X[:, IPSI] - dt * X[:, IOMEGA]
    xa, ya = x11 - dt * vx, y11 - dt * vy
    if offset is not None:
        offset = np.asarray(offset, dtype=float)
        xa, ya, psi_p = xa - offset[..., IX], ya - offset[..., IY], psi_p - offset[..., IPSI]
    c, s = np.cos(psi_p), np.sin(psi_p)
    pts = ((xa, ya), (x11, y11), (xa + D * c, ya + D * s), (x11 + D * c, y11 + D * s))
    n = X.shape[0]
    h = np.empty((n, 6))
    H = np.zeros((n, 6, NX))
    for row, (px, py) in enumerate(pts):
        g, gx, gy = bearing_rows(px, py, 0.0)
        h[:, row] = g
        H[:, row, IX], H[:, row, IY] = gx, gy
        if row in (0, 2):
            H[:, row, IVX], H[:, row, IVY] = -dt * gx, -dt * gy
        if row in (2, 3):
            gp = D * (gy * c - gx * s)
            H[:, row, IPSI], H[:, row, IOMEGA] = gp, -dt * gp
    dx, dy = x11 - xa, y11 - ya
    s2 = dx * dx + dy * dy
    sv = np.sqrt(s2)
    h[:, 4] = np.arctan2(dx, dy)
    h[:, 5] = sv
    H[:, 4, IVX], H[:, 4, IVY] = dt * dy / s2, -dt * dx / s2
    H[:, 5, IVX], H[:, 5, IVY] = dt * dx / sv, dt * dy / sv
    return h, H
