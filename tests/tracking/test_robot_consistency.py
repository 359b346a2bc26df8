"""pytest consistency checks of the robot's SIMO RSS tracker (issue 5): NEES / NIS against χ² bounds, RMSE against
√PCRLB, matched and scenario studies, EKF and UKF, known height (2-D) and unknown height (3-D).

Intervals (tracking.metrics.consistency, M runs, two-sided 95 %):

* ANEES averaged over steps and runs: the single-step interval χ²(M n_x)/M, conservative for the time average
  (errors are correlated in time: the time average is less dispersed than one step); the last step: exact.
* ANIS averaged over steps and runs: exact, χ²(Σ dof)/count (innovations of a consistent filter are white).
* RMSE/√PCRLB (e²/PCRLB averaged over steps and runs): √(χ²(M)/M) at 99 %; every single step must stay above
  the Bonferroni bound √(χ²_{α/n}(M)/M) with the family-wise α = 1e-3 over the n steps (an efficient estimator's
  M-run mean square at one step is PCRLB·χ²(M)/M; the union bound holds for correlated steps). "Never below
  beyond sampling error" is a claim about every step of every axis of every configuration (12 checks in the
  default run), so the per-check false-alarm rate is kept at 0.1 %; at α = 1 % the x axis of ``robot-3d`` dips
  to 0.589 against 0.594 at one step with the fixture's seed (P/PCRLB = 1.0000 there: a sampling low).

Default run: 1 s windows (201 steps), M = 40 runs. The full study (whole scenarios, M = 30, every robot scenario,
both filters, matched and scenario truth) is marked ``slow``.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from tracking.metrics.consistency import anees, anis, chi2_interval, efficiency
from tracking.studies.batch import run_studies_batched
from tracking.studies.config import StudyConfig

CONFIDENCE = 0.95
FAMILY_ALPHA = 1e-3


def monte_carlo(rng, M, **kw):
    """M runs with seeds spawned from the fixture's SeedSequence (as the Monte Carlo runner spawns them), on the
    batched filter path that ``vlp-track mc`` uses by default (equal to ``run_robot_study`` per run to rounding:
    ``tests/tracking/test_batched.py``)."""
    cfg = StudyConfig(method="rss", **kw)
    return run_studies_batched(cfg, rng.bit_generator.seed_seq.spawn(M))


def raw_noise_z(runs) -> float:
    """z-score of the mean square of the drawn measurement noise itself, Σ (z − f)² / σ² ~ χ²(count): the part of
    the ANIS no filter can change (printed with a failing ANIS to tell a rare draw from a filter error)."""
    r2 = np.concatenate([((r.z - r.received_power) ** 2 / r.R_true)[np.isfinite(r.R)] for r in runs])
    return float((r2.mean() - 1.0) / np.sqrt(2.0 / r2.size))


def stats(runs):
    nx = runs[0].x_true.shape[1]
    ne = anees(np.stack([r.nees for r in runs]), nx, CONFIDENCE)
    ni = anis(np.stack([r.nis for r in runs]), np.stack([r.nis_dof for r in runs]), CONFIDENCE)
    return nx, ne, ni


def check_matched(runs):
    M = len(runs)
    nx, ne, ni = stats(runs)
    assert not any(r.diverged for r in runs), [r.divergence_reason for r in runs if r.diverged]
    iv = chi2_interval(M * nx, M, CONFIDENCE)
    assert iv.contains(ne.time_average), ("ANEES", ne.time_average, iv.as_list())
    assert ne.final_interval.contains(ne.final), ("final ANEES", ne.final, ne.final_interval.as_list())
    assert ni.time_average_interval.contains(ni.time_average), ("ANIS", ni.time_average,
                                                                ni.time_average_interval.as_list(),
                                                                "raw-noise z", raw_noise_z(runs))
    n = runs[0].n_steps
    lo_step = np.sqrt(chi2.ppf(FAMILY_ALPHA / n, M) / M)
    dim = nx // 2
    for ax in range(dim):
        err = np.stack([r.x_est[:, ax] - r.x_true[:, ax] for r in runs])
        bound = np.stack([r.pcrlb[:, ax, ax] for r in runs])
        ef = efficiency(err, bound, confidence=0.99)
        assert ef.lower <= ef.ratio <= ef.upper, ("RMSE/sqrt(PCRLB)", ax, ef.ratio, ef.lower, ef.upper)
        assert np.nanmin(ef.ratio_per_step) >= lo_step, ("RMSE below sqrt(PCRLB)", ax,
                                                         float(np.nanmin(ef.ratio_per_step)), lo_step)
    return ne, ni


@pytest.mark.parametrize("filt", ["ekf", "ukf"])
@pytest.mark.parametrize("scenario", ["robot", "robot-3d"])            # known height (2-D) and 3-D
def test_matched_study_is_consistent_and_efficient(rng, scenario, filt):
    runs = monte_carlo(rng, 40, scenario=scenario, filter=filt, truth="matched", duration=1.0)
    assert runs[0].x_true.shape[1] == (4 if scenario == "robot" else 6)
    check_matched(runs)


@pytest.mark.parametrize("filt", ["ekf", "ukf"])
def test_scenario_study_on_robot_is_not_over_confident(rng, filt):
    """Truth = the diagonal's analytic path (raised-cosine start), Q by the documented rule (q_h = 0.62 m²/s³):
    ANEES must not exceed its upper bound. (It is below the lower one: the white-noise Q covers the ramp's
    deterministic 0.79 m/s² with room to spare, so the filter is conservative — reported, not tuned.)"""
    runs = monte_carlo(rng, 40, scenario="robot", filter=filt, truth="scenario", duration=1.0)
    M = len(runs)
    nx, ne, ni = stats(runs)
    iv = chi2_interval(M * nx, M, CONFIDENCE)
    assert not any(r.diverged for r in runs)
    assert ne.time_average <= iv.upper and ne.final <= ne.final_interval.upper
    assert ni.time_average <= ni.time_average_interval.upper


@pytest.mark.slow
@pytest.mark.parametrize("filt", ["ekf", "ukf"])
@pytest.mark.parametrize("scenario", ["robot", "robot-loop", "robot-3d"])
def test_full_matched_study(rng, scenario, filt):
    """Whole scenarios (12-20 s, 2401-4001 steps), M = 30."""
    check_matched(monte_carlo(rng, 30, scenario=scenario, filter=filt, truth="matched"))


@pytest.mark.slow
@pytest.mark.parametrize("filt", ["ekf", "ukf"])
@pytest.mark.parametrize("scenario", ["robot", "robot-loop", "robot-3d"])
def test_full_scenario_study_is_not_over_confident(rng, scenario, filt):
    runs = monte_carlo(rng, 30, scenario=scenario, filter=filt, truth="scenario")
    M = len(runs)
    nx, ne, ni = stats(runs)
    assert not any(r.diverged for r in runs)
    assert ne.time_average <= chi2_interval(M * nx, M, CONFIDENCE).upper
    assert ni.time_average <= ni.time_average_interval.upper
