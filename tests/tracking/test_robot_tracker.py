"""The SIMO RSS robot tracker (tracking/studies/robot_run.py): noise model, observation function and Jacobian, process
model, the unpadded state, the predicted-state R, FOV handling, bounds and the RunResult contract."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.linalg import solve_discrete_are
from scipy.stats import chi2

from measurement.errors import MeasurementError
from measurement.layouts import uniform_circular
from measurement.presets import AMINI_TABLE_1, KOKDOGAN_ROOM
from measurement.rss import (
    SimoReceiver,
    simo_crlb,
    simo_fim_signal_dependent,
    simo_in_fov,
    simo_rss,
    simo_rss_jacobian,
)
from scenarios.indoor import CustomLayout, UniformCircular
from tracking.errors import TrackingError
from tracking.filters.loop import run_filter
from tracking.filters.protocol import FilterConfig
from tracking.methods.rss import RobotNoise, SimoObservation, robot_receiver
from tracking.methods.rss_bounds import rss_measurement_information, snapshot_bounds, snapshot_fix
from tracking.metrics.pcrlb import pcrlb
from tracking.models.robot import RobotProcessModel
from tracking.models.white_noise import cwna_block
from tracking.studies.config import StudyConfig
from tracking.studies.results import RunResult
from tracking.studies.robot_filter import filter_with_predicted_noise
from tracking.studies.robot_run import RobotRunResult, run_robot_study
from tracking.studies.robot_truth import noise_survey
from tracking.studies.scenario_input import scenario_by_name as _scenario

BETA_STAR = math.radians(26.68)


def receiver(N=12, R=0.05, beta=BETA_STAR, shift=0.0):
    off, nor = uniform_circular(N, R, beta, shift)
    room = KOKDOGAN_ROOM
    return SimoReceiver(np.array(room.led_position), off, nor, room.lambertian_order, room.tx_power_w,
                        room.pd_area_m2, room.fov_rad)


def close(actual, desired, rtol):
    """assert_allclose with an absolute floor of rtol · max|desired| (entries that are zero up to rounding)."""
    desired = np.asarray(desired)
    np.testing.assert_allclose(actual, desired, rtol=rtol, atol=rtol * float(np.max(np.abs(desired))))


def observation(known_height=True, noise=None, **layout):
    return SimoObservation(receiver(**layout), RobotNoise() if noise is None else noise, known_height, 0.5)


# ---------------------------------------------------------------------------------------------------------------
# noise model


def test_noise_model_equals_002_eq5_computed_by_hand_with_the_window_average():
    """σ_n² = [σ_TH² + σ_BG² + σ_DC² + 2 q R_p P B] / (2BT) / R_p² with 002 Table 1 as printed and S = 25 mm²."""
    q, kB, Te, G, Gam, gm = 1.6e-19, 1.38e-23, 300.0, 10.0, 1.5, 30e-3
    eta, S, I2, I3, B, Rp = 112e-12 / 1e-4, 25e-6, 0.562, 0.0868, 400e6, 0.4
    pbs, lam, Idc, T = 5.8e-6 * 1e4, 400.0, 5e-12, 5e-3
    th = (8 * math.pi * kB * Te / G * eta * S * I2 * B**2
          + 16 * math.pi**2 * kB * Te * Gam / gm * eta**2 * S**2 * I3 * B**3)
    bg = 2 * q * Rp * pbs * S * lam * B
    dc = 2 * q * Idc * B
    P = np.array([0.0, 3e-7, 1e-6, 3.5e-6, 1e-3])
    expected = (th + bg + dc + 2 * q * Rp * P * B) / (2 * B * T) / Rp**2
    noise = RobotNoise()
    np.testing.assert_allclose(noise.variance(P), expected, rtol=1e-12)
    np.testing.assert_allclose(noise.constant_variance(), (th + bg + dc) / (2 * B * T) / Rp**2, rtol=1e-12)
    assert noise.averaging == pytest.approx(4e6, rel=1e-15)
    # ∂σ²/∂P = q / (R_p T), the RSN slope (the variance is affine in P)
    assert noise.slope == pytest.approx(q / (Rp * T), rel=1e-12)
    np.testing.assert_allclose((noise.variance(P + 1e-7) - noise.variance(P)) / 1e-7, noise.slope, rtol=1e-6)
    comps = noise.components(P)
    np.testing.assert_allclose(comps["thermal"] + comps["background"] + comps["dark"] + comps["signal"],
                               expected, rtol=1e-12)
    # per sample (2BT = 1) the raw 400 MHz front end: σ ≈ 1.1e-6 W per photodiode (the lead's brief)
    raw = RobotNoise(window_s=1.0 / (2 * B))
    assert math.sqrt(float(raw.variance(2e-6))) == pytest.approx(1.11e-6, rel=0.01)


def test_window_mean_of_band_limited_white_noise_has_variance_sigma0_sq_over_2BT(rng):
    """Monte Carlo of the averaging law: white noise, ideally low-passed to B, averaged over T windows.

    The sample variance of M window means against σ0²/(2BT); tolerance from χ²(M − 1) at 99.9 % (the exact
    value, σ0²/(2BT) · (1 − O(1/(π² B T))), differs by 0.2 % at BT = 100)."""
    B, T, fs = 20e3, 5e-3, 320e3
    per = int(round(fs * T))
    M = 2500
    w = rng.standard_normal(per * M)
    W = np.fft.rfft(w)
    freqs = np.fft.rfftfreq(w.size, 1.0 / fs)
    W[freqs > B] = 0.0
    x = np.fft.irfft(W, n=w.size)
    sigma0_sq = float(np.var(x))
    means = x.reshape(M, per).mean(axis=1)
    ratio = float(np.var(means, ddof=1)) / (sigma0_sq / (2 * B * T))
    lo, hi = chi2.ppf([0.0005, 0.9995], M - 1) / (M - 1)
    assert lo <= ratio <= hi, (ratio, lo, hi)


def test_windowed_fim_equals_the_library_signal_dependent_fim_when_2BT_is_one():
    """With T = 1/(2B) the window changes nothing: the FIM with and without the variance term must equal
    measurement.rss.simo_fim_signal_dependent (the raw 002 eq. 5 noise) at several positions, 2-D and 3-D."""
    p = AMINI_TABLE_1.with_(area_m2=KOKDOGAN_ROOM.pd_area_m2)
    noise = RobotNoise(params=p, window_s=1.0 / (2 * p.bandwidth_hz))
    pts = np.array([[0.0, 0.0, 0.5], [1.0, 0.3, 0.5], [-1.7, 1.2, 0.5], [0.4, -0.9, 1.1]])
    for known in (True, False):
        obs = observation(known, noise)
        r = obs.receiver
        sb = snapshot_bounds(obs, pts)
        args = (pts, r.l_T, r.offsets, r.normals, r.m, r.P_T, r.areas, known, p, r.fov)
        close(sb.fim + sb.fim_variance_term, simo_fim_signal_dependent(*args), 1e-12)
        close(sb.fim, simo_fim_signal_dependent(*args, variance_derivative=False), 1e-12)


def test_variance_term_is_the_predicted_tiny_fraction_of_the_fim():
    """The ½ tr(C⁻¹∂C C⁻¹∂C) term reweights photodiode n by ½ slope²/σ_n²: the eigenvalues of F1⁻¹ F2 lie between
    the smallest and largest of those weights, which are 1.03e-14 here (½ (q / (R_p T))² / σ_n², printed values)."""
    obs = observation(True)
    pts = np.array([[0.0, 0.0, 0.5], [1.0, 1.0, 0.5], [1.9, -1.9, 0.5]])
    sb = snapshot_bounds(obs, pts)
    v = obs.noise.variance(obs.receiver.h(pts))
    w = 0.5 * obs.noise.slope**2 / v
    for k in range(len(pts)):
        ev = np.linalg.eigvals(np.linalg.solve(sb.fim[k], sb.fim_variance_term[k])).real
        assert w[k].min() * (1 - 1e-9) <= ev.min() and ev.max() <= w[k].max() * (1 + 1e-9)
    assert w.max() == pytest.approx(0.5 * (1.6e-19 / (0.4 * 5e-3)) ** 2 / 3.098e-19, rel=2e-3)


def test_noise_survey_range_over_the_room():
    """σ_n over the room lies between its values at no signal and at the largest received power."""
    obs = observation(True)
    s = noise_survey(obs, n_grid=21)
    noise = obs.noise
    assert s["sigma2_min"] >= noise.constant_variance()
    assert s["sigma2_max"] <= noise.variance(s["power_max"]) * (1 + 1e-12)
    assert s["sigma2_max"] - s["sigma2_min"] == pytest.approx(noise.slope * (s["power_max"] - s["power_min"]),
                                                              rel=1e-6)
    assert 5.5e-10 < s["sigma_min"] <= s["sigma_max"] < 5.6e-10


# ---------------------------------------------------------------------------------------------------------------
# observation function


geometry = dict(
    N=st.integers(1, 12), R=st.floats(0.0, 0.15), beta=st.floats(-1.2, 1.2), shift=st.floats(0.0, 6.28),
    x=st.floats(-2.0, 2.0), y=st.floats(-2.0, 2.0), z=st.floats(0.0, 2.5), m=st.sampled_from([1.0, 2.0, 0.5]))


@settings(max_examples=60, deadline=None)
@given(**geometry)
def test_fast_kernel_equals_measurement_simo_rss_and_jacobian(N, R, beta, shift, x, y, z, m):
    """The filters' unchecked kernel (one state and a stack) against the validated 001 eq. (3.3) / (3.7)-(3.9) of
    measurement.rss."""
    off, nor = uniform_circular(N, R, beta, shift)
    room = KOKDOGAN_ROOM
    args = (np.array(room.led_position), off, nor, m, room.tx_power_w, room.pd_area_m2, room.fov_rad)
    L = np.array([x, y, z])
    r = SimoReceiver(*args)
    obs = SimoObservation(r, RobotNoise(), False)
    f, g, vis = obs.terms(L)
    fs, gs, viss = obs.terms(np.stack([L, L]))
    np.testing.assert_array_equal(fs[1], f)
    np.testing.assert_array_equal(gs[1], g)
    np.testing.assert_array_equal(viss[1], vis)
    scale = max(float(np.max(np.abs(f))), 1e-300)
    np.testing.assert_allclose(f, simo_rss(L, *args), rtol=1e-12, atol=1e-12 * scale)
    np.testing.assert_allclose(g, simo_rss_jacobian(L, *args), rtol=1e-11, atol=1e-11 * max(np.abs(g).max(), 1e-300))
    np.testing.assert_array_equal(vis, simo_in_fov(L, args[0], off, nor, room.fov_rad))


@settings(max_examples=60, deadline=None)
@given(known=st.booleans(), N=st.integers(3, 12), R=st.floats(0.01, 0.15), beta=st.floats(-0.6, 0.6),
       x=st.floats(-2.0, 2.0), y=st.floats(-2.0, 2.0), z=st.floats(0.0, 2.0))
def test_filter_jacobian_matches_central_differences(known, N, R, beta, x, y, z):
    """H of h_and_jacobian (the EKF's) vs central differences of the validated h, on the robot state (4 entries with
    a known height, 6 without); the velocity columns are zero. Geometries within 1e-4 rad of a FOV edge are
    skipped (f jumps there)."""
    off, nor = uniform_circular(N, R, beta)
    room = KOKDOGAN_ROOM
    r = SimoReceiver(np.array(room.led_position), off, nor, 1.0, room.tx_power_w, room.pd_area_m2, room.fov_rad)
    obs = SimoObservation(r, RobotNoise(), known, z if known else 0.5)
    X = np.array([x, y, z, 0.3, -0.2, 0.1]) if not known else np.array([x, y, 0.3, -0.2])
    L = obs.position(X)
    u = r.l_T - L - r.offsets
    cosang = np.einsum("ij,ij->i", u, r.normals) / np.linalg.norm(u, axis=1)
    assume(np.all(np.abs(np.arccos(np.clip(cosang, -1, 1)) - r.fov) > 1e-4))
    f, H = obs.h_and_jacobian(X)
    np.testing.assert_allclose(f, obs.h(X), rtol=1e-12, atol=1e-20)
    eps = 1e-6
    num = np.zeros_like(H)
    assert H.shape == (N, X.shape[0])
    for j in range(X.shape[0]):
        e = np.zeros(X.shape[0])
        e[j] = eps
        num[:, j] = (obs.h(X + e) - obs.h(X - e)) / (2 * eps)
    np.testing.assert_allclose(H, num, rtol=1e-5, atol=1e-6 * max(np.abs(H).max(), 1e-12))
    assert np.all(H[:, obs.n_position:] == 0.0)


def test_h_batch_equals_h_per_row(rng):
    for known in (True, False):
        obs = observation(known)
        X = np.column_stack([rng.uniform(-1.9, 1.9, (13, 2)), rng.uniform(0.2, 1.0, 13), rng.normal(size=(13, 3))])
        if known:
            X[:, 2:] = rng.normal(size=(13, 4))
        np.testing.assert_allclose(obs.h_batch(X), np.stack([obs.h(x) for x in X]), rtol=1e-13)


def test_kernel_refuses_a_photodiode_above_the_led():
    obs = observation(False)
    with pytest.raises(MeasurementError, match="above the LED"):
        obs.h_and_jacobian(np.array([0.0, 0.0, 3.2, 0, 0, 0]))


# ---------------------------------------------------------------------------------------------------------------
# process model


@pytest.mark.parametrize("dim", [2, 3])
def test_process_model_blocks_and_exact_sampler(rng, dim):
    """F, Q are the CWNA blocks per axis; G Gᵀ = Q; the sampler is x_{k+1} = F x_k + G e_k with e ~ N(0, I)."""
    pm = RobotProcessModel(dim=dim, q_h=0.3, q_z=0.05, dt=0.005)
    B = cwna_block(0.005)
    qs = [0.3, 0.3, 0.05][:dim]
    for a in range(dim):
        idx = [a, dim + a]
        np.testing.assert_allclose(pm.Q[np.ix_(idx, idx)], qs[a] * B, rtol=1e-14)
        np.testing.assert_array_equal(pm.F[np.ix_(idx, idx)], [[1.0, 0.005], [0.0, 1.0]])
    G = pm.noise_factor()
    np.testing.assert_allclose(G @ G.T, pm.Q, rtol=1e-12, atol=1e-20)
    seed = 7
    X = pm.sample(np.arange(pm.nx, dtype=float), 50, np.random.default_rng(seed))
    E = np.random.default_rng(seed).standard_normal((49, pm.nx))
    np.testing.assert_allclose(X[1:] - X[:-1] @ pm.F.T, E @ G.T, rtol=1e-9, atol=1e-14)


def _robot_sequence(rng, n=60):
    scn = _scenario("robot", ())
    obs = SimoObservation(robot_receiver(scn), RobotNoise(), True, 0.5)
    X = scn.receiver[200:200 + n]
    f = obs.receiver.h(X)
    R = obs.noise.variance(f)
    z = f + np.sqrt(R) * rng.standard_normal(f.shape)
    return obs, scn, z, R


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_robot_state_is_filtered_as_it_is_by_bare_filterpy(rng, kind):
    """The 4-entry robot state goes to the registered filters unpadded: EKF = bare filterpy 4-state EKF, UKF
    (κ = 0, the configured value) = bare filterpy 4-state UKF with κ = 0."""
    obs, scn, z, R = _robot_sequence(rng)
    pm = RobotProcessModel(dim=2, q_h=0.05, dt=0.005)
    x0 = np.array([*scn.receiver[200, :2] + 0.003, 0.3, 0.3])
    P0 = np.diag([0.01, 0.01, 0.3, 0.3]) ** 2
    fr = run_filter(obs, pm, FilterConfig(kind=kind, gate_probability=None), x0, P0, z, R)
    assert fr.x.shape == (z.shape[0], 4) and fr.P.shape == (z.shape[0], 4, 4)

    def hx(x):
        return obs.h_batch(np.atleast_2d(x))[0]

    if kind == "ekf":
        f = ExtendedKalmanFilter(dim_x=4, dim_z=z.shape[1])
    else:
        pts = MerweScaledSigmaPoints(4, alpha=1.0, beta=2.0, kappa=0.0)
        f = UnscentedKalmanFilter(dim_x=4, dim_z=z.shape[1], dt=pm.dt, hx=hx, fx=lambda x, dt: pm.F @ x, points=pts)
    f.x, f.P, f.F, f.Q = x0.copy(), P0.copy(), pm.F, pm.Q
    if kind == "ukf":
        f.sigmas_f = pts.sigma_points(f.x, f.P)
    for k in range(z.shape[0]):
        if k:
            f.predict()
        if kind == "ekf":
            f.update(z[k], lambda x: obs.h_and_jacobian(x)[1], hx, R=np.diag(R[k]))
        else:
            f.update(z[k], R=np.diag(R[k]))
        np.testing.assert_allclose(fr.x[k], f.x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(fr.P[k], f.P, rtol=1e-6, atol=1e-14)


# ---------------------------------------------------------------------------------------------------------------
# the predicted-state R, the run and its contract


def short(scenario="robot", **kw):
    kw.setdefault("duration", 0.5)
    return StudyConfig(scenario=scenario, method="rss", **kw)


@pytest.mark.parametrize("scenario,filt", [("robot", "ekf"), ("robot-3d", "ukf")])
def test_filter_R_is_the_noise_at_its_own_predicted_power(scenario, filt):
    """R_k = σ²(f(x̂_k⁻)) with x̂_k⁻ = F x̂_{k−1} to the fixed point's 1e-9; measurements have σ² at the truth."""
    r = run_robot_study(short(scenario, filter=filt, truth="scenario"), seed=3)
    obs = SimoObservation(robot_receiver(_scenario(scenario, ())), r.noise_model, r.known_height, 0.5)
    prior = r.x_est[:-1] @ r.process.F.T                    # x̂_k⁻ for k >= 1 (scenario truth: no input)
    np.testing.assert_allclose(r.R[1:], obs.variances(prior), rtol=1e-8)
    np.testing.assert_allclose(r.R_true, obs.variances(r.x_true), rtol=1e-13)
    assert r.r_passes == 2 and r.r_mismatch <= 1e-9
    assert np.isnan(r.R[0]).all()                           # step 0 initialised the position (snapshot MLE)
    assert np.max(np.abs(r.R[1:] / r.R_true[1:] - 1)) < 1e-5  # the filter's R differs from the truth's by ~1e-6


def test_fixed_point_starts_without_the_truth(rng):
    """Pass 1 uses σ_T² only: its R is the same whatever the truth (and the result converges from there)."""
    obs, scn, z, _ = _robot_sequence(rng, 40)
    pm = RobotProcessModel(dim=2, q_h=0.05, dt=0.005)
    x0 = np.array([*scn.receiver[200, :2], 0.0, 0.0])
    out = filter_with_predicted_noise(obs, pm, FilterConfig(), x0, np.diag([1e-4, 1e-4, 0.1, 0.1]), z, max_passes=1)
    np.testing.assert_allclose(out.R, obs.noise.constant_variance())
    assert not out.converged and out.mismatch < 1e-3


def test_photodiodes_outside_the_fov_are_dropped_at_the_truth():
    """β = 60° outwards: along the diagonal the photodiodes facing away lose the LED; they give NaN and add no dof.
    At a FOV edge the filter also leaves out a photodiode its prior puts outside (a few observations)."""
    cfg = short("robot", duration=12.0, truth="scenario",
                scenario_overrides={"layout": UniformCircular(N=12, R=0.05, beta=math.radians(60))})
    r = run_robot_study(cfg, seed=0)
    scn = _scenario("robot", tuple(cfg.scenario_overrides))
    L = np.column_stack([r.x_true[:, :2], np.full(r.n_steps, 0.5)])
    vis = simo_in_fov(L, scn.led, r.pd_offsets, r.pd_normals, KOKDOGAN_ROOM.fov_rad)
    assert 0 < np.count_nonzero(~vis) < vis.size
    np.testing.assert_array_equal(np.isnan(r.z), ~vis)
    used = np.isfinite(r.R)
    used[0] = vis[0]                                        # step 0: the snapshot MLE's
    assert not np.any(used & ~vis) and np.count_nonzero(vis & ~used) <= 0.001 * vis.size
    attempted = r.nis_dof > 0
    np.testing.assert_array_equal(r.nis_dof[attempted], used.sum(axis=1)[attempted])
    np.testing.assert_array_equal(r.valid, vis.all(axis=1))
    assert r.n_invalid == np.count_nonzero(~vis.all(axis=1)) and all(r.reason[~r.valid])
    assert not r.diverged and r.n_gated <= 3 and r.r_passes <= 3


def test_no_photodiode_in_view_gives_predict_only_steps():
    """A single photodiode facing the floor never sees the LED: every step is predict-only, the bounds grow."""
    layout = CustomLayout(offsets=((0.0, 0.0, 0.0),), normals=((0.0, 0.0, -1.0),))
    r = run_robot_study(short(truth="scenario", duration=0.2, scenario_overrides={"layout": layout}), seed=0)
    assert r.n_predict_only == r.n_steps and not r.updated.any() and np.all(r.nis_dof == 0)
    assert np.all(np.isnan(r.z)) and np.all(np.isnan(r.sqrt_crlb_x))
    assert np.all(np.diff(r.sqrt_pcrlb_x) > 0)
    np.testing.assert_allclose(r.P_est, r.pcrlb, rtol=1e-9)      # no information: filter covariance = bound


@pytest.mark.parametrize("known", [True, False])
def test_snapshot_fix_is_unbiased_with_its_crlb_as_covariance(rng, known):
    """The step-0 initialiser (001 eq. 4.5 MLE + exact-FIM covariance): over K draws at one position the errors'
    NEES against the returned covariance averages χ²(K k)/K (99.9 % two-sided), and the mean error is within
    3.3 σ / √K of zero on every axis."""
    obs = observation(known)
    L = np.array([1.0, -0.6, 0.5])
    f = obs.receiver.h(L)
    sd = np.sqrt(obs.noise.variance(f))
    K, k = 200, obs.n_position
    errs, nees = [], []
    for _ in range(K):
        z = f + sd * rng.standard_normal(f.shape)
        x, C = obs_fix(obs, z, L + 0.005)
        e = x - L[:k]
        errs.append(e)
        nees.append(e @ np.linalg.solve(C, e))
    lo, hi = chi2.ppf([0.0005, 0.9995], K * k) / K
    assert lo <= np.mean(nees) <= hi, (np.mean(nees), lo, hi)
    E = np.array(errs)
    assert np.all(np.abs(E.mean(axis=0)) <= 3.3 * E.std(axis=0, ddof=1) / np.sqrt(K))


def obs_fix(obs, z, start):
    out = snapshot_fix(obs, z, start)
    assert out is not None
    return out


def test_prior_initialisation_updates_at_step_0():
    r = run_robot_study(short(truth="matched"), seed=2, initialise="prior")
    assert np.all(np.isfinite(r.R[0])) and r.nis_dof[0] == 12
    np.testing.assert_allclose(r.P0, np.diag(np.square([0.01, 0.01, 0.3, 0.3])))
    with pytest.raises(TrackingError, match="initialise"):
        run_robot_study(short(), initialise="guess")


def test_refusals():
    with pytest.raises(TrackingError, match="robot scenario"):
        run_robot_study(StudyConfig(scenario="platoon", method="rss"))
    with pytest.raises(TrackingError, match="method must be 'rss'"):
        run_robot_study(StudyConfig(scenario="robot", method="rtof"))
    with pytest.raises(TrackingError, match="deviation"):
        run_robot_study(StudyConfig(scenario="robot", method="rss", truth="matched", q_long=1.0))
    with pytest.raises(TrackingError, match="initial_sigma"):
        run_robot_study(short(initial_sigma=(0.01, 0.01, 0.3, -1.0, 0.0, 0.0)))


def test_result_contract_and_reproducibility():
    """A RunResult (subclass) with the shapes the runner and the recording read; same seed, same numbers;
    picklable (Dask)."""
    cfg = short("robot-3d", truth="matched")
    a = run_robot_study(cfg, seed=11)
    b = run_robot_study(cfg, seed=11)
    assert isinstance(a, RunResult) and isinstance(a, RobotRunResult)
    n, N = a.n_steps, len(a.observation_names)
    assert a.x_true.shape == (n, 6) and a.P_est.shape == (n, 6, 6) and a.z.shape == (n, N) == a.R.shape
    assert a.received_power.shape == (n, N) and a.snr.shape == (n, N) and a.error_z.shape == (n,)
    for name in ("x_est", "P_est", "nees", "nis", "z", "R", "sqrt_pcrlb_x", "error_z"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    s = a.summary()
    assert s["method"] == "rss" and s["rate_hz"] == pytest.approx(200.0) and math.isfinite(s["rmse_x"])
    c = pickle.loads(pickle.dumps(a))
    np.testing.assert_array_equal(c.x_est, a.x_est)
    two = run_robot_study(short("robot"), seed=11)
    assert two.x_true.shape == (two.n_steps, 4) and two.error_z is None and two.tracked_point == "receiver"
    d = run_robot_study(cfg, seed=np.random.SeedSequence(11))
    np.testing.assert_array_equal(d.x_est, a.x_est)


# ---------------------------------------------------------------------------------------------------------------
# bounds


def test_snapshot_crlb_trace_equals_simo_crlb_with_per_pd_sigma2():
    """trace of the variance-only snapshot CRLB = measurement.rss.simo_crlb with σ_n² at the true power (001 eq.
    3.4); the exact bound (with the variance term) is below it by less than 2e-14 relative."""
    r = receiver()
    pts = np.array([[0.0, 0.0, 0.5], [1.2, -0.4, 0.7], [1.9, 1.9, 0.5]])
    for known in (True, False):
        obs = SimoObservation(r, RobotNoise(), known, 0.5)
        L = obs.position(pts)
        sb = snapshot_bounds(obs, L)
        ref = simo_crlb(L, r.l_T, r.offsets, r.normals, r.m, r.P_T, r.areas, obs.noise.variance(r.h(L)), known,
                        r.fov)
        np.testing.assert_allclose(np.trace(sb.crlb_variance_only, axis1=1, axis2=2), ref, rtol=1e-10)
        rel = (np.trace(sb.crlb_variance_only, axis1=1, axis2=2) - np.trace(sb.crlb, axis1=1, axis2=2)) / ref
        assert np.all((rel > 0) & (rel < 2e-14))


def test_pcrlb_measurement_information_is_the_snapshot_fim_on_the_position_block():
    obs = observation(False)
    X = np.array([[0.3, -0.2, 0.6, 0.1, 0.2, 0.0], [1.5, 1.1, 0.4, 0.0, 0.0, 0.1]])
    Jz = rss_measurement_information(obs, X, np.ones((2, obs.n_obs), dtype=bool))
    sb = snapshot_bounds(obs, obs.position(X))
    close(Jz[:, :3, :3], sb.fim + sb.fim_variance_term, 1e-12)
    assert np.all(Jz[:, 3:, :] == 0.0) and np.all(Jz[:, :, 3:] == 0.0)


@pytest.mark.parametrize("known", [True, False])
def test_pcrlb_at_a_standstill_is_the_snapshot_crlb_limited_steady_state(known):
    """Stationary truth, constant J_z: the PCRLB converges to the steady-state Kalman covariance of a direct position
    fix whose covariance is the snapshot CRLB (scipy's DARE); with a very large q it *is* the snapshot CRLB."""
    obs = observation(known)
    dim = 2 if known else 3
    x = np.zeros(2 * dim)
    x[:2] = [1.0, 0.5]
    if not known:
        x[2] = 0.5
    n = 2000
    Jz1 = rss_measurement_information(obs, x[None], np.ones((1, obs.n_obs), dtype=bool))[0]
    C = snapshot_bounds(obs, obs.position(x[None])).crlb[0]
    close(np.linalg.inv(Jz1[:dim, :dim]), C, 1e-9)
    pm = RobotProcessModel(dim=dim, q_h=0.02, q_z=0.01)
    P0 = np.diag([1e-4] * dim + [0.09] * dim)
    bound = pcrlb(pm.F, pm.Q, P0, np.broadcast_to(Jz1, (n, 2 * dim, 2 * dim))).bound[-1]
    Lc = np.linalg.cholesky(Jz1[:dim, :dim])
    H = np.zeros((dim, 2 * dim))
    H[:, :dim] = Lc.T
    prior = solve_discrete_are(pm.F.T, H.T, pm.Q, np.eye(dim))
    post = np.linalg.inv(np.linalg.inv(prior) + Jz1)
    np.testing.assert_allclose(bound, post, rtol=1e-6, atol=1e-18)
    big = RobotProcessModel(dim=dim, q_h=1e7, q_z=1e7)
    b2 = pcrlb(big.F, big.Q, P0, np.broadcast_to(Jz1, (50, 2 * dim, 2 * dim))).bound[-1]
    np.testing.assert_allclose(b2[:dim, :dim], C, rtol=1e-4)
