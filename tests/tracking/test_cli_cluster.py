"""``vlp-track mc --scheduler`` on a real cluster started from the command line: ``dask scheduler`` and two ``dask
worker`` processes on 127.0.0.1 (separate processes, as on a cluster), numbers equal to the serial ``vlp-track mc``
bit for bit. The processes are torn down whatever happens (fixture ``finally``)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

BIN = Path(sys.executable).parent
START_TIMEOUT = 90.0
"""Seconds allowed for the scheduler and the workers to come up (a loaded 2-core machine)."""

STUDY = ["--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "6", "--duration", "0.5",
         "--trials", "20", "--seed", "3", "--no-progress"]
VOLATILE = {"wall_time_s", "compute_wall_time_s", "throughput_runs_per_s", "scheduler", "workers", "config_hash",
            "real_time_factor"}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _dask(*args) -> list[str]:
    exe = BIN / "dask"
    return [str(exe), *args] if exe.exists() else [sys.executable, "-m", "dask", *args]


def _stop(procs) -> None:
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


@pytest.fixture
def cli_cluster(tmp_path):
    """Address of a scheduler with two single-threaded workers, all started with the dask command line."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    logs = []
    try:
        def start(name, args):
            log = open(tmp_path / f"{name}.log", "wb")
            logs.append(log)
            procs.append(subprocess.Popen(_dask(*args), stdout=log, stderr=subprocess.STDOUT,
                                          stdin=subprocess.DEVNULL, cwd=tmp_path))

        start("scheduler", ["scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"])
        for i in range(2):
            start(f"worker{i}", ["worker", address, "--nthreads", "1", "--host", "127.0.0.1", "--no-dashboard",
                                 "--name", f"w{i}"])
        with Client(address, timeout=START_TIMEOUT, set_as_default=False) as client:
            client.wait_for_workers(2, timeout=START_TIMEOUT)
            assert len(client.scheduler_info()["workers"]) == 2
        yield address
    finally:
        _stop(procs)
        for log in logs:
            log.close()
        if any(p.returncode is None for p in procs):       # pragma: no cover - _stop killed them
            raise RuntimeError("a dask process outlived its teardown")


def _mc(tmp_path, name, *extra) -> dict:
    out = tmp_path / f"{name}.json"
    env = dict(os.environ, PYTHONHASHSEED="0")
    proc = subprocess.run([str(BIN / "vlp-track"), "mc", *STUDY, "--json", str(out), *extra], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(out.read_text())


@pytest.mark.slow
def test_mc_on_a_command_line_cluster_equals_serial(cli_cluster, tmp_path):
    t0 = time.perf_counter()
    dask = _mc(tmp_path, "dask", "--scheduler", cli_cluster)
    serial = _mc(tmp_path, "serial")
    assert dask["scheduler"] == f"dask scheduler {cli_cluster}" and dask["workers"] == 2
    assert serial["scheduler"] == "serial"
    assert dask["computed_runs"] == serial["computed_runs"] == 6
    keys = set(serial) - VOLATILE
    assert keys == set(dask) - VOLATILE
    differ = sorted(k for k in keys if json.dumps(dask[k]) != json.dumps(serial[k]))    # NaN == NaN here
    assert not differ, f"dask and serial differ in {differ}"
    assert time.perf_counter() - t0 < 240
