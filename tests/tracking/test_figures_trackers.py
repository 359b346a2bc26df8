"""The trackers' figure (``trackers-lane-change``): every registered filter on the same runs, the arrays drawn are the
runs' own, the IMM's mode probabilities below, and a filter registered later appears without an edit. Kept to one
or two runs of the 201-step lane change (the catalogue's quick run draws the registered figure once more)."""

from __future__ import annotations

import numpy as np
import pytest

from tracking.errors import TrackingError
from tracking.filters.registry import filter_names, get_filter, register_filter, unregister_filter
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.views.figures.catalogue import FIGURES
from tracking.views.figures.rendering import CM, png_bytes
from tracking.views.figures.trackers import TRIALS, tracker_comparison_figure


def test_panels_are_the_runs_own_numbers():
    res = tracker_comparison_figure(filters=("ekf", "imm"), quick=True, runs=2, seed=4)
    assert res.name == "trackers-lane-change" and "trackers-lane-change" in FIGURES
    n = res.data["t"].size
    assert res.data["error_ekf"].shape == (2, n, 2) and res.data["sigma_imm"].shape == (2, n, 2)
    assert "mode_probability_ekf" not in res.data
    mu = res.data["mode_probability_imm"]
    assert mu.shape == (2, n, 3)
    np.testing.assert_allclose(mu.sum(axis=2), 1.0, atol=1e-9)
    # run 1 of the IMM is run_study on child 1 of the root seed (the same runs for every tracker)
    child = np.random.SeedSequence(4).spawn(2)[1]
    r = run_study(StudyConfig(scenario="lane-change", method="aoa2", truth="scenario", filter="imm",
                              trials=TRIALS[True]), seed=child)
    np.testing.assert_array_equal(res.data["error_imm"][1], r.error)
    np.testing.assert_array_equal(mu[1], r.mode_probability)
    # two panels per tracker, then one of mode probabilities; the RMSE line is √(mean over runs of e²) in cm
    axes = res.figure.axes
    assert len(axes) == 2 * 2 + 1 and axes[-1].get_ylabel() == "mode probability"
    rmse = [ln for ln in axes[3].get_lines() if ln.get_label() == "RMSE"][0]
    np.testing.assert_allclose(rmse.get_ydata(), CM * np.sqrt(np.mean(res.data["error_imm"][:, :, 1] ** 2, axis=0)))
    assert [ln.get_label() for ln in axes[-1].get_lines()] == ["quiet", "moderate", "manoeuvre"]
    assert "EKF RMSE" in res.caption and "IMM spends on average" in res.caption
    assert len(png_bytes(res.figure)) > 30_000


def test_default_is_every_registered_filter():
    register_filter("ekf-twin", get_filter("ekf"))
    try:
        res = tracker_comparison_figure(quick=True, runs=1)
    finally:
        unregister_filter("ekf-twin")
    names = [ax.get_title().split(":")[0] for ax in res.figure.axes[::2]]
    assert names[:-1] == [n.upper() for n in (*filter_names(), "ekf-twin")]
    np.testing.assert_array_equal(res.data["error_ekf-twin"], res.data["error_ekf"])


@pytest.mark.parametrize("kw", [dict(filters=("nope",)), dict(filters=()), dict(runs=0)])
def test_bad_input(kw):
    with pytest.raises(TrackingError):
        tracker_comparison_figure(quick=True, **kw)
