"""Parameters on the command line: ``--q-long/--q-lat/--q-yaw`` and ``--set NAME=VALUE`` change the run and the
Monte Carlo study's identity; ``scenario NAME --params`` lists the parameters; ``--set no_such=1`` is exit 2 listing
the valid names; ``bounds`` works for the robot, ``--noise`` defaulting to the platform's."""

from __future__ import annotations

import json

import numpy as np
import pytest

import scenarios
from tracking.cli.commands import main
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo.identity import config_hash
from tracking.studies.robot_bounds import robot_bound_sweep
from tracking.studies.tracked_run import run_study

RUN = ["run", "--no-rrd", "--duration", "0.5"]


def _json(argv, tmp_path, name):
    path = tmp_path / f"{name}.json"
    assert main(argv + ["--json", str(path)]) == 0
    return json.loads(path.read_text())


def test_q_and_set_change_the_run(tmp_path):
    default = _json(RUN, tmp_path, "default")
    changed = _json(RUN + ["--q-long", "4", "--set", "ego_speed=20"], tmp_path, "changed")
    assert changed["rmse_x"] != default["rmse_x"] and changed["nees_mean"] != default["nees_mean"]
    ref = run_study(StudyConfig(duration=0.5, start="valid", q_long=4.0, scenario_overrides={"ego_speed": 20.0}))
    assert changed["rmse_x"] == pytest.approx(ref.summary()["rmse_x"], rel=1e-12)
    # each option alone changes it too (the ego speed alone does not: the platoon's relative motion is the same)
    for extra in (["--q-long", "4"], ["--set", "gap_end=10"], ["--q-lat", "0.5"], ["--q-yaw", "0.1"]):
        assert _json(RUN + extra, tmp_path, "one")["rmse_x"] != default["rmse_x"], extra


def test_the_options_are_part_of_the_study_identity():
    base = StudyConfig(duration=0.5)
    hashes = {config_hash(c, 0) for c in (base, base.with_(q_long=4.0), base.with_(q_lat=0.5), base.with_(q_yaw=0.1),
                                          base.with_(scenario_overrides={"ego_speed": 20.0}))}
    assert len(hashes) == 5


def test_mc_takes_them(tmp_path):
    args = ["mc", "--no-progress", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "2",
            "--duration", "0.25", "--trials", "20"]
    a = _json(args, tmp_path, "a")
    b = _json(args + ["--q-lat", "0.5", "--set", "gap_end=10"], tmp_path, "b")
    assert a["config_hash"] != b["config_hash"] and a["anees"] != b["anees"]


@pytest.mark.parametrize("argv", [
    RUN + ["--set", "no_such=1"],
    ["mc", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "2", "--set", "no_such=1"],
    ["bounds", "--scenario", "platoon", "--method", "rtof", "--set", "no_such=1"],
    ["scenario", "platoon", "--set", "no_such=1"],
])
def test_an_unknown_parameter_is_exit_2_listing_the_valid_names(argv, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no parameter 'no_such'" in err[0]
    assert all(name in err[0] for name in ("ego_speed", "gap_start", "gap_end", "L", "D"))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(("argv", "match"), [
    (RUN + ["--set", "ego_speed=-1"], "ego_speed must be finite and > 0"),
    (RUN + ["--set", "ego_speed"], "NAME=VALUE"),
    (RUN + ["--set", "ego_speed=fast"], "ego_speed must be a finite number"),
    (["run", "--scenario", "robot", "--set", "layout=1"], "not settable from the command line"),
    (RUN + ["--q-long", "-1"], "--q-long"),
])
def test_a_bad_value_is_exit_2(argv, match, capsys):
    try:
        rc = main(argv)
    except SystemExit as exc:           # argparse's own usage errors (a type= refusal) exit from the parser
        rc = exc.code
    assert rc == 2
    assert match in capsys.readouterr().err


def test_scenario_params_lists_units_and_ranges(capsys, tmp_path):
    for name in scenarios.names():
        table = scenarios.parameter_table(name)
        assert [p.name for p in table] == list(scenarios.parameters(name))
        assert main(["scenario", name, "--params"]) == 0
        out = capsys.readouterr().out
        for p in table:
            assert p.name in out and p.valid in out
    path = tmp_path / "p.json"
    assert main(["scenario", "platoon", "--params", "--json", str(path)]) == 0
    doc = json.loads(path.read_text())
    ego = next(p for p in doc["parameters"] if p["name"] == "ego_speed")
    assert ego["unit"] == "m/s" and ego["default"] == pytest.approx(100 / 3.6) and ego["valid"] == "> 0"


def test_scenario_set_changes_the_scenario(capsys):
    assert main(["scenario", "platoon", "--set", "gap_end=10"]) == 0
    assert "5.000 .. 10.000 m" in capsys.readouterr().out


@pytest.mark.parametrize(("scenario", "noise"), [("robot", None), ("robot-3d", "constant")])
def test_bounds_for_the_robot(tmp_path, scenario, noise):
    args = ["bounds", "--scenario", scenario, "--method", "rss", "--set", "duration=3"]
    doc = _json(args + ([] if noise is None else ["--noise", noise]), tmp_path, "rb")
    assert doc["noise"] == (noise or "signal-dependent")
    ref = robot_bound_sweep(scenarios.get(scenario, duration=3.0), noise)
    assert doc["axes"] == list(ref.axes) and len(doc["t"]) == 601
    for i, ax in enumerate(ref.axes):
        np.testing.assert_allclose(doc[f"sqrt_crlb_{ax}"], ref.sqrt_crlb[:, i], rtol=1e-12)
    assert all(doc["valid"])


def test_the_robot_bound_is_the_robot_runs(tmp_path):
    doc = _json(["bounds", "--scenario", "robot", "--method", "rss"], tmp_path, "rb")
    run = run_study(StudyConfig(scenario="robot", method="rss", duration=0.5))
    n = run.n_steps
    np.testing.assert_allclose(doc["sqrt_crlb_x"][:n], run.sqrt_crlb_x, rtol=1e-12)


@pytest.mark.parametrize(("argv", "match"), [
    (["bounds", "--scenario", "robot", "--method", "rtof"], "use rss"),
    (["bounds", "--scenario", "platoon", "--method", "rss"], "use pdoa"),
    (["bounds", "--scenario", "robot", "--method", "rss", "--noise", "low"], "signal-dependent, constant"),
    (["bounds", "--scenario", "robot", "--method", "rss", "--png", "x.png"], "--png"),
])
def test_bounds_refuses_a_method_or_noise_of_the_other_platform(argv, match, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert match in capsys.readouterr().err
