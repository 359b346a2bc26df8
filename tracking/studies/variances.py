"""Sampled variances σ_w² of a procedure over a link geometry (K trials per step), and their cache.

They are the CRLB input of 000 eq. (17) and the filter's R; they depend only on the geometry, the condition, K,
the seed of the draw and the sampling path, so a scenario study computes them once for all its runs.
"""

from __future__ import annotations

import hashlib
import io
import logging
import os
import zipfile
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from measurement.procedures.base import link_work
from measurement.procedures.base import residual as procedure_residual
from tracking.errors import TrackingError
from tracking.io import atomic_write_bytes, check_writable_dir, content_checksum

LOG = logging.getLogger(__name__)
"""Where a disk cache file that was not used is reported (one line; with no logging set up, on stderr)."""

ENTRIES = ("variances", "bias", "valid", "reason", "trials", "received_power", "snr", "valid_obs")
"""Arrays of a disk cache file, besides its ``key`` and ``checksum``."""


@dataclass(frozen=True)
class SampledVariances:
    """K-trial statistics of a procedure over a link geometry (what :class:`VarianceCache` stores), with the
    geometry-only link budget (received power [W], SNR), which the run reports.

    ``valid_obs`` (n, m): the observation is valid and its σ_w² finite and > 0 (NaN variance and bias elsewhere);
    ``valid`` (n,) = every observation of the step valid; ``reason`` says why not, per step.
    """

    variances: np.ndarray
    bias: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    trials: int
    received_power: np.ndarray
    snr: np.ndarray
    valid_obs: np.ndarray


class VarianceCache:
    """Memo of :func:`sampled_variances` in memory (LRU, ``max_entries``) and optionally on disk (``.npz``).

    The values depend only on the key (procedure, preset, K, variance seed, path, geometry digest), so the cache
    changes no number: a hit returns exactly what a recomputation would. Disk files are written atomically and
    carry their key and a checksum of their content; a file read back is used only if it is intact, holds the key
    it is named for and has the shapes and types written. Any other file (damaged, truncated, empty, another
    key's, an older layout) is a miss, reported in one line (:data:`LOG`) and replaced by the recomputed value; a
    name that is not a regular file is refused.
    """

    def __init__(self, max_entries: int = 64) -> None:
        self.max_entries = int(max_entries)
        self._mem: OrderedDict[str, SampledVariances] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def get(self, key: str, cache_dir: str | None = None) -> SampledVariances | None:
        if key in self._mem:
            self._mem.move_to_end(key)
            self.hits += 1
            return self._mem[key]
        if cache_dir is not None:
            path = Path(cache_dir) / f"variances-{key}.npz"
            value = read_cache_file(path, key)
            if value is not None:
                self._put_mem(key, value)
                self.hits += 1
                return value
        self.misses += 1
        return None

    def put(self, key: str, value: SampledVariances, cache_dir: str | None = None) -> None:
        self._put_mem(key, value)
        if cache_dir is not None:
            check_writable_dir(cache_dir, "cache_dir")
            atomic_write_bytes(Path(cache_dir) / f"variances-{key}.npz", cache_file_bytes(key, value))

    def _put_mem(self, key, value) -> None:
        self._mem[key] = value
        self._mem.move_to_end(key)
        while len(self._mem) > self.max_entries:
            self._mem.popitem(last=False)

    def clear(self) -> None:
        self._mem.clear()


def _entries(value: SampledVariances) -> dict:
    return {"variances": value.variances, "bias": value.bias, "valid": value.valid,
            "reason": np.asarray(value.reason).astype(str), "trials": np.int64(value.trials),
            "received_power": value.received_power, "snr": value.snr, "valid_obs": value.valid_obs}


def cache_file_bytes(key: str, value: SampledVariances) -> bytes:
    """The disk cache file of ``value``: its :data:`ENTRIES`, its ``key`` and their checksum."""
    entries = {name: np.asarray(a) for name, a in _entries(value).items()}
    buf = io.BytesIO()
    np.savez(buf, key=np.array(key), checksum=np.array(content_checksum(entries, key)), **entries)
    return buf.getvalue()


def read_cache_file(path, key: str) -> SampledVariances | None:
    """The value in the disk cache file ``path`` if it is intact and holds ``key``; None if there is none, or
    (reported through :data:`LOG`) if it cannot be used. A name that is not a regular file raises TrackingError."""
    path = Path(path)
    if not os.path.lexists(path):
        return None
    if not path.is_file():
        raise TrackingError(f"variance cache {str(path)!r} is not a regular file: remove it or use another "
                            "directory")
    try:
        return _parse_cache_file(path.read_bytes(), key)
    except Exception as exc:            # noqa: BLE001 - untrusted bytes: every failure of the readers is a bad file
        LOG.warning("note: variance cache %s not used (%s: %s): recomputed", str(path), type(exc).__name__,
                    str(exc).splitlines()[0] if str(exc) else "")
        return None


def _parse_cache_file(data: bytes, key: str) -> SampledVariances:
    buf = io.BytesIO(data)
    with zipfile.ZipFile(buf) as z:
        bad = z.testzip()               # every member's CRC, before any is parsed
        if bad is not None:
            raise ValueError(f"zip member {bad!r} fails its CRC")
    buf.seek(0)
    with np.load(buf, allow_pickle=False) as f:
        missing = [name for name in ("key", "checksum", *ENTRIES) if name not in f.files]
        if missing:
            raise ValueError(f"no {', '.join(missing)} (an older or foreign file)")
        stored_key, checksum = str(f["key"]), str(f["checksum"])
        entries = {name: f[name] for name in ENTRIES}
    if stored_key != key:
        raise ValueError(f"it holds the variances of key {stored_key}, not {key}")
    if checksum != content_checksum(entries, key):
        raise ValueError("checksum does not match the content")
    var, valid, trials = entries["variances"], entries["valid"], entries["trials"]
    n = var.shape[:1]
    if var.ndim != 2 or entries["bias"].shape != var.shape or entries["valid_obs"].shape != var.shape \
            or valid.shape != n or entries["reason"].shape != n or trials.shape != () \
            or valid.dtype != np.bool_ or entries["valid_obs"].dtype != np.bool_ or entries["reason"].dtype.kind != "U":
        raise ValueError("entries of the wrong shape or type")
    return SampledVariances(var, entries["bias"], valid, entries["reason"], int(trials), entries["received_power"],
                            entries["snr"], entries["valid_obs"])


def geometry_digest(link) -> str:
    """Hex digest of everything in a LinkGeometry the procedures read."""
    h = hashlib.blake2b(digest_size=16)
    for arr in (link.t, link.tx, link.rx, link.relative_heading, link.ego_step_distance, link.target_step_distance):
        a = np.ascontiguousarray(arr, dtype=float)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def variance_key(procedure, params, trials: int, seed_entropy, path: str, link) -> str:
    """Cache key of the sampled variances (hex)."""
    text = repr((type(procedure).__module__, repr(procedure), repr(params), int(trials), repr(seed_entropy), path,
                 geometry_digest(link)))
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def sampled_variances(procedure, link, params, rng: np.random.Generator, trials: int, path: str = "fast",
                      max_elements: int = 4_000_000, validity=None, work: dict | None = None) -> SampledVariances:
    """σ_w² (ddof = 1) and the bias of K = ``trials`` draws per step; NaN at the observations where the procedure
    is invalid (:meth:`measurement.procedures.base.Validity.observation_mask`).

    Draws are made in blocks of steps (bounded memory); a block after the first starts one step early and drops
    that row, so procedures that use the previous step (AoA1) see it. ``validity``: the procedure's validity on
    ``link`` when the caller has it already (a matched run needs it for its measurement too), else computed here;
    ``work``: :func:`measurement.procedures.base.link_work` of ``link`` (what the procedure computes from the
    geometry alone, shared by its calls; the same numbers), else computed here.
    """
    work = link_work(procedure, link, params) if work is None else work
    truth = procedure.truth(link)
    validity = procedure.validity(link, params, **work) if validity is None else validity
    n, m = truth.shape
    var = np.full((n, m), np.nan)
    bias = np.full((n, m), np.nan)
    rows = max(1, int(max_elements) // (int(trials) * m))
    for a in range(0, n, rows):
        b = min(n, a + rows)
        lo = max(a - 1, 0)
        whole = lo == 0 and b == n            # the work is the whole link's: a block of all of it may use it
        sub = link if whole else link.select(slice(lo, b))
        draws = procedure.sample(sub, params, rng, int(trials), path=path, **(work if whole else {}))[a - lo:]
        err = procedure_residual(procedure, draws, truth[a:b, None, :])
        mean = np.mean(err, axis=1, keepdims=True)
        bias[a:b] = mean[:, 0]
        # np.var's own steps (the same sums in the same order), on the mean computed once for the bias too
        err -= mean
        np.multiply(err, err, out=err)
        var[a:b] = np.sum(err, axis=1) / max(int(trials) - 1, 0)
    valid_obs = validity.observation_mask(m)
    with np.errstate(invalid="ignore"):
        degenerate = valid_obs & ~(np.isfinite(var) & (var > 0))
    bad_obs = ~valid_obs | degenerate
    var[bad_obs] = np.nan
    bias[bad_obs] = np.nan
    reason = np.asarray(validity.reason, dtype=str).copy()
    extra = degenerate.any(axis=1)
    if np.any(extra):
        reason = reason.astype(object)
        text = "sampled variance not finite and positive"
        reason[extra] = np.where(reason[extra] == "", text, reason[extra] + "; " + text)
        reason = reason.astype(str)
    return SampledVariances(var, bias, ~bad_obs.any(axis=1), reason, int(trials),
                            procedure.received_power(link, params, **work), procedure.snr(link, params, **work),
                            ~bad_obs)


def cached_variances(procedure, link, params, trials: int, seed_entropy, path: str, cache: VarianceCache,
                     cache_dir: str | None, validity=None, work: dict | None = None) -> SampledVariances:
    """:func:`sampled_variances` through ``cache`` (the variance generator is built from ``seed_entropy``;
    ``validity`` and ``work`` as there)."""
    key = variance_key(procedure, params, trials, seed_entropy, path, link)
    hit = cache.get(key, cache_dir)
    if hit is not None:
        return hit
    rng = np.random.default_rng(np.random.SeedSequence(seed_entropy))
    value = sampled_variances(procedure, link, params, rng, trials, path, validity=validity, work=work)
    cache.put(key, value, cache_dir)
    return value
