"""A tracker on a measurement table: :func:`track` (a file or a :class:`MeasurementTable`) → :class:`RunResult`, and
the table of a simulated vehicle run (:func:`run_with_table`, ``vlp-track run --measurements-out``).

What a run's filter starts from is written into the table, so that :func:`track` on a file written by a run
reproduces its estimates (the same filter on the same numbers, to rounding): the header holds the method's geometry
(``L``, ``D`` [m]), ``rate_hz``, the prior (``x0``, ``P0``), the process model (``process``: ``dt``, ``q_long``,
``q_lat``, ``q_yaw``, ``ref_heading``), the factor ``r_factor`` of R = r_factor · σ_w², and ``study``: the run's
:class:`~tracking.studies.config.StudyConfig` fields (the filter settings, the track initiator's prior width
``initial_sigma`` and gate, ``reinitiate``, ``coupling``, AoA1's ``aoa1_dt``, and where the run came from). The
columns hold the measurements, the variances the filter used (R), AoA1's covariance of α̂ and d̂_tr (000 eq. 11),
the known process input u_k of a matched truth (``u_STATE``) and the truth (``true_STATE``).

A user's own table needs only ``t``, the method's observation columns with their ``_var`` and the header keys ``L``
and ``D``; every other setting takes the defaults of :class:`~tracking.studies.config.StudyConfig` (P₀ =
diag(initial_sigma²); without ``x0`` the track starts from the two-step position fix of the first measured step,
:class:`tracking.filters.initiation.FixInitiator`; the process noise of :class:`tracking.models.vehicle.ProcessModel`
unless ``q_long`` / ``q_lat`` / ``q_yaw`` are given).

With truth columns the bounds are computed as a run computes them, on the observations the table measured: the
snapshot √CRLB of (x11, y11) from each step's σ_w² = variance / ``r_factor`` (000 eq. 15-17) and the PCRLB with J_z
on the truth (:mod:`tracking.metrics.pcrlb`); a run's own bounds also count an observation its injected dropout
removed, so there they may differ. Without truth columns the result's truth, errors, NEES and bounds are NaN, and
only the truth-free checks apply: the NIS against its χ² interval and the whiteness of the innovations
(:mod:`tracking.metrics.whiteness`).

Vehicle methods only. The robot's SIMO RSS tracker re-evaluates its R at the filter's own predicted power at every
step (:mod:`tracking.studies.robot_filter`), so its R is not a property of the measurements and cannot be a column:
a robot method is refused.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping

import numpy as np

from tracking.errors import TrackingError
from tracking.filters.initiation import FixInitiator
from tracking.filters.loop import run_filters
from tracking.filters.loose import filter_fixes
from tracking.methods.delayed_observation import DelayedInitiator, DelayedObservation
from tracking.methods.observation import observation_function
from tracking.methods.registry import METHODS, method_specs
from tracking.methods.selection import is_alias
from tracking.methods.spec import MethodSpec
from tracking.methods.vehicle import TX1_NOW
from tracking.models.delayed_state import DelayedStateProcess
from tracking.models.vehicle import NX, STATE_NAMES, ProcessModel
from tracking.studies.config import StudyConfig
from tracking.studies.filter_check import check_study_filter
from tracking.studies.finish import finish_run
from tracking.studies.measurement_table import MeasurementFileError, MeasurementTable, read_measurements
from tracking.studies.platforms import PLATFORMS
from tracking.studies.prepared import FilteredRun, PreparedRun, RunBounds
from tracking.studies.results import RunResult
from tracking.studies.seeds import filter_seed, seed_sequence
from tracking.studies.snapshot import snapshot_bound
from tracking.studies.variances import VarianceCache
from tracking.studies.vehicle_run import DIVERGENCE_SIGMA_FACTOR, VehiclePart, prepare_vehicle_run
from tracking.studies.vehicle_setup import pcrlb_on_truth

__all__ = ["ROBOT_REFUSAL", "measurement_table", "run_with_table", "track"]

ROBOT_REFUSAL = ("measurement tables hold vehicle runs: the robot's SIMO RSS filter re-evaluates R at its own "
                 "predicted power at every step, so its R is not a column of the measurements")

STUDY_KEYS = tuple(f.name for f in dataclasses.fields(StudyConfig) if f.name != "cache_dir")
"""The :class:`StudyConfig` fields written to the header's ``study``."""


def _json_value(v):
    return [_json_value(e) for e in v] if isinstance(v, (tuple, list)) else v


def _tuple_value(v):
    return tuple(_tuple_value(e) for e in v) if isinstance(v, list) else v


def measurement_table(prep: PreparedRun, truth: bool = True) -> MeasurementTable:
    """The measurements of a prepared vehicle run (:func:`tracking.studies.vehicle_run.prepare_vehicle_run`) as a
    table, with everything its filter starts from (module docstring); ``truth``: add the ``true_STATE`` columns."""
    obs, process, config = prep.obs, prep.process, prep.config
    names = tuple(obs.observation_names)
    cov = {}
    if prep.correlations is not None:
        sd = np.sqrt(prep.R_filter)
        for i in range(len(names)):
            for j in range(i + 1, len(names)):
                rho = prep.correlations[:, i, j]
                if np.any(rho != 0):
                    cov[(names[i], names[j])] = np.where(np.isfinite(prep.z[:, i]) & np.isfinite(prep.z[:, j]),
                                                         rho * sd[:, i] * sd[:, j], np.nan)
    meta = {"method": config.method, "L": float(obs.L), "D": float(obs.D), "rate_hz": 1.0 / process.dt,
            "x0": [float(v) for v in prep.x_hat0], "P0": np.asarray(prep.P0, dtype=float).tolist(),
            "process": {"dt": process.dt, "q_long": process.q_long, "q_lat": process.q_lat,
                        "q_yaw": process.q_yaw, "ref_heading": process.ref_heading},
            "r_factor": float(prep.part.setup.r_factor),
            "study": {k: _json_value(getattr(config, k)) for k in STUDY_KEYS}}
    inputs = {} if prep.inputs is None else {n: prep.inputs[:, i] for i, n in enumerate(STATE_NAMES)}
    return MeasurementTable(t=prep.t, names=names, z=prep.z, variance=prep.R_filter, covariance=cov,
                            truth={n: prep.X_true[:, i] for i, n in enumerate(STATE_NAMES)} if truth else {},
                            metadata=meta, inputs=inputs)


def run_with_table(config: StudyConfig, seed=None, cache: VarianceCache | None = None,
                   registry: Mapping[str, MethodSpec] = METHODS, truth: bool = True):
    """One vehicle run of ``config`` (the numbers of :func:`tracking.studies.tracked_run.run_study`) and its measurement
    table (:func:`measurement_table`): ``(RunResult, MeasurementTable)``. A robot method raises TrackingError."""
    if method_specs(config.method, registry)[0].platform != "vehicle":
        raise TrackingError(f"method {config.method!r}: {ROBOT_REFUSAL}")
    check_study_filter(config)
    prep = prepare_vehicle_run(config, seed, cache, registry)
    result = PLATFORMS["vehicle"].complete([prep], single=True)[0]
    return result, measurement_table(prep, truth)


def _header(table: MeasurementTable, key: str, where: str, required: bool = False, default=None):
    value = table.metadata.get(key, default)
    if required and value is None:
        raise MeasurementFileError(f"{where}: header key {key!r} is missing ({key} of the method's geometry [m])")
    return value


def _check_method(table: MeasurementTable, method: str, where: str) -> None:
    study = table.metadata.get("study")
    recorded = table.metadata.get("method", study.get("method") if isinstance(study, dict) else None)
    if recorded is not None and recorded != method:
        raise TrackingError(f"method {method!r} does not match the file's method {recorded!r} ({where})")


def _study_config(table: MeasurementTable, method: str, filter: str | None, where: str) -> StudyConfig:
    study = dict(table.metadata.get("study") or {})
    if not isinstance(study, dict):
        raise MeasurementFileError(f"{where}: header key 'study' must be a JSON object, got {study!r}")
    unknown = sorted(set(study) - set(STUDY_KEYS))
    if unknown:
        raise MeasurementFileError(f"{where}: header 'study' has unknown setting(s) {', '.join(unknown)} (valid: "
                                   f"{', '.join(STUDY_KEYS)})")
    _check_method(table, method, where)
    settings = {k: _tuple_value(v) for k, v in study.items()}
    settings.update(method=method, filter=filter if filter is not None else settings.get("filter", "ekf"))
    try:
        return StudyConfig(**settings)
    except TrackingError as exc:
        raise MeasurementFileError(f"{where}: header 'study': {exc}") from None


def _process(table: MeasurementTable, config: StudyConfig, where: str) -> ProcessModel:
    given = table.metadata.get("process")
    if given is None:
        q = {k: getattr(config, k) for k in ("q_long", "q_lat", "q_yaw") if getattr(config, k) is not None}
        given = {"dt": 1.0 / float(table.metadata.get("rate_hz", 1.0 / (table.t[1] - table.t[0]))), **q}
    try:
        return ProcessModel(**given)
    except (TypeError, TrackingError) as exc:
        raise MeasurementFileError(f"{where}: header 'process' {given!r}: {exc}") from None


def _array(table: MeasurementTable, key: str, shape: tuple, where: str):
    value = table.metadata.get(key)
    if value is None:
        return None
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != shape or not np.all(np.isfinite(a)):
        raise MeasurementFileError(f"{where}: header key {key!r} must be a finite array of shape {shape}, got "
                                   f"{value!r:.120}")
    return a


def track(measurements, method: str, filter: str | None = None,
          registry: Mapping[str, MethodSpec] = METHODS) -> RunResult:
    """Run a tracker on a measurement table (module docstring).

    Parameters
    ----------
    measurements : str, Path or MeasurementTable
        A ``.csv`` / ``.parquet`` file (:func:`tracking.read_measurements`) or a table already read.
    method : str
        The method whose observations the table holds (``rtof``, ``aoa1``, ``rtof+aoa2``, ...); must match the
        header's ``method`` where there is one.
    filter : str, optional
        A registered filter; default: the one of the run that wrote the table (header ``study``), else ``ekf``.
    registry : mapping
        Method registry.

    Returns
    -------
    RunResult
        As :func:`tracking.run_study` returns; NaN truth, errors and NEES without truth columns.

    Raises
    ------
    MeasurementFileError
        A file or header that cannot be used (file, column and row named).
    TrackingError
        An unknown method or filter, a robot method, a method that does not match the file's.
    """
    t_start = time.perf_counter()
    specs = method_specs(method, registry)
    if specs[0].platform != "vehicle":
        raise TrackingError(f"method {method!r}: {ROBOT_REFUSAL}")
    if isinstance(measurements, MeasurementTable):
        table, where = measurements, "measurement table"
    else:
        where = str(measurements)
        table = None
    names = tuple(observation_function(method, 1.0, 1.0, 1.0, registry).observation_names)
    if table is None:
        table = read_measurements(measurements)
        _check_method(table, method, where)         # before the columns: a file of another method says so
        if tuple(table.names) != names:
            table = read_measurements(measurements, names=names)
    elif tuple(table.names) != names:
        raise MeasurementFileError(f"{where}: observations {', '.join(table.names)}; method {method!r} has "
                                   f"{', '.join(names)}")
    config = _study_config(table, method, filter, where)
    check_study_filter(config)
    process = _process(table, config, where)
    L, D = (float(_header(table, k, where, required=True)) for k in ("L", "D"))
    lag = config.aoa1_lag
    obs = observation_function(method, L, D, lag * process.dt, registry)
    n = table.n_steps
    P0 = _array(table, "P0", (NX, NX), where)
    P0 = np.diag(np.square(config.initial_sigma)) if P0 is None else P0
    x0 = _array(table, "x0", (NX,), where)
    x0 = np.zeros(NX) if x0 is None else x0
    inputs = None
    if table.inputs:
        missing = [s for s in STATE_NAMES if s not in table.inputs]
        if missing:
            raise MeasurementFileError(f"{where}: missing column(s) {', '.join('u_' + s for s in missing)} (a known "
                                       f"input needs every state entry)")
        inputs = np.column_stack([table.inputs[s] for s in STATE_NAMES])
    offsets = None
    if lag == 1 and inputs is not None and any(spec.previous_instant for spec in obs.specs):
        offsets = process.backstep(inputs)         # the re-initiator's back-step over the known input, as a run's
        offsets[0] = 0.0
    z, R = table.z, table.variance
    correlations = None
    if table.covariance:
        correlations = np.broadcast_to(np.eye(obs.n_obs), (n, obs.n_obs, obs.n_obs)).copy()
        sd = np.sqrt(R)
        for (a, b), c in table.covariance.items():
            i, j = table.names.index(a), table.names.index(b)
            with np.errstate(invalid="ignore", divide="ignore"):
                rho = np.where(np.isfinite(z[:, i]) & np.isfinite(z[:, j]), c / (sd[:, i] * sd[:, j]), 0.0)
            correlations[:, i, j] = correlations[:, j, i] = rho
    fc = config.filter_config()
    notes = []
    if config.coupling == "loose":
        fr = filter_fixes(obs, process, fc, x0[None], P0[None], z[None], R[None],
                          None if inputs is None else inputs[None], per_state=True, seeds=_seeds(config))[0][0]
        residual = residual_var = np.full_like(z, np.nan)
    else:
        initiator = (FixInitiator(obs, divergence_sigma=DIVERGENCE_SIGMA_FACTOR * np.asarray(config.initial_sigma),
                                  gate_probability=config.gate_probability, offsets=offsets)
                     if config.reinitiate else None)
        fr = _filter(obs, process, config, fc, x0, P0, z, R, inputs, initiator, correlations)
        residual, residual_var = fr.innovation, fr.innovation_var
    return _result(table, config, obs, process, fr, residual, residual_var, x0, P0, notes, t_start, correlations)


def _filter(obs, process, config, fc, x0, P0, z, R, inputs, initiator, correlations):
    """The one loop on a table, as :func:`tracking.studies.vehicle_run.filter_prepared` runs it for one run
    (AoA1: the delayed-state filter, estimates on the current state)."""
    def one(a):
        return None if a is None else a[None]

    specs = obs.specs
    if not any(spec.previous_instant for spec in specs):
        return run_filters(obs, process, fc, x0[None], P0[None], z[None], R[None], one(inputs), None, [initiator],
                           one(correlations), per_state=True, seeds=_seeds(config))[0]
    clone = next(spec.clone for spec in specs if spec.previous_instant)
    delayed = DelayedStateProcess(process, config.aoa1_lag, clone)
    xa, Pa = delayed.prior(x0, P0)
    return run_filters(DelayedObservation(obs, delayed), delayed, fc, xa[None], Pa[None], z[None], R[None],
                       None if inputs is None else delayed.augment_input(inputs)[None], None,
                       [None if initiator is None else DelayedInitiator(initiator, NX)], one(correlations),
                       per_state=True, seeds=_seeds(config), keep=NX)[0]


def _seeds(config: StudyConfig) -> list:
    """The run's filter seed (a filter with its own generator, ``pf``), as the run derived it from its seed."""
    return [filter_seed(seed_sequence(config.seed))]


def _bounds(table, config, obs, process, X_true, P0, sigma_w2, correlations) -> RunBounds:
    """√CRLB of (x11, y11) (n, 2) from each step's σ_w² at the truth (000 eq. 15-17), and the PCRLB with J_z on the
    truth (None, NaN without truth): the bounds of a run, over the observations the table measured."""
    n = table.n_steps
    valid_obs = np.isfinite(table.z)
    lag = config.aoa1_lag
    members = [(spec.snapshot_names, model, spec.truth(X_true, obs.D, obs.dt, lag), sigma_w2[:, sl])
               for spec, model, sl in zip(obs.specs, obs.models, obs.slices)]
    crlb_xy = snapshot_bound(members, valid_obs.any(axis=1)).sqrt_diag(TX1_NOW)
    if not config.compute_pcrlb:
        return RunBounds(crlb_xy, None, np.full((n, 2), np.nan))
    delayed = None
    if any(spec.previous_instant for spec in obs.specs):
        delayed = DelayedStateProcess(process, lag, next(spec.clone for spec in obs.specs if spec.previous_instant))
    pc, sp = pcrlb_on_truth(obs, X_true, sigma_w2, valid_obs, process, P0, delayed, correlations)
    return RunBounds(crlb_xy, pc, sp)


def _result(table, config, obs, process, fr, residual, residual_var, x0, P0, notes, t_start,
            correlations=None) -> RunResult:
    """The table's filtered run through the one finish (:func:`tracking.studies.finish.finish_run`): a prepared run
    of the table's numbers (no faults injected, no received power or SNR, the seed the header's ``study`` gives)
    with a set-up-less :class:`~tracking.studies.vehicle_run.VehiclePart`."""
    n, m = table.z.shape
    have_truth = all(s in table.truth for s in STATE_NAMES)
    if table.truth and not have_truth:
        notes.append(f"truth columns incomplete ({', '.join('true_' + s for s in table.truth)}): NEES and errors "
                     f"need every state entry, not computed")
    if have_truth:
        X_true = np.column_stack([table.truth[s] for s in STATE_NAMES])
    else:
        X_true = np.full((n, NX), np.nan)
        notes.append("no truth in the table: errors, NEES and the bounds (sqrt CRLB, sqrt PCRLB) need it; the "
                     "truth-free checks (NIS, whiteness) apply")
    r_factor = float(table.metadata.get("r_factor", 1.0))
    sigma_w2 = table.variance / r_factor
    nan2 = np.full((n, 2), np.nan)
    bounds = (_bounds(table, config, obs, process, X_true, P0, sigma_w2, correlations) if have_truth
              else RunBounds(nan2, None, nan2.copy()))
    valid_obs = np.isfinite(table.z)
    valid = valid_obs.any(axis=1) if is_alias(config.method) else valid_obs.all(axis=1)
    power = np.full((n, 2, 2), np.nan)
    prep = PreparedRun(
        config=config, ss=seed_sequence(config.seed), t_start=t_start, notes=notes, t=table.t, obs=obs,
        process=process, X_true=X_true, z=table.z, z_filter=table.z, R_filter=table.variance, sigma_w2=sigma_w2,
        bias=np.full((n, m), np.nan), valid_obs=valid_obs, valid=valid, reason=np.where(valid, "", "not measured"),
        received_power=power, member_snr=[power], faults=None, n_invalid=int(np.count_nonzero(~valid)),
        measurement_wall=0.0, P0=P0, x_hat0=x0, inputs=None, offsets=None, initiator=None,
        correlations=correlations, part=VehiclePart(None))
    return finish_run(prep, FilteredRun(fr, residual, residual_var, table.variance, fr.used), bounds)
