"""``vlp-track mc --check``: a CI gate that exits 3 on an inconsistent study, with the verdict of
``assert_consistent`` on the same runs (one implementation: :mod:`tracking.metrics.family`).

20 matched RToF runs of 1 s (the study of the issue), at r_scale 1 (consistent), 0.25 (over-confident: every
statistic above its interval) and 4 (under-confident: ANEES and ANIS below). Measured: ~2 s per CLI study, ~1.5 s per
reference set of runs on this machine.
"""

from __future__ import annotations

import json

import pytest

from tracking import StudyConfig
from tracking.cli.commands import main
from tracking.cli.mc import EXIT_INCONSISTENT
from tracking.testing import consistency_report, matched_runs

RUNS = 20
ARGS = ["mc", "--no-progress", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--truth", "matched",
        "--duration", "1", "--runs", str(RUNS), "--check"]


@pytest.mark.parametrize(("r_scale", "status"), [(1.0, 0), (0.25, EXIT_INCONSISTENT), (4.0, EXIT_INCONSISTENT)])
def test_check_exits_3_exactly_when_assert_consistent_fails(tmp_path, capsys, r_scale, status):
    path = tmp_path / "mc.json"
    assert main(ARGS + ["--r-scale", str(r_scale), "--json", str(path)]) == status
    out = capsys.readouterr().out
    assert "family-wise 95 %" in out
    assert ("verdict: CONSISTENT" in out) == (status == 0)
    doc = json.loads(path.read_text())
    report = consistency_report(matched_runs(StudyConfig(method="rtof", truth="matched", duration=1.0,
                                                         r_scale=r_scale), runs=RUNS, seed=0))
    assert doc["consistent"] is report.passed is (status == 0)
    assert list(doc["verdicts"]) == [s.name for s in report.statistics]
    assert doc["family_confidence"] == report.confidence == 0.95
    for s in report.statistics:
        v = doc["verdicts"][s.name]
        assert v["inside"] is s.inside, s.name
        assert v["value"] == pytest.approx(s.value, rel=1e-9), s.name
        assert v["interval"] == pytest.approx([s.lower, s.upper], rel=1e-12), s.name
        # the printed table shows the interval of the check
        assert f"[{s.lower:.3f}, {s.upper:.3f}]" in out
    if r_scale == 0.25:
        # the disagreement of the issue: RMSE/sqrt(PCRLB) now fails in both
        assert not doc["verdicts"]["RMSE/sqrt(PCRLB) of x"]["inside"]


def test_without_check_an_inconsistent_study_exits_0_with_its_verdict(tmp_path):
    path = tmp_path / "mc.json"
    args = [a for a in ARGS if a != "--check"]
    args[args.index("--runs") + 1] = "4"
    assert main(args + ["--r-scale", "0.25", "--duration", "0.25", "--json", str(path)]) == 0
    doc = json.loads(path.read_text())
    assert doc["consistent"] is False
    assert doc["verdicts"]["time-averaged ANIS"]["inside"] is False
