"""QRX AoA measurement and AoA2: exact noise-free estimator, unbiasedness, Gaussianity, linearised variance, validity.

Statistical tests use α = 0.001 each (means within 4σ/√K: α ≈ 6e-5); about 110 assertions here, so the
family-wise false-alarm probability is ≤ 11 % by Bonferroni. All draws are seeded: a failure is reproducible.
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from measurement.errors import MeasurementError
from measurement.geometry import AoA2
from measurement.link import link_geometry
from measurement.presets import TABLE_I_HIGH, TABLE_I_LOW
from measurement.procedures.aoa import (
    AoA2Procedure,
    aoa_from_iq,
    aoa_second_order,
    aoa_variance,
    ratio_variance,
    sample_angles,
)
from measurement.procedures.base import Procedure, measure
from measurement.procedures.qrx import QRXOptics
from measurement.procedures.receiver import link_budget, tone_phasors

from . import chi2_variance_bounds, oblique_link, parallel_link, static_link

PARAMS = (TABLE_I_LOW, TABLE_I_HIGH)
ALPHA = 1e-3


def test_protocol_and_names():
    proc = AoA2Procedure(qrx="aperture")
    assert isinstance(proc, Procedure)
    assert proc.name == "aoa2"
    assert proc.observation_names == AoA2.observation_names
    assert proc.angular == (True,) * 4
    with pytest.raises(dataclasses.FrozenInstanceError):
        proc.min_snr = 1.0
    with pytest.raises(MeasurementError, match="saturation_margin"):
        AoA2Procedure(qrx="aperture", saturation_margin=float("nan"))


def cell_phasors(link, params, optics=None):
    b = link_budget(link, params, optics)
    return b, tone_phasors(b.cell_amplitude, b.delay[:, :, None, :], params)        # (n, i, c, j)


@settings(max_examples=150, deadline=None)
@given(x=st.floats(-8.0, 8.0), y=st.floats(2.0, 40.0), psi=st.floats(-0.4, 0.4),
       scale=st.floats(0.01, 100.0), phase=st.floats(-math.pi, math.pi))
def test_noise_free_estimator_recovers_the_angles(x, y, psi, scale, phase):
    """g_QRX applied to noise-free per-cell statistics returns θ_ij = atan2 of the geometry; any common complex
    factor (unknown H, clock phase) cancels."""
    link = static_link((x, y), psi, n=1)
    b, X = cell_phasors(link, TABLE_I_LOW)
    ok = b.visible[0]
    theta = aoa_from_iq(np.moveaxis(X, 2, 2) * scale * np.exp(1j * phase), QRXOptics.for_params(TABLE_I_LOW))
    np.testing.assert_allclose(theta[0][ok], link.aoa[0][ok], atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(x=st.floats(-5.0, 5.0), y=st.floats(2.0, 30.0), psi=st.floats(-0.5, 0.5))
def test_truth_matches_observation_model(x, y, psi):
    link = static_link((x, y), psi, n=1)
    P = link.tx.reshape(1, 4)
    np.testing.assert_allclose(AoA2Procedure(qrx="aperture").truth(link), AoA2(link.L).h(P), atol=1e-12)


def delta_method_variance(link, params):
    """Independent linearisation: finite-difference gradient of g_QRX in the four cell amplitudes, weighted by
    each cell's in-phase noise variance 2σ_c²/N."""
    op = QRXOptics.for_params(params)
    b = link_budget(link, params, op)
    out = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            A = b.cell_amplitude[0, i, :, j]
            grad = np.empty(4)
            for c in range(4):
                h = 1e-6 * A.sum()
                e = np.zeros(4)
                e[c] = h
                grad[c] = (op.g_qrx(A + e) - op.g_qrx(A - e)) / (2 * h)
            out[i, j] = np.sum(grad**2 * b.cell_iq_var[0, i])
    return out.ravel()


GEOMETRIES = {"5m": ((0.0, 5.0), 0.0), "10m": ((0.0, 10.0), 0.0), "15m": ((0.0, 15.0), 0.0),
              "oblique": ((-3.0, 4.0), 0.3)}


@pytest.mark.parametrize("params", PARAMS, ids=lambda p: p.condition)
@pytest.mark.parametrize("geom", GEOMETRIES.values(), ids=GEOMETRIES.keys())
def test_unbiased_gaussian_and_linearised_variance(rng, params, geom):
    link = static_link(*geom, n=1)
    proc = AoA2Procedure(qrx="aperture")
    assert proc.validity(link, params).valid.all()
    var = proc.variance(link, params)[0]
    np.testing.assert_allclose(var, delta_method_variance(link, params), rtol=1e-5)
    K = 20_000
    err = (proc.sample(link, params, rng, K) - proc.truth(link)[:, None])[0]
    for m in range(4):
        lo, hi = chi2_variance_bounds(var[m], K, ALPHA)
        assert lo < np.var(err[:, m], ddof=1) < hi
    # unbiased and close to Gaussian on K = 2000 independent draws: D'Agostino-Pearson at α = 0.001 has power for
    # |skewness| ≳ 0.2 or |excess kurtosis| ≳ 0.6; the curvature of the map gives skewness up to 0.12 at these
    # geometries (aoa module docstring), which a 2e4-draw test would resolve (test_second_order_effects_...).
    K2 = 2000
    err = (proc.sample(link, params, rng, K2) - proc.truth(link)[:, None])[0]
    for m in range(4):
        assert abs(err[:, m].mean()) < 4 * math.sqrt(var[m] / K2)
        assert stats.normaltest(err[:, m]).pvalue > ALPHA


def test_second_order_effects_of_the_curved_map(rng):
    """The documented worst case (oblique, high noise, TX1 → RX2): the skewness of θ̂ matches the leading-order
    prediction 3 gᵀΣHΣg/(gᵀΣg)^{3/2} of the curved map, and its bias is a few hundredths of σ."""
    link = oblique_link(n=1)
    params = TABLE_I_HIGH
    proc = AoA2Procedure(qrx="aperture")
    assert proc.validity(link, params).valid[0]
    bias, skew, eta = aoa_second_order(link_budget(link, params), QRXOptics.for_params(params))
    assert skew[0, 1, 0] == pytest.approx(-0.12, abs=0.01) and eta[0, 1, 0] < 0.1
    K = 50_000
    err = (proc.sample(link, params, rng, K) - proc.truth(link)[:, None])[0, :, 2]
    assert abs(stats.skew(err) - skew[0, 1, 0]) < 4 * math.sqrt(6 / K)
    assert abs(err.mean() - bias[0, 1, 0]) < 4 * err.std() / math.sqrt(K)
    assert abs(bias[0, 1, 0]) < 0.05 * err.std()


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-6.0, 6.0), y=st.floats(3.0, 20.0), psi=st.floats(-0.3, 0.3))
def test_second_order_against_finite_differences(x, y, psi):
    """Gradient / Hessian behind η: ½ tr(HΣ) from a numerical Hessian of g_QRX in the column amplitudes."""
    link = static_link((x, y), psi, n=1)
    params = TABLE_I_HIGH
    op = QRXOptics.for_params(params)
    b = link_budget(link, params, op)
    rho, var = ratio_variance(b)
    if not b.visible[0, 0, 0] or abs(rho[0, 0, 0]) < 1e-3:      # s(ρ) has a curvature kink at ρ = 0 (ℓ = w)
        return
    bias, _, _ = aoa_second_order(b, op)
    a = b.cell_amplitude[0, 0, :, 0]
    P, M = a[1] + a[3], a[0] + a[2]
    vP, vM = b.cell_iq_var[0, 0, 1] + b.cell_iq_var[0, 0, 3], b.cell_iq_var[0, 0, 0] + b.cell_iq_var[0, 0, 2]

    def theta(p, m):
        return op.g_qrx(np.array([m / 2, p / 2, m / 2, p / 2]))

    h = 1e-3 * (P + M)
    d2P = (theta(P + h, M) - 2 * theta(P, M) + theta(P - h, M)) / h**2
    d2M = (theta(P, M + h) - 2 * theta(P, M) + theta(P, M - h)) / h**2
    assert bias[0, 0, 0] == pytest.approx(0.5 * (d2P * vP + d2M * vM), rel=2e-3, abs=1e-14)


def test_straight_ahead_sensitivity():
    """Normal incidence, equal cells: σ_θ = (w/h)/√SNR = 2 tan 80° / √SNR (aoa module docstring)."""
    link = parallel_link(10.0, n=1)
    b = link_budget(link, TABLE_I_LOW)
    var = aoa_variance(b, QRXOptics.for_params(TABLE_I_LOW))
    assert math.sqrt(var[0, 0, 0]) == pytest.approx(2 * math.tan(math.radians(80)) / math.sqrt(b.snr[0, 0, 0]),
                                                    rel=1e-9)


def test_saturated_spot_is_invalid(rng):
    """With a QRX saturating at 30°, a TX seen at 35° (spot wholly on one column) is invalid and gives NaN."""
    op = QRXOptics.for_params(TABLE_I_LOW, saturation_deg=30.0)
    proc = AoA2Procedure(qrx="aperture", optics=op)
    # TX1 35° off RX1's normal, its beam pointing at RX1 so that the SNR stays high
    inc = math.radians(35.0)
    tx1 = 6.0 * np.array([math.sin(inc), math.cos(inc)])
    u = -tx1 / np.linalg.norm(tx1)
    psi = math.atan2(u[0], -u[1])
    sat = static_link(tx1, psi, n=1)
    v = proc.validity(sat, TABLE_I_LOW)
    assert not v.valid[0] and "TX1->RX1 QRX spot saturated" in v.reason[0]
    assert not v.valid_obs[0, 0]                    # θ11, the saturated link's bearing
    draws = proc.sample(sat, TABLE_I_LOW, rng, 5)
    assert np.all(np.isnan(draws[0][:, ~v.valid_obs[0]])) and np.all(np.isfinite(draws[0][:, v.valid_obs[0]]))
    assert proc.validity(parallel_link(10.0, n=1), TABLE_I_LOW).valid[0]


def test_estimator_never_returns_wild_numbers():
    """|ρ̂| ≥ 1 (saturated by noise) or no light: NaN, never an angle outside the QRX's range."""
    op = QRXOptics.for_params(TABLE_I_LOW)
    X = np.zeros((3, 4, 2), dtype=complex)
    X[0, :, 0] = [1, 0, 1, 0]            # all light on −x: ρ = −1
    X[1, :, 0] = [1, -0.1, 1, -0.1]      # |ρ| > 1
    X[2, :, 0] = [0.3, 0.2, 0.3, 0.2]    # regular
    X[:, :, 1] = 0                       # no light at all
    th = aoa_from_iq(X, op)
    assert np.isnan(th[0, 0]) and np.isnan(th[1, 0]) and np.all(np.isnan(th[:, 1]))
    assert 0 < th[2, 0] < math.pi


def test_invalid_steps_give_nan_with_reasons(rng):
    tx = np.array([[[0.0, 10.0], [1.6, 10.0]], [[0.0, 10.0], [-1.6, 10.0]], [[-30.0, 3.0], [-28.4, 3.0]]])
    link = link_geometry(np.arange(3) / 200, tx, np.array([0.0, np.pi, 0.0]), 1.6)
    proc = AoA2Procedure(qrx="aperture")
    v = proc.validity(link, TABLE_I_HIGH)
    assert v.valid.tolist() == [True, False, False]
    assert "beam pointing away" in v.reason[1] and "outside the receiver FOV" in v.reason[2]
    draws = proc.sample(link, TABLE_I_HIGH, rng, 10)
    assert np.all(np.isfinite(draws[0])) and np.all(np.isnan(draws[1:]))
    assert not proc.validity(parallel_link(10.0, n=1), TABLE_I_LOW.with_(tx_peak_power_w=1e-4)).valid[0]


def test_nonlinear_measurement_at_low_snr_is_invalid():
    """SNR above 100 on every link but η > 0.1 (SNR ≈ 120-490 at 5 m): flagged, with the reason."""
    params = TABLE_I_HIGH.with_(tx_peak_power_w=5.5e-3)
    link = parallel_link(5.0, n=1)
    b = link_budget(link, params)
    assert np.all(b.snr[0] > 100) and np.all(b.snr[0] < 600)
    v = AoA2Procedure(qrx="aperture").validity(link, params)
    assert not v.valid[0] and "too nonlinear" in v.reason[0]
    assert AoA2Procedure(qrx="aperture", max_nonlinearity=1.0).validity(link, params).valid[0]


def test_sample_angles_single_receiver_matches(rng):
    """The per-receiver sampler used by AoA1 draws RX1's two angles with the same statistics."""
    link = oblique_link(n=1)
    params = TABLE_I_HIGH
    b = link_budget(link, params)
    op = QRXOptics.for_params(params)
    K = 20_000
    th = sample_angles(rng, b, [0], (0,), params, op, K, "fast")[0, :, 0]      # (K, j)
    var = aoa_variance(b, op)[0, 0]
    for j in range(2):
        lo, hi = chi2_variance_bounds(var[j], K, ALPHA)
        assert lo < np.var(th[:, j] - link.aoa[0, 0, j], ddof=1) < hi


def test_measure_integration(rng):
    link = oblique_link(n=3)
    res = measure(AoA2Procedure(qrx="aperture"), link, TABLE_I_LOW, rng, trials=400)
    assert res.valid.all() and res.z.shape == (3, 4)
    var = AoA2Procedure(qrx="aperture").variance(link, TABLE_I_LOW)
    lo, hi = chi2_variance_bounds(1.0, 400, ALPHA)
    assert np.all((res.variances / var > lo) & (res.variances / var < hi))
