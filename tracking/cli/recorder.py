"""The recording of ``vlp-track run`` written by a forked child that imports rerun while the parent runs the study.

Importing rerun (with pyarrow and its generated archetypes) is the largest single start-up cost of a recorded run,
0.3-0.75 s of CPU here, and it does not depend on the run. A thread cannot overlap it with the study (both hold the
GIL), a fork can: :class:`ForkedRecorder` forks right after the arguments are checked — the child inherits every
module imported so far, copy-on-write, and imports only rerun — and while the parent computes the study the child
waits on a pipe. The parent then sends the pickled :class:`~tracking.studies.results.RunResult` (about 1 MB for
the default 6 s run, a millisecond), the child builds and writes the .rrd exactly as in-process
(:func:`tracking.views.rerun.write_recording`: in memory, written atomically) and answers with its
:class:`~tracking.views.rerun.RecordingInfo` or the exception it raised, which the parent raises again (bad input:
one line and exit 2; a failed write: exit 1, no partial file). The child leaves with ``os._exit``: no at-exit
handler, no stdio buffer of the parent is run or flushed twice.

Measured on this 2-core machine, idle, ``vlp-track run`` on its defaults, 5 interleaved runs (with
``PYTHONDONTWRITEBYTECODE=1``, as here): 1.21-1.52 s from process start to exit with the fork, 1.66-2.09 s with the
recording written in-process. Forking at process start instead, before the study's modules are imported, was slower
(1.32-1.80 s): the child then has to import them itself (:mod:`tracking.views.rerun` pulls in most of the package
and scipy, 0.36 s alone), on the core the parent is importing on.

Used only by the console script (``tracking.cli.commands.entry``) on Linux (``os.fork``), when rerun is not yet
imported and a CPU is idle (:func:`can_fork`); elsewhere, and when the fork fails, the recording is written
in-process. ``import_time`` of the returned
info is the child's rerun import, which overlapped the study; ``wall_time`` is what the parent waited for.
"""

from __future__ import annotations

import math
import os
import pickle
import signal
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from tracking.cli.run_summary import CONFIDENCE
from tracking.errors import TrackingError
from tracking.io import check_writable
from tracking.views.rerun import RecordingInfo, write_recording

__all__ = ["ForkedRecorder", "Recorded", "can_fork", "idle_cpus", "recorded", "recording_output", "start_recorder"]

STOP_TIMEOUT = 10.0
"""Seconds a terminated parent waits for the recording process to clean up before it kills it."""


def idle_cpus() -> float:
    """CPUs this process may use minus the 1-minute load average (≤ 0 when the machine is busy)."""
    try:
        cpus = len(os.sched_getaffinity(0))
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return 0.0
    return cpus - load


def can_fork() -> bool:
    """Linux with ``os.fork``, rerun not imported yet (otherwise there is nothing to overlap) and a CPU to spare
    (:func:`idle_cpus` ≥ 1): on a loaded 2-core machine (load 6) the child only competes with the study, and the
    forked run was slower, 4.46 s against 3.71 s to exit (median of 5, interleaved)."""
    return sys.platform.startswith("linux") and hasattr(os, "fork") and "rerun" not in sys.modules \
        and idle_cpus() >= 1.0


def _read_all(fd: int) -> bytes:
    chunks = []
    while True:
        chunk = os.read(fd, 1 << 20)
        if not chunk:
            return b"".join(chunks)
        chunks.append(chunk)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


class ForkedRecorder:
    """Fork a child that imports rerun now and writes the recording of the result :meth:`finish` sends it.

    Parameters
    ----------
    path : Path
        Where the .rrd goes (checked writable by the caller).
    n_sigma, confidence : float
        As :func:`tracking.views.rerun.write_recording`.

    Raises
    ------
    OSError
        The fork or the pipes failed (the caller then records in-process).
    """

    def __init__(self, path, n_sigma: float, confidence: float):
        self.path = Path(path)
        self.n_sigma = float(n_sigma)
        self.confidence = float(confidence)
        sys.stdout.flush()
        sys.stderr.flush()
        to_child_r, to_child_w = os.pipe()
        to_parent_r, to_parent_w = os.pipe()
        pid = os.fork()
        if pid == 0:                                                     # the child never returns
            os.close(to_child_w)
            os.close(to_parent_r)
            self._child(to_child_r, to_parent_w)
        os.close(to_child_r)
        os.close(to_parent_w)
        self.pid = pid
        self._send = to_child_w
        self._reply = to_parent_r

    def _child(self, inbox: int, outbox: int) -> None:
        status = 0
        try:
            t0 = time.perf_counter()
            import rerun  # noqa: F401
            import rerun.blueprint  # noqa: F401
            import_time = time.perf_counter() - t0
            data = _read_all(inbox)
            if not data:                                                 # the parent gave up: nothing to write
                os._exit(0)
            result = pickle.loads(data)
            info = write_recording(result, self.path, n_sigma=self.n_sigma, confidence=self.confidence)
            reply = ("ok", (str(info.path), info.n_bytes, info.wall_time, import_time, info.recording_id))
        except BaseException as exc:  # noqa: BLE001 - every failure goes back to the parent, which raises it
            try:
                pickle.dumps(exc)
                reply = ("error", exc)
            except Exception:  # noqa: BLE001
                reply = ("error", TrackingError(f"writing the recording failed: {type(exc).__name__}: {exc}"))
        try:
            _write_all(outbox, pickle.dumps(reply))
            os.close(outbox)
        except BaseException:  # noqa: BLE001 - the parent sees no reply and says so
            status = 1
        os._exit(status)

    def finish(self, result) -> RecordingInfo:
        """Send ``result``, wait for the child; its :class:`RecordingInfo` (``wall_time``: this wait), or raise what
        the child raised."""
        t0 = time.perf_counter()
        try:
            try:
                _write_all(self._send, pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))
            except BrokenPipeError:
                pass                                                     # the child failed early: its reply says why
            finally:
                self._close("_send")
            data = _read_all(self._reply)
        except BaseException:
            # interrupted or terminated while the child writes: it must stop too, through its own clean-up (its
            # temporary .part is removed by tracking.io), before this process leaves
            self._stop()
            raise
        self._close("_reply")
        os.waitpid(self.pid, 0)
        if not data:
            raise TrackingError(f"the recording process (pid {self.pid}) exited without writing {self.path}")
        kind, payload = pickle.loads(data)
        if kind == "error":
            raise payload
        path, n_bytes, _, import_time, rid = payload
        return RecordingInfo(path=Path(path), n_bytes=n_bytes, wall_time=time.perf_counter() - t0,
                             import_time=import_time, recording_id=rid)

    def abort(self) -> None:
        """The study failed: tell the child there is nothing to write and reap it."""
        self._close("_send")
        self._close("_reply")
        os.waitpid(self.pid, 0)

    def _close(self, name: str) -> None:
        """Close the pipe end ``name`` once (its number may be reused by a later open)."""
        fd = getattr(self, name)
        if fd >= 0:
            setattr(self, name, -1)
            try:
                os.close(fd)
            except OSError:
                pass

    def _stop(self) -> None:
        """Send the child SIGTERM (its handler, inherited from :func:`tracking.cli.process.terminate_like_interrupt`,
        runs the clean-up of an interrupted write) and reap it; a child that has not ended after
        :data:`STOP_TIMEOUT` s is killed, so that this process never waits for good."""
        self._close("_send")
        self._close("_reply")
        try:
            os.kill(self.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        end = time.monotonic() + STOP_TIMEOUT
        while time.monotonic() < end:
            if os.waitpid(self.pid, os.WNOHANG)[0]:
                return
            time.sleep(0.01)
        os.kill(self.pid, signal.SIGKILL)
        os.waitpid(self.pid, 0)


def start_recorder(args, s: dict):
    """A :class:`ForkedRecorder` importing rerun alongside the study, when the console script asked for it
    (``args.fork_recording``), a recording is wanted (``s["rrd"]``) and a fork is possible; else None (in-process)."""
    if s["rrd"] is None or not getattr(args, "fork_recording", False) or not can_fork():
        return None
    try:
        return ForkedRecorder(s["rrd"], args.n_sigma, CONFIDENCE)
    except OSError:
        return None


@dataclass(frozen=True)
class Recorded:
    """What :func:`recorded` gives back: the command's result, its wall time [s] (the computation alone), the
    recording's info (None without one) and whether a forked child wrote it (its rerun import overlapped the run)."""

    result: object
    run_wall: float
    recording: RecordingInfo | None
    forked: bool


def recorded(args, s: dict, compute: Callable[[], object], without_truth: bool = False) -> Recorded:
    """Run ``compute()`` (a :class:`~tracking.studies.results.RunResult`) and write its recording to ``s["rrd"]``:
    through a forked recorder started before it (:func:`start_recorder`), aborted if ``compute`` raises, else
    in-process after it. ``without_truth``: a run may have no truth (``vlp-track track``), whose all-NaN bounds are
    not worth numpy's warnings."""
    recorder = start_recorder(args, s)
    t0 = time.perf_counter()
    try:
        result = compute()
    except BaseException:
        if recorder is not None:
            recorder.abort()
        raise
    run_wall = time.perf_counter() - t0
    info = None
    if recorder is not None:
        info = recorder.finish(result)
    elif s["rrd"] is not None:
        with warnings.catch_warnings():
            if without_truth:
                warnings.simplefilter("ignore", RuntimeWarning)
            info = write_recording(result, s["rrd"], n_sigma=args.n_sigma, confidence=CONFIDENCE)
    return Recorded(result, run_wall, info, recorder is not None)


def add_recording_options(p, default: str, spawn_help: str) -> None:
    """``--rrd PATH``, ``--no-rrd`` and ``--spawn`` (``run``, ``track``): where :func:`recording_output` finds the
    recording, ``default`` its file name without ``--rrd``; ``spawn_help`` the subcommand's help of ``--spawn``."""
    p.add_argument("--rrd", default=None, metavar="PATH",
                   help=f"where to write the recording (default: ./{default}); open it with: rerun PATH")
    p.add_argument("--no-rrd", action="store_true", help="do not write a recording")
    p.add_argument("--spawn", action="store_true", help=spawn_help)


def add_n_sigma_option(p) -> None:
    """``--n-sigma N``: the n of the recording's n-σ ellipses (``run``, ``track``)."""
    p.add_argument("--n-sigma", type=float, default=3.0, metavar="N",
                   help="n of the n-sigma covariance ellipses in the recording (default: 3)")


def recording_output(args, default: str) -> Path | None:
    """The recording's path from ``--rrd`` / ``--no-rrd`` (``default`` without either), checked writable before any
    work, with ``--n-sigma`` and ``--spawn``; None with ``--no-rrd``. Raises TrackingError naming the option."""
    if not (math.isfinite(args.n_sigma) and args.n_sigma > 0):
        raise TrackingError(f"--n-sigma must be finite and > 0, got {args.n_sigma}")
    if args.no_rrd and args.rrd is not None:
        raise TrackingError("--rrd and --no-rrd contradict each other; give one of them")
    if args.no_rrd and args.spawn:
        raise TrackingError("--spawn needs the recording; drop --no-rrd")
    if args.no_rrd:
        return None
    path = args.rrd if args.rrd is not None else default
    check_writable(path, "--rrd")
    return Path(path)
