"""Consistency of the default study: M = 30 matched runs of each full scenario, at the defaults of
:class:`tracking.studies.config.StudyConfig` (K = 100 sampled variances with the R correction c_K, the track
initiated from the two-step position fix, the default QRX), for every method and fusion valid in the scenario,
EKF and UKF — what ``vlp-track mc --truth matched --runs 30`` reports.

Statistics (the keys of ``mc --json``): the time-averaged ANEES against the M-run interval χ²(M n_x)/(M) (the
interval of a single step, conservative for a time average of positively correlated NEES values), and the ANIS
over every attempted update of every run against its exact interval χ²(Σ n_z)/count.

Multiple testing as in ``test_consistency_checks.py``: the number of the N values outside their 95 % intervals
must not exceed the 99.9 % quantile of Binomial(N, 0.05), and each value must lie inside its interval at the
Bonferroni level 1 − 0.05/N.
"""

from __future__ import annotations

import functools

import pytest
from scipy.stats import binom

from tracking.filters.registry import filter_names
from tracking.methods.registry import check_scenario, method_names
from tracking.metrics.consistency import chi2_interval
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo import run_monte_carlo
from tracking.testing import REFERENCE_TRACKERS

RUNS = 30
SEED = 20261217                         # fixed before any result of this grid was seen
CONFIDENCE = 0.95
SCENARIOS = ("platoon", "join", "lane-change")
METHODS = method_names("vehicle") + ("rtof+aoa2", "rtof+aoa1", "aoa2+aoa1", "pdoa+rtof")
KINDS = tuple(k for k in filter_names() if k not in REFERENCE_TRACKERS)
KNOWN_INCONSISTENT = {
    ("aoa1", "platoon", "ekf"): "ANEES 14.34 (EKF)",
    ("aoa1", "platoon", "ukf"): "ANEES 9.23 (UKF)",
    ("aoa1", "platoon", "iekf"): "ANEES 28.5 (iterated EKF)",
}
"""Measured (M = 30, this seed) against the 95 % interval [4.82, 7.30]: AoA1 alone in the centred platoon with the
lens QRX of 000 ref. [9]. TX1 is straight ahead and moves along its own bearing, so the linearised system has an
exact unobservable direction at every step: δy11 = −D δψ (the far lamp TX2 = TX1 + D (cos ψ, sin ψ) keeps its
bearing when the range shrinks by D δψ; ``tests/tracking/test_delayed_state.py::
test_centred_platoon_has_an_unobservable_range_heading_direction``). The Jacobians at an estimate off that geometry
see δ, so the filter gains information the data do not carry: per component, e²/P is 2.3 for y11 and 2.2 for ψ and
≈ 1 elsewhere (M = 30, seed 0 of ``matched_runs``). At this seed the Kalman filter linearised about the truth (an
oracle, ``test_aoa1_oracle.py``) gives 6.12, inside (7.59 at seed 0 of ``matched_runs``, against the EKF's 11.0): the
models are right, the linearisation point is not. Measured with the same runs: the aperture QRX (9× coarser
bearings) gives 6.05, inside; ``start="valid"`` 15.0; the iterated EKF 28.5 (more iterations, more of the spurious
information); a Gaussian second-order EKF (Hessian terms in the innovation covariance, prototyped, not shipped) 9.1;
the bearing estimates' mean error is ≤ 0.004 σ. This is the mechanism of EKF-SLAM's inconsistency along its
unobservable directions (Huang, Mourikis & Roumeliotis 2010), and of Cartesian bearings-only EKF/UKF tracking (Aidala
& Hammel 1983); its remedies (an observability-constrained EKF, modified polar coordinates) are not built. The fusions
with RToF or AoA2, which observe the range, are inside. Reported, not hidden: these cells are strict expected
failures (an unexpected pass fails the run) and are left out of the grid's family."""
GRID = [(m, s, k) for m in METHODS for s in SCENARIOS if check_scenario(m, s)[0] for k in KINDS
        if (m, s, k) not in KNOWN_INCONSISTENT]
N_CHECKS = 2 * len(GRID)


@functools.cache
def study(method: str, scenario: str, kind: str):
    cfg = StudyConfig(scenario=scenario, method=method, filter=kind, truth="matched")
    return run_monte_carlo(cfg, runs=RUNS, seed=SEED, progress=False)


def values(result, confidence):
    """[(name, value, interval)] of the time-averaged ANEES and the ANIS at ``confidence``."""
    a = result.aggregates
    ia = chi2_interval(a.anees_interval.dof, a.anees_interval.count, confidence)
    ib = chi2_interval(a.anis_interval.dof, a.anis_interval.count, confidence)
    return [("ANEES", a.anees, ia), ("ANIS", a.anis, ib)]


CASES = GRID + [pytest.param(*key, marks=pytest.mark.xfail(strict=True, reason=f"{'/'.join(key)}: {why}, above the "
                                                                               "interval (KNOWN_INCONSISTENT)"))
                for key, why in KNOWN_INCONSISTENT.items()]


@pytest.mark.slow
@pytest.mark.parametrize("method,scenario,kind", CASES)
def test_default_study_is_consistent(method, scenario, kind):
    result = study(method, scenario, kind)
    label = f"{method}/{scenario}/{kind} (M = {RUNS}, defaults)"
    assert result.aggregates.diverged == 0, f"{label}: runs {result.aggregates.diverged_runs} diverged"
    family = 1.0 - (1.0 - CONFIDENCE) / N_CHECKS
    for (name, value, iv), (_, _, iv95) in zip(values(result, family), values(result, CONFIDENCE)):
        assert iv.contains(value), (f"{label}: {name} {value:.4f} outside its family-wise interval {iv.as_list()} "
                                    f"(95 %: {iv95.as_list()})")


@pytest.mark.slow
def test_default_grid_fraction_outside_95():
    bad, lines = 0, []
    for method, scenario, kind in GRID:
        for name, value, iv in values(study(method, scenario, kind), CONFIDENCE):
            if not iv.contains(value):
                bad += 1
                lines.append(f"{method}/{scenario}/{kind} {name} {value:.4f} not in {iv.as_list()}")
    limit = int(binom.ppf(0.999, N_CHECKS, 1 - CONFIDENCE))
    print(f"\n{bad} of {N_CHECKS} outside their 95 % intervals (limit {limit}):\n  " + "\n  ".join(lines))
    assert bad <= limit, f"{bad} of {N_CHECKS} outside their 95 % intervals (> {limit}): " + "; ".join(lines)
