"""Running a Monte Carlo study (:func:`run_monte_carlo`): check the request, open the store, compute the missing runs
serially or on Dask, save each as it finishes, aggregate in index order.

Definitions: :mod:`tracking.studies.montecarlo`.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import math
import sys
import time

import numpy as np

from tracking.console import ConsoleStream, usable
from tracking.errors import ClusterError, TrackingError
from tracking.methods.registry import METHODS, check_scenario, fusion_members
from tracking.studies.config import StudyConfig
from tracking.studies.filter_check import check_study_filter
from tracking.studies.montecarlo.aggregate import CONFIDENCE, aggregate_runs
from tracking.studies.montecarlo.cluster import check_dashboard, dask_client
from tracking.studies.montecarlo.identity import config_hash, shares_variances
from tracking.studies.montecarlo.records import RunRecord
from tracking.studies.montecarlo.resources import check_study_size
from tracking.studies.montecarlo.store import VARIANCE_DIR, StudyStore
from tracking.studies.montecarlo.tasks import CHUNK_RUNS, child_seed, chunk_size, chunks, compute_chunk, preload
from tracking.studies.results import MonteCarloResult
from tracking.studies.study_setup import prepare_study
from tracking.studies.variances import VarianceCache

WAIT_POLL = 0.05
"""Seconds between looks at the finished chunks."""

WORKER_CHECK = 1.0
"""Seconds between asking the scheduler whether it still has a worker, while no chunk finishes. A worker that dies
is replaced by the scheduler itself (its tasks go to the other workers, up to
``distributed.scheduler.allowed-failures`` times, then ``KilledWorker``); a task that fails is not retried, its
error (a run's) is the same wherever it runs."""


def _is_cluster_failure(exc: BaseException) -> bool:
    """Whether a Dask study's exception says its cluster failed (not that a run failed): a cancelled future (the
    scheduler forgot the task), a worker killed too often, a closed comm, a timeout, no worker left."""
    from distributed.comm.core import CommClosedError
    from distributed.scheduler import KilledWorker
    return isinstance(exc, (ClusterError, KilledWorker, CommClosedError, TimeoutError, asyncio.TimeoutError,
                            concurrent.futures.CancelledError, asyncio.CancelledError))


def _progress_bar(progress: bool, total: int, initial: int, label: str):
    """tqdm on stderr; none where stderr cannot take it (``2>&-``: None; closed), and a stderr that fails later
    (full, broken pipe) ends the bar, not the study (:class:`tracking.console.ConsoleStream`)."""
    from tqdm import tqdm
    show = bool(progress) and usable(sys.stderr)
    stream = sys.stderr if isinstance(sys.stderr, ConsoleStream) or not show else ConsoleStream(sys.stderr)
    return tqdm(total=total, initial=initial, desc=label, unit="run", file=stream, disable=not show,
                dynamic_ncols=True, leave=True)


def _validate(config, runs, seed, workers, scheduler, confidence, timeout, dashboard) -> None:
    if not isinstance(config, StudyConfig):
        raise TrackingError(f"config must be a tracking.studies.config.StudyConfig, got {type(config).__name__}")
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
    if dashboard is not None and workers is None:
        raise TrackingError(f"dashboard {dashboard!r} is the dashboard of a local cluster: it needs workers")
    check_dashboard(dashboard)


def _precheck(config) -> None:
    """Refuse a vehicle method outside its assumptions before starting any worker (run_study would, later)."""
    if config.allow_invalid or not all(m in METHODS for m in fusion_members(config.method)):
        return
    ok, why = check_scenario(config.method, config.scenario)
    if not ok:
        raise TrackingError(f"method {config.method!r} is not valid in scenario {config.scenario!r}: {why} "
                            f"(allow_invalid=True studies the resulting bias)")


def run_monte_carlo(config, runs: int, seed: int = 0, workers: int | None = None, scheduler: str | None = None,
                    out_dir=None, progress: bool = True, cache=None, broadcast_variances: bool = True,
                    confidence: float = CONFIDENCE, timeout: float = 30.0, dashboard: str | None = None,
                    memory_limit: int | None = None, chunk_runs: int = CHUNK_RUNS,
                    out_name: str = "out_dir") -> MonteCarloResult:
    """M tracked runs of ``config`` and their consistency aggregates (module docstring).

    Parameters
    ----------
    config : tracking.studies.config.StudyConfig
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
        Save each finished run there and resume from it (module docstring). The directory is claimed (created
        and locked, :class:`~tracking.studies.montecarlo.store.StudyStore`) before any run is computed: a second
        study on it, in another process or thread, is refused at once.
    progress : bool
        tqdm progress bar (runs done, rate, ETA) on stderr.
    cache : tracking.studies.variances.VarianceCache, optional
        Variance memo of the study (default: a new one, owned by this study: serially it serves every chunk, on
        Dask the set-up prepared here).
    broadcast_variances : bool
        On Dask, prepare the study's shared work (:mod:`tracking.studies.study_setup`: variances, set-up, bounds) once
        here and scatter it to every worker (default); False: each chunk prepares its own through its worker's
        memo.
    confidence : float
        Two-sided confidence of the χ² intervals.
    timeout : float [s]
        Connection timeout to ``scheduler``.
    dashboard : str, optional
        Address of the local cluster's dashboard (``"127.0.0.1:8787"``; needs ``workers`` and bokeh). Default:
        none; every socket of the local cluster listens on loopback (:mod:`tracking.studies.montecarlo.cluster`).
    memory_limit : int [bytes], optional
        Refuse a study whose estimated memory exceeds this (default: half of this machine's memory,
        :mod:`tracking.studies.montecarlo.resources`).
    chunk_runs : int
        Runs per chunk of the serial runner (>= 1); it changes no number.
    out_name : str
        How messages about ``out_dir`` name it (the command line passes ``"--out"``).

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    TrackingError
        Bad arguments, a study too large for the memory limit, an ``out_dir`` holding a different study, in use
        by another study or not writable, an unreachable scheduler, a method outside its assumptions (unless
        ``config.allow_invalid``) or any error of ``run_study``.
    """
    t_call = time.perf_counter()
    _validate(config, runs, seed, workers, scheduler, confidence, timeout, dashboard)
    if isinstance(chunk_runs, bool) or not isinstance(chunk_runs, (int, np.integer)) or chunk_runs < 1:
        raise TrackingError(f"chunk_runs must be an integer >= 1, got {chunk_runs!r}")
    _precheck(config)
    check_study_filter(config)          # a filter outside the protocol is refused before any run, in one line
    runs, seed = int(runs), int(seed)
    check_study_size(config, runs, dask=workers is not None or scheduler is not None, limit=memory_limit,
                     chunk_runs=int(chunk_runs))
    digest = config_hash(config, seed)
    store = None if out_dir is None else StudyStore(out_dir, config, seed, runs, digest, out_name).open()
    try:
        records: dict[int, RunRecord] = {} if store is None else store.load()
        loaded = tuple(sorted(records))
        missing = [i for i in range(runs) if i not in records]
        shared = shares_variances(config)
        run_config = config
        if shared and store is not None and config.cache_dir is None and scheduler is None:
            # same machine: the disk cache lets a resumed study skip the variance draw as well
            run_config = config.with_(cache_dir=str(store.dir / VARIANCE_DIR))
        computed: list[int] = []
        variance_computations = 0
        t_first = t_last = None
        n_proc, scheduler_name = 1, "serial"
        label = f"mc {config.scenario}/{config.method}/{config.filter}"
        with _progress_bar(progress, runs, len(loaded), label) as bar:

            def finish(rec: RunRecord) -> None:
                nonlocal variance_computations, t_last
                if store is not None:
                    store.save(rec)
                records[rec.index] = rec
                computed.append(rec.index)
                variance_computations += rec.variance_computations
                t_last = time.perf_counter()
                bar.update(1)

            if missing and workers is None and scheduler is None:
                t_first = time.perf_counter()
                prepared = _compute_serial(run_config, seed, missing, VarianceCache() if cache is None else cache,
                                           finish, int(chunk_runs))
                variance_computations += prepared
            elif missing:
                with dask_client(workers, scheduler, timeout, dashboard) as (client, scheduler_name, n_proc):
                    try:
                        # import the pipeline on every worker at once (≈ 1.4 s each), not in the first task of each
                        client.run(preload)
                        t_first = time.perf_counter()
                        prepared = _compute_dask(client, run_config, seed, missing, broadcast_variances, n_proc,
                                                 cache, finish, timeout)
                    except (Exception, asyncio.CancelledError) as exc:
                        if not _is_cluster_failure(exc):
                            raise
                        raise _lost(exc, len(records), runs, store) from None
                    variance_computations += prepared
        if store is not None and not store.manifest_written:
            store.write_manifest()      # every run was loaded, the requested count changed
        notes = tuple(store.notes) if store is not None else ()
    finally:
        if store is not None:
            store.close()
    ordered = tuple(records[i] for i in range(runs))
    agg = aggregate_runs(ordered, confidence, config.filter_config().gate_probability)
    compute_wall = (t_last - t_first) if (computed and t_first is not None) else 0.0
    return MonteCarloResult(
        config=config, seed=seed, runs=runs, aggregates=agg, records=ordered, computed=tuple(sorted(computed)),
        loaded=loaded, scheduler=scheduler_name, workers=n_proc, wall_time=time.perf_counter() - t_call,
        compute_wall_time=compute_wall, variance_computations=variance_computations,
        out_dir=None if store is None else str(store.dir), config_hash=digest, notes=notes)


def _lost(exc: BaseException, saved: int, runs: int, store) -> ClusterError:
    """The one line of a study the cluster failed: what happened, what is saved and how to go on."""
    where = (f"{saved} of {runs} runs are saved in {store.dir}; the same command resumes from them"
             if store is not None else f"{saved} of {runs} runs were done (give out_dir / --out to keep them)")
    text = str(exc).strip().splitlines()
    return ClusterError(f"the Dask cluster failed during the study ({type(exc).__name__}"
                        f"{': ' + text[0][:200] if text else ''}); {where}")


def _compute_serial(run_config, seed: int, missing, memo, finish, chunk_runs: int = CHUNK_RUNS) -> int:
    """The missing runs in this process, in index order, through one variance memo and one shared set-up
    (:func:`tracking.studies.study_setup.prepare_study`), ``chunk_runs`` at a time, each run finished (saved) as soon
    as its chunk is computed. Returns the variance computations of the set-up."""
    shared = prepare_study(run_config, memo)
    for part in chunks(missing, chunk_runs):
        for rec in compute_chunk(run_config, [child_seed(seed, i) for i in part], part, memo, shared):
            finish(rec)
    return shared.variance_computations


def _compute_dask(client, run_config, seed: int, missing, broadcast: bool, n_workers: int, cache, finish,
                  timeout: float = 30.0) -> int:
    """The missing runs on ``client``'s workers in chunks of :func:`chunk_size` runs, each chunk's
    records finished (saved) as soon as it completes. With ``broadcast`` the study's shared work is prepared here
    once (through ``cache``, default a fresh memo) and scattered to every worker before the chunks are submitted;
    otherwise each chunk prepares its own through its worker's memo. A scheduler without a worker for ``timeout`` s
    ends the study (:func:`_completed`). Returns the variance computations done here.

    Without ``broadcast`` the chunks share a memo per worker: a new :class:`VarianceCache` of this study, scattered
    to every worker (each holds its own copy, which the chunks it runs fill and reuse), so a worker draws the
    shared variances once and nothing outlives the study."""
    shared_future, memo_future, here = None, None, 0
    if broadcast:
        shared = prepare_study(run_config, VarianceCache() if cache is None else cache)
        here = shared.variance_computations
        shared_future = client.scatter(shared, broadcast=True, hash=False)
    else:
        memo_future = client.scatter(VarianceCache(), broadcast=True, hash=False)
    size = chunk_size(len(missing), n_workers)
    futures = [client.submit(compute_chunk, run_config, [child_seed(seed, i) for i in part], part, memo_future,
                             shared_future, pure=False)
               for part in chunks(missing, size)]
    try:
        for fut in _completed(client, futures, timeout):
            for rec in fut.result():
                finish(rec)
    finally:
        with contextlib.suppress(Exception):
            client.cancel(futures)
    return here


def _completed(client, futures, timeout: float):
    """``futures`` as they complete; a ClusterError when the scheduler has had no worker for ``timeout`` s (its
    tasks would wait for good: the last worker was killed, and no nanny restarts it)."""
    from distributed import as_completed
    done = as_completed(futures, loop=client.loop)
    idle_since = None
    checked = time.monotonic()
    while True:
        batch = done.next_batch(block=False)
        if batch:
            idle_since = None
            yield from batch
            continue
        if done.is_empty():
            return
        now = time.monotonic()
        if now - checked >= WORKER_CHECK:
            checked = now
            if client.scheduler_info().get("workers"):
                idle_since = None
            else:
                idle_since = idle_since or now
                if now - idle_since > timeout:
                    raise ClusterError(f"the scheduler has had no worker for {timeout:g} s")
        time.sleep(WAIT_POLL)
