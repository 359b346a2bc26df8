"""Matched-truth consistency of the Gaussian-sum filter (``gsf``): where its component EKFs are consistent the bank
is too, and on AoA1 alone in ``join`` it is not (docs/TRACKERS.md has the measurements and the reasons)."""

from __future__ import annotations

import numpy as np
import pytest

from tracking import StudyConfig
from tracking.metrics.consistency import anees
from tracking.testing import consistency_check, matched_runs


@pytest.mark.study
def test_gsf_is_consistent_where_its_components_are():
    """RToF in ``platoon``, the set-up of docs/CONSISTENCY.md's EKF example: the family-wise check passes."""
    consistency_check(StudyConfig(method="rtof", filter="gsf", truth="matched", duration=1.0), runs=20)


@pytest.mark.study
@pytest.mark.xfail(strict=True, reason="measured: time-averaged ANEES 7.668 over [4.825, 7.301] (EKF 7.889, UKF "
                                       "7.452 on the same runs); at seed 20261217 the GSF gives 6.619, inside")
def test_join_aoa1_gsf_at_the_mc_default_seed():
    """The runs of ``vlp-track mc --scenario join --method aoa1 --filter gsf --truth matched --runs 30``: the bank
    removes a tenth of the EKF's excess, the rest is gathered along the late weakly observed direction that every
    component's linearisation at its own estimate sees (docs/TRACKERS.md)."""
    runs = matched_runs(StudyConfig(scenario="join", method="aoa1", filter="gsf", truth="matched"), runs=30, seed=0)
    a = anees(np.stack([r.nees for r in runs]), 6, 0.95)
    assert a.final_interval.lower <= a.time_average <= a.final_interval.upper, a.time_average
