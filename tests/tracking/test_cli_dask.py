"""``vlp-track mc`` against Dask endpoints that are not what they claim: a listener that never answers, an HTTP
server, a scheduler without workers, malformed ``DASK_*`` settings, a cluster that fails mid-study
(docs/RELIABILITY.md, "Process and environment"). Every server here listens on 127.0.0.1 only."""

from __future__ import annotations

import contextlib
import http.server
import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from tracking import cli  # noqa: E402
from tracking.errors import ClusterError, TrackingError  # noqa: E402
from tracking.studies.config import StudyConfig  # noqa: E402
from tracking.studies.montecarlo import run_monte_carlo  # noqa: E402
from tracking.studies.montecarlo import runner as mc_runner  # noqa: E402
from tracking.studies.montecarlo.cluster import quiet_distributed_logs  # noqa: E402
from tracking.studies.montecarlo.dask_settings import check_dask_environment  # noqa: E402

TINY_MC = ["mc", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "2", "--duration", "0.2",
           "--trials", "4", "--no-progress"]


@contextlib.contextmanager
def silent_listener():
    """A TCP listener on loopback that accepts connections and never says a word."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    held = []

    def accept():
        with contextlib.suppress(OSError):
            while True:
                held.append(srv.accept()[0])
    threading.Thread(target=accept, daemon=True).start()
    try:
        yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    finally:
        srv.close()
        for c in held:
            c.close()


@contextlib.contextmanager
def http_server():
    class Quiet(http.server.BaseHTTPRequestHandler):
        def log_message(self, *args):
            pass
    httpd = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Quiet)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    try:
        yield f"tcp://127.0.0.1:{httpd.server_address[1]}"
    finally:
        httpd.shutdown()
        httpd.server_close()


def one_line(err: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("vlp-track mc: error:"), lines[0]
    return lines[0]


@pytest.mark.parametrize("endpoint", [silent_listener, http_server], ids=["silent listener", "HTTP server"])
def test_a_scheduler_that_does_not_speak_dask_is_one_line_within_the_timeout(endpoint, capsys):
    with endpoint() as address:
        t0 = time.monotonic()
        rc = cli.main([*TINY_MC, "--scheduler", address, "--connect-timeout", "2"])
        wall = time.monotonic() - t0
    assert rc == 2
    line = one_line(capsys.readouterr().err)
    assert address in line
    assert wall < 15, wall                      # the connect timeout and the close, not 300 s


def test_a_scheduler_without_workers_is_one_line_after_the_timeout(capsys):
    from distributed import LocalCluster
    with LocalCluster(n_workers=0, processes=True, host="127.0.0.1", dashboard_address=None) as cluster:
        t0 = time.monotonic()
        rc = cli.main([*TINY_MC, "--scheduler", cluster.scheduler_address, "--connect-timeout", "1"])
        wall = time.monotonic() - t0
    assert rc == 2
    assert "has no workers" in one_line(capsys.readouterr().err)
    assert wall < 15, wall


@pytest.fixture
def dask_environment(monkeypatch):
    """Set a DASK_* variable and make dask read the environment again (it does so at import); restored after."""
    import dask

    def put(name, value):
        monkeypatch.setenv(name, value)
        dask.config.refresh()
    yield put
    monkeypatch.undo()
    dask.config.refresh()


def test_a_malformed_dask_setting_is_one_line_naming_it(dask_environment, capsys):
    dask_environment("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "abc")
    t0 = time.monotonic()
    rc = cli.main([*TINY_MC, "--workers", "1"])
    assert rc == 2
    assert "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT='abc'" in one_line(capsys.readouterr().err)
    assert time.monotonic() - t0 < 30


def test_a_malformed_worker_setting_is_one_line_naming_it_before_any_cluster_starts(tmp_path):
    # read only by the worker processes: without the schema check they fail to start, and distributed gives up on
    # them after its own start-up timeouts (83 s, 256 s in one run on the shared 2-core machine); now refused first
    env = {**os.environ, "RERUN_ANALYTICS": "off", "DASK_DISTRIBUTED__WORKER__MEMORY__TARGET": "x"}
    code = ("import sys, distributed\n"
            "class Refused:\n"
            "    def __init__(self, *a, **k): raise SystemExit('a local cluster was started')\n"
            "distributed.LocalCluster = Refused\n"
            "from tracking import cli\n"
            f"sys.exit(cli.main({[*TINY_MC, '--workers', '1']!r}))\n")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 2, proc.stderr
    line = one_line(proc.stderr)
    assert "DASK_DISTRIBUTED__WORKER__MEMORY__TARGET='x'" in line
    assert "distributed.worker.memory.target" in line


@pytest.mark.parametrize("name,value,accepted", [
    ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "0.5", True),
    ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "False", True),
    ("DASK_DISTRIBUTED__WORKER__MEMORY__TARGET", "1.5", False),
    ("DASK_DISTRIBUTED__WORKER__DAEMON", "maybe", False),
    ("DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES", "-3", False),
    ("DASK_DISTRIBUTED__SCHEDULER__ALLOWED_FAILURES", "3", True),
    ("DASK_DISTRIBUTED__WORKER__MEMORY", '{"target": "x"}', False),
    ("DASK_NOT_A_DASK_SETTING", "[1,2", True),          # no schema describes it: dask ignores it, so do we
])
def test_dask_settings_are_checked_against_dasks_schemas(name, value, accepted):
    pytest.importorskip("jsonschema")
    if accepted:
        check_dask_environment({name: value})
    else:
        with pytest.raises(TrackingError, match=f"{name}={value!r}"):
            check_dask_environment({name: value})


def test_a_cluster_failing_mid_study_is_one_line_with_what_was_saved(tmp_path, monkeypatch, capsys):
    # the failure a killed external worker surfaces as (FutureCancelledError), raised after the first chunk
    from distributed.client import FutureCancelledError
    real = mc_runner._completed

    def failing(client, futures, timeout):
        for k, fut in enumerate(real(client, futures, timeout)):
            if k == 1:
                raise FutureCancelledError("compute_chunk-0123", "lost")
            yield fut
    monkeypatch.setattr(mc_runner, "_completed", failing)
    monkeypatch.setattr(mc_runner, "chunk_size", lambda runs, workers: 1)
    out = tmp_path / "study"
    rc = cli.main([*TINY_MC[:8], "3", *TINY_MC[9:], "--workers", "1", "--out", str(out)])
    line = one_line(capsys.readouterr().err)
    assert rc == 1
    assert "the Dask cluster failed during the study (FutureCancelledError" in line
    assert f"1 of 3 runs are saved in {out}" in line
    assert len(list(out.glob("run-*.npz"))) == 1


def test_no_worker_left_ends_the_study_after_the_timeout(monkeypatch):
    # the last worker of an external cluster was killed: its tasks wait for a worker that never comes
    import distributed

    class Pending:
        def next_batch(self, block=False):
            return []

        def is_empty(self):
            return False

    class NoWorkers:
        loop = None

        def scheduler_info(self):
            return {"workers": {}}
    monkeypatch.setattr(distributed, "as_completed", lambda futures, loop=None: Pending())
    t0 = time.monotonic()
    with pytest.raises(ClusterError, match="no worker for 0.3 s"):
        list(mc_runner._completed(NoWorkers(), [], 0.3))
    assert time.monotonic() - t0 < 5


def test_the_library_refuses_a_silent_scheduler_with_a_tracking_error():
    with silent_listener() as address, pytest.raises(TrackingError, match="no Dask handshake within"):
        run_monte_carlo(StudyConfig(duration=0.2, trials=4), 2, scheduler=address, timeout=1.0, progress=False)


def _dask(*args) -> list[str]:
    exe = Path(sys.executable).parent / "dask"
    return [str(exe), *args] if exe.exists() else [sys.executable, "-m", "dask", *args]


@pytest.mark.slow
def test_a_worker_killed_mid_study_is_one_line_and_the_study_resumes_to_the_same_numbers(tmp_path):
    # an external cluster: a scheduler and one worker without a nanny, so that nothing restarts it
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        address = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    study = ["--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "40", "--duration", "0.5",
             "--trials", "20", "--seed", "5", "--no-progress"]
    out = tmp_path / "study"
    procs = []

    def worker(name):
        procs.append(subprocess.Popen(_dask("worker", address, "--nthreads", "1", "--host", "127.0.0.1",
                                            "--no-dashboard", "--no-nanny", "--name", name),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path))
        return procs[-1]
    try:
        procs.append(subprocess.Popen(_dask("scheduler", "--host", "127.0.0.1", "--port", address.rsplit(":", 1)[1],
                                            "--no-dashboard"), stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL, cwd=tmp_path))
        first = worker("w0")
        env = {**os.environ, "RERUN_ANALYTICS": "off"}
        mc = [sys.executable, "-m", "tracking.cli", "mc", *study, "--scheduler", address, "--connect-timeout", "60",
              "--out", str(out)]
        proc = subprocess.Popen(mc, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        end = time.monotonic() + 240
        while not list(out.glob("run-*.npz")) and time.monotonic() < end and proc.poll() is None:
            time.sleep(0.05)
        first.kill()
        _, err = proc.communicate(timeout=300)
        if proc.returncode == 0:
            pytest.skip("the study finished before the worker was killed")
        assert proc.returncode == 1, err
        line = err.strip().splitlines()
        assert len(line) == 1 and "the Dask cluster failed during the study" in line[0], err
        assert "runs are saved in" in line[0] and "the same command resumes" in line[0]
        worker("w1")
        resumed = subprocess.run(mc + ["--json", str(tmp_path / "resumed.json")], env=env, capture_output=True,
                                 text=True, timeout=300)
        assert resumed.returncode == 0, resumed.stderr
    finally:
        for p in procs:
            p.kill()
            p.wait(timeout=30)
    serial = subprocess.run([sys.executable, "-m", "tracking.cli", "mc", *study, "--json", str(tmp_path / "s.json")],
                            env=env, capture_output=True, text=True, timeout=300)
    assert serial.returncode == 0, serial.stderr
    a, b = (json.loads((tmp_path / f).read_text()) for f in ("resumed.json", "s.json"))
    for key in ("anees", "anis", "rmse_x", "rmse_y", "nees", "nis"):
        assert json.dumps(a[key]) == json.dumps(b[key]), key


def test_distributed_warnings_are_held_back_while_a_study_uses_the_cluster(caplog):
    # a worker killed during a gather makes the client log "Couldn't gather 1 keys, rescheduling" on stderr, before
    # the one line the failed study is reported in (seen in the killed-worker study above)
    import logging

    client_log = logging.getLogger("distributed.client")
    before = client_log.level
    with quiet_distributed_logs():
        client_log.warning("Couldn't gather 1 keys, rescheduling")
        logging.getLogger("distributed.scheduler").warning("a scheduler's recovery")
        client_log.error("an error still shows")
    assert client_log.level == before
    client_log.warning("after the study")
    messages = [r.getMessage() for r in caplog.records if r.name.startswith("distributed")]
    assert messages == ["an error still shows", "after the study"]
