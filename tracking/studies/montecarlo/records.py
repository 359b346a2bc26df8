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
from tracking.metrics.whiteness import lag_sums
from tracking.studies.axes import AXIS_ARRAYS, POSITION_AXES, AxisViews

STEP_ARRAYS = ("t", "nees", "nis", "nis_dof", "valid", "gated")
"""Per-step arrays every record holds, (n,) each."""

ARRAYS = STEP_ARRAYS + AXIS_ARRAYS
"""Every array of a record: the per-step ones and the per-axis ones, (n, k) over ``axis_names``."""

RECORD_COLUMNS = len(STEP_ARRAYS) + len(AXIS_ARRAYS) * len(POSITION_AXES)
"""Per-step numbers a record holds at the most (a 3-D robot run)."""

SCALARS = ("index", "nx", "axis_names", "diverged", "divergence_step", "divergence_reason", "n_invalid",
           "n_predict_only", "n_gated", "wall_time", "variance_computations", "notes", "worker", "whiteness_sums")
"""Scalar fields of a record, stored as one JSON string in the run file (``whiteness_sums`` may be absent: a run
file written before it was kept)."""


class InvalidRunFileError(ValueError):
    """A run file whose content is not a record (wrong keys, types or shapes)."""


@dataclass(frozen=True)
class RunRecord(AxisViews):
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
    axis_names : tuple[str, ...]
        Position axes of the tracked point (``("x", "y")``; ``("x", "y", "z")`` for a 3-D robot run).
    error : (n, k) [m]
        Estimate − truth of the tracked point (TX1 for vehicles, the receiver for the robot).
    sigma : (n, k) [m]
        Filter σ of the tracked point.
    sqrt_crlb : (n, k) [m]
        Snapshot √CRLB (NaN where invalid).
    sqrt_pcrlb : (n, k) [m]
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
    whiteness_sums : tuple of (Σ e_kᵀe_{k+l}, Σ|e_k|², Σ|e_{k+l}|², n_l) per default lag
        :func:`tracking.metrics.whiteness.lag_sums` of the run's whitened innovations (empty: not kept).

    The per-axis names ``error_x``, ..., ``sqrt_pcrlb_z`` are views of the axis arrays (:class:`AxisViews`).
    """

    index: int
    axis_names: tuple
    error: np.ndarray
    sigma: np.ndarray
    sqrt_crlb: np.ndarray
    sqrt_pcrlb: np.ndarray
    t: np.ndarray
    nees: np.ndarray
    nis: np.ndarray
    nis_dof: np.ndarray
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
    whiteness_sums: tuple = ()

    @classmethod
    def from_result(cls, index: int, result, variance_computations: int = 0) -> RunRecord:
        """The record of a :class:`tracking.studies.results.RunResult` (or the robot's subclass)."""
        arrays = {name: np.array(getattr(result, name), copy=True) for name in ARRAYS}
        arrays["nis_dof"] = arrays["nis_dof"].astype(np.int64)
        arrays["valid"] = arrays["valid"].astype(bool)
        arrays["gated"] = arrays["gated"].astype(bool)
        for name in ARRAYS:
            if name not in ("nis_dof", "valid", "gated"):
                arrays[name] = arrays[name].astype(float)
        return cls(index=int(index), **arrays, axis_names=tuple(result.axis_names),
                   nx=int(np.shape(result.x_est)[1]), diverged=bool(result.diverged),
                   divergence_step=int(result.divergence_step), divergence_reason=str(result.divergence_reason),
                   n_invalid=int(result.n_invalid), n_predict_only=int(result.n_predict_only),
                   n_gated=int(result.n_gated), wall_time=float(result.wall_time),
                   variance_computations=int(variance_computations), notes=tuple(str(s) for s in result.notes),
                   worker=f"{socket.gethostname()}:{os.getpid()}",
                   whiteness_sums=() if getattr(result, "whitened", None) is None else
                   tuple(tuple(float(v) for v in row) for row in lag_sums(result.whitened)))

    def to_npz_bytes(self, meta: dict) -> bytes:
        """The ``.npz`` file of this record, with ``meta`` (the study's hash, seed, index) as a JSON string."""
        scalars = {"index": self.index, "nx": self.nx, "axis_names": list(self.axis_names), "diverged": self.diverged,
                   "divergence_step": self.divergence_step, "divergence_reason": self.divergence_reason,
                   "n_invalid": self.n_invalid, "n_predict_only": self.n_predict_only, "n_gated": self.n_gated,
                   "wall_time": self.wall_time, "variance_computations": self.variance_computations,
                   "notes": list(self.notes), "worker": self.worker,
                   "whiteness_sums": [list(row) for row in self.whiteness_sums]}
        arrays = {name: getattr(self, name) for name in ARRAYS}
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
            meta, s_text, arrays = _read_entries(data)
            s = json.loads(s_text)
        except InvalidRunFileError:
            raise
        except Exception as exc:        # noqa: BLE001 - untrusted bytes: any failure of the readers is a bad file
            raise InvalidRunFileError(f"{type(exc).__name__}: {exc}") from None
        if isinstance(s, dict):
            s.setdefault("whiteness_sums", [])
        if not isinstance(meta, dict) or not isinstance(s, dict) or set(s) != set(SCALARS):
            raise InvalidRunFileError("meta / scalars entries are not the fields of a run record")
        if not isinstance(s["notes"], list) or not all(isinstance(n, str) for n in s["notes"]):
            raise InvalidRunFileError("scalars: notes is not a list of strings")
        axes = s["axis_names"]
        if not isinstance(axes, list) or not axes or not all(a in POSITION_AXES for a in axes):
            raise InvalidRunFileError(f"scalars: axis_names {axes!r} is not a list of {POSITION_AXES}")
        _check_arrays(arrays, len(axes))
        stored = meta.pop("checksum", None)
        if stored != _checksum(meta, s_text, arrays):
            raise InvalidRunFileError(f"checksum {stored!r} does not match the content")
        sums = s["whiteness_sums"]
        if not (isinstance(sums, list) and all(isinstance(row, list) and len(row) == 4 and
                                               all(isinstance(v, (int, float)) for v in row) for row in sums)):
            raise InvalidRunFileError("scalars: whiteness_sums is not a list of 4 numbers per lag")
        s["whiteness_sums"] = tuple(tuple(float(v) for v in row) for row in sums)
        s["notes"] = tuple(s["notes"])
        s["axis_names"] = tuple(axes)
        try:
            return cls(**s, **arrays), meta
        except TypeError as exc:
            raise InvalidRunFileError(f"{type(exc).__name__}: {exc}") from None

    def arrays_equal(self, other: RunRecord) -> bool:
        """Bitwise equality of every per-step array and of the run's outcome (wall time excluded)."""
        outcome = ("index", "nx", "axis_names", "diverged", "divergence_step", "n_invalid", "n_gated")
        if any(getattr(self, k) != getattr(other, k) for k in outcome):
            return False
        for name in ARRAYS:
            a, b = getattr(self, name), getattr(other, name)
            if not (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
                    and a.tobytes() == b.tobytes()):
                return False
        return True


def _checksum(meta: dict, scalars_text: str, arrays: dict) -> str:
    """Checksum of a run file's content: its meta (but the checksum), its scalars' JSON text and its arrays."""
    fields = {k: v for k, v in meta.items() if k != "checksum"}
    return content_checksum(arrays, json.dumps(fields, sort_keys=True) + "\0" + scalars_text)


def _read_entries(data: bytes) -> tuple:
    """(meta, scalars' JSON text, arrays) of a run file's bytes; any reader error propagates. Each member is read
    whole first (``ZipFile.read`` checks its CRC), so no array is parsed from damaged bytes."""
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        names = z.namelist()
        if len(set(names)) != len(names):
            raise InvalidRunFileError("two zip members of one name")
        raw = {name[:-4]: z.read(name) for name in names if name.endswith(".npy")}
    entries = {k: np.lib.format.read_array(io.BytesIO(v), allow_pickle=False) for k, v in raw.items()}
    meta = json.loads(str(entries["meta"]))
    s_text = str(entries["scalars"])
    arrays = {name: entries[name] for name in ARRAYS}
    return meta, s_text, arrays


def _check_arrays(arrays: dict, k: int) -> None:
    """Raise InvalidRunFileError unless the arrays are what :meth:`RunRecord.to_npz_bytes` writes: one length n,
    (n,) per step and (n, k) per axis, float64 (``nis_dof`` int64, ``valid`` and ``gated`` bool)."""
    n = arrays["t"].shape[:1]
    for name, a in arrays.items():
        kind = {"nis_dof": np.int64, "valid": np.bool_, "gated": np.bool_}.get(name, np.float64)
        shape = n + (k,) if name in AXIS_ARRAYS else n
        if a.shape != shape or a.dtype != kind:
            raise InvalidRunFileError(f"array {name} has shape {a.shape} and dtype {a.dtype}, expected {shape} "
                                      f"{np.dtype(kind)}")
