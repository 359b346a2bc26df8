"""What differs between the vehicle and the robot in a run, as one part each (:class:`Platform`), so that the run
pipeline — set-up once per study, prepare each run from its seed, filter the runs of a chunk together, bound and
finish each — is written once (:func:`tracking.studies.tracked_run.run_study`,
:func:`tracking.studies.batch.run_studies_counted`, :func:`tracking.studies.study_setup.prepare_study`) and chooses
its platform in one place (:func:`platform_of`).

Every platform's prepared run is one type (:class:`tracking.studies.prepared.PreparedRun`, what differs in its small
``part``) and every run ends in the one finish (:func:`tracking.studies.finish.finish_run`, :meth:`Platform.complete`).

* **vehicle** (:mod:`tracking.studies.vehicle_run`): the seed-independent set-up of
  :func:`tracking.studies.vehicle_setup.prepare_vehicle`; the runs through the one loop together
  (:func:`~tracking.studies.vehicle_run.filter_prepared`), their bounds (snapshot CRLB, J_z, PCRLB) computed once
  per distinct truth, σ_w² and masks (:func:`tracking.studies.vehicle_bounds.vehicle_bounds`), the PCRLB recursions
  of the distinct ones together (:func:`tracking.metrics.pcrlb.pcrlb_batched`);
* **robot** (:mod:`tracking.studies.robot_run`): nothing shared yet; the filter with R at the predicted state, its
  passes over the runs not yet converged together (:func:`~tracking.studies.robot_run.robot_filter`), the bounds with
  and without the variance term per run (:func:`~tracking.studies.robot_run.robot_bounds`).

A single tracked run (``single=True``) uses the single-state linearisations and the one-run filter functions (the
faster calls for one state); a Monte Carlo chunk, whose runs must not depend on the chunk they are computed in,
always the stacked ones. The two agree to rounding.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

from tracking.methods.registry import method_specs
from tracking.studies.finish import finish_run
from tracking.studies.prepared import FilteredRun, PreparedRun
from tracking.studies.results import RunResult
from tracking.studies.robot_run import prepare_robot_run, robot_bounds, robot_filter
from tracking.studies.vehicle_bounds import vehicle_bounds
from tracking.studies.vehicle_run import filter_prepared, prepare_vehicle_run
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
    prepare : callable (config, seed, cache, registry, setup) -> PreparedRun
        One run up to its filter, from its own seed, on ``setup`` (None: the run does its own).
    filter : callable (prepared runs, single) -> list of FilteredRun
        The filter of prepared runs of one study, together.
    bounds : callable (prepared runs, single) -> list of RunBounds
        Each run's bounds on its truth.
    """

    name: str
    setup: Callable
    prepare: Callable
    filter: Callable
    bounds: Callable

    def complete(self, preps: Sequence[PreparedRun], single: bool = False) -> list[RunResult]:
        """Prepared runs of one study filtered together, each bounded and finished by the one finish
        (:func:`tracking.studies.finish.finish_run`); ``single``: one tracked run (module docstring)."""
        filtered: list[FilteredRun] = self.filter(preps, single)
        return [finish_run(p, f, b) for p, f, b in zip(preps, filtered, self.bounds(preps, single))]


def vehicle_setup(config, cache, registry):
    return prepare_vehicle(config, cache, registry)


def vehicle_prepare(config, seed, cache, registry, setup):
    return prepare_vehicle_run(config, seed, cache, registry, setup)


def vehicle_filter(preps: Sequence[PreparedRun], single: bool = False) -> list[FilteredRun]:
    """Vehicle runs through the one loop together (one run, ``single``: with its single-state linearisations)."""
    return filter_prepared(preps, per_state=single and len(preps) == 1)


def robot_setup(config, cache, registry):
    return None


def robot_prepare(config, seed, cache, registry, setup):
    return prepare_robot_run(config, seed, cache, registry)


PLATFORMS = {
    "vehicle": Platform("vehicle", vehicle_setup, vehicle_prepare, vehicle_filter, vehicle_bounds),
    "robot": Platform("robot", robot_setup, robot_prepare, robot_filter, robot_bounds),
}
"""Platform name → its part of the run pipeline."""


def platform_of(config, registry: Mapping) -> Platform:
    """The platform of ``config.method`` (its first member's; a fusion's members share one)."""
    return PLATFORMS[method_specs(config.method, registry)[0].platform]
