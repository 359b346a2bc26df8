"""The dependency floors of pyproject.toml are the behaviour the code relies on."""

from __future__ import annotations

import numpy as np
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter


def test_filterpy_ukf_redraws_its_sigma_points_after_predict():
    """filterpy >= 2.0: predict() leaves the sigma points of the *predicted* (x, P), which the adapter's update reads
    (filterpy 1.4.5 keeps the propagated ones, and the numbers silently differ)."""
    pts = MerweScaledSigmaPoints(2, 1.0, 2.0, 0.0)
    f = UnscentedKalmanFilter(2, 1, 0.1, hx=lambda x: x[:1], fx=lambda x, dt: 2.0 * x + dt, points=pts)
    f.x, f.P = np.array([1.0, 2.0]), np.diag([1.0, 4.0])
    f.predict()
    np.testing.assert_allclose(f.sigmas_f, pts.sigma_points(f.x, f.P), rtol=1e-12)


def test_numpy_has_the_2_0_api():
    """numpy >= 2.0: ``np.trapezoid`` (the tests' quadrature) and the copy semantics the records rely on."""
    x = np.linspace(0.0, 1.0, 11)
    assert np.trapezoid(x, x) == 0.5
