"""Monte Carlo reliability (DESIGN.md, Reliability): damaged run files, temporaries of interrupted writes, one study
per out dir, memory-bounded requests, a quiet unreachable scheduler, a local cluster on loopback only, and studies
killed with SIGKILL that resume to the uninterrupted numbers.

Short windows (0.25 s = 50 steps) and K = 20 variance trials keep a run at ~10-20 ms.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from tracking.cli.commands import main
from tracking.errors import TrackingError
from tracking.studies.montecarlo import MANIFEST, check_study_size, memory_limit, run_monte_carlo
from tracking.studies.montecarlo.cluster import dask_client
from tracking.studies.montecarlo.resources import CHUNK_BYTES_PER_STEP, machine_memory, record_bytes, study_bytes
from tracking.studies.montecarlo.store import is_store_temporary
from tracking.studies.montecarlo.tasks import CHUNK_RUNS, child_seed, compute_chunk
from tracking.studies.study_setup import prepare_study
from tracking.studies.tracked_run import StudyConfig, VarianceCache

CFG = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth="scenario", duration=0.25, trials=20)
MATCHED = CFG.with_(truth="matched")
SHORT = ["--duration", "0.25", "--trials", "20", "--no-progress"]
BASE = ["mc", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "3"] + SHORT
REPO = Path(__file__).resolve().parents[2]


def same_numbers(a, b) -> bool:
    """Bitwise equality of two studies' runs and per-step aggregates."""
    if a.runs != b.runs or not all(ra.arrays_equal(rb) for ra, rb in zip(a.records, b.records)):
        return False
    for name in ("nees", "nis", "rmse_x_t", "rmse_y_t", "sqrt_pcrlb_x_t"):
        if getattr(a.aggregates, name).tobytes() != getattr(b.aggregates, name).tobytes():
            return False
    return a.anees == b.anees and a.anis == b.anis and a.rmse_x == b.rmse_x


def stray(d: Path) -> list[str]:
    """Files of ``d`` (and its variances/) that are temporaries."""
    names = [p.name for p in d.iterdir()]
    if (d / "variances").is_dir():
        names += [p.name for p in (d / "variances").iterdir() if p.name.endswith(".part")]
    return [n for n in names if n.endswith(".part")]


# ---------------------------------------------------------------------------------------------------------------
# damaged run files


def test_truncated_run_file_is_recomputed_with_a_note(tmp_path):
    d = tmp_path / "study"
    run_monte_carlo(CFG, 3, seed=2, out_dir=d, progress=False)
    p = d / "run-000001.npz"
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])            # a write cut in half
    res = run_monte_carlo(CFG, 3, seed=2, out_dir=d, progress=False)
    assert res.computed == (1,) and res.loaded == (0, 2)
    assert any(n.startswith("run-000001.npz unreadable") and "recomputed" in n for n in res.notes), res.notes
    assert same_numbers(res, run_monte_carlo(CFG, 3, seed=2, progress=False, cache=VarianceCache()))


def test_invalid_run_file_content_is_recomputed(tmp_path):
    d = tmp_path / "study"
    run_monte_carlo(CFG, 2, seed=3, out_dir=d, progress=False)
    p = d / "run-000000.npz"
    with np.load(p) as f:
        entries = {k: f[k] for k in f.files}
    entries["nees"] = entries["nees"][:10]                             # a valid zip with a wrong array
    np.savez(p, **entries)
    res = run_monte_carlo(CFG, 2, seed=3, out_dir=d, progress=False)
    assert res.computed == (0,) and any("run-000000.npz unreadable" in n for n in res.notes)
    empty = d / "run-000001.npz"
    empty.write_bytes(b"")
    res = run_monte_carlo(CFG, 2, seed=3, out_dir=d, progress=False)
    assert res.computed == (1,) and any("run-000001.npz unreadable" in n for n in res.notes)


def test_run_name_that_is_not_a_regular_file_is_refused(tmp_path):
    d = tmp_path / "study"
    run_monte_carlo(CFG, 1, seed=1, out_dir=d, progress=False)
    os.mkfifo(d / "run-000001.npz")                                    # reading it would block forever
    with pytest.raises(TrackingError, match="run-000001.npz' is not a regular file"):
        run_monte_carlo(CFG, 2, seed=1, out_dir=d, progress=False)


# ---------------------------------------------------------------------------------------------------------------
# temporaries and the directory lock


def test_stale_temporaries_removed_on_start_and_none_left(tmp_path):
    d = tmp_path / "study"
    run_monte_carlo(CFG, 2, seed=4, out_dir=d, progress=False)
    ours = [d / ".run-000002.npz.k3j_9xq1.part", d / ".study.json.abcd1234.part",
            d / "variances" / ".variances-0123abcd.npz.zz99aa00.part"]
    theirs = [d / ".notes.txt.abcd1234.part", d / "notes.txt", d / ".run-2.npz.x.part"]
    (d / "variances").mkdir(exist_ok=True)
    for p in ours + theirs:
        p.write_bytes(b"half")
    res = run_monte_carlo(CFG, 3, seed=4, out_dir=d, progress=False)
    assert not any(p.exists() for p in ours)
    assert all(p.exists() for p in theirs)                             # only the store's own temporaries
    assert any("removed 3 temporary file(s)" in n for n in res.notes), res.notes
    assert res.computed == (2,)
    for p in theirs:
        p.unlink()
    assert stray(d) == []
    assert is_store_temporary(".run-000002.npz.k3j_9xq1.part") and not is_store_temporary("run-000002.npz")


def test_interrupted_write_leaves_no_temporary(tmp_path, monkeypatch):
    d = tmp_path / "study"
    run_monte_carlo(MATCHED, 1, seed=5, out_dir=d, progress=False)
    import tracking.io as tio
    real_fsync = os.fsync

    def interrupted(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(tio.os, "fsync", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_monte_carlo(MATCHED, 2, seed=5, out_dir=d, progress=False)
    monkeypatch.setattr(tio.os, "fsync", real_fsync)
    assert stray(d) == [] and sorted(os.listdir(d)) == ["run-000000.npz", MANIFEST]


def test_second_study_on_a_locked_dir_is_refused(tmp_path):
    import fcntl
    d = tmp_path / "study"
    run_monte_carlo(CFG, 1, seed=6, out_dir=d, progress=False)
    fd = os.open(d, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)                 # another study holds it
        with pytest.raises(TrackingError, match="in use by another running study"):
            run_monte_carlo(CFG, 2, seed=6, out_dir=d, progress=False)
    finally:
        os.close(fd)
    assert run_monte_carlo(CFG, 2, seed=6, out_dir=d, progress=False).computed == (1,)


# ---------------------------------------------------------------------------------------------------------------
# bounded sizes


def test_runs_beyond_the_memory_limit_are_refused_before_any_work(tmp_path, capsys):
    assert memory_limit() == int(0.5 * machine_memory())
    t0 = time.perf_counter()
    with pytest.raises(TrackingError, match=r"runs 1000000000000: .*above the limit of .*half of this machine"):
        run_monte_carlo(CFG, 10**12, progress=False, out_dir=tmp_path / "big")
    assert time.perf_counter() - t0 < 5 and not (tmp_path / "big").exists()
    need = check_study_size(CFG, 100)
    with pytest.raises(TrackingError, match=r"runs 100: .*at most 99 runs fit"):
        check_study_size(CFG, 100, limit=need - 1)
    argv = BASE[:-len(SHORT) - 1] + ["1000000000000"] + SHORT + ["--out", str(tmp_path / "o")]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--runs 1000000000000" in err[0] and "limit" in err[0]
    assert not (tmp_path / "o").exists()


def test_json_inside_a_new_out_dir_is_accepted(tmp_path, capsys):
    out = tmp_path / "new"
    assert main(BASE + ["--out", str(out), "--json", str(out / "summary.json")]) == 0
    doc = json.loads((out / "summary.json").read_text())
    assert doc["runs"] == 3 and doc["out"] == str(out)
    capsys.readouterr()
    for name in ("study.json", "run-000000.npz"):
        assert main(BASE + ["--out", str(tmp_path / "other"), "--json", str(tmp_path / "other" / name)]) == 2
        assert "would overwrite a file of the study store" in capsys.readouterr().err
    assert not (tmp_path / "other").exists()


# ---------------------------------------------------------------------------------------------------------------
# Dask: unreachable scheduler, loopback only


_WARM_MAIN = """
import gc, json, sys, time
import distributed, tracking.studies.montecarlo          # imports done before the clock starts
from tracking.cli.commands import main
t = time.perf_counter()
rc = main(sys.argv[1:])
wall = time.perf_counter() - t
gc.collect()
clients = [str(o.status) for o in gc.get_objects() if isinstance(o, distributed.Client)]
print(json.dumps({"rc": rc, "wall": wall, "open_clients": [c for c in clients if "closed" not in c]}))
"""


def test_unreachable_scheduler_is_one_line_and_quick():
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    argv = BASE + ["--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "0.5"]
    r = subprocess.run([sys.executable, "-c", _WARM_MAIN, *argv], capture_output=True, text=True, env=env,
                       cwd=REPO, timeout=120)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot connect" in lines[0], r.stderr        # no "Exception ignored in ..."
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert doc["rc"] == 2 and doc["open_clients"] == []
    # the 0.5 s timeout and a prompt close (before: ~2-4 s more waiting on the half-built client)
    assert doc["wall"] < 2.0, doc


def _listening(pids) -> list[tuple[int, str, int]]:
    psutil = pytest.importorskip("psutil")
    out = []
    for pid in pids:
        try:
            conns = psutil.Process(pid).net_connections(kind="inet")
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        out += [(pid, c.laddr.ip, c.laddr.port) for c in conns if c.status == psutil.CONN_LISTEN]
    return out


def test_local_cluster_listens_on_loopback_only():
    psutil = pytest.importorskip("psutil")
    with dask_client(2, None, 30.0) as (client, name, n):
        me = psutil.Process()
        tree = [me.pid] + [p.pid for p in me.children(recursive=True)]
        listening = _listening(tree)
        assert n == 2 and len(client.scheduler_info()["workers"]) == 2
    assert len(listening) >= 3, listening                     # scheduler (tcp + http) and the workers at least
    assert {ip for _, ip, _ in listening} <= {"127.0.0.1", "::1"}, listening


@pytest.mark.slow
def test_cli_workers_study_listens_on_loopback_only(tmp_path):
    """The whole process tree of ``vlp-track mc --workers 2`` while it computes."""
    psutil = pytest.importorskip("psutil")
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    argv = [sys.executable, "-m", "tracking.cli", "mc", "--scenario", "platoon", "--method", "rtof", "--filter",
            "ekf", "--runs", "400", "--truth", "matched", "--duration", "0.25", "--trials", "20", "--no-progress",
            "--workers", "2", "--out", str(tmp_path / "o")]
    proc = subprocess.Popen(argv, env=env, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not list((tmp_path / "o").glob("run-*.npz")):
            time.sleep(0.05)
        root = psutil.Process(proc.pid)
        listening = _listening([root.pid] + [p.pid for p in root.children(recursive=True)])
    finally:
        proc.kill()
        proc.communicate()
    assert len(listening) >= 3, listening
    assert {ip for _, ip, _ in listening} <= {"127.0.0.1", "::1"}, listening


def test_dashboard_needs_workers(capsys):
    assert main(BASE + ["--dashboard", "127.0.0.1:0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--dashboard" in err[0] and "--workers" in err[0]
    with pytest.raises(TrackingError, match="needs workers"):
        run_monte_carlo(CFG, 2, dashboard="127.0.0.1:0", progress=False)
    with pytest.raises(SystemExit):
        main(["mc", "--help"])
    assert "--dashboard" in capsys.readouterr().out


# ---------------------------------------------------------------------------------------------------------------
# killed with SIGKILL, resumed


def _killed_and_resumed(tmp_path, runs: int, kills: int, seed: int, rng: random.Random) -> None:
    d = tmp_path / "study"
    argv = ["mc", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", str(runs),
            "--truth", "matched", "--seed", str(seed), "--duration", "0.25", "--trials", "20", "--no-progress",
            "--out", str(d)]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    done_before = 0
    for _ in range(kills):
        proc = subprocess.Popen([sys.executable, "-m", "tracking.cli", *argv], env=env, cwd=REPO,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # wait until this process computes (a new run file), then kill it after a random delay
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None \
                and len(list(d.glob("run-*.npz"))) <= done_before:
            time.sleep(0.002)
        time.sleep(rng.uniform(0.0, 0.1))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        done_before = len(list(d.glob("run-*.npz")))
        assert done_before < runs, "the study finished before it was killed: use more runs"
    assert main(argv + ["--json", str(tmp_path / "resumed.json")]) == 0          # resumed (in this process)
    cfg = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth="matched", duration=0.25, trials=20)
    resumed = run_monte_carlo(cfg, runs, seed=seed, out_dir=d, progress=False)       # every run loaded
    assert resumed.computed == () and resumed.loaded == tuple(range(runs))
    assert same_numbers(resumed, run_monte_carlo(cfg, runs, seed=seed, progress=False))
    assert stray(d) == []
    assert sorted(os.listdir(d)) == [f"run-{i:06d}.npz" for i in range(runs)] + [MANIFEST]
    doc = json.loads((tmp_path / "resumed.json").read_text())
    assert doc["loaded_runs"] + doc["computed_runs"] == runs and doc["loaded_runs"] >= kills


def test_killed_study_resumes_to_the_same_numbers(tmp_path):
    # more chunks than kills: a serial study saves its records a chunk (CHUNK_RUNS runs) at a time
    _killed_and_resumed(tmp_path, runs=3 * CHUNK_RUNS + 8, kills=2, seed=21, rng=random.Random(1))


@pytest.mark.slow
def test_killed_many_times_resumes_to_the_same_numbers(tmp_path):
    _killed_and_resumed(tmp_path, runs=10 * CHUNK_RUNS, kills=8, seed=22, rng=random.Random(2))


def test_a_study_starting_where_the_method_is_valid_runs():
    """``StudyConfig(start="valid")``: the memory estimate bounds its window by a start at 0 (it raised a TypeError)
    and the study runs from the first valid step."""
    cfg = StudyConfig(scenario="platoon", method="aoa1", start="valid", duration=0.2, trials=10)
    result = run_monte_carlo(cfg, runs=2, seed=0, progress=False, cache=VarianceCache())
    assert result.runs == 2 and result.aggregates.t[0] > 0.0


def test_memory_estimate_covers_the_chunk_being_filtered():
    """The estimate counts one chunk's working set at CHUNK_BYTES_PER_STEP per run and step, and a chunk's measured
    peak (tracemalloc: numpy's allocations included) stays below it."""
    steps = 1201
    for runs in (1, 10, CHUNK_RUNS, 3 * CHUNK_RUNS):
        chunk = min(runs, CHUNK_RUNS) * steps * CHUNK_BYTES_PER_STEP
        assert study_bytes(steps, runs) == runs * record_bytes(steps) + chunk
        assert study_bytes(steps, runs, chunk_runs=200) == runs * record_bytes(steps) + \
            min(runs, 200) * steps * CHUNK_BYTES_PER_STEP
    cfg = StudyConfig(scenario="platoon", method="rtof", filter="ekf", duration=0.5, trials=20)
    cache = VarianceCache()
    shared = prepare_study(cfg, cache)
    compute_chunk(cfg, [child_seed(1, 0)], [0], cache, shared)               # memo entries, imports
    tracemalloc.start()
    try:
        records = compute_chunk(cfg, [child_seed(1, i) for i in range(16)], list(range(16)), cache, shared)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= 16 * records[0].t.size * CHUNK_BYTES_PER_STEP
