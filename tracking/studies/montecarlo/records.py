"""One run as a Monte Carlo study keeps it (:class:`RunRecord`): the per-step arrays of the aggregates, and its
``.npz`` form in ``out_dir`` (:mod:`tracking.studies.montecarlo.store`)."""

from __future__ import annotations

import io
import json
import os
import socket
import zipfile
from dataclasses import dataclass

import numpy as np

from tracking.io import content_checksum

ARRAYS = ("t", "nees", "nis", "nis_dof", "error_x", "error_y", "sigma_x", "sigma_y", "sqrt_crlb_x", "sqrt_crlb_y",
          "sqrt_pcrlb_x", "sqrt_pcrlb_y", "valid", "gated")
"""Per-step arrays every record holds, (n,) each."""

OPTIONAL_ARRAYS = ("error_z", "sigma_z", "sqrt_crlb_z", "sqrt_pcrlb_z")
"""Per-step arrays of the height axis (3-D robot runs only)."""

SCALARS = ("index", "nx", "diverged", "divergence_step", "divergence_reason", "n_invalid", "n_predict_only",
           "n_gated", "wall_time", "variance_computations", "notes", "worker")
"""Scalar fields of a record, stored as one JSON string in the run file."""


class InvalidRunFileError(ValueError):
    """A run file whose content is not a record (wrong keys, types or shapes)."""


@dataclass(frozen=True)
class RunRecord:
    """What a study keeps of one run: the per-step arrays of its aggregates, time-major (n steps).

    Attributes
    ----------
    index : int
        Run index i (its seed is child i of the study's SeedSequence).
    t : (n,) [s]
    nees : (n,)
        NEES of the full state (NaN where the filter stopped).
    nis : (n,)
        NIS at attempted updates, NaN at predict-only steps.
    nis_dof : (n,) int
        Observations of the update (0 at predict-only steps).
    error_x, error_y : (n,) [m]
        Estimate − truth of the tracked point (TX1 for vehicles, the receiver for the robot).
    sigma_x, sigma_y : (n,) [m]
        Filter σ of the tracked point.
    sqrt_crlb_x, sqrt_crlb_y : (n,) [m]
        Snapshot √CRLB (NaN where invalid).
    sqrt_pcrlb_x, sqrt_pcrlb_y : (n,) [m]
        √PCRLB on the run's truth (NaN if not computed).
    valid : (n,) bool
        The method's measurement was valid at the step.
    gated : (n,) bool
        The update was attempted and rejected by the χ² gate (its NIS is in ``nis``).
    nx : int
        State dimension n_x (6 for vehicles, 4 or 6 for the robot).
    diverged : bool
    divergence_step : int
    divergence_reason : str
    n_invalid, n_predict_only, n_gated : int
    wall_time : float [s]
        Wall time of ``run_study`` (where it ran).
    variance_computations : int
        Variance-cache misses of this run (0: its σ_w² were reused).
    notes : tuple[str, ...]
    worker : str
        ``host:pid`` of the process that computed the run.
    error_z, sigma_z, sqrt_crlb_z, sqrt_pcrlb_z : (n,) or None
        Height axis of a 3-D robot run.
    """

    index: int
    t: np.ndarray
    nees: np.ndarray
    nis: np.ndarray
    nis_dof: np.ndarray
    error_x: np.ndarray
    error_y: np.ndarray
    sigma_x: np.ndarray
    sigma_y: np.ndarray
    sqrt_crlb_x: np.ndarray
    sqrt_crlb_y: np.ndarray
    sqrt_pcrlb_x: np.ndarray
    sqrt_pcrlb_y: np.ndarray
    valid: np.ndarray
    gated: np.ndarray
    nx: int
    diverged: bool
    divergence_step: int
    divergence_reason: str
    n_invalid: int
    n_predict_only: int
    n_gated: int
    wall_time: float
    variance_computations: int = 0
    notes: tuple = ()
    worker: str = ""
    error_z: np.ndarray | None = None
    sigma_z: np.ndarray | None = None
    sqrt_crlb_z: np.ndarray | None = None
    sqrt_pcrlb_z: np.ndarray | None = None

    @classmethod
    def from_result(cls, index: int, result, variance_computations: int = 0) -> RunRecord:
        """The record of a :class:`tracking.studies.config.RunResult` (or the robot's subclass)."""
        arrays = {name: np.array(getattr(result, name), copy=True) for name in ARRAYS}
        arrays["nis_dof"] = arrays["nis_dof"].astype(np.int64)
        arrays["valid"] = arrays["valid"].astype(bool)
        arrays["gated"] = arrays["gated"].astype(bool)
        for name in ARRAYS:
            if name not in ("nis_dof", "valid", "gated"):
                arrays[name] = arrays[name].astype(float)
        optional = {}
        for name in OPTIONAL_ARRAYS:
            v = getattr(result, name, None)
            optional[name] = None if v is None else np.array(v, dtype=float, copy=True)
        return cls(index=int(index), **arrays, nx=int(np.shape(result.x_est)[1]), diverged=bool(result.diverged),
                   divergence_step=int(result.divergence_step), divergence_reason=str(result.divergence_reason),
                   n_invalid=int(result.n_invalid), n_predict_only=int(result.n_predict_only),
                   n_gated=int(result.n_gated), wall_time=float(result.wall_time),
                   variance_computations=int(variance_computations), notes=tuple(str(s) for s in result.notes),
                   worker=f"{socket.gethostname()}:{os.getpid()}", **optional)

    def to_npz_bytes(self, meta: dict) -> bytes:
        """The ``.npz`` file of this record, with ``meta`` (the study's hash, seed, index) as a JSON string."""
        scalars = {"index": self.index, "nx": self.nx, "diverged": self.diverged,
                   "divergence_step": self.divergence_step, "divergence_reason": self.divergence_reason,
                   "n_invalid": self.n_invalid, "n_predict_only": self.n_predict_only, "n_gated": self.n_gated,
                   "wall_time": self.wall_time, "variance_computations": self.variance_computations,
                   "notes": list(self.notes), "worker": self.worker}
        arrays = {name: getattr(self, name) for name in ARRAYS}
        arrays.update({name: getattr(self, name) for name in OPTIONAL_ARRAYS if getattr(self, name) is not None})
        scalars_text = json.dumps(scalars)
        meta = {**meta, "checksum": _checksum(meta, scalars_text, arrays)}
        buf = io.BytesIO()
        np.savez(buf, meta=np.array(json.dumps(meta)), scalars=np.array(scalars_text), **arrays)
        return buf.getvalue()

    @classmethod
    def from_npz(cls, path) -> tuple[RunRecord, dict]:
        """(record, meta) of a saved run file (:meth:`from_npz_bytes` of its content).

        Raises
        ------
        InvalidRunFileError
            The file is not a complete, intact run file.
        OSError
            The file cannot be read.
        """
        with open(path, "rb") as fh:
            data = fh.read()
        return cls.from_npz_bytes(data)

    @classmethod
    def from_npz_bytes(cls, data: bytes) -> tuple[RunRecord, dict]:
        """(record, meta) of the bytes of a run file, validated before use: every zip member's CRC, the entries,
        their types and shapes, and the checksum of the whole content written with it (``meta["checksum"]``).

        Raises
        ------
        InvalidRunFileError
            The bytes are not a complete, intact run file: truncated, not a zip, a damaged zip structure (the
            ``zipfile`` and ``numpy`` readers raise many types for it: ``BadZipFile``, ``EOFError``,
            ``NotImplementedError`` for an unknown version, ``RuntimeError`` for a flag read as encryption, ...),
            missing or malformed entries, arrays of the wrong type or length, or a checksum that does not match.
        """
        try:
            meta, s_text, arrays, optional = _read_entries(data)
            s = json.loads(s_text)
        except InvalidRunFileError:
            raise
        except Exception as exc:        # noqa: BLE001 - untrusted bytes: any failure of the readers is a bad file
            raise InvalidRunFileError(f"{type(exc).__name__}: {exc}") from None
        if not isinstance(meta, dict) or not isinstance(s, dict) or set(s) != set(SCALARS):
            raise InvalidRunFileError("meta / scalars entries are not the fields of a run record")
        if not isinstance(s["notes"], list) or not all(isinstance(n, str) for n in s["notes"]):
            raise InvalidRunFileError("scalars: notes is not a list of strings")
        _check_arrays(arrays, optional)
        present = {**arrays, **{k: v for k, v in optional.items() if v is not None}}
        stored = meta.pop("checksum", None)
        if stored != _checksum(meta, s_text, present):
            raise InvalidRunFileError(f"checksum {stored!r} does not match the content")
        s["notes"] = tuple(s["notes"])
        try:
            return cls(**s, **arrays, **optional), meta
        except TypeError as exc:
            raise InvalidRunFileError(f"{type(exc).__name__}: {exc}") from None

    def arrays_equal(self, other: RunRecord) -> bool:
        """Bitwise equality of every per-step array and of the run's outcome (wall time excluded)."""
        if (self.index, self.nx, self.diverged, self.divergence_step, self.n_invalid, self.n_gated) != \
                (other.index, other.nx, other.diverged, other.divergence_step, other.n_invalid, other.n_gated):
            return False
        for name in ARRAYS + OPTIONAL_ARRAYS:
            a, b = getattr(self, name), getattr(other, name)
            if (a is None) != (b is None):
                return False
            if a is not None and not (a.shape == b.shape and a.dtype == b.dtype
                                      and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
                                      and a.tobytes() == b.tobytes()):
                return False
        return True


def _checksum(meta: dict, scalars_text: str, arrays: dict) -> str:
    """Checksum of a run file's content: its meta (but the checksum), its scalars' JSON text and its arrays."""
    fields = {k: v for k, v in meta.items() if k != "checksum"}
    return content_checksum(arrays, json.dumps(fields, sort_keys=True) + "\0" + scalars_text)


def _read_entries(data: bytes) -> tuple:
    """(meta, scalars' JSON text, arrays, optional arrays) of a run file's bytes; any reader error propagates. Each
    member is read whole first (``ZipFile.read`` checks its CRC), so no array is parsed from damaged bytes."""
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        names = z.namelist()
        if len(set(names)) != len(names):
            raise InvalidRunFileError("two zip members of one name")
        raw = {name[:-4]: z.read(name) for name in names if name.endswith(".npy")}
    entries = {k: np.lib.format.read_array(io.BytesIO(v), allow_pickle=False) for k, v in raw.items()}
    meta = json.loads(str(entries["meta"]))
    s_text = str(entries["scalars"])
    arrays = {name: entries[name] for name in ARRAYS}
    optional = {name: entries.get(name) for name in OPTIONAL_ARRAYS}
    return meta, s_text, arrays, optional


def _check_arrays(arrays: dict, optional: dict) -> None:
    """Raise InvalidRunFileError unless the arrays are what :meth:`RunRecord.to_npz_bytes` writes: 1-D, one length,
    float64 (``nis_dof`` int64, ``valid`` and ``gated`` bool)."""
    n = arrays["t"].shape
    for name, a in list(arrays.items()) + [(k, v) for k, v in optional.items() if v is not None]:
        kind = {"nis_dof": np.int64, "valid": np.bool_, "gated": np.bool_}.get(name, np.float64)
        if a.ndim != 1 or a.shape != n or a.dtype != kind:
            raise InvalidRunFileError(f"array {name} has shape {a.shape} and dtype {a.dtype}, expected {n} "
                                      f"{np.dtype(kind)}")
