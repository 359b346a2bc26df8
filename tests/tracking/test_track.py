"""tracking.track and ``vlp-track track``: a tracker on a measurement table, the round trip from ``vlp-track run
--measurements-out``, the refusal of bad files from the command line, and the truth-free checks (NIS, whiteness)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from tracking import StudyConfig, assert_consistent, read_measurements, run_study, track, write_measurements
from tracking.cli import main
from tracking.metrics.whiteness import whiteness_test
from tracking.studies.measurement_table import MeasurementFileError
from tracking.studies.track import run_with_table
from tracking.studies.variances import VarianceCache

KEYS = ("rmse_x", "rmse_y", "nees_mean", "nis_mean", "mean_sigma_x", "mean_sigma_y")


def close(a: dict, b: dict, keys=KEYS, rtol=1e-9) -> None:
    for k in keys:
        assert a[k] == pytest.approx(b[k], rel=rtol, abs=0, nan_ok=True), k


@pytest.mark.parametrize("settings", [
    dict(method="aoa2", scenario="join", filter="ukf"),
    # AoA1: correlated alpha / d_tr, the delayed state, the known input of a matched truth, the re-initiator's offsets
    dict(method="aoa1", scenario="join", truth="matched"),
    dict(method="rtof", dropout=0.1, outliers=0.02),
])
def test_track_reproduces_the_run(settings, tmp_path):
    config = StudyConfig(duration=0.5, **settings)
    result, table = run_with_table(config, cache=VarianceCache())
    # the run's own numbers (a private variance cache: other tests count the default cache's misses)
    assert np.array_equal(result.x_est, run_study(config, cache=VarianceCache()).x_est, equal_nan=True)
    back = track(write_measurements(table, tmp_path / "m.csv"), config.method)
    close(result.summary(), back.summary())
    np.testing.assert_allclose(back.x_est, result.x_est, rtol=1e-9, atol=1e-12)
    if not config.dropout:          # a dropout removes an observation from the table, not from the run's bounds
        # AoA1's snapshot FIM has condition numbers up to 1e10: its CRLB reproduces to ~1e-10 (measured 3e-10)
        close(result.summary(), back.summary(), [f"mean_sqrt_{b}_{a}" for b in ("crlb", "pcrlb") for a in "xy"],
              rtol=1e-7)
    assert back.n_gated == result.n_gated and back.n_updated == result.n_updated


def test_cli_round_trip_csv_and_parquet(tmp_path, capsys):
    run_json, m = tmp_path / "run.json", tmp_path / "m.csv"
    assert main(["run", "--no-rrd", "--duration", "0.5", "--json", str(run_json), "--measurements-out", str(m)]) == 0
    suffixes = [".csv"]
    try:
        import pyarrow  # noqa: F401
        suffixes.append(".parquet")
        write_measurements(read_measurements(m), tmp_path / "m.parquet")
    except ImportError:
        pass
    ran = json.loads(run_json.read_text())
    for suffix in suffixes:
        out = tmp_path / f"track{suffix}.json"
        assert main(["track", "--measurements", str(tmp_path / f"m{suffix}"), "--method", "rtof", "--no-rrd",
                     "--json", str(out)]) == 0
        doc = json.loads(out.read_text())
        close(ran, doc)
        assert doc["whiteness"]["rho"] == pytest.approx(ran["whiteness"]["rho"], rel=1e-9)
        assert set(ran) <= set(doc)
    assert "whiteness" in capsys.readouterr().out


def _rows(path):
    lines = path.read_text().splitlines()
    head = [ln for ln in lines if ln.startswith("#")]
    body = [ln.split(",") for ln in lines if not ln.startswith("#")]
    return head, body


def _write(path, head, body):
    path.write_text("\n".join(head + [",".join(r) for r in body]) + "\n")
    return path


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    path = tmp_path_factory.mktemp("track") / "rtof.csv"
    _, table = run_with_table(StudyConfig(method="rtof", duration=0.2), cache=VarianceCache())
    return write_measurements(table, path)


def _broken(written, tmp_path, edit):
    head, body = _rows(written)
    edit(body)
    return _write(tmp_path / "bad.csv", head, body)


def _drop_column(body, name="d12"):
    j = body[0].index(name)
    for r in body:
        del r[j]


@pytest.mark.parametrize("edit, words", [
    (_drop_column, ["missing column", "d12"]),
    (lambda b: b[6].__setitem__(0, b[4][0]), ["column 't'", "row 6", "does not increase"]),
    (lambda b: b[8].__setitem__(0, repr(float(b[8][0]) + 1e-3)), ["column 't'", "row 8", "rate"]),
    (lambda b: b[10].__setitem__(b[0].index("d11_var"), "0"), ["column 'd11_var'", "row 10", "> 0"]),
    (lambda b: b[3].__setitem__(b[0].index("d21"), "x"), ["column 'd21'", "row 3", "not a number"]),
])
def test_bad_files_exit_2_with_one_line(written, tmp_path, capsys, edit, words):
    bad = _broken(written, tmp_path, edit)
    assert main(["track", "--measurements", str(bad), "--method", "rtof", "--no-rrd"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and str(bad) in err
    for w in words:
        assert w in err


def test_nan_measurement_is_an_invalid_observation(written, tmp_path, capsys):
    bad = _broken(written, tmp_path, lambda b: b[5].__setitem__(b[0].index("d11"), "nan"))
    assert main(["track", "--measurements", str(bad), "--method", "rtof", "--no-rrd"]) == 0
    result = track(bad, "rtof")
    assert result.nis_dof[4] == 3 and result.n_partial == 1


def test_wrong_method_and_robot_are_refused(written, tmp_path, capsys):
    assert main(["track", "--measurements", str(written), "--method", "aoa2", "--no-rrd"]) == 2
    assert "does not match the file's method 'rtof'" in capsys.readouterr().err
    assert main(["run", "--scenario", "robot", "--no-rrd", "--measurements-out", str(tmp_path / "r.csv")]) == 2
    assert "vehicle runs" in capsys.readouterr().err
    assert not (tmp_path / "r.csv").exists()


def test_truth_free_track_reports_nis_and_whiteness(written, tmp_path, capsys):
    head, body = _rows(written)
    keep = [j for j, c in enumerate(body[0]) if not c.startswith("true_")]
    path = _write(tmp_path / "no-truth.csv", head, [[r[j] for j in keep] for r in body])
    out = tmp_path / "t.json"
    assert main(["track", "--measurements", str(path), "--method", "rtof", "--no-rrd", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["rmse_x"] is None and doc["nees_mean"] is None and np.isfinite(doc["nis_mean"])     # NaN: null
    assert set(doc["whiteness"]) >= {"lags", "rho", "bound", "passed"}
    assert "truth-free" in capsys.readouterr().out


def _weaker_q(table, factor):
    process = {**table.metadata["process"]}
    for k in ("q_long", "q_lat", "q_yaw"):
        process[k] *= factor
    return dataclasses.replace(table, metadata={**table.metadata, "process": process})


@pytest.fixture(scope="module")
def matched_tables():
    config = StudyConfig(method="rtof", truth="matched", duration=1.0)
    return [run_with_table(config, seed=s, cache=VarianceCache(), truth=False)[1]
            for s in np.random.SeedSequence(0).spawn(6)]


def test_truth_free_assert_consistent(matched_tables):
    report = assert_consistent([track(t, "rtof") for t in matched_tables])
    names = [s.name for s in report.statistics]
    assert names[0] == "time-averaged ANIS" and names[1].startswith("whiteness")
    assert any("ANEES" in u for u in report.untested) and any("RMSE" in u for u in report.untested)
    assert "not tested" in str(report)


def test_whiteness_catches_a_filter_with_q_too_small(matched_tables):
    good = np.stack([track(t, "rtof").whitened for t in matched_tables])
    broken = [track(_weaker_q(t, 0.01), "rtof") for t in matched_tables]
    assert whiteness_test(good).white
    w = whiteness_test(np.stack([r.whitened for r in broken]))
    assert not w.white and w.rho[0] > 0        # the estimate lags the truth: positively correlated innovations
    with pytest.raises(AssertionError, match="whiteness"):
        assert_consistent(broken)


def test_mc_pools_the_whiteness_of_its_runs(tmp_path):
    from tracking import run_monte_carlo
    from tracking.studies.montecarlo.records import RunRecord

    config = StudyConfig(method="rtof", truth="matched", duration=0.5)
    study = run_monte_carlo(config, 3, seed=4, progress=False, cache=VarianceCache())
    runs = [run_study(config, seed=s, cache=VarianceCache()) for s in np.random.SeedSequence(4).spawn(3)]
    direct = whiteness_test(np.stack([r.whitened for r in runs]))
    pooled = study.summary()["whiteness"]
    assert pooled["rho"] == pytest.approx(direct.rho.tolist(), rel=1e-9) and pooled["pairs"] == direct.pairs.tolist()
    assert pooled["passed"] == direct.white
    # a run file keeps the sums; one written before them still loads (without: no pooled whiteness)
    rec = study.records[0]
    back, _ = RunRecord.from_npz_bytes(rec.to_npz_bytes({"index": 0}))
    assert back.whiteness_sums == rec.whiteness_sums and len(rec.whiteness_sums) == 4
    old, _ = RunRecord.from_npz_bytes(dataclasses.replace(rec, whiteness_sums=()).to_npz_bytes({"index": 0}))
    assert old.whiteness_sums == ()


@pytest.mark.parametrize("path, words", [("/dev/null", "is not a regular file"), ("{tmp}", "is not a regular file"),
                                         ("{tmp}/absent.csv", "no such file")])
def test_a_measurements_path_that_is_not_a_file_is_one_line(tmp_path, capsys, path, words):
    path = path.format(tmp=tmp_path)
    assert main(["track", "--measurements", path, "--method", "rtof", "--no-rrd"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and words in err and path in err
    with pytest.raises(MeasurementFileError, match=words):
        read_measurements(path)
