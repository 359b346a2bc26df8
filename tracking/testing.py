"""Consistency checks for test suites: :func:`assert_consistent` and the pytest plugin ``vlp_track``.

A filter is *consistent* when its errors match the covariance it reports (Bar-Shalom, Li & Kirubarajan 2001, §5.4).
Over M independent runs of a *matched* study (truth drawn from the filter's own process model,
``StudyConfig(truth="matched")``) three statistics have known distributions (:mod:`tracking.metrics.consistency`):

* **ANEES at the last step**: M · ANEES ~ χ²(M n_x);
* **time-averaged ANIS**: the innovations of a consistent filter are white, so the NIS summed over runs and steps is
  χ²(Σ dof);
* **RMSE / √PCRLB per axis** of the tracked point: for an efficient estimator with Gaussian errors, the time average
  of e²/PCRLB over the runs lies in √(χ²(M)/M) (:func:`tracking.metrics.consistency.efficiency`; conservative).

:func:`assert_consistent` tests all of them at once with a *family-wise* confidence: each of the k statistics is
tested at 1 − (1 − confidence)/k (Bonferroni), so a consistent filter fails the whole check with probability at most
1 − confidence. It raises ``AssertionError`` naming every statistic outside its interval (and any diverged run), and
returns the :class:`ConsistencyReport` otherwise.

The pytest plugin (entry point group ``pytest11``, name ``vlp_track``) gives a fixture ``vlp_consistency``: called
with a :class:`~tracking.studies.config.StudyConfig`, it runs M matched runs with seeds from
``SeedSequence(seed).spawn(M)`` and asserts their consistency::

    def test_my_filter(vlp_consistency):
        vlp_consistency(StudyConfig(method="rtof", filter="my-ekf", truth="matched", duration=1.0), runs=20)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

import tracking
from tracking.errors import TrackingError
from tracking.metrics.consistency import anees, anis, efficiency

try:
    import pytest
except ImportError:        # assert_consistent needs no pytest; only the fixture does
    pytest = None

TRACKED_AXES = ("x", "y", "z")


@dataclass(frozen=True)
class Statistic:
    """One tested statistic: its value, the interval it must lie in, and whether it does."""

    name: str
    value: float
    lower: float
    upper: float

    @property
    def inside(self) -> bool:
        return bool(self.lower <= self.value <= self.upper)

    def line(self) -> str:
        mark = "inside" if self.inside else "OUTSIDE"
        return f"{self.name} = {self.value:.4g}, interval [{self.lower:.4g}, {self.upper:.4g}]: {mark}"


@dataclass(frozen=True)
class ConsistencyReport:
    """What :func:`assert_consistent` measured.

    Attributes
    ----------
    statistics : tuple[Statistic, ...]
        ANEES at the last step, time-averaged ANIS, RMSE/√PCRLB per axis.
    runs : int
    confidence : float
        Family-wise confidence of the whole check.
    per_statistic_confidence : float
        1 − (1 − confidence)/k.
    diverged : tuple[int, ...]
        Indices of runs that reported divergence.
    """

    statistics: tuple
    runs: int
    confidence: float
    per_statistic_confidence: float
    diverged: tuple

    @property
    def passed(self) -> bool:
        return not self.diverged and all(s.inside for s in self.statistics)

    def failures(self) -> list[str]:
        out = [s.line() for s in self.statistics if not s.inside]
        if self.diverged:
            out.append(f"{len(self.diverged)} of {self.runs} runs diverged (runs {list(self.diverged)[:10]})")
        return out

    def __str__(self) -> str:
        head = (f"consistency over {self.runs} runs, family-wise confidence {self.confidence:g} "
                f"(each statistic at {self.per_statistic_confidence:.4g}):")
        return "\n".join([head] + ["  " + s.line() for s in self.statistics]
                         + ([f"  diverged runs: {list(self.diverged)}"] if self.diverged else []))


def _check_confidence(confidence) -> float:
    c = float(confidence)
    if not (0.0 < c < 1.0):
        raise TrackingError(f"confidence must lie in (0, 1), got {confidence!r}")
    return c


def consistency_report(results, confidence: float = 0.95, allow_scenario_truth: bool = False) -> ConsistencyReport:
    """The statistics of :func:`assert_consistent` without asserting (module docstring).

    Parameters
    ----------
    results : sequence of RunResult
        Runs of one study (same configuration and time base, independent seeds), at least 2.
    confidence : float
        Family-wise confidence in (0, 1).
    allow_scenario_truth : bool
        Accept runs whose truth is not drawn from the filter's model (``truth="scenario"``); their statistics have
        no χ² distribution, so the default refuses them.
    """
    results = list(results)
    c = _check_confidence(confidence)
    if len(results) < 2:
        raise TrackingError(f"results must hold at least 2 runs of one study, got {len(results)}")
    first = results[0]
    t = np.asarray(first.t)
    for i, r in enumerate(results[1:], 1):
        if np.shape(r.t) != t.shape or not np.array_equal(np.asarray(r.t), t):
            raise TrackingError(f"results[{i}] has another time base than results[0]: not one study")
    truth = getattr(getattr(first, "config", None), "truth", "matched")
    if truth != "matched" and not allow_scenario_truth:
        raise TrackingError(f"results come from truth={truth!r}: consistency intervals hold for a matched study "
                            "(truth='matched', drawn from the filter's own model); pass allow_scenario_truth=True "
                            "to compute them anyway")
    axes = [ax for ax in TRACKED_AXES if getattr(first, f"error_{ax}", None) is not None]
    k = 2 + len(axes)
    each = 1.0 - (1.0 - c) / k
    M = len(results)
    nx = int(np.shape(first.x_est)[1])
    stats = []
    a = anees(np.stack([np.asarray(r.nees, dtype=float) for r in results]), nx, each)
    stats.append(Statistic("ANEES at the last step", float(a.final), a.final_interval.lower,
                           a.final_interval.upper))
    b = anis(np.stack([np.asarray(r.nis, dtype=float) for r in results]),
             np.stack([np.asarray(r.nis_dof) for r in results]), each)
    stats.append(Statistic("time-averaged ANIS", float(b.time_average), b.time_average_interval.lower,
                           b.time_average_interval.upper))
    for ax in axes:
        errors = np.stack([np.asarray(getattr(r, f"error_{ax}"), dtype=float) for r in results])
        bound = np.stack([np.asarray(getattr(r, f"sqrt_pcrlb_{ax}"), dtype=float) for r in results]) ** 2
        if not np.any(np.isfinite(bound)):
            raise TrackingError("results carry no PCRLB (compute_pcrlb=False): RMSE/sqrt(PCRLB) cannot be tested")
        e = efficiency(errors, bound, each)
        stats.append(Statistic(f"RMSE/sqrt(PCRLB) of {ax}", float(e.ratio), e.lower, e.upper))
    diverged = tuple(i for i, r in enumerate(results) if bool(getattr(r, "diverged", False)))
    for s in stats:
        if not math.isfinite(s.value):
            raise TrackingError(f"{s.name} is not finite ({s.value!r}): no run produced it")
    return ConsistencyReport(statistics=tuple(stats), runs=M, confidence=c, per_statistic_confidence=each,
                             diverged=diverged)


def assert_consistent(results, confidence: float = 0.95, allow_scenario_truth: bool = False) -> ConsistencyReport:
    """Assert that the runs of a matched study are consistent (module docstring); return the report.

    Raises
    ------
    AssertionError
        Naming each statistic (ANEES at the last step, time-averaged ANIS, RMSE/√PCRLB per axis) outside its
        interval, and the diverged runs.
    TrackingError
        Bad input (fewer than 2 runs, different time bases, a scenario truth, no PCRLB).
    """
    report = consistency_report(results, confidence, allow_scenario_truth)
    if not report.passed:
        raise AssertionError("filter not consistent: " + "; ".join(report.failures()) + f"\n{report}")
    return report


def matched_runs(config, runs: int = 20, seed: int = 0) -> list:
    """``runs`` runs of ``config`` (``tracking.run_study``) with seeds ``SeedSequence(seed).spawn(runs)``."""
    if not isinstance(runs, (int, np.integer)) or isinstance(runs, bool) or runs < 2:
        raise TrackingError(f"runs must be an integer >= 2, got {runs!r}")
    return [tracking.run_study(config, seed=child) for child in np.random.SeedSequence(int(seed)).spawn(int(runs))]


def consistency_check(config, runs: int = 20, seed: int = 0, confidence: float = 0.95) -> ConsistencyReport:
    """Run a matched study of ``config`` (:func:`matched_runs`) and :func:`assert_consistent` it."""
    return assert_consistent(matched_runs(config, runs, seed), confidence)


if pytest is not None:
    @pytest.fixture
    def vlp_consistency():
        """:func:`consistency_check`: ``vlp_consistency(config, runs=20, seed=0, confidence=0.95)``."""
        return consistency_check
