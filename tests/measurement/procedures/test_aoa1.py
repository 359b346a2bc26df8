"""AoA1 procedure: vehicle-sensor α̂, d̂_tr against eq. (13), the observation model, statistics and validity.

Statistical tests use α = 0.001 each (means within 4σ/√K: α ≈ 6e-5); about 95 assertions here, so the
family-wise false-alarm probability is ≤ 10 % by Bonferroni. All draws are seeded: a failure is reproducible.
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from measurement.errors import MeasurementError
from measurement.geometry import AoA1
from measurement.link import link_geometry, wrap_angle
from measurement.presets import TABLE_I_HIGH, TABLE_I_LOW
from measurement.procedures.aoa1 import (
    AoA1Procedure,
    VehicleSensors,
    alpha_dtr_from_sensors,
    sensor_covariance,
    sensor_displacement,
    sensor_second_order,
)
from measurement.procedures.base import Procedure, measure, residual

from . import chi2_variance_bounds, moving_link

PARAMS = (TABLE_I_LOW, TABLE_I_HIGH)
ALPHA = 1e-3


def join_link(n=3):
    """Target ahead-left moving right across the ego's lane at a constant heading difference (join-like)."""
    return moving_link((-3.0, 6.0), -0.1, v_ego=22.0, v_target=25.0, n=n)


def platoon_link(n=3):
    """Parallel target pulling away at 3 m/s relative speed."""
    return moving_link((0.0, 8.0), 0.0, v_ego=25.0, v_target=28.0, n=n)


def test_protocol_and_names():
    proc = AoA1Procedure(qrx="aperture")
    assert isinstance(proc, Procedure)
    assert proc.name == "aoa1"
    assert proc.observation_names == AoA1.observation_names
    assert proc.angular == (True, True, True, True, True, False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        proc.min_snr = 1.0
    with pytest.raises(MeasurementError, match="distance_std"):
        VehicleSensors(distance_std=-1.0)
    with pytest.raises(MeasurementError, match="sensors"):
        AoA1Procedure(qrx="aperture", sensors=0.1)
    assert proc.heading_tol == pytest.approx(0.1 * math.radians(0.1))


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-8.0, 8.0), y=st.floats(2.0, 30.0), psi=st.floats(-1.2, 1.2), v_ego=st.floats(0.0, 40.0),
       v_target=st.floats(0.0, 40.0))
def test_noise_free_sensors_equal_eq13(x, y, psi, v_ego, v_target):
    """α̂, d̂_tr from exact odometry and ψ equal α, d_tr of the TX1 displacement (000 eq. 13), for a constant
    relative heading, ψ counter-clockwise in LinkGeometry and compass (ψ_c = −ψ) in eq. (11)."""
    link = moving_link((x, y), psi, v_ego, v_target, n=3)
    G = AoA1Procedure(qrx="aperture").truth(link)
    alpha, dtr = alpha_dtr_from_sensors(link.target_step_distance, link.ego_step_distance, link.relative_heading)
    np.testing.assert_allclose(dtr[1:], G[1:, 5], atol=1e-12)
    if np.all(G[1:, 5] > 1e-4):                         # α of a sub-0.1-mm displacement is rounding-limited
        np.testing.assert_allclose(wrap_angle(alpha[1:] - G[1:, 4]), 0.0, atol=1e-9)
    # law of cosines form of the derived (11b): d_tr² = d_tt² + d_rr² − 2 d_tt d_rr cos ψ
    dtt, drr = link.target_step_distance[1:], link.ego_step_distance[1:]
    np.testing.assert_allclose(dtr[1:] ** 2, dtt**2 + drr**2 - 2 * dtt * drr * np.cos(psi), atol=1e-12)


def test_printed_eq11_forms():
    """(11a) as printed equals the atan2 form where d_tt sin ψ_c > 0; printed (11b) is inconsistent with (13)."""
    d_tt, d_rr = 0.125, 0.11
    for psi_c in (0.05, 0.3, 1.0, 2.0):
        alpha, dtr = alpha_dtr_from_sensors(d_tt, d_rr, -psi_c)
        printed_a = math.pi / 2 - math.atan((d_tt * math.cos(psi_c) - d_rr) / (d_tt * math.sin(psi_c)))
        assert alpha == pytest.approx(printed_a, abs=1e-12)
        printed_b = math.hypot(d_tt * math.cos(psi_c), d_tt * math.sin(psi_c) - d_rr)
        assert abs(printed_b - dtr) > 1e-3
    _, dtr0 = alpha_dtr_from_sensors(d_tt, d_rr, 0.0)
    assert dtr0 == pytest.approx(d_tt - d_rr)                                # parallel: |d_tt − d_rr|
    assert math.hypot(d_tt, -d_rr) != pytest.approx(d_tt - d_rr)             # printed (11b) at ψ = 0
    dx, dy = sensor_displacement(d_tt, d_rr, 0.2)                            # ψ > 0 (CCW): target heads to −x
    assert dx < 0


@settings(max_examples=50, deadline=None)
@given(x=st.floats(-6.0, 6.0), y=st.floats(3.0, 25.0), psi=st.floats(-0.5, 0.5), dv=st.floats(1.0, 10.0))
def test_truth_matches_observation_model(x, y, psi, dv):
    link = moving_link((x, y), psi, 25.0, 25.0 + dv, n=4)
    G = AoA1Procedure(qrx="aperture").truth(link)
    assert np.all(np.isnan(G[0]))
    P = AoA1().parameters_from_tx(link.tx[:-1], link.tx[1:])
    np.testing.assert_allclose(G[1:], AoA1().h(P), atol=1e-12)
    np.testing.assert_allclose(G[1:, 3], link.aoa[1:, 0, 1], atol=1e-12)    # constant heading: actual TX2 bearing


@settings(max_examples=100, deadline=None)
@given(d_tt=st.floats(0.05, 0.2), d_rr=st.floats(0.05, 0.2), psi=st.floats(-1.0, 1.0))
def test_sensor_covariance_against_finite_differences(d_tt, d_rr, psi):
    sensors = VehicleSensors()
    _, r = alpha_dtr_from_sensors(d_tt, d_rr, psi)
    if r < 5e-3:
        return
    x0 = np.array([d_tt, d_rr, psi])
    J = np.empty((2, 3))
    for k in range(3):
        h = 1e-7
        e = np.zeros(3)
        e[k] = h
        ap, dp = alpha_dtr_from_sensors(*(x0 + e))
        am, dm = alpha_dtr_from_sensors(*(x0 - e))
        J[:, k] = [wrap_angle(ap - am) / (2 * h), (dp - dm) / (2 * h)]       # α may sit on the ±π cut
    W = np.diag([sensors.distance_std**2, sensors.distance_std**2, sensors.heading_std**2])
    np.testing.assert_allclose(sensor_covariance(d_tt, d_rr, psi, sensors), J @ W @ J.T, rtol=1e-5, atol=1e-14)


@pytest.mark.parametrize("params", PARAMS, ids=lambda p: p.condition)
@pytest.mark.parametrize("make", [join_link, platoon_link], ids=["join", "platoon"])
def test_unbiased_gaussian_and_linearised_variance(rng, params, make):
    link = make(n=2)
    proc = AoA1Procedure(qrx="aperture")
    assert proc.validity(link, params).valid.tolist() == [False, True]
    var = proc.variance(link, params)[1]
    K = 20_000
    err = residual(proc, proc.sample(link, params, rng, K), proc.truth(link)[:, None])[1]
    assert np.all(np.isnan(proc.sample(link, params, rng, 3)[0]))
    for m in range(6):
        lo, hi = chi2_variance_bounds(var[m], K, ALPHA)
        assert lo < np.var(err[:, m], ddof=1) < hi, proc.observation_names[m]
    # two windows with independent noise
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 4 / math.sqrt(K)
    assert abs(np.corrcoef(err[:, 2], err[:, 3])[0, 1]) < 4 / math.sqrt(K)
    K2 = 2000
    err = residual(proc, proc.sample(link, params, rng, K2), proc.truth(link)[:, None])[1]
    for m in range(6):
        assert abs(err[:, m].mean()) < 4 * math.sqrt(var[m] / K2), proc.observation_names[m]
        assert stats.normaltest(err[:, m]).pvalue > ALPHA, proc.observation_names[m]


def test_sensor_second_order_prediction(rng):
    """A slow join (η_α ≈ 0.11, just outside validity): the skewness of α̂ and of d̂_tr and the bias of d̂_tr match
    their leading-order predictions."""
    psi0 = -0.02
    link = moving_link((-3.0, 6.0), psi0, v_ego=24.3, v_target=25.0, n=2)
    sensors = VehicleSensors()
    d_tt0, d_rr0 = link.target_step_distance[1], link.ego_step_distance[1]
    so = sensor_second_order(d_tt0, d_rr0, psi0, sensors)
    assert so["alpha"][2] > 0.1 and not AoA1Procedure(qrx="aperture").validity(link, TABLE_I_LOW).valid[1]
    K = 100_000
    d_tt = d_tt0 + sensors.distance_std * rng.standard_normal(K)
    d_rr = d_rr0 + sensors.distance_std * rng.standard_normal(K)
    psi = psi0 + sensors.heading_std * rng.standard_normal(K)
    alpha, dtr = alpha_dtr_from_sensors(d_tt, d_rr, psi)
    a0, d0 = alpha_dtr_from_sensors(d_tt0, d_rr0, psi0)
    se = math.sqrt(6 / K)
    # the leading-order skewness is accurate to O(η²) ≈ 0.013 here
    assert abs(stats.skew(wrap_angle(alpha - a0)) - so["alpha"][1]) < 4 * se + 0.02
    assert abs(stats.skew(dtr - d0) - so["d_tr"][1]) < 4 * se + 0.02
    assert abs(np.mean(dtr - d0) - so["d_tr"][0]) < 4 * np.std(dtr) / math.sqrt(K)


def test_sensors_do_not_depend_on_channel_noise(rng):
    """α and d_tr come from vehicle sensors only: identical variances in low and high noise (000 Sec. IV-A)."""
    link = join_link(n=2)
    vl = AoA1Procedure(qrx="aperture").variance(link, TABLE_I_LOW)[1]
    vh = AoA1Procedure(qrx="aperture").variance(link, TABLE_I_HIGH)[1]
    np.testing.assert_array_equal(vl[4:], vh[4:])
    assert np.all(vh[:4] > 5 * vl[:4])


def test_validity_reasons(rng):
    proc = AoA1Procedure(qrx="aperture")
    v = proc.validity(join_link(n=3), TABLE_I_LOW)
    assert v.valid.tolist() == [False, True, True] and "step 0" in v.reason[0]
    # relative heading changes between steps
    link = join_link(n=3)
    psi = link.relative_heading.copy()
    psi[2] += 0.01
    turned = link_geometry(link.t, link.tx, psi, link.L, link.ego_step_distance, link.target_step_distance)
    v = proc.validity(turned, TABLE_I_LOW)
    assert v.valid.tolist() == [False, True, False] and "heading not constant" in v.reason[2]
    # odometry inconsistent with the TX1 displacement (e.g. the ego turning; or no odometry at all)
    blind = link_geometry(link.t, link.tx, link.relative_heading, link.L)
    v = proc.validity(blind, TABLE_I_LOW)
    assert not v.valid[1:].any() and "differs from eq. (13)" in v.reason[1]
    # nearly equal speeds (0.5 m/s): displacement too small for the odometry noise (η_α ≈ 0.2)
    slow = moving_link((0.0, 8.0), 0.0, v_ego=25.0, v_target=25.5, n=2)
    v = proc.validity(slow, TABLE_I_LOW)
    assert not v.valid[1] and "too small for the sensor noise" in v.reason[1]
    better = VehicleSensors(distance_std=1e-4, heading_std=math.radians(0.05))
    assert AoA1Procedure(qrx="aperture", sensors=better).validity(slow, TABLE_I_LOW).valid[1]
    # a link lost at t (the previous window) invalidates the step
    tx = link.tx.copy()
    tx[1] = [[-30.0, 3.0], [-28.4, 3.0]]
    lost = link_geometry(link.t, tx, link.relative_heading, link.L, link.ego_step_distance,
                         link.target_step_distance)
    v = proc.validity(lost, TABLE_I_LOW)
    assert "at t: TX1->RX1 outside the receiver FOV" in v.reason[2]
    assert np.all(np.isnan(proc.sample(lost, TABLE_I_LOW, rng, 4)[1:]))


def test_measure_integration(rng):
    link = join_link(n=4)
    res = measure(AoA1Procedure(qrx="aperture"), link, TABLE_I_HIGH, rng, trials=400)
    assert res.valid.tolist() == [False, True, True, True]
    assert np.all(np.isnan(res.z[0])) and np.all(np.isfinite(res.z[1:]))
    var = AoA1Procedure(qrx="aperture").variance(link, TABLE_I_HIGH)
    lo, hi = chi2_variance_bounds(1.0, 400, ALPHA)
    ratio = res.variances[1:] / var[1:]
    assert np.all((ratio > lo) & (ratio < hi))
