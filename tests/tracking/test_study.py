"""One tracked run (tracking.studies.tracked_run): configuration, determinism, caching, bounds, refusals."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pytest
from scipy.stats import chi2

from measurement.bounds import estimable_crlb, fisher_information, position_crlb_std
from measurement.link import link_geometry
from measurement.presets import vehicle_preset
from measurement.procedures import get_procedure
from tracking.errors import TrackingError
from tracking.methods.observation import observation_function
from tracking.methods.registry import check_scenario
from tracking.methods.vehicle import TX1_NOW
from tracking.metrics.consistency import nees
from tracking.models.vehicle import IOMEGA, IPSI, IVX, state_from_scenario
from tracking.studies.config import StudyConfig
from tracking.studies.results import RunResult
from tracking.studies.snapshot import snapshot_bound
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache, cached_variances, sampled_variances
from tracking.studies.vehicle_process import matched_odometry, matched_process
from tracking.studies.vehicle_run import valid_windows

SHORT = dict(duration=0.25)


def test_result_shapes_and_summary():
    cache = VarianceCache()
    r = run_study(StudyConfig(method="rtof", **SHORT), 3, cache=cache)
    assert isinstance(r, RunResult)
    n = r.n_steps
    assert n == 50 and r.t.shape == (n,)
    assert r.x_true.shape == r.x_est.shape == (n, 6) and r.P_est.shape == (n, 6, 6)
    for name in ("nees", "nis", "nis_dof", "error_x", "error_y", "sigma_x", "sigma_y", "sqrt_crlb_x", "sqrt_crlb_y",
                 "sqrt_pcrlb_x", "sqrt_pcrlb_y", "valid", "reason", "updated", "gated"):
        assert getattr(r, name).shape == (n,), name
    for name in ("z", "R", "bias", "residual", "residual_var"):
        assert getattr(r, name).shape == (n, 4), name
    assert r.received_power.shape == r.snr.shape == (n, 2, 2)
    np.testing.assert_allclose(r.error_x, r.x_est[:, 0] - r.x_true[:, 0])
    np.testing.assert_allclose(r.sigma_y, np.sqrt(r.P_est[:, 1, 1]))
    s = r.summary()
    for key in ("scenario", "method", "noise", "filter", "seed", "n_steps", "rate_hz", "rmse_x", "rmse_y",
                "mean_sigma_x", "mean_sigma_y", "mean_sqrt_crlb_x", "mean_sqrt_crlb_y", "nees_mean", "nis_mean",
                "invalid_steps"):
        assert key in s
    assert s["rate_hz"] == pytest.approx(200.0)
    assert r.real_time_factor > 0 and r.n_invalid == 0 and not r.diverged


def test_same_seed_same_numbers_and_pickling():
    cfg = StudyConfig(method="aoa2", truth="matched", trials=20, **SHORT)
    ss = np.random.SeedSequence(99).spawn(3)
    a = run_study(cfg, ss[1], cache=VarianceCache())
    b = run_study(cfg, np.random.SeedSequence(99).spawn(3)[1], cache=VarianceCache())
    np.testing.assert_array_equal(a.x_est, b.x_est)
    np.testing.assert_array_equal(a.x_true, b.x_true)
    np.testing.assert_array_equal(a.R, b.R)
    c = run_study(cfg, ss[2], cache=VarianceCache())
    assert not np.array_equal(a.x_true, c.x_true)
    # the seed sequence is not consumed: running twice with the same object gives the same result
    d = run_study(cfg, ss[1], cache=VarianceCache())
    np.testing.assert_array_equal(a.x_est, d.x_est)
    # a plain function of (config, seed) with picklable inputs and outputs (for Dask)
    assert pickle.loads(pickle.dumps(run_study)) is run_study
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    r2 = pickle.loads(pickle.dumps(a))
    np.testing.assert_array_equal(r2.nees, a.nees)


def test_variance_cache_hits_and_equals_recomputation(tmp_path):
    cache = VarianceCache()
    cfg = StudyConfig(method="aoa2", trials=30, cache_dir=str(tmp_path), **SHORT)
    a = run_study(cfg, 1, cache=cache)
    assert cache.misses == 1 and cache.hits == 0
    b = run_study(cfg, 2, cache=cache)                      # another run: new measurement, same variances
    assert cache.hits == 1
    np.testing.assert_array_equal(a.R, b.R)
    assert not np.array_equal(a.z, b.z)
    fresh = run_study(cfg.with_(cache_dir=None), 1, cache=VarianceCache())
    np.testing.assert_array_equal(fresh.R, a.R)
    np.testing.assert_array_equal(fresh.x_est, a.x_est)
    # the disk cache serves a new process (a new memory cache)
    other = VarianceCache()
    c = run_study(cfg, 1, cache=other)
    assert other.hits == 1 and other.misses == 0
    np.testing.assert_array_equal(c.R, a.R)
    assert len(list(tmp_path.glob("variances-*.npz"))) == 1
    # a different K is a different entry
    run_study(cfg.with_(trials=31), 1, cache=cache)
    assert cache.misses == 2


def test_fusion_member_variances_equal_the_single_method_ones():
    cache = VarianceCache()
    fused = run_study(StudyConfig(method="rtof+aoa2", trials=20, **SHORT), 1, cache=cache)
    alone = run_study(StudyConfig(method="aoa2", trials=20, **SHORT), 1, cache=cache)
    np.testing.assert_array_equal(fused.R[:, 4:], alone.R)


def test_sampled_variances_agree_with_the_first_order_variance(rng):
    """K-trial variances against the procedure's analytic first-order variance: the ratio has relative s.d.
    √(2/(K−1)) per step; over n steps its mean has s.d. √(2/((K−1) n)) (5 σ tolerance)."""
    import scenarios
    scn = scenarios.get("platoon")
    sl = slice(0, 60)
    link = link_geometry(scn.t[sl], scn.tx[sl], scn.relative_heading[sl], scn.L)
    params = vehicle_preset("low")
    K = 200
    for name in ("aoa2", "pdoa"):
        proc = get_procedure(name)
        sv = sampled_variances(proc, link, params, rng, K)
        ratio = sv.variances / proc.variance(link, params)
        assert abs(np.mean(ratio) - 1) < 5 * math.sqrt(2 / ((K - 1) * ratio.size))
        assert sv.valid.all() and sv.trials == K


def test_snapshot_crlb_equals_the_measurement_bound():
    """Single method: √CRLB of x11, y11 is measurement.bounds.position_crlb_std at the true P (000 eq. 15-17)."""
    r = run_study(StudyConfig(method="aoa2", trials=30, **SHORT), 1, cache=VarianceCache())
    obs = observation_function("aoa2", 1.6, 1.6, 0.005)
    P = obs.parameters(r.x_true)[0]
    ref = position_crlb_std(obs.models[0], P, r.sigma_w2)
    np.testing.assert_allclose(r.sqrt_crlb_x, ref[:, 0], rtol=1e-9)
    np.testing.assert_allclose(r.sqrt_crlb_y, ref[:, 1], rtol=1e-9)


@pytest.mark.parametrize("method,scenario,start", [("rtof+aoa2", "platoon", 0.0), ("pdoa+aoa2", "platoon", 0.0),
                                                   ("rtof+aoa1", "platoon", 2.0), ("aoa2+aoa1", "join", 1.0)])
def test_fused_snapshot_bound_is_below_each_member(method, scenario, start):
    """The fusion's information is the sum of the members' Fisher informations: its bound is ≤ each member's
    alone at every step where both exist (and exists wherever a member's does)."""
    cache = VarianceCache()
    cfg = StudyConfig(scenario=scenario, method=method, trials=30, start=start, **SHORT)
    fused = run_study(cfg, 1, cache=cache)
    obs = observation_function(method, 1.6, 1.6, 0.005)
    ratios = []
    for i, part in enumerate(obs.methods):
        single = run_study(cfg.with_(method=part), 1, cache=cache)
        np.testing.assert_array_equal(single.R, fused.R[:, obs.slices[i]])
        # per axis: a member alone may bound x11 only (AoA1 singular, x11 estimable: pseudo-inverse bound); an
        # estimable component of F_k stays estimable in Σ F and e_iᵀ(Σ F)⁺e_i ≤ e_iᵀ F_k⁺ e_i
        for f_ax, s_ax in ((fused.sqrt_crlb_x, single.sqrt_crlb_x), (fused.sqrt_crlb_y, single.sqrt_crlb_y)):
            ok = np.isfinite(s_ax) & fused.valid
            assert np.all(np.isfinite(f_ax[ok]))
            assert np.all(f_ax[ok] <= s_ax[ok] * (1 + 1e-9))
        ok = np.isfinite(single.sqrt_crlb_y) & fused.valid
        ratios += list((fused.sqrt_crlb_y / single.sqrt_crlb_y)[ok])
    # the fusion also has a bound where a member alone is singular (AoA1 in platoon), or is strictly lower
    assert np.any(np.isfinite(fused.sqrt_crlb_y)) and (not ratios or min(ratios) < 0.999)


def test_snapshot_crlb_is_nan_where_rank_deficient():
    """AoA1 with TX1 straight ahead of RX1 moving along its bearing (platoon, x11 = 0): the 6-parameter FIM is
    singular (y11 unobservable from bearings of RX1 alone), reported as NaN, never as a number.

    The aperture QRX: with the lens QRX of 000 ref. [9] (the default) the kept spectrum has a direction at
    ≈ 1.3e-9 λ_max with a small x11 component that dominates (F⁺)_11, and the stacked and single pseudo-inverses
    differ by 0.34 % at the first step, beyond the rounding rule below (measured; not resolved here)."""
    r = run_study(StudyConfig(method="aoa1", trials=30, start=2.0, qrx="aperture", aoa1_dt=0.005, **SHORT), 1,
                  cache=VarianceCache())
    assert r.valid.any()
    assert np.all(np.isnan(r.sqrt_crlb_y))
    obs = observation_function("aoa1", 1.6, 1.6, 0.005)
    members = [(spec.snapshot_names, model, spec.truth(r.x_true, obs.D, obs.dt), r.sigma_w2[:, sl])
               for spec, model, sl in zip(obs.specs, obs.models, obs.slices)]
    assert np.all(np.isnan(snapshot_bound(members, np.zeros(r.n_steps, bool)).sqrt_diag(TX1_NOW)))
    # x11 is orthogonal to the null direction (pure y): the run reports its pseudo-inverse bound, the same number
    # as the bound sweep's rule (measurement.bounds.estimable_crlb on the same FIM)
    sb = snapshot_bound(members, r.valid)
    assert np.any(np.isfinite(r.sqrt_crlb_x))
    np.testing.assert_array_equal(r.sqrt_crlb_x, sb.sqrt_diag(TX1_NOW)[:, 0])
    assert np.all(sb.singular[np.isfinite(r.sqrt_crlb_x)])
    np.testing.assert_array_equal(np.isfinite(r.sqrt_crlb_x), sb.estimable[:, sb.names.index(TX1_NOW[0])])
    k = int(np.flatnonzero(np.isfinite(r.sqrt_crlb_x))[0])
    _, model, P, var = members[0]
    F = fisher_information(model.jacobian(P[k]), var[k])
    w = np.linalg.eigvalsh(F)
    kept = w[w > 1e-12 * w[-1]]
    # a stacked and a single eigh differ by rounding: relative accuracy ≈ p ε λ_max / λ_r,min (kept spectrum)
    rtol = F.shape[0] * np.finfo(float).eps * w[-1] / kept[0]
    np.testing.assert_allclose(r.sqrt_crlb_x[k], np.sqrt(estimable_crlb(F).crlb[0, 0]), rtol=rtol)


def test_method_outside_its_assumptions_is_refused_or_reported():
    StudyConfig(scenario="join", method="pdoa")                 # the configuration is fine; the run refuses
    with pytest.raises(TrackingError, match="not valid in scenario 'join'.*parallel"):
        run_study(StudyConfig(scenario="join", method="pdoa"), 0)
    r = run_study(StudyConfig(scenario="join", method="pdoa", allow_invalid=True, trials=10, **SHORT), 0,
                  cache=VarianceCache())
    assert r.notes and "allowed outside" in r.notes[0]
    assert r.n_invalid == r.n_steps and r.n_predict_only == r.n_steps
    assert "parallel" in r.reason[-1]


@pytest.mark.parametrize("field,value,match", [("noise", "medium", "noise must be one of"),
                                               ("filter", "kalman", "filter must be one of"),
                                               ("truth", "mixed", "truth must be one of"),
                                               ("trials", 1, "trials"), ("method", "rtof+", "non-empty"),
                                               ("initial_sigma", (1, 2), "initial_sigma"),
                                               ("q_yaw", -1.0, "q_yaw"), ("duration", 0.0, "duration")])
def test_bad_configuration_names_the_parameter(field, value, match):
    with pytest.raises(TrackingError, match=match):
        StudyConfig(**{field: value})


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(TrackingError, match="method must be one of"):
        run_study(StudyConfig(method="tdoa"), 0)
    with pytest.raises(ValueError, match="platoon"):
        run_study(StudyConfig(scenario="highway"), 0)


def test_matched_truth_respects_method_assumptions():
    from tracking.methods.registry import get_method
    x0 = np.array([0.0, 8.0, 0.1, 2.0, 0.05, 0.02])
    model, x, notes = matched_process([get_method("pdoa")], x0, 0.005)
    assert model.q_yaw == 0 and x[IPSI] == 0 and x[IOMEGA] == 0 and not notes
    model, x, notes = matched_process([get_method("aoa1")], x0, 0.005)
    assert model.q_yaw == 0 and model.q_lat == 0 and model.ref_heading == 0.05 and x[IOMEGA] == 0
    assert x[IVX] == 0.1
    model, x, notes = matched_process([get_method("pdoa")], x0, 0.005, q_yaw=1e-3)
    assert model.q_yaw == 1e-3 and "leaves its validity" in notes[0]


def test_matched_pdoa_truth_stays_parallel_and_valid():
    r = run_study(StudyConfig(method="pdoa", truth="matched", trials=30, **SHORT), 5, cache=VarianceCache())
    assert np.all(r.x_true[:, IPSI] == 0) and r.n_invalid == 0


def test_matched_truth_leaving_validity_is_reported():
    """PDoA with a yawing matched truth: the procedure flags the non-parallel steps, the run says so."""
    r = run_study(StudyConfig(method="pdoa", truth="matched", q_yaw=0.5, trials=30, duration=1.0), 5,
                  cache=VarianceCache())
    assert any("leaves its validity" in n for n in r.notes)
    assert r.n_invalid > 0 and any("matched truth" in n for n in r.notes)
    assert any("parallel" in s for s in r.reason[~r.valid])


def test_matched_aoa1_odometry_has_no_sideslip():
    """AoA1's matched truth moves along the target heading, so the vehicle-sensor model of 000 eq. (11) holds:
    the procedure finds no sensor-model mismatch anywhere in its valid window."""
    start, _ = valid_windows("platoon", "aoa1")[0]
    r = run_study(StudyConfig(method="aoa1", truth="matched", trials=30, start=start + 0.5, duration=0.5), 4,
                  cache=VarianceCache())
    assert not any("differs from eq. (13)" in s for s in r.reason)
    assert r.n_invalid <= 1                                  # step 0 (no previous window)
    d_rr, d_tt = matched_odometry(r.x_true, np.full(r.n_steps, 0.1))
    assert np.all(d_tt[1:] > 0)


def test_scenario_truth_is_the_scenario_state():
    import scenarios
    r = run_study(StudyConfig(scenario="lane-change", method="aoa2", trials=10, start=0.5, **SHORT), 0,
                  cache=VarianceCache())
    scn = scenarios.get("lane-change")
    k0 = int(round(0.5 * 200))
    np.testing.assert_allclose(r.x_true, state_from_scenario(scn)[k0:k0 + r.n_steps])
    assert r.process.q_yaw > 1e-4                          # the tuning sees the lane change's yaw acceleration


def test_cached_variances_key_depends_on_the_geometry(rng):
    import scenarios
    scn = scenarios.get("platoon")
    proc = get_procedure("aoa2")
    params = vehicle_preset("low")
    cache = VarianceCache()
    a = link_geometry(scn.t[:20], scn.tx[:20], scn.relative_heading[:20], scn.L)
    tx = scn.tx[:20].copy()
    tx[:, :, 0] += 0.01
    b = link_geometry(scn.t[:20], tx, scn.relative_heading[:20], scn.L)
    cached_variances(proc, a, params, 10, [0], "fast", cache, None)
    cached_variances(proc, a, params, 10, [0], "fast", cache, None)
    cached_variances(proc, b, params, 10, [0], "fast", cache, None)
    assert (cache.hits, cache.misses) == (1, 2)


SCENARIO_COMBOS = [(m, s) for m in ("pdoa", "rtof", "aoa2", "aoa1") for s in ("platoon", "join", "lane-change")
                   if check_scenario(m, s)[0]]


AOA1_LENS_PLATOON_EKF = pytest.mark.xfail(strict=True, reason=(
    "measured with the lens QRX of 000 ref. [9] (default): mean position NEES 3.68 > 3.42 over the 10 runs "
    "(two runs at 9.0 and 14.9; without the iterated initiation 15.8). AoA1 in the centred platoon has a singular "
    "one-step FIM (y11 unobservable from RX1's bearings); the EKF's linearisation over the weakly observed range is "
    "not yet consistent with millimetre-level bearings (the UKF is)."))
SCENARIO_CASES = [pytest.param(m, s, k, marks=AOA1_LENS_PLATOON_EKF if (m, s, k) == ("aoa1", "platoon", "ekf")
                               else ()) for m, s in SCENARIO_COMBOS for k in ("ekf", "ukf")]


@pytest.mark.parametrize("method,scenario,kind", SCENARIO_CASES)
def test_scenario_study_is_not_overconfident(method, scenario, kind):
    """Ackermann truth with the documented Q tuning, started where the method is valid: over M = 10 runs the
    time-averaged NEES of the tracked point (x11, y11) does not exceed the upper 95 % limit of a 10-run average,
    chi2.ppf(0.975, 2 M) / M — the filter is not over-confident (it may be conservative: the tuning covers the
    manoeuvres with white noise)."""
    windows = valid_windows(scenario, method)
    if not windows:
        pytest.skip(f"{method} has no valid window in {scenario}")
    start, end = windows[0]
    M = 10
    cfg = StudyConfig(scenario=scenario, method=method, filter=kind, start=start, duration=min(3.0, end - start))
    runs = [run_study(cfg, s, cache=_SCENARIO_CACHE) for s in np.random.SeedSequence(5).spawn(M)]
    pos = np.array([nees(r.x_true[:, :2], r.x_est[:, :2], r.P_est[:, :2, :2], angular=np.zeros(2, bool))
                    for r in runs])
    upper = chi2.ppf(0.975, 2 * M) / M
    assert not any(r.diverged for r in runs)
    assert np.nanmean(pos) <= upper, (f"{method}/{scenario}/{kind}: mean position NEES {np.nanmean(pos):.2f} > "
                                      f"{upper:.2f}")


_SCENARIO_CACHE = VarianceCache()


def test_start_at_the_first_valid_step():
    """AoA1 in platoon is invalid until the relative speed builds up; start='valid' begins the run there. Started
    at t = 0 instead, only α and d_tr are invalid (the displacement is too small for the odometry noise) while the
    bearings are valid: the filter updates with the bearings (partial steps) and does not diverge."""
    cache = VarianceCache()
    first = valid_windows("platoon", "aoa1")[0][0]
    r = run_study(StudyConfig(method="aoa1", start="valid", duration=0.5, trials=30), 1, cache=cache)
    assert r.t[0] == pytest.approx(first) and r.n_invalid <= 1 and not r.diverged
    early = run_study(StudyConfig(method="aoa1", trials=30, duration=2.0), 1, cache=cache)
    assert early.n_invalid > 100 and early.n_partial >= early.n_invalid - 1 and not early.diverged
    assert not early.valid_obs[1:early.n_invalid, 4:].any() and early.valid_obs[1:early.n_invalid, :4].all()
    with pytest.raises(TrackingError, match="valid at no step"):
        run_study(StudyConfig(scenario="join", method="pdoa", allow_invalid=True, start="valid"), 1, cache=cache)
