"""File output: pre-work path checks, atomic writes of regular files, direct writes to devices and FIFOs.

Rules (docs/RELIABILITY.md):

* an output path is checked before any work (:func:`check_writable`): empty, a directory, a socket or block device,
  a missing or non-directory parent, an unwritable directory are refused with one line naming the option;
* symlinks are resolved and the rule applies to their target;
* a regular file (or a new path) is written to a temporary name beside the target and renamed over it
  (``os.replace``): an interrupted or failed write (full disk, file size limit) leaves the old file or nothing;
* a character device or FIFO (``/dev/null``, ``/dev/stdout``, a named pipe) and a ``/proc/<pid>/fd/N`` link are
  written to directly (opened for writing, never truncated, never replaced);
* a write that fails (ENOSPC, EFBIG, EIO, ...) raises :class:`OutputError` (an ``OSError``) naming the path;
  the CLI turns it into one line on stderr.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import re
import stat
import sys
import tempfile
from pathlib import Path

import numpy as np  # here, not at import: the CLI's start-up (--help) must not pay for numpy

from tracking.errors import TrackingError

_FD_LINK = re.compile(r"^/proc/(?:self|thread-self|\d+)(?:/task/\d+)?/fd/(\d+)$")


class OutputError(OSError):
    """Writing an output failed (disk full, file too large, I/O error); ``str()`` is one line naming the path."""

    def __str__(self) -> str:
        return f"cannot write {self.filename!r}: {self.strerror}"


def _absolute(path) -> str:
    """``path`` made absolute without normalising it: ``a/../x`` must resolve ``a`` first (it may be a symlink),
    which ``os.path.abspath`` would not do."""
    p = os.fspath(path)
    return p if os.path.isabs(p) else os.path.join(os.getcwd(), p)


def _resolve(path) -> tuple[str, int | None]:
    """The target of ``path`` with every symlink resolved, and the fd number if it is a ``/proc/.../fd/N`` link.

    ``/proc`` fd links are not followed (their target may be ``pipe:[N]`` or a file the shell opened): such a path is
    written to as the descriptor it names. A symlink loop raises ``OSError`` (ELOOP).
    """
    p = _absolute(path)
    for _ in range(64):
        head, name = os.path.split(p)
        if name in ("", ".", ".."):
            return os.path.realpath(p), None
        p = os.path.join(os.path.realpath(head), name)
        m = _FD_LINK.match(p)
        if m:
            return p, int(m.group(1))
        if not os.path.islink(p):
            return p, None
        p = os.path.join(os.path.dirname(p), os.readlink(p))
    raise OSError(errno.ELOOP, os.strerror(errno.ELOOP), os.fspath(path))


def resolve_output(path) -> str:
    """The file an output path is written to: every symlink resolved (a ``/proc/.../fd/N`` link is kept), so two
    spellings of one file compare equal (``a/../x`` resolves ``a`` first). Raises ``OSError`` on a symlink loop."""
    return _resolve(path)[0]


def names_a_directory(path) -> bool:
    """Whether the spelling of ``path`` itself says directory: it ends in a separator, ``.`` or ``..`` (POSIX
    resolves such a path only if it is a directory: ``x.txt/`` is ENOTDIR, never the file ``x.txt``)."""
    text = os.fspath(path)
    return text.endswith(os.sep) or (os.altsep is not None and text.endswith(os.altsep)) or \
        os.path.basename(text) in (".", "..")


def _kind(target: str) -> str:
    """'missing', 'regular', 'direct' (character device or FIFO) or a description of another file type."""
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return "missing"
    except NotADirectoryError:
        return "missing"      # a parent is not a directory: reported by the parent check
    if stat.S_ISREG(mode):
        return "regular"
    if stat.S_ISCHR(mode) or stat.S_ISFIFO(mode):
        return "direct"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISSOCK(mode):
        return "a socket"
    if stat.S_ISBLK(mode):
        return "a block device"
    return "not a regular file"


def check_writable(path, what: str = "output path") -> Path:
    """Fail early (before any work) unless ``path`` may be written (module docstring); returns ``Path(path)``.

    ``what`` names the option in the message (e.g. ``"--json"``). Every ``OSError`` of the checks (a name too long,
    a symlink loop, ...) is reported as a ``TrackingError`` naming ``what``. A regular file or a new path is only
    accepted where a file can actually be created beside it (a probe created and removed at once, as the atomic
    write will): ``os.access`` says yes to root in ``/proc``, where no file can be created.
    """
    if path is None or not str(path).strip():
        raise TrackingError(f"{what} must be a file path, got {'' if path is None else str(path)!r}")
    try:
        return _check_writable(path, what)
    except OSError as exc:
        raise TrackingError(f"{what} {str(path)!r}: {exc.strerror or exc}") from None


def _check_writable(path, what: str) -> Path:
    p = Path(path)
    target, fd = _resolve(path)
    shown = str(path) if target == os.path.abspath(p) else f"{str(path)} (-> {target})"
    if fd is not None:
        mode = os.fstat(fd).st_mode if _own_fd_link(target) else os.stat(target).st_mode
        if stat.S_ISDIR(mode):
            raise TrackingError(f"{what} {shown!r} is a directory, expected a file path")
        return p
    kind = _kind(target)
    if names_a_directory(path):
        if kind == "a directory":
            raise TrackingError(f"{what} {shown!r} is a directory, expected a file path")
        raise TrackingError(f"{what} {str(path)!r}: {os.strerror(errno.ENOTDIR)} (a path ending in '/', '.' or "
                            "'..' names a directory, not a file)")
    if kind == "direct":
        if not os.access(target, os.W_OK):
            raise TrackingError(f"{what} {shown!r} is not writable")
        return p
    if kind == "a directory":
        raise TrackingError(f"{what} {shown!r} is a directory, expected a file path")
    if kind not in ("regular", "missing"):
        raise TrackingError(f"{what} {shown!r} is {kind}: only a regular file (replaced), a character device or "
                            "a FIFO (written to) can take the output")
    head = os.path.dirname(_absolute(path))
    if not os.path.isdir(head):          # as spelled: POSIX does not resolve 'missing/../x' to 'x'
        raise TrackingError(f"{what} {str(path)!r}: directory {os.path.dirname(os.fspath(path))!r} does not exist"
                            if not os.path.lexists(head) else
                            f"{what} {str(path)!r}: {os.path.dirname(os.fspath(path))!r} is not a directory")
    parent = os.path.dirname(target) or "."
    if not os.path.exists(parent):
        raise TrackingError(f"{what} {shown!r}: directory {parent!r} does not exist")
    if not os.path.isdir(parent):
        raise TrackingError(f"{what} {shown!r}: {parent!r} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise TrackingError(f"{what} {shown!r}: directory {parent!r} is not writable")
    try:
        fd_probe, probe = tempfile.mkstemp(prefix=f".{os.path.basename(target)}.", suffix=".part", dir=parent)
    except OSError as exc:
        raise TrackingError(f"{what} {shown!r}: no file can be created in {parent!r} ({exc.strerror})") from None
    os.close(fd_probe)
    os.unlink(probe)
    return p


def check_distinct(outputs: dict) -> None:
    """Refuse two outputs (``{option: path or None}``) that are the same regular file (or would be created as one).

    Character devices, FIFOs and fd links may be shared (each output is written to them in turn).
    """
    seen: dict = {}
    for option, path in outputs.items():
        if path is None or not str(path).strip():
            continue
        try:
            target, fd = _resolve(path)
        except OSError as exc:
            raise TrackingError(f"{option} {str(path)!r}: {exc.strerror}") from None
        if fd is not None or _kind(target) == "direct":
            continue
        key = target
        try:
            st = os.stat(target)
            key = (st.st_dev, st.st_ino)      # hard links too
        except OSError:
            pass
        if key in seen:
            raise TrackingError(f"{seen[key]} and {option} name the same file {str(path)!r}; give each output its "
                                "own path")
        seen[key] = option


def check_writable_dir(path, what: str = "output directory") -> Path:
    """Create ``path`` (and parents) if needed; fail early if it is not a writable directory."""
    if path is None or not str(path).strip():
        raise TrackingError(f"{what} must be a directory path, got {'' if path is None else str(path)!r}")
    p = Path(path)
    try:
        os.stat(p)                          # a loop of symlinks or a name too long: the reason, not "exists"
    except (FileNotFoundError, NotADirectoryError):
        pass
    except OSError as exc:
        raise TrackingError(f"{what} {str(p)!r}: {exc.strerror}") from None
    try:
        p.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise TrackingError(f"{what} {str(p)!r} exists and is not a directory") from None
    except OSError as exc:
        raise TrackingError(f"{what} {str(p)!r} cannot be created: {exc.strerror}") from None
    if not os.access(p, os.W_OK | os.X_OK):
        raise TrackingError(f"{what} {str(p)!r} is not writable")
    return p


def _own_fd_link(target: str) -> bool:
    m = re.match(r"^/proc/(self|thread-self|\d+)/", target)
    return bool(m) and (m.group(1) in ("self", "thread-self") or int(m.group(1)) == os.getpid())


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        n = os.write(fd, view)
        view = view[n:]


def _write_direct(path, target: str, fd_number: int | None, data: bytes) -> None:
    """Write to a character device, FIFO or fd link in place (no truncation, no rename)."""
    try:
        if fd_number is not None and _own_fd_link(target):
            for stream in (sys.stdout, sys.stderr):
                if stream is not None:
                    try:
                        if stream.fileno() == fd_number:
                            stream.flush()
                    except (OSError, ValueError, AttributeError):
                        pass
            _write_all(fd_number, data)
            return
        fd = os.open(target, os.O_WRONLY | getattr(os, "O_NOCTTY", 0))
        try:
            _write_all(fd, data)
        finally:
            os.close(fd)
    except OSError as exc:
        raise OutputError(exc.errno, exc.strerror, str(path)) from None


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path``: atomically (temporary file + ``os.replace``) for a regular file or a new path,
    directly for a character device, FIFO or fd link; anything else is refused (module docstring).

    A failed write raises :class:`OutputError` and leaves no temporary file behind.
    """
    p = Path(path)
    try:
        target, fd_number = _resolve(path)
    except OSError as exc:
        raise OutputError(exc.errno, exc.strerror, str(path)) from None
    if fd_number is not None:
        _write_direct(p, target, fd_number, data)
        return p
    kind = _kind(target)
    if kind == "direct":
        _write_direct(p, target, None, data)
        return p
    if kind not in ("regular", "missing"):
        raise TrackingError(f"output {str(p)!r} is {kind}: refusing to replace it")
    directory, name = os.path.split(target)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".part", dir=directory or ".")
    except OSError as exc:
        raise OutputError(exc.errno, exc.strerror, str(p)) from None
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates the file 0600; give it the permissions an ordinary open() would (0666 & ~umask)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, target)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        if isinstance(exc, OSError) and not isinstance(exc, OutputError):
            raise OutputError(exc.errno, exc.strerror, str(p)) from None
        raise
    return p


def content_checksum(arrays: dict, text: str = "") -> str:
    """Hex digest (BLAKE2b, 128 bits) of named arrays (name, dtype, shape and bytes of each, in name order) and a
    text: what a file read back must still hold. The zip CRC of an ``.npz`` member catches a damaged member, not
    a valid file of other content put in its place or an entry lost from it; this covers the whole content."""
    h = hashlib.blake2b(digest_size=16)
    h.update(text.encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"\0{name}\0{a.dtype.str}\0{a.shape}\0".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def to_jsonable(obj):
    """Convert numpy arrays / scalars to JSON types; NaN and inf become ``null``."""

    if isinstance(obj, dict):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def atomic_write_json(path, obj) -> Path:
    """Write ``obj`` as JSON (numpy converted, NaN → null): atomically, or directly to a device / FIFO."""
    text = json.dumps(to_jsonable(obj), indent=1, allow_nan=False)
    return atomic_write_bytes(path, (text + "\n").encode())


def memory_limit(fraction: float = 0.25) -> int:
    """Bytes a single request may allocate: ``fraction`` of the machine's physical memory."""
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, ValueError, OSError):
        total = 8 << 30
    return int(total * fraction)


def check_memory(n_bytes: float, option: str, value, largest=None) -> None:
    """Refuse (TrackingError naming ``option``) a request whose estimated memory exceeds :func:`memory_limit`."""
    limit = memory_limit()
    if not (n_bytes <= limit):
        hint = f"; at most {largest} fit" if largest is not None else ""
        raise TrackingError(f"{option} {value} needs about {n_bytes / 2**30:.3g} GiB, more than the "
                            f"{limit / 2**30:.3g} GiB allowed (a quarter of this machine's memory){hint}")
