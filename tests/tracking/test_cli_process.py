"""The ``vlp-track`` process against its environment: SIGTERM / SIGHUP while a file is being written, terminals that
are not UTF-8, a closed or full stderr, a reader of stdout that goes away (docs/RELIABILITY.md, "Process and
environment")."""

from __future__ import annotations

import importlib
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tracking.cli.process import Terminated, console_streams, terminate_like_interrupt
from tracking.console import ConsoleStream, ascii_fallback, usable

TINY_RUN = ["run", "--duration", "0.2", "--trials", "4"]
TINY_MC = ["mc", "--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "2", "--duration", "0.2",
           "--trials", "4"]

# A vlp-track process whose first fsync of a temporary ``.part`` file stalls (after touching $STALL_MARK): the
# signal then arrives while the temporary exists. The stall is short sleeps, as a write returns to Python between
# its system calls (a signal that reaches another thread of the process, one of rerun's, is handled by the main
# thread when it next runs Python). $FORK=1: ``run`` writes its recording in the forked child (as the console
# script does), whatever the machine's load.
STALLING = r"""
import os, sys, time
real_fsync = os.fsync
def stall(fd):
    if os.readlink(f"/proc/self/fd/{fd}").endswith(".part"):
        open(os.environ["STALL_MARK"], "w").close()
        for _ in range(2400):
            time.sleep(0.05)
    real_fsync(fd)
os.fsync = stall
import tracking.cli.run
if os.environ.get("FORK") == "1":
    tracking.cli.run.can_fork = lambda: True
from tracking.cli.commands import main
sys.exit(main(sys.argv[1:], fork_recording=os.environ.get("FORK") == "1"))
"""


def _env(**extra):
    return {**os.environ, "RERUN_ANALYTICS": "off", "MPLBACKEND": "Agg", **extra}


def _wait_for(path: Path, proc, timeout: float = 120.0) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        if proc.poll() is not None:
            pytest.fail(f"exited {proc.returncode} before writing: {proc.stderr.read()}")
        if time.monotonic() > end:
            proc.kill()
            pytest.fail("the write never started")
        time.sleep(0.02)


def _files(d: Path) -> list[str]:
    return sorted(str(p.relative_to(d)) for p in d.rglob("*") if p.is_file())


SIGNALLED = {
    "run --json": (TINY_RUN + ["--no-rrd", "--json", "out.json"], "0"),
    "run --rrd": (TINY_RUN + ["--rrd", "out.rrd"], "0"),
    "forked": (TINY_RUN + ["--rrd", "out.rrd"], "1"),      # the recording written by the forked child
    "figures": (["figures", "--out", "figs", "--quick", "--only", "002-fig2"], "0"),
    "mc --out": (TINY_MC + ["--no-progress", "--out", "study"], "0"),
}
QUICK = {("run --json", "SIGTERM", "process"), ("forked", "SIGTERM", "group"), ("run --rrd", "SIGHUP", "process"),
         ("mc --out", "SIGTERM", "process")}
CASES = [pytest.param(k, sig, status, to, id=f"{k}-{sig}-{to}",
                      marks=() if (k, sig, to) in QUICK else pytest.mark.slow)
         for k in SIGNALLED for sig, status in (("SIGTERM", 143), ("SIGHUP", 129)) for to in ("process", "group")]


@pytest.mark.parametrize("case,signame,status,to", CASES)
def test_a_termination_signal_leaves_no_temporary_file(tmp_path, case, signame, status, to):
    argv, fork = SIGNALLED[case]
    mark = tmp_path / "writing"
    work = tmp_path / "work"
    work.mkdir()
    proc = subprocess.Popen([sys.executable, "-c", STALLING, *argv], cwd=work, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True,
                            env=_env(STALL_MARK=str(mark), FORK=fork))
    _wait_for(mark, proc)
    sig = getattr(signal, signame)
    # the process alone (docker stop), or its whole group as timeout(1) and systemd do (the forked child too)
    (os.kill(proc.pid, sig) if to == "process" else os.killpg(proc.pid, sig))
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == status, err
    assert err.strip().splitlines() == [f"vlp-track {argv[0]}: terminated by {signame}"], err
    left = [f for f in _files(work) if f.endswith(".part") or Path(f).name.startswith(".")]
    assert left == [], left
    with pytest.raises(ProcessLookupError):         # nothing of the process group is left running
        for _ in range(50):
            os.killpg(proc.pid, 0)
            time.sleep(0.1)


def test_the_handlers_are_restored_and_raise_a_keyboard_interrupt():
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(KeyboardInterrupt) as info, terminate_like_interrupt():
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5)
    assert isinstance(info.value, Terminated) and info.value.exit_status == 143
    assert signal.getsignal(signal.SIGTERM) is before


# ---------------------------------------------------------------------------------------------------------------
# terminals that are not UTF-8


ENCODINGS = [{"PYTHONIOENCODING": "ascii"}, {"LC_ALL": "C", "PYTHONUTF8": "0", "PYTHONIOENCODING": ""},
             {"PYTHONIOENCODING": "latin-1"}]


ENCODED = {"run": TINY_RUN + ["--rrd", "a.rrd", "--json", "a.json"],
           "mc": TINY_MC + ["--out", "stüdy", "--json", "ü.json"]}


@pytest.mark.parametrize("env,argv", [
    pytest.param(env, ENCODED[cmd], id=f"{cmd}-{name}",
                 marks=() if (cmd, name) in {("run", "ascii"), ("mc", "C locale")} else pytest.mark.slow)
    for cmd in ENCODED for env, name in zip(ENCODINGS, ["ascii", "C locale", "latin-1"])])
def test_a_terminal_that_is_not_utf8_gets_ascii_not_an_error(tmp_path, env, argv):
    proc = subprocess.run([sys.executable, "-m", "tracking.cli", *argv], cwd=tmp_path, env=_env(**env),
                          capture_output=True, timeout=300)
    assert proc.returncode == 0, proc.stderr.decode(errors="replace")
    out = proc.stdout.decode("ascii" if env.get("PYTHONIOENCODING") == "ascii" else "latin-1")
    assert "sigma" in out or "σ" in out
    assert "Traceback" not in proc.stderr.decode(errors="replace")
    doc = json.loads((tmp_path / argv[argv.index("--json") + 1]).read_bytes().decode("utf-8"))
    assert doc["method"] == "rtof"


def test_the_ascii_spellings():
    assert ascii_fallback("mean σ, √CRLB, χ² ≥ 0") == "mean sigma, sqrtCRLB, chi2 >= 0"
    raw = io.BytesIO()
    stream = ConsoleStream(io.TextIOWrapper(raw, encoding="ascii", errors="strict"))
    assert stream.write("σ ü 😀\n") == len("σ ü 😀\n")
    stream.flush()
    assert raw.getvalue() == b"sigma ? ?\n"


def test_a_unicode_error_is_not_bad_input(monkeypatch, capsys):
    from tracking import cli

    def fail(args):
        raise UnicodeDecodeError("utf-8", b"\xff", 0, 1, "invalid start byte")
    # add_parser binds the module's run when it is called
    monkeypatch.setattr(importlib.import_module("tracking.cli.scenario"), "run", fail)
    assert cli.main(["scenario", "join"]) == 1
    assert "cannot convert text" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------------------------
# stderr closed or full; stdout's reader gone


@pytest.mark.parametrize("stderr", ["closed", "full"])
def test_a_closed_or_full_stderr_does_not_stop_the_work(tmp_path, stderr):
    code = "import os, sys; os.close(2)" if stderr == "closed" else \
        "import os, sys; f = os.open('/dev/full', os.O_WRONLY); os.dup2(f, 2)"
    script = f"{code}\nfrom tracking.cli.commands import main\nsys.exit(main(sys.argv[1:]))"
    proc = subprocess.run([sys.executable, "-c", script, *TINY_MC, "--out", "study", "--json", "s.json"],
                          cwd=tmp_path, env=_env(), capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout
    assert "wrote s.json" in proc.stdout
    assert json.loads((tmp_path / "s.json").read_text())["runs"] == 2
    assert len(list((tmp_path / "study").glob("run-*.npz"))) == 2


def test_the_progress_bar_is_skipped_without_a_usable_stderr(monkeypatch, capsys):
    from tracking.studies.config import StudyConfig
    from tracking.studies.montecarlo import run_monte_carlo

    assert not usable(None) and usable(io.StringIO())
    monkeypatch.setattr(sys, "stderr", None)
    result = run_monte_carlo(StudyConfig(duration=0.2, trials=4), 2, progress=True)
    assert result.runs == 2


@pytest.mark.parametrize("stdout", ["reader gone", "full"])
def test_a_failed_stdout_loses_no_file(tmp_path, stdout):
    # mc | head -1: nothing is said, status 141 as for a program SIGPIPE ended; > /dev/full: one line, status 1;
    # either way the files asked for are written (the table comes before them)
    sink = subprocess.PIPE if stdout == "reader gone" else open("/dev/full", "wb")  # noqa: SIM115
    proc = subprocess.Popen([sys.executable, "-m", "tracking.cli", *TINY_MC, "--no-progress", "--out", "study",
                             "--json", "s.json"], cwd=tmp_path, env=_env(), stdout=sink, stderr=subprocess.PIPE)
    if stdout == "reader gone":
        proc.stdout.close()
    else:
        sink.close()
    err = proc.stderr.read().decode()
    if stdout == "reader gone":
        assert proc.wait(300) == 141, err
        assert err == ""
    else:
        assert proc.wait(300) == 1, err
        assert err.strip().splitlines() == ["vlp-track mc: error: cannot write to stdout: No space left on device"]
    assert json.loads((tmp_path / "s.json").read_text())["runs"] == 2


def test_console_streams_restore_what_they_replaced():
    out, err = sys.stdout, sys.stderr
    with console_streams():
        assert isinstance(sys.stdout, ConsoleStream) and isinstance(sys.stderr, ConsoleStream)
        print("σ")
        assert sys.stdout.error is None
    assert sys.stdout is out and sys.stderr is err
