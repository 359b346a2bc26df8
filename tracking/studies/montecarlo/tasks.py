"""The functions a Monte Carlo study runs, in this process or on a Dask worker: one run → its record.

Run i's seed is child i of ``numpy.random.SeedSequence(seed).spawn(runs)``; :func:`child_seed` builds that child
alone (same entropy, spawn key (i,)), so a study never holds a list of ``runs`` seed sequences.
"""

from __future__ import annotations

import numpy as np

import scenarios  # noqa: F401  (imported with the pipeline on every worker: see preload)
from tracking.studies import run as study
from tracking.studies.montecarlo.records import RunRecord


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


def compute_run_worker_memo(config, seed_sequence, index: int) -> RunRecord:
    """A Dask task that uses the worker process's own memo (``tracking.studies.run.DEFAULT_CACHE``)."""
    return compute_run(config, seed_sequence, index, study.DEFAULT_CACHE)


def preload() -> None:
    """Import the study pipeline in a worker process (run on every worker before the first task): importing this
    module does it."""
