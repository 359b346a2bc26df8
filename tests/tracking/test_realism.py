"""Tracking as measurements really arrive: per-observation validity, track (re)initiation, injected faults, the
divergence test over accepted updates, and the sampled-R correction of the NIS."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.stats import chi2

from measurement.procedures import get_procedure
from measurement.procedures.base import observation_validity
from tracking import StudyConfig, run_study
from tracking.cli.commands import main
from tracking.filters.initiation import FixInitiator, iterated_fix_update
from tracking.filters.loop import run_filter
from tracking.filters.numerics import DivergenceMonitor
from tracking.filters.protocol import FilterConfig
from tracking.methods.observation import observation_function
from tracking.studies.config import r_correction_factor
from tracking.studies.faults import inject_faults
from tracking.studies.variances import VarianceCache

CACHE = VarianceCache()


def test_observation_validity_marks_only_the_named_observations():
    bad = np.array([False, True, True])
    v = observation_validity(3, 4, [(bad, "link 2 lost", (2,)), (np.array([False, False, True]), "model", None)])
    assert v.valid.tolist() == [True, False, False]
    assert v.valid_obs[1].tolist() == [True, True, False, True] and not v.valid_obs[2].any()
    assert v.reason[2] == "link 2 lost; model"


def test_join_rtof_keeps_the_three_good_ranges():
    """In join at low noise one link (RX2 <-> TX1, comparator SNR) fails at ~130 steps: only d21 is invalid there,
    and the tracker updates with the other three ranges (partial steps), never predict-only."""
    r = run_study(StudyConfig(scenario="join", method="rtof", start=0.0), 0, cache=CACHE)
    partial = ~r.valid
    assert partial.sum() > 100
    assert (~r.valid_obs[partial, 2]).mean() > 0.9 and (r.valid_obs[partial].sum(axis=1) == 3).mean() > 0.8
    s = r.summary()
    assert s["updated_steps"] == r.n_steps and s["partial_steps"] == int(partial.sum())
    assert np.array_equal(np.isfinite(r.z), r.valid_obs) and np.array_equal(r.used, r.valid_obs)
    # the snapshot bound of a partial step comes from its valid observations: three ranges do not determine the
    # four TX coordinates (TX1 seen by one range): singular, NaN; the fusion with AoA2 does determine them
    assert np.all(np.isnan(r.sqrt_crlb_y[partial])) and np.all(np.isfinite(r.sqrt_crlb_y[~partial]))
    fused = run_study(StudyConfig(scenario="join", method="rtof+aoa2", start=0.0), 0, cache=CACHE)
    assert np.isfinite(fused.sqrt_crlb_y[~fused.valid]).mean() > 0.8


def test_aoa_sample_is_nan_only_at_the_invalid_observations(rng):
    """Procedures report validity per observation, and sample() leaves the valid observations finite."""
    import scenarios
    from measurement.link import link_geometry
    from measurement.presets import vehicle_preset
    scn = scenarios.get("join")
    link = link_geometry(scn.t, scn.tx, scn.relative_heading, scn.L, scn.ego_step_distance, scn.target_step_distance)
    for name in ("rtof", "aoa2"):
        proc = get_procedure(name)
        v = proc.validity(link, vehicle_preset("low"))
        assert v.valid_obs.shape == (scn.n_steps, 4) and np.array_equal(v.valid, v.valid_obs.all(axis=1))
        draws = proc.sample(link, vehicle_preset("low"), rng, 2)
        assert np.array_equal(np.isfinite(draws).all(axis=1), v.valid_obs)


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_join_from_t0_runs_to_the_end(kind):
    """``--start 0`` on join: runs to the end without divergence (EKF and UKF)."""
    r = run_study(StudyConfig(scenario="join", method="rtof", filter=kind, start=0.0), 0, cache=CACHE)
    assert not r.diverged and np.all(np.isfinite(r.x_est[-1]))
    assert abs(r.error_x[-1]) < 5 * r.sigma_x[-1] and abs(r.error_y[-1]) < 5 * r.sigma_y[-1]


def _platoon(kind="ekf", **kw):
    return run_study(StudyConfig(method="rtof", filter=kind, duration=3.0, **kw), 3, cache=CACHE)


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_a_long_gap_reinitiates_the_track(kind):
    """A 1.5 s predict-only gap (every observation dropped) makes the prior useless: the track is re-initiated
    from the position fix at the first measured step after it (the prior's position variance is > κ = 100 times
    the fix's), the run does not diverge and ends within 5 σ; a short gap (a few steps) does not re-initiate."""
    base = _platoon(kind)
    z = base.z.copy()
    z[100:400] = np.nan
    obs = observation_function("rtof", 1.6, 1.6, base.process.dt)
    R = base.R                                  # the filter's R, c_K σ_w²
    x0 = base.x_est[0]
    fc = FilterConfig(kind=kind)
    init = FixInitiator(obs, divergence_sigma=10 * np.asarray(base.config.initial_sigma))
    with_init = run_filter(obs, base.process, fc, x0, base.P0, z, R, initiator=init)
    assert with_init.reinitialised[400] and not with_init.diverged
    err = with_init.x[-1, :2] - base.x_true[-1, :2]
    assert np.all(np.abs(err) < 5 * np.sqrt(np.diagonal(with_init.P[-1])[:2]))
    assert with_init.n_reinitialised <= 2                 # the start (P0 wider than the fix) and after the gap
    short = base.z.copy()
    short[100:103] = np.nan
    fr = run_filter(obs, base.process, fc, x0, base.P0, short, R, initiator=init)
    assert not fr.reinitialised[1:].any()


def test_a_persistent_bias_is_detected_and_reinitialised():
    """+3 m on every range from 1 s on: the gate rejects the updates, 20 in a row declare divergence, and the
    track is re-initialised from the (biased) fix at the next step. (A common range bias does not fit the rigid
    target, TX2 = TX1 + D (cos ψ, sin ψ), so the filter keeps rejecting and re-initialising: a real divergence,
    reported, never hidden.) Without the bias the same run neither diverges nor re-initialises after the start."""
    base = _platoon()
    z = base.z.copy()
    z[200:] += 3.0
    obs = observation_function("rtof", 1.6, 1.6, base.process.dt)
    init = FixInitiator(obs, divergence_sigma=10 * np.asarray(base.config.initial_sigma))
    fr = run_filter(obs, base.process, FilterConfig(), base.x_est[0], base.P0, z, base.R, initiator=init)
    assert fr.diverged and 200 <= fr.divergence_step <= 240 and "gate" in fr.divergence_reason
    k = int(np.flatnonzero(fr.reinitialised[200:])[0]) + 200
    assert k == fr.divergence_step + 1 and np.all(np.isfinite(fr.x))
    clean = run_filter(obs, base.process, FilterConfig(), base.x_est[0], base.P0, base.z, base.R,
                       initiator=init)
    assert not clean.diverged and not clean.reinitialised[1:].any()


def test_gated_outliers_are_not_a_divergence():
    """5 % of the observations replaced by 20 σ_w outliers: counted and gated, never reported as divergence (the
    test over attempted updates called every such run diverged)."""
    r = _platoon(outliers=0.05)
    s = r.summary()
    assert s["injected_outliers"] > 0.04 * r.z.size and s["gated"] >= 0.9 * (r.outlier.any(axis=1)).sum()
    assert not r.diverged and s["reinitialised"] <= 1


def test_divergence_monitor_false_alarm_rate():
    """Rule 1 on χ² NIS of a consistent filter: false alarms at about ``probability`` per window; gated runs fire
    after exactly ``gated_run`` gated updates."""
    rng = np.random.default_rng(7)
    mon = DivergenceMonitor(2, window=20, probability=0.05, gated_run=5)
    draws = rng.chisquare(4, (20000, 2))
    fired = np.zeros(2)
    for v in draws:                                 # two runs at once, then the first run on its own
        hit = mon.accepted(slice(None), v, 4)
        fired += 0 if hit is None else hit
    windows = 20000 - 19
    band = 5 * np.sqrt(0.05 * 0.95 / (windows / 20))
    assert np.all(np.abs(fired / windows - 0.05) < band)
    one = DivergenceMonitor(2, window=20, probability=0.05, gated_run=5)
    alone = sum(one.accepted(np.array([0]), v[:1], 4) is not None for v in draws)
    assert alone == fired[0]                        # a run's test does not depend on the others
    mon.reset(slice(None))
    assert [bool(mon.gated(np.array([1]))[0]) for _ in range(5)] == [False] * 4 + [True]


def test_faults_use_their_own_draws():
    """Dropouts / outliers come from their own child: the other draws (truth, measurement) do not change, and a
    smaller rate's dropouts are a subset of a larger one's."""
    a = _platoon(dropout=0.1)
    b = _platoon(dropout=0.5)
    c = _platoon()
    keep = ~a.dropped
    assert np.array_equal(np.nan_to_num(a.z[keep]), np.nan_to_num(c.z[keep]))
    assert np.all(b.dropped[a.dropped]) and abs(b.dropped.mean() - 0.5) < 0.02
    z = np.zeros((1000, 3))
    f = inject_faults(z, z, np.ones((1000, 3)), np.zeros(3, bool), np.random.default_rng(1), 0.0, 0.2, 20.0)
    assert np.allclose(np.abs(f.z[f.outlier]), 20.0) and abs(f.outlier.mean() - 0.2) < 0.03


def test_r_correction_makes_the_measurement_nis_unbiased():
    """E[e²/(c_K σ̂²)] = 1 with σ̂² the ddof = 1 variance of K Gaussian draws, independent of e; without c_K it is
    (K − 1)/(K − 3). Monte Carlo over 2e5 draws (tolerance 5 standard errors)."""
    rng = np.random.default_rng(3)
    K, N = 10, 200_000
    s2 = rng.standard_normal((N, K)).var(axis=1, ddof=1)
    e2 = rng.standard_normal(N) ** 2
    ratio = e2 / s2
    se = ratio.std() / np.sqrt(N)
    assert abs(ratio.mean() - (K - 1) / (K - 3)) < 5 * se
    assert abs((ratio / r_correction_factor(K)).mean() - 1.0) < 5 * se / r_correction_factor(K)
    with pytest.raises(ValueError, match="trials"):
        StudyConfig(trials=3)


def test_iterated_fix_update_is_the_kalman_update_for_a_linear_map():
    """For P(x) linear, one Gauss-Newton step is the Kalman update (closed form)."""
    rng = np.random.default_rng(0)
    H = rng.standard_normal((2, 4))
    x, P = rng.standard_normal(4), np.diag([1.0, 2.0, 3.0, 4.0])
    C = np.diag([0.1, 0.2])
    zf = rng.standard_normal(2)
    xn, Pn = iterated_fix_update(x, P, [(lambda X: (X @ H.T, np.broadcast_to(H, (1, 2, 4))), zf, C)])
    K = P @ H.T @ np.linalg.inv(H @ P @ H.T + C)
    assert np.allclose(xn, x + K @ (zf - H @ x)) and np.allclose(Pn, (np.eye(4) - K @ H) @ P)


def test_run_json_has_the_arrival_keys(tmp_path, capsys):
    out = tmp_path / "run.json"
    code = main(["run", "--duration", "1", "--dropout", "0.1", "--outliers", "0.05", "--no-rrd",
                 "--json", str(out)])
    assert code in (0, None)
    d = json.loads(out.read_text())
    for key in ("updated_steps", "partial_steps", "reinitialised", "injected_dropouts", "injected_outliers", "gated"):
        assert key in d
    assert d["injected_dropouts"] > 0 and d["injected_outliers"] > 0 and d["partial_steps"] > 0
    assert main(["run", "--dropout", "1.5", "--no-rrd"]) == 2
    assert "dropout" in capsys.readouterr().err


def test_chi2_gate_of_a_20_sigma_outlier():
    """The default outlier (20 σ_w) adds ≈ 400 to the NIS, far above the 0.9999 gate of any dof ≤ 6."""
    assert 400 > chi2.ppf(0.9999, 6) + 6


def test_default_matched_study_anis_is_unbiased():
    """The default study (K = 100) of 000's platoon with RToF, M = 30 matched runs of the full scenario: the ANIS
    is inside its 95 % interval (with R = σ̂² it was 4.09, outside [3.97, 4.03], the (K − 1)/(K − 3) bias)."""
    from tracking.metrics.consistency import anis
    cfg = StudyConfig(scenario="platoon", method="rtof", truth="matched")
    runs = [run_study(cfg, s, cache=CACHE) for s in np.random.SeedSequence(0).spawn(30)]
    a = anis(np.array([r.nis for r in runs]), np.array([r.nis_dof for r in runs]), 0.95)
    assert a.time_average_interval.contains(a.time_average), (a.time_average, a.time_average_interval.as_list())
