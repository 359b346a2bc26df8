"""``tracking.testing``: assert_consistent catches a mistuned filter and passes a matched one; the pytest plugin
(its fixture, its options, the statistics table of a failing test)."""

from __future__ import annotations

from importlib.metadata import entry_points

import pytest

from tracking import StudyConfig, assert_consistent
from tracking.errors import TrackingError
from tracking.testing import consistency_report, matched_runs

pytest_plugins = ["pytester"]

# M = 20 matched runs of 1 s. K = 300 variance draws keeps the NIS bias of a sampled R, (K − 1)/(K − 3) − 1 = 0.7 %,
# well inside the ANIS interval of 20 · 200 · 4 degrees of freedom (±2.8 % at the per-statistic confidence).
CONFIG = StudyConfig(method="rtof", truth="matched", duration=1.0, trials=300)


@pytest.fixture(scope="module")
def matched():
    return {r: matched_runs(CONFIG.with_(r_scale=r), runs=20, seed=11) for r in (0.25, 1.0, 4.0)}


def test_a_matched_filter_passes(matched):
    report = assert_consistent(matched[1.0])
    assert report.passed and report.runs == 20
    names = [s.name for s in report.statistics]
    assert names == ["ANEES at the last step", "time-averaged ANIS", "RMSE/sqrt(PCRLB) of x", "RMSE/sqrt(PCRLB) of y"]
    assert report.per_statistic_confidence == pytest.approx(1 - 0.05 / 4)


@pytest.mark.parametrize("r_scale", [0.25, 4.0])
def test_a_mistuned_filter_fails_naming_the_statistics(matched, r_scale):
    with pytest.raises(AssertionError, match="time-averaged ANIS") as info:
        assert_consistent(matched[r_scale])
    # R four times too small makes the filter over-confident (ANIS ≈ 4 × dof, errors above their σ); four times too
    # large under-confident (ANIS ≈ dof / 4)
    report = consistency_report(matched[r_scale])
    anis = report.statistics[1]
    assert (anis.value > anis.upper) if r_scale < 1 else (anis.value < anis.lower)
    assert "ANEES at the last step" in str(info.value)


def test_bad_input_is_refused():
    runs = matched_runs(StudyConfig(method="rtof", duration=0.1), runs=2)
    with pytest.raises(TrackingError, match="truth='matched'"):
        assert_consistent(runs)
    assert consistency_report(runs, allow_scenario_truth=True).runs == 2
    with pytest.raises(TrackingError, match="at least 2"):
        assert_consistent(runs[:1])
    with pytest.raises(TrackingError, match="confidence"):
        assert_consistent(runs, confidence=1.5)
    with pytest.raises(TrackingError, match="runs must be"):
        matched_runs(CONFIG, runs=1)


def test_the_plugin_is_registered_and_its_fixture_runs(vlp_consistency):
    names = {ep.name: ep.value for ep in entry_points(group="pytest11")}
    assert names.get("vlp_track") == "tracking.testing"
    report = vlp_consistency(StudyConfig(method="rtof", truth="matched", duration=0.5, trials=300), runs=8, seed=3)
    assert report.runs == 8

PLUGIN_TEST = '''
from tracking import StudyConfig

def test_filter(vlp_consistency):
    report = vlp_consistency(StudyConfig(method="rtof", truth="matched", duration=0.25, trials=50, r_scale={r}))
    print("RUNS", report.runs, "CONF", report.confidence)
'''


def test_the_plugin_options_set_the_fixture_defaults(pytester):
    pytester.makepyfile(PLUGIN_TEST.format(r=1.0))
    result = pytester.runpytest_inprocess("-s", "-p", "no:cacheprovider", "--vlp-runs", "3", "--vlp-seed", "5",
                                          "--vlp-confidence", "0.9")
    result.assert_outcomes(passed=1)
    result.stdout.fnmatch_lines(["*RUNS 3 CONF 0.9*"])


def test_a_failing_check_prints_the_statistics_table(pytester):
    pytester.makepyfile(PLUGIN_TEST.format(r=0.25))
    result = pytester.runpytest_inprocess("-p", "no:cacheprovider", "--vlp-runs", "3")
    result.assert_outcomes(failed=1)
    result.stdout.fnmatch_lines(["*vlp-track consistency*", "*consistency over 3 runs, family-wise confidence 0.95*",
                                 "*time-averaged ANIS = *OUTSIDE*"])


def test_a_bad_plugin_option_is_a_usage_error(pytester):
    pytester.makepyfile(PLUGIN_TEST.format(r=1.0))
    result = pytester.runpytest_inprocess("-p", "no:cacheprovider", "--vlp-confidence", "1.5")
    assert result.ret == pytest.ExitCode.USAGE_ERROR
    result.stderr.fnmatch_lines(["*--vlp-confidence*"])
