"""The vehicle state and its process model (tracking.models.vehicle)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from filterpy.common import Q_continuous_white_noise
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

import scenarios
from tracking.errors import TrackingError
from tracking.models.vehicle import (
    IOMEGA,
    IPSI,
    IVX,
    IVY,
    IX,
    IY,
    NX,
    ProcessModel,
    sample_trajectory,
    state_error,
    state_from_scenario,
    tx_from_state,
)
from tracking.models.white_noise import cwna_block, cwna_block_cholesky

q_values = st.floats(min_value=0.0, max_value=10.0, allow_nan=False)


def test_matrices_match_filterpy_continuous_white_noise():
    """F is the NCV / NCT transition; with ψ_ref = 0, Q is filterpy's CWNA block per axis (x, y, ψ)."""
    dt = 0.005
    m = ProcessModel(dt=dt, q_long=0.7, q_lat=0.2, q_yaw=0.03)
    F = np.eye(6)
    F[IX, IVX] = F[IY, IVY] = F[IPSI, IOMEGA] = dt
    np.testing.assert_array_equal(m.F, F)
    Qf = Q_continuous_white_noise(dim=2, dt=dt, spectral_density=1.0)
    expected = np.zeros((6, 6))
    for (ip, iv), q in (((IX, IVX), 0.2), ((IY, IVY), 0.7), ((IPSI, IOMEGA), 0.03)):
        expected[np.ix_([ip, iv], [ip, iv])] = q * Qf
    np.testing.assert_allclose(m.Q, expected, rtol=1e-14, atol=0)


@settings(max_examples=60, deadline=None)
@given(q_long=q_values, q_lat=q_values, q_yaw=q_values, ref=st.floats(-3.0, 3.0),
       dt=st.floats(1e-4, 0.1))
def test_noise_factor_reproduces_q_also_for_zero_psd(q_long, q_lat, q_yaw, ref, dt):
    m = ProcessModel(dt=dt, q_long=q_long, q_lat=q_lat, q_yaw=q_yaw, ref_heading=ref)
    G = m.noise_factor()
    scale = max(np.max(np.abs(m.Q)), 1e-300)
    np.testing.assert_allclose(G @ G.T, m.Q, rtol=0, atol=1e-12 * scale)
    # Σ_a is diagonal in the target axes: q_long along (−sin ψ_ref, cos ψ_ref), q_lat along (cos ψ_ref, sin ψ_ref)
    u = np.array([-math.sin(ref), math.cos(ref)])
    n = np.array([math.cos(ref), math.sin(ref)])
    S = m.accel_psd
    assert u @ S @ u == pytest.approx(q_long, abs=1e-12 * (1 + q_long))
    assert n @ S @ n == pytest.approx(q_lat, abs=1e-12 * (1 + q_lat))
    assert n @ S @ u == pytest.approx(0.0, abs=1e-12 * (1 + q_long + q_lat))


def test_cwna_cholesky_closed_form():
    for dt in (1e-3, 0.005, 0.3):
        C = cwna_block_cholesky(dt)
        np.testing.assert_allclose(C @ C.T, cwna_block(dt), rtol=1e-13)
        np.testing.assert_allclose(C, np.linalg.cholesky(cwna_block(dt)), rtol=1e-12)


def test_backstep_inverts_prediction():
    m = ProcessModel()
    X = np.random.default_rng(1).normal(size=(5, 6))
    np.testing.assert_allclose(m.backstep(m.predict_state(X)), X, rtol=0, atol=1e-14)
    np.testing.assert_allclose(m.backstep(X), X @ np.linalg.inv(m.F).T, rtol=0, atol=1e-14)


def test_sample_trajectory_is_deterministic_without_noise(rng):
    m = ProcessModel(q_long=0.0, q_lat=0.0, q_yaw=0.0)
    x0 = np.array([0.3, 8.0, -0.2, 1.5, 0.01, 0.02])
    X = sample_trajectory(x0, 50, rng, m)
    expected = [x0]
    for _ in range(49):
        expected.append(m.F @ expected[-1])
    np.testing.assert_allclose(X, np.array(expected), rtol=0, atol=1e-12)


def test_sample_trajectory_statistics(rng):
    """x_n − Fⁿ x0 ~ N(0, Σ_k F^k Q F^kᵀ): the sample covariance of N draws against the closed form.

    Tolerance from the sample size: each normalised quadratic form eᵀ C⁻¹ e is χ²(6); their sum over N draws is
    χ²(6N) — tested at the 1e-4 two-sided level — and every diagonal variance has relative s.d. √(2/(N−1)) (5 σ).
    """
    m = ProcessModel(dt=0.05, q_long=0.8, q_lat=0.3, q_yaw=0.02, ref_heading=0.4)
    x0 = np.array([0.0, 6.0, 0.1, 2.0, 0.4, 0.0])
    n, N = 12, 3000
    ends = np.array([sample_trajectory(x0, n, rng, m)[-1] for _ in range(N)])
    Fn = np.linalg.matrix_power(m.F, n - 1)
    C = sum(np.linalg.matrix_power(m.F, k) @ m.Q @ np.linalg.matrix_power(m.F, k).T for k in range(n - 1))
    e = ends - Fn @ x0
    stat = float(np.sum(e * np.linalg.solve(C, e.T).T))
    lo, hi = chi2.ppf([5e-5, 1 - 5e-5], 6 * N)
    assert lo < stat < hi
    S = np.cov(e.T)
    rel = np.abs(np.diag(S) / np.diag(C) - 1)
    assert np.all(rel < 5 * math.sqrt(2 / (N - 1)))


def test_tx_from_state_is_a_rigid_body():
    X = np.array([[0.2, 7.0, 0, 0, 0.3, 0], [-1.0, 12.0, 0, 0, -0.1, 0]])
    tx = tx_from_state(X, 1.6)
    assert tx.shape == (2, 2, 2)
    np.testing.assert_allclose(np.hypot(*(tx[:, 1] - tx[:, 0]).T), 1.6)
    np.testing.assert_allclose(np.arctan2(*(tx[:, 1] - tx[:, 0])[:, ::-1].T), X[:, IPSI])
    np.testing.assert_array_equal(tx[:, 0], X[:, :2])


def test_state_from_scenario_matches_its_geometry():
    scn = scenarios.get("join")
    X = state_from_scenario(scn)
    assert X.shape == (scn.n_steps, NX)
    np.testing.assert_allclose(tx_from_state(X, scn.D), scn.tx, atol=1e-9)
    # the relative velocity is the time derivative of TX1 (central differences, O(dt²))
    dt = 1 / scn.rate_hz
    fd = (scn.tx[2:, 0] - scn.tx[:-2, 0]) / (2 * dt)
    np.testing.assert_allclose(X[1:-1, [IVX, IVY]], fd, atol=1e-6)


def test_state_error_wraps_heading():
    a = np.array([0, 0, 0, 0, math.pi - 0.01, 0])
    b = np.array([0, 0, 0, 0, -math.pi + 0.01, 0])
    assert state_error(a, b)[IPSI] == pytest.approx(-0.02)


@pytest.mark.parametrize("field,value", [("dt", 0.0), ("dt", math.nan), ("q_long", -1.0), ("q_lat", math.inf),
                                         ("q_yaw", -1e-9), ("ref_heading", math.nan)])
def test_bad_parameters_name_themselves(field, value):
    with pytest.raises(TrackingError, match=field):
        ProcessModel(**{field: value})


def test_bad_sampling_input(rng):
    m = ProcessModel()
    with pytest.raises(TrackingError, match="x0"):
        sample_trajectory(np.zeros(5), 10, rng, m)
    with pytest.raises(TrackingError, match="n must"):
        sample_trajectory(np.zeros(6), 0, rng, m)


def test_model_pickles_and_compares():
    m = ProcessModel(q_long=0.3)
    m2 = pickle.loads(pickle.dumps(m))
    assert m2 == m
    np.testing.assert_array_equal(m2.Q, m.Q)
    assert m.with_(q_yaw=0.0).q_yaw == 0.0
