"""A not-a-knot cubic interpolating spline in numpy + LAPACK, equal bit for bit to ``scipy.interpolate.CubicSpline``
(default ``bc_type='not-a-knot'``, ``extrapolate=True``) without importing ``scipy.interpolate``.

Why: ``scipy.interpolate`` pulls in ``scipy.optimize``, ``scipy.spatial`` and ``scipy.special``'s array-API
docstring machinery, 0.1-0.2 s of every process start (``python -X importtime``), while the lens QRX
(:mod:`.procedures.qrx_planoconvex`) and the phase counter's quantisation term (:mod:`.procedures.counter_fast`)
only need a cubic spline through a table. The construction repeats scipy's arithmetic in the same order:

* slopes m_i = Δy_i / Δx_i; the first derivatives s solve the tridiagonal system
  Δx_i s_{i-1} + 2 (Δx_{i-1} + Δx_i) s_i + Δx_{i-1} s_{i+1} = 3 (Δx_i m_{i-1} + Δx_{i-1} m_i), i = 1 … n−2,
  closed by the not-a-knot rows (third derivative continuous at x_1 and x_{n−2}); solved by LAPACK ``dgtsv``
  (Gaussian elimination with partial pivoting), which is what ``scipy.linalg.solve_banded((1, 1), …)`` calls;
* the Hermite coefficients on [x_i, x_{i+1}]: with t = (s_i + s_{i+1} − 2 m_i) / Δx_i,
  c₃ = t / Δx_i, c₂ = (m_i − s_i) / Δx_i − t, c₁ = s_i, c₀ = y_i, so p(x) = Σ_k c_k (x − x_i)^k;
* evaluation as scipy's ``PPoly``: the interval by binary search (the first / last piece extrapolates), then the
  power sum Σ_k c_k · (x − x_i)^(k−ν) · k!/(k−ν)! accumulated from the constant term up.

``tests/measurement/test_spline.py`` compares values and the first two derivatives with scipy's on dense grids.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgtsv

from .errors import MeasurementError

__all__ = ["CubicSpline"]


class CubicSpline:
    """Not-a-knot cubic spline through (x, y) (n ≥ 4 knots, x strictly increasing, all finite).

    Parameters
    ----------
    x : (n,) array_like
        Knots, strictly increasing.
    y : (n,) array_like
        Values at the knots.

    Attributes
    ----------
    x : (n,) ndarray
        The knots (breakpoints).
    c : (4, n − 1) ndarray
        Coefficients, highest power first (``scipy.interpolate.PPoly``'s layout).

    Raises
    ------
    MeasurementError
        Fewer than 4 knots, shapes that differ, non-finite values, or knots that do not increase.
    """

    def __init__(self, x, y):
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        if x.ndim != 1 or x.shape != y.shape or x.size < 4:
            raise MeasurementError(f"x and y must be 1-D of the same length >= 4, got shapes {x.shape}, {y.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
            raise MeasurementError("x and y must be finite")
        dx = np.diff(x)
        if np.any(dx <= 0):
            raise MeasurementError("x must be strictly increasing")
        n = x.size
        slope = np.diff(y) / dx
        # the tridiagonal system of scipy.interpolate.CubicSpline, rows 1 .. n-2 and the not-a-knot rows
        diag = np.zeros(n)
        upper = np.zeros(n - 1)
        lower = np.zeros(n - 1)
        b = np.empty(n)
        diag[1:-1] = 2 * (dx[:-1] + dx[1:])
        upper[1:] = dx[:-1]
        lower[:-1] = dx[1:]
        b[1:-1] = 3 * (dx[1:] * slope[:-1] + dx[:-1] * slope[1:])
        diag[0] = dx[1]
        upper[0] = x[2] - x[0]
        d = x[2] - x[0]
        b[0] = ((dx[0] + 2 * d) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / d
        diag[-1] = dx[-2]
        lower[-1] = x[-1] - x[-3]
        d = x[-1] - x[-3]
        b[-1] = (dx[-1] ** 2 * slope[-2] + (2 * d + dx[-1]) * dx[-2] * slope[-1]) / d
        _, _, _, s, info = dgtsv(lower, diag, upper, b[:, None], 1, 1, 1, 1)
        if info != 0:
            raise MeasurementError(f"the spline's tridiagonal system is singular (LAPACK dgtsv info {info})")
        s = s[:, 0]
        t = (s[:-1] + s[1:] - 2 * slope) / dx
        self.x = x
        self.c = np.stack((t / dx, (slope - s[:-1]) / dx - t, s[:-1], y[:-1]))

    def __call__(self, xq, nu: int = 0) -> np.ndarray:
        """The spline (``nu`` = 0) or its ``nu``-th derivative (0 ≤ ``nu`` ≤ 3) at ``xq``; the end pieces
        extrapolate; NaN where ``xq`` is NaN. Shape of ``xq``."""
        if nu not in (0, 1, 2, 3):
            raise MeasurementError(f"nu must be 0, 1, 2 or 3, got {nu!r}")
        xq = np.asarray(xq, dtype=float)
        i = np.clip(np.searchsorted(self.x, xq, side="right") - 1, 0, self.x.size - 2)
        s = xq - self.x[i]
        res = np.zeros(xq.shape)
        z = np.ones(xq.shape)
        for kp in range(4):                     # the power of (x - x_i), constant term first
            if kp < nu:
                continue
            prefactor = 1.0
            for k in range(kp, kp - nu, -1):
                prefactor *= k
            res = res + self.c[3 - kp][i] * z * prefactor
            if kp < 3:
                z = z * s
        if nu == 3:                             # a constant piece: carry NaN of xq as scipy does
            res = np.where(np.isnan(s), np.nan, res)
        return res
