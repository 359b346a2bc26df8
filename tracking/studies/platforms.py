"""What differs between the vehicle and the robot in a run, as one part each (:class:`Platform`), so that the run
pipeline — set-up once per study, prepare each run from its seed, filter the runs of a chunk together, finish each
— is written once (:func:`tracking.studies.run.run_study`, :func:`tracking.studies.batch.run_studies_counted`,
:func:`tracking.studies.study_setup.prepare_study`) and chooses its platform in one place (:func:`platform_of`).

* **vehicle** (:mod:`tracking.studies.vehicle_run`): the seed-independent set-up of
  :func:`tracking.studies.vehicle_setup.prepare_vehicle`; the runs through the one loop together
  (:func:`~tracking.studies.vehicle_run.filter_prepared`), their bounds (snapshot CRLB, J_z, PCRLB) computed once
  per distinct truth, R and masks (:func:`~tracking.studies.vehicle_run.bounds_key`), the PCRLB recursions of the
  distinct ones together (:func:`tracking.metrics.pcrlb.pcrlb_batched`);
* **robot** (:mod:`tracking.studies.robot_run`): nothing shared yet; the filter with R at the predicted state, its
  passes over the runs not yet converged together (:mod:`tracking.studies.robot_filter`).

A single tracked run (``single=True``) uses the single-state linearisations and the one-run filter functions (the
faster calls for one state); a Monte Carlo chunk, whose runs must not depend on the chunk they are computed in,
always the stacked ones. The two agree to rounding.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from tracking.methods.registry import method_specs
from tracking.metrics.pcrlb import pcrlb_batched
from tracking.studies.results import RunResult
from tracking.studies.robot_filter import filter_with_predicted_noise, filter_with_predicted_noise_batched
from tracking.studies.robot_run import finish_robot_run, prepare_robot_run
from tracking.studies.seeds import filter_seed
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


@dataclass(frozen=True)
class Platform:
    """One platform's part of the run pipeline (module docstring).

    Attributes
    ----------
    name : str
        ``"vehicle"`` or ``"robot"`` (:attr:`tracking.methods.spec.MethodSpec.platform`).
    setup : callable (config, cache, registry) -> object or None
        The seed-independent work of a study, done once (None: nothing shared).
    prepare : callable (config, seed, cache, registry, setup) -> prepared run
        One run up to its filter, from its own seed, on ``setup`` (None: the run does its own).
    filter_and_finish : callable (prepared runs, single) -> list of RunResult
        The filter of prepared runs of one study together, each finished on its own.
    """

    name: str
    setup: Callable
    prepare: Callable
    filter_and_finish: Callable


def vehicle_setup(config, cache, registry):
    return prepare_vehicle(config, cache, registry)


def vehicle_prepare(config, seed, cache, registry, setup):
    return prepare_vehicle_run(config, seed, cache, registry, setup)


def vehicle_filter_and_finish(preps: Sequence, single: bool = False) -> list[RunResult]:
    """Vehicle runs through the one loop together, each finished with its bounds (shared among runs of equal
    :func:`~tracking.studies.vehicle_run.bounds_key`; a single run computes its own)."""
    if single and len(preps) == 1:
        return [finish_vehicle_run(preps[0], *filter_prepared(preps, per_state=True)[0])]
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


def robot_setup(config, cache, registry):
    return None


def robot_prepare(config, seed, cache, registry, setup):
    return prepare_robot_run(config, seed, cache, registry)


def robot_filter_and_finish(preps: Sequence, single: bool = False) -> list[RunResult]:
    """The robot's filter with R at the predicted state for prepared robot runs of one study, each finished on
    its own."""
    first = preps[0]
    config = first.config
    if single and len(preps) == 1:
        pr = filter_with_predicted_noise(first.obs, first.process, config.filter_config(), first.x_hat0, first.P0,
                                         first.z_filter, first.inputs, r_scale=config.r_scale,
                                         seed=filter_seed(first.ss))
        return [finish_robot_run(first, pr)]
    inputs = None if first.inputs is None else np.stack([p.inputs for p in preps])
    prs = filter_with_predicted_noise_batched(first.obs, first.process, config.filter_config(),
                                              np.stack([p.x_hat0 for p in preps]), np.stack([p.P0 for p in preps]),
                                              np.stack([p.z_filter for p in preps]), inputs, r_scale=config.r_scale,
                                              seeds=[filter_seed(p.ss) for p in preps])
    return [finish_robot_run(p, pr) for p, pr in zip(preps, prs)]


PLATFORMS = {
    "vehicle": Platform("vehicle", vehicle_setup, vehicle_prepare, vehicle_filter_and_finish),
    "robot": Platform("robot", robot_setup, robot_prepare, robot_filter_and_finish),
}
"""Platform name → its part of the run pipeline."""


def platform_of(config, registry: Mapping) -> Platform:
    """The platform of ``config.method`` (its first member's; a fusion's members share one)."""
    return PLATFORMS[method_specs(config.method, registry)[0].platform]
