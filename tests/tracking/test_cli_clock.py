"""The process clock of ``vlp-track run`` (tracking.cli.clock): the OS's start time, imports included."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tracking.cli.clock import process_age, process_age_from_proc, process_start_time
from tracking.errors import TrackingError

ROOT = Path(__file__).resolve().parents[2]


def test_proc_parser_counts_fields_after_the_command_name():
    # a command name with spaces and parentheses; starttime (field 22) = 500 ticks at 100 Hz = 5 s after boot
    fields = ["S"] + [str(i) for i in range(4, 22)] + ["500"] + ["0"] * 30
    stat = "1234 (a (b) c) " + " ".join(fields)
    assert process_age_from_proc(stat, "12.50 99.0\n", 100) == pytest.approx(7.5, abs=1e-12)
    assert process_age_from_proc(stat, "4.0 1.0", 100) == 0.0           # clock skew never gives a negative age


@pytest.mark.parametrize("stat, uptime, tck", [("garbage", "1 2", 100), ("1 (x) S 1", "1 2", 100),
                                                ("1 (x) " + "0 " * 30, "", 100), ("1 (x) " + "0 " * 30, "1", 0)])
def test_proc_parser_refuses_bad_text(stat, uptime, tck):
    with pytest.raises(TrackingError):
        process_age_from_proc(stat, uptime, tck)


def test_psutil_agrees_within_its_whole_second_boot_time():
    psutil = pytest.importorskip("psutil")
    assert abs(process_start_time() - psutil.Process().create_time()) <= 1.05


def test_age_includes_time_spent_before_the_import():
    """A child sleeps 0.4 s before importing the clock: the age it reports covers the sleep."""
    code = ("import time; time.sleep(0.4); t0 = time.perf_counter(); "
            "from tracking.cli.clock import process_age; a = process_age(); print(a, time.perf_counter() - t0)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    age, since_import = map(float, out.stdout.split())
    assert age >= 0.4 + since_import - 0.02
    assert age < 60.0


def test_age_grows():
    a = process_age()
    time.sleep(0.05)
    assert process_age() >= a + 0.03


def test_run_reports_the_factor_from_process_start(tmp_path):
    """``vlp-track run --json``: real_time_factor = duration / (process start → end of work), below the run-only
    factor, and the split adds up to the total."""
    out = tmp_path / "o.json"
    proc = subprocess.run([sys.executable, "-m", "tracking.cli", "run", "--no-rrd", "--duration", "0.5", "--json",
                           str(out)], cwd=ROOT, capture_output=True, text=True, env={**os.environ,
                           "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stderr

    doc = json.loads(out.read_text())
    parts = sum(doc[f"{p}_wall_s"] for p in ("startup", "measurement", "filter", "other", "recording"))
    assert doc["total_wall_s"] >= parts - 1e-6
    assert doc["total_wall_s"] - parts < 0.2                    # only the summary's own arithmetic is outside
    assert doc["startup_wall_s"] > 0
    duration = doc["n_steps"] / doc["rate_hz"]            # RunResult.duration: n · dt
    assert doc["real_time_factor"] == pytest.approx(duration / doc["total_wall_s"], rel=1e-9)
    assert doc["real_time_factor"] < duration / doc["wall_time_s"]
    assert "from process start" in proc.stdout


def test_run_reads_the_process_start_once(tmp_path, monkeypatch):
    """Each reading of /proc/uptime has 10 ms steps, so a start read twice can differ by 10 ms and make the total
    shorter than its own parts. ``run`` reads it once: a start that moves 10 ms later at every reading (the worst
    case) changes nothing, and total ≥ the sum of the parts."""
    import tracking.cli.run as run_cmd
    from tracking.cli.commands import main

    base = time.time() - 1.0
    calls = []

    def moving_start():
        calls.append(1)
        return base + 0.01 * len(calls)

    monkeypatch.setattr(run_cmd, "process_start_time", moving_start)
    out = tmp_path / "o.json"
    assert main(["run", "--no-rrd", "--duration", "0.5", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    parts = sum(doc[f"{p}_wall_s"] for p in ("startup", "measurement", "filter", "other", "recording"))
    assert len(calls) == 1
    assert doc["total_wall_s"] >= parts - 1e-6
