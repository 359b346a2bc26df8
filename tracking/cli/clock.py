"""The age of this process, from the operating system's record of its start (imports and interpreter start-up
included), for the real-time factor that ``vlp-track run`` prints.

A timer started inside the program misses what the user waited for before it: the interpreter, the imports of
numpy, scipy, filterpy and the project, the argument parsing. The OS knows when the process was created: on
Linux ``/proc/self/stat`` (field 22, ``starttime``, in clock ticks since boot, ``os.sysconf('SC_CLK_TCK')`` per
second) against ``/proc/uptime`` (seconds since boot, 10 ms resolution), elsewhere
``psutil.Process().create_time()`` where psutil is installed. /proc comes first because psutil adds the start
ticks to the boot time of ``/proc/stat``'s ``btime``, a whole second: its age is off by up to 1 s (measured
here: 0.095 s).
"""

from __future__ import annotations

import os
import time

from tracking.errors import TrackingError

__all__ = ["process_age", "process_age_from_proc", "process_start_time"]


def process_age_from_proc(stat_text: str, uptime_text: str, ticks_per_second: float) -> float:
    """Age [s] of a process from the text of its ``/proc/PID/stat`` and of ``/proc/uptime``.

    The command name (field 2) is in parentheses and may hold spaces, so fields are counted after its closing
    parenthesis: ``starttime`` is field 22 of the line, the 20th after the name.

    Raises
    ------
    TrackingError
        ``ticks_per_second`` not > 0, or texts that are not in the kernel's format.
    """
    if not ticks_per_second > 0:
        raise TrackingError(f"ticks_per_second must be > 0, got {ticks_per_second!r}")
    try:
        fields = stat_text[stat_text.rindex(")") + 2:].split()
        start_ticks = int(fields[19])
        uptime = float(uptime_text.split()[0])
    except (ValueError, IndexError) as exc:
        raise TrackingError(f"/proc/self/stat or /proc/uptime not in the kernel's format ({exc})") from None
    return max(uptime - start_ticks / ticks_per_second, 0.0)


def process_start_time() -> float:
    """Creation time of this process [s since the epoch, ``time.time()``'s clock].

    Raises
    ------
    TrackingError
        Neither ``/proc`` nor psutil is available.
    """
    now = time.time()
    try:
        with open("/proc/self/stat") as f:
            stat = f.read()
        with open("/proc/uptime") as f:
            uptime = f.read()
        return now - process_age_from_proc(stat, uptime, os.sysconf("SC_CLK_TCK"))
    except (OSError, ValueError, AttributeError) as first:
        try:
            import psutil  # optional: not a dependency of the package
        except ImportError:
            raise TrackingError(f"cannot read the process start time: no /proc ({first}) and no psutil") from None
        return float(psutil.Process().create_time())


def process_age() -> float:
    """Seconds since this process was created (:func:`process_start_time`), ≥ 0."""
    return max(time.time() - process_start_time(), 0.0)
