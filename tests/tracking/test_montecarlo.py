"""Monte Carlo runner (tracking.studies.montecarlo): same numbers serial or on Dask, resume, refusal, aggregates.

Short windows (0.25 s = 50 steps at 200 Hz) and K = 20 variance trials keep a run at ~10-20 ms; the Dask tests share
one module-scoped local cluster of 2 single-threaded worker processes (started once, ~4 s).
"""

from __future__ import annotations

import json
import logging
import os
import socket

import numpy as np
import pytest
from distributed import LocalCluster
from scipy.stats import chi2

from tracking.errors import TrackingError
from tracking.studies import platforms
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo import (
    FORMAT_VERSION,
    MANIFEST,
    Aggregates,
    RunRecord,
    aggregate_runs,
    compute_run,
    config_hash,
    run_monte_carlo,
)
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache

CFG = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth="scenario", duration=0.25, trials=20)
MATCHED = CFG.with_(truth="matched", filter="ukf")
ROBOT = StudyConfig(scenario="robot", method="rss", filter="ekf", truth="matched", duration=0.25)


@pytest.fixture(scope="module")
def cluster():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      scheduler_kwargs={"dashboard_address": ":0"}, silence_logs=logging.ERROR) as c:
        yield c


def assert_same(a, b):
    """Bitwise equality of two studies: every run's arrays and every aggregate."""
    assert a.runs == b.runs
    for ra, rb in zip(a.records, b.records):
        assert ra.arrays_equal(rb), f"run {ra.index} differs"
    for name in Aggregates.__dataclass_fields__:
        va, vb = getattr(a.aggregates, name), getattr(b.aggregates, name)
        if isinstance(va, np.ndarray):
            assert va.dtype == vb.dtype and va.tobytes() == vb.tobytes(), name
        elif isinstance(va, float):
            assert va == vb or (np.isnan(va) and np.isnan(vb)), name
        elif hasattr(va, "ratio"):                          # Efficiency
            assert va.ratio == vb.ratio and va.rmse.tobytes() == vb.rmse.tobytes(), name
        else:
            assert va == vb, name


def listing(path):
    return {p: (os.stat(os.path.join(path, p)).st_mtime_ns, os.stat(os.path.join(path, p)).st_size)
            for p in sorted(os.listdir(path))}


# ---------------------------------------------------------------------------------------------------------------
# same seed, same numbers


@pytest.mark.parametrize("config", [CFG, MATCHED, ROBOT], ids=["scenario-ekf", "matched-ukf", "robot-ekf"])
def test_serial_equals_two_dask_workers(config, cluster):
    serial = run_monte_carlo(config, 6, seed=11, progress=False, cache=VarianceCache())
    dask = run_monte_carlo(config, 6, seed=11, scheduler=cluster.scheduler_address, progress=False)
    assert_same(serial, dask)
    assert serial.scheduler == "serial" and dask.scheduler.startswith("dask scheduler")
    assert dask.workers == 2
    here = f"{socket.gethostname()}:{os.getpid()}"
    assert {r.worker for r in serial.records} == {here}
    assert len({r.worker for r in dask.records}) == 2 and here not in {r.worker for r in dask.records}
    assert dask.computed == serial.computed == tuple(range(6))
    # shared variances (scenario truth) are drawn once in both; matched ones at each run's own truth; the
    # robot's are analytic
    expected = 0 if config.method == "rss" else 1 if config.truth == "scenario" else 6
    assert serial.variance_computations == dask.variance_computations == expected


def test_per_worker_memo_draws_at_most_once_per_worker(cluster):
    cfg = CFG.with_(variance_seed=5)          # a key no earlier test put into the workers' memos
    memo = run_monte_carlo(cfg, 8, seed=2, scheduler=cluster.scheduler_address, progress=False,
                           broadcast_variances=False)
    serial = run_monte_carlo(cfg, 8, seed=2, progress=False, cache=VarianceCache())
    assert_same(memo, serial)
    assert 1 <= memo.variance_computations <= 2


def test_local_cluster_from_workers():
    serial = run_monte_carlo(CFG, 4, seed=3, progress=False)
    local = run_monte_carlo(CFG, 4, seed=3, workers=2, progress=False)
    assert_same(serial, local)
    assert local.scheduler == "local dask cluster (2 worker processes)" and local.workers == 2


def test_run_i_uses_child_i_of_one_seed_sequence():
    cache = VarianceCache()
    res = run_monte_carlo(CFG, 4, seed=7, progress=False, cache=cache)
    children = np.random.SeedSequence(7).spawn(4)
    for i in (0, 3):
        direct = run_study(CFG, children[i], cache=cache)      # alone: single-state linearisations, to rounding
        rec = res.records[i]
        assert rec.index == i
        np.testing.assert_allclose(rec.nees, direct.nees, rtol=1e-9)
        np.testing.assert_allclose(rec.error_x, direct.error_x, rtol=1e-9, atol=1e-12)
        assert rec.arrays_equal(compute_run(CFG, children[i], i, cache))
    # the first k runs of a longer study are the runs of the shorter one
    short = run_monte_carlo(CFG, 2, seed=7, progress=False, cache=cache)
    assert all(a.arrays_equal(b) for a, b in zip(short.records, res.records[:2]))
    other = run_monte_carlo(CFG, 2, seed=8, progress=False, cache=cache)
    assert other.records[0].nees.tobytes() != res.records[0].nees.tobytes()


# ---------------------------------------------------------------------------------------------------------------
# saved runs and resuming


@pytest.fixture
def counted(monkeypatch):
    """Counts the runs prepared (the chunks look the function up at call time)."""
    calls = []
    real = platforms.prepare_vehicle_run

    def spy(config, seed=None, *args, **kw):
        calls.append(tuple(seed.spawn_key))
        return real(config, seed, *args, **kw)

    monkeypatch.setattr(platforms, "prepare_vehicle_run", spy)
    return calls


def test_resume_computes_only_missing_runs(tmp_path, counted):
    d = tmp_path / "study"
    full = run_monte_carlo(CFG, 7, seed=5, progress=False)
    counted.clear()
    first = run_monte_carlo(CFG, 3, seed=5, out_dir=d, progress=False)
    assert first.computed == (0, 1, 2) and first.loaded == () and len(counted) == 3
    counted.clear()
    second = run_monte_carlo(CFG, 7, seed=5, out_dir=d, progress=False)
    assert second.loaded == (0, 1, 2) and second.computed == (3, 4, 5, 6)
    assert sorted(counted) == [(3,), (4,), (5,), (6,)]
    assert_same(second, full)
    # a lost run file is recomputed, and only that one
    (d / "run-000004.npz").unlink()
    counted.clear()
    third = run_monte_carlo(CFG, 7, seed=5, out_dir=d, progress=False)
    assert third.computed == (4,) and counted == [(4,)]
    assert_same(third, full)
    # nothing missing: nothing computed; fewer runs use the first ones
    counted.clear()
    again = run_monte_carlo(CFG, 7, seed=5, out_dir=d, progress=False)
    fewer = run_monte_carlo(CFG, 4, seed=5, out_dir=d, progress=False)
    assert counted == [] and again.computed == () and fewer.loaded == (0, 1, 2, 3)
    assert_same(fewer, run_monte_carlo(CFG, 4, seed=5, progress=False))


def test_interrupted_study_keeps_finished_runs(tmp_path, monkeypatch):
    d = tmp_path / "study"
    real = platforms.prepare_vehicle_run
    calls = []

    def interrupted(config, seed=None, *args, **kw):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(seed)
        return real(config, seed, *args, **kw)

    monkeypatch.setattr(platforms, "prepare_vehicle_run", interrupted)
    with pytest.raises(KeyboardInterrupt):                  # chunks of one run: each is saved as it finishes
        run_monte_carlo(MATCHED, 5, seed=9, out_dir=d, progress=False, chunk_runs=1)
    files = sorted(p for p in os.listdir(d) if not p.startswith("variances"))
    assert files == ["run-000000.npz", "run-000001.npz", MANIFEST]       # no partial file either
    monkeypatch.setattr(platforms, "prepare_vehicle_run", real)
    resumed = run_monte_carlo(MATCHED, 5, seed=9, out_dir=d, progress=False)
    assert resumed.loaded == (0, 1) and resumed.computed == (2, 3, 4)
    assert_same(resumed, run_monte_carlo(MATCHED, 5, seed=9, progress=False))


def test_resume_on_dask_after_serial(tmp_path, cluster):
    d = tmp_path / "study"
    run_monte_carlo(CFG, 2, seed=4, out_dir=d, progress=False)
    resumed = run_monte_carlo(CFG, 6, seed=4, out_dir=d, scheduler=cluster.scheduler_address, progress=False)
    assert resumed.loaded == (0, 1) and resumed.computed == (2, 3, 4, 5)
    assert_same(resumed, run_monte_carlo(CFG, 6, seed=4, progress=False))


def test_manifest_and_run_files(tmp_path):
    d = tmp_path / "study"
    res = run_monte_carlo(CFG, 3, seed=6, out_dir=d, progress=False, cache=VarianceCache())
    manifest = json.loads((d / MANIFEST).read_text())
    assert manifest["seed"] == 6 and manifest["runs"] == 3
    assert manifest["config_hash"] == config_hash(CFG, 6) == res.config_hash
    assert manifest["config"]["trials"] == 20 and manifest["config"]["method"] == "rtof"
    assert "cache_dir" not in manifest["config"] and "seed" not in manifest["config"]
    names = sorted(os.listdir(d))
    assert names == ["run-000000.npz", "run-000001.npz", "run-000002.npz", MANIFEST, "variances"]
    assert len(os.listdir(d / "variances")) == 1                   # the shared variances, once, on disk
    rec, meta = RunRecord.from_npz(d / "run-000001.npz")
    assert meta == {"config_hash": res.config_hash, "seed": 6, "index": 1, "format": FORMAT_VERSION}
    assert rec.arrays_equal(res.records[1])
    # matched variances are per run: nothing to share, no variance files
    m = tmp_path / "matched"
    run_monte_carlo(MATCHED, 2, seed=6, out_dir=m, progress=False)
    assert not (m / "variances").exists()


def test_unreadable_run_file_is_recomputed(tmp_path):
    d = tmp_path / "study"
    run_monte_carlo(CFG, 3, seed=2, out_dir=d, progress=False)
    (d / "run-000001.npz").write_bytes(b"not a zip file")
    res = run_monte_carlo(CFG, 3, seed=2, out_dir=d, progress=False)
    assert res.computed == (1,) and any("run-000001.npz unreadable" in n for n in res.notes)
    assert_same(res, run_monte_carlo(CFG, 3, seed=2, progress=False))


def test_different_study_refused_and_nothing_written(tmp_path):
    d = tmp_path / "study"
    run_monte_carlo(CFG, 2, seed=1, out_dir=d, progress=False)
    before = listing(d)
    with pytest.raises(TrackingError, match=r"differs in trials \(stored 20, requested 30\)"):
        run_monte_carlo(CFG.with_(trials=30), 2, seed=1, out_dir=d, progress=False)
    with pytest.raises(TrackingError, match=r"seed \(stored 1, requested 2\)"):
        run_monte_carlo(CFG, 2, seed=2, out_dir=d, progress=False)
    with pytest.raises(TrackingError, match=r"filter \(stored 'ekf', requested 'ukf'\).*method"):
        run_monte_carlo(CFG.with_(filter="ukf", method="aoa2"), 2, seed=1, out_dir=d, progress=False)
    assert listing(d) == before
    # fields that change no number are not part of the study's identity
    ok = run_monte_carlo(CFG.with_(cache_dir=str(tmp_path / "elsewhere"), seed=99), 2, seed=1, out_dir=d,
                         progress=False)
    assert ok.loaded == (0, 1)
    # a run file of another study is not taken for one of this study
    other = tmp_path / "other"
    run_monte_carlo(CFG.with_(trials=30), 3, seed=1, out_dir=other, progress=False)
    (d / "run-000002.npz").write_bytes((other / "run-000002.npz").read_bytes())
    with pytest.raises(TrackingError, match="belongs to another study"):
        run_monte_carlo(CFG, 3, seed=1, out_dir=d, progress=False)


# ---------------------------------------------------------------------------------------------------------------
# aggregates


def test_aggregates_match_a_direct_computation():
    M, seed = 5, 13
    res = run_monte_carlo(MATCHED, M, seed=seed, progress=False)
    runs = [run_study(MATCHED, s) for s in np.random.SeedSequence(seed).spawn(M)]
    nees = np.array([r.nees for r in runs])
    nis = np.array([r.nis for r in runs])
    dof = np.array([r.nis_dof for r in runs])
    ex = np.array([r.error_x for r in runs])
    ey = np.array([r.error_y for r in runs])
    px = np.array([r.sqrt_pcrlb_x for r in runs])
    nx = runs[0].x_est.shape[1]
    a = res.aggregates
    assert a.runs == M and a.nx == nx == 6
    np.testing.assert_allclose(a.nees, nees.mean(axis=0), rtol=1e-13)
    np.testing.assert_allclose(a.anees, nees.mean(), rtol=1e-13)
    np.testing.assert_allclose(a.anees_interval.as_list(), chi2.ppf([0.025, 0.975], M * nx) / M, rtol=1e-13)
    np.testing.assert_allclose(a.anees_final, nees[:, -1].mean(), rtol=1e-13)
    upd = np.isfinite(nis) & (dof > 0)
    np.testing.assert_allclose(a.anis, nis[upd].sum() / upd.sum(), rtol=1e-13)
    np.testing.assert_allclose(a.anis_interval.as_list(), chi2.ppf([0.025, 0.975], dof[upd].sum()) / upd.sum(),
                               rtol=1e-13)
    np.testing.assert_allclose(a.anis_dof, dof[upd].mean(), rtol=1e-13)
    per_step_nis = np.array([nis[upd[:, k], k].mean() if upd[:, k].any() else np.nan for k in range(nis.shape[1])])
    np.testing.assert_allclose(a.nis, per_step_nis, rtol=1e-13)
    for got_t, got, e in ((a.rmse_x_t, a.rmse_x, ex), (a.rmse_y_t, a.rmse_y, ey)):
        np.testing.assert_allclose(got_t, np.sqrt((e**2).mean(axis=0)), rtol=1e-13)
        np.testing.assert_allclose(got, np.sqrt((e**2).mean()), rtol=1e-13)
    np.testing.assert_allclose(a.sqrt_pcrlb_x_t, np.sqrt((px**2).mean(axis=0)), rtol=1e-13)
    np.testing.assert_allclose(a.sqrt_pcrlb_x, np.sqrt((px**2).mean()), rtol=1e-13)
    np.testing.assert_allclose(a.efficiency_x.ratio, np.sqrt(np.mean(ex**2 / px**2)), rtol=1e-13)
    assert a.diverged == sum(r.diverged for r in runs)
    np.testing.assert_array_equal(a.t, runs[0].t)
    s = res.summary()
    assert s["anees"] == a.anees and s["anees_interval"] == a.anees_interval.as_list()
    assert s["runs"] == M and len(s["nees"]) == a.t.size


def _record(index, n, rng, nees=None, nis=None, dof=None, err=None, diverged=False, gated=None):
    def arr(v, default):
        return np.asarray(default if v is None else v, dtype=float)
    z = np.zeros(n)
    return RunRecord(
        index=index, t=np.arange(n) * 0.005, nees=arr(nees, rng.chisquare(6, n)), nis=arr(nis, rng.chisquare(2, n)),
        nis_dof=np.asarray(np.full(n, 2) if dof is None else dof, dtype=np.int64),
        axis_names=("x", "y"), error=np.stack([arr(err, rng.normal(0, 0.01, n)), rng.normal(0, 0.02, n)], axis=1),
        sigma=np.stack([z + 0.01, z + 0.02], axis=1), sqrt_crlb=np.stack([z + 0.01, z + 0.02], axis=1),
        sqrt_pcrlb=np.stack([z + 0.01, z + 0.02], axis=1),
        valid=np.ones(n, dtype=bool), gated=np.zeros(n, dtype=bool) if gated is None else np.asarray(gated, bool),
        nx=6, diverged=diverged, divergence_step=-1, divergence_reason="", n_invalid=0, n_predict_only=0,
        n_gated=0 if gated is None else int(np.sum(gated)), wall_time=0.0)


def test_invalid_steps_and_diverged_runs(rng):
    n = 6
    nan = np.nan
    # run 0: predict-only at step 1 (no NIS, dof 0); run 1 diverged and its filter stopped from step 4 (NaN)
    r0 = _record(0, n, rng, nis=[1.0, nan, 3.0, 2.0, 1.5, 2.5], dof=[2, 0, 2, 2, 2, 2])
    r1 = _record(1, n, rng, nees=[5.0, 6.0, 7.0, 8.0, nan, nan], nis=[2.0, 2.0, 4.0, 1.0, nan, nan],
                 dof=[2, 2, 2, 2, 0, 0], err=[0.01, -0.02, 0.03, 0.0, nan, nan], diverged=True)
    a = aggregate_runs([r0, r1])
    assert a.diverged == 1 and a.diverged_runs == (1,)
    np.testing.assert_allclose(a.nis[1], 2.0)                   # step 1: only run 1 updated
    finite_nees = np.concatenate([r0.nees, r1.nees[:4]])
    np.testing.assert_allclose(a.anees, finite_nees.mean(), rtol=1e-14)
    np.testing.assert_allclose(a.nees[4:], r0.nees[4:])         # the stopped run drops out, not the step
    assert a.anees_runs_used == 1                               # steps 4-5 have one run: its interval is used
    np.testing.assert_allclose(a.anees_interval.as_list(), chi2.ppf([0.025, 0.975], 6), rtol=1e-13)
    nis_used = np.array([1.0, 3.0, 2.0, 1.5, 2.5, 2.0, 2.0, 4.0, 1.0])
    np.testing.assert_allclose(a.anis, nis_used.mean(), rtol=1e-14)
    np.testing.assert_allclose(a.anis_interval.as_list(), chi2.ppf([0.025, 0.975], 2 * 9) / 9, rtol=1e-13)
    np.testing.assert_allclose(a.rmse_x_t[4:], np.abs(r0.error_x[4:]), rtol=1e-14)
    # a step with no finite error in any run is NaN and left out of the time average
    r2 = _record(2, n, rng, err=[0.01, nan, 0.02, 0.01, 0.0, 0.01])
    r3 = _record(3, n, rng, err=[0.03, nan, 0.01, 0.02, 0.01, 0.0])
    b = aggregate_runs([r2, r3])
    assert np.isnan(b.rmse_x_t[1])
    e = np.array([[0.01, 0.02, 0.01, 0.0, 0.01], [0.03, 0.01, 0.02, 0.01, 0.0]])
    np.testing.assert_allclose(b.rmse_x, np.sqrt(np.mean(e**2)), rtol=1e-14)
    with pytest.raises(TrackingError, match="at least one run"):
        aggregate_runs([])


def test_accepted_anis_leaves_gated_updates_out(rng):
    """``anis`` counts every attempted update, ``anis_accepted`` only those the gate let through, against the χ²
    truncated at the gate (no gate: the exact χ² interval)."""
    n = 5
    r0 = _record(0, n, rng, nis=[1.0, 400.0, 3.0, 2.0, 1.5], gated=[False, True, False, False, False])
    r1 = _record(1, n, rng, nis=[2.0, 2.0, 4.0, 1.0, 2.5])
    a = aggregate_runs([r0, r1])
    np.testing.assert_allclose(a.anis, (1 + 400 + 3 + 2 + 1.5 + 2 + 2 + 4 + 1 + 2.5) / 10, rtol=1e-14)
    np.testing.assert_allclose(a.anis_accepted, (1 + 3 + 2 + 1.5 + 2 + 2 + 4 + 1 + 2.5) / 9, rtol=1e-14)
    assert a.anis_accepted_interval.count == 9 and a.anis_accepted_interval.upper < a.anis_interval.upper
    b = aggregate_runs([r0, r1], gate_probability=None)
    np.testing.assert_allclose(b.anis_accepted_interval.as_list(), chi2.ppf([0.025, 0.975], 18) / 9, rtol=1e-13)


# ---------------------------------------------------------------------------------------------------------------
# input checks and progress


@pytest.mark.parametrize("kwargs,match", [
    ({"runs": 0}, "runs must be an integer >= 1, got 0"),
    ({"runs": 2.5}, "runs must be an integer >= 1"),
    ({"workers": 0}, "workers must be an integer >= 1"),
    ({"workers": 2, "scheduler": "tcp://127.0.0.1:8786"}, "not both"),
    ({"seed": -1}, "seed must be an integer >= 0, got -1"),
    ({"scheduler": " "}, "scheduler must be a Dask scheduler address"),
    ({"confidence": 1.0}, r"confidence must lie in \(0, 1\), got 1.0"),
    ({"timeout": 0}, "timeout must be finite and > 0 s, got 0"),
])
def test_bad_arguments(kwargs, match):
    args = {"runs": 2, **kwargs}
    with pytest.raises(TrackingError, match=match):
        run_monte_carlo(CFG, progress=False, **args)


def test_bad_out_dir_and_invalid_method(tmp_path):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(TrackingError, match="not a directory"):
        run_monte_carlo(CFG, 2, out_dir=f, progress=False)
    with pytest.raises(TrackingError, match="cannot be created"):
        run_monte_carlo(CFG, 2, out_dir=f / "sub", progress=False)
    d = tmp_path / "study"
    with pytest.raises(TrackingError, match="not valid in scenario 'join'.*parallel"):
        run_monte_carlo(CFG.with_(method="pdoa", scenario="join"), 2, out_dir=d, workers=2, progress=False)
    assert not d.exists()


def test_progress_bar_on_stderr(capsys):
    run_monte_carlo(CFG, 3, seed=1, progress=True)
    err = capsys.readouterr().err
    assert "3/3" in err and "run" in err and "mc platoon/rtof/ekf" in err
    run_monte_carlo(CFG, 3, seed=1, progress=False)
    assert capsys.readouterr().err == ""


def test_robot_runs_through_the_study_function():
    # a chunk hands the robot's method to its tracker: a 4- and a 6-entry robot state are aggregated like a
    # vehicle's, equal to the robot's study run by run
    from tracking.studies.robot_run import run_robot_study
    for scenario, nx in (("robot", 4), ("robot-3d", 6)):
        cfg = StudyConfig(scenario=scenario, method="rss", filter="ekf", truth="matched", duration=0.25)
        res = run_monte_carlo(cfg, 3, seed=1, progress=False)
        direct = [run_robot_study(cfg, s) for s in np.random.SeedSequence(1).spawn(3)]
        nees = np.array([r.nees for r in direct])
        assert res.nx == nx and res.tracked_point == "receiver" and res.variance_computations == 0
        np.testing.assert_allclose(res.anees, np.nanmean(nees), rtol=1e-9)
        np.testing.assert_allclose(res.anees_interval.as_list(), chi2.ppf([0.025, 0.975], 3 * nx) / 3, rtol=1e-13)
        np.testing.assert_allclose(res.rmse_x_t, np.sqrt(np.mean(np.array([r.error_x for r in direct])**2, axis=0)),
                                   rtol=1e-13)
        assert (res.rmse_z is not None) == (scenario == "robot-3d")
        assert ("rmse_z" in res.summary()) == (scenario == "robot-3d")


def test_a_study_owns_its_variance_memo():
    """No memo outlives a call: a study, or a run, draws the σ_w² it needs whatever ran earlier in the process,
    so the counts it reports do not depend on test order; one memo passed to several calls is drawn once."""
    first = run_monte_carlo(CFG, 2, seed=4, progress=False)
    again = run_monte_carlo(CFG, 2, seed=4, progress=False)
    assert first.variance_computations == again.variance_computations == 1
    assert_same(first, again)
    memo = VarianceCache()
    run_study(CFG, 1, cache=memo)
    run_study(CFG, 2, cache=memo)
    assert (memo.misses, memo.hits) == (1, 1)
