"""The functions a Monte Carlo study runs, in this process or on a Dask worker: one run → its record.

Run i's seed is child i of ``numpy.random.SeedSequence(seed).spawn(runs)``; :func:`child_seed` builds that child
alone (same entropy, spawn key (i,)), so a study never holds a list of ``runs`` seed sequences.
"""

from __future__ import annotations

import numpy as np

import scenarios  # noqa: F401  (imported with the pipeline on every worker: see preload)
from tracking.errors import TrackingError
from tracking.filters.registry import FILTER_PATHS
from tracking.studies import run as study
from tracking.studies.batch import run_studies_counted
from tracking.studies.montecarlo.records import RunRecord

CHUNK_RUNS = 16
"""Runs per chunk of a serial study on the batched path (:func:`compute_chunk`); it changes no number."""


def child_seed(seed: int, index: int) -> np.random.SeedSequence:
    """Child ``index`` of ``SeedSequence(seed).spawn(n)`` for any n > index (identical state, spawn key (index,))."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(index),))


def compute_run(config, seed_sequence, index: int, cache=None, return_cache: bool = False):
    """Run ``index`` of a study: ``tracking.studies.run.run_study(config, seed_sequence, cache)`` → :class:`RunRecord`.

    This is the task a Dask worker executes. ``cache`` None: a fresh :class:`~tracking.studies.variances.VarianceCache`.
    With ``return_cache`` the (filled) cache is returned too: ``(record, cache)``. ``run_study`` is looked up on
    its module at call time (tests replace it).
    """
    cache = study.VarianceCache() if cache is None else cache
    misses = cache.misses
    result = study.run_study(config, seed_sequence, cache=cache)
    record = RunRecord.from_result(index, result, variance_computations=cache.misses - misses)
    return (record, cache) if return_cache else record


def compute_chunk(config, seeds, indices, cache=None, path: str = "batched", return_cache: bool = False):
    """Runs ``indices`` of a study (their seeds ``seeds``) → their :class:`RunRecord`, in order.

    ``path="batched"``: the runs are filtered together (:func:`tracking.studies.batch.run_studies_counted`; a
    study without a batched form — a user's filter, the robot, loose coupling — runs per run there);
    ``"filterpy"``: :func:`compute_run` per run. A run's record does not depend on the chunk it is computed in
    (each run is prepared from its own seed and its filter algebra is per run on the stack). ``cache`` None: a
    fresh :class:`~tracking.studies.variances.VarianceCache`; with ``return_cache``: ``(records, cache)``.
    """
    if path not in FILTER_PATHS:
        raise TrackingError(f"filter path must be one of {', '.join(FILTER_PATHS)}, got {path!r}")
    seeds, indices = list(seeds), [int(i) for i in indices]
    if len(seeds) != len(indices):
        raise TrackingError(f"seeds and indices must have the same length, got {len(seeds)} and {len(indices)}")
    cache = study.VarianceCache() if cache is None else cache
    if path == "filterpy":
        records = [compute_run(config, s, i, cache) for s, i in zip(seeds, indices)]
    else:
        records = [RunRecord.from_result(i, result, variance_computations=misses)
                   for i, (result, misses) in zip(indices, run_studies_counted(config, seeds, cache))]
    return (records, cache) if return_cache else records


def compute_chunk_worker_memo(config, seeds, indices, path: str = "batched") -> list[RunRecord]:
    """:func:`compute_chunk` with the worker process's own memo (``tracking.studies.run.DEFAULT_CACHE``)."""
    return compute_chunk(config, seeds, indices, study.DEFAULT_CACHE, path)


def compute_run_worker_memo(config, seed_sequence, index: int) -> RunRecord:
    """A Dask task that uses the worker process's own memo (``tracking.studies.run.DEFAULT_CACHE``)."""
    return compute_run(config, seed_sequence, index, study.DEFAULT_CACHE)


def preload() -> None:
    """Import the study pipeline in a worker process (run on every worker before the first task): importing this
    module does it."""
