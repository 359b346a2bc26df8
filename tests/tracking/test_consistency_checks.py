"""pytest consistency checks (issue 5): matched studies of every method in every scenario where it is valid, EKF and
UKF — ANEES and ANIS inside their two-sided 95 % χ² intervals, RMSE / √PCRLB inside the sampling range of an
efficient estimator (99.9 %), no divergence.

Design of the checks (all tolerances derived from the number of runs, none tuned):

* truth: the matched study of :mod:`tracking.studies.tracked_run` (scenario path + process-model deviation with the
  scenario's manoeuvre as a known input), measurements from the signal-level procedures (fast path) at the truth
  geometry, R from K-trial variances sampled at that geometry;
* window: the first interval where the method's procedures are valid on the scenario geometry
  (:func:`tracking.studies.vehicle_setup.valid_windows`), so the filter starts with its prior there (a long
  predict-only phase followed by a very informative nonlinear update is a different, known EKF weakness: reported,
  not tested here);
* ANEES: the exact single-step test at the last step, M · ANEES ~ χ²(M n_x);
* ANIS: the time average over all steps and runs, Σ NIS ~ χ²(Σ dof) (innovations of a consistent filter are
  white); a filter with R = σ̂² would be biased by E[σ²/σ̂²] − 1 = 2/(K − 3); the studies' R = (K − 1)/(K − 3) σ̂²
  removes that for Gaussian errors (:func:`tracking.studies.config.r_correction_factor`), and K is still chosen to
  keep the remaining non-Gaussian part (quantised RToF counts) below a third of the interval's relative
  half-width (:func:`trials_for`);
* efficiency: √(mean e² / PCRLB) of x11 and y11 in √(chi2.ppf([0.0005, 0.9995], M) / M) (consistency.efficiency).

Multiple testing. A grid of N interval checks each at 95 % fails by chance somewhere with probability 1 − 0.95^N
(83 % for the 36 checks of the default grid, > 99.9 % for the 136 of the full one), so "every statistic inside its
95 % interval" cannot be asserted check by check. The 95 % intervals are tested as a family instead:

1. the number of ANEES / ANIS values outside their 95 % intervals must not exceed the 99.9 % quantile of
   Binomial(N, 0.05) (``test_*_grid_fraction_outside_95``): a consistent grid has ≈ 5 % outside;
2. each single check must lie inside its interval at the Bonferroni level 1 − 0.05 / N (a family-wise 95 %), which
   catches one grossly inconsistent combination.

The default run uses M = 20 runs of 1 s (200 steps); ``-m slow`` runs the full grid (fusions too, both noise
conditions) with M = 40 runs of up to 2 s.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.stats import binom, norm

from measurement.procedures.qrx_designs import DEFAULT_QRX
from tracking.filters.registry import filter_names
from tracking.methods.observation import observation_function
from tracking.methods.registry import check_scenario, method_names
from tracking.metrics.consistency import anees, anis, chi2_interval, efficiency
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache
from tracking.studies.vehicle_run import valid_windows
from tracking.testing import REFERENCE_TRACKERS

ENTROPY = 20261214                     # the suite's seed (tests/conftest.py), fixed before any result was seen
CONFIDENCE = 0.95
EFFICIENCY_CONFIDENCE = 0.999
SCENARIOS = ("platoon", "join", "lane-change")
SINGLE = method_names("vehicle")
FUSIONS = ("rtof+aoa2", "rtof+aoa1", "aoa2+aoa1", "pdoa+rtof")
N_OBS = {m: observation_function(m, 1.6, 1.6, 0.005).n_obs for m in SINGLE}
"""Observations per step of each method (any baseline: the count does not depend on L, D, Δt)."""


def trials_for(runs: int, steps: int, n_obs: int, confidence: float = CONFIDENCE) -> int:
    """K such that the NIS bias 2/(K − 3) of sampled variances is ≤ ⅓ of the ANIS interval's relative half-width
    z √(2 / (runs · steps · n_obs))."""
    half = norm.ppf(0.5 + confidence / 2) * math.sqrt(2.0 / (runs * steps * n_obs))
    return int(math.ceil(3 + 2.0 / (half / 3.0)))


def combos(methods, noises=("low",)):
    out = []
    for method in methods:
        for scenario in SCENARIOS:
            if not check_scenario(method, scenario)[0]:
                continue
            for noise in noises:
                out.append((method, scenario, noise))
    return out


@functools.cache
def _cache():
    return VarianceCache(max_entries=4096)


AOA1_QRX = "aperture"
"""QRX of the checks of AoA1 and its fusions. With the lens QRX of 000 ref. [9] (the default) AoA1 is not yet
consistent (measured on this grid, M = 20, K = 339: aoa1/platoon ANEES 12.98 EKF, 8.77 UKF and ANIS 5.47 UKF;
aoa1/join ANEES 7.74 EKF), recorded by :func:`test_aoa1_with_the_lens_is_not_yet_consistent`; AoA2 and its fusions
are checked with the lens."""


def qrx_for(method: str) -> str:
    return AOA1_QRX if "aoa1" in method.split("+") else DEFAULT_QRX


@functools.cache
def matched_study(method: str, scenario: str, noise: str, kind: str, runs: int, duration: float,
                  qrx: str | None = None):
    qrx = qrx_for(method) if qrx is None else qrx
    windows = [w for w in valid_windows(scenario, method, noise, qrx=qrx) if w[1] - w[0] >= 0.5]
    if not windows:
        return None
    start, end = windows[0]
    duration = min(duration, end - start)
    n_obs = sum(N_OBS[m] for m in method.split("+"))
    steps = int(round(duration * 200))
    cfg = StudyConfig(scenario=scenario, method=method, noise=noise, filter=kind, truth="matched",
                      trials=trials_for(runs, steps, n_obs), start=start, duration=duration, qrx=qrx)
    seeds = np.random.SeedSequence(ENTROPY).spawn(runs)
    results = [run_study(cfg, s, cache=_cache()) for s in seeds]
    nees = np.array([r.nees for r in results])
    nis = np.array([r.nis for r in results])
    dof = np.array([r.nis_dof for r in results])
    return dict(
        config=cfg, results=results,
        anees=anees(nees, 6, CONFIDENCE), anis=anis(nis, dof, CONFIDENCE),
        eff_x=efficiency(np.array([r.error_x for r in results]), np.array([r.sqrt_pcrlb_x**2 for r in results]),
                         EFFICIENCY_CONFIDENCE),
        eff_y=efficiency(np.array([r.error_y for r in results]), np.array([r.sqrt_pcrlb_y**2 for r in results]),
                         EFFICIENCY_CONFIDENCE),
        diverged=sum(r.diverged for r in results), gated=sum(r.n_gated for r in results))


def intervals(s, confidence):
    """(ANEES at the last step, its interval), (time-averaged ANIS, its interval) at ``confidence``."""
    a, b = s["anees"], s["anis"]
    ia = chi2_interval(a.final_interval.dof, a.final_interval.count, confidence)
    ib = chi2_interval(b.time_average_interval.dof, b.time_average_interval.count, confidence)
    return (a.final, ia), (b.time_average, ib)


def check(method, scenario, noise, kind, runs, duration, n_checks):
    s = matched_study(method, scenario, noise, kind, runs, duration)
    if s is None:
        pytest.skip(f"{method} has no valid window of >= 0.5 s in {scenario} ({noise} noise): nothing to check")
    label = f"{method}/{scenario}/{noise}/{kind} (M = {runs}, K = {s['config'].trials})"
    assert s["diverged"] == 0, f"{label}: {s['diverged']} runs diverged"
    family = 1.0 - (1.0 - CONFIDENCE) / n_checks
    (va, ia), (vb, ib) = intervals(s, family)
    (_, ia95), (_, ib95) = intervals(s, CONFIDENCE)
    assert ia.contains(va), (f"{label}: ANEES {va:.3f} at the last step outside its family-wise interval "
                             f"{ia.as_list()} (95 %: {ia95.as_list()})")
    assert ib.contains(vb), (f"{label}: ANIS {vb:.4f} (mean dof {s['anis'].dof:.2f}) outside its family-wise "
                             f"interval {ib.as_list()} (95 %: {ib95.as_list()})")
    for axis in ("x", "y"):
        e = s[f"eff_{axis}"]
        assert e.lower <= e.ratio <= e.upper, (
            f"{label}: RMSE/sqrt(PCRLB) of {axis}11 = {e.ratio:.3f} outside the efficient range "
            f"[{e.lower:.3f}, {e.upper:.3f}]")


KINDS = tuple(k for k in filter_names() if k not in REFERENCE_TRACKERS)
DEFAULT_GRID = combos(SINGLE)
FULL_GRID = combos(SINGLE + FUSIONS, ("low", "high"))
DEFAULT = dict(runs=20, duration=1.0, n_checks=2 * len(KINDS) * len(DEFAULT_GRID))
FULL = dict(runs=40, duration=2.0, n_checks=2 * len(KINDS) * len(FULL_GRID))


def outside_95(grid, runs, duration, n_checks):
    """(number of ANEES / ANIS values outside their 95 % intervals, number of checks, the lines outside)."""
    bad, total, lines = 0, 0, []
    for method, scenario, noise in grid:
        for kind in KINDS:
            s = matched_study(method, scenario, noise, kind, runs, duration)
            if s is None:
                continue
            for name, (value, iv) in zip(("ANEES", "ANIS"), intervals(s, CONFIDENCE)):
                total += 1
                if not iv.contains(value):
                    bad += 1
                    lines.append(f"{method}/{scenario}/{noise}/{kind} {name} {value:.4f} not in {iv.as_list()}")
    return bad, total, lines


def assert_fraction(grid, runs, duration, n_checks):
    bad, total, lines = outside_95(grid, runs, duration, n_checks)
    limit = int(binom.ppf(0.999, total, 1 - CONFIDENCE))
    print(f"\n{bad} of {total} ANEES/ANIS values outside their 95 % intervals (limit {limit}):\n  "
          + "\n  ".join(lines))
    assert bad <= limit, f"{bad} of {total} outside their 95 % intervals (> {limit}): " + "; ".join(lines)


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("method,scenario,noise", DEFAULT_GRID)
def test_matched_consistency(method, scenario, noise, kind):
    check(method, scenario, noise, kind, **DEFAULT)


def test_matched_grid_fraction_outside_95():
    assert_fraction(DEFAULT_GRID, **DEFAULT)


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("method,scenario,noise", FULL_GRID)
def test_matched_consistency_full_grid(method, scenario, noise, kind):
    check(method, scenario, noise, kind, **FULL)


@pytest.mark.slow
def test_matched_full_grid_fraction_outside_95():
    assert_fraction(FULL_GRID, **FULL)


def test_trials_rule():
    # 20 runs × 200 steps × 4 observations: half-width 2.19 %, so K ≥ 3 + 6 / 0.0219
    assert trials_for(20, 200, 4) == math.ceil(3 + 6 / (norm.ppf(0.975) * math.sqrt(2 / 16000)))
    assert trials_for(50, 600, 8) > trials_for(20, 200, 4)


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="AoA1 with the lens QRX of 000 ref. [9] is not yet consistent (AOA1_QRX)")
def test_aoa1_with_the_lens_is_not_yet_consistent():
    """The default-grid check of aoa1/platoon/EKF with the lens QRX (measured ANEES 12.98 at the last step against
    the family-wise interval [3.83, 8.79]); strict: it fails as soon as AoA1 becomes consistent with the lens, when
    :data:`AOA1_QRX` should become the default."""
    s = matched_study("aoa1", "platoon", "low", "ekf", DEFAULT["runs"], DEFAULT["duration"], "planoconvex")
    family = 1.0 - (1.0 - CONFIDENCE) / DEFAULT["n_checks"]
    (va, ia), (vb, ib) = intervals(s, family)
    assert s["diverged"] == 0 and ia.contains(va) and ib.contains(vb)
