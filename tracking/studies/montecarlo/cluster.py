"""Dask clusters of a Monte Carlo study: a local cluster of single-threaded worker processes bound to loopback, or
a client of an existing scheduler; both closed quickly and quietly, whether the study ends or fails.

Network exposure of the local cluster: the scheduler, the workers, their nannies and the scheduler's HTTP endpoint
(health / metrics routes; distributed always starts one) all listen on 127.0.0.1, on free ports. The dashboard
(bokeh) is off unless ``dashboard`` gives an address (``"127.0.0.1:8787"``; an address without a host, ``":8787"``,
listens on every interface: only if you ask for it).

Start-up cost of the local cluster: where the platform has it, the workers are started by a *fork server*
(``distributed.worker.multiprocessing-method = "forkserver"``, for this cluster only) that has imported distributed
and the study pipeline (:data:`WORKER_PRELOAD`) once: each worker is a fork of that single-threaded process, so no
worker imports anything again, and the fork server is reused by later clusters of the same process. The default,
spawned workers, starts a new interpreter per worker that imports everything itself. Measured here (2 cores under a
load average of 9-12 from other jobs, a local cluster of 2 workers started, the pipeline imported on both, closed;
``python`` timing of ``distributed.LocalCluster`` with either method): start 8.3 / 9.3 s with the fork server
against 19.1 / 16.9 s spawned, close 0.1 / 0.2 s against 3.5 / 2.3 s.
"""

from __future__ import annotations

import contextlib
import importlib.util
import inspect
import logging
import multiprocessing

from tracking.errors import TrackingError

LOOPBACK = "127.0.0.1"
"""Host every socket of the local cluster listens on."""

WORKER_PRELOAD = ("distributed", "tracking.studies.montecarlo.tasks")
"""Modules the fork server of the local cluster imports before it forks the workers (module docstring)."""

CLOSE_TIMEOUT = 2.0
"""Seconds given to a client to close (a scheduler that does not answer is not waited for longer)."""


def _distributed():
    try:
        import distributed
    except ImportError:
        raise TrackingError("workers / scheduler need dask[distributed] (pip install 'vlp-track[dask]')") from None
    return distributed


def check_dashboard(dashboard) -> None:
    """Refuse a dashboard address that is not a string, or a dashboard without bokeh installed."""
    if dashboard is None:
        return
    if not isinstance(dashboard, str) or not dashboard.strip():
        raise TrackingError(f"dashboard must be an address such as '127.0.0.1:8787', got {dashboard!r}")
    if importlib.util.find_spec("bokeh") is None:
        raise TrackingError(f"dashboard {dashboard!r} needs bokeh (pip install bokeh)")


def _connect(Client, scheduler: str, timeout: float):
    """A client of ``scheduler``; on failure the half-built client is closed here (no ``Client.__del__`` noise,
    no wait at exit) and a TrackingError names the scheduler."""
    client = Client.__new__(Client)
    try:
        client.__init__(scheduler, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        _close_quietly(client)
        raise TrackingError(f"scheduler {scheduler!r}: cannot connect ({type(exc).__name__}: {exc})") from None
    except BaseException:
        _close_quietly(client)
        raise
    return client


def _close_quietly(client) -> None:
    with contextlib.suppress(Exception):
        client.close(timeout=CLOSE_TIMEOUT)


def _scheduler_workers(client) -> int:
    info = client.scheduler_info
    try:
        accepts = "n_workers" in inspect.signature(info).parameters
    except (TypeError, ValueError):
        accepts = False
    return len((info(n_workers=-1) if accepts else info()).get("workers", {}))


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None, timeout: float, dashboard: str | None = None):
    """``(client, description, processes)`` of an existing scheduler or of a new local cluster (module docstring)."""
    distributed = _distributed()
    if scheduler is not None:
        client = _connect(distributed.Client, scheduler, timeout)
        try:
            yield client, f"dask scheduler {scheduler}", max(_scheduler_workers(client), 1)
        finally:
            _close_quietly(client)
        return
    check_dashboard(dashboard)
    import dask
    from distributed.utils import get_mp_context

    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    with dask.config.set({"distributed.worker.multiprocessing-method": method}):
        if method == "forkserver":
            # distributed sets its own fork-server preload on its first call; ours replaces it (a superset)
            get_mp_context().set_forkserver_preload(list(WORKER_PRELOAD))
        cluster = distributed.LocalCluster(
            n_workers=int(workers), threads_per_worker=1, processes=True, host=LOOPBACK,
            dashboard_address=None, worker_dashboard_address=None,
            scheduler_kwargs={"dashboard_address": dashboard or f"{LOOPBACK}:0", "dashboard": dashboard is not None},
            silence_logs=logging.ERROR)
    try:
        client = distributed.Client(cluster, set_as_default=False)
        try:
            yield client, f"local dask cluster ({int(workers)} worker processes)", int(workers)
        finally:
            _close_quietly(client)
    finally:
        cluster.close()
