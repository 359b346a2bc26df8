"""The resumable out-dir store of a Monte Carlo study: manifest, one file per finished run, resume checks, and the
hygiene of the directory (one study process at a time, no temporary file left behind).

Layout of ``out_dir`` (format :data:`FORMAT_VERSION`)::

    study.json              the manifest: configuration identity, seed, runs, config_hash, format, version
    run-NNNNNN.npz          one finished run (:class:`~tracking.studies.montecarlo.records.RunRecord` + meta)
    variances/              disk variance cache of shared variances (:class:`tracking.studies.variances.VarianceCache`)

Every file is written to a temporary name beside it (``.NAME.XXXXXXXX.part``, :func:`tracking.io.atomic_write_bytes`)
and renamed. A process killed during a write (SIGKILL, power loss) leaves such a temporary: the next study opened on
the directory removes the ones of this store's own files (:func:`is_store_temporary`; nothing else is touched), and
a study that ends, normally or by an exception, leaves none. While a study has the directory open it holds an
exclusive ``flock`` on it, so a second study process on the same directory is refused instead of racing the first
(the kernel drops the lock when the process dies, however it dies).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from tracking import __version__
from tracking.errors import TrackingError
from tracking.io import atomic_write_bytes, atomic_write_json
from tracking.studies.montecarlo.identity import HASH_EXCLUDED, config_identity, identity_differences
from tracking.studies.montecarlo.records import InvalidRunFileError, RunRecord

try:                                    # POSIX; elsewhere the directory is not locked
    import fcntl
except ImportError:                     # pragma: no cover - Windows
    fcntl = None

MANIFEST = "study.json"
"""Name of the manifest file in ``out_dir``."""

RUN_FILE = "run-{index:06d}.npz"
"""Name pattern of a saved run in ``out_dir``."""

VARIANCE_DIR = "variances"
"""Subdirectory of ``out_dir`` holding the disk variance cache (shared variances only)."""

FORMAT_VERSION = 2
"""Version of the on-disk layout (manifest and run files). 2: run files hold the per-step ``gated`` flags (the
accepted-update ANIS); a directory of format 1 is refused, naming both formats."""

_TEMPORARY = re.compile(r"\.(study\.json|run-\d{6,}\.npz)\.[A-Za-z0-9_]+\.part")
_VARIANCE_TEMPORARY = re.compile(r"\.variances-[0-9A-Za-z_-]+\.npz\.[A-Za-z0-9_]+\.part")
_OWNED = re.compile(r"study\.json|run-\d{6,}\.npz|variances")


def is_store_temporary(name: str, in_variance_dir: bool = False) -> bool:
    """Whether ``name`` is a temporary file of this store (in ``out_dir``, or in its ``variances/``)."""
    return (_VARIANCE_TEMPORARY if in_variance_dir else _TEMPORARY).fullmatch(name) is not None


def is_store_file(name: str) -> bool:
    """Whether ``name`` (a file name in ``out_dir``) is one the store writes or may write."""
    return _OWNED.fullmatch(name) is not None or is_store_temporary(name)


def check_out_dir(out_dir) -> Path:
    """A path that is, or can be created as, a writable directory — checked without creating anything."""
    p = Path(out_dir)
    if p.exists():
        if not p.is_dir():
            raise TrackingError(f"out_dir {str(p)!r} exists and is not a directory")
        if not os.access(p, os.W_OK | os.X_OK):
            raise TrackingError(f"out_dir {str(p)!r} is not writable")
        return p
    parent = p.absolute().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise TrackingError(f"out_dir {str(p)!r} cannot be created: {str(parent)!r} is not a writable directory")
    return p


class StudyStore:
    """The saved study in ``out_dir`` (module docstring): manifest, run files, resume checks.

    Use as a context manager, or call :meth:`open` and :meth:`close`: ``open`` refuses a different study (nothing
    written), takes the directory lock and removes stale temporaries; ``close`` removes any temporary left and
    drops the lock.
    """

    def __init__(self, out_dir, config, seed: int, runs: int, digest: str) -> None:
        self.dir = check_out_dir(out_dir)
        self.config, self.seed, self.runs, self.digest = config, int(seed), int(runs), digest
        self.manifest_written = False
        self.notes: list[str] = []
        self.removed_temporaries: list[str] = []
        self._lock_fd: int | None = None

    def path(self, index: int) -> Path:
        return self.dir / RUN_FILE.format(index=index)

    # -- open / close ------------------------------------------------------------------------------------------

    def open(self) -> StudyStore:
        """Check the directory, lock it (if it exists) and remove stale temporaries of this store."""
        self.check_existing()
        if self.dir.exists():
            self._lock()
            self.removed_temporaries = self.remove_temporaries()
            if self.removed_temporaries:
                self.notes.append(f"removed {len(self.removed_temporaries)} temporary file(s) of an interrupted "
                                  f"write ({', '.join(self.removed_temporaries[:3])}"
                                  f"{', ...' if len(self.removed_temporaries) > 3 else ''})")
        return self

    def close(self) -> None:
        """Remove any temporary of this store and drop the directory lock."""
        try:
            if self._lock_fd is not None:
                self.remove_temporaries()
        finally:
            if self._lock_fd is not None:
                os.close(self._lock_fd)       # releases the flock
                self._lock_fd = None

    def __enter__(self) -> StudyStore:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _lock(self) -> None:
        if self._lock_fd is not None or fcntl is None:
            return
        fd = os.open(self.dir, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise TrackingError(f"out_dir {str(self.dir)!r} is in use by another running study; wait for it or "
                                "use another directory") from None
        except OSError:                   # a file system without flock: go on unlocked
            os.close(fd)
            return
        self._lock_fd = fd

    def remove_temporaries(self) -> list[str]:
        """Delete the temporary files of this store (:func:`is_store_temporary`) in ``out_dir`` and its
        ``variances/``; returns their names. Call only while holding the directory lock."""
        removed = []
        for folder, in_var in ((self.dir, False), (self.dir / VARIANCE_DIR, True)):
            try:
                names = os.listdir(folder)
            except (FileNotFoundError, NotADirectoryError):
                continue
            for name in sorted(names):
                p = folder / name
                if is_store_temporary(name, in_var) and p.is_file() and not p.is_symlink():
                    try:
                        p.unlink()
                    except FileNotFoundError:
                        continue
                    removed.append(name if not in_var else f"{VARIANCE_DIR}/{name}")
        return removed

    # -- resume ------------------------------------------------------------------------------------------------

    def check_existing(self) -> None:
        """Refuse a different study in the directory (nothing is written here)."""
        if not self.dir.exists():
            return
        mpath = self.dir / MANIFEST
        if not mpath.exists():
            stray = sorted(self.dir.glob("run-*.npz"))
            if stray:
                raise TrackingError(f"out_dir {str(self.dir)!r} holds run files ({stray[0].name}, ...) but no "
                                    f"{MANIFEST}: not a study this runner can resume; use another directory")
            return
        try:
            stored = json.loads(mpath.read_text())
        except (OSError, ValueError) as exc:
            raise TrackingError(f"out_dir {str(self.dir)!r}: cannot read {MANIFEST} ({exc}); use another "
                                "directory") from None
        if not isinstance(stored, dict):
            raise TrackingError(f"out_dir {str(self.dir)!r}: {MANIFEST} is not a study manifest; use another "
                                "directory")
        if stored.get("format") != FORMAT_VERSION:
            raise TrackingError(f"out_dir {str(self.dir)!r}: {MANIFEST} has format {stored.get('format')!r}, this "
                                f"runner writes format {FORMAT_VERSION}; use another directory")
        stored_config = stored.get("config", {})
        diffs = identity_differences(stored_config if isinstance(stored_config, dict) else {},
                                     config_identity(self.config))
        if stored.get("seed") != self.seed:
            diffs.insert(0, f"seed (stored {stored.get('seed')!r}, requested {self.seed!r})")
        if diffs:
            raise TrackingError(f"out_dir {str(self.dir)!r} holds a different study; it differs in "
                                f"{'; '.join(diffs)}. Use another --out directory (or the stored settings)")
        if stored.get("config_hash") != self.digest:
            raise TrackingError(f"out_dir {str(self.dir)!r}: {MANIFEST} config_hash {stored.get('config_hash')!r} "
                                f"does not match its own configuration (expected {self.digest!r}); the manifest "
                                "was edited — use another directory")
        self.manifest_written = stored.get("runs") == self.runs

    def load(self) -> dict[int, RunRecord]:
        """The finished runs among 0..runs−1. A run file that cannot be read or is not a complete run file
        (truncated, corrupted) is left to be recomputed, with a note naming it; a run file of another study, or
        a run name that is not a regular file, is refused."""
        out: dict[int, RunRecord] = {}
        if not (self.dir / MANIFEST).exists():
            return out
        present = set(os.listdir(self.dir))
        for i in range(self.runs):
            p = self.path(i)
            if p.name not in present:
                continue
            if not p.is_file():
                raise TrackingError(f"{str(p)!r} is not a regular file: remove it or use another directory")
            try:
                rec, meta = RunRecord.from_npz(p)
            except (OSError, InvalidRunFileError) as exc:
                self.notes.append(f"{p.name} unreadable ({exc}): recomputed")
                continue
            if meta.get("config_hash") != self.digest or meta.get("index") != i or rec.index != i:
                raise TrackingError(f"{str(p)!r} belongs to another study (config_hash {meta.get('config_hash')!r}"
                                    f", index {meta.get('index')!r}; expected {self.digest!r}, {i}): remove it or "
                                    "use another directory")
            out[i] = rec
        return out

    # -- writing -----------------------------------------------------------------------------------------------

    def write_manifest(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        self._lock()
        atomic_write_json(self.dir / MANIFEST, {
            "format": FORMAT_VERSION, "config": config_identity(self.config), "seed": self.seed, "runs": self.runs,
            "config_hash": self.digest, "run_file": RUN_FILE, "excluded_from_hash": list(HASH_EXCLUDED),
            "vlp_track_version": __version__})
        self.manifest_written = True

    def save(self, record: RunRecord) -> None:
        if not self.manifest_written:
            self.write_manifest()
        meta = {"config_hash": self.digest, "seed": self.seed, "index": record.index, "format": FORMAT_VERSION}
        atomic_write_bytes(self.path(record.index), record.to_npz_bytes(meta))
