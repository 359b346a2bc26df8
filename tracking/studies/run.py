"""One tracked run of any registered method: :func:`run_study` (config, seed) → :class:`RunResult`.

The platform of the configured method (:attr:`tracking.methods.spec.MethodSpec.platform`) chooses the pipeline's
stages: the vehicles' relative pose (:mod:`tracking.studies.vehicle_run`) or the robot's receiver
(:mod:`tracking.studies.robot_run`); both use the same models, registered filters, metrics and result type. A run is
a plain function of (config, seed), so a Monte Carlo runner maps it over ``SeedSequence.spawn`` children, serially or
on Dask: everything random comes from the seed, and a run's numbers do not depend on which process computes it.
"""

from __future__ import annotations

from collections.abc import Mapping

from tracking.methods.registry import METHODS, method_specs
from tracking.methods.spec import MethodSpec
from tracking.studies.config import StudyConfig
from tracking.studies.filter_check import check_study_filter
from tracking.studies.results import RunResult
from tracking.studies.robot_run import run_robot_study
from tracking.studies.study_setup import StudyShared, prepare_study
from tracking.studies.variances import DEFAULT_CACHE, VarianceCache
from tracking.studies.vehicle_run import run_vehicle_study

PLATFORM_RUNS = {"vehicle": run_vehicle_study, "robot": run_robot_study}
"""Platform → its run function (same signature as :func:`run_study`)."""

__all__ = ["DEFAULT_CACHE", "RunResult", "StudyConfig", "StudyShared", "VarianceCache", "prepare_study", "run_study"]


def run_study(config: StudyConfig, seed=None, cache: VarianceCache | None = None,
              registry: Mapping[str, MethodSpec] = METHODS, shared: StudyShared | None = None) -> RunResult:
    """One tracked run of ``config`` with ``seed`` (``config.seed`` if None).

    Parameters
    ----------
    config : StudyConfig
    seed : int or numpy.random.SeedSequence, optional
    cache : VarianceCache, optional
        Variance memo (default: the per-process :data:`DEFAULT_CACHE`).
    registry : mapping
        Method registry (default: :data:`tracking.methods.registry.METHODS`).
    shared : StudyShared, optional
        The seed-independent work of ``config`` (:func:`tracking.studies.study_setup.prepare_study`), done once for all
        runs of a study; None: the run does it itself. Same numbers either way.
    """
    platform = method_specs(config.method, registry)[0].platform
    check_study_filter(config)          # a filter outside the protocol is refused before the run, in one line
    if shared is None or shared.setup is None:
        if shared is not None:
            shared.check(config)
        return PLATFORM_RUNS[platform](config, seed, cache, registry)
    shared.check(config)
    return PLATFORM_RUNS[platform](config, seed, cache, registry, shared=shared.setup)
