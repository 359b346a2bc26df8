"""The functions a Monte Carlo study runs, in this process or on a Dask worker: a chunk of runs → their records.

Run i's seed is child i of ``numpy.random.SeedSequence(seed).spawn(runs)``; :func:`child_seed` builds that child
alone (same entropy, spawn key (i,)), so a study never holds a list of ``runs`` seed sequences.

:func:`compute_chunk` is the one function that computes runs: the serial runner calls it once per chunk of
``chunk_runs`` runs (each run saved as it finishes), the Dask runner submits it once per chunk of
:func:`chunk_size` runs with the study's shared work scattered once. The runs of a chunk are filtered together
(the one filter loop, numpy over the run axis, :mod:`tracking.studies.batch`); a run's record does not depend on
the chunk.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

import scenarios  # noqa: F401  (imported with the pipeline on every worker: see preload)
from tracking.errors import TrackingError
from tracking.studies import tracked_run as study
from tracking.studies.batch import run_studies_counted
from tracking.studies.montecarlo.records import RunRecord

MAX_CHUNK = 64
"""Most runs in one Dask task (a killed worker loses at most this many finished-but-unsaved runs; the filter loop's
per-step cost is shared by a chunk's runs, :data:`CHUNK_RUNS`)."""

CHUNKS_PER_WORKER = 4
"""Tasks per worker the chunk size aims at (a few per worker balance the last ones; fewer cost less overhead)."""

CHUNK_RUNS = 64
"""Runs per chunk of a serial study (:func:`compute_chunk`); it changes no number. The filter loop's per-step cost
(~0.3 ms of numpy calls per step, whatever the number of runs) is shared by a chunk's runs: 256 runs of the default
study took 11.6-12.1 s serial in chunks of 16, 7.5-8.0 s in chunks of 32, 5.8-6.6 s in chunks of 64 and 4.7-5.0 s
in chunks of 128 (this 2-core machine, idle, identical numbers). 64 keeps a chunk's working set near 80 MB for the
vehicle scenarios and 490 MB for the 20 s robot loop (peak 1.1 and 1.9 kB per run and step, measured with
tracemalloc; :data:`tracking.studies.montecarlo.resources.CHUNK_BYTES_PER_STEP`) and a kill loses at
most one chunk's runs, a few seconds of work."""


def child_seed(seed: int, index: int) -> np.random.SeedSequence:
    """Child ``index`` of ``SeedSequence(seed).spawn(n)`` for any n > index (identical state, spawn key (index,))."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(index),))


def chunk_size(runs: int, workers: int) -> int:
    """Runs per Dask task: ceil(runs / (CHUNKS_PER_WORKER · workers)), bounded to [1, MAX_CHUNK].

    About :data:`CHUNKS_PER_WORKER` tasks per worker: one task per run pays the scheduler's per-task cost (task
    messages, one record sent back per task) for every run, one task per worker leaves the others idle while the
    slowest finishes and keeps every record unsaved until its worker ends. Bounded by :data:`MAX_CHUNK` so that a
    killed worker loses at most that many runs' work (they are recomputed on resume).
    """
    runs, workers = int(runs), max(int(workers), 1)
    if runs < 1:
        return 1
    return max(1, min(MAX_CHUNK, math.ceil(runs / (CHUNKS_PER_WORKER * workers))))


def chunks(indices: Sequence[int], size: int) -> list[list[int]]:
    """``indices`` cut into consecutive pieces of ``size`` (the last may be shorter)."""
    indices = list(indices)
    return [indices[i:i + size] for i in range(0, len(indices), size)]


def compute_chunk(config, seeds, indices, cache=None, shared=None) -> list[RunRecord]:
    """Runs ``indices`` of a study with their ``seeds`` → their :class:`RunRecord`, in the order given.

    This is the task a Dask worker executes (and the serial runner, one chunk at a time).

    Parameters
    ----------
    config : StudyConfig
        The study's configuration (the same for every run).
    seeds : sequence of numpy.random.SeedSequence
        Each run's seed, ``seeds[j]`` for run ``indices[j]`` (:func:`child_seed`).
    indices : sequence of int
        The runs' indices in the study (same length as ``seeds``).
    cache : VarianceCache, optional
        Variance memo (default: a new one for this chunk; on Dask without a broadcast set-up, the study's
        memo scattered to each worker, :func:`tracking.studies.montecarlo.runner.run_monte_carlo`).
    shared : StudyShared, optional
        The study's seed-independent work (:func:`tracking.studies.study_setup.prepare_study`); None: prepared here
        once for the chunk (its variance computations are counted on the chunk's first record).

    Returns
    -------
    list of RunRecord
        ``record.index == indices[j]``; a run's record does not depend on the chunk it is computed in, nor on
        whether ``shared`` was given (each run is prepared from its own seed, and the runs are filtered together
        through the one loop, :func:`tracking.studies.batch.run_studies_counted`, whose algebra is per run on the
        stack).
    """
    seeds, indices = list(seeds), [int(i) for i in indices]
    if len(seeds) != len(indices):
        raise TrackingError(f"seeds and indices must have the same length, got {len(seeds)} and {len(indices)}")
    cache = study.VarianceCache() if cache is None else cache
    pending = 0
    if shared is None and indices:
        misses = cache.misses
        shared = study.prepare_study(config, cache)
        pending = cache.misses - misses
    counted = run_studies_counted(config, seeds, cache, shared=shared)
    counted = [(r, m + (pending if j == 0 else 0)) for j, (r, m) in enumerate(counted)]
    return [RunRecord.from_result(i, result, variance_computations=misses)
            for i, (result, misses) in zip(indices, counted)]


def compute_run(config, seed_sequence, index: int, cache=None, shared=None) -> RunRecord:
    """Run ``index`` of a study → its :class:`RunRecord` (:func:`compute_chunk` of one run). ``cache`` None: a
    fresh :class:`~tracking.studies.variances.VarianceCache`."""
    cache = study.VarianceCache() if cache is None else cache
    return compute_chunk(config, [seed_sequence], [index], cache, shared)[0]


def preload() -> None:
    """Import the study pipeline in a worker process (run on every worker before the first task): importing this
    module does it."""
