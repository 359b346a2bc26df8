"""The resumable out-dir store of a Monte Carlo study: manifest, one file per finished run, resume checks, and the
hygiene of the directory (one study process at a time, no temporary file left behind).

Layout of ``out_dir`` (format :data:`FORMAT_VERSION`)::

    study.json              the manifest: configuration identity, seed, runs, config_hash, format, version
    run-NNNNNN.npz          one finished run (:class:`~tracking.studies.montecarlo.records.RunRecord` + meta)
    variances/              disk variance cache of shared variances (:class:`tracking.studies.variances.VarianceCache`)

Every file is written to a temporary name beside it (``.NAME.XXXXXXXX.part``, :func:`tracking.io.atomic_write_bytes`)
and renamed. A process killed during a write (SIGKILL, power loss) leaves such a temporary: the next study opened on
the directory removes the ones of this store's own files (:func:`is_store_temporary`; nothing else is touched), and
a study that ends, normally or by an exception, leaves none.

One owner: :meth:`StudyStore.open` claims the directory before any work — it creates it if needed and takes an
exclusive ``flock`` on it, held for the study's life — and only then reads what is in it. A second study on the same
directory, in another process or another thread of this one (each claim opens the directory anew, and ``flock``
locks belong to the open file, not to the process), is refused at once instead of racing the first; the kernel drops
the lock when the owner dies, however it dies. A study that saved nothing removes the directories it created.

Nothing is trusted unread: the manifest and every run file carry their key (the config hash; a run file its index
too) and a checksum of their content (:func:`tracking.io.content_checksum`), checked before use. A run file that
fails is recomputed with a note; a manifest that fails is refused (it says which study the directory holds).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from tracking import __version__
from tracking.errors import TrackingError
from tracking.io import atomic_write_bytes, atomic_write_json, content_checksum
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

FORMAT_VERSION = 3
"""Version of the on-disk layout (manifest and run files). 2: run files hold the per-step ``gated`` flags (the
accepted-update ANIS); 3: the manifest and every run file carry a checksum of their content. A directory of another
format is refused, naming both formats."""

CLAIM_ATTEMPTS = 8
"""Claims of a directory removed by its previous owner between our ``mkdir`` and our lock (then made again)."""

_TEMPORARY = re.compile(r"\.(study\.json|run-\d{6,}\.npz)\.[A-Za-z0-9_]+\.part")
_VARIANCE_TEMPORARY = re.compile(r"\.variances-[0-9A-Za-z_-]+\.npz\.[A-Za-z0-9_]+\.part")
_OWNED = re.compile(r"study\.json|run-\d{6,}\.npz|variances")


def is_store_temporary(name: str, in_variance_dir: bool = False) -> bool:
    """Whether ``name`` is a temporary file of this store (in ``out_dir``, or in its ``variances/``)."""
    return (_VARIANCE_TEMPORARY if in_variance_dir else _TEMPORARY).fullmatch(name) is not None


def is_store_file(name: str) -> bool:
    """Whether ``name`` (a file name in ``out_dir``) is one the store writes or may write."""
    return _OWNED.fullmatch(name) is not None or is_store_temporary(name)


def check_out_dir(out_dir, what: str = "out_dir") -> Path:
    """A path that is, or can be created as, a writable directory — checked without creating anything. ``what``
    names it in messages (the parameter, or the CLI's ``--out``); every ``OSError`` of the checks (a name too long,
    a loop of symlinks) is reported naming it."""
    if out_dir is None or not str(out_dir).strip():
        raise TrackingError(f"{what} must be a directory path, got {'' if out_dir is None else str(out_dir)!r}")
    p = Path(out_dir)
    try:
        try:
            st = os.stat(p)
        except (FileNotFoundError, NotADirectoryError):
            if os.path.lexists(p):
                raise TrackingError(f"{what} {str(p)!r} is a symbolic link to nothing") from None
            st = None
        if st is not None:
            if not p.is_dir():
                raise TrackingError(f"{what} {str(p)!r} exists and is not a directory")
            if not os.access(p, os.W_OK | os.X_OK):
                raise TrackingError(f"{what} {str(p)!r} is not writable")
            return p
        parent = p.absolute().parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
            raise TrackingError(f"{what} {str(p)!r} cannot be created: {str(parent)!r} is not a writable "
                                "directory")
    except OSError as exc:
        raise TrackingError(f"{what} {str(p)!r}: {exc.strerror or exc}") from None
    return p


def manifest_checksum(manifest: dict) -> str:
    """Checksum of a manifest's fields (every one but ``checksum``), over their canonical JSON text."""
    fields = {k: v for k, v in manifest.items() if k != "checksum"}
    return content_checksum({}, json.dumps(fields, sort_keys=True, allow_nan=False))


class StudyStore:
    """The saved study in ``out_dir`` (module docstring): manifest, run files, resume checks.

    Use as a context manager, or call :meth:`open` and :meth:`close`: ``open`` claims the directory (creates it,
    locks it), then refuses a different study (nothing written) and removes stale temporaries; ``close`` removes
    any temporary left, the directories it created if nothing was saved in them, and drops the lock. ``name`` is
    how messages call the directory (``"out_dir"`` for the API, ``"--out"`` for the CLI).
    """

    def __init__(self, out_dir, config, seed: int, runs: int, digest: str, name: str = "out_dir") -> None:
        self.name = name
        self.dir = check_out_dir(out_dir, name)
        self.config, self.seed, self.runs, self.digest = config, int(seed), int(runs), digest
        self.manifest_written = False
        self.notes: list[str] = []
        self.removed_temporaries: list[str] = []
        self._lock_fd: int | None = None
        self._created: list[Path] = []

    def path(self, index: int) -> Path:
        return self.dir / RUN_FILE.format(index=index)

    # -- open / close ------------------------------------------------------------------------------------------

    def open(self) -> StudyStore:
        """Claim the directory (create it if needed, lock it), check what it holds, remove stale temporaries."""
        self._claim()
        try:
            self.check_existing()
            self._check_variance_dir()
            self.removed_temporaries = self.remove_temporaries()
        except BaseException:
            self.close()
            raise
        if self.removed_temporaries:
            self.notes.append(f"removed {len(self.removed_temporaries)} temporary file(s) of an interrupted "
                              f"write ({', '.join(self.removed_temporaries[:3])}"
                              f"{', ...' if len(self.removed_temporaries) > 3 else ''})")
        return self

    def close(self) -> None:
        """Remove any temporary of this store and the directories the claim created if they are still empty, then
        drop the directory lock."""
        try:
            if self._lock_fd is not None:
                self.remove_temporaries()
                for d in self._created:           # deepest first; rmdir refuses a directory that holds anything
                    try:
                        d.rmdir()
                    except OSError:
                        break
        finally:
            self._created = []
            if self._lock_fd is not None:
                os.close(self._lock_fd)       # releases the flock
                self._lock_fd = None

    def __enter__(self) -> StudyStore:
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()

    def _claim(self) -> None:
        """Create ``dir`` (and its missing parents) and hold an exclusive lock on it: the one owner from here on.

        A previous owner that saved nothing removes the directory it made when it ends (:meth:`close`); if that
        happens between our ``mkdir`` and our lock, the lock is on a removed directory, so the claim is made again.
        """
        if self._lock_fd is not None:
            return
        for _ in range(CLAIM_ATTEMPTS):
            missing = [d for d in (self.dir, *self.dir.absolute().parents) if not d.exists()]
            try:
                self.dir.mkdir(parents=True, exist_ok=True)
                fd = os.open(self.dir, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
            except FileNotFoundError:
                continue                        # removed again by its previous owner as we made it
            except FileExistsError:
                raise TrackingError(f"{self.name} {str(self.dir)!r} exists and is not a directory") from None
            except OSError as exc:
                raise TrackingError(f"{self.name} {str(self.dir)!r} cannot be created: {exc.strerror}") from None
            if fcntl is not None:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    os.close(fd)
                    raise TrackingError(f"{self.name} {str(self.dir)!r} is in use by another running study; wait "
                                        "for it or use another directory") from None
                except OSError:                 # a file system without flock: go on unlocked
                    pass
            try:
                same = os.path.samestat(os.fstat(fd), os.stat(self.dir))
            except OSError:
                same = False
            if same:
                self._lock_fd, self._created = fd, missing
                return
            os.close(fd)
        raise TrackingError(f"{self.name} {str(self.dir)!r} cannot be claimed: it was removed {CLAIM_ATTEMPTS} "
                            "times as it was made; use another directory")

    def _check_variance_dir(self) -> None:
        v = self.dir / VARIANCE_DIR
        if os.path.lexists(v) and not v.is_dir():
            raise TrackingError(f"{self.name} {str(self.dir)!r}: {VARIANCE_DIR!r} there is not a directory (the "
                                "study's variance cache goes there); remove it or use another directory")
        if v.is_dir() and not os.access(v, os.W_OK | os.X_OK):
            raise TrackingError(f"{self.name} {str(self.dir)!r}: {VARIANCE_DIR!r} there is not writable (the "
                                "study's variance cache goes there)")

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
        """Refuse a different study in the directory, or a manifest that fails its checksum (nothing is written
        here)."""
        if not self.dir.exists():
            return
        mpath = self.dir / MANIFEST
        if not mpath.exists():
            stray = sorted(self.dir.glob("run-*.npz"))
            if stray:
                raise TrackingError(f"{self.name} {str(self.dir)!r} holds run files ({stray[0].name}, ...) but no "
                                    f"{MANIFEST}: not a study this runner can resume; use another directory")
            return
        try:
            if not mpath.is_file():
                raise TrackingError(f"{self.name} {str(self.dir)!r}: {MANIFEST} is not a regular file; remove it "
                                    "or use another directory")
            stored = json.loads(mpath.read_bytes().decode("utf-8"))
        except (OSError, ValueError, RecursionError) as exc:
            raise TrackingError(f"{self.name} {str(self.dir)!r}: cannot read {MANIFEST} ({type(exc).__name__}: "
                                f"{exc}); use another directory") from None
        if not isinstance(stored, dict):
            raise TrackingError(f"{self.name} {str(self.dir)!r}: {MANIFEST} is not a study manifest; use another "
                                "directory")
        if stored.get("format") != FORMAT_VERSION:
            raise TrackingError(f"{self.name} {str(self.dir)!r}: {MANIFEST} has format {stored.get('format')!r}, "
                                f"this runner writes format {FORMAT_VERSION}; use another directory")
        try:
            intact = stored.get("checksum") == manifest_checksum(stored)
        except ValueError:                      # NaN or inf in it: not a manifest this store wrote
            intact = False
        if not intact:
            raise TrackingError(f"{self.name} {str(self.dir)!r}: {MANIFEST} fails its checksum (damaged or edited); "
                                "use another directory")
        stored_config = stored.get("config", {})
        diffs = identity_differences(stored_config if isinstance(stored_config, dict) else {},
                                     config_identity(self.config))
        if stored.get("seed") != self.seed:
            diffs.insert(0, f"seed (stored {stored.get('seed')!r}, requested {self.seed!r})")
        if diffs:
            raise TrackingError(f"{self.name} {str(self.dir)!r} holds a different study; it differs in "
                                f"{'; '.join(diffs)}. Use another {self.name} directory (or the stored settings)")
        if stored.get("config_hash") != self.digest:
            raise TrackingError(f"{self.name} {str(self.dir)!r}: {MANIFEST} config_hash {stored.get('config_hash')!r} "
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
            if meta.get("config_hash") != self.digest or meta.get("index") != i or rec.index != i \
                    or meta.get("seed") != self.seed:
                raise TrackingError(f"{str(p)!r} belongs to another study (config_hash {meta.get('config_hash')!r}"
                                    f", index {meta.get('index')!r}; expected {self.digest!r}, {i}): remove it or "
                                    "use another directory")
            out[i] = rec
        return out

    # -- writing -----------------------------------------------------------------------------------------------

    def write_manifest(self) -> None:
        self._claim()
        manifest = {"format": FORMAT_VERSION, "config": config_identity(self.config), "seed": self.seed,
                    "runs": self.runs, "config_hash": self.digest, "run_file": RUN_FILE,
                    "excluded_from_hash": list(HASH_EXCLUDED), "vlp_track_version": __version__}
        manifest["checksum"] = manifest_checksum(manifest)
        atomic_write_json(self.dir / MANIFEST, manifest)
        self.manifest_written = True

    def save(self, record: RunRecord) -> None:
        if not self.manifest_written:
            self.write_manifest()
        meta = {"config_hash": self.digest, "seed": self.seed, "index": record.index, "format": FORMAT_VERSION}
        atomic_write_bytes(self.path(record.index), record.to_npz_bytes(meta))
