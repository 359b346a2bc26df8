"""Several runs of one study at once: :func:`run_studies_batched` (config, seeds) → one :class:`RunResult` per
seed, each equal to ``run_study(config, seed)`` (to rounding, 1e-9 relative; ``tests/tracking/test_batched.py``).

Each run is prepared on its own (truth, variances, measurement, faults, prior: :func:`tracking.studies.
vehicle_run.prepare_vehicle_run`, everything random from its own seed) on the study's seed-independent set-up
(:func:`tracking.studies.vehicle_setup.prepare_vehicle`, prepared once per call or passed in as ``shared``), the
filters of all runs advance together
(:func:`tracking.filters.batched_run.run_filter_batched`), and each run's consistency and bounds are computed on
its own (:func:`~tracking.studies.vehicle_run.finish_vehicle_run`). So a run's numbers do not depend on which
other runs share its batch. The bounds (snapshot CRLB, J_z, PCRLB) depend only on the truth, R and the masks
(:func:`~tracking.studies.vehicle_run.bounds_key`): runs of a chunk with the same key (a scenario-truth study
without injected dropouts) share one computation, and the PCRLB recursions of the distinct ones run together
(:func:`tracking.metrics.pcrlb.pcrlb_batched`, equal to the per-run recursion to rounding).

The batched filter applies to a filter that has a batched form (:func:`tracking.filters.registry.
has_batched_filter`: the built-in ``ekf`` and ``ukf``): the vehicle methods with tight coupling, and the robot,
whose fixed point over R at the predicted state (:mod:`tracking.studies.robot_filter`) runs its passes on the
runs not yet converged together. Loose coupling, a method observing an earlier instant (AoA1 and its fusions: the
delayed-state filter of :mod:`tracking.models.delayed` with AoA1's correlated R) and a filter registered by a user
run per run through
:func:`tracking.studies.run.run_study` (looked up on its module at call time).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from tracking.filters.batched_run import run_filter_batched
from tracking.filters.registry import has_batched_filter
from tracking.methods.registry import METHODS, method_specs
from tracking.methods.spec import MethodSpec
from tracking.metrics.pcrlb import pcrlb_batched
from tracking.studies import run as study_run
from tracking.studies.config import StudyConfig
from tracking.studies.results import RunResult
from tracking.studies.robot_filter import filter_with_predicted_noise_batched
from tracking.studies.robot_run import finish_robot_run, prepare_robot_run
from tracking.studies.study_setup import StudyShared
from tracking.studies.variances import DEFAULT_CACHE, VarianceCache
from tracking.studies.vehicle_run import (
    bounds_from,
    bounds_key,
    finish_vehicle_run,
    prepare_vehicle_run,
    snapshot_and_information,
)
from tracking.studies.vehicle_setup import prepare_vehicle


def batchable(config: StudyConfig, registry: Mapping[str, MethodSpec] = METHODS) -> bool:
    """True if the runs of ``config`` can be filtered together (module docstring)."""
    specs = method_specs(config.method, registry)
    if specs[0].platform == "robot":
        return has_batched_filter(config.filter)
    # a method observing an earlier instant runs the delayed-state filter (tracking.models.delayed) with AoA1's
    # correlated R: per run
    return (config.coupling != "loose" and not any(spec.previous_instant for spec in specs)
            and has_batched_filter(config.filter))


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
    if not batchable(config, registry):
        out = []
        for s in seeds:
            before = cache.misses
            result = study_run.run_study(config, s, cache, registry, shared=shared)
            out.append((result, cache.misses - before))
        return out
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
                                              np.stack([p.z_filter for p in preps]), inputs, r_scale=config.r_scale)
    return [finish_robot_run(p, pr) for p, pr in zip(preps, prs)]


def filter_together(preps: Sequence) -> list[RunResult]:
    """Filter prepared runs of one study together (:func:`run_filter_batched`) and finish each."""
    first = preps[0]
    config = first.config
    same_process = all(np.array_equal(p.process.F, first.process.F) and np.array_equal(p.process.Q, first.process.Q)
                       for p in preps)
    if not same_process:      # not produced by today's studies (the process depends on the config only)
        return [finish_vehicle_run(p, *_single(p)) for p in preps]
    stack = np.stack
    inputs = None if first.inputs is None else stack([p.inputs for p in preps])
    offsets = None if first.offsets is None else stack([p.offsets for p in preps])
    runs = run_filter_batched(first.obs, first.process, config.filter_config(), stack([p.x_hat0 for p in preps]),
                              stack([p.P0 for p in preps]), stack([p.z for p in preps]),
                              stack([p.R_filter for p in preps]), inputs, offsets, [p.initiator for p in preps])
    memo = shared_bounds(preps)
    out = []
    for p, fr in zip(preps, runs):
        bounds = tuple(None if a is None else a.copy() for a in memo[bounds_key(p)])
        out.append(finish_vehicle_run(p, fr, fr.innovation, fr.innovation_var, bounds))
    return out


def shared_bounds(preps: Sequence) -> dict:
    """bounds key → :func:`~tracking.studies.vehicle_run.run_bounds` for the distinct keys among ``preps``: the
    snapshot bound and J_z per distinct run, the PCRLB recursions of all of them together
    (:func:`tracking.metrics.pcrlb.pcrlb_batched`)."""
    reps: dict = {}
    for p in preps:
        reps.setdefault(bounds_key(p), p)
    parts = {key: snapshot_and_information(p) for key, p in reps.items()}
    keys = list(reps)
    if not preps[0].config.compute_pcrlb:
        return {key: bounds_from(reps[key], parts[key][0], None) for key in keys}
    process = preps[0].process
    posts = pcrlb_batched(process.F, process.Q, np.stack([reps[key].P0 for key in keys]),
                          np.stack([parts[key][1] for key in keys]))
    return {key: bounds_from(reps[key], parts[key][0], post.bound) for key, post in zip(keys, posts)}


def _single(prep):
    fr = run_filter_batched(prep.obs, prep.process, prep.config.filter_config(), prep.x_hat0[None], prep.P0[None],
                            prep.z[None], prep.R_filter[None], None if prep.inputs is None else prep.inputs[None],
                            None if prep.offsets is None else prep.offsets[None], [prep.initiator])[0]
    return fr, fr.innovation, fr.innovation_var
