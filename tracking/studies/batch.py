"""Several runs of one study at once: :func:`run_studies_batched` (config, seeds) → one :class:`RunResult` per
seed, each equal to ``run_study(config, seed)`` (to rounding, 1e-9 relative; ``tests/tracking/test_batched.py``).

The pipeline is the platform's (:mod:`tracking.studies.platforms`): each run is prepared on its own (truth,
variances, measurement, faults, prior; everything random from its own seed) on the study's seed-independent set-up
(prepared once per call or passed in as ``shared``), the filters of all runs advance together through the one loop,
and each run's consistency and bounds are computed on its own. So a run's numbers do not depend on which other
runs share its batch. For the vehicles the bounds (snapshot CRLB, J_z, PCRLB) depend only on the truth, R and the
masks (:func:`tracking.studies.vehicle_bounds.bounds_key`): runs of a chunk with the same key (a scenario-truth study
without injected dropouts) share one computation, and the PCRLB recursions of the distinct ones run together
(:func:`tracking.metrics.pcrlb.pcrlb_batched`, equal to the per-run recursion to rounding).

Every filter and method goes through the one loop: a registered per-run filter is wrapped as a stack
(:class:`tracking.filters.per_run.PerRunStack`), AoA1's delayed-state filter with its correlated R runs on stacks
like every other method, and the robot's fixed point over R at the predicted state
(:mod:`tracking.studies.robot_filter`) runs its passes on the runs not yet converged together. Loose coupling
computes each run's per-step position fixes, then filters them through the one loop like any other measurement
(:mod:`tracking.filters.loose`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from tracking.methods.registry import METHODS
from tracking.methods.spec import MethodSpec
from tracking.studies.config import StudyConfig
from tracking.studies.platforms import platform_of
from tracking.studies.results import RunResult
from tracking.studies.study_setup import StudyShared
from tracking.studies.variances import VarianceCache


def run_studies_batched(config: StudyConfig, seed_sequences: Sequence, cache: VarianceCache | None = None,
                        registry: Mapping[str, MethodSpec] = METHODS,
                        shared: StudyShared | None = None) -> list[RunResult]:
    """The runs of ``config`` for ``seed_sequences`` (ints or ``numpy.random.SeedSequence``), filtered together.

    Returns
    -------
    list of RunResult
        In the order of ``seed_sequences``; each equals ``run_study(config, seed, cache)`` except for the wall
        times (a run's ``filter_wall_time`` is the batch's filter time over the number of runs).

    ``shared``: the study's seed-independent work (:func:`tracking.studies.study_setup.prepare_study`); None: the
    platform's set-up is prepared here once for all ``seed_sequences``. The numbers are the same either way.
    """
    return [result for result, _ in run_studies_counted(config, seed_sequences, cache, registry, shared)]


def run_studies_counted(config: StudyConfig, seed_sequences: Sequence, cache: VarianceCache | None = None,
                        registry: Mapping[str, MethodSpec] = METHODS,
                        shared: StudyShared | None = None) -> list[tuple[RunResult, int]]:
    """:func:`run_studies_batched` with, per run, the variance computations (cache misses) of its preparation
    (those of a set-up prepared here count on the first run)."""
    seeds = list(seed_sequences)
    if not seeds:
        return []
    if shared is not None:
        shared.check(config)
    cache = VarianceCache() if cache is None else cache
    platform = platform_of(config, registry)
    before = cache.misses
    setup = platform.setup(config, cache, registry) if shared is None else shared.setup
    pending = cache.misses - before
    preps, misses = [], []
    for s in seeds:
        before = cache.misses
        preps.append(platform.prepare(config, s, cache, registry, setup))
        misses.append(cache.misses - before + pending)
        pending = 0
    return list(zip(platform.complete(preps), misses))
