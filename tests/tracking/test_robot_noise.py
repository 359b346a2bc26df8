"""The robot's two noise models: 002 eq. (5) with RSN windowed over T (``signal-dependent``, the default) and
001 Chapter 4's constant σ² per photodiode (``constant``); their selection and refusal in StudyConfig and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pytest

from measurement.presets import KOKDOGAN_ROOM
from measurement.rss import SimoReceiver, crlb_known_height_vertical, simo_crlb, simo_fim
from scenarios.registry import get
from tracking import cli
from tracking.errors import TrackingError
from tracking.methods.rss import ConstantNoise, RobotNoise, SimoObservation, robot_noise
from tracking.methods.rss_bounds import snapshot_bounds
from tracking.metrics.consistency import anees, anis, chi2_interval
from tracking.studies.config import StudyConfig
from tracking.studies.robot_run import run_robot_study
from tracking.studies.tracked_run import run_study

SIGMA2 = KOKDOGAN_ROOM.sigma2


def test_constant_noise_model():
    n = ConstantNoise()
    assert n.sigma2 == SIGMA2 and n.slope == 0.0 and n.constant_variance() == SIGMA2
    np.testing.assert_array_equal(n.variance(np.array([[0.0, 1e-6], [3e-6, 2e-7]])), np.full((2, 2), SIGMA2))
    c = n.components(np.zeros(3))
    np.testing.assert_array_equal(c["total"], np.full(3, SIGMA2))
    np.testing.assert_array_equal(c["signal"], 0.0)
    assert isinstance(robot_noise("signal-dependent"), RobotNoise)
    assert isinstance(robot_noise("constant"), ConstantNoise)
    for bad in (0.0, -1e-16, float("nan"), float("inf"), True):
        with pytest.raises(TrackingError, match="sigma2"):
            ConstantNoise(bad)
    with pytest.raises(TrackingError, match="signal-dependent, constant"):
        robot_noise("low")


@pytest.mark.parametrize("scenario", ["robot", "robot-3d"])
def test_constant_noise_run_bound_is_simo_crlb_with_001_sigma2(scenario):
    """With constant noise the run's snapshot √CRLB is that of 001 eq. (3.6)-(3.10) with 001's σ², no variance
    term: per axis √(J⁻¹)_ii, and Σ_i (J⁻¹)_ii is measurement.rss.simo_crlb (001 eq. 3.4)."""
    r = run_study(StudyConfig(scenario=scenario, method="rss", noise="constant", duration=0.5), 0)
    assert isinstance(r.noise_model, ConstantNoise)
    known = scenario == "robot"
    height = np.asarray(get(scenario).receiver, dtype=float)[: r.n_steps, 2]      # the run starts at t = 0
    L = np.stack([r.x_true[:, 0], r.x_true[:, 1], height if known else r.x_true[:, 2]], axis=1)
    off, nrm = r.pd_offsets, r.pd_normals
    room = KOKDOGAN_ROOM
    args = (r.led, off, nrm, room.lambertian_order, room.tx_power_w, room.pd_area_m2, SIGMA2, known, room.fov_rad)
    F = simo_fim(L, *args)
    C = np.linalg.inv(F)
    np.testing.assert_allclose(r.sqrt_crlb_x, np.sqrt(C[:, 0, 0]), rtol=1e-9)
    np.testing.assert_allclose(r.sqrt_crlb_y, np.sqrt(C[:, 1, 1]), rtol=1e-9)
    np.testing.assert_allclose(r.sqrt_crlb_variance_only, np.sqrt(np.diagonal(C, axis1=1, axis2=2)), rtol=1e-9)
    total = r.sqrt_crlb_x**2 + r.sqrt_crlb_y**2 + (r.sqrt_crlb_z**2 if not known else 0.0)
    np.testing.assert_allclose(total, simo_crlb(L, *args), rtol=1e-9)
    np.testing.assert_array_equal(r.R_true[np.isfinite(r.R_true)], SIGMA2)


def test_constant_noise_bound_matches_001_closed_form_3_17():
    """Vertical photodiodes at one known height, LED in every FOV: the snapshot bound with constant noise equals
    001 eq. (3.17) (closed form) with 001's σ²; with the signal-dependent model it is √(σ_002²/σ_001²) ≈ 1/24
    of it (the 582× variance ratio of the module docstring, up to RSN and its variance term)."""
    room = KOKDOGAN_ROOM
    ang = 2 * np.pi * np.arange(8) / 8
    off = np.stack([0.05 * np.cos(ang), 0.05 * np.sin(ang), np.zeros(8)], axis=1)
    nrm = np.tile([0.0, 0.0, 1.0], (8, 1))
    led = np.array([0.0, 0.0, 3.0])
    rec = SimoReceiver(led, off, nrm, room.lambertian_order, room.tx_power_w, room.pd_area_m2, room.fov_rad)
    obs = SimoObservation(rec, ConstantNoise(), True, 0.5)
    pts = np.array([[0.3, -0.2, 0.5], [1.0, 1.0, 0.5], [-1.5, 0.4, 0.5]])
    sb = snapshot_bounds(obs, pts)
    np.testing.assert_array_equal(sb.fim_variance_term, 0.0)
    closed = [crlb_known_height_vertical(p, led, off, room.lambertian_order, room.tx_power_w, room.pd_area_m2,
                                         SIGMA2) for p in pts]
    np.testing.assert_allclose(np.trace(sb.crlb, axis1=1, axis2=2), closed, rtol=1e-9)
    sd = snapshot_bounds(SimoObservation(rec, RobotNoise(), True, 0.5), pts)
    ratio = np.sqrt(np.trace(sd.crlb, axis1=1, axis2=2) / np.trace(sb.crlb, axis1=1, axis2=2))
    v = RobotNoise().variance(rec.h(pts))
    np.testing.assert_allclose(ratio, np.sqrt(np.mean(v, axis=1) / SIGMA2), rtol=2e-3)
    assert np.all((ratio > 1 / 25) & (ratio < 1 / 23))


def test_signal_dependent_is_the_default_and_unchanged():
    cfg = StudyConfig(scenario="robot", method="rss", duration=0.2)
    assert cfg.noise == "signal-dependent"
    a = run_study(cfg, 3)
    b = run_robot_study(cfg, 3, noise=RobotNoise(window_s=0.005))
    assert isinstance(a.noise_model, RobotNoise)
    for name in ("x_est", "P_est", "nees", "nis", "sqrt_crlb_x", "sqrt_crlb_y", "z", "R"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_matched_constant_noise_study_is_consistent(rng):
    """M = 16 matched runs of 0.5 s with constant noise: ANEES (single-step χ² interval, conservative for the time
    average) and ANIS (exact) inside their two-sided 95 % intervals."""
    cfg = StudyConfig(scenario="robot", method="rss", noise="constant", truth="matched", duration=0.5)
    runs = [run_robot_study(cfg, seed=s) for s in rng.bit_generator.seed_seq.spawn(16)]
    assert not any(r.diverged for r in runs)
    M, nx = len(runs), runs[0].x_true.shape[1]
    ne = anees(np.stack([r.nees for r in runs]), nx, 0.95)
    ni = anis(np.stack([r.nis for r in runs]), np.stack([r.nis_dof for r in runs]), 0.95)
    assert chi2_interval(M * nx, M, 0.95).contains(ne.time_average), ne.time_average
    assert ni.time_average_interval.contains(ni.time_average), (ni.time_average, ni.time_average_interval)


def test_study_config_refuses_the_other_platforms_noise():
    assert StudyConfig().noise == "low"
    with pytest.raises(TrackingError, match="signal-dependent, constant.*got 'low'"):
        StudyConfig(scenario="robot", method="rss", noise="low")
    with pytest.raises(TrackingError, match="low, high.*got 'constant'"):
        StudyConfig(method="rtof", noise="constant")


@pytest.mark.parametrize("argv,needle", [
    (["run", "--no-rrd", "--scenario", "robot", "--noise", "low"],
     "signal-dependent, constant for the robot scenario robot; got 'low'"),
    (["run", "--no-rrd", "--noise", "constant"], "low, high for the vehicle scenario platoon; got 'constant'"),
    (["mc", "--no-progress", "--scenario", "robot", "--method", "rss", "--filter", "ekf", "--runs", "1",
      "--noise", "high"], "signal-dependent, constant for the robot scenario robot; got 'high'"),
    (["mc", "--no-progress", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "1",
      "--noise", "signal-dependent"], "low, high for the vehicle scenario platoon; got 'signal-dependent'"),
])
def test_cli_refuses_a_noise_of_the_other_platform(argv, needle, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1


def test_cli_robot_constant_noise_json(tmp_path, capsys):
    path = tmp_path / "r.json"
    assert cli.main(["run", "--no-rrd", "--scenario", "robot", "--noise", "constant", "--duration", "0.2",
                     "--json", str(path)]) == 0
    doc = json.loads(path.read_text())
    assert doc["noise"] == "constant"
    assert "noise=constant" in capsys.readouterr().out
