"""The ``vlp-track`` command line: ``scenario``, ``bounds``, ``run``, ``track``, ``mc``, ``figures``.

Every error caused by bad input (a ``ValueError``) is one line on stderr and exit status 2; an output that cannot
be written (full disk, file size limit, full stdout) is one line and exit status 1; a reader of stdout that went
away (``vlp-track mc | head``) ends the command quietly with status 141, as a coreutils program killed by SIGPIPE,
once the files it was asked for are written; SIGINT, SIGTERM and SIGHUP stop it through the same clean-up with 130,
143 and 129 (docs/RELIABILITY.md). Text the terminal cannot encode is spelled in ASCII, and diagnostics on a closed
or full stderr are dropped (:mod:`tracking.cli.process`).
"""

from __future__ import annotations

import argparse
import errno
import importlib
import os
import signal
import sys

from tracking import __version__
from tracking.cli.process import Terminated, console_streams, terminate_like_interrupt
from tracking.errors import ClusterError
from tracking.io import OutputError

BROKEN_PIPE_STATUS = 128 + 13
"""Exit status when stdout's reader went away: what a shell reports for a program SIGPIPE ended (``yes | head``)."""


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


COMMANDS = {
    "scenario": "ground truth and per-step geometry of a scenario",
    "bounds": "per-step sqrt(CRLB) of the tracked position over a scenario (000 Figs. 4-6; the robot: 001)",
    "run": "one tracked run: summary table, rerun recording",
    "track": "a tracker on a measurement table (CSV or Parquet): summary table, recording, NIS and whiteness",
    "mc": "Monte Carlo consistency study (serial or Dask), resumable",
    "figures": "every reproduced seed figure and the tracking figures",
}
"""Subcommand → one line for ``vlp-track --help``; each is the module ``tracking.cli.<name>`` with
``add_parser(subparsers)`` and ``run(args) -> int``."""


def command_of(argv: list[str]) -> str | None:
    """The subcommand named in ``argv`` (its first word that is not an option), or None."""
    for word in argv:
        if not word.startswith("-"):
            return word if word in COMMANDS else None
    return None


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``vlp-track`` parser. Only ``command``'s module is imported (with what it needs to run); the others get
    a one-line stub, so ``vlp-track --help`` imports no physics and no study (start-up cost)."""
    parser = OneLineParser(
        prog="vlp-track",
        description="Tracking and fusing visible light positioning (VLP) measurements: VLC physics, "
                    "Cramér-Rao bounds, EKF/UKF trackers and their consistency.")
    parser.add_argument("--version", action="version", version=f"vlp-track {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name, summary in COMMANDS.items():
        if name == command:
            importlib.import_module(f"tracking.cli.{name}").add_parser(sub)
        else:
            sub.add_parser(name, help=summary, add_help=False)
    return parser


def _say(line: str) -> None:
    """One line on stderr, even if stderr itself is gone."""
    try:
        print(line, file=sys.stderr, flush=True)
    except (OSError, ValueError, AttributeError):
        pass


def _is_broken_pipe(exc: OSError) -> bool:
    return isinstance(exc, BrokenPipeError) or exc.errno == errno.EPIPE


def _drop_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's flush at exit does not print a second error."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):
        pass
    sys.stdout = open(os.devnull, "w")  # noqa: SIM115


def _stdout_error(command: str, exc: OSError) -> int:
    """A full stdout is one line and status 1; a reader that went away is quiet, status 141 (coreutils: a program
    writing into a closed pipe ends by SIGPIPE without a word, and the shell reports 128 + 13)."""
    _drop_stdout()
    if _is_broken_pipe(exc):
        return BROKEN_PIPE_STATUS
    _say(f"vlp-track {command}: error: cannot write to stdout: {exc.strerror or exc}")
    return 1


def main(argv: list[str] | None = None, *, fork_recording: bool = False) -> int:
    """Run one subcommand. Exit status: 0 done; 2 bad input (one line on stderr, nothing written); 1 an output
    could not be written (full disk, file size limit, full stdout: one line, no partial file); 141 stdout's reader
    went away (quiet); 130 interrupted (SIGINT), 143 / 129 terminated (SIGTERM / SIGHUP), no temporary file left.
    ``fork_recording`` (the console script): ``run`` may write its recording in a forked process that imports rerun
    during the run (:mod:`tracking.cli.recorder`)."""
    with console_streams(), terminate_like_interrupt():
        try:
            return _main(argv, fork_recording)
        except Terminated as exc:                # before a command was chosen (while importing its modules)
            _say(f"vlp-track: terminated by {exc.name}")
            return exc.exit_status


def _main(argv: list[str] | None, fork_recording: bool) -> int:
    try:
        # a file size limit (ulimit -f) then fails the write with EFBIG instead of killing the process
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    except (AttributeError, ValueError, OSError):
        pass
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(command_of(argv))
    args, extras = parser.parse_known_args(argv)
    if extras:
        # name the subcommand whose options were wrong (argparse would blame the top-level parser)
        prog = f"vlp-track {args.command}" if args.command else "vlp-track"
        _say(f"{prog}: error: unrecognized arguments: {' '.join(extras)}")
        return 2
    if args.command is None:
        parser.print_help()
        return 0
    if sys.stdout is None:
        _say(f"vlp-track {args.command}: error: stdout is closed; redirect it (e.g. > /dev/null) instead")
        return 1
    args.fork_recording = fork_recording
    try:
        rc = int(args.func(args) or 0)
        sys.stdout.flush()
        # a failed stdout did not stop the work (tracking.console): its files are written, now say so
        failed = getattr(sys.stdout, "error", None)
        if isinstance(failed, OSError):
            return _stdout_error(args.command, failed)
        if failed is not None:
            _say(f"vlp-track {args.command}: error: cannot write to stdout: {failed}")
            _drop_stdout()
            return 1
        return rc
    except UnicodeError as exc:
        # text the console streams could not take is spelled in ASCII; this is a file name or a library's text,
        # not the user's input
        _say(f"vlp-track {args.command}: error: cannot convert text: {exc}")
        return 1
    except ValueError as exc:
        _say(f"vlp-track {args.command}: error: {exc}")
        return 2
    except (ClusterError, OutputError) as exc:
        # a cluster's failure: the finished runs are saved (the message says where), one line, not its traceback;
        # an output's: its temporary has been removed by tracking.io, nothing partial is left
        _say(f"vlp-track {args.command}: error: {exc}")
        return 1
    except MemoryError:
        _say(f"vlp-track {args.command}: error: out of memory; use fewer trials, runs or a shorter --duration")
        return 1
    except OSError as exc:
        if _is_stdout_error(exc):
            return _stdout_error(args.command, exc)
        where = f" {exc.filename!r}" if exc.filename else ""
        _say(f"vlp-track {args.command}: error: {exc.strerror or exc}{where}")
        return 1
    except Terminated as exc:
        _say(f"vlp-track {args.command}: terminated by {exc.name}")
        return exc.exit_status
    except KeyboardInterrupt:
        _say(f"vlp-track {args.command}: interrupted")
        return 130


FAST_EXIT = frozenset({"run"})
"""Commands after which the console script leaves the process with ``os._exit`` (:func:`entry`)."""


def entry() -> None:
    """The ``vlp-track`` console script: :func:`main`, then the exit.

    After a command of :data:`FAST_EXIT` has returned, everything it writes is complete: its files are closed and
    renamed (``tracking.io``'s atomic writes), a rerun recording is drained from memory before it is written, and
    stdout / stderr are flushed here. What is left is the interpreter's teardown — finalising some 2000 modules
    (numpy, scipy, pyarrow, rerun) and rerun's at-exit shutdown — measured at 0.1-0.15 s after ``run --no-rrd``
    and 0.25-0.8 s after a run with its recording, on a loaded 2-core machine, against 0.02-0.05 s with
    ``os._exit`` (``tests/bench/bench_startup.py``). So the process leaves with ``os._exit(status)``. If the flush
    fails, or for other commands, it exits normally (``sys.exit``). :func:`main` itself never exits, so tests and
    notebooks call it in-process."""
    argv = sys.argv[1:]
    rc = main(argv, fork_recording=True)
    if command_of(argv) in FAST_EXIT:
        try:
            sys.stdout.flush()
            sys.stderr.flush()
        except (OSError, ValueError, AttributeError):
            sys.exit(rc)
        os._exit(rc)
    sys.exit(rc)


def _is_stdout_error(exc: OSError) -> bool:
    """A write to stdout failed (print / flush raise OSError without a file name)."""
    return isinstance(exc, BrokenPipeError) or (exc.filename is None and exc.errno in (
        errno.ENOSPC, errno.EPIPE, errno.EIO, errno.EFBIG, errno.EBADF, errno.EDQUOT))


if __name__ == "__main__":
    entry()
