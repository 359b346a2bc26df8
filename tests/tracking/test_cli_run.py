"""``vlp-track run``: the default run (summary, JSON keys, recording), every method / fusion / filter / scenario,
and bad input (exit 2, one stderr line, nothing written, nothing computed).

Most cases call ``tracking.cli.commands.main`` in-process (fast); one runs the console entry point in a subprocess to
see exit status and stderr exactly as a shell does. The matrix uses ``--duration`` windows and few variance trials in
the default run; the full-length matrix is marked ``slow``.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from scenarios.registry import get
from tracking import cli
from tracking.cli import run as run_cmd
from tracking.cli import run_summary
from tracking.methods.registry import check_scenario
from tracking.studies.vehicle_run import valid_windows

KEYS = ("scenario", "method", "noise", "filter", "seed", "n_steps", "rate_hz", "rmse_x", "rmse_y", "mean_sigma_x",
        "mean_sigma_y", "mean_sqrt_crlb_x", "mean_sqrt_crlb_y", "nees_mean", "nis_mean", "invalid_steps", "rrd")

VEHICLE_SCENARIOS = ("platoon", "join", "lane-change")
METHODS = ("pdoa", "rtof", "aoa2", "aoa1", "rtof+aoa2", "pdoa+aoa2", "rtof+aoa1")


def valid_pairs():
    for sc in VEHICLE_SCENARIOS:
        for m in METHODS:
            if check_scenario(m, sc)[0]:
                yield sc, m


@pytest.fixture(autouse=True)
def _no_analytics(monkeypatch):
    monkeypatch.setenv("RERUN_ANALYTICS", "off")


def vlp_run(*args) -> int:
    return cli.main(["run", *args])


def test_default_run_prints_the_summary_and_writes_the_recording(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert vlp_run("--json", "out.json") == 0
    out, err = capsys.readouterr()
    assert err == ""
    doc = json.loads((tmp_path / "out.json").read_text())
    assert set(KEYS) <= set(doc)
    assert (doc["scenario"], doc["method"], doc["noise"], doc["filter"], doc["seed"]) == \
        ("platoon", "rtof", "low", "ekf", 0)
    sc = get("platoon")
    assert doc["rate_hz"] == sc.rate_hz == 200.0
    # one step per sample of the scenario: n_steps / rate = duration + the step at t = 0
    assert doc["n_steps"] == sc.n_steps
    assert math.isclose((doc["n_steps"] - 1) / doc["rate_hz"], sc.duration, rel_tol=1e-12)
    for k in ("rmse_x", "rmse_y", "mean_sigma_x", "mean_sigma_y", "mean_sqrt_crlb_x", "mean_sqrt_crlb_y",
              "nees_mean", "nis_mean"):
        assert isinstance(doc[k], float) and math.isfinite(doc[k]) and doc[k] > 0, k
    # cm-level tracking of TX1 at 5-18 m with RToF (000 Fig. 4): RMSE between the filter's σ scale and 1 m
    assert doc["rmse_x"] < 1.0 and doc["rmse_y"] < 1.0
    assert doc["invalid_steps"] == 0
    lo, hi = doc["nis_interval"]
    assert 0 < lo < hi and doc["confidence"] == 0.95
    rrd = tmp_path / "vlp-track-run.rrd"
    assert doc["rrd"] == "vlp-track-run.rrd" and rrd.stat().st_size > 0
    for word in ("RMSE", "mean σ", "mean √CRLB", "mean √PCRLB", "NEES", "NIS", "95 %", "invalid", "predict-only",
                 "gated", "real time", "wall time"):
        assert word in out, word
    assert f"open it with: rerun {rrd.resolve()}" in out
    # the table's numbers are the JSON's (cm)
    row_x = next(line for line in out.splitlines() if line.startswith("x "))
    assert float(row_x.split()[1]) == pytest.approx(100 * doc["rmse_x"], abs=5e-4)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json", "vlp-track-run.rrd"]


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("scenario,method", list(valid_pairs()))
def test_every_method_fusion_filter_and_scenario(tmp_path, capsys, scenario, method, kind):
    js, rrd = tmp_path / "s.json", tmp_path / "r.rrd"
    rc = vlp_run("--scenario", scenario, "--method", method, "--filter", kind, "--duration", "0.3", "--trials",
                 "8", "--noise", "high" if kind == "ukf" else "low", "--rrd", str(rrd), "--json", str(js))
    out, err = capsys.readouterr()
    assert rc == 0, err
    doc = json.loads(js.read_text())
    assert (doc["scenario"], doc["method"], doc["filter"]) == (scenario, method, kind)
    assert doc["n_steps"] == round(0.3 * 200)
    assert math.isfinite(doc["rmse_x"]) and math.isfinite(doc["rmse_y"])
    assert doc["rrd"] == str(rrd) and rrd.stat().st_size > 0


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("scenario", ["robot", "robot-loop", "robot-3d"])
def test_robot_runs_with_the_simo_rss_tracker(tmp_path, capsys, scenario, kind):
    js, rrd = tmp_path / "s.json", tmp_path / "r.rrd"
    rc = vlp_run("--scenario", scenario, "--filter", kind, "--duration", "0.3", "--rrd", str(rrd), "--json", str(js))
    out, err = capsys.readouterr()
    assert rc == 0, err
    doc = json.loads(js.read_text())
    assert set(KEYS) <= set(doc)
    assert (doc["scenario"], doc["method"], doc["filter"]) == (scenario, "rss", kind)
    assert doc["n_steps"] == round(0.3 * 200)
    assert math.isfinite(doc["rmse_x"]) and math.isfinite(doc["rmse_y"])
    assert "tracked point receiver" in out
    three = scenario == "robot-3d"
    assert ("rmse_z" in doc) == three and (any(line.startswith("z ") for line in out.splitlines()) == three)
    assert rrd.stat().st_size > 0


def test_robot_ignores_vehicle_trials_and_refuses_vehicle_noise(tmp_path, capsys):
    assert vlp_run("--scenario", "robot", "--trials", "5", "--duration", "0.1", "--no-rrd") == 0
    out, _ = capsys.readouterr()
    assert "note: --trials does not apply" in out and "noise=signal-dependent" in out
    assert vlp_run("--scenario", "robot", "--noise", "high", "--duration", "0.1", "--no-rrd") == 2
    assert "--noise must be one of signal-dependent, constant" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("scenario", ["robot", "robot-loop", "robot-3d"])
def test_full_length_robot(tmp_path, capsys, scenario, kind):
    js = tmp_path / "s.json"
    rc = vlp_run("--scenario", scenario, "--filter", kind, "--rrd", str(tmp_path / "r.rrd"), "--json", str(js))
    out, err = capsys.readouterr()
    assert rc == 0, err
    doc = json.loads(js.read_text())
    assert doc["n_steps"] == get(scenario).n_steps
    assert math.isfinite(doc["rmse_x"]) and math.isfinite(doc["rmse_y"])
    assert_divergence_reported(doc, out)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("scenario,method", list(valid_pairs()))
def test_full_length_matrix(tmp_path, capsys, scenario, method, kind):
    js = tmp_path / "s.json"
    for noise in ("low", "high"):
        rc = vlp_run("--scenario", scenario, "--method", method, "--filter", kind, "--noise", noise,
                     "--rrd", str(tmp_path / "r.rrd"), "--json", str(js))
        out, err = capsys.readouterr()
        assert rc == 0, err
        doc = json.loads(js.read_text())
        # tracking starts at the first step where the method is valid (--start valid) and runs to the end
        sc = get(scenario)
        t0 = valid_windows(scenario, method, noise)[0][0]
        assert doc["n_steps"] == sc.n_steps - int(np.searchsorted(sc.t, t0 - 1e-9))
        assert math.isfinite(doc["rmse_x"]) and math.isfinite(doc["rmse_y"])
        assert_divergence_reported(doc, out)


def assert_divergence_reported(doc, out):
    """A diverged filter is reported (issue 5: "detected and reported, not hidden"), in the JSON and the table."""
    if doc["diverged"]:
        assert doc["divergence_step"] >= 0 and doc["divergence_reason"]
        assert f"diverged: yes, at step {doc['divergence_step']} ({doc['divergence_reason']})" in out
    else:
        assert doc["divergence_step"] == -1 and "diverged: no" in out


@pytest.mark.parametrize("scenario,method", [("join", "pdoa"), ("lane-change", "pdoa"), ("lane-change", "aoa1")])
def test_allow_invalid_runs_outside_the_assumptions_and_says_so(tmp_path, capsys, scenario, method):
    js = tmp_path / "s.json"
    rc = vlp_run("--scenario", scenario, "--method", method, "--allow-invalid", "--duration", "0.2", "--trials", "8",
                 "--no-rrd", "--json", str(js))
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert "allowed outside its assumptions" in out
    doc = json.loads(js.read_text())
    assert doc["rrd"] is None and doc["method"] == method
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.json"]


def test_matched_truth_and_seed(tmp_path, capsys):
    docs = []
    for seed in ("3", "3", "4"):
        js = tmp_path / f"m{len(docs)}.json"
        assert vlp_run("--truth", "matched", "--seed", seed, "--duration", "0.5", "--trials", "8", "--no-rrd",
                       "--json", str(js)) == 0
        docs.append(json.loads(js.read_text()))
    capsys.readouterr()
    assert docs[0]["truth"] == "matched" and docs[0]["seed"] == 3
    assert docs[0]["rmse_x"] == docs[1]["rmse_x"] and docs[0]["rmse_x"] != docs[2]["rmse_x"]


def test_spawn_without_a_display_warns_and_keeps_the_run(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    rrd = tmp_path / "r.rrd"
    assert vlp_run("--spawn", "--duration", "0.2", "--trials", "8", "--rrd", str(rrd)) == 0
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "warning" in lines[0] and "no display" in lines[0] and str(rrd) in lines[0]
    assert rrd.stat().st_size > 0


def test_json_keys_are_exactly_documented():
    assert run_summary.JSON_KEYS == KEYS


# ---------------------------------------------------------------------------------------------------------------
# bad input


BAD = [
    (["--scenario", "highway"], ["platoon", "join", "lane-change", "robot", "robot-loop", "robot-3d"]),
    (["--method", "lidar"], ["pdoa", "rtof", "aoa2", "aoa1", "rss"]),
    (["--method", "rtof+lidar"], ["pdoa", "rtof", "aoa2", "aoa1"]),
    (["--method", "rtof+rtof"], ["distinct"]),
    (["--filter", "kalman"], ["ekf", "ukf", "pf"]),
    (["--noise", "medium"], ["low", "high"]),
    (["--truth", "oracle"], ["scenario", "matched"]),
    (["--scenario", "join", "--method", "pdoa"], ["parallel", "--allow-invalid"]),
    (["--scenario", "lane-change", "--method", "pdoa"], ["parallel", "--allow-invalid"]),
    (["--scenario", "lane-change", "--method", "aoa1"], ["constant relative heading", "--allow-invalid"]),
    (["--scenario", "lane-change", "--method", "rtof+aoa1"], ["aoa1", "--allow-invalid"]),
    (["--method", "rss"], ["robot"]),
    (["--scenario", "robot", "--method", "rtof"], ["rss"]),
    (["--scenario", "robot-3d", "--method", "rss+aoa2"], ["rss"]),
    (["--trials", "1"], ["--trials", ">= 4"]),
    (["--seed", "-1"], ["--seed"]),
    (["--duration", "0"], ["--duration"]),
    (["--n-sigma", "0"], ["--n-sigma"]),
    (["--rrd", "nodir/x.rrd"], ["does not exist"]),
    (["--json", "nodir/x.json"], ["does not exist"]),
    (["--json", "."], ["directory"]),
    (["--rrd", "same.out", "--json", "same.out"], ["same file"]),
    (["--no-rrd", "--spawn"], ["--spawn"]),
    (["--no-rrd", "--rrd", "x.rrd"], ["--no-rrd"]),
    (["--seed", "abc"], ["--seed", "abc"]),
    (["--bogus"], ["--bogus"]),
]


@pytest.mark.parametrize("args,words", BAD, ids=[" ".join(a) for a, _ in BAD])
def test_bad_input_is_one_line_exit_2_and_no_work(tmp_path, monkeypatch, capsys, args, words):
    monkeypatch.chdir(tmp_path)
    called = []

    def spy(*a, **k):
        called.append(1)
        raise AssertionError("the study must not start on bad input")

    monkeypatch.setattr("tracking.cli.run.run_study", spy)
    try:
        rc = vlp_run(*args)
    except SystemExit as exc:          # argparse's own errors
        rc = exc.code
    out, err = capsys.readouterr()
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("vlp-track run: error:")
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert not called
    assert list(tmp_path.iterdir()) == []


def test_bad_input_from_the_shell(tmp_path):
    env = {**os.environ, "RERUN_ANALYTICS": "off"}
    out = subprocess.run([sys.executable, "-m", "tracking.cli", "run", "--scenario", "join", "--method", "pdoa"],
                         capture_output=True, text=True, cwd=tmp_path, timeout=300, env=env)
    assert out.returncode == 2
    assert len(out.stderr.strip().splitlines()) == 1 and "--allow-invalid" in out.stderr
    assert out.stdout == "" and list(tmp_path.iterdir()) == []


def test_help_lists_every_option(capsys):
    with pytest.raises(SystemExit) as exc:
        vlp_run("--help")
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for opt in ("--scenario", "--method", "--noise", "--filter", "--seed", "--rrd", "--spawn", "--json", "--no-rrd",
                "--allow-invalid", "--truth", "--trials", "--duration", "rtof+aoa2", "rerun PATH"):
        assert opt in text, opt


def test_consistency_summary_matches_scipy(tmp_path):
    """The per-step fraction inside the χ² interval, recomputed independently."""
    from scipy.stats import chi2

    from tracking.studies.config import StudyConfig
    from tracking.studies.tracked_run import run_study
    r = run_study(StudyConfig(duration=0.5, trials=8))
    c = run_cmd.consistency(r, 0.9)
    ok = np.isfinite(r.nis) & (r.nis_dof > 0)
    lo, hi = chi2.ppf(0.05, r.nis_dof[ok]), chi2.ppf(0.95, r.nis_dof[ok])
    assert c["nis"]["fraction_inside"] == pytest.approx(np.mean((r.nis[ok] >= lo) & (r.nis[ok] <= hi)))
    assert c["nis"]["mean"] == pytest.approx(np.mean(r.nis[ok]))
    dof = r.nis_dof[ok].sum()
    assert c["nis"]["interval"] == pytest.approx([chi2.ppf(0.05, dof) / ok.sum(), chi2.ppf(0.95, dof) / ok.sum()])


def _fake_viewer(tmp_path, body: str):
    exe = tmp_path / "fake-rerun"
    exe.write_text(f"#!/bin/sh\n{body}\n")
    exe.chmod(0o755)
    return str(exe)


def test_spawn_reports_a_viewer_that_fails_at_once(tmp_path, monkeypatch):
    monkeypatch.setenv("DISPLAY", ":0")
    exe = _fake_viewer(tmp_path, "echo 'error: failed to open the display' >&2; exit 1")
    monkeypatch.setattr(run_cmd, "rerun_executable", lambda: exe)
    warning = run_cmd.spawn_viewer(tmp_path / "x.rrd", wait=5.0)
    assert warning is not None and "failed to open the display" in warning and "rerun " in warning


def test_spawn_leaves_a_running_viewer_alone(tmp_path, monkeypatch):
    monkeypatch.setenv("DISPLAY", ":0")
    marker = tmp_path / "args"
    exe = _fake_viewer(tmp_path, f'echo "$@" > {marker}; sleep 2')   # ends by itself
    monkeypatch.setattr(run_cmd, "rerun_executable", lambda: exe)
    assert run_cmd.spawn_viewer(tmp_path / "x.rrd", wait=0.5) is None
    import time
    deadline = time.monotonic() + 10
    while not (marker.exists() and marker.read_text().strip()) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert marker.read_text().strip() == str(tmp_path / "x.rrd")


def test_rerun_executable_is_this_environments():
    exe = run_cmd.rerun_executable()
    assert exe is not None and os.access(exe, os.X_OK)
