"""The vehicle's part of a run: scenario or matched truth → signal-level measurements → the filter input
(:func:`prepare_vehicle_run`, a :class:`tracking.studies.prepared.PreparedRun` with a :class:`VehiclePart`) → the one
loop (:func:`filter_prepared`); its bounds are :mod:`tracking.studies.vehicle_bounds`, its result the common finish
(:func:`tracking.studies.finish.finish_run`).

:func:`tracking.studies.tracked_run.run_study` is a plain function of (:class:`StudyConfig`, seed) returning a
:class:`RunResult`, so a Monte Carlo runner can map it over ``SeedSequence.spawn`` children (serially or on Dask):
everything random comes from the seed, and a run's numbers do not depend on which process computes it.

Pipeline of a run
-----------------
1. **Truth.** ``truth="scenario"``: the Ackermann ground truth of ``scenarios.get(name)`` (state from
   :func:`tracking.models.vehicle.state_from_scenario`). ``truth="matched"``: a trajectory drawn from the filter's own
   process
   model. With ``matched_input=True`` (default) it is x_k = x̄_k + δ_k, x̄ the scenario's state path and δ a draw of
   the process model from δ₀ = 0 (:func:`tracking.models.vehicle.sample_trajectory`); equivalently
   x_{k+1} = F x_k + u_k + w_k with the known input u_k = x̄_{k+1} − F x̄_k (the scenario's manoeuvre), which the
   filter also applies in its prediction — the filter is exactly matched and the truth stays within process-noise
   distance of the scenario's geometry. With ``matched_input=False`` the truth is a free draw from x̄₀ (no input);
   over a manoeuvre it drifts away from the scenario's geometry. The method's assumptions are imposed on the model
   (:func:`matched_process`): PDoA (parallel vehicles) gets ψ = ω = 0 and q_yaw = 0; AoA1 (constant heading,
   vehicles moving along their headings) gets ω = 0, q_yaw = 0 and q_lat = 0 about the start heading. A drawn truth
   that leaves a method's validity (FOV, far field, SNR, ...) is *reported*: the procedure's validity at the truth
   marks those steps invalid (predict-only), with the reason.
2. **Sampled variances σ_w²** (the CRLB input of 000 eq. 17 and the filter's R): K = ``trials`` draws of the
   procedure per step, ddof = 1, also the sample bias. They depend only on the geometry and the condition, so they
   are cached (:class:`VarianceCache`) under a key made of the procedure (with its options), the noise preset, K,
   the seed of the variance draw, the sampling path and a digest of the link geometry. A scenario study reuses them
   across all Monte Carlo runs (variance seed = ``variance_seed``, not the run seed). A matched study samples them,
   by default (``matched_variances="truth"``), at each run's own truth geometry (exact; K draws per run, shared by
   the EKF and UKF runs of the same seed through the cache). ``"nominal"`` reuses the scenario geometry's variances
   at the same step instead: cheap, but approximate — the angle and range variances scale with distance, and a
   truth that drifts 0.5 m in range at 6 m (q_long = 0.1 m²/s³ over 2 s) has 15-35 % larger AoA variances than
   the nominal ones (measured: normalised measurement-error variances 1.03-1.35), which shows in the NIS.
   R is itself an estimate: with K trials of Gaussian errors E[σ²/σ̂²] = (K − 1)/(K − 3), so a filter whose R is
   the sampled variance has its NIS biased up by ≈ 2/(K − 3) (2 % at K = 100); the consistency checks choose K
   so that this stays below their resolution (``tests/tracking/test_consistency_checks.py``).
3. **Measurement**: one draw ``procedure.sample(link, params, rng, n_draws=1)`` at the truth geometry with the
   run's own generator; NaN at invalid steps.
4. **Filter** (:func:`tracking.filters.loop.run_filters`), initial estimate x̂₀ = x₀ + e, e ~ N(0, P₀),
   P₀ = diag(``initial_sigma``²).
5. **Bounds and consistency**: NEES against the truth (:func:`tracking.studies.finish.finish_run`); the snapshot
   CRLB of (x11, y11) at each step from the same step's σ_w² and the PCRLB (:mod:`tracking.metrics.pcrlb`) with
   J_z on the truth (:mod:`tracking.studies.vehicle_bounds`).

Scenario Q tuning (``truth="scenario"``, unless ``q_long`` / ``q_lat`` / ``q_yaw`` are given)
-------------------------------------------------------------------------------------------
The Ackermann truth is deterministic; the white-noise model covers its manoeuvres with the rule
(:func:`scenario_process`)::

    q_axis = max(a_peak,axis² · τ, q_floor,axis),   τ = 1 s,

where a_peak,axis is the largest relative acceleration of TX1 along the axis (ego-frame x = lateral, y =
longitudinal; finite differences of the scenario's analytic relative velocity) and the yaw term uses the peak
relative yaw acceleration. τ = 1 s is the time scale of the manoeuvres of 000 Section IV (the 6 s bump of
``platoon``, the 2 s steer of ``lane-change``): over τ a white noise of PSD q changes the velocity by √(q τ) ≈ a_peak τ,
the change the manoeuvre produces. Floors: q_long = q_lat = 0.01 m²/s³, q_yaw = 1e-4 rad²/s³ (a straight
constant-speed ``join`` has zero relative acceleration: the floor keeps the filter responsive). The resulting
values are stored in the result (``process``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from measurement.link import link_geometry, wrap_angle
from measurement.procedures.base import link_work
from measurement.procedures.base import residual as procedure_residual
from tracking.errors import TrackingError
from tracking.filters.initiation import FixInitiator
from tracking.filters.loop import run_filters
from tracking.filters.loose import filter_fixes as loose_fixes
from tracking.methods.delayed_observation import DelayedInitiator, DelayedObservation
from tracking.methods.registry import METHODS
from tracking.methods.selection import is_alias, is_selection
from tracking.methods.spec import MethodSpec
from tracking.models.vehicle import (
    ANGULAR_STATE,
    IPSI,
    IX,
    IY,
    NX,
    STATE_NAMES,
    sample_trajectory,
    tx_from_state,
)
from tracking.studies.axes import VEHICLE_AXES
from tracking.studies.config import StudyConfig
from tracking.studies.faults import FAULT_CHILD, inject_faults
from tracking.studies.prepared import FilteredRun, PreparedRun, RunBounds
from tracking.studies.results import RunResult
from tracking.studies.seeds import child_generator, filter_seed, seed_sequence
from tracking.studies.selection import MemberSelection, select_members
from tracking.studies.variances import VarianceCache, cached_variances
from tracking.studies.vehicle_process import matched_odometry
from tracking.studies.vehicle_setup import (
    VehicleSetup,
    observation_correlations,
    prepare_vehicle,
    stack_members,
    valid_windows,
)

DIVERGENCE_SIGMA_FACTOR = 10.0
"""After a divergence the re-initialisation's prior is widened by this many initial σ
(:class:`tracking.filters.initiation.FixInitiator`)."""

__all__ = ["DIVERGENCE_SIGMA_FACTOR", "VehiclePart", "filter_fixes", "filter_prepared", "link_from_states",
           "prepare_vehicle_run", "valid_windows"]


@dataclass(frozen=True)
class VehiclePart:
    """What only a vehicle run holds (:class:`tracking.studies.prepared.PlatformPart`): the seed-independent set-up
    it was prepared from (:func:`tracking.studies.vehicle_setup.prepare_vehicle`; None for a measurement table's run,
    :mod:`tracking.studies.track`) and, for ``--method best``, the member each step uses
    (:class:`tracking.studies.selection.MemberSelection`)."""

    setup: VehicleSetup | None
    selection: MemberSelection | None = None

    result_class: ClassVar[type] = RunResult
    axis_names: ClassVar[tuple] = VEHICLE_AXES
    axes: ClassVar[tuple] = (IX, IY)
    state_names: ClassVar[tuple] = STATE_NAMES
    angular_states: ClassVar[np.ndarray] = ANGULAR_STATE

    def result_extras(self, prep: PreparedRun, filtered: FilteredRun, bounds: RunBounds) -> dict:
        """The vehicle's own result field: the member selection (None without one)."""
        return {"selection": self.selection}


def link_from_states(X, t, L, D, ego_step, target_step):
    """The link geometry of a state sequence (TX from the rigid body, ψ from the state)."""
    return link_geometry(t, tx_from_state(X, D), X[:, IPSI], L, ego_step, target_step)


def check_setup(config: StudyConfig, setup: VehicleSetup) -> None:
    """Refuse a setup prepared for another configuration (any field but ``seed``)."""
    if not isinstance(setup, VehicleSetup):
        raise TrackingError(f"shared must hold the set-up of a vehicle study, got {type(setup).__name__}")
    config.check_prepared_for(setup.config)


class RunMeasurement(NamedTuple):
    """What a matched truth's measurement gives a run (:func:`_matched_measurement`), observations in the method's
    order: σ_w² (n, m), z (n, m), the bias of the K draws, per-observation and per-step validity and the reasons,
    the true G (n, m), every member's SNR, the first member's received power, and the observations' correlations
    (n, m, m) or None."""

    R: np.ndarray
    z: np.ndarray
    bias: np.ndarray
    valid_obs: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    truth: np.ndarray
    member_snr: list
    power: np.ndarray
    correlations: np.ndarray | None


def _matched_measurement(config, setup, ss, link, cache, meas_rng) -> RunMeasurement:
    """Variances, validity and the measurement of a matched truth (per run: its truth has its own geometry)."""
    obs, params = setup.obs, setup.params
    R_parts, bias_parts, z_parts, truth_parts, obs_parts, reasons = [], [], [], [], [], []
    member_snr, power = [], None
    for i, (spec, proc) in enumerate(zip(obs.specs, setup.procedures)):
        on_run_link = config.matched_variances == "truth"
        work = link_work(proc, link, params)        # the link's budget etc., once for all calls on it
        validity = proc.validity(link, params, **work)
        if on_run_link:
            entropy = [int(e) for e in np.atleast_1d(ss.entropy)] + list(ss.spawn_key) + [3, i]
            sv = cached_variances(proc, link, params, config.trials, entropy, config.path, cache, None, validity,
                                  work)
        else:
            sv = setup.nominal_variances[i]
        m_i = sv.variances.shape[1]
        member_obs = validity.observation_mask(m_i) & sv.valid_obs
        member_valid = member_obs.all(axis=1)
        member_reason = np.where(validity.valid, np.where(sv.valid, "", "nominal geometry: " + sv.reason),
                                 validity.reason)
        draws = proc.sample(link, params, meas_rng, 1, path=config.path, **work)[:, 0, :]
        truth_G = proc.truth(link)
        zi = truth_G + procedure_residual(proc, draws, truth_G)
        ang = np.asarray(proc.angular, dtype=bool)
        if ang.any():
            zi[:, ang] = wrap_angle(zi[:, ang])
        R_parts.append(np.where(member_obs, sv.variances, np.nan))
        bias_parts.append(np.where(member_obs, sv.bias, np.nan))
        z_parts.append(np.where(member_obs, zi, np.nan))
        truth_parts.append(truth_G)
        obs_parts.append(member_obs)
        prefix = f"{spec.name}: " if len(obs.specs) > 1 else ""
        reasons.append(np.where(member_valid, "", np.char.add(prefix, np.asarray(member_reason, dtype=str))))
        member_snr.append(sv.snr if on_run_link else proc.snr(link, params, **work))
        if power is None:
            power = sv.received_power if on_run_link else proc.received_power(link, params, **work)
    st = stack_members(R_parts, bias_parts, obs_parts, reasons)
    correlations = observation_correlations(setup.procedures, link, params, obs.slices, st.R.shape)
    return RunMeasurement(R=st.R, z=np.concatenate(z_parts, axis=1), bias=st.bias, valid_obs=st.valid_obs,
                          valid=st.valid, reason=st.reason, truth=np.concatenate(truth_parts, axis=1),
                          member_snr=member_snr, power=power, correlations=correlations)


def _scenario_measurement_draw(config, setup, meas_rng):
    """The measurement of a scenario truth: one draw per member on the shared set-up."""
    sm = setup.measurement
    z_parts = []
    for proc, member_obs, truth_G in zip(setup.procedures, sm.member_obs, sm.truth_G):
        draws = proc.sample(setup.nominal_link, setup.params, meas_rng, 1, path=config.path)[:, 0, :]
        zi = truth_G + procedure_residual(proc, draws, truth_G)
        ang = np.asarray(proc.angular, dtype=bool)
        if ang.any():
            zi[:, ang] = wrap_angle(zi[:, ang])
        z_parts.append(np.where(member_obs, zi, np.nan))
    return np.concatenate(z_parts, axis=1)


def prepare_vehicle_run(config: StudyConfig, seed=None, cache: VarianceCache | None = None,
                        registry: Mapping[str, MethodSpec] = METHODS,
                        shared: VehicleSetup | None = None) -> PreparedRun:
    """Everything of one tracked run before its filter: truth, variances, measurement, faults, the prior and the
    initiator (module docstring, steps 1-4), on the run's seed-independent set-up.

    Parameters
    ----------
    config : StudyConfig
    seed : int or numpy.random.SeedSequence, optional
        The run's seed (``config.seed`` if None). Children 0..3 of its SeedSequence draw the matched truth, the
        initial error, the measurement and (``matched_variances="truth"``) the variances.
    cache : VarianceCache, optional
        Variance memo (default: a new one for this call).
    registry : mapping
        Method registry (default :data:`tracking.methods.registry.METHODS`).
    shared : VehicleSetup, optional
        The set-up of ``config`` (:func:`tracking.studies.vehicle_setup.prepare_vehicle`), computed once for every
        run of a study; None: computed here. The numbers are the same either way.

    Returns
    -------
    PreparedRun
        Its part is a :class:`VehiclePart`.

    Raises
    ------
    TrackingError
        Bad configuration, or a method outside its assumptions in the scenario (000 Section IV) unless
        ``config.allow_invalid``; a ``shared`` set-up of another configuration.
    """
    t_start = time.perf_counter()
    ss = seed_sequence(config.seed if seed is None else seed)
    cache = VarianceCache() if cache is None else cache
    if shared is None:
        setup = prepare_vehicle(config, cache, registry)
    else:
        check_setup(config, shared)
        setup = shared
    notes: list[str] = list(setup.notes)
    scn, win, t, n, obs, process = setup.scenario, setup.window, setup.t.copy(), setup.n, setup.obs, setup.process

    # --- truth
    inputs = None
    if config.truth == "scenario":
        X_true = setup.X_nominal
    else:
        if config.matched_input:
            dev = sample_trajectory(np.zeros(NX), n, child_generator(ss, 0), process)
            X_true = setup.base + dev
            inputs = setup.inputs
        else:
            X_true = sample_trajectory(setup.x0, n, child_generator(ss, 0), process)
        d_rr, d_tt = matched_odometry(X_true, scn.ego_step_distance[win])
        link = link_from_states(X_true, t, scn.L, scn.D, d_rr, d_tt)

    # --- variances (R), validity and the measurement
    t_meas = time.perf_counter()
    meas_rng = child_generator(ss, 2)
    if config.truth == "scenario":
        sm = setup.measurement
        z = _scenario_measurement_draw(config, setup, meas_rng)
        R, bias, valid_obs, valid, reason, truth = sm.R, sm.bias, sm.valid_obs, sm.valid, sm.reason, sm.truth
        member_snr = [sv.snr for sv in sm.variances]
        correlations = sm.correlations
        power = sm.variances[0].received_power
        # the run's own copies of the shared arrays
        X_true, R, bias, valid_obs, valid, reason = (a.copy() for a in (X_true, R, bias, valid_obs, valid, reason))
    else:
        R, z, bias, valid_obs, valid, reason, truth, member_snr, power, correlations = _matched_measurement(
            config, setup, ss, link, cache, meas_rng)
    faults = inject_faults(z, truth, np.sqrt(R), obs.angular, child_generator(ss, FAULT_CHILD), config.dropout,
                           config.outliers, config.outlier_sigma)
    z = faults.z
    selection = None
    if is_alias(config.method):
        # all / best use each member where it is valid: a step is valid where any observation is
        valid = valid_obs.any(axis=1)
        reason = np.where(valid, "", reason)
    if is_selection(config.method):
        selection = select_members(obs, X_true, R, valid_obs, setup.lag)
        z = selection.mask(z, obs.slices)
    measurement_wall = time.perf_counter() - t_meas
    n_invalid = int(np.count_nonzero(~valid))
    if config.truth == "matched" and n_invalid:
        notes.append(f"matched truth: {n_invalid} of {n} steps with observations outside the method's validity "
                     f"(left out of the update); first reason: {reason[~valid][0]}")

    # --- filter inputs
    P0 = setup.P0.copy()
    x_hat0 = X_true[0] + setup.P0_chol @ child_generator(ss, 1).standard_normal(NX)
    offsets = None if inputs is None else setup.offsets
    R_filter = R * setup.r_factor if setup.r_factor != 1.0 else R
    initiator = (FixInitiator(obs, divergence_sigma=DIVERGENCE_SIGMA_FACTOR * np.asarray(config.initial_sigma),
                              gate_probability=config.gate_probability, offsets=offsets)
                 if config.reinitiate and config.coupling != "loose" else None)
    return PreparedRun(
        config=config, ss=ss, t_start=t_start, notes=notes, t=t, obs=obs, process=process, X_true=X_true, z=z,
        z_filter=z, R_filter=R_filter, sigma_w2=R, bias=bias, valid_obs=valid_obs, valid=valid, reason=reason,
        received_power=power, member_snr=member_snr, faults=faults, n_invalid=n_invalid,
        measurement_wall=measurement_wall, P0=P0, x_hat0=x_hat0, inputs=inputs, offsets=offsets, initiator=initiator,
        correlations=correlations, part=VehiclePart(setup, selection))


def filter_prepared(preps: Sequence[PreparedRun], per_state: bool = False) -> list[FilteredRun]:
    """The filter of prepared vehicle runs of one study, all of them through one call of the one loop
    (:func:`tracking.filters.loop.run_filters`; loose coupling: on their per-step position fixes).
    ``per_state``: single-state linearisations (one tracked run; a Monte Carlo chunk leaves it False,
    :func:`~tracking.filters.loop.run_filters`)."""
    first = preps[0]
    config = first.config
    if config.coupling == "loose":
        return filter_fixes(preps, per_state)

    def stack(name):
        arrays = [getattr(p, name) for p in preps]
        return None if arrays[0] is None else np.stack(arrays)

    delayed = first.part.setup.delayed
    seeds = [filter_seed(p.ss) for p in preps]            # a filter's own generators (pf): the run's own child
    if delayed is None:
        frs = run_filters(first.obs, first.process, config.filter_config(), stack("x_hat0"), stack("P0"),
                          stack("z"), stack("R_filter"), stack("inputs"), None,
                          [p.initiator for p in preps], stack("correlations"), per_state, seeds)
        return [filtered_run(p, fr) for p, fr in zip(preps, frs)]
    # AoA1: the delayed-state (stochastic cloning) filter; NEES, bounds and metrics on the current state
    priors = [delayed.prior(p.x_hat0, p.P0) for p in preps]
    inputs = [delayed.augment_input(p.inputs) for p in preps]
    frs = run_filters(DelayedObservation(first.obs, delayed), delayed, config.filter_config(),
                      np.stack([x for x, _ in priors]), np.stack([P for _, P in priors]), stack("z"),
                      stack("R_filter"), None if inputs[0] is None else np.stack(inputs), None,
                      [None if p.initiator is None else DelayedInitiator(p.initiator, NX) for p in preps],
                      stack("correlations"), per_state, seeds, keep=NX)
    return [filtered_run(p, fr) for p, fr in zip(preps, frs)]


def filtered_run(prep: PreparedRun, fr) -> FilteredRun:
    """A vehicle run's filter output: its residuals are the loop's innovations, its R the prepared one."""
    return FilteredRun(fr, fr.innovation, fr.innovation_var, prep.R_filter, fr.used)


def filter_fixes(preps: Sequence[PreparedRun], per_state: bool = False) -> list[FilteredRun]:
    """Loose coupling (:mod:`tracking.filters.loose`): each run's position fixes from its measured G and σ_w²,
    then all runs' fixes through one call of the one loop. The residuals of G are not available (NaN)."""
    first = preps[0]
    inputs = None if first.inputs is None else np.stack([p.inputs for p in preps])
    done = loose_fixes(first.obs, first.process, first.config.filter_config(), np.stack([p.x_hat0 for p in preps]),
                       np.stack([p.P0 for p in preps]), np.stack([p.z for p in preps]),
                       np.stack([p.R_filter for p in preps]), inputs, per_state,
                       [filter_seed(p.ss) for p in preps])
    out = []
    for prep, (fr, fix) in zip(preps, done):
        failed = f"; {fix.failed} steps without a fix (predict-only)" if fix.failed else ""
        prep.notes.append("loose coupling: the filter updated with per-step position fixes (R = their CRLB); "
                          f"NIS is the fixes' (dof = len(P)); per-observation residuals are not available{failed}")
        out.append(FilteredRun(fr, np.full_like(prep.z, np.nan), np.full_like(prep.z, np.nan), prep.R_filter, fr.used))
    return out
