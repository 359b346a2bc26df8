"""Trackers (filterpy EKF/UKF), fusion, consistency (NEES/NIS/PCRLB), studies, rerun logging, figures and CLI.

``tracking`` composes ``scenarios`` (ground truth) and ``measurement`` (physics, procedures, bounds). Its public API
is importable from the package root; the names are resolved on first use (PEP 562), so ``import tracking`` and the
command line's start-up stay cheap::

    from tracking import (StudyConfig, run_study, RunResult, MethodSpec, register_method, get_method, method_names,
                          register_filter, get_filter, filter_names)

Packages by role (arrows one way, see ``docs/ARCHITECTURE.md``): ``models`` (state-space models), ``methods``
(observation models, procedures and the method registry), ``filters`` (the filter protocol, registry and filterpy
adapters), ``metrics`` (NEES/NIS, PCRLB), ``studies`` (runs, Monte Carlo, bound sweeps), ``views`` (rerun, figures),
``cli``; ``testing`` holds :func:`~tracking.testing.assert_consistent` and the pytest plugin.
"""

import importlib

__version__ = "0.2.0"

PUBLIC_API = {
    "StudyConfig": "tracking.studies.config",
    "RunResult": "tracking.studies.results",
    "run_study": "tracking.studies.tracked_run",
    "VarianceCache": "tracking.studies.variances",
    "MonteCarloResult": "tracking.studies.results",
    "run_monte_carlo": "tracking.studies.montecarlo.runner",
    "MethodSpec": "tracking.methods.spec",
    "register_method": "tracking.methods.registry",
    "unregister_method": "tracking.methods.registry",
    "get_method": "tracking.methods.registry",
    "method_names": "tracking.methods.registry",
    "register_filter": "tracking.filters.registry",
    "unregister_filter": "tracking.filters.registry",
    "get_filter": "tracking.filters.registry",
    "filter_names": "tracking.filters.registry",
    "FilterConfig": "tracking.filters.protocol",
    "assert_consistent": "tracking.testing",
    "read_measurements": "tracking.studies.measurement_table",
    "write_measurements": "tracking.studies.measurement_table",
    "MeasurementTable": "tracking.studies.measurement_table",
    "track": "tracking.studies.track",
}
"""Public name → the module that defines it."""

__all__ = sorted(PUBLIC_API)


def __getattr__(name: str):
    module = PUBLIC_API.get(name)
    if module is None:
        raise AttributeError(f"module 'tracking' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(list(globals()) + list(PUBLIC_API))
