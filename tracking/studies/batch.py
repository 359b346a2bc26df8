"""Several runs of one study at once: :func:`run_studies_batched` (config, seeds) → one :class:`RunResult` per
seed, each equal to ``run_study(config, seed)`` (to rounding, 1e-9 relative; ``tests/tracking/test_batched.py``).

Each run is prepared on its own (truth, variances, measurement, faults, prior: :func:`tracking.studies.
vehicle_run.prepare_vehicle_run`, everything random from its own seed) on the study's seed-independent set-up
(:func:`tracking.studies.vehicle_setup.prepare_vehicle`, prepared once per call or passed in as ``shared``), the
filters of all runs advance together through the one loop (:func:`tracking.studies.vehicle_run.filter_prepared`),
and each run's consistency and bounds are computed on its own (:func:`~tracking.studies.vehicle_run.
finish_vehicle_run`). So a run's numbers do not depend on which other runs share its batch. The bounds
(snapshot CRLB, J_z, PCRLB) depend only on the truth, R and the masks (:func:`~tracking.studies.vehicle_run.
bounds_key`): runs of a chunk with the same key (a scenario-truth study without injected dropouts) share one
computation, and the PCRLB recursions of the distinct ones run together (:func:`tracking.metrics.pcrlb.
pcrlb_batched`, equal to the per-run recursion to rounding).

Every filter and method goes through the one loop: a registered per-run filter is wrapped as a stack
(:class:`tracking.filters.per_run.PerRunStack`), AoA1's delayed-state filter with its correlated R runs on stacks
like every other method, and the robot's fixed point over R at the predicted state
(:mod:`tracking.studies.robot_filter`) runs its passes on the runs not yet converged together. Loose coupling
computes its per-step fixes run by run (:mod:`tracking.filters.loose`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from tracking.methods.registry import METHODS, method_specs
from tracking.methods.spec import MethodSpec
from tracking.metrics.pcrlb import pcrlb_batched
from tracking.studies.config import StudyConfig
from tracking.studies.results import RunResult
from tracking.studies.robot_filter import filter_with_predicted_noise_batched
from tracking.studies.robot_run import finish_robot_run, prepare_robot_run
from tracking.studies.seeds import filter_seed
from tracking.studies.study_setup import StudyShared
from tracking.studies.variances import DEFAULT_CACHE, VarianceCache
from tracking.studies.vehicle_run import (
    bounds_from,
    bounds_key,
    filter_prepared,
    finish_vehicle_run,
    prepare_vehicle_run,
    run_bounds,
    snapshot_and_information,
)
from tracking.studies.vehicle_setup import prepare_vehicle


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
    vehicle set-up is prepared here once for all ``seed_sequences``. The numbers are the same either way.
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
    cache = DEFAULT_CACHE if cache is None else cache
    if method_specs(config.method, registry)[0].platform == "robot":
        return [(r, 0) for r in robot_together([prepare_robot_run(config, s, cache, registry) for s in seeds])]
    before = cache.misses
    setup = prepare_vehicle(config, cache, registry) if shared is None else shared.setup
    pending = cache.misses - before
    preps, misses = [], []
    for s in seeds:
        before = cache.misses
        preps.append(prepare_vehicle_run(config, s, cache, registry, setup))
        misses.append(cache.misses - before + pending)
        pending = 0
    return list(zip(filter_together(preps), misses))


def robot_together(preps: Sequence) -> list[RunResult]:
    """The robot's filter with R at the predicted state (:func:`tracking.studies.robot_filter.
    filter_with_predicted_noise_batched`) for prepared robot runs of one study, each finished on its own."""
    first = preps[0]
    config = first.config
    inputs = None if first.inputs is None else np.stack([p.inputs for p in preps])
    prs = filter_with_predicted_noise_batched(first.obs, first.process, config.filter_config(),
                                              np.stack([p.x_hat0 for p in preps]), np.stack([p.P0 for p in preps]),
                                              np.stack([p.z_filter for p in preps]), inputs, r_scale=config.r_scale,
                                              seeds=[filter_seed(p.ss) for p in preps])
    return [finish_robot_run(p, pr) for p, pr in zip(preps, prs)]


def filter_together(preps: Sequence) -> list[RunResult]:
    """Filter prepared runs of one study together (:func:`tracking.studies.vehicle_run.filter_prepared`, the one
    loop) and finish each."""
    memo = shared_bounds(preps)
    out = []
    for p, (fr, residual, residual_var) in zip(preps, filter_prepared(preps)):
        bounds = tuple(None if a is None else a.copy() for a in memo[bounds_key(p)])
        out.append(finish_vehicle_run(p, fr, residual, residual_var, bounds))
    return out


def shared_bounds(preps: Sequence) -> dict:
    """bounds key → :func:`~tracking.studies.vehicle_run.run_bounds` for the distinct keys among ``preps``: the
    snapshot bound and J_z per distinct run, the PCRLB recursions of all of them together
    (:func:`tracking.metrics.pcrlb.pcrlb_batched`)."""
    reps: dict = {}
    for p in preps:
        reps.setdefault(bounds_key(p), p)
    if preps[0].setup.delayed is not None:       # AoA1's delayed-state bound: in covariance form, per run
        return {key: run_bounds(p) for key, p in reps.items()}
    parts = {key: snapshot_and_information(p) for key, p in reps.items()}
    keys = list(reps)
    if not preps[0].config.compute_pcrlb:
        return {key: bounds_from(reps[key], parts[key][0], None) for key in keys}
    process = preps[0].process
    posts = pcrlb_batched(process.F, process.Q, np.stack([reps[key].P0 for key in keys]),
                          np.stack([parts[key][1] for key in keys]))
    return {key: bounds_from(reps[key], parts[key][0], post.bound) for key, post in zip(keys, posts)}

