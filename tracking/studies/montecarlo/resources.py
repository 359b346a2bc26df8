"""The memory a Monte Carlo study needs, estimated before anything is allocated, and the limit it must fit.

A study keeps every run's record (:class:`~tracking.studies.montecarlo.records.RunRecord`, about 17 per-step
float arrays) in memory until it aggregates them, and the aggregation stacks a few (runs × steps) arrays at once.
So the need grows as runs × steps:

    need = runs × (steps × (RECORD_ARRAYS × 8 + 1) + steps × AGGREGATE_COPIES × 8 + PER_RUN_OVERHEAD [+ DASK_PER_RUN])
           + min(runs, chunk) × steps × CHUNK_BYTES_PER_STEP

(the last term: the runs of the chunk being filtered, whole results until their records are made; chunk = the
serial study's ``chunk_runs``, :data:`CHUNK_RUNS` by default, or :data:`MAX_CHUNK` on Dask)

with steps the upper bound of the scenario window at its rate. The rule for the limit: **half of this machine's
memory** (:data:`MEMORY_FRACTION`), where the machine's memory is the physical memory, or the container's cgroup
limit if that is lower. A request above the limit is refused, naming the option and the limit, before a single run
is computed (``vlp-track mc --runs 1000000000000`` is one line, not a silent hang).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

import scenarios
from tracking.errors import TrackingError
from tracking.studies.montecarlo.records import RECORD_COLUMNS
from tracking.studies.montecarlo.tasks import CHUNK_RUNS, MAX_CHUNK

MEMORY_FRACTION = 0.5
"""Fraction of the machine's memory (:func:`machine_memory`) a study may plan to use."""

RECORD_ARRAYS = RECORD_COLUMNS
"""Per-step arrays of a record, counted as float64 (an upper bound: ``valid`` is bool, optional ones may be absent)."""

AGGREGATE_COPIES = 8
"""(runs × steps) float64 arrays alive at once while aggregating (stack, squares, ratios, masks)."""

PER_RUN_OVERHEAD = 4096
"""Bytes of Python objects per record (dataclass, array headers, notes, dict entry)."""

CHUNK_BYTES_PER_STEP = 2048
"""Peak bytes per run and step of a chunk of runs filtered together (measured with tracemalloc on chunks of 16 and 64
runs: 1.1 kB for ``platoon``, 1.9 kB for ``robot-loop``), counted for one chunk: the serial ``chunk_runs``
(:data:`CHUNK_RUNS` by default), :data:`MAX_CHUNK` on Dask."""

DASK_PER_RUN = 16384
"""Extra bytes per run on Dask (a future and its task state in this process)."""

_CGROUP_LIMITS = (Path("/sys/fs/cgroup/memory.max"), Path("/sys/fs/cgroup/memory/memory.limit_in_bytes"))


def machine_memory() -> int:
    """Bytes of memory of this machine: physical memory, or the cgroup limit of this process if lower."""
    try:
        total = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):   # pragma: no cover - not POSIX
        total = 8 * 2**30
    for p in _CGROUP_LIMITS:
        try:
            text = p.read_text().strip()
        except OSError:
            continue
        if text.isdigit() and 0 < int(text) < total:
            total = int(text)
    return int(total)


def memory_limit() -> int:
    """The default limit of a study's estimated memory: :data:`MEMORY_FRACTION` of :func:`machine_memory`."""
    return int(MEMORY_FRACTION * machine_memory())


def window_steps(config) -> int:
    """Upper bound of the steps of one run of ``config`` (its scenario window at the scenario's rate;
    ``start="valid"`` is bounded by a start at 0)."""
    t = np.asarray(scenarios.get(config.scenario, **dict(config.scenario_overrides)).t)
    start = 0.0 if config.start == "valid" else float(config.start)
    inside = t >= start - 1e-9
    if config.duration is not None:
        inside &= t < start + config.duration - 1e-9
    return max(int(np.count_nonzero(inside)), 1)


def study_bytes(steps: int, runs: int, dask: bool = False, chunk_runs: int = CHUNK_RUNS) -> int:
    """Estimated peak memory [bytes] of a study of ``runs`` runs of ``steps`` steps (module docstring); a serial study
    filters ``chunk_runs`` runs at a time."""
    return int(runs) * record_bytes(steps, dask) + chunk_bytes(steps, runs, dask, chunk_runs)


def record_bytes(steps: int, dask: bool = False) -> int:
    """Bytes one more run adds to a study of ``steps`` steps: its record and its share of the aggregation."""
    return steps * (RECORD_ARRAYS * 8 + 1) + steps * AGGREGATE_COPIES * 8 + PER_RUN_OVERHEAD + \
        (DASK_PER_RUN if dask else 0)


def chunk_bytes(steps: int, runs: int, dask: bool = False, chunk_runs: int = CHUNK_RUNS) -> int:
    """Bytes of the chunk being filtered: min(runs, chunk) runs of ``steps`` steps at :data:`CHUNK_BYTES_PER_STEP`,
    the chunk being ``chunk_runs`` serial and :data:`MAX_CHUNK` on Dask."""
    return min(int(runs), MAX_CHUNK if dask else int(chunk_runs)) * steps * CHUNK_BYTES_PER_STEP


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_study_size(config, runs: int, dask: bool = False, limit: int | None = None, option: str = "runs",
                     chunk_runs: int = CHUNK_RUNS) -> int:
    """Refuse a study whose estimated memory exceeds ``limit`` (default :func:`memory_limit`); returns the estimate.

    Raises
    ------
    TrackingError
        Naming ``option``, the estimate, the limit and the largest number of runs that fits.
    """
    limit = memory_limit() if limit is None else int(limit)
    steps = window_steps(config)
    need = study_bytes(steps, runs, dask, chunk_runs)
    if need > limit:
        per_run = record_bytes(steps, dask)
        fits = max((limit - chunk_bytes(steps, runs, dask, chunk_runs)) // per_run, 0)
        rule = "" if limit != memory_limit() else \
            f" (half of this machine's {_gib(machine_memory())} memory)"
        raise TrackingError(f"{option} {runs}: the study needs about {_gib(need)} of memory ({per_run} bytes per "
                            f"run of {steps} steps), above the limit of {_gib(limit)}{rule}; at most {fits} runs fit — "
                            f"use fewer runs or a shorter window (duration)")
    return need


