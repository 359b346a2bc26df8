"""One tracked run of any registered method: :func:`run_study` (config, seed) → :class:`RunResult`.

The platform of the configured method (:attr:`tracking.methods.spec.MethodSpec.platform`) supplies the parts of the
one pipeline that differ (:mod:`tracking.studies.platforms`): the vehicles' relative pose
(:mod:`tracking.studies.vehicle_run`) or the robot's receiver (:mod:`tracking.studies.robot_run`). Both prepare the
one prepared-run type (:class:`tracking.studies.prepared.PreparedRun`, with a small platform part) and end in the one
finish (:func:`tracking.studies.finish.finish_run`); both use the same models, registered filters, metrics and
result type. A run is a plain function of (config, seed), so a Monte Carlo runner maps it over
``SeedSequence.spawn`` children, serially or on Dask: everything random comes from the seed, and a run's numbers do
not depend on which process computes it.
"""

from __future__ import annotations

from collections.abc import Mapping

from tracking.errors import TrackingError
from tracking.methods.registry import METHODS
from tracking.methods.spec import MethodSpec
from tracking.studies.config import StudyConfig
from tracking.studies.filter_check import check_study_filter
from tracking.studies.platforms import platform_of
from tracking.studies.results import RunResult
from tracking.studies.study_setup import StudyShared, prepare_study
from tracking.studies.variances import VarianceCache

__all__ = ["RunResult", "StudyConfig", "StudyShared", "VarianceCache", "prepare_study", "run_study"]


def run_study(config: StudyConfig, seed=None, cache: VarianceCache | None = None,
              registry: Mapping[str, MethodSpec] = METHODS, shared: StudyShared | None = None) -> RunResult:
    """One tracked run of ``config`` with ``seed`` (``config.seed`` if None).

    Parameters
    ----------
    config : StudyConfig
    seed : int or numpy.random.SeedSequence, optional
    cache : VarianceCache, optional
        Variance memo (default: a new one for this call; pass one :class:`VarianceCache` to several calls, or
        ``shared``, so that they draw the σ_w² of a geometry once).
    registry : mapping
        Method registry (default: :data:`tracking.methods.registry.METHODS`).
    shared : StudyShared, optional
        The seed-independent work of ``config`` (:func:`tracking.studies.study_setup.prepare_study`), done once for all
        runs of a study; None: the run does it itself. Same numbers either way.

    Raises
    ------
    TrackingError
        ``config`` is not a :class:`StudyConfig` (a dict or another object: build one, ``StudyConfig(**d)``, so
        that every field is checked), or any error of the run.
    """
    if not isinstance(config, StudyConfig):
        raise TrackingError(f"config must be a tracking.StudyConfig (e.g. StudyConfig(**settings)), got "
                            f"{type(config).__name__} {config!r:.80}")
    platform = platform_of(config, registry)
    check_study_filter(config)          # a filter outside the protocol is refused before the run, in one line
    if shared is not None:
        shared.check(config)
    cache = VarianceCache() if cache is None else cache
    setup = None if shared is None else shared.setup
    prep = platform.prepare(config, seed, cache, registry, setup)
    return platform.complete([prep], single=True)[0]
