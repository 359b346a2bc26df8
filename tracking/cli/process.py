"""What the ``vlp-track`` process meets from outside while it works: termination signals and its standard streams.

Signals. ``timeout``, ``docker stop`` and systemd stop a program with SIGTERM, a closed terminal sends SIGHUP. By
default either kills the process at once, leaving the ``.NAME.*.part`` temporary of a file being written. Inside
:func:`terminate_like_interrupt` both raise :class:`Terminated`, a ``KeyboardInterrupt``: every clean-up that a
Ctrl-C runs (the temporaries of ``tracking.io``, the study store, the forked recorder, the Dask client) runs, and
the CLI exits with 128 + the signal's number (143, 129), the shell's convention. A second termination signal
during that clean-up is ignored so that it cannot cut the clean-up short (SIGKILL still ends the process).

Streams. Inside :func:`console_streams` ``sys.stdout`` and ``sys.stderr`` are :class:`tracking.console.ConsoleStream`
s: text the terminal's encoding cannot hold is written with ASCII spellings (never a ``UnicodeEncodeError``, which
as a ``ValueError`` would read as bad input), and a stream that fails (closed, full, a reader that went away) keeps
its first error and drops later text instead of stopping the work; the CLI reports stdout's error once the files
are written. A closed descriptor 2 (``2>&-``) is pointed at ``/dev/null`` first, so that no output file opened later
can become descriptor 2 and receive a library's diagnostics.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

from tracking.console import ConsoleStream

__all__ = ["TERMINATING", "Terminated", "console_streams", "terminate_like_interrupt"]

TERMINATING = tuple(getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name))
"""The signals that end a run like Ctrl-C does (module docstring)."""


class Terminated(KeyboardInterrupt):
    """The process received ``signum`` (SIGTERM, SIGHUP): the work stops through the clean-up of Ctrl-C."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name

    @property
    def exit_status(self) -> int:
        """128 + the signal's number, as a shell reports a process the signal ended."""
        return 128 + self.signum


class _RaiseOnce:
    """The handler: the first termination signal raises :class:`Terminated`, later ones are ignored so that they
    cannot cut short the clean-up the first one started. (Setting SIG_IGN from the handler instead makes Python
    raise ``OSError: Signal N ignored due to race condition`` for a signal already pending, inside that clean-up.)"""

    def __init__(self):
        self.fired = False

    def __call__(self, signum, frame):
        if not self.fired:
            self.fired = True
            raise Terminated(signum)


@contextlib.contextmanager
def terminate_like_interrupt():
    """SIGTERM and SIGHUP raise :class:`Terminated` in the main thread while inside (module docstring); the previous
    handlers are restored on leaving. Elsewhere than in the main thread (signals cannot be handled there) nothing
    changes."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    handler = _RaiseOnce()
    old = {}
    try:
        for s in TERMINATING:
            old[s] = signal.signal(s, handler)
        yield
    finally:
        for s, previous in old.items():
            signal.signal(s, previous)


def _fd_open(fd: int) -> bool:
    try:
        os.fstat(fd)
    except OSError:
        return False
    return True


@contextlib.contextmanager
def console_streams():
    """``sys.stdout`` / ``sys.stderr`` as :class:`~tracking.console.ConsoleStream` s while inside; the previous
    objects are put back on leaving (module docstring)."""
    if not _fd_open(2):
        with contextlib.suppress(OSError):
            devnull = os.open(os.devnull, os.O_WRONLY)
            if devnull != 2:
                os.dup2(devnull, 2)
                os.close(devnull)
    out, err = sys.stdout, sys.stderr
    sys.stdout = new_out = out if out is None or isinstance(out, ConsoleStream) else ConsoleStream(out)
    sys.stderr = new_err = err if isinstance(err, ConsoleStream) else ConsoleStream(err)
    try:
        yield
    finally:
        # a stream replaced inside (a broken stdout pointed at /dev/null) stays replaced
        if sys.stdout is new_out:
            sys.stdout = out
        if sys.stderr is new_err:
            sys.stderr = err
