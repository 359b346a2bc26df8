"""``vlp-track mc``: JSON keys and values, summary, resume through --out, and bad input (one stderr line, exit 2,
nothing written). Short windows (--duration 0.25, --trials 20) keep each call well under a second."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from tracking.cli.commands import main
from tracking.cli.mc import JSON_KEYS
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo import run_monte_carlo

SHORT = ["--duration", "0.25", "--trials", "20", "--no-progress"]
BASE = ["mc", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "3"] + SHORT
TIMING = {"wall_time_s", "compute_wall_time_s", "throughput_runs_per_s", "scheduler", "workers", "out",
          "computed_runs", "loaded_runs", "variance_computations"}


def test_json_keys_values_and_summary(tmp_path, capsys):
    path = tmp_path / "mc.json"
    assert main(BASE + ["--truth", "matched", "--seed", "4", "--json", str(path)]) == 0
    out = capsys.readouterr().out
    for word in ("ANEES", "ANIS", "RMSE", "sqrt PCRLB", "diverged", "throughput", "runs/s"):
        assert word in out
    doc = json.loads(path.read_text())
    assert set(JSON_KEYS) <= set(doc)
    assert (doc["scenario"], doc["method"], doc["filter"], doc["truth"], doc["runs"]) == \
        ("platoon", "rtof", "ekf", "matched", 3)
    cfg = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth="matched", duration=0.25, trials=20)
    ref = run_monte_carlo(cfg, 3, seed=4, progress=False).summary()
    for key in ("anees", "anis", "rmse_x", "rmse_y", "sqrt_pcrlb_x", "sqrt_pcrlb_y", "diverged"):
        assert doc[key] == ref[key], key
    for key in ("anees_interval", "anis_interval"):
        lo, hi = doc[key]
        assert lo < hi and [lo, hi] == ref[key]
    n = len(doc["t"])
    assert n == 50
    for key in ("nees", "nis", "rmse_x_t", "sqrt_pcrlb_x_t"):
        assert len(doc[key]) == n
        np.testing.assert_array_equal(np.array(doc[key], dtype=float), np.asarray(ref[key], dtype=float))
    assert isinstance(doc["diverged"], int)


def test_out_resumes_and_refuses_another_study(tmp_path, capsys):
    out = tmp_path / "study"
    j1, j2 = tmp_path / "a.json", tmp_path / "b.json"
    assert main(BASE + ["--out", str(out), "--json", str(j1)]) == 0
    assert "3 runs computed, 0 loaded" in capsys.readouterr().out
    assert main(BASE[:-len(SHORT)] + ["--runs", "5"] + SHORT + ["--out", str(out), "--json", str(j2)]) == 0
    assert "2 runs computed, 3 loaded" in capsys.readouterr().out
    a, b = json.loads(j1.read_text()), json.loads(j2.read_text())
    assert b["runs"] == 5 and b["nees"] != a["nees"]
    before = sorted(os.listdir(out))
    rc = main(BASE[:-len(SHORT)] + ["--duration", "0.25", "--trials", "30", "--no-progress", "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "trials (stored 20, requested 30)" in err[0]
    assert sorted(os.listdir(out)) == before


def _bad(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    return [
        (["--scenario", "highway"], "--scenario must be one of"),
        (["--method", "tdoa"], "unknown method 'tdoa'"),
        (["--filter", "kalman"], "--filter must be one of ekf, ukf, iekf, pf"),
        (["--noise", "medium"], "--noise must be one of low, high"),
        (["--truth", "random"], "--truth must be one of scenario, matched"),
        (["--runs", "0"], "--runs must be >= 1, got 0"),
        (["--workers", "0"], "--workers must be >= 1, got 0"),
        (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "not allowed with argument"),
        (["--out", str(f / "sub")], "cannot be created"),
        (["--json", str(tmp_path / "missing" / "x.json")], "does not exist"),
        (["--scenario", "join", "--method", "pdoa"], "not valid in --scenario join"),
        (["--scenario", "robot"], "not possible in --scenario robot"),
        (["--seed", "-1"], "--seed must be >= 0"),
        (["--runs", "two"], "invalid int value"),
        (["--bogus"], "unrecognized arguments"),
    ]


@pytest.mark.parametrize("case", range(15))
def test_bad_input_is_one_line_exit_2_nothing_written(case, tmp_path, capsys):
    extra, message = _bad(tmp_path)[case]
    out, js = tmp_path / "study", tmp_path / "out.json"
    argv = BASE + extra
    if "--out" not in extra:
        argv += ["--out", str(out)]
    if "--json" not in extra:
        argv += ["--json", str(js)]
    with pytest.raises(SystemExit) as exc:
        raise SystemExit(main(argv))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0], err
    assert not out.exists() and not js.exists()


def test_missing_required_option(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["mc", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf"])
    err = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(err) == 1 and "--runs" in err[0]


def test_unreachable_scheduler(tmp_path, capsys):
    js = tmp_path / "x.json"
    rc = main(BASE + ["--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "0.5", "--json", str(js)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "cannot connect" in err[0]
    assert not js.exists()


def test_help_lists_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["mc", "--help"])
    out = capsys.readouterr().out
    assert exc.value.code == 0
    for opt in ("--scenario", "--method", "--filter", "--runs", "--noise", "--truth", "--workers", "--scheduler",
                "--out", "--json", "--seed"):
        assert opt in out


@pytest.mark.slow
def test_workers_gives_the_serial_numbers(tmp_path, capsys):
    a, b = tmp_path / "serial.json", tmp_path / "dask.json"
    assert main(BASE + ["--truth", "matched", "--json", str(a)]) == 0
    assert main(BASE + ["--truth", "matched", "--workers", "2", "--json", str(b)]) == 0
    assert "local dask cluster (2 worker processes)" in capsys.readouterr().out
    da, db = json.loads(a.read_text()), json.loads(b.read_text())
    assert {k: v for k, v in da.items() if k not in TIMING} == {k: v for k, v in db.items() if k not in TIMING}


def test_robot_summary(tmp_path, capsys):
    js = tmp_path / "robot.json"
    assert main(["mc", "--scenario", "robot-3d", "--method", "rss", "--filter", "ukf", "--runs", "2",
                 "--duration", "0.25", "--no-progress", "--json", str(js)]) == 0
    out = capsys.readouterr().out
    assert "tracked point receiver" in out and "\nz " in out and "noise=signal-dependent" in out
    assert "trials=" not in out
    doc = json.loads(js.read_text())
    assert doc["tracked_point"] == "receiver" and doc["nx"] == 6 and set(JSON_KEYS) <= set(doc)
