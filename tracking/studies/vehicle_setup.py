"""What a vehicle run computes before it draws anything: :func:`prepare_vehicle` (config) → :class:`VehicleSetup`.

Everything here is a deterministic function of the configuration (never of the run's seed), so a Monte Carlo study
computes it once and hands the same immutable object to every run (:mod:`tracking.studies.study_setup`); a single run
computes it for itself. Both are the same code (:func:`tracking.studies.vehicle_run.prepare_vehicle_run` always runs
from a setup), so a run's numbers do not depend on whether its setup was shared.

For every truth: the scenario, its window and time base, the observation function and procedures, the nominal link
geometry and state path, the process model (tuned to the scenario, or the matched model of the method's
assumptions), the known input u_k and the AoA1 back-step offsets F⁻¹ u_k of a matched truth, the prior P₀ and the
R factor. For ``truth="scenario"`` also the whole measurement set-up on the scenario's truth: the sampled variances
σ_w² (the filter's R; through the :class:`~tracking.studies.variances.VarianceCache`), validity masks and reasons,
the true G of each member, the fused snapshot CRLB of (x11, y11) (000 eq. 15-17, :mod:`tracking.studies.snapshot`),
and the measurement information J_z with the PCRLB on the truth (:mod:`tracking.metrics.pcrlb`) for a run whose
measurements are present wherever R is (no dropouts); a run that loses some (an injected dropout) recomputes J_z
and the PCRLB from its own mask.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

import scenarios
from measurement.link import LinkGeometry, link_geometry
from measurement.presets import vehicle_preset
from measurement.procedures.qrx_designs import DEFAULT_QRX
from tracking.errors import TrackingError
from tracking.methods.delayed_observation import DelayedObservation
from tracking.methods.observation import observation_function
from tracking.methods.registry import METHODS, check_scenario, method_specs
from tracking.methods.selection import is_alias
from tracking.methods.spec import MethodSpec
from tracking.methods.vehicle import TX1_NOW
from tracking.metrics.pcrlb import pcrlb, pcrlb_covariance
from tracking.models.delayed_state import DelayedStateProcess
from tracking.models.vehicle import IX, IY, NX, ProcessModel, state_from_scenario
from tracking.studies.config import StudyConfig, procedure_options, r_correction_factor
from tracking.studies.scenario_input import scenario_by_name, scenario_window
from tracking.studies.seeds import method_entropy
from tracking.studies.snapshot import snapshot_bound, true_measurement_information
from tracking.studies.variances import VarianceCache, cached_variances
from tracking.studies.vehicle_process import matched_process, scenario_process


def valid_windows(scenario: str, method: str, noise: str = "low", registry: Mapping[str, MethodSpec] = METHODS,
                  overrides: tuple = (), qrx: str = DEFAULT_QRX, aoa1_lag: int = 1) -> list[tuple[float, float]]:
    """Intervals [t_start, t_end] [s] of the scenario where every member's procedure is valid at every step (any
    member's, for the aliases ``all`` and ``best`` of :mod:`tracking.methods.selection`).

    Computed from the procedures' validity on the scenario's own geometry (no sampling). Useful to place a study
    window where the method applies (e.g. AoA1 in ``platoon`` needs a relative speed that the scenario reaches
    only after its start).
    """
    scn = scenario_by_name(scenario, tuple(overrides))
    link = link_geometry(scn.t, scn.tx, scn.relative_heading, scn.L, scn.ego_step_distance,
                         scn.target_step_distance)
    params = vehicle_preset(noise)
    any_member = is_alias(method)       # all / best: a step is valid where any member is
    ok = np.full(scn.n_steps, not any_member)
    for spec in method_specs(method, registry):
        v = spec.procedure_factory(**procedure_options(spec, qrx, aoa1_lag)).validity(link, params).valid
        ok = (ok | v) if any_member else (ok & v)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    return [(float(scn.t[a]), float(scn.t[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


def read_only(a: np.ndarray) -> np.ndarray:
    """``a`` made read-only in place (a setup is shared by runs: none may write into it); returns it."""
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class ScenarioMeasurement:
    """The measurement set-up on a scenario truth (``truth="scenario"``), identical for every run.

    Attributes
    ----------
    variances : tuple of SampledVariances
        Each member's σ_w² (K draws per step; the cache's own objects).
    member_obs : tuple of (n, m_i) bool
        Each member's valid observations.
    truth_G : tuple of (n, m_i)
        Each member's true G on the truth.
    R, bias : (n, m)
        σ_w² and sample bias of every observation, NaN where not valid.
    truth : (n, m)
        The true G of all members side by side.
    valid_obs : (n, m) bool
    valid : (n,) bool
    reason : (n,) str
        Why a step is not valid ("" where it is).
    sqrt_crlb_xy : (n, 2) [m]
        √ of the fused snapshot CRLB of (x11, y11).
    pcrlb : (n, nx, nx) or None
        The PCRLB on the truth with J_z over the observations where R is finite (None: not computed, or
        ``dropout`` > 0, when every run has its own mask).
    sqrt_pcrlb_xy : (n, 2) [m] or None
    correlations : (n, m, m) or None
        Correlation matrices of the stacked observations (:func:`observation_correlations`; AoA1's α̂, d̂_tr).
    """

    variances: tuple
    member_obs: tuple
    truth_G: tuple
    R: np.ndarray
    bias: np.ndarray
    truth: np.ndarray
    valid_obs: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    sqrt_crlb_xy: np.ndarray
    pcrlb: np.ndarray | None
    sqrt_pcrlb_xy: np.ndarray | None
    correlations: np.ndarray | None = None


@dataclass(frozen=True)
class VehicleSetup:
    """The deterministic part of a vehicle run (module docstring). Arrays are read-only.

    Attributes
    ----------
    config : StudyConfig
        The configuration it was prepared for (its ``seed`` plays no part).
    notes : tuple of str
        Notes of the set-up (a method allowed outside its assumptions, the matched model's simplifications).
    scenario : the scenario object; ``window`` : slice of its steps; ``t`` : (n,) [s]; ``dt`` [s]
    obs : ObservationFunction
    params : VehicleVLCParams
    procedures : tuple of Procedure
    nominal_link : LinkGeometry
        Link geometry of the scenario's truth over the window.
    X_nominal : (n, nx)
        The scenario's state path over the window.
    process : ProcessModel
    x0 : (nx,) or None
        Matched truth: the start state of the method's matched model.
    base : (n, nx) or None
        Matched truth with the known input: x̄ with x̄₀ = x0 (the truth is base + a process draw).
    inputs : (n, nx) or None
        Known inputs u_k of the filter's prediction (matched truth with the input).
    delayed : DelayedStateProcess or None
        A method observing an earlier instant (AoA1, tight coupling): the delayed-state process of the filter
        (stochastic cloning, :mod:`tracking.models.delayed_state`), with ``lag`` = Δt / step.
    offsets : (n, nx) or None
        F⁻¹ u_k of the members observing the previous instant (AoA1), 0 at step 0.
    P0, P0_chol : (nx, nx)
        Prior covariance diag(initial_sigma²) and its Cholesky factor.
    r_factor : float
        R of the filter = r_factor · σ_w².
    nominal_variances : tuple of SampledVariances or None
        ``truth="matched"`` with ``matched_variances="nominal"``: each member's σ_w² on the nominal link.
    measurement : ScenarioMeasurement or None
        ``truth="scenario"``: the whole measurement set-up on the truth.
    """

    config: StudyConfig
    notes: tuple
    scenario: object
    window: slice
    t: np.ndarray
    dt: float
    obs: object
    params: object
    procedures: tuple
    nominal_link: LinkGeometry
    X_nominal: np.ndarray
    process: ProcessModel
    x0: np.ndarray | None
    base: np.ndarray | None
    inputs: np.ndarray | None
    offsets: np.ndarray | None
    P0: np.ndarray
    P0_chol: np.ndarray
    r_factor: float
    nominal_variances: tuple | None
    measurement: ScenarioMeasurement | None
    delayed: object = None
    lag: int = 1

    @property
    def n(self) -> int:
        return int(self.t.shape[0])


class StackedMembers(NamedTuple):
    """The members' σ_w², biases and validity stacked in the method's observation order (:func:`stack_members`)."""

    R: np.ndarray
    bias: np.ndarray
    valid_obs: np.ndarray
    valid: np.ndarray
    reason: np.ndarray


def stack_members(R_parts, bias_parts, obs_parts, reasons) -> StackedMembers:
    """The members' σ_w², biases and validity masks stacked in the method's observation order, with the step's
    validity (every observation valid) and its reasons joined by "; "."""
    R = np.concatenate(R_parts, axis=1)
    bias = np.concatenate(bias_parts, axis=1)
    valid_obs = np.concatenate(obs_parts, axis=1)
    reason = reasons[0]
    for r in reasons[1:]:
        reason = np.where(reason == "", r, np.where(r == "", reason, np.char.add(np.char.add(reason, "; "), r)))
    return StackedMembers(R, bias, valid_obs, valid_obs.all(axis=1), reason)


def observation_correlations(procedures, link, params, slices, shape):
    """The correlation matrices ρ (n, m, m) of the stacked observations, block-diagonal over the members (independent
    noise between methods), each member's from its procedure's ``correlation`` (AoA1's α̂, d̂_tr); None when no
    member has correlated observations (R = diag σ_w²)."""
    if not any(hasattr(proc, "correlation") for proc in procedures):
        return None
    n, m = shape
    rho = np.broadcast_to(np.eye(m), (n, m, m)).copy()
    for proc, sl in zip(procedures, slices):
        if hasattr(proc, "correlation"):
            rho[:, sl, sl] = proc.correlation(link, params)
    return rho


def _scenario_measurement(config, obs, procedures, link, params, X_true, P0, process, cache, delayed=None,
                          lag=1) -> ScenarioMeasurement:
    """The measurement set-up on the scenario's truth (the variance loop of a run without its draws)."""
    svs, obs_parts, truth_parts, R_parts, bias_parts, reasons = [], [], [], [], [], []
    for spec, proc in zip(obs.specs, procedures):
        sv = cached_variances(proc, link, params, config.trials, method_entropy(config.variance_seed, spec.name),
                              config.path, cache, config.cache_dir)
        member_obs = sv.valid_obs
        svs.append(sv)
        obs_parts.append(member_obs)
        truth_parts.append(read_only(proc.truth(link)))
        R_parts.append(np.where(member_obs, sv.variances, np.nan))
        bias_parts.append(np.where(member_obs, sv.bias, np.nan))
        prefix = f"{spec.name}: " if len(obs.specs) > 1 else ""
        reasons.append(np.where(sv.valid, "", np.char.add(prefix, np.asarray(sv.reason, dtype=str))))
    R, bias, valid_obs, valid, reason = stack_members(R_parts, bias_parts, obs_parts, reasons)
    correlations = observation_correlations(procedures, link, params, obs.slices, R.shape)
    members = [(spec.snapshot_names, model, spec.truth(X_true, obs.D, obs.dt, lag), R[:, sl])
               for spec, model, sl in zip(obs.specs, obs.models, obs.slices)]
    crlb_xy = snapshot_bound(members, valid_obs.any(axis=1)).sqrt_diag(TX1_NOW)
    pc = sp = None
    if config.compute_pcrlb and config.dropout == 0:
        pc, sp = pcrlb_on_truth(obs, X_true, R, valid_obs, process, P0, delayed, correlations)
    return ScenarioMeasurement(
        variances=tuple(svs), member_obs=tuple(obs_parts), truth_G=tuple(truth_parts), R=read_only(R),
        bias=read_only(bias), truth=read_only(np.concatenate(truth_parts, axis=1)), valid_obs=read_only(valid_obs),
        valid=read_only(valid), reason=read_only(reason), sqrt_crlb_xy=read_only(crlb_xy),
        pcrlb=None if pc is None else read_only(pc), sqrt_pcrlb_xy=None if sp is None else read_only(sp),
        correlations=None if correlations is None else read_only(correlations))


def pcrlb_on_truth(obs, X_true, R_measured, valid_obs, process, P0, delayed=None,
                   correlations=None) -> tuple[np.ndarray, np.ndarray]:
    """PCRLB (n, nx, nx) and √ of its (x, y) diagonal (n, 2) [m], J_z on the truth from the σ_w² of the
    observations measured (``R_measured``: NaN where an observation is not). With a delayed-state process (AoA1)
    the bound is the delayed-state model's, in covariance form (its prior is singular), current block."""
    if delayed is None:
        Jz = true_measurement_information(obs, X_true, R_measured, valid_obs.any(axis=1))
        pc = pcrlb(process.F, process.Q, P0, Jz).bound
    else:
        Jz = DelayedObservation(obs, delayed).measurement_information(
            delayed.true_states(X_true), R_measured, valid_obs.any(axis=1), correlations)
        pc = pcrlb_covariance(delayed.F, delayed.Q, delayed.prior(X_true[0], P0)[1], Jz)[:, :NX, :NX]
    sp = np.sqrt(np.diagonal(pc, axis1=1, axis2=2)[:, [IX, IY]])
    return pc, sp


def prepare_vehicle(config: StudyConfig, cache: VarianceCache,
                    registry: Mapping[str, MethodSpec] = METHODS) -> VehicleSetup:
    """The set-up of every run of ``config`` (module docstring).

    Parameters
    ----------
    config : StudyConfig
    cache : VarianceCache
        Memo of the shared sampled variances (scenario truth, or matched truth with nominal variances).
    registry : mapping
        Method registry.

    Raises
    ------
    TrackingError
        Bad configuration, or a method outside its assumptions in the scenario (000 Section IV) unless
        ``config.allow_invalid``.
    """
    notes: list[str] = []
    ok, why = check_scenario(config.method, config.scenario, registry)
    if not ok:
        if not config.allow_invalid:
            raise TrackingError(f"method {config.method!r} is not valid in scenario {config.scenario!r}: {why} "
                                f"(allow_invalid=True studies the resulting bias)")
        notes.append(f"allowed outside its assumptions: {why}")

    scn = scenario_by_name(config.scenario, tuple(config.scenario_overrides))
    if not hasattr(scn, "tx1_relative_velocity"):
        raise TrackingError(f"scenario {config.scenario!r} is not a vehicle scenario (valid: "
                            f"{list(scenarios.VEHICLE_SCENARIOS)})")
    dt = 1.0 / float(scn.rate_hz)
    start = config.start
    if start == "valid":
        windows = valid_windows(config.scenario, config.method, config.noise, registry,
                                tuple(config.scenario_overrides), config.qrx, config.aoa1_lag)
        if not windows:
            raise TrackingError(f"start='valid': method {config.method!r} is valid at no step of scenario "
                                f"{config.scenario!r} ({config.noise} noise)")
        start = windows[0][0]
    win = scenario_window(scn, start, config.duration)
    t = scn.t[win].copy()
    n = t.shape[0]
    lag = config.aoa1_lag
    obs = observation_function(config.method, scn.L, scn.D, lag * dt, registry)     # its dt: AoA1's Δt
    params = vehicle_preset(config.noise)
    procedures = tuple(spec.procedure_factory(**config.procedure_options(spec)) for spec in obs.specs)
    nominal_link = link_geometry(t, scn.tx[win], scn.relative_heading[win], scn.L, scn.ego_step_distance[win],
                                 scn.target_step_distance[win])
    X_nominal = state_from_scenario(scn)[win]
    P0 = np.diag(np.square(config.initial_sigma))

    x0 = base = inputs = None
    if config.truth == "scenario":
        if None in (config.q_long, config.q_lat, config.q_yaw):
            tuned = scenario_process(scn, dt, win)
            process = ProcessModel(dt=dt,
                                   q_long=tuned.q_long if config.q_long is None else config.q_long,
                                   q_lat=tuned.q_lat if config.q_lat is None else config.q_lat,
                                   q_yaw=tuned.q_yaw if config.q_yaw is None else config.q_yaw)
        else:
            process = ProcessModel(dt=dt, q_long=config.q_long, q_lat=config.q_lat, q_yaw=config.q_yaw)
    else:
        process, x0, more = matched_process(obs.specs, X_nominal[0], dt, config.q_long, config.q_lat, config.q_yaw)
        notes += more
        x0 = read_only(np.array(x0, dtype=float))
        if config.matched_input:
            base = X_nominal.copy()
            base[0] = x0
            inputs = np.zeros((n, NX))
            inputs[1:] = base[1:] - process.predict_state(base[:-1])
    offsets = None
    if lag == 1 and inputs is not None and any(spec.previous_instant for spec in obs.specs):
        # the re-initiator's two-step fix back-steps one step over the known input: F⁻¹ u_k
        offsets = process.backstep(inputs)
        offsets[0] = 0.0
    delayed = None
    if config.coupling == "tight" and any(spec.previous_instant for spec in obs.specs):
        clone = next(spec.clone for spec in obs.specs if spec.previous_instant)
        delayed = DelayedStateProcess(process, lag, clone)     # stochastic cloning (tracking.models.delayed_state)

    measurement = nominal = None
    if config.truth == "scenario":
        measurement = _scenario_measurement(config, obs, procedures, nominal_link, params, X_nominal, P0, process,
                                            cache, delayed, lag)
    elif config.matched_variances == "nominal":
        nominal = tuple(cached_variances(proc, nominal_link, params, config.trials,
                                         method_entropy(config.variance_seed, spec.name), config.path, cache,
                                         config.cache_dir)
                        for spec, proc in zip(obs.specs, procedures))
    r_factor = config.r_scale * (r_correction_factor(config.trials) if config.r_correction else 1.0)
    return VehicleSetup(
        config=config, notes=tuple(notes), scenario=scn, window=win, t=read_only(t), dt=dt, obs=obs, params=params,
        procedures=procedures, nominal_link=nominal_link, X_nominal=read_only(X_nominal), process=process, x0=x0,
        base=None if base is None else read_only(base), inputs=None if inputs is None else read_only(inputs),
        offsets=None if offsets is None else read_only(offsets), delayed=delayed, lag=lag, P0=read_only(P0),
        P0_chol=read_only(np.linalg.cholesky(P0)), r_factor=float(r_factor), nominal_variances=nominal,
        measurement=measurement)
