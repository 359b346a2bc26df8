"""Atomic file output: write to a temporary name beside the target, then rename (no half files)."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np

from tracking.errors import TrackingError


def check_writable(path, what: str = "output path") -> Path:
    """Fail early (before any work) if ``path`` cannot be created: its directory must exist and be writable."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.exists() and p.is_dir():
        raise TrackingError(f"{what} {str(p)!r} is a directory, expected a file path")
    if not parent.exists():
        raise TrackingError(f"{what} {str(p)!r}: directory {str(parent)!r} does not exist")
    if not os.access(parent, os.W_OK):
        raise TrackingError(f"{what} {str(p)!r}: directory {str(parent)!r} is not writable")
    return p


def check_writable_dir(path, what: str = "output directory") -> Path:
    """Create ``path`` (and parents) if needed; fail early if it is not a writable directory."""
    p = Path(path)
    try:
        p.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise TrackingError(f"{what} {str(p)!r} cannot be created: {exc.strerror}") from None
    if not os.access(p, os.W_OK):
        raise TrackingError(f"{what} {str(p)!r} is not writable")
    return p


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write ``data`` to ``path`` through a temporary file in the same directory and ``os.replace``."""
    p = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part", dir=p.parent if str(p.parent) else ".")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        # mkstemp creates the file 0600; give it the permissions an ordinary open() would (0666 & ~umask)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, p)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return p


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
    """Write ``obj`` as JSON (numpy converted, NaN → null) atomically."""
    text = json.dumps(to_jsonable(obj), indent=1, allow_nan=False)
    return atomic_write_bytes(path, text.encode())
