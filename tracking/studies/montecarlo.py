"""Monte Carlo consistency studies: M tracked runs of one :class:`~tracking.study.StudyConfig`, serial or on Dask,
saved run by run and resumable.

Seeds and scheduling
--------------------
Run i always gets child i of ``numpy.random.SeedSequence(seed).spawn(runs)`` and is computed by
``tracking.studies.run.run_study(config, child_i, cache=...)``, a plain function of (config, seed): the numbers of a
run do
not depend on where or when it is computed (serially in this process, on a local Dask cluster of single-threaded
worker processes, or on an existing cluster), and the aggregates are always taken over the runs in index order, so
a study gives bitwise identical arrays whichever way it is scheduled. Children of ``spawn(k)`` are the first k of
``spawn(M)`` (their spawn key is (i,)), so a study can be extended from k to M runs.

Saved runs and resuming (``out_dir``)
-------------------------------------
``out_dir/study.json`` (the manifest) holds the configuration (every :class:`~tracking.study.StudyConfig` field
except ``cache_dir`` and ``seed``, which change no number of a run: the runner always passes the run's seed), the
study seed, the number of runs requested and a hash of the two (``config_hash``). Each finished run is written as
soon as it finishes, atomically (:func:`tracking.io.atomic_write_bytes`), to ``out_dir/run-NNNNNN.npz``: the
per-step arrays the aggregates need (:class:`RunRecord`) and the hash, seed and index it belongs to. A rerun with
the same ``out_dir``, configuration and seed loads the finished runs and computes only the missing ones (any
``runs``: more extends the study, fewer uses the first ones); a different configuration or seed is refused with the
fields that differ, before anything is written. An interrupted study (Ctrl-C, a killed worker, a crash) therefore
keeps every run that finished. An unreadable run file (e.g. a disk that filled up) is recomputed, with a note.

Sampled variances
-----------------
When the variances σ_w² are shared by all runs (scenario truth, or matched truth with ``matched_variances=
"nominal"``: :mod:`tracking.studies.run`), they are computed once per study: serially through one
:class:`~tracking.study.VarianceCache` (and, with ``out_dir`` on this machine, its disk cache
``out_dir/variances/``, so a resumed study does not recompute them either); on Dask the first missing run is
computed alone and the cache it filled is broadcast to every worker (``Client.scatter(..., broadcast=True)``)
before the other runs are submitted, so no worker recomputes them. The price is that the other workers wait
for that first run (once per study, about one run's time); ``broadcast_variances=False`` starts every worker at
once and leaves each to its own per-process memo (one draw per worker: W − 1 redundant draws, no waiting).
Matched studies with variances sampled at each run's own truth (the default) have nothing to share.
:attr:`MonteCarloResult.variance_computations` counts the cache misses of the runs computed.

Aggregates (:func:`aggregate_runs`, confidence 95 % two-sided by default)
-----------------------------------------------------------------------
With M runs, run m, step k:

* **ANEES** (:func:`tracking.metrics.consistency.anees`): per step ANEES_k = mean over runs of NEES_mk, M · ANEES_k ~
  χ²(M n_x). ``anees`` is the time average over every (run, step) with a finite NEES; ``anees_interval`` is the
  M-run interval of one step, chi2.ppf([α/2, 1 − α/2], M n_x) / M, with M the fewest runs contributing at a step
  (the runs used). Estimation errors are correlated in time, so the time average is not χ²(n M n_x)/(n M) (that
  interval is too narrow); it is an average of equally distributed per-step values, no more dispersed than one of
  them (Jensen), so the one-step interval is conservative for it — the argument :mod:`tracking.metrics.consistency`
  makes for the efficiency ratio. The exact one-step test at the last step (``anees_final``) and the fraction of
  steps inside their own intervals are given too.
* **ANIS** (:func:`tracking.metrics.consistency.anis`): innovations of a consistent filter are white, so Σ_{m,k}
NIS_mk ~
  χ²(Σ_{m,k} n_z,mk) exactly: ``anis`` = that sum over the number of (run, step) pairs with an attempted update
  (gated updates included), ``anis_interval`` = chi2.ppf([α/2, 1 − α/2], Σ n_z) / count; read it against the
  mean dof ``anis_dof``.
* **RMSE** per step over the runs with a finite error, RMSE_k = √(mean_m e_mk²); time-averaged RMSE =
  √(mean_k RMSE_k²) over the steps where it is defined. **√PCRLB** per step = √(mean_m PCRLB_mk) (the bound is
  evaluated on each run's truth), time-averaged the same way, √(mean_k PCRLB_k), so that (RMSE / √PCRLB)² is the
  ratio of the summed mean square error to the summed bound. The time-averaged normalised ratio
  √(mean e²/PCRLB) with the sampling range of an efficient estimator (:func:`tracking.metrics.consistency.efficiency`)
  is
  given as well.
* **Invalid steps** (the method's procedure invalid, or measurement dropped: predict-only) keep their estimate,
  NEES, error and PCRLB (prediction only) and so count in ANEES, RMSE and √PCRLB; they have no NIS (NaN, dof 0)
  and do not count in ANIS. A step where a quantity is NaN in every run (a filter stopped by a non-finite state)
  is NaN in the per-step array and left out of that quantity's time average. Diverged runs are *not* dropped:
  they count in every aggregate, and their number is reported (``diverged``).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import io
import json
import logging
import math
import os
import socket
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tracking.errors import TrackingError

MANIFEST = "study.json"
"""Name of the manifest file in ``out_dir``."""

RUN_FILE = "run-{index:06d}.npz"
"""Name pattern of a saved run in ``out_dir``."""

VARIANCE_DIR = "variances"
"""Subdirectory of ``out_dir`` holding the disk variance cache (shared variances only)."""

FORMAT_VERSION = 1
"""Version of the on-disk layout (manifest and run files)."""

CONFIDENCE = 0.95
"""Default two-sided confidence of the χ² intervals."""

EFFICIENCY_CONFIDENCE = 0.999
"""Two-sided confidence of the RMSE / √PCRLB sampling range (as in the consistency checks)."""

HASH_EXCLUDED = ("cache_dir", "seed")
"""StudyConfig fields that change no number of a run here (the runner always passes the run's seed)."""

_ARRAYS = ("t", "nees", "nis", "nis_dof", "error_x", "error_y", "sigma_x", "sigma_y", "sqrt_crlb_x", "sqrt_crlb_y",
           "sqrt_pcrlb_x", "sqrt_pcrlb_y", "valid")
_OPTIONAL_ARRAYS = ("error_z", "sigma_z", "sqrt_crlb_z", "sqrt_pcrlb_z")


# ---------------------------------------------------------------------------------------------------------------
# one run as saved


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
        """The record of a :class:`tracking.studies.run.RunResult` (or the robot's subclass)."""
        arrays = {name: np.array(getattr(result, name), copy=True) for name in _ARRAYS}
        arrays["nis_dof"] = arrays["nis_dof"].astype(np.int64)
        arrays["valid"] = arrays["valid"].astype(bool)
        for name in _ARRAYS:
            if name not in ("nis_dof", "valid"):
                arrays[name] = arrays[name].astype(float)
        optional = {}
        for name in _OPTIONAL_ARRAYS:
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
        arrays = {name: getattr(self, name) for name in _ARRAYS}
        arrays.update({name: getattr(self, name) for name in _OPTIONAL_ARRAYS if getattr(self, name) is not None})
        buf = io.BytesIO()
        np.savez(buf, meta=np.array(json.dumps(meta)), scalars=np.array(json.dumps(scalars)), **arrays)
        return buf.getvalue()

    @classmethod
    def from_npz(cls, path) -> tuple[RunRecord, dict]:
        """(record, meta) of a saved run file."""
        with np.load(path, allow_pickle=False) as f:
            meta = json.loads(str(f["meta"]))
            s = json.loads(str(f["scalars"]))
            arrays = {name: f[name] for name in _ARRAYS}
            optional = {name: (f[name] if name in f.files else None) for name in _OPTIONAL_ARRAYS}
        s["notes"] = tuple(s["notes"])
        return cls(**s, **arrays, **optional), meta

    def arrays_equal(self, other: RunRecord) -> bool:
        """Bitwise equality of every per-step array and of the run's outcome (wall time excluded)."""
        if (self.index, self.nx, self.diverged, self.divergence_step, self.n_invalid, self.n_gated) != \
                (other.index, other.nx, other.diverged, other.divergence_step, other.n_invalid, other.n_gated):
            return False
        for name in _ARRAYS + _OPTIONAL_ARRAYS:
            a, b = getattr(self, name), getattr(other, name)
            if (a is None) != (b is None):
                return False
            if a is not None and not (a.shape == b.shape and a.dtype == b.dtype
                                      and np.array_equal(a, b, equal_nan=a.dtype.kind == "f")
                                      and a.tobytes() == b.tobytes()):
                return False
        return True


# ---------------------------------------------------------------------------------------------------------------
# aggregates


@dataclass(frozen=True)
class Aggregates:
    """Aggregates over M runs (module docstring). Per-step arrays are (n,), NaN where undefined.

    Attributes
    ----------
    runs : int
        M, the runs aggregated.
    nx : int
        State dimension n_x (NEES dof).
    t : (n,) [s]
    nees, nees_lower, nees_upper : (n,)
        ANEES per step with its two-sided M-run χ² interval.
    nis, nis_lower, nis_upper : (n,)
        ANIS per step (NaN where no run updated) with its χ² interval.
    anees : float
        Time-averaged ANEES.
    anees_interval : ChiSquareInterval
        M-run one-step interval χ²(M n_x)/M (conservative for the time average).
    anees_runs_used : int
        The M of that interval (fewest runs contributing at a step).
    anees_final : float
        ANEES at the last step with data; ``anees_final_interval`` its exact interval.
    anees_fraction_inside, anis_fraction_inside : float
        Fraction of steps whose per-step mean lies inside its own interval.
    anis : float
        Mean NIS over every attempted update of every run.
    anis_interval : ChiSquareInterval
        Exact interval χ²(Σ n_z)/count.
    anis_dof : float
        Mean dof of the NIS.
    rmse_x_t, rmse_y_t : (n,) [m]
    sqrt_pcrlb_x_t, sqrt_pcrlb_y_t : (n,) [m]
    rmse_x, rmse_y, sqrt_pcrlb_x, sqrt_pcrlb_y : float [m]
        Time averages √(mean_k of squares).
    efficiency_x, efficiency_y : Efficiency or None
        :func:`tracking.metrics.consistency.efficiency` of each axis (None without a PCRLB).
    rmse_z_t, sqrt_pcrlb_z_t, rmse_z, sqrt_pcrlb_z, efficiency_z : optional
        Height axis of a 3-D robot study (None otherwise).
    diverged : int
        Runs that diverged; ``diverged_runs`` their indices.
    confidence : float
    """

    runs: int
    nx: int
    t: np.ndarray
    nees: np.ndarray
    nees_lower: np.ndarray
    nees_upper: np.ndarray
    nis: np.ndarray
    nis_lower: np.ndarray
    nis_upper: np.ndarray
    anees: float
    anees_interval: object
    anees_runs_used: int
    anees_final: float
    anees_final_interval: object
    anees_fraction_inside: float
    anis: float
    anis_interval: object
    anis_dof: float
    anis_fraction_inside: float
    rmse_x_t: np.ndarray
    rmse_y_t: np.ndarray
    sqrt_pcrlb_x_t: np.ndarray
    sqrt_pcrlb_y_t: np.ndarray
    rmse_x: float
    rmse_y: float
    sqrt_pcrlb_x: float
    sqrt_pcrlb_y: float
    efficiency_x: object
    efficiency_y: object
    diverged: int
    diverged_runs: tuple
    confidence: float
    rmse_z_t: np.ndarray | None = None
    sqrt_pcrlb_z_t: np.ndarray | None = None
    rmse_z: float | None = None
    sqrt_pcrlb_z: float | None = None
    efficiency_z: object = None


def _rms_over_runs(values: np.ndarray) -> np.ndarray:
    """√(mean over runs of values²) per step over the finite entries; NaN where none is finite, (n,)."""
    ok = np.isfinite(values)
    cnt = ok.sum(axis=0)
    s = np.where(ok, values, 0.0) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, np.sqrt(s.sum(axis=0) / np.maximum(cnt, 1)), np.nan)


def _rms_over_steps(per_step: np.ndarray) -> float:
    ok = np.isfinite(per_step)
    return float(np.sqrt(np.mean(per_step[ok] ** 2))) if np.any(ok) else float("nan")


def _nan_interval(confidence: float):
    from tracking.metrics.consistency import ChiSquareInterval
    return ChiSquareInterval(float("nan"), float("nan"), float("nan"), 0, confidence)


def aggregate_runs(records, confidence: float = CONFIDENCE) -> Aggregates:
    """ANEES / ANIS with χ² intervals, RMSE vs √PCRLB and the divergence count over runs (module docstring).

    Parameters
    ----------
    records : sequence of RunRecord
        The runs, aggregated in the given order (the runner passes them in index order).
    confidence : float
        Two-sided confidence of the ANEES / ANIS intervals, in (0, 1).

    Returns
    -------
    Aggregates
    """
    from tracking.metrics.consistency import anees, anis, chi2_interval, efficiency

    records = list(records)
    if not records:
        raise TrackingError("records must hold at least one run, got none")
    t = records[0].t
    nx = records[0].nx
    for r in records[1:]:
        if r.t.shape != t.shape or not np.array_equal(r.t, t) or r.nx != nx:
            raise TrackingError(f"run {r.index} has a different time base or state size than run "
                                f"{records[0].index}: not one study")
    M = len(records)

    def stack(name):
        return np.stack([getattr(r, name) for r in records])

    nees_runs = stack("nees")
    try:
        a = anees(nees_runs, nx, confidence)
        have = a.runs_per_step > 0
        used = int(np.min(a.runs_per_step[have]))
        a_iv = chi2_interval(used * nx, used, confidence)
        a_vals = (a.per_step, a.per_step_lower, a.per_step_upper, a.time_average, a_iv, used, a.final,
                  a.final_interval, a.fraction_inside)
    except TrackingError:       # no finite NEES in any run (every filter stopped at once)
        nan = np.full(t.shape, np.nan)
        a_vals = (nan, nan, nan, float("nan"), _nan_interval(confidence), 0, float("nan"),
                  _nan_interval(confidence), float("nan"))
    try:
        b = anis(stack("nis"), stack("nis_dof"), confidence)
        b_vals = (b.per_step, b.per_step_lower, b.per_step_upper, b.time_average, b.time_average_interval, b.dof,
                  b.fraction_inside)
    except TrackingError:       # no update in any run (every step predict-only)
        nan = np.full(t.shape, np.nan)
        b_vals = (nan, nan, nan, float("nan"), _nan_interval(confidence), float("nan"), float("nan"))

    axes = {}
    for ax in ("x", "y", "z"):
        if getattr(records[0], f"error_{ax}") is None:
            continue
        e = stack(f"error_{ax}")
        sp = stack(f"sqrt_pcrlb_{ax}")
        rmse_t = _rms_over_runs(e)
        pcrlb_t = _rms_over_runs(sp)
        try:
            eff = efficiency(e, sp**2, EFFICIENCY_CONFIDENCE)
        except TrackingError:   # no PCRLB (compute_pcrlb=False)
            eff = None
        axes[ax] = (rmse_t, pcrlb_t, _rms_over_steps(rmse_t), _rms_over_steps(pcrlb_t), eff)
    div = tuple(r.index for r in records if r.diverged)
    z = axes.get("z")
    return Aggregates(
        runs=M, nx=nx, t=t.copy(), nees=a_vals[0], nees_lower=a_vals[1], nees_upper=a_vals[2],
        nis=b_vals[0], nis_lower=b_vals[1], nis_upper=b_vals[2],
        anees=a_vals[3], anees_interval=a_vals[4], anees_runs_used=a_vals[5], anees_final=a_vals[6],
        anees_final_interval=a_vals[7], anees_fraction_inside=a_vals[8],
        anis=b_vals[3], anis_interval=b_vals[4], anis_dof=b_vals[5], anis_fraction_inside=b_vals[6],
        rmse_x_t=axes["x"][0], rmse_y_t=axes["y"][0], sqrt_pcrlb_x_t=axes["x"][1], sqrt_pcrlb_y_t=axes["y"][1],
        rmse_x=axes["x"][2], rmse_y=axes["y"][2], sqrt_pcrlb_x=axes["x"][3], sqrt_pcrlb_y=axes["y"][3],
        efficiency_x=axes["x"][4], efficiency_y=axes["y"][4], diverged=len(div), diverged_runs=div,
        confidence=float(confidence),
        rmse_z_t=None if z is None else z[0], sqrt_pcrlb_z_t=None if z is None else z[1],
        rmse_z=None if z is None else z[2], sqrt_pcrlb_z=None if z is None else z[3],
        efficiency_z=None if z is None else z[4])


# ---------------------------------------------------------------------------------------------------------------
# the study result


@dataclass(frozen=True)
class MonteCarloResult:
    """A Monte Carlo study: its configuration, the runs and their aggregates.

    Attributes
    ----------
    config : StudyConfig
        As given (``cache_dir`` unchanged).
    seed : int
        Study seed; run i used child i of ``SeedSequence(seed).spawn(runs)``.
    runs : int
        M.
    aggregates : Aggregates
    records : tuple of RunRecord
        The runs, in index order.
    computed, loaded : tuple of int
        Indices computed by this call and loaded from ``out_dir``.
    scheduler : str
        ``"serial"``, ``"local dask cluster (W workers)"`` or ``"dask scheduler ADDRESS"``.
    workers : int
        Processes that computed runs (1 serial).
    wall_time : float [s]
        Whole call, cluster start-up included.
    compute_wall_time : float [s]
        From the first computed run's start to the last one's end, as seen by this process (0 if none).
    variance_computations : int
        Variance-cache misses of the computed runs (how often σ_w² were sampled).
    out_dir : str or None
    config_hash : str
    notes : tuple[str, ...]
    """

    config: object
    seed: int
    runs: int
    aggregates: Aggregates
    records: tuple
    computed: tuple
    loaded: tuple
    scheduler: str
    workers: int
    wall_time: float
    compute_wall_time: float
    variance_computations: int
    out_dir: str | None
    config_hash: str
    notes: tuple = ()

    def __getattr__(self, name):
        # the aggregates read as attributes of the result (result.anees, result.rmse_x_t, ...)
        if name != "aggregates" and "aggregates" in self.__dict__ and hasattr(self.__dict__["aggregates"], name):
            return getattr(self.__dict__["aggregates"], name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def throughput(self) -> float:
        """Runs computed per second of compute wall time (NaN if none was computed)."""
        if not self.computed or self.compute_wall_time <= 0:
            return float("nan")
        return len(self.computed) / self.compute_wall_time

    @property
    def tracked_point(self) -> str:
        return "receiver" if _is_robot(self.config) else "TX1"

    def summary(self) -> dict:
        """JSON-ready summary: the keys of ``vlp-track mc --json`` (issue 5) and extras."""
        a = self.aggregates
        c = self.config

        def eff(e):
            return None if e is None else {"ratio": e.ratio, "range": [e.lower, e.upper],
                                           "confidence": e.confidence}
        out = {
            "scenario": c.scenario, "method": c.method, "filter": c.filter, "truth": c.truth, "runs": a.runs,
            "anees": a.anees, "anees_interval": a.anees_interval.as_list(),
            "anis": a.anis, "anis_interval": a.anis_interval.as_list(),
            "rmse_x": a.rmse_x, "rmse_y": a.rmse_y, "sqrt_pcrlb_x": a.sqrt_pcrlb_x, "sqrt_pcrlb_y": a.sqrt_pcrlb_y,
            "diverged": a.diverged,
            "t": a.t, "nees": a.nees, "nis": a.nis, "rmse_x_t": a.rmse_x_t, "sqrt_pcrlb_x_t": a.sqrt_pcrlb_x_t,
            # extras
            "noise": c.noise, "trials": c.trials, "seed": self.seed, "start": c.start, "duration": c.duration,
            "tracked_point": self.tracked_point, "confidence": a.confidence, "nx": a.nx, "n_steps": int(a.t.size),
            "anees_runs_used": a.anees_runs_used, "anees_final": a.anees_final,
            "anees_final_interval": a.anees_final_interval.as_list(),
            "anees_fraction_inside": a.anees_fraction_inside, "anis_dof": a.anis_dof,
            "anis_fraction_inside": a.anis_fraction_inside,
            "nees_lower": a.nees_lower, "nees_upper": a.nees_upper, "nis_lower": a.nis_lower,
            "nis_upper": a.nis_upper, "rmse_y_t": a.rmse_y_t, "sqrt_pcrlb_y_t": a.sqrt_pcrlb_y_t,
            "efficiency_x": eff(a.efficiency_x), "efficiency_y": eff(a.efficiency_y),
            "diverged_runs": list(a.diverged_runs),
            "computed_runs": len(self.computed), "loaded_runs": len(self.loaded), "scheduler": self.scheduler,
            "workers": self.workers, "wall_time_s": self.wall_time, "compute_wall_time_s": self.compute_wall_time,
            "throughput_runs_per_s": self.throughput, "variance_computations": self.variance_computations,
            "out": self.out_dir, "config_hash": self.config_hash, "notes": list(self.notes),
        }
        if a.rmse_z_t is not None:
            out.update({"rmse_z": a.rmse_z, "sqrt_pcrlb_z": a.sqrt_pcrlb_z, "rmse_z_t": a.rmse_z_t,
                        "sqrt_pcrlb_z_t": a.sqrt_pcrlb_z_t, "efficiency_z": eff(a.efficiency_z)})
        return out


# ---------------------------------------------------------------------------------------------------------------
# configuration identity


def _is_robot(config) -> bool:
    from tracking.methods.registry import fusion_members as method_names
    try:
        from tracking.methods.rss import ROBOT_METHOD
    except ImportError:                   # pragma: no cover - robot module unavailable
        ROBOT_METHOD = "rss"
    return method_names(config.method) == (ROBOT_METHOD,)


def config_identity(config) -> dict:
    """The JSON form of ``config`` that identifies a study's numbers (every field but :data:`HASH_EXCLUDED`)."""
    from tracking.io import to_jsonable
    d = {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.name not in HASH_EXCLUDED}
    # through JSON text so that a stored and a fresh identity compare equal (tuples become lists, ...)
    return json.loads(json.dumps(to_jsonable(d), sort_keys=True, allow_nan=False))


def config_hash(config, seed: int) -> str:
    """Hex digest of the configuration identity and the study seed."""
    text = json.dumps({"config": config_identity(config), "seed": int(seed)}, sort_keys=True)
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def _differences(stored: dict, current: dict) -> list[str]:
    out = []
    for key in sorted(set(stored) | set(current)):
        if key not in current:
            out.append(f"{key} (stored {stored[key]!r}; not a field of this version's StudyConfig)")
        elif key not in stored:
            out.append(f"{key} (not stored; requested {current[key]!r})")
        elif stored[key] != current[key]:
            out.append(f"{key} (stored {stored[key]!r}, requested {current[key]!r})")
    return out


def shares_variances(config) -> bool:
    """Whether all runs of the study use the same sampled variances (scenario truth or nominal matched
    variances, :mod:`tracking.studies.run`); the robot's variances are analytic (nothing to share)."""
    if _is_robot(config):
        return False
    return config.truth == "scenario" or config.matched_variances == "nominal"


# ---------------------------------------------------------------------------------------------------------------
# out_dir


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


class _Store:
    """The saved study in ``out_dir`` (module docstring): manifest, run files, resume checks."""

    def __init__(self, out_dir, config, seed: int, runs: int, digest: str) -> None:
        self.dir = check_out_dir(out_dir)
        self.config, self.seed, self.runs, self.digest = config, int(seed), int(runs), digest
        self.manifest_written = False
        self.notes: list[str] = []

    def path(self, index: int) -> Path:
        return self.dir / RUN_FILE.format(index=index)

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
        if stored.get("format") != FORMAT_VERSION:
            raise TrackingError(f"out_dir {str(self.dir)!r}: {MANIFEST} has format {stored.get('format')!r}, this "
                                f"runner writes format {FORMAT_VERSION}; use another directory")
        diffs = _differences(stored.get("config", {}), config_identity(self.config))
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
        """The finished runs among 0..runs−1 (unreadable files are left to be recomputed, with a note)."""
        out: dict[int, RunRecord] = {}
        if not (self.dir / MANIFEST).exists():
            return out
        for i in range(self.runs):
            p = self.path(i)
            if not p.exists():
                continue
            try:
                rec, meta = RunRecord.from_npz(p)
            except (OSError, ValueError, KeyError, TypeError) as exc:
                self.notes.append(f"{p.name} unreadable ({type(exc).__name__}): recomputed")
                continue
            if meta.get("config_hash") != self.digest or meta.get("index") != i or rec.index != i:
                raise TrackingError(f"{str(p)!r} belongs to another study (config_hash {meta.get('config_hash')!r}"
                                    f", index {meta.get('index')!r}; expected {self.digest!r}, {i}): remove it or "
                                    "use another directory")
            out[i] = rec
        return out

    def write_manifest(self) -> None:
        from tracking import __version__
        from tracking.io import atomic_write_json
        self.dir.mkdir(parents=True, exist_ok=True)
        atomic_write_json(self.dir / MANIFEST, {
            "format": FORMAT_VERSION, "config": config_identity(self.config), "seed": self.seed, "runs": self.runs,
            "config_hash": self.digest, "run_file": RUN_FILE, "excluded_from_hash": list(HASH_EXCLUDED),
            "vlp_track_version": __version__})
        self.manifest_written = True

    def save(self, record: RunRecord) -> None:
        from tracking.io import atomic_write_bytes
        if not self.manifest_written:
            self.write_manifest()
        meta = {"config_hash": self.digest, "seed": self.seed, "index": record.index, "format": FORMAT_VERSION}
        atomic_write_bytes(self.path(record.index), record.to_npz_bytes(meta))


# ---------------------------------------------------------------------------------------------------------------
# computing runs


def compute_run(config, seed_sequence, index: int, cache=None, return_cache: bool = False):
    """Run ``index`` of a study: ``tracking.studies.run.run_study(config, seed_sequence, cache)`` → :class:`RunRecord`.

    This is the task a Dask worker executes. ``cache`` None: a fresh :class:`~tracking.study.VarianceCache`.
    With ``return_cache`` the (filled) cache is returned too: ``(record, cache)``.
    """
    from tracking.studies import run as study
    cache = study.VarianceCache() if cache is None else cache
    misses = cache.misses
    result = study.run_study(config, seed_sequence, cache=cache)
    record = RunRecord.from_result(index, result, variance_computations=cache.misses - misses)
    return (record, cache) if return_cache else record


def _compute_run_worker_memo(config, seed_sequence, index: int):
    """A Dask task that uses the worker process's own memo (``tracking.studies.run.DEFAULT_CACHE``)."""
    from tracking.studies import run as study
    return compute_run(config, seed_sequence, index, study.DEFAULT_CACHE)


def _preload() -> None:
    """Import the study pipeline in a worker process (run on every worker before the first task)."""
    import scenarios  # noqa: F401
    from tracking.studies import run as study  # noqa: F401


@contextlib.contextmanager
def _dask_client(workers: int | None, scheduler: str | None, timeout: float):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise TrackingError("workers / scheduler need dask[distributed] (pip install 'vlp-track[dask]')") from None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as exc:
            raise TrackingError(f"scheduler {scheduler!r}: cannot connect ({type(exc).__name__}: {exc})") from None
        try:
            n = len(client.scheduler_info(n_workers=-1).get("workers", {})) if _accepts_n_workers(client) \
                else len(client.scheduler_info().get("workers", {}))
            yield client, f"dask scheduler {scheduler}", max(n, 1)
        finally:
            client.close()
        return
    # no dashboard; the scheduler's HTTP endpoint on a free port (its default, 8787, may be taken by another cluster)
    cluster = LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True, dashboard_address=None,
                           scheduler_kwargs={"dashboard_address": ":0"}, silence_logs=logging.ERROR)
    try:
        client = Client(cluster, set_as_default=False)
        try:
            yield client, f"local dask cluster ({int(workers)} worker processes)", int(workers)
        finally:
            client.close()
    finally:
        cluster.close()


def _accepts_n_workers(client) -> bool:
    import inspect
    try:
        return "n_workers" in inspect.signature(client.scheduler_info).parameters
    except (TypeError, ValueError):
        return False


def _progress_bar(progress: bool, total: int, initial: int, label: str):
    from tqdm import tqdm
    return tqdm(total=total, initial=initial, desc=label, unit="run", file=sys.stderr, disable=not progress,
                dynamic_ncols=True, leave=True)


def _validate(config, runs, seed, workers, scheduler, confidence, timeout) -> None:
    from tracking.studies.config import StudyConfig
    if not isinstance(config, StudyConfig):
        raise TrackingError(f"config must be a tracking.study.StudyConfig, got {type(config).__name__}")
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise TrackingError(f"runs must be an integer >= 1, got {runs!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise TrackingError(f"seed must be an integer >= 0, got {seed!r}")
    if workers is not None and scheduler is not None:
        raise TrackingError(f"give workers (a local cluster) or scheduler (an existing one), not both; got "
                            f"workers={workers!r} and scheduler={scheduler!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, (int, np.integer))
                                or workers < 1):
        raise TrackingError(f"workers must be an integer >= 1 or None, got {workers!r}")
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise TrackingError(f"scheduler must be a Dask scheduler address such as 'tcp://host:8786', got "
                            f"{scheduler!r}")
    if not (isinstance(confidence, (float, int)) and 0.0 < confidence < 1.0):
        raise TrackingError(f"confidence must lie in (0, 1), got {confidence!r}")
    if not (isinstance(timeout, (float, int)) and math.isfinite(timeout) and timeout > 0):
        raise TrackingError(f"timeout must be finite and > 0 s, got {timeout!r}")


def _precheck(config) -> None:
    """Refuse a vehicle method outside its assumptions before starting any worker (run_study would, later)."""
    from tracking.methods.registry import METHODS as BUILTIN_METHODS
    from tracking.methods.registry import check_scenario
    from tracking.methods.registry import fusion_members as method_names
    if config.allow_invalid or not all(m in BUILTIN_METHODS for m in method_names(config.method)):
        return
    ok, why = check_scenario(config.method, config.scenario)
    if not ok:
        raise TrackingError(f"method {config.method!r} is not valid in scenario {config.scenario!r}: {why} "
                            f"(allow_invalid=True studies the resulting bias)")


def run_monte_carlo(config, runs: int, seed: int = 0, workers: int | None = None, scheduler: str | None = None,
                    out_dir=None, progress: bool = True, cache=None, broadcast_variances: bool = True,
                    confidence: float = CONFIDENCE, timeout: float = 30.0) -> MonteCarloResult:
    """M tracked runs of ``config`` and their consistency aggregates (module docstring).

    Parameters
    ----------
    config : tracking.study.StudyConfig
    runs : int
        M >= 1.
    seed : int
        Study seed (>= 0); run i uses child i of ``numpy.random.SeedSequence(seed).spawn(runs)``.
    workers : int, optional
        Start a local Dask cluster of ``workers`` single-threaded worker processes (default: serial).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:8786``); exclusive with ``workers``. Its workers
        need this package installed.
    out_dir : path, optional
        Save each finished run there and resume from it (module docstring).
    progress : bool
        tqdm progress bar (runs done, rate, ETA) on stderr.
    cache : tracking.study.VarianceCache, optional
        Variance memo of a serial study (default: the per-process ``tracking.studies.run.DEFAULT_CACHE``).
    broadcast_variances : bool
        On Dask, compute shared variances once and broadcast them (default); False: each worker's own memo.
    confidence : float
        Two-sided confidence of the χ² intervals.
    timeout : float [s]
        Connection timeout to ``scheduler``.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    TrackingError
        Bad arguments, an ``out_dir`` holding a different study or not writable, an unreachable scheduler, a
        method outside its assumptions (unless ``config.allow_invalid``) or any error of ``run_study``.
    """
    from tracking.studies import run as study

    t_call = time.perf_counter()
    _validate(config, runs, seed, workers, scheduler, confidence, timeout)
    _precheck(config)
    runs, seed = int(runs), int(seed)
    digest = config_hash(config, seed)
    children = np.random.SeedSequence(seed).spawn(runs)

    store = None
    records: dict[int, RunRecord] = {}
    if out_dir is not None:
        store = _Store(out_dir, config, seed, runs, digest)
        store.check_existing()
        records = store.load()
    loaded = tuple(sorted(records))
    missing = [i for i in range(runs) if i not in records]

    shared = shares_variances(config)
    run_config = config
    if shared and store is not None and config.cache_dir is None and scheduler is None:
        # same machine: the disk cache lets a resumed study skip the variance draw as well
        run_config = config.with_(cache_dir=str(store.dir / VARIANCE_DIR))

    label = f"mc {config.scenario}/{config.method}/{config.filter}"
    computed: list[int] = []
    variance_computations = 0
    t_first = t_last = None

    def finish(rec: RunRecord) -> None:
        nonlocal variance_computations, t_last
        if store is not None:
            store.save(rec)
        records[rec.index] = rec
        computed.append(rec.index)
        variance_computations += rec.variance_computations
        t_last = time.perf_counter()
        bar.update(1)

    n_proc = 1
    scheduler_name = "serial"
    with _progress_bar(progress, runs, len(loaded), label) as bar:
        if missing and workers is None and scheduler is None:
            memo = study.DEFAULT_CACHE if cache is None else cache
            t_first = time.perf_counter()
            for i in missing:
                finish(compute_run(run_config, children[i], i, memo))
        elif missing:
            with _dask_client(workers, scheduler, timeout) as (client, scheduler_name, n_proc):
                from distributed import as_completed
                # import the pipeline on every worker at once (≈ 1.4 s each), not inside the first task of each
                client.run(_preload)
                t_first = time.perf_counter()
                todo = list(missing)
                cache_future = None
                if shared and broadcast_variances:
                    first = todo.pop(0)
                    rec, filled = client.submit(compute_run, run_config, children[first], first, None, True,
                                                pure=False).result()
                    finish(rec)
                    if todo:
                        cache_future = client.scatter(filled, broadcast=True, hash=False)
                if cache_future is not None:
                    futures = [client.submit(compute_run, run_config, children[i], i, cache_future, pure=False)
                               for i in todo]
                else:
                    futures = [client.submit(_compute_run_worker_memo, run_config, children[i], i, pure=False)
                               for i in todo]
                try:
                    for fut in as_completed(futures, loop=client.loop):
                        finish(fut.result())
                finally:
                    client.cancel(futures)
    notes = list(store.notes) if store is not None else []
    if store is not None and not store.manifest_written:
        store.write_manifest()      # every run was loaded, the requested count changed
    ordered = tuple(records[i] for i in range(runs))
    agg = aggregate_runs(ordered, confidence)
    compute_wall = (t_last - t_first) if (computed and t_first is not None) else 0.0
    return MonteCarloResult(
        config=config, seed=seed, runs=runs, aggregates=agg, records=ordered, computed=tuple(sorted(computed)),
        loaded=loaded, scheduler=scheduler_name, workers=n_proc, wall_time=time.perf_counter() - t_call,
        compute_wall_time=compute_wall, variance_computations=variance_computations,
        out_dir=None if store is None else str(store.dir), config_hash=digest, notes=tuple(notes))
