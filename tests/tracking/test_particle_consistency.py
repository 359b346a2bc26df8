"""The particle filter ``pf`` on matched studies: consistent where the Kalman filters are (RToF in ``platoon``), and
what it gives for AoA1 alone (docs/TRACKERS.md). Measured with ``vlp-track mc ... --filter pf --truth matched
--runs 30`` (seed 0, 500 particles, the default), time-averaged ANEES against [4.82, 7.30]:

==========================  =====  =====  ======
study                        EKF    UKF    pf
==========================  =====  =====  ======
``platoon`` / RToF           5.85    —     5.85
``join`` / AoA1              7.89   7.45  11.13
``platoon`` / AoA1          14.3    9.2   45.5
==========================  =====  =====  ======

For AoA1 the particle filter's errors are at the PCRLB (RMSE / √PCRLB 0.96 / 1.01 in ``join``, 1.04 / 0.90 in
``platoon``) and its covariance is too small: the filter's state is a Gaussian whose update moments are computed
exactly from the particles, and re-projecting onto a Gaussian at every step counts the curvature of the
likelihood's ridge along the (weakly) unobservable direction again at each step. The number of particles does not
matter (steps 200-400 of four ``join`` runs: NEES 14.37 at N = 250, 14.46 at N = 2000).
"""

from __future__ import annotations

import numpy as np
import pytest

from tracking import StudyConfig, run_study
from tracking.metrics.consistency import anees
from tracking.testing import matched_runs


def time_averaged_anees(config, runs, seed=0):
    out = matched_runs(config, runs=runs, seed=seed)
    a = anees(np.stack([r.nees for r in out]), 6, 0.95)
    return a, out


def test_run_is_reproducible_from_its_seed():
    """The filter's generator is the run's filter child (:func:`tracking.studies.common.filter_seed`): the same run
    seed gives the same numbers, another one different numbers."""
    config = StudyConfig(scenario="join", method="aoa1", filter="pf", truth="matched", duration=0.1, particles=100)
    a, b = run_study(config, seed=3), run_study(config, seed=3)
    np.testing.assert_array_equal(a.x_est, b.x_est)
    assert not np.array_equal(a.x_est, run_study(config, seed=4).x_est)


@pytest.mark.slow
def test_rtof_platoon_pf_consistent_and_efficient():
    """RToF in ``platoon``, M = 10 (the M = 30 study: ANEES 5.85, RMSE / √PCRLB 0.93 / 1.03)."""
    config = StudyConfig(scenario="platoon", method="rtof", filter="pf", truth="matched", duration=2.0)
    a, out = time_averaged_anees(config, runs=10)
    lo, hi = a.final_interval.lower, a.final_interval.upper
    assert lo <= a.time_average <= hi, f"ANEES {a.time_average:.3f} outside [{lo:.3f}, {hi:.3f}]"
    for axis in (0, 1):
        e2 = np.nanmean(np.stack([r.x_est[:, axis] - r.x_true[:, axis] for r in out]) ** 2)
        b2 = np.nanmean(np.stack([r.pcrlb[:, axis, axis] for r in out]))
        assert np.sqrt(e2 / b2) <= 1.1


@pytest.mark.study
@pytest.mark.parametrize("scenario,measured", [("join", 11.13), ("platoon", 45.5)])
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="measured at seed 0, M = 30, 500 particles: ANEES 11.13 (join; 10.12 at seed 1) and 45.5 "
                          "(platoon) against [4.82, 7.30]; the Gaussian re-projection (module docstring)")
def test_aoa1_alone_pf_consistent(scenario, measured):
    config = StudyConfig(scenario=scenario, method="aoa1", filter="pf", truth="matched")
    a, _ = time_averaged_anees(config, runs=30)
    lo, hi = a.final_interval.lower, a.final_interval.upper
    assert lo <= a.time_average <= hi, f"ANEES {a.time_average:.3f} outside [{lo:.3f}, {hi:.3f}] (measured {measured})"


@pytest.mark.slow
@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="AoA1 alone in the centred platoon: ANEES 45.5 at M = 30 (module docstring); far outside "
                          "the M = 5 interval as well")
def test_aoa1_platoon_pf_short():
    """AoA1 alone in ``platoon`` over its first 3 s, M = 5 (minutes at most)."""
    config = StudyConfig(scenario="platoon", method="aoa1", filter="pf", truth="matched", duration=3.0)
    a, _ = time_averaged_anees(config, runs=5)
    lo, hi = a.final_interval.lower, a.final_interval.upper
    assert lo <= a.time_average <= hi, f"ANEES {a.time_average:.3f} outside [{lo:.3f}, {hi:.3f}]"
