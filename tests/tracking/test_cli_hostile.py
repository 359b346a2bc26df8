"""Hostile input to every ``vlp-track`` subcommand: device nodes, FIFOs, symlinks, parents that are files, empty
paths, two outputs on one file, full disks and closed stdout, out-of-range numbers, memory bombs; and a
property-based fuzz of the whole argument space and of the process's environment (terminal encoding, closed or
full stdout / stderr; docs/RELIABILITY.md lists which promise each test proves).

Runs as root here (``os.mknod``); the device tests are skipped where creating a device node is not allowed.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import resource
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from unittest import mock

import pytest

from tracking import cli

CHEAP_RUN = ["--duration", "0.05", "--trials", "4"]
CHEAP_BOUNDS = ["--scenario", "lane-change", "--method", "aoa2", "--noise", "low", "--trials", "3"]
CHEAP_MC = ["--scenario", "platoon", "--method", "rtof", "--filter", "ekf", "--runs", "1", "--duration", "0.05",
            "--trials", "4", "--no-progress"]


@pytest.fixture(autouse=True)
def _no_analytics(monkeypatch):
    monkeypatch.setenv("RERUN_ANALYTICS", "off")


def vlp(argv) -> int:
    try:
        return cli.main(list(argv))
    except SystemExit as exc:           # argparse's own errors
        return int(exc.code or 0)


def one_line(err: str, command: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"vlp-track {command}: error:"), lines[0]
    assert "Traceback" not in err
    return lines[0]


def mkchar(path: Path) -> Path:
    try:
        os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 3))      # a /dev/null node
    except PermissionError:
        pytest.skip("creating a device node needs root")
    return path


def shell(args, cwd, **kw):
    env = {**os.environ, "RERUN_ANALYTICS": "off"}
    return subprocess.run([sys.executable, "-m", "tracking.cli", *args], cwd=cwd, env=env, timeout=300, **kw)


# every command that writes a file, by option: (argv before the path, option)
OUTPUTS = [
    (["scenario", "join"], "--json"),
    (["scenario", "join"], "--png"),
    (["bounds", *CHEAP_BOUNDS], "--json"),
    (["run", "--no-rrd", *CHEAP_RUN], "--json"),
    (["run", *CHEAP_RUN], "--rrd"),
]
IDS = [f"{a[0]} {o}" for a, o in OUTPUTS]


def _argv(base, option, path):
    return [*base, option, str(path)]


# ---------------------------------------------------------------------------------------------------------------
# devices, FIFOs, symlinks: written to, never replaced


@pytest.mark.parametrize("base,option", OUTPUTS, ids=IDS)
@pytest.mark.parametrize("via", ["node", "symlink"])
def test_a_character_device_is_written_to_not_replaced(tmp_path, monkeypatch, capsys, base, option, via):
    monkeypatch.chdir(tmp_path)
    node = mkchar(tmp_path / "null")
    target = node
    if via == "symlink":
        target = tmp_path / "link"
        target.symlink_to(node)
    assert vlp(_argv(base, option, "./" + target.name)) == 0, capsys.readouterr().err
    assert stat.S_ISCHR(os.stat(node).st_mode), "the device node was replaced by a regular file"
    if via == "symlink":
        assert target.is_symlink()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({"null", target.name})


@pytest.mark.parametrize("base,option", OUTPUTS[:1] + OUTPUTS[2:3], ids=["scenario --json", "bounds --json"])
def test_a_fifo_is_written_to_not_replaced(tmp_path, monkeypatch, capsys, base, option):
    monkeypatch.chdir(tmp_path)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()), daemon=True)
    reader.start()
    assert vlp(_argv(base, option, "fifo")) == 0, capsys.readouterr().err
    reader.join(30)
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert json.loads(got[0])          # the whole document went through the pipe
    assert [p.name for p in tmp_path.iterdir()] == ["fifo"]


def test_proc_self_fd_1_is_stdout_not_replaced(tmp_path):
    out = tmp_path / "out.txt"
    with open(out, "wb") as fh:
        proc = shell(["scenario", "join", "--json", "/proc/self/fd/1"], tmp_path, stdout=fh, stderr=subprocess.PIPE,
                     text=True)
    assert proc.returncode == 0, proc.stderr
    text = out.read_text()
    assert text.startswith("scenario join:")          # the summary printed before the JSON is still there
    doc = text[text.index("{"):text.rindex("}") + 1]
    assert json.loads(doc)["name"] == "join"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.txt"]


@pytest.mark.parametrize("kind", ["directory", "socket", "block device"])
@pytest.mark.parametrize("base,option", OUTPUTS, ids=IDS)
def test_other_non_regular_files_are_refused_before_work(tmp_path, monkeypatch, capsys, base, option, kind):
    monkeypatch.chdir(tmp_path)
    if kind == "directory":
        (tmp_path / "x").mkdir()
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(tmp_path / "x"))
        s.close()
    else:
        try:
            os.mknod(tmp_path / "x", stat.S_IFBLK | 0o600, os.makedev(7, 250))
        except PermissionError:
            pytest.skip("creating a device node needs root")
    before = sorted(p.name for p in tmp_path.iterdir())
    with mock.patch("tracking.cli.run.run_study", side_effect=AssertionError("work started")), \
            mock.patch("tracking.cli.bounds.bound_sweep", side_effect=AssertionError("work started")):
        rc = vlp(_argv(base, option, "x"))
    line = one_line(capsys.readouterr().err, base[0])
    assert rc == 2 and option in line and kind in line
    assert sorted(p.name for p in tmp_path.iterdir()) == before


# ---------------------------------------------------------------------------------------------------------------
# pre-work path checks


PARENT_IS_FILE = [
    (["scenario", "join", "--json", "f/x.json"], "--json"),
    (["scenario", "join", "--png", "f/x.png"], "--png"),
    (["bounds", *CHEAP_BOUNDS, "--json", "f/x.json"], "--json"),
    (["bounds", *CHEAP_BOUNDS, "--png", "f/x.png"], "--png"),
    (["run", *CHEAP_RUN, "--rrd", "f/x.rrd"], "--rrd"),
    (["run", "--no-rrd", *CHEAP_RUN, "--json", "f/x.json"], "--json"),
    (["figures", "--out", "f/figs"], "--out"),
    (["figures", "--out", "figs", "--json", "f/x.json"], "--json"),
    (["figures", "--out", "new/deep/figs", "--json", "f/x.json"], "--json"),     # created dirs are removed again
    (["mc", *CHEAP_MC, "--json", "f/x.json"], "--json"),
    (["mc", *CHEAP_MC, "--out", "f/study"], "--out"),
]


@pytest.mark.parametrize("argv,option", PARENT_IS_FILE, ids=[" ".join(a[:1] + a[-2:]) for a, _ in PARENT_IS_FILE])
def test_a_parent_that_is_a_file_is_one_line_before_work(tmp_path, monkeypatch, capsys, argv, option):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f").write_text("a file")
    with mock.patch("tracking.cli.run.run_study", side_effect=AssertionError("work started")), \
            mock.patch("tracking.cli.bounds.bound_sweep", side_effect=AssertionError("work started")), \
            mock.patch("tracking.cli.mc.run_monte_carlo", side_effect=AssertionError("work started")), \
            mock.patch("tracking.cli.figures.make_all", side_effect=AssertionError("work started")):
        rc = vlp(argv)
    line = one_line(capsys.readouterr().err, argv[0])
    assert rc == 2 and option in line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f"]


EMPTY = [
    (["scenario", "join", "--json", ""], "--json"),
    (["scenario", "join", "--png", ""], "--png"),
    (["bounds", *CHEAP_BOUNDS, "--json", ""], "--json"),
    (["bounds", *CHEAP_BOUNDS, "--png", ""], "--png"),
    (["run", *CHEAP_RUN, "--rrd", ""], "--rrd"),
    (["run", "--no-rrd", *CHEAP_RUN, "--json", ""], "--json"),
    (["figures", "--out", ""], "--out"),
    (["figures", "--out", "figs", "--json", ""], "--json"),
    (["mc", *CHEAP_MC, "--out", ""], "--out"),
    (["mc", *CHEAP_MC, "--json", ""], "--json"),
]


@pytest.mark.parametrize("argv,option", EMPTY, ids=[" ".join(a[:1] + a[-2:-1]) for a, _ in EMPTY])
def test_an_empty_path_is_refused_naming_the_option(tmp_path, monkeypatch, capsys, argv, option):
    monkeypatch.chdir(tmp_path)
    rc = vlp(argv)
    line = one_line(capsys.readouterr().err, argv[0])
    assert rc == 2 and option in line
    assert list(tmp_path.iterdir()) == []


SAME = [
    ["scenario", "join", "--json", "a.out", "--png", "a.out"],
    ["scenario", "join", "--json", "a.out", "--png", "./sub/../a.out"],
    ["bounds", *CHEAP_BOUNDS, "--json", "a.out", "--png", "a.out"],
    ["run", *CHEAP_RUN, "--json", "a.out", "--rrd", "a.out"],
    ["run", *CHEAP_RUN, "--json", "a.out", "--rrd", "hard.out"],
    ["figures", "--out", "figs", "--json", "figs/index.json"],
]


@pytest.mark.parametrize("argv", SAME, ids=[" ".join(a) for a in SAME])
def test_two_outputs_on_one_file_are_refused(tmp_path, monkeypatch, capsys, argv):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "sub").mkdir()
    if "hard.out" in argv:
        (tmp_path / "a.out").write_text("old")
        os.link(tmp_path / "a.out", tmp_path / "hard.out")
    before = {p.name for p in tmp_path.iterdir()}
    rc = vlp(argv)
    one_line(capsys.readouterr().err, argv[0])
    assert rc == 2
    assert {p.name for p in tmp_path.iterdir()} - before <= {"figs"} and not list((tmp_path / "sub").iterdir())
    assert not (tmp_path / "figs").exists() or not list((tmp_path / "figs").iterdir())


# ---------------------------------------------------------------------------------------------------------------
# full disk, file size limit, full or closed stdout: one line, non-zero, no partial file


def _limit(n):
    def preexec():
        resource.setrlimit(resource.RLIMIT_FSIZE, (n, n))
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    return preexec


FULL = [
    ["scenario", "join", "--json", "out.json"],
    ["scenario", "join", "--png", "out.png"],
    ["bounds", *CHEAP_BOUNDS, "--json", "out.json"],
    ["run", "--no-rrd", *CHEAP_RUN, "--json", "out.json"],
    ["run", *CHEAP_RUN, "--rrd", "out.rrd"],
    ["figures", "--out", "figs", "--quick", "--only", "002-fig2"],
    ["mc", *CHEAP_MC, "--json", "out.json"],
]


@pytest.mark.parametrize("argv", FULL, ids=[" ".join(a[:1] + a[-2:]) for a in FULL])
def test_a_file_size_limit_is_one_line_and_no_partial_file(tmp_path, argv):
    proc = shell(argv, tmp_path, capture_output=True, text=True, preexec_fn=_limit(1000))
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    line = one_line(proc.stderr, argv[0])
    assert "File too large" in line
    left = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert left == [], left                    # no output, no temporary


@pytest.mark.parametrize("argv", [["scenario", "join"], ["bounds", *CHEAP_BOUNDS], ["run", "--no-rrd", *CHEAP_RUN],
                                  ["mc", *CHEAP_MC]], ids=["scenario", "bounds", "run", "mc"])
def test_a_full_stdout_is_one_line(tmp_path, argv):
    with open("/dev/full", "w") as full:
        proc = shell(argv, tmp_path, stdout=full, stderr=subprocess.PIPE, text=True)
    assert proc.returncode == 1, proc.stderr
    assert "No space left on device" in one_line(proc.stderr, argv[0])


@pytest.mark.parametrize("argv", [["scenario", "join", "--json", "s.json"], ["run", "--no-rrd", *CHEAP_RUN]],
                         ids=["scenario", "run"])
def test_a_stdout_closed_early_stops_quietly(tmp_path, argv):
    env = {**os.environ, "RERUN_ANALYTICS": "off"}
    proc = subprocess.Popen([sys.executable, "-m", "tracking.cli", *argv], cwd=tmp_path, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()                         # the reader is gone before anything is printed
    err = proc.stderr.read()
    # as a coreutils program SIGPIPE ends: no word, the shell's 128 + 13; the files asked for are written
    assert proc.wait(120) == 141, err
    assert err == ""
    assert "--json" not in argv or json.loads((tmp_path / "s.json").read_text())


# ---------------------------------------------------------------------------------------------------------------
# numbers: ranges, degenerate windows, memory


NUMBERS = [
    (["bounds", *CHEAP_BOUNDS, "--seed", "-1"], "--seed"),
    (["bounds", *CHEAP_BOUNDS, "--seed", "nan"], "--seed"),
    (["bounds", *CHEAP_BOUNDS[:-2], "--trials", "1"], "--trials"),
    (["bounds", *CHEAP_BOUNDS[:-2], "--trials", "-5"], "--trials"),
    (["bounds", *CHEAP_BOUNDS[:-2], "--trials", "inf"], "--trials"),
    (["bounds", *CHEAP_BOUNDS[:-2], "--trials", "2.5"], "--trials"),
    (["bounds", *CHEAP_BOUNDS[:-2], "--trials", "1e12"], "--trials"),
    (["bounds", *CHEAP_BOUNDS[:-2], "--trials", "1000000"], "--trials"),
    (["run", "--no-rrd", "--duration", "1e-6"], "--duration"),
    (["run", "--no-rrd", "--duration", "0.009"], "--duration"),
    (["run", "--no-rrd", "--duration", "nan"], "--duration"),
    (["run", "--no-rrd", "--duration", "-inf"], "--duration"),
    (["run", "--no-rrd", "--seed", "-1"], "--seed"),
    (["run", "--no-rrd", "--trials", "1000000000000"], "--trials"),
    (["run", "--no-rrd", "--start", "nan"], "--start"),
    (["run", "--no-rrd", "--n-sigma", "inf"], "--n-sigma"),
    (["mc", *CHEAP_MC[:-5], "--duration", "1e-6"], "--duration"),
    (["mc", *CHEAP_MC[:-3], "--trials", "1000000000000"], "--trials"),
    (["mc", *CHEAP_MC, "--runs", "0"], "--runs"),
    (["mc", *CHEAP_MC, "--runs", "100000000000"], "--runs"),
    (["mc", *CHEAP_MC, "--workers", "1000000"], "--workers"),
    (["mc", *CHEAP_MC, "--seed", "-1"], "--seed"),
    (["mc", *CHEAP_MC, "--connect-timeout", "nan"], "--connect-timeout"),
    (["mc", *CHEAP_MC, "--start", "inf"], "--start"),
]


@pytest.mark.parametrize("argv,option", NUMBERS, ids=[" ".join(a[:1] + a[-2:]) for a, _ in NUMBERS])
def test_out_of_range_numbers_name_the_option(tmp_path, monkeypatch, capsys, argv, option):
    monkeypatch.chdir(tmp_path)
    with mock.patch("tracking.cli.run.run_study", side_effect=AssertionError("work started")), \
            mock.patch("tracking.cli.bounds.bound_sweep", side_effect=AssertionError("work started")), \
            mock.patch("tracking.cli.mc.run_monte_carlo", side_effect=AssertionError("work started")):
        rc = vlp(argv)
    line = one_line(capsys.readouterr().err, argv[0])
    assert rc == 2 and option in line, line
    assert list(tmp_path.iterdir()) == []


def test_memory_refusal_names_trials_and_what_fits(capsys):
    assert vlp(["bounds", *CHEAP_BOUNDS[:-2], "--trials", "1000000"]) == 2
    line = one_line(capsys.readouterr().err, "bounds")
    assert "--trials 1000000 needs about" in line and "GiB" in line and "at most" in line


@pytest.mark.parametrize("trials", ["2", "3", "4"])
def test_bounds_with_few_trials_reports_zero_sampled_variances(tmp_path, capsys, trials):
    # RToF's counter is quantised: at short range K <= 4 draws are often all equal, a sampled variance of 0
    js = tmp_path / "b.json"
    rc = vlp(["bounds", "--scenario", "join", "--method", "rtof", "--noise", "low", "--trials", trials,
              "--json", str(js)])
    out, err = capsys.readouterr()
    assert rc == 0, err
    doc = json.loads(js.read_text())
    bad = [r for r in doc["reason"] if r.startswith("sampled variance 0")]
    assert bad, "expected some steps with all-equal draws at this K"
    assert all(not v for v, r in zip(doc["valid"], doc["reason"]) if r.startswith("sampled variance 0"))
    assert f"K = {trials} trials" in bad[0] and "sampled variance 0" in out


# ---------------------------------------------------------------------------------------------------------------
# property-based fuzz of the argument space

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

HOSTILE_TEXT = ["", " ", "-1", "0", "nan", "inf", "-inf", "1e308", "1e-6", "ü", "😀", "\t", "--", "1e12",
                "99999999999999999999"]
HOSTILE_PATHS = ["", "dir", "file/x.out", "missing/x.out", "null", "sock", "ü.out", "😀/x", "dir/", "."]
GOOD_PATHS = ["a.json", "b.out", "ünï.json", "dir/c.out"]


def _paths():
    return st.sampled_from(HOSTILE_PATHS + GOOD_PATHS)


def _opt(name, values):
    return st.one_of(st.just([]), st.builds(lambda v: [name, v], values))


def _join(*parts):
    return st.tuples(*parts).map(lambda ps: [x for p in ps for x in p])


def _cheap_number(good):
    return st.sampled_from([good] * 3 + HOSTILE_TEXT)


SCENARIO_ARGS = _join(st.builds(lambda n: [n], st.sampled_from(["join", "platoon", "robot", "", "nope", "ü"])),
                      _opt("--json", _paths()), _opt("--png", st.sampled_from(HOSTILE_PATHS + ["p.png"])))
BOUNDS_ARGS = _join(
    st.builds(lambda s, m, n: ["--scenario", s, "--method", m, "--noise", n],
              st.sampled_from(["lane-change", "lane-change", "join", "", "ü"]),
              st.sampled_from(["aoa2", "rtof", "pdoa", "lidar"]), st.sampled_from(["low", "high", "nan"])),
    st.builds(lambda k: ["--trials", k], _cheap_number("3")), _opt("--seed", _cheap_number("1")),
    _opt("--json", _paths()))
RUN_ARGS = _join(
    st.builds(lambda s: ["--scenario", s], st.sampled_from(["platoon", "join", "robot", "", "😀"])),
    st.builds(lambda d: ["--duration", d], st.sampled_from(["0.05"] * 4 + ["", "-1", "0", "nan", "inf", "1e-6",
                                                                            "ü"])),
    st.builds(lambda k: ["--trials", k], _cheap_number("3")), _opt("--seed", _cheap_number("2")),
    _opt("--start", st.sampled_from(["valid", "0", "-1", "nan", "inf", ""])),
    _opt("--n-sigma", _cheap_number("2")), _opt("--filter", st.sampled_from(["ekf", "ukf", "", "pf"])),
    st.one_of(st.just(["--no-rrd"]), st.builds(lambda p: ["--rrd", p], _paths())),
    _opt("--json", _paths()))
MC_ARGS = _join(
    st.builds(lambda s, m: ["--scenario", s, "--method", m, "--filter", "ekf"],
              st.sampled_from(["platoon", "robot", "", "ü"]), st.sampled_from(["rtof", "rss", "x"])),
    st.builds(lambda r: ["--runs", r], _cheap_number("1")),
    st.builds(lambda d: ["--duration", d], st.sampled_from(["0.05"] * 4 + ["-1", "nan", "inf", "1e-6"])),
    st.builds(lambda k: ["--trials", k], _cheap_number("3")), _opt("--seed", _cheap_number("0")),
    _opt("--workers", st.sampled_from(["0", "-1", "nan", "1e9", "x", "100000"])),
    _opt("--connect-timeout", st.sampled_from(["0", "-1", "nan", "inf"])),
    _opt("--start", _cheap_number("0")), _opt("--out", st.sampled_from(HOSTILE_PATHS + ["study"])),
    _opt("--json", _paths()), st.just(["--no-progress"]))
FIGURES_ARGS = _join(
    st.builds(lambda p: ["--out", p], st.sampled_from(HOSTILE_PATHS + ["figs", "dir/figs", "ü"])),
    _opt("--only", st.sampled_from(["002-fig2", "nope", ""])), _opt("--json", _paths()))

COMMANDS = {"scenario": SCENARIO_ARGS, "bounds": BOUNDS_ARGS, "run": RUN_ARGS, "mc": MC_ARGS,
            "figures": FIGURES_ARGS}


def _fake_make_all(out, quick=False, only=None, log=None):
    out = Path(out)
    (out / "index.json").write_text(json.dumps({"quick": quick, "figures": [], "skipped": []}))
    (out / "captions.md").write_text("")
    return []


@contextlib.contextmanager
def _arena():
    """A fresh directory with a file, a directory, a /dev/null node and a socket, as the current directory."""
    old = os.getcwd()
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        (d / "file").write_text("x")
        (d / "dir").mkdir()
        with contextlib.suppress(PermissionError):
            os.mknod(d / "null", stat.S_IFCHR | 0o666, os.makedev(1, 3))
        s = socket.socket(socket.AF_UNIX)
        s.bind(str(d / "sock"))
        s.close()
        os.chdir(d)
        try:
            yield d
        finally:
            os.chdir(old)


def _tree(d: Path) -> set:
    return {str(p.relative_to(d)) for p in d.rglob("*")}


def _requested(argv) -> set:
    """Paths a successful command may create (the outputs asked for, the default recording of run)."""
    want = set()
    for i, a in enumerate(argv[:-1]):
        if a in ("--json", "--png", "--rrd", "--out"):
            want.add(os.path.normpath(argv[i + 1]))
    if argv[0] == "run" and "--no-rrd" not in argv and "--rrd" not in argv:
        want.add("vlp-track-run.rrd")
    return want


class _FullStream(io.TextIOBase):
    """A text stream on a full disk: every write fails with ENOSPC."""

    def __init__(self, encoding: str):
        self._encoding = encoding

    @property
    def encoding(self):
        return self._encoding

    def writable(self):
        return True

    def write(self, text):
        raise OSError(errno.ENOSPC, "No space left on device")


class _Kept(io.BytesIO):
    """Bytes that stay readable after the text stream over them is closed (or collected)."""

    def close(self):
        pass


ENVIRONMENTS = st.fixed_dictionaries({
    "encoding": st.sampled_from(["utf-8", "ascii", "latin-1"]),
    "stdout": st.sampled_from(["ok", "ok", "ok", "closed", "full"]),
    "stderr": st.sampled_from(["ok", "ok", "ok", "closed", "full"]),
})
"""The process's environment: the terminal's encoding (PYTHONIOENCODING / LC_ALL), stdout and stderr usable,
closed (``>&-``: None) or full (``> /dev/full``)."""


@contextlib.contextmanager
def _environment(env):
    """sys.stdout / sys.stderr as ``env`` says, in-process; yields the bytes written to each."""
    raw = {"stdout": _Kept(), "stderr": _Kept()}

    def stream(name):
        if env[name] == "closed":
            return None
        if env[name] == "full":
            return _FullStream(env["encoding"])
        return io.TextIOWrapper(raw[name], encoding=env["encoding"], errors="strict", write_through=True)
    old = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = stream("stdout"), stream("stderr")
    try:
        yield raw
    finally:
        sys.stdout, sys.stderr = old


def check_property(command, args, capsys, env=None):
    env = env or {"encoding": "utf-8", "stdout": "ok", "stderr": "ok"}
    argv = [command, *args]
    with _arena() as d, mock.patch("tracking.cli.figures.make_all", _fake_make_all):
        before = _tree(d)
        with _environment(env) as raw:
            rc = vlp(argv)
        err = raw["stderr"].getvalue().decode(env["encoding"])
        assert "Traceback" not in err, err
        assert rc in (0, 1, 2), (argv, env, rc, err)
        new = _tree(d) - before
        allowed = _requested(argv)
        # an output, a file inside a requested --out, or a directory created on the way to one
        stray = {p for p in new if not any(a == "." or p == a or p.startswith(a.rstrip("/") + "/") or
                                           a.startswith(p + "/") for a in allowed)}
        if env["stdout"] == "closed":
            assert rc in (1, 2) and not new, (argv, env, rc, new)      # refused before any work
        elif rc == 0 or env["stdout"] == "full":
            assert not stray, (argv, env, stray)       # a full stdout loses no file: they are written first
        else:
            assert not new, (argv, new)
        if rc != 0 and env["stderr"] == "ok":
            assert len(err.strip().splitlines()) == 1, (argv, env, err)
            assert err.startswith(f"vlp-track {command}: error:") or err.startswith("vlp-track: error:"), err
        assert not [p for p in new if p.endswith(".part")], (argv, new)


FAST = settings(max_examples=6, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
SLOW = settings(max_examples=80, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


def _fuzz(command, config):
    @config
    @given(args=COMMANDS[command], env=ENVIRONMENTS)
    def test(capsys, args, env):
        check_property(command, args, capsys, env)
    return test


for _name in COMMANDS:
    globals()[f"test_fuzz_{_name}"] = _fuzz(_name, FAST)
    globals()[f"test_fuzz_{_name}_long"] = pytest.mark.slow(_fuzz(_name, SLOW))


# ---------------------------------------------------------------------------------------------------------------
# paths the system refuses: a name too long, a loop of symlinks, a file used as a directory, a file that cannot be
# created beside its target — one line naming the option, exit 2, before any work, nothing written

PATH_OPTIONS = OUTPUTS + [
    (["figures", "--quick", "--only", "002-fig2"], "--out"),
    (["figures", "--quick", "--only", "002-fig2", "--out", "figs"], "--json"),
    (["mc", *CHEAP_MC], "--json"),
    (["mc", *CHEAP_MC], "--out"),
]
PATH_IDS = [f"{a[0]} {o}" for a, o in PATH_OPTIONS]
FILE_OPTIONS = [(a, o) for a, o in PATH_OPTIONS if not (o == "--out")]


@contextlib.contextmanager
def no_work():
    with mock.patch("tracking.cli.run.run_study", side_effect=AssertionError("work started")), \
            mock.patch("tracking.cli.bounds.bound_sweep", side_effect=AssertionError("work started")), \
            mock.patch("tracking.cli.mc.run_monte_carlo", side_effect=AssertionError("work started")), \
            mock.patch("tracking.cli.figures.make_all", side_effect=AssertionError("work started")):
        yield


@pytest.mark.parametrize("path", ["n" * 300, "deep/" + "n" * 300 + "/x", "loop", "loop/x"],
                         ids=["name too long", "directory name too long", "symlink loop", "loop as parent"])
@pytest.mark.parametrize("base,option", PATH_OPTIONS, ids=PATH_IDS)
def test_a_path_the_system_refuses_is_one_line_naming_the_option(tmp_path, monkeypatch, capsys, base, option, path):
    monkeypatch.chdir(tmp_path)
    os.symlink("loop2", "loop1")
    os.symlink("loop1", "loop2")
    os.symlink("loop1", "loop")
    os.mkdir("deep")
    before = sorted(os.listdir(tmp_path))
    with no_work():
        rc = vlp(_argv(base, option, path))
    line = one_line(capsys.readouterr().err, base[0])
    assert rc == 2 and option in line, line
    assert any(r in line for r in ("File name too long", "Too many levels of symbolic links")), line
    assert sorted(os.listdir(tmp_path)) == before


@pytest.mark.parametrize("base,option", FILE_OPTIONS, ids=[f"{a[0]} {o}" for a, o in FILE_OPTIONS])
def test_a_file_path_ending_in_a_slash_is_refused_not_the_file_replaced(tmp_path, monkeypatch, capsys, base, option):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "existing.txt").write_text("keep me")
    for path in ("existing.txt/", "missing.txt/", "existing.txt/."):
        with no_work():
            rc = vlp(_argv(base, option, path))
        line = one_line(capsys.readouterr().err, base[0])
        assert rc == 2 and option in line and "Not a directory" in line, line
    assert (tmp_path / "existing.txt").read_text() == "keep me"
    assert sorted(os.listdir(tmp_path)) == ["existing.txt"]


@pytest.mark.parametrize("base,option", FILE_OPTIONS, ids=[f"{a[0]} {o}" for a, o in FILE_OPTIONS])
def test_a_file_that_cannot_be_created_beside_its_target_is_refused_before_work(tmp_path, monkeypatch, capsys,
                                                                                base, option):
    monkeypatch.chdir(tmp_path)
    argv = _argv(base, option, "/proc/version")
    if base[0] == "run" and option == "--json":
        argv = [a for a in argv if a != "--no-rrd"]          # a recording is asked for: none may be left behind
    with no_work():
        rc = vlp(argv)
    line = one_line(capsys.readouterr().err, base[0])
    assert rc == 2 and option in line and "no file can be created in '/proc'" in line, line
    assert os.listdir(tmp_path) == []


def test_run_json_in_proc_is_refused_before_the_work_and_no_recording_is_left(tmp_path):
    proc = shell(["run", *CHEAP_RUN, "--json", "/proc/version"], tmp_path, capture_output=True, text=True)
    assert proc.returncode == 2 and "--json" in one_line(proc.stderr, "run")
    assert proc.stdout == "" and os.listdir(tmp_path) == []
