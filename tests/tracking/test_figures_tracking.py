"""Tracking figures: RMSE vs √PCRLB vs √CRLB and NEES with χ² bounds, tested on synthetic arrays whose answer is
known (an efficient estimator, a consistent and an over-confident filter), plus the Monte Carlo driver."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from matplotlib.image import imread
from scipy.stats import chi2

from tracking.errors import TrackingError
from tracking.metrics.consistency import chi2_interval
from tracking.views.figures.rendering import png_bytes
from tracking.views.figures.tracking import (
    matched_runs,
    method_tracking_figure,
    nees_statistics,
    rmse_statistics,
    tracking_figure,
)


def _binomial_tol(p: float, n: int) -> float:
    return 4.0 * math.sqrt(p * (1 - p) / n)


@pytest.fixture
def efficient(rng):
    """Errors of an efficient estimator: e ~ N(0, PCRLB) per step and axis, M = 40 runs, n = 400 steps."""
    M, n = 40, 400
    t = np.arange(n) / 200.0
    sigma = np.stack([0.01 + 0.02 * t, 0.05 * np.exp(-t)], axis=1)
    errors = sigma[None] * rng.standard_normal((M, n, 2))
    return t, errors, sigma, 10 * sigma


def test_rmse_statistics_equal_direct_computation(efficient):
    t, errors, sigma, crlb = efficient
    s = rmse_statistics(errors, sigma, crlb, confidence=0.95)
    np.testing.assert_allclose(s["rmse"], np.sqrt(np.mean(errors**2, axis=0)), rtol=1e-12)
    lo, hi = np.sqrt(chi2.ppf([0.025, 0.975], 40) / 40)
    np.testing.assert_allclose(s["band_lo"], lo * sigma, rtol=1e-12)
    np.testing.assert_allclose(s["band_hi"], hi * sigma, rtol=1e-12)
    np.testing.assert_allclose(s["crlb_ratio"], np.mean(s["rmse"] / crlb, axis=0), rtol=1e-12)


def test_efficient_estimator_stays_in_the_band(efficient):
    t, errors, sigma, crlb = efficient
    s = rmse_statistics(errors, sigma, crlb, confidence=0.95)
    n = t.size
    inside = np.mean((s["rmse"] >= s["band_lo"]) & (s["rmse"] <= s["band_hi"]), axis=0)
    assert np.all(np.abs(inside - 0.95) < _binomial_tol(0.95, n)), inside   # steps are independent here
    # time-averaged normalised RMSE: mean of M·n χ²(1)/(M n): ≈ 1 with sd √(2/(M n))
    assert np.all(np.abs(s["ratio"] - 1.0) < 4 * math.sqrt(2 / errors[..., 0].size))


def test_inefficient_estimator_leaves_the_band(efficient):
    t, errors, sigma, crlb = efficient
    s = rmse_statistics(1.5 * errors, sigma, crlb)
    assert np.all(s["ratio"] > s["ratio_hi"])
    assert np.mean(s["rmse"] > s["band_hi"]) > 0.9


def test_nees_interval_and_consistency(rng):
    M, n, dof = 30, 500, 6
    nees = chi2.rvs(dof, size=(M, n), random_state=rng)
    s = nees_statistics(nees, dof, confidence=0.95)
    ref = chi2_interval(M * dof, M, 0.95)
    np.testing.assert_allclose(s["lo"], ref.lower, rtol=1e-12)
    np.testing.assert_allclose(s["hi"], ref.upper, rtol=1e-12)
    np.testing.assert_allclose(s["anees"], nees.mean(axis=0), rtol=1e-12)
    assert abs(s["inside"] - 0.95) < _binomial_tol(0.95, n)
    # an over-confident filter (covariance 2× too small doubles the NEES) fails almost everywhere
    bad = nees_statistics(2.0 * nees, dof, 0.95)
    assert bad["inside"] < 0.01 and bad["mean"] == pytest.approx(2 * s["mean"])


def test_nees_counts_only_finite_runs(rng):
    nees = chi2.rvs(4, size=(10, 3), random_state=rng)
    nees[:4, 1] = np.nan
    nees[:, 2] = np.nan
    s = nees_statistics(nees, 4)
    assert s["count"].tolist() == [10, 6, 0]
    assert s["lo"][1] == pytest.approx(chi2.ppf(0.025, 24) / 6)
    assert np.isnan(s["anees"][2]) and np.isnan(s["hi"][2])


@pytest.mark.parametrize("bad", [
    dict(errors=np.zeros(5)),                                    # not (M, n)
    dict(sqrt_pcrlb=np.ones(7)),                                 # wrong length
    dict(sqrt_crlb=-np.ones(10)),                                # negative bound
])
def test_rmse_statistics_rejects_bad_input(bad):
    args = dict(errors=np.zeros((3, 10)), sqrt_pcrlb=np.ones(10), sqrt_crlb=np.ones(10))
    args.update(bad)
    with pytest.raises(TrackingError):
        rmse_statistics(**args)


@pytest.mark.parametrize("dof, conf", [(0, 0.95), (2.5, 0.95), (3, 1.0)])
def test_nees_statistics_rejects_bad_input(dof, conf):
    with pytest.raises(TrackingError):
        nees_statistics(np.ones((2, 3)), dof, conf)


def test_tracking_figure_panels_and_png(efficient, rng):
    t, errors, sigma, crlb = efficient
    nees = chi2.rvs(6, size=(errors.shape[0], t.size), random_state=rng)
    fig, stats = tracking_figure(t, errors, sigma, crlb, nees, 6, title="synthetic")
    axes = fig.axes
    assert len(axes) == 3
    assert "[cm]" in axes[0].get_ylabel() and "[cm]" in axes[1].get_ylabel() and "[-]" in axes[2].get_ylabel()
    assert axes[2].get_xlabel() == "time [s]"
    for ax in axes:
        assert ax.get_legend() is not None
    # the RMSE line drawn is the statistic, in cm
    rmse_line = [ln for ln in axes[0].get_lines() if ln.get_label().startswith("RMSE")][0]
    np.testing.assert_allclose(rmse_line.get_ydata(), 100 * stats["rmse"]["rmse"][:, 0])
    png = png_bytes(fig)
    img = imread(io.BytesIO(png))
    assert len(png) > 30_000 and float(np.std(img[..., :3])) > 0.05
    with pytest.raises(TrackingError):
        tracking_figure(t[:-1], errors, sigma, crlb, nees, 6)


def test_matched_runs_are_reproducible_and_equal_single_runs():
    from tracking.studies.config import StudyConfig
    from tracking.studies.tracked_run import run_study

    cfg = StudyConfig(scenario="platoon", method="rtof", truth="matched", trials=10, duration=0.1)
    a = matched_runs(cfg, runs=3, seed=5)
    b = matched_runs(cfg, runs=3, seed=5)
    c = matched_runs(cfg, runs=3, seed=6)
    n = a.t.size
    assert a.errors.shape == (3, n, 2) and a.nees.shape == (3, n) and a.sqrt_pcrlb.shape == (n, 2)
    np.testing.assert_array_equal(a.errors, b.errors)
    assert not np.allclose(a.errors, c.errors)
    child = np.random.SeedSequence(5).spawn(3)[2]
    r = run_study(cfg, seed=child)
    np.testing.assert_array_equal(a.errors[2, :, 0], r.error_x)
    np.testing.assert_array_equal(a.nees[2], r.nees)
    with pytest.raises(TrackingError):
        matched_runs(cfg, runs=1)


def test_method_tracking_figure_quick():
    res = method_tracking_figure("lane-change", "rtof", quick=True)
    assert res.name == "tracking-lane-change-rtof"
    assert "Not in the seeds" in res.caption and "Computed" in res.caption
    assert res.data["errors"].shape[0] == 6 and res.data["rmse"].shape == (res.data["t"].size, 2)
    assert len(png_bytes(res.figure)) > 30_000
