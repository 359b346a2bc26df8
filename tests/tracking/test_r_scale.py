"""``StudyConfig.r_scale`` / ``--r-scale``: the filter's R is r_scale × σ_w², the bounds keep σ_w²."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tracking import StudyConfig, run_study
from tracking.cli import main
from tracking.errors import TrackingError


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "2", True, None])
def test_bad_r_scale_is_refused(bad):
    with pytest.raises(TrackingError, match="r_scale must be a finite number > 0"):
        StudyConfig(r_scale=bad)


@pytest.mark.parametrize("method,scenario", [("rtof", "platoon"), ("rss", "robot")])
def test_r_scale_scales_the_filter_not_the_bound(method, scenario):
    cfg = StudyConfig(scenario=scenario, method=method, duration=0.25)
    one, four = run_study(cfg, seed=4), run_study(cfg.with_(r_scale=4.0), seed=4)
    np.testing.assert_array_equal(one.z, four.z)                                # same measurements
    np.testing.assert_array_equal(one.sqrt_crlb_x, four.sqrt_crlb_x)            # the bound is the measurement's
    np.testing.assert_array_equal(one.sqrt_pcrlb_x, four.sqrt_pcrlb_x)
    ok = np.isfinite(one.residual_var) & np.isfinite(four.residual_var)
    assert np.all(four.residual_var[ok] > one.residual_var[ok])                 # S = H P Hᵀ + 4 σ²
    assert np.nanmean(four.sigma_x) > np.nanmean(one.sigma_x)                   # a less confident filter


@pytest.mark.parametrize("command", [["run", "--no-rrd"], ["mc", "--scenario", "platoon", "--method", "rtof",
                                                          "--filter", "ekf", "--runs", "2", "--no-progress"]])
def test_cli_refuses_bad_r_scale(command, capsys):
    assert main([*command, "--r-scale", "0"]) == 2
    err = capsys.readouterr().err
    assert "--r-scale" in err and len(err.strip().splitlines()) == 1
