"""RToF procedure and its phase counter: exact counter identities, the derived count variance, the IF noise and
jitter formula, the Cramér-Rao bound, truth vs the observation model, unbiasedness, Gaussianity and validity.

Statistical assertions use α = 0.001 each (about 40 in this file: family-wise false alarm ≤ 4 % by Bonferroni);
every draw is seeded by the ``rng`` fixture, so a failure is reproducible.
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from measurement.channel import los_gain
from measurement.constants import C_LIGHT
from measurement.errors import MeasurementError
from measurement.geometry import RToF
from measurement.link import link_geometry
from measurement.noise import soner_noise_variance
from measurement.presets import TABLE_I_HIGH, TABLE_I_LOW
from measurement.procedures import get_procedure
from measurement.procedures.base import Procedure, link_work, measure
from measurement.procedures.phase_counter import (
    IFNoise,
    PhaseCounterDesign,
    count_from_waveform,
    count_on_clock_grid,
    count_variance,
    draw_if_noise,
    if_noise_correlation,
    if_power_response,
    lattice_variance,
    received_crossings,
    smoothed_bernoulli,
    solve_lattice_variance,
    synthesis_offsets,
)
from measurement.procedures.qrx import QRXOptics
from measurement.procedures.rtof import RToFProcedure, counter_phase, range_from_phase

from . import chi2_variance_bounds, parallel_link, static_link

ALPHA = 1e-3
PARAMS = (TABLE_I_LOW, TABLE_I_HIGH)
DESIGN = PhaseCounterDesign.for_params(TABLE_I_LOW)


def oblique():
    return static_link((-1.5, 4.0), 0.25, n=1)


# --------------------------------------------------------------------------------------------- protocol and design
def test_protocol_names_and_registry():
    proc = RToFProcedure()
    assert isinstance(proc, Procedure)
    assert proc.name == "rtof"
    assert proc.observation_names == RToF.observation_names == ("d11", "d12", "d21", "d22")
    assert proc.angular == (False, False, False, False)
    assert isinstance(get_procedure("rtof"), RToFProcedure)
    with pytest.raises(dataclasses.FrozenInstanceError):
        proc.processing_delay_s = 0.0
    for bad in ({"processing_delay_s": -1e-9}, {"max_jitter_rad": 0.0}, {"max_jitter_rad": 1.0},
                {"fold_margin": float("nan")}, {"counter": "10 MHz"}):
        with pytest.raises(MeasurementError, match=next(iter(bad))):
            RToFProcedure(**bad)


def test_default_design_is_a_stratified_vernier_that_fits_the_window():
    d = DESIGN
    assert (d.clock_hz, d.n_periods, d.half_period_ticks, d.vernier, d.base) == (10e6, 48, 500, 59, 96)
    assert d.stratified and math.gcd(d.vernier, d.n_edges) == 1
    assert d.gate_ticks == pytest.approx(48059.0, abs=1e-9)
    assert d.if_hz == pytest.approx(10e6 * 48 / 48059, rel=1e-12)
    assert (d.n_periods + 1) / d.if_hz <= TABLE_I_LOW.window_s
    # the M edges' clock phases are exactly the M-point grid
    np.testing.assert_array_equal(np.sort(d.edge_clock_phases(np.arange(d.n_edges))), np.arange(d.n_edges) / 96)
    with pytest.raises(MeasurementError, match="vernier"):
        PhaseCounterDesign(vernier=96)
    with pytest.raises(MeasurementError, match="if_bandwidth_hz"):
        PhaseCounterDesign(if_bandwidth_hz=14000.0)
    with pytest.raises(MeasurementError, match="window_s"):
        PhaseCounterDesign(n_periods=60).check_window(TABLE_I_LOW.window_s)
    with pytest.raises(MeasurementError, match="window_s"):
        RToFProcedure(counter=PhaseCounterDesign(n_periods=60)).budget(parallel_link(5.0), TABLE_I_LOW)


# --------------------------------------------------------------------------------------------- special functions
@pytest.mark.parametrize("D", [0.0, 1e-4, 3e-3, 0.0499, 0.0501, 0.3, 2.0])
def test_smoothed_bernoulli_against_its_fourier_series(D):
    x = np.array([-0.7, 0.0, 0.13, 0.5, 0.77, 3.2])
    n = np.arange(1, 200_001, dtype=float)
    ref = np.sum(np.cos(2 * np.pi * np.outer(x, n)) * np.exp(-2 * np.pi**2 * n**2 * D) / (2 * np.pi**2 * n**2),
                 axis=1)
    tail = 1.0 / (2 * np.pi**2 * n[-1])                                   # bound on the truncated terms
    np.testing.assert_allclose(smoothed_bernoulli(x, D), ref, rtol=0, atol=tail + 1e-12)


def test_smoothed_bernoulli_is_half_the_smoothed_b2(rng):
    """b(x, D) = ½ E[B₂({x + √D Z})] by Monte Carlo (4-SE tolerance)."""
    z = rng.standard_normal(400_000)
    for x, D in ((0.31, 0.0004), (0.9, 0.02), (0.1, 0.2)):
        y = np.mod(x + math.sqrt(D) * z, 1.0)
        v = 0.5 * (y**2 - y + 1.0 / 6.0)
        assert abs(smoothed_bernoulli(x, D) - v.mean()) < 4 * v.std() / math.sqrt(v.size)


def test_lattice_variance_and_its_inverse(rng):
    """var(⌈μ + X + v⌉) = V + 1/6 − 2 b(μ, V) by Monte Carlo; solve_lattice_variance inverts it."""
    k = 400_000
    for mu, V in ((3.3, 0.0), (3.3, 0.01), (7.95, 0.2), (0.5, 2.0)):
        c = np.ceil(mu + math.sqrt(V) * rng.standard_normal(k) + rng.random(k))
        lo, hi = chi2_variance_bounds(float(lattice_variance(mu, V)), k)
        assert lo * 0.98 < c.var(ddof=1) < hi * 1.02                      # lattice law is not Gaussian: 2 % slack
        assert c.mean() - 1 == pytest.approx(mu, abs=4 * c.std() / math.sqrt(k) + 1e-12)
        if V > 0:
            assert solve_lattice_variance(mu, lattice_variance(mu, V)) == pytest.approx(V, rel=1e-6, abs=1e-9)


def test_if_filter_response_and_correlation():
    B, beta = DESIGN.if_bandwidth_hz, DESIGN.if_rolloff
    f = np.linspace(-2 * B, 2 * B, 400_001)
    P = if_power_response(f, B, beta)
    assert np.trapezoid(P, f) == pytest.approx(B, rel=1e-6)            # noise-equivalent bandwidth B
    assert if_power_response(0.0, B, beta) == 1.0 and if_power_response(0.8 * B, B, beta) == 0.0
    for tau in (0.0, 1.3e-4, 1.0 / (2 * beta * B), 7e-4, 2.2e-3):       # incl. the removable singularity
        numeric = np.trapezoid(P * np.cos(2 * np.pi * f * tau), f) / B
        assert if_noise_correlation(tau, B, beta) == pytest.approx(numeric, abs=1e-6)


# ------------------------------------------------------------------------------------------- counter identities
def zero_noise(design, n_draws):
    return IFNoise(synthesis_offsets(design), np.zeros((1, n_draws, synthesis_offsets(design).size), complex))


@pytest.mark.parametrize("phase", [0.4, 1.3, 2.9, -0.6, -2.2])
def test_noise_free_stratified_counter_is_one_dithered_quantiser(rng, phase):
    """Hermite's identity: without noise C = ⌈M(u₀ + δ)⌉ − ⌈M u₀⌉ exactly (lead: ⌈M u₀⌉ − ⌈M(u₀ − δ)⌉), whence
    E C = Mδ and var C = w(1 − w), w = frac(Mδ): the whole window quantised to one tick."""
    u0 = rng.random((1, 400))
    counts, lead = count_from_waveform(DESIGN, np.array([phase]), zero_noise(DESIGN, 400), u0)
    M, delta = DESIGN.n_edges, abs(phase) * DESIGN.ticks_per_period / (2 * np.pi)
    if phase > 0:
        expect = np.ceil(M * (u0[0] + delta)) - np.ceil(M * u0[0])
    else:
        expect = np.ceil(M * u0[0]) - np.ceil(M * (u0[0] - delta))
    np.testing.assert_array_equal(counts[0], expect)
    assert np.all(lead[0] == (phase < 0))
    w = np.mod(M * delta, 1.0)
    v, _ = count_variance(DESIGN, 0.0, delta)
    assert v == pytest.approx(w * (1 - w), abs=1e-9)


def test_noise_free_commensurate_counter_does_not_average(rng):
    """h an integer: every edge at the same clock phase, C = M(⌈u₀ + δ⌉ − ⌈u₀⌉), var = M² w(1 − w)."""
    design = PhaseCounterDesign(half_period_ticks=500, vernier=0)
    phase = 1.3
    u0 = rng.random((1, 400))
    counts, _ = count_from_waveform(design, np.array([phase]), zero_noise(design, 400), u0)
    M, delta = design.n_edges, phase * design.ticks_per_period / (2 * np.pi)
    np.testing.assert_array_equal(counts[0], M * (np.ceil(u0[0] + delta) - np.ceil(u0[0])))
    w = np.mod(delta, 1.0)
    v, _ = count_variance(design, 0.0, delta)
    assert v == pytest.approx(M**2 * w * (1 - w), rel=1e-9)
    assert v > 300 * count_variance(DESIGN, 0.0, delta)[0]            # vs ≤ ¼ tick² for the stratified vernier


@pytest.mark.parametrize("phase, jitter", [(1.3, 2e-3), (-0.9, 2e-3), (2.0, 4e-2)])
def test_event_counter_equals_the_clock_grid_counter(rng, phase, jitter):
    """Comparators evaluated at every 10 MHz tick of the gate give exactly the event-based count and D flip-flop."""
    noise = draw_if_noise(rng, DESIGN, np.array([jitter**2 / DESIGN.if_bandwidth_hz]), 3)
    u0 = rng.random((1, 3))
    counts, lead = count_from_waveform(DESIGN, np.array([phase]), noise, u0)
    grid_counts, grid_lead = count_on_clock_grid(DESIGN, phase, IFNoise(noise.offsets, noise.coefficients[0]), u0[0])
    np.testing.assert_array_equal(counts[0], grid_counts)
    np.testing.assert_array_equal(lead[0], grid_lead)


def test_count_variance_table_matches_the_direct_sum():
    sigma = np.logspace(-5, 2, 57)
    delta = np.full_like(sigma, 203.37)
    table, _ = count_variance(DESIGN, sigma, delta)
    direct, _ = count_variance(DESIGN, sigma, delta, exact_g=True)
    np.testing.assert_allclose(table, direct, rtol=2e-5)


def test_waveform_count_variance_matches_the_derived_formula(rng):
    """Eq. (2) of phase_counter (noise + quantisation) against the waveform counter in three dither regimes."""
    phase = np.array([1.47])
    delta = 1.47 * DESIGN.ticks_per_period / (2 * np.pi)
    k = 4000
    for sigma_ticks in (0.004, 0.05, 0.6):
        jitter = sigma_ticks * 2 * np.pi / DESIGN.ticks_per_period
        noise = draw_if_noise(rng, DESIGN, np.array([jitter**2 / DESIGN.if_bandwidth_hz]), k)
        counts, _ = count_from_waveform(DESIGN, phase, noise, rng.random((1, k)))
        c = counts[0]
        expect, _ = count_variance(DESIGN, sigma_ticks, delta)
        var = c.var(ddof=1)
        se = math.sqrt((np.mean((c - c.mean()) ** 4) - var**2 * (k - 3) / (k - 1)) / k)
        assert abs(var - expect) < 4 * se, (sigma_ticks, var, expect, se)
        assert abs(c.mean() - DESIGN.n_edges * delta) < 4 * math.sqrt(var / k)


# ----------------------------------------------------------------------------------------- IF noise and jitter
def test_crossing_jitter_matches_the_jitter_formula(rng):
    """σ_t = σ_n / slope = √(N0 B) / (A 2π f_IF) for one received crossing across independent windows."""
    jitter = 3e-3
    psd = jitter**2 / DESIGN.if_bandwidth_hz
    k = 3000
    noise = draw_if_noise(rng, DESIGN, np.array([psd]), k)
    phase = 1.1
    t = received_crossings(DESIGN, np.array([phase]), noise)[0]             # (k, K), crossings from index −2
    edge = 40
    dev = t[:, edge] - (phase + (edge - 2) * np.pi) / (2 * np.pi * DESIGN.if_hz)
    sigma_t = math.sqrt(psd * DESIGN.if_bandwidth_hz) / (2 * np.pi * DESIGN.if_hz)
    lo, hi = chi2_variance_bounds(sigma_t**2, k)
    assert lo < dev.var(ddof=1) < hi
    assert abs(dev.mean()) < 4 * sigma_t / math.sqrt(k)


def hand_budget(link, params):
    """Independent two-leg budget: LoS gains (forward angles swapped), QRX collected fraction, 000 eq. (4)."""
    op = QRXOptics.for_params(params)
    d, irr, inc = link.distance, link.irradiance, link.incidence
    m, fov, A = params.lambertian_m, params.fov_rad, op.aperture_area
    h_ret = los_gain(d, irr, inc, A, m, fov) * op.collected_fraction(inc)   # target light j → ego QRX i
    h_fwd = los_gain(d, inc, irr, A, m, fov) * op.collected_fraction(irr)   # ego light i → target QRX j
    p_ret, p_fwd = h_ret * params.tx_peak_power_w / 2, h_fwd * params.tx_peak_power_w / 2
    a_ret, a_fwd = params.responsivity_a_per_w * p_ret, params.responsivity_a_per_w * p_fwd
    var_ego = soner_noise_variance(p_ret.sum(axis=2), params)[:, :, None]     # ego QRX i: both target lights
    var_tgt = soner_noise_variance(p_fwd.sum(axis=1), params)[:, None, :]     # target QRX j: both ego lights
    fs = params.sample_rate_hz
    n0 = 2 * var_ego / (fs * a_ret**2) + 2 * var_tgt / (fs * a_fwd**2)       # [1/Hz] relative to the IF tone
    N = params.samples_per_window
    return {"p_ret": p_ret, "p_fwd": p_fwd, "snr_ret": N * a_ret**2 / (2 * var_ego),
            "snr_fwd": N * a_fwd**2 / (2 * var_tgt), "n0": n0}


@pytest.mark.parametrize("params", PARAMS, ids=["low", "high"])
@pytest.mark.parametrize("make", [lambda: parallel_link(5.0, n=1), lambda: parallel_link(15.0, n=1), oblique])
def test_budget_matches_hand_computation(params, make):
    link = make()
    b = RToFProcedure().budget(link, params)
    hand = hand_budget(link, params)
    np.testing.assert_allclose(b.return_power, hand["p_ret"], rtol=1e-12)
    np.testing.assert_allclose(b.forward_power, hand["p_fwd"], rtol=1e-12)
    np.testing.assert_allclose(b.return_snr, hand["snr_ret"], rtol=1e-12)
    np.testing.assert_allclose(b.forward_snr, hand["snr_fwd"], rtol=1e-12)
    np.testing.assert_allclose(b.noise_psd, hand["n0"], rtol=1e-12)
    np.testing.assert_allclose(1 / b.snr, 1 / hand["snr_ret"] + 1 / hand["snr_fwd"], rtol=1e-12)
    # reciprocity straight ahead: TX1 dead ahead of RX1, both legs see the same gain
    if link.tx[0, 0, 0] == 0.0:
        assert b.forward_power[0, 0, 0] == pytest.approx(b.return_power[0, 0, 0], rel=1e-12)


@pytest.mark.parametrize("path", ["waveform", "fast"])
def test_variance_attains_the_cramer_rao_bound(rng, path):
    """With quantisation made negligible (a 10 GHz clock), var d̂11 = CRLB of the phase of a tone in white noise
    over the gate, (c/4πf_e)² N0/T_gate, within the χ² interval; the IF band-limit can only lower it, by at most
    2/(π² f₁ T_gate) with f₁ = (1 − β)B/2 the edge of the flat band (the averaging window's spectral leakage)."""
    fine = PhaseCounterDesign(clock_hz=1e10, half_period_ticks=500_000, vernier=59, vernier_base=96)
    proc = RToFProcedure(counter=fine)
    link = parallel_link(10.0, n=1)
    params = TABLE_I_LOW
    n0 = hand_budget(link, params)["n0"][0, 0, 0]
    crlb = (C_LIGHT / (4 * np.pi * params.tone_freq_hz[0])) ** 2 * n0 / fine.gate_s
    leak = 2 / (np.pi**2 * 0.5 * (1 - fine.if_rolloff) * fine.if_bandwidth_hz * fine.gate_s)
    k = 3000
    d11 = proc.sample(link, params, rng, k, path)[0, :, 0]
    lo, hi = chi2_variance_bounds(crlb, k)
    assert lo * (1 - leak) < d11.var(ddof=1) < hi * (1 + proc.max_jitter_rad**2)
    exact = proc.range_std(link, params)[0, 0] ** 2
    assert crlb * (1 - leak) < exact <= crlb * (1 + 1e-6)


def test_default_counter_near_the_crlb_where_noise_dominates():
    """15 m, high noise: the 10 MHz counter's quantisation adds < 1 % to the CRLB; at 5 m, low noise, it dominates."""
    proc = RToFProcedure()
    for y, params, lo, hi in ((15.0, TABLE_I_HIGH, 0.95, 1.01), (5.0, TABLE_I_LOW, 1.5, 2.5)):
        link = parallel_link(y, n=1)
        n0 = hand_budget(link, params)["n0"][0, 0, 0]
        crlb = (C_LIGHT / (4 * np.pi * params.tone_freq_hz[0])) ** 2 * n0 / DESIGN.gate_s
        assert lo < proc.range_std(link, params)[0, 0] ** 2 / crlb < hi


# --------------------------------------------------------------------------------------------- truth and ranges
@settings(max_examples=80, deadline=None)
@given(x=st.floats(-6.0, 6.0), y=st.floats(1.2, 60.0), psi=st.floats(-0.8, 0.8))
def test_truth_equals_link_distances_and_observation_model(x, y, psi):
    link = static_link((x, y), psi, n=2)
    truth = RToFProcedure().truth(link)
    np.testing.assert_allclose(truth, link.distance.reshape(2, 4), rtol=0, atol=0)
    P = link.tx.reshape(2, 4)                                               # [x11, y11, x12, y12]
    np.testing.assert_allclose(truth, RToF(link.L).h(P), rtol=1e-14, atol=1e-12)


@settings(max_examples=100, deadline=None)
@given(d=st.floats(1.0, 140.0), j=st.integers(0, 1), tau=st.floats(0.0, 2e-6))
def test_eq7_inverts_the_round_trip_phase(d, j, tau):
    f = TABLE_I_LOW.tone_freq_hz[j]
    phase = counter_phase(d, f, tau)
    assert -np.pi < phase <= np.pi
    assert range_from_phase(phase, f, tau) == pytest.approx(d, abs=1e-9)


# ------------------------------------------------------------------------------------- unbiased and Gaussian
@pytest.mark.parametrize("params", PARAMS, ids=["low", "high"])
@pytest.mark.parametrize("make", [lambda: parallel_link(3.0, n=1), lambda: parallel_link(5.0, n=1),
                                  lambda: parallel_link(10.0, n=1), lambda: parallel_link(15.0, n=1), oblique],
                         ids=["3m", "5m", "10m", "15m", "oblique"])
def test_fast_path_unbiased_gaussian_with_the_derived_std(rng, params, make):
    proc = RToFProcedure()
    link = make()
    assert proc.validity(link, params).valid.all()
    k = 20_000
    err = proc.sample(link, params, rng, k, "fast")[0] - proc.truth(link)[0]
    std = err.std(axis=0, ddof=1)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * std / math.sqrt(k)), err.mean(axis=0) / std
    for m in range(4):
        assert stats.normaltest(err[:5000, m]).pvalue > ALPHA, (m, std[m])
    lo, hi = chi2_variance_bounds(1.0, k)
    ratio = std**2 / proc.range_std(link, params)[0] ** 2
    assert np.all((lo * 0.98 < ratio) & (ratio < hi * 1.02)), ratio      # lattice law: 2 % slack on χ²


def test_waveform_path_unbiased_and_gaussian(rng):
    proc = RToFProcedure()
    for params, y in ((TABLE_I_LOW, 10.0), (TABLE_I_HIGH, 5.0)):
        link = parallel_link(y, n=1)
        err = proc.sample(link, params, rng, 2000, "waveform")[0] - proc.truth(link)[0]
        std = err.std(axis=0, ddof=1)
        assert np.all(np.abs(err.mean(axis=0)) < 4 * std / math.sqrt(2000))
        for m in range(4):
            assert stats.normaltest(err[:, m]).pvalue > ALPHA


def test_close_range_is_quantisation_limited_not_gaussian(rng):
    """At 1.5 m (low noise) the count takes 2–3 values: σ_d < 1 mm, unbiased, but far from Gaussian — the one
    place where 000's Gaussian premise (eq. 17) fails; the variance is still the right CRLB input."""
    proc = RToFProcedure()
    link = parallel_link(1.5, n=1)
    err = proc.sample(link, TABLE_I_LOW, rng, 20_000, "fast")[0, :, 0] - proc.truth(link)[0, 0]
    assert err.std() < 1e-3
    assert abs(err.mean()) < 4 * err.std() / math.sqrt(err.size)
    assert np.unique(np.round(err / 1e-5)).size <= 4
    assert stats.normaltest(err).pvalue < ALPHA


# ------------------------------------------------------------------------------------------------------- validity
def test_validity_reasons_and_nan(rng):
    proc = RToFProcedure()
    cases = {
        "target light pointing away from the ego QRX": static_link((0.0, 8.0), np.pi, n=1),
        "outside the ego QRX FOV": static_link((12.0, 2.0), 0.0, n=1),
        "far-field": parallel_link(0.8, n=1),
        "comparator SNR too low": parallel_link(40.0, n=1),
    }
    for reason, link in cases.items():
        v = proc.validity(link, TABLE_I_HIGH)
        assert not v.valid[0] and reason in v.reason[0], v.reason[0]
        for path in ("fast", "waveform"):
            assert np.all(np.isnan(proc.sample(link, TABLE_I_HIGH, rng, 3, path)))
    ok = parallel_link(8.0, n=1)
    assert proc.validity(ok, TABLE_I_HIGH).valid[0] and proc.validity(ok, TABLE_I_HIGH).reason[0] == ""


def test_dead_zone_is_invalid_and_the_waveform_shows_why(rng):
    """τ_µP putting d11's counter phase at 0.5 σ₁: the XOR folds jittered edges, the D flip-flop mixes signs, and the
    waveform estimate is biased by many standard errors — the step is flagged, never silently returned."""
    params, y = TABLE_I_LOW, 10.0
    jitter = RToFProcedure().budget(parallel_link(y, n=1), params).jitter[0, 0, 0]
    f = params.tone_freq_hz[0]
    tau = (2 * np.pi + 0.5 * jitter) / (4 * np.pi * f) - y / C_LIGHT
    proc = RToFProcedure(processing_delay_s=tau)
    link = parallel_link(y, n=1)
    assert proc.budget(link, params).phase[0, 0, 0] == pytest.approx(0.5 * jitter, rel=1e-6)
    v = proc.validity(link, params)
    assert not v.valid[0] and "RX1<->TX1: counter phase within 7 sigma of the XOR dead zone" in v.reason[0]
    draws = proc.sample(link, params, rng, 3, "waveform")[0]
    assert v.valid_obs[0, 0] == np.False_ and np.all(np.isnan(draws[:, ~v.valid_obs[0]]))
    assert np.all(np.isfinite(draws[:, v.valid_obs[0]]))       # the other links keep their ranges
    k = 2000
    d11 = proc.sample(link, params, rng, k, "waveform", mask_invalid=False)[0, :, 0]
    err = d11 - y
    err = err - C_LIGHT / (2 * f) * np.round(err / (C_LIGHT / (2 * f)))   # wrapped near 0 ↔ 150 m
    assert abs(err.mean()) > 6 * err.std() / math.sqrt(k)


def test_measure_integration(rng):
    proc = RToFProcedure()
    tx = np.array([[[0.0, 6.0], [1.6, 6.0]], [[0.0, 8.0], [1.6, 8.0]], [[0.0, 0.7], [1.6, 0.7]]])
    link = link_geometry(np.arange(3) / 200.0, tx, np.zeros(3), 1.6)
    out = measure(proc, link, TABLE_I_LOW, rng, trials=200)
    assert out.method == "rtof" and out.z.shape == (3, 4) and out.variances.shape == (3, 4)
    np.testing.assert_array_equal(out.valid, [True, True, False])
    assert "far-field" in out.reason[2] and np.all(np.isnan(out.z[2])) and np.all(np.isnan(out.variances[2]))
    expect = proc.range_std(link, TABLE_I_LOW)[:2] ** 2
    lo, hi = chi2_variance_bounds(1.0, 200)
    ratio = out.variances[:2] / expect
    assert np.all((lo < ratio) & (ratio < hi))
    assert np.all(np.abs(out.bias[:2]) < 4 * np.sqrt(expect / 200))
    assert out.received_power.shape == (3, 2, 2) and np.all(out.snr[:2] > 0)


@pytest.mark.parametrize("params", PARAMS)
def test_shared_link_work_changes_no_number(params):
    """RToF's budget and validity conditions computed once for a link (``work=``) give every call on that link
    exactly its numbers without them: the draws from the same generator, the validity, the power and the SNR."""
    proc = RToFProcedure()
    link = static_link((-1.2, 6.0), 0.05, n=40)
    kw = link_work(proc, link, params)
    assert set(kw) == {"work"}
    for n_draws in (1, 7):
        a = proc.sample(link, params, np.random.default_rng(3), n_draws)
        b = proc.sample(link, params, np.random.default_rng(3), n_draws, **kw)
        np.testing.assert_array_equal(a, b)
    va, vb = proc.validity(link, params), proc.validity(link, params, **kw)
    np.testing.assert_array_equal(va.valid_obs, vb.valid_obs)
    np.testing.assert_array_equal(va.reason, vb.reason)
    np.testing.assert_array_equal(proc.snr(link, params), proc.snr(link, params, **kw))
    np.testing.assert_array_equal(proc.received_power(link, params), proc.received_power(link, params, **kw))


def test_link_work_of_a_procedure_without_it_is_empty():
    assert link_work(get_procedure("aoa2"), static_link((0.0, 5.0), 0.0, n=2), TABLE_I_LOW) == {}
