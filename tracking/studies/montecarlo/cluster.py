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

import asyncio
import contextlib
import importlib.util
import inspect
import logging
import multiprocessing
import os

from tracking.errors import ClusterError, TrackingError
from tracking.studies.montecarlo.dask_settings import check_dask_environment

LOOPBACK = "127.0.0.1"
"""Host every socket of the local cluster listens on."""

WORKER_PRELOAD = ("distributed", "tracking.studies.montecarlo.tasks")
"""Modules the fork server of the local cluster imports before it forks the workers (module docstring)."""

HANDSHAKE_MARGIN = 0.5
"""Seconds beyond the connect timeout given to the whole exchange with a scheduler (:func:`probe_scheduler`)."""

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


async def _handshake(scheduler: str, timeout: float) -> dict:
    """Open a comm to ``scheduler``, ask for its identity and read the answer, all within ``timeout`` s."""
    from distributed.comm import connect
    from distributed.security import Security

    async def identity():
        comm = await connect(scheduler, timeout=timeout, **Security().get_connection_args("client"))
        try:
            await comm.write({"op": "identity", "reply": True})
            return await comm.read()
        finally:
            comm.abort()
    # distributed's own connect gives up on a refused or unroutable address at ``timeout`` and says why; the
    # margin lets it, and bounds the rest
    return await asyncio.wait_for(identity(), timeout + HANDSHAKE_MARGIN)


def probe_scheduler(scheduler: str, timeout: float) -> dict:
    """The identity of the Dask scheduler at ``scheduler`` (its ``type`` is ``"Scheduler"``), or a TrackingError
    within ``timeout`` s.

    ``distributed.Client(address, timeout=...)`` bounds the TCP connection, not the conversation after it: a
    listener that accepts and never answers, or an HTTP server that answers something else, kept it waiting past
    300 s. Here the whole exchange — connect, the comm handshake, one identity request — has one deadline.
    """
    try:
        info = asyncio.run(_handshake(scheduler, timeout))
    except (asyncio.TimeoutError, TimeoutError):
        raise TrackingError(f"scheduler {scheduler!r}: cannot connect: no Dask handshake within the connect "
                            f"timeout of {timeout:g} s (is it a Dask scheduler?)") from None
    except (OSError, ValueError, EOFError) as exc:
        # an HTTP server closes the connection on the comm's first frame; a wrong scheme is a ValueError
        raise TrackingError(f"scheduler {scheduler!r}: cannot connect ({type(exc).__name__}: "
                            f"{_first_line(exc)})") from None
    if not isinstance(info, dict) or info.get("type") != "Scheduler":
        shown = repr(info)[:80]
        raise TrackingError(f"scheduler {scheduler!r} is not a Dask scheduler (it answered {shown})")
    return info


def _first_line(exc) -> str:
    text = str(exc).strip().splitlines()
    return (text[0] if text else type(exc).__name__)[:300]


def dask_settings_error(exc: BaseException) -> TrackingError | None:
    """A TrackingError naming the ``DASK_*`` environment setting behind ``exc`` (dask reads them at import and
    fails later, deep inside, with a ``KeyError`` or a ``RuntimeError``), or None when no such setting is set.

    The setting named is the one whose value the error chain quotes; otherwise every ``DASK_*`` setting is listed."""
    settings = {k: v for k, v in os.environ.items() if k.startswith("DASK_")}
    if not settings:
        return None
    chain, e = [], exc
    while e is not None and len(chain) < 20:
        chain.append(e)
        e = e.__cause__ or e.__context__
    text = " ".join(str(c) for c in chain)
    named = [k for k, v in settings.items() if v and v in text]
    culprits = named or sorted(settings)
    root = chain[-1]
    return TrackingError(f"the Dask setting {' / '.join(f'{k}={settings[k]!r}' for k in culprits)} from the "
                         f"environment is not usable ({type(root).__name__}: {_first_line(root)})")


def _connect(Client, scheduler: str, timeout: float):
    """A client of ``scheduler`` (checked first by :func:`probe_scheduler`); on failure the half-built client is
    closed here (no ``Client.__del__`` noise, no wait at exit) and a TrackingError names the scheduler."""
    probe_scheduler(scheduler, timeout)
    client = Client.__new__(Client)
    try:
        client.__init__(scheduler, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        _close_quietly(client)
        raise TrackingError(f"scheduler {scheduler!r}: cannot connect ({type(exc).__name__}: "
                            f"{_first_line(exc)})") from None
    except BaseException:
        _close_quietly(client)
        raise
    return client


def _wait_for_workers(client, scheduler: str, timeout: float) -> int:
    """The scheduler's worker count once it has one, waiting at most ``timeout`` s; a TrackingError if none
    comes (a study would wait for good)."""
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (TimeoutError, OSError):
        raise TrackingError(f"scheduler {scheduler!r} has no workers (waited the connect timeout of {timeout:g} "
                            "s); start some with: dask worker " + scheduler) from None
    return _scheduler_workers(client)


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


def _setup_error(exc: BaseException, what: str) -> Exception:
    """What a failure to set up the cluster is reported as: the ``DASK_*`` setting behind it (bad input), a
    TrackingError for a ValueError (an address, a dashboard), else a ClusterError; each one line."""
    named = dask_settings_error(exc)
    if named is not None:
        return named
    if isinstance(exc, ValueError):
        return TrackingError(f"{what}: {_first_line(exc)}")
    return ClusterError(f"{what} ({type(exc).__name__}: {_first_line(exc)})")


@contextlib.contextmanager
def quiet_distributed_logs(level: int = logging.ERROR):
    """distributed's loggers (``distributed``, ``distributed.client``, ... with their own stderr handlers) raised to
    at least ``level`` while a study uses the cluster, restored after. distributed logs its recoveries as warnings
    (``Couldn't gather 1 keys, rescheduling`` when a worker dies during a gather), which would precede the one line
    a failed study is reported in; a failure that stops the study is reported by the study itself."""
    loggers = [logging.getLogger(name) for name in list(logging.root.manager.loggerDict)
               if name == "distributed" or name.startswith("distributed.")]
    saved = [(lg, lg.level) for lg in loggers]
    for lg in loggers:
        if lg.getEffectiveLevel() < level:
            lg.setLevel(level)
    try:
        yield
    finally:
        for lg, old in saved:
            lg.setLevel(old)


SETUP_ERRORS = (KeyError, ValueError, TypeError, RuntimeError, AttributeError)
"""What distributed raises for a malformed setting (dask.utils.parse_timedelta's KeyError, "Nanny failed to
start"'s RuntimeError, ...)."""


@contextlib.contextmanager
def dask_client(workers: int | None, scheduler: str | None, timeout: float, dashboard: str | None = None):
    """``(client, description, processes)`` of an existing scheduler or of a new local cluster (module docstring).

    An existing scheduler must complete a Dask handshake within ``timeout`` s (:func:`probe_scheduler`) and have
    a worker within another ``timeout`` s; a malformed ``DASK_*`` setting is one TrackingError naming it, before any
    cluster starts where its schema rejects it (:mod:`tracking.studies.montecarlo.dask_settings`)."""
    try:
        distributed = _distributed()
    except SETUP_ERRORS as exc:
        raise _setup_error(exc, "dask[distributed] cannot be imported") from None
    check_dask_environment()             # a malformed worker setting: refused now, not after the workers time out
    with quiet_distributed_logs():
        yield from _client(distributed, workers, scheduler, timeout, dashboard)


def _client(distributed, workers, scheduler, timeout, dashboard):
    """The body of :func:`dask_client` (a generator yielding its one value)."""
    if scheduler is not None:
        try:
            client = _connect(distributed.Client, scheduler, timeout)
        except TrackingError:
            raise
        except SETUP_ERRORS as exc:
            raise _setup_error(exc, f"scheduler {scheduler!r}: cannot connect") from None
        try:
            n = _wait_for_workers(client, scheduler, timeout)
        except BaseException:
            _close_quietly(client)
            raise
        try:
            yield client, f"dask scheduler {scheduler}", max(n, 1)
        finally:
            _close_quietly(client)
        return
    check_dashboard(dashboard)
    import dask
    from distributed.utils import get_mp_context

    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    try:
        with dask.config.set({"distributed.worker.multiprocessing-method": method}):
            if method == "forkserver":
                # distributed sets its own fork-server preload on its first call; ours replaces it (a superset)
                get_mp_context().set_forkserver_preload(list(WORKER_PRELOAD))
            cluster = distributed.LocalCluster(
                n_workers=int(workers), threads_per_worker=1, processes=True, host=LOOPBACK,
                dashboard_address=None, worker_dashboard_address=None,
                scheduler_kwargs={"dashboard_address": dashboard or f"{LOOPBACK}:0",
                                  "dashboard": dashboard is not None},
                silence_logs=logging.ERROR)
    except SETUP_ERRORS as exc:
        raise _setup_error(exc, "the local Dask cluster did not start") from None
    try:
        try:
            client = distributed.Client(cluster, set_as_default=False)
        except SETUP_ERRORS as exc:
            raise _setup_error(exc, "the local Dask cluster did not start") from None
        try:
            yield client, f"local dask cluster ({int(workers)} worker processes)", int(workers)
        finally:
            _close_quietly(client)
    finally:
        cluster.close()
