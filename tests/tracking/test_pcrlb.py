"""Posterior CRLB (Tichavský et al. 1998) against the Kalman filter on linear-Gaussian models."""

from __future__ import annotations

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from tracking.errors import TrackingError
from tracking.methods.information import measurement_information
from tracking.metrics.pcrlb import pcrlb, pcrlb_information_form
from tracking.models.vehicle import NX, ProcessModel

P0 = np.diag([0.2, 0.2, 0.5, 0.5, 0.05, 0.02]) ** 2


def linear_sequence(rng, n, m=3, missing=()):
    H = rng.normal(size=(n, m, NX))
    var = rng.uniform(0.01, 0.2, size=(n, m)) ** 2                    # time-varying R
    for k in missing:
        var[k] = np.nan
    return H, var


def kalman_covariances(process, H, var):
    kf = KalmanFilter(dim_x=NX, dim_z=H.shape[1])
    kf.P, kf.F, kf.Q = P0.copy(), process.F, process.Q
    out = []
    for k in range(H.shape[0]):
        if k:
            kf.predict()
        if np.all(np.isfinite(var[k])):
            kf.H = H[k]
            kf.update(np.zeros(H.shape[1]), R=np.diag(var[k]))
        out.append(kf.P.copy())
    return np.array(out)


@pytest.mark.parametrize("q_yaw", [1e-3, 0.0])            # 0: a singular Q (the covariance form handles it)
def test_pcrlb_equals_kalman_covariance_on_a_linear_gaussian_model(rng, q_yaw):
    """For x_{k+1} = F x_k + w, z_k = H_k x_k + v_k the Kalman covariance is the PCRLB: they must coincide,
    with time-varying H and R and predict-only steps (no information)."""
    process = ProcessModel(dt=0.02, q_long=0.5, q_lat=0.1, q_yaw=q_yaw)
    H, var = linear_sequence(rng, 150, missing=(0, 37, 38, 90))
    bound = pcrlb(process.F, process.Q, P0, measurement_information(H, var))
    kf = kalman_covariances(process, H, var)
    np.testing.assert_allclose(bound.bound, kf, rtol=1e-8, atol=1e-12 * np.abs(kf).max())
    np.testing.assert_allclose(np.linalg.inv(bound.information), bound.bound, rtol=1e-8,
                               atol=1e-12 * np.abs(kf).max())
    np.testing.assert_allclose(bound.std([0, 1]), np.sqrt(kf[:, [0, 1], [0, 1]]), rtol=1e-8)


def test_information_form_of_tichavsky_equals_covariance_form(rng):
    """Tichavský et al. eq. (21) (D11, D12, D22 with Q⁻¹) and the covariance form agree for an invertible Q."""
    process = ProcessModel(dt=0.05, q_long=0.3, q_lat=0.2, q_yaw=0.01)
    H, var = linear_sequence(rng, 60, missing=(10,))
    Jz = measurement_information(H, var)
    a = pcrlb(process.F, process.Q, P0, Jz)
    b = pcrlb_information_form(process.F, process.Q, P0, Jz)
    np.testing.assert_allclose(a.information, b.information, rtol=1e-7, atol=1e-9 * np.abs(a.information).max())


def test_measurement_information(rng):
    H, var = linear_sequence(rng, 4, missing=(2,))
    var[3, 1] = np.nan                                           # one missing observation at a step
    J = measurement_information(H, var)
    np.testing.assert_allclose(J[0], H[0].T @ np.diag(1 / var[0]) @ H[0], rtol=1e-12)
    np.testing.assert_array_equal(J[2], np.zeros((NX, NX)))
    keep = [0, 2]
    np.testing.assert_allclose(J[3], H[3, keep].T @ np.diag(1 / var[3, keep]) @ H[3, keep], rtol=1e-12)
    with pytest.raises(TrackingError, match="shape"):
        measurement_information(H, var[:, :2])


def test_bound_only_shrinks_with_information(rng):
    """More information (smaller R) gives a smaller bound in the Loewner order at every step."""
    process = ProcessModel()
    H, var = linear_sequence(rng, 50)
    a = pcrlb(process.F, process.Q, P0, measurement_information(H, var)).bound
    b = pcrlb(process.F, process.Q, P0, measurement_information(H, var / 4)).bound
    assert all(np.linalg.eigvalsh(a[k] - b[k]).min() > -1e-12 for k in range(50))


def test_bad_input():
    process = ProcessModel()
    with pytest.raises(TrackingError, match="P0 must be positive definite"):
        pcrlb(process.F, process.Q, -P0, np.zeros((3, NX, NX)))
    with pytest.raises(TrackingError, match="Jz"):
        pcrlb(process.F, process.Q, P0, np.zeros((3, NX)))
