"""The ``vlp-track`` console script's fast exit (tracking.cli.commands.entry): after ``run`` the process leaves with
``os._exit``, so nothing it prints or writes may be lost — stdout through a pipe complete, the exit status kept
(0, and 2 for bad input with its one line on stderr), the JSON and the .rrd complete and readable."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(sys.executable).parent / "vlp-track"
CLI = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "tracking.cli"]
ENV = {**os.environ, "RERUN_ANALYTICS": "off"}


def _run(*args):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, env=ENV, timeout=300)


def test_run_output_complete_through_a_pipe(tmp_path):
    out = tmp_path / "run.json"
    rrd = tmp_path / "run.rrd"
    p = _run("run", "--duration", "0.5", "--json", str(out), "--rrd", str(rrd))
    assert p.returncode == 0, p.stderr
    lines = p.stdout.splitlines()
    assert any(line.startswith("from start") for line in lines)
    assert lines[-1] == f"wrote {out}"
    doc = json.loads(out.read_text())
    assert doc["n_steps"] >= 2 and doc["rrd"] == str(rrd)
    assert not list(tmp_path.glob("*.tmp*"))
    from rerun.chunk import RrdReader
    chunks = RrdReader(str(rrd)).store().stream().filter(content="/series/x/error", is_static=False).to_chunks()
    rows = sum(c.to_record_batch().num_rows for c in chunks)
    assert 0 < rows <= doc["n_steps"]


def test_bad_input_keeps_status_two_and_one_line():
    p = _run("run", "--scenario", "nowhere")
    assert p.returncode == 2
    assert p.stdout == ""
    assert len(p.stderr.strip().splitlines()) == 1 and "--scenario" in p.stderr


def test_other_commands_exit_normally():
    p = _run("--version")
    assert p.returncode == 0 and p.stdout.startswith("vlp-track ")
