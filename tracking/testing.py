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
1 − confidence. The check is :func:`tracking.metrics.family.family_report`, the same one ``vlp-track mc --check``
applies. It raises ``AssertionError`` naming every statistic outside its interval (and any diverged run), and
returns the :class:`ConsistencyReport` otherwise.

The pytest plugin (entry point group ``pytest11``, name ``vlp_track``) gives a fixture ``vlp_consistency``: called
with a :class:`~tracking.studies.config.StudyConfig`, it runs M matched runs with seeds from
``SeedSequence(seed).spawn(M)`` and asserts their consistency::

    def test_my_filter(vlp_consistency):
        vlp_consistency(StudyConfig(method="rtof", filter="my-ekf", truth="matched", duration=1.0), runs=20)

Its defaults (runs 20, seed 0, confidence 0.95) are set for a whole session with ``pytest --vlp-runs M
--vlp-seed N --vlp-confidence C``; a failing test's report gains a section with the statistics table of each check.
"""

from __future__ import annotations

import numpy as np

import tracking
from tracking.errors import TrackingError
from tracking.metrics.family import (
    DEFAULT_FAMILY_CONFIDENCE,
    ConsistencyReport,
    Statistic,
    check_confidence,
    family_report,
)

try:
    import pytest
except ImportError:        # assert_consistent needs no pytest; only the fixture does
    pytest = None

TRACKED_AXES = ("x", "y", "z")
CONFIDENCE = DEFAULT_FAMILY_CONFIDENCE
"""Default family-wise confidence."""

REFERENCE_TRACKERS = {
    "imm": "its quiet modes (Q scaled by 1e-4 and 0.1) claim less uncertainty than a truth drawn with Q itself: on "
           "platoon/RToF (20 matched runs of 1 s) the family-wise check passes (ANEES at the last step 6.60 in "
           "[4.24, 8.11], ANIS 4.10 in [3.89, 4.11]) but the time-averaged ANEES is 8.28, above [4.58, 7.61], with "
           "59.5 % of the steps inside their per-step interval; it is judged on the scenarios' truth "
           "(docs/TRACKERS.md, tests/tracking/test_imm.py)",
    "pf": "judged on its own in tests/tracking/test_particle_consistency.py (platoon/RToF matched, 30 runs; "
          "docs/TRACKERS.md): its filter step costs tens of EKF steps (one platoon/RToF run at the default 500 "
          "particles: 2.6 s of filter against 0.08 s for the EKF), beyond these grids' budget",
    "gsf": "a bank of its component filter (ekf by default), run per run at several component filters' cost; where "
           "the bank collapses it is that filter, so the grid would test the EKF again at the GSF's cost. It is "
           "measured on AoA1, the case it is for (docs/TRACKERS.md, tests/tracking/test_gaussian_sum.py)",
}
"""Registered trackers that the matched-truth consistency grids of the Kalman filters leave out, each with its
measured reason (``tests/tracking/test_consistency_checks.py``, ``test_consistency_defaults.py``)."""

__all__ = ["REFERENCE_TRACKERS", "ConsistencyReport", "Statistic", "assert_consistent", "consistency_check",
           "consistency_report", "matched_runs"]


def consistency_report(results, confidence: float = CONFIDENCE, allow_scenario_truth: bool = False,
                       whiteness: bool = False) -> ConsistencyReport:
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
    whiteness : bool
        Add the whiteness test of the innovations to the family (always, for runs without truth).

    Runs without truth (``tracking.track`` on a table without truth columns: no finite NEES) are tested on what
    needs none, the time-averaged ANIS and the whiteness of the innovations; the report lists the ANEES and the
    RMSE as not tested. Their statistics test the filter's model against the measurements, whatever produced them.
    """
    results = list(results)
    c = check_confidence(confidence)
    if len(results) < 2:
        raise TrackingError(f"results must hold at least 2 runs of one study, got {len(results)}")
    first = results[0]
    t = np.asarray(first.t)
    for i, r in enumerate(results[1:], 1):
        if np.shape(r.t) != t.shape or not np.array_equal(np.asarray(r.t), t):
            raise TrackingError(f"results[{i}] has another time base than results[0]: not one study")
    has_truth = any(np.isfinite(np.asarray(r.nees, dtype=float)).any() for r in results)
    truth = getattr(getattr(first, "config", None), "truth", "matched")
    if has_truth and truth != "matched" and not allow_scenario_truth:
        raise TrackingError(f"results come from truth={truth!r}: consistency intervals hold for a matched study "
                            "(truth='matched', drawn from the filter's own model); pass allow_scenario_truth=True "
                            "to compute them anyway")
    axes = [ax for ax in TRACKED_AXES if getattr(first, f"error_{ax}", None) is not None]

    def stack(name):
        return np.stack([np.asarray(getattr(r, name), dtype=float) for r in results])

    whitened = None
    if not has_truth or whiteness:
        if any(getattr(r, "whitened", None) is None for r in results):
            raise TrackingError("results carry no whitened innovations (RunResult.whitened is None): the whiteness "
                                "test cannot be applied")
        whitened = stack("whitened")
    report = family_report(stack("nees") if has_truth else None, int(np.shape(first.x_est)[1]), stack("nis"),
                           stack("nis_dof"), {ax: stack(f"error_{ax}") for ax in axes},
                           {ax: stack(f"sqrt_pcrlb_{ax}") ** 2 for ax in axes},
                           diverged=[i for i, r in enumerate(results) if bool(getattr(r, "diverged", False))],
                           confidence=c, whitened=whitened)
    for s in report.statistics:
        if not np.isfinite(s.value):
            raise TrackingError(f"{s.name} is not finite ({s.value!r}): no run produced it")
    return report


def assert_consistent(results, confidence: float = CONFIDENCE, allow_scenario_truth: bool = False,
                      whiteness: bool = False) -> ConsistencyReport:
    """Assert that the runs of a matched study are consistent (module docstring); return the report. Runs without
    truth are tested on the ANIS and the whiteness of their innovations (:func:`consistency_report`).

    Raises
    ------
    AssertionError
        Naming each statistic (ANEES at the last step, time-averaged ANIS, RMSE/√PCRLB per axis, whiteness)
        outside its interval, and the diverged runs.
    TrackingError
        Bad input (fewer than 2 runs, different time bases, a scenario truth, no PCRLB).
    """
    report = consistency_report(results, confidence, allow_scenario_truth, whiteness)
    if not report.passed:
        raise AssertionError("filter not consistent: " + "; ".join(report.failures()) + f"\n{report}")
    return report


def matched_runs(config, runs: int = 20, seed: int = 0) -> list:
    """``runs`` runs of ``config`` (``tracking.run_study``) with seeds ``SeedSequence(seed).spawn(runs)``."""
    if not isinstance(runs, (int, np.integer)) or isinstance(runs, bool) or runs < 2:
        raise TrackingError(f"runs must be an integer >= 2, got {runs!r}")
    cache = tracking.VarianceCache()     # one memo for the runs of this call
    return [tracking.run_study(config, seed=child, cache=cache)
            for child in np.random.SeedSequence(int(seed)).spawn(int(runs))]


def consistency_check(config, runs: int = 20, seed: int = 0, confidence: float = CONFIDENCE) -> ConsistencyReport:
    """Run a matched study of ``config`` (:func:`matched_runs`) and :func:`assert_consistent` it."""
    return assert_consistent(matched_runs(config, runs, seed), confidence)


PLUGIN_DEFAULTS = {"runs": 20, "seed": 0, "confidence": CONFIDENCE}
"""Defaults of the ``vlp_consistency`` fixture; ``pytest --vlp-runs / --vlp-seed / --vlp-confidence`` change them."""


def _plugin_int(lo: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = lo - 1
        if value < lo:
            raise ValueError(f"must be an integer >= {lo}, got {text!r}")
        return value
    parse.__name__ = "integer"
    return parse


def _plugin_confidence(text: str) -> float:
    try:
        return check_confidence(text)
    except TrackingError as exc:
        raise ValueError(str(exc)) from None


if pytest is not None:
    REPORTS = pytest.StashKey[list]()
    """Where the fixture keeps the reports of a test, for the failure section (:func:`pytest_runtest_makereport`)."""

    def pytest_addoption(parser):
        group = parser.getgroup("vlp_track", "vlp-track consistency checks (the vlp_consistency fixture)")
        group.addoption("--vlp-runs", type=_plugin_int(2), default=PLUGIN_DEFAULTS["runs"], metavar="M",
                        help="matched runs per consistency check (default %(default)s)")
        group.addoption("--vlp-seed", type=_plugin_int(0), default=PLUGIN_DEFAULTS["seed"], metavar="N",
                        help="study seed of the checks; run i uses child i of SeedSequence(N) (default %(default)s)")
        group.addoption("--vlp-confidence", type=_plugin_confidence, default=PLUGIN_DEFAULTS["confidence"],
                        metavar="C", help="family-wise confidence of the checks, in (0, 1) (default %(default)s)")

    @pytest.fixture
    def vlp_consistency(request):
        """:func:`consistency_check` with the defaults of ``--vlp-runs``, ``--vlp-seed``, ``--vlp-confidence``:
        ``vlp_consistency(config, runs=None, seed=None, confidence=None)``. The statistics table of every check
        is added to the report of a failing test."""
        opt = request.config.getoption
        reports = request.node.stash.setdefault(REPORTS, [])

        def check(config, runs=None, seed=None, confidence=None) -> ConsistencyReport:
            runs = opt("--vlp-runs") if runs is None else runs
            seed = opt("--vlp-seed") if seed is None else seed
            confidence = opt("--vlp-confidence") if confidence is None else confidence
            report = consistency_report(matched_runs(config, runs, seed), confidence)
            reports.append(report)
            if not report.passed:
                raise AssertionError("filter not consistent: " + "; ".join(report.failures()) + f"\n{report}")
            return report
        return check

    @pytest.hookimpl(hookwrapper=True)
    def pytest_runtest_makereport(item, call):
        outcome = yield
        rep = outcome.get_result()
        reports = item.stash.get(REPORTS, None)
        if rep.when == "call" and rep.failed and reports:
            rep.sections.append(("vlp-track consistency", "\n".join(str(r) for r in reports)))
