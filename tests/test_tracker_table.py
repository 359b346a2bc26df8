"""tools/tracker_table.py, the trackers' comparison table of docs/SECTION_IV.md: its rows are the public API's Monte
Carlo aggregates, one row per registered filter, the verdict marks follow the intervals, bad input is one line and
exit 2. The full table is run deliberately (the command in docs/SECTION_IV.md); ``-m study`` runs a reduced one."""

from __future__ import annotations

import math

import pytest

from tools import tracker_table as tt
from tracking import StudyConfig, filter_names, run_monte_carlo

CELL = (("lane-change", "aoa2"),)


def test_rows_are_the_monte_carlo_aggregates():
    rows = tt.tracker_rows(CELL, filters=("ekf", "imm"), truths=("matched", "scenario"), runs=2, seed=3)
    assert [(r.truth, r.filter) for r in rows] == [("matched", "ekf"), ("matched", "imm"), ("scenario", "ekf"),
                                                   ("scenario", "imm")]
    mc = run_monte_carlo(StudyConfig(scenario="lane-change", method="aoa2", truth="scenario", filter="imm",
                                     start="valid"), 2, seed=3, progress=False)
    a, r = mc.aggregates, rows[3]
    assert (r.runs, r.steps, r.diverged) == (2, a.t.size, a.diverged)
    assert r.anees_final == a.anees_final and r.anees_mean == a.anees and r.anis == a.anis
    assert r.anees_final_interval == tuple(a.anees_final_interval.as_list())
    assert r.anis_interval == tuple(a.anis_interval.as_list())
    assert (r.ratio_x, r.ratio_y) == (a.efficiency_x.ratio, a.efficiency_y.ratio)
    assert r.ratio_range == (a.efficiency_x.lower, a.efficiency_x.upper)
    for row in rows:
        assert row.seconds_per_run > 0 and row.sampling_seconds_per_run >= 0
    # one sampling cost per cell and truth: matched truth samples σ_w² at each run's truth, scenario truth reuses
    assert rows[0].sampling_seconds_per_run == rows[1].sampling_seconds_per_run


def test_main_prints_one_row_per_registered_filter(capsys):
    assert tt.main(["--runs", "2", "--cells", "lane-change:aoa2", "--truths", "scenario"]) == 0
    out = capsys.readouterr().out
    body = [line for line in out.splitlines() if line.startswith("| aoa2 / lane-change")]
    assert [line.split(" | ")[2] for line in body] == [f.upper() for f in filter_names()]
    assert f"{len(filter_names())} rows, M = 2" in out


def _row(**kw):
    base = dict(scenario="join", method="aoa2", truth="matched", filter="ekf", runs=30, steps=280, anees_final=6.0,
                anees_final_interval=(4.82, 7.30), anees_mean=6.0, anis=4.0, anis_interval=(3.94, 4.06),
                ratio_x=1.0, ratio_y=1.0, ratio_range=(0.6, 1.5), diverged=0, seconds_per_run=0.05,
                sampling_seconds_per_run=0.1)
    base.update(kw)
    return tt.TrackerRow(**base)


def test_marks_follow_the_intervals():
    inside, = tt.markdown_table([_row()]).splitlines()[2:]
    assert "**" not in inside and "*" not in inside.replace("RMSE", "")
    above = tt.markdown_table([_row(anees_final=8.0, ratio_y=1.6)]).splitlines()[2]
    assert "**8** [4.82, 7.3]" in above and "1, **1.6** [0.6, 1.5]" in above
    below = tt.markdown_table([_row(anis=3.5, ratio_x=0.5)]).splitlines()[2]
    assert "*3.5* [3.94, 4.06]" in below and "*0.5*, 1 [0.6, 1.5]" in below and "**" not in below
    assert below.endswith("| 50 | 100 |")                        # ms per run, σ_w² ms per run


@pytest.mark.parametrize("args, word", [
    (["--filters", "ekf,nope"], "nope"),
    (["--truths", "matched,sometimes"], "sometimes"),
    (["--cells", "lane-change"], "SCENARIO:METHOD"),
    (["--cells", "lane-change:nomethod"], "nomethod"),
    (["--runs", "0"], "runs"),
])
def test_bad_input_is_one_line_and_exit_2(capsys, args, word):
    assert tt.main(["--cells", "lane-change:aoa2", *args]) == 2
    out, err = capsys.readouterr()
    assert out == "" and len(err.strip().splitlines()) == 1 and word in err


@pytest.mark.study
def test_reduced_table_kalman_filters_consistent_on_matched_conservative_on_scenario():
    """M = 20 on the lane change: on matched truth the Kalman filters' ANEES (last step) and ANIS lie inside their
    intervals; on scenario truth (process noise tuned to cover the manoeuvre) none is above its interval."""
    rows = tt.tracker_rows(CELL, filters=("ekf", "ukf", "iekf"), runs=20)
    for r in rows:
        assert not math.isnan(r.anees_final) and r.diverged == 0
        assert r.anees_final <= r.anees_final_interval[1] and r.anis <= r.anis_interval[1], r
        if r.truth == "matched":
            assert r.anees_final >= r.anees_final_interval[0] and r.anis >= r.anis_interval[0], r
