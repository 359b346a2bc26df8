r"""One tracked robot run (method ``rss``): SIMO RSS of 001's receiver, per-photodiode noise from 002 eq. (5) with RSN.

One LED at l_T = (0, 0, 3) m facing down (001 Chapter 4: m = 1, P_T = 3 W), a robot carrying the SIMO receiver of
001 (N photodiodes of 25 mm², FOV 75°, layout from the scenario, by default N = 12, R = 5 cm, β* = 26.68°).
The robot's part of the one pipeline (:mod:`tracking.studies.platforms`): :func:`prepare_robot_run` gives a
:class:`tracking.studies.prepared.PreparedRun` with a :class:`RobotPart`, :func:`robot_filter` its filter with R at
the predicted state, :func:`robot_bounds` its bounds; the common finish (:func:`tracking.studies.finish.finish_run`)
makes the :class:`RobotRunResult` (a subclass of :class:`tracking.studies.results.RunResult`).
:func:`run_robot_study` is :func:`tracking.studies.tracked_run.run_study` with the robot's own options (``window_s``,
``noise``, ``initialise``).

State and process model
-----------------------
Known height (``robot``, ``robot-loop``; 001 eq. 3.11-3.17): x = [x, y, vx, vy] [m, m, m/s, m/s], the receiver
reference point l_R = (x, y, h) with h the scenario's (constant) height. Unknown height (``robot-3d``, or any robot
scenario with ``known_height=False``; 001 eq. 3.4-3.10, Fig. 4.6): x = [x, y, z, vx, vy, vz].

Nearly-constant velocity, continuous white-noise acceleration (Bar-Shalom et al. 2001, §6.2.2), dt = 1/200 s::

    x_{k+1} = F x_k (+ u_k) + w_k,   F = [[I, dt I], [0, I]],   Q = [[dt³/3 Σ, dt²/2 Σ], [dt²/2 Σ, dt Σ]]

with Σ = diag(q_h, q_h[, q_z]) [m²/s³] (isotropic horizontally: the robot turns; the blocks are
:func:`tracking.models.vehicle.cwna_block`). :class:`RobotProcessModel`.

The filters take the state as it is (4 or 6 entries; :mod:`tracking.models.robot`). Results are reported on the
physical state.

Measurement and noise
---------------------
The observation and its noise models are the method's (:mod:`tracking.methods.rss`: 002 eq. 5 windowed over one
step, or 001 Chapter 4's constant σ²).

How the filter and the bound treat the state-dependent variance
---------------------------------------------------------------
* **Measurements** are drawn with σ_n² at the *true* power f_n(l_R).
* **The filter** plugs in the *predicted* power: R_k = diag σ_n²(f_n(x̂_k⁻)) at its own prior x̂_k⁻ = F x̂_{k−1}
  (+ u_k). :func:`tracking.filters.loop.run_filters` takes R for the whole sequence up front, so this is computed as a
  fixed point (:func:`filter_with_predicted_noise`): pass 1 uses the signal-independent σ_T² part only (no state
  needed, nothing from the truth), every further pass uses the priors of the previous one, until the R used equals
  σ²(f(x̂⁻)) of the run's own priors to ``rtol`` = 1e-9 (relative). Pass 2 changes R by <= 9.1e-4 (the RSN share),
  a third would change it by ~1e-11: two passes are the rule; the count is stored (``r_passes``).
* **The bounds** (snapshot CRLB and the PCRLB's per-step measurement information) use the *true* state and σ_n² at
  the true power. Both are computed with and without the information carried by the variance itself,
  ½ tr(C⁻¹ ∂C/∂θ_i C⁻¹ ∂C/∂θ_j) = ½ Σ_n (∂σ_n²/∂θ_i)(∂σ_n²/∂θ_j) / σ_n⁴; the reported ``sqrt_crlb_*`` and
  ``sqrt_pcrlb_*`` *include* it (the exact bound of this Gaussian model; 002 eq. 12 in its SIMO form). Per
  photodiode it multiplies the weight 1/σ_n² by 1 + ½ (q / (R_p T))² / σ_n² = 1 + 1.03e-14 here: the two bounds
  agree to 1e-14 relative (``variance_term_ratio``), i.e. to rounding.

Studies
-------
``truth="matched"``: x_k = x̄_k + δ_k with x̄ the scenario's path (a known input u_k = x̄_k − F x̄_{k−1} that the
filter also applies, as in :mod:`tracking.studies.tracked_run`) and δ a draw of the filter's own process model
from δ₀ = 0. The truth is kept inside the room by construction: the horizontal part of x̄ is scaled towards the room
centre by the largest s ≤ 1 for which x̄ ± 4 σ_δ(t) (σ_δ(t)² = q_h t³/3, the deviation's variance) keeps every photodiode
(layout radius) inside the walls at every step; s is reported (``matched_scale``; 1 whenever the envelope fits,
e.g. the loop, or short windows). Nothing is rejected or reflected (that would break the match); a drawn truth that
still reaches a wall is counted in the notes. Default q_h = q_z = 1e-5 m²/s³ (velocity wander 3 mm/s per √s:
4 σ_δ = 0.10 m after 12 s, 0.21 m after 20 s).
``truth="scenario"``: the scenario's analytic path, with the rule of
:func:`tracking.studies.vehicle_process.scenario_process`: q_h = max(a_h,peak² τ, 0.01), q_z = max(a_z,peak² τ, 0.01)
[m²/s³], τ = 1 s, a_peak the largest horizontal / vertical acceleration (finite differences of the analytic
velocity). ``robot``: a_peak = 0.785 m/s²
(raised-cosine ramps), q_h = 0.617; ``robot-loop``: q_h = 0.025; ``robot-3d``: q_h = 0.025, q_z = 0.01.

Configuration mapping (:class:`tracking.studies.tracked_run.StudyConfig` is shared with the vehicles): ``q_long`` → q_h,
``q_lat`` → q_z (default: q_h), ``q_yaw`` unused; ``initial_sigma`` left at the vehicle default means
:data:`ROBOT_INITIAL_SIGMA_2D` / :data:`ROBOT_INITIAL_SIGMA_3D`, otherwise its entries are read in the robot state
order (2-D: the first four); ``noise`` names the noise model, ``"signal-dependent"`` (the default, the model above)
or ``"constant"`` (:class:`tracking.methods.rss.ConstantNoise`, 001 Chapter 4's σ² = 1.8e-16 W² per photodiode,
state-independent, so the bounds have no variance term); ``trials``, ``path``, ``variance_seed`` do not apply (the
noise models are analytic).

Initialisation (``initialise`` of :func:`run_robot_study`). One RSS snapshot fixes l_R to < 1 mm (σ_n ≈ 0.56 nW),
so the prior matters: a prior 10 cm off leaves a second-order residual ½ eᵀ∇²f e ≈ 70 σ_n that no linearised update
absorbs (the NIS gate rejects every update), and even 1 cm (≈ 0.7 σ_n) biases the first Gauss-Newton-like update
by ~0.25 mm: measured over 200 matched runs (``robot``, same seeds), ANEES over steps 3-20 is 4.29 from a 1 cm
prior draw and 4.04 from a 1 mm one (n_x = 4; EKF and UKF alike), and the excess has gone by step 50. The
default therefore starts like a practitioner would: the position is the snapshot MLE of step 0 (001 eq. 4.5,
:func:`snapshot_fix`, started from the 1 cm prior draw) with its CRLB as covariance, the velocity a prior draw
(σ 0.3 m/s); z_0 is not reused by the filter, and the PCRLB counts it as a measurement (with a σ = 1 m position
prior). ``initialise="prior"`` gives the vehicles' x̂₀ = x₀ + e, e ~ N(0, P₀).
"""


from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from scenarios.indoor import RobotScenario
from scenarios.registry import ROBOT_SCENARIOS
from tracking.errors import TrackingError
from tracking.filters.chi2 import chi2_ppf
from tracking.methods.rss import (
    ROBOT_METHOD,
    RobotNoise,
    SimoObservation,
    robot_noise,
    robot_receiver,
)
from tracking.methods.rss_bounds import rss_measurement_information, snapshot_bounds, snapshot_fix
from tracking.metrics.pcrlb import pcrlb
from tracking.models.robot import MATCHED_Q_ROBOT, RobotProcessModel
from tracking.studies.axes import TRACKED_POINTS
from tracking.studies.faults import FAULT_CHILD, inject_faults
from tracking.studies.finish import finish_run
from tracking.studies.prepared import FilteredRun, PreparedRun, RunBounds
from tracking.studies.results import RobotRunResult
from tracking.studies.robot_filter import (
    PredictedNoiseRun,
    filter_with_predicted_noise,
    filter_with_predicted_noise_batched,
)
from tracking.studies.robot_truth import (
    WALL_SIGMAS,
    initial_sigma,
    matched_scale,
    scenario_process_robot,
    scenario_state,
)
from tracking.studies.scenario_input import scenario_by_name, scenario_window
from tracking.studies.seeds import child_generator, filter_seed, seed_sequence

INITIALISATIONS = ("mle", "prior")

MLE_BOUND_PRIOR_SIGMA = 1.0
"""σ [m] of the position prior of the PCRLB when the filter starts from the step-0 snapshot MLE (the robot is
somewhere in the room: its information, 1 m⁻², is < 3e-6 of one snapshot's anywhere in the room)."""




@dataclass(frozen=True)
class RobotPart:
    """What only a robot run holds (:class:`tracking.studies.prepared.PlatformPart`): the scenario (its LED and
    room), the matched path's scale towards the room centre, ``P0_bound`` the PCRLB's prior covariance, whether the
    height is known (the tracked point's dimension, :attr:`dim`, is 2 then, 3 otherwise) and the state's names. The
    noise model and the receiver are the run's observation's (``prep.obs.noise``, ``prep.obs.receiver``), the
    receiver's true point its position at the truth (``prep.obs.position(prep.X_true)``)."""

    scenario: RobotScenario
    matched_scale: float
    P0_bound: np.ndarray
    known_height: bool
    state_names: tuple

    result_class: ClassVar[type] = RobotRunResult

    @property
    def dim(self) -> int:
        return 2 if self.known_height else 3

    @property
    def axis_names(self) -> tuple:
        return ("x", "y", "z")[:self.dim]

    @property
    def axes(self) -> tuple:
        return tuple(range(self.dim))

    @property
    def angular_states(self) -> np.ndarray:
        return np.zeros(len(self.state_names), dtype=bool)

    def result_extras(self, prep: PreparedRun, filtered: FilteredRun, bounds: RunBounds) -> dict:
        """The robot's own result fields (:class:`tracking.studies.results.RobotRunResult`): the receiver, the room,
        the noise model, the variance-only bounds (``bounds.extras``) and the R fixed point's record
        (``filtered.extras``); a robot run chooses no members (``selection`` None)."""
        receiver = prep.obs.receiver
        return dict(
            tracked_point=TRACKED_POINTS["robot"], known_height=self.known_height, matched_scale=self.matched_scale,
            pd_offsets=receiver.offsets.copy(), pd_normals=receiver.normals.copy(),
            led=np.asarray(self.scenario.led).copy(), room=np.asarray(self.scenario.room).copy(),
            noise_model=prep.obs.noise, selection=None, **bounds.extras, **filtered.extras)


def run_robot_study(config, seed=None, cache=None, registry=None, *, window_s: float | None = None,
                    noise: RobotNoise | None = None, initialise: str = "mle") -> RobotRunResult:
    """One tracked robot run with the SIMO RSS tracker (module docstring), with the robot's own options
    (``window_s``, ``noise``, ``initialise``) that :func:`tracking.studies.tracked_run.run_study` leaves at their
    defaults: :func:`prepare_robot_run`, :func:`robot_filter`, :func:`robot_bounds` and the common finish
    (:func:`tracking.studies.finish.finish_run`). Parameters as :func:`prepare_robot_run`.
    """
    prep = prepare_robot_run(config, seed, cache, registry, window_s=window_s, noise=noise, initialise=initialise)
    return finish_run(prep, robot_filter([prep], single=True)[0], robot_bounds([prep])[0])


def prepare_robot_run(config, seed=None, cache=None, registry=None, *, window_s: float | None = None,
                      noise: RobotNoise | None = None, initialise: str = "mle") -> PreparedRun:
    """One robot run up to its filter: truth, process, measurements, faults, the prior (module docstring).

    Parameters
    ----------
    config : tracking.studies.config.StudyConfig
        ``scenario`` in ``scenarios.ROBOT_SCENARIOS``, ``method == "rss"``; the field mapping of the module
        docstring.
    seed : int or numpy.random.SeedSequence, optional
        The run's seed (``config.seed`` if None). Children 0, 1, 2 of its SeedSequence draw the matched deviation,
        the initial error and the measurement noise (as in :func:`tracking.studies.tracked_run.run_study`).
    cache, registry
        Accepted for the common signature; unused (the robot's σ_n² are analytic, its method is fixed).
    window_s : float [s], optional
        Averaging window T of an RSS sample (default: one step, 1 / rate).
    noise : RobotNoise or ConstantNoise, optional
        Overrides the noise model that ``config.noise`` names (``window_s`` is then ignored).
    initialise : {"mle", "prior"}
        ``"mle"`` (default): the initial position is the snapshot MLE of step 0 with its CRLB as covariance
        (:func:`snapshot_fix`, started from the prior draw x₀ + e, e ~ N(0, P₀), and refused — back to that draw,
        with a note — if it is not within the 0.9999 χ² region of that prior; step 0 is then predict-only for the
        filter, and the PCRLB takes z_0 as a measurement with an uninformative σ = 1 m position prior); the velocity
        is a draw from its prior around the truth.
        ``"prior"``: the whole initial state is a draw x̂₀ = x₀ + e, e ~ N(0, P₀) (as for the vehicles).

    Returns
    -------
    PreparedRun
        Its part is a :class:`RobotPart`.

    Raises
    ------
    TrackingError
        A method other than ``rss``, a vehicle scenario, a known height that varies, or a matched window too long
        for its q (module docstring).
    """

    t_start = time.perf_counter()
    if initialise not in INITIALISATIONS:
        raise TrackingError(f"initialise must be one of {list(INITIALISATIONS)}, got {initialise!r}")
    if config.method != ROBOT_METHOD:
        raise TrackingError(f"method must be {ROBOT_METHOD!r} for the robot tracker, got {config.method!r}")
    if config.scenario not in ROBOT_SCENARIOS:
        raise TrackingError(f"method {ROBOT_METHOD!r} needs a robot scenario ({', '.join(ROBOT_SCENARIOS)}), got "
                            f"{config.scenario!r}")
    ss = seed_sequence(config.seed if seed is None else seed)
    notes: list[str] = []
    scn = scenario_by_name(config.scenario, tuple(config.scenario_overrides))
    if bool(dict(scn.parameters).get("rotates_with_robot", False)):
        raise TrackingError("a layout that turns with the robot is not supported: tracking.filters.run_filter does "
                            "not pass the step index to the measurement function")
    dt = 1.0 / float(scn.rate_hz)
    # every photodiode observes from the first step: "valid" starts at t = 0
    win = scenario_window(scn, 0.0 if config.start == "valid" else config.start, config.duration)
    t = scn.t[win].copy()
    n = t.shape[0]
    known = bool(scn.known_height)
    dim = 2 if known else 3
    z_true = np.asarray(scn.receiver, dtype=float)[win, 2]
    if known and np.ptp(z_true) > 1e-12:
        raise TrackingError(f"scenario {config.scenario!r} says known_height but its height varies by "
                            f"{float(np.ptp(z_true))!r} m")
    if noise is None:
        noise = robot_noise(config.noise, dt if window_s is None else window_s)
    receiver = robot_receiver(scn)
    obs = SimoObservation(receiver, noise, known, float(z_true[0]))
    layout_radius = float(np.max(np.hypot(receiver.offsets[:, 0], receiver.offsets[:, 1])))
    X_nominal = scenario_state(scn, win, dim)
    half = np.asarray(scn.room, dtype=float)[:2] / 2.0

    # --- truth and process model
    inputs = None
    scale = 1.0
    if config.truth == "scenario":
        X_true = X_nominal
        if config.q_long is None:
            process = scenario_process_robot(scn, dt, win, dim)
            if config.q_lat is not None:
                process = RobotProcessModel(dim, process.q_h, config.q_lat, dt)
        else:
            process = RobotProcessModel(dim, config.q_long, config.q_long if config.q_lat is None else config.q_lat,
                                        dt)
    else:
        q_h = MATCHED_Q_ROBOT if config.q_long is None else config.q_long
        q_z = q_h if config.q_lat is None else config.q_lat
        process = RobotProcessModel(dim, q_h, q_z, dt)
        scale = matched_scale(X_nominal, t, q_h, half, layout_radius)
        base = X_nominal.copy()
        base[:, [0, 1, dim, dim + 1]] *= scale
        if scale < 1.0:
            notes.append(f"matched truth: mean path scaled by {scale:.4f} towards the room centre to keep the "
                         f"{WALL_SIGMAS:g}σ deviation envelope inside the walls")
        X_true = base + process.sample(np.zeros(process.nx), n, child_generator(ss, 0))
        inputs = np.zeros((n, process.nx))
        inputs[1:] = base[1:] - base[:-1] @ process.F.T
        beyond = np.max(np.abs(X_true[:, :2]) - (half - layout_radius), axis=1) > 0
        if np.any(beyond):
            notes.append(f"matched truth: {int(np.count_nonzero(beyond))} of {n} steps put a photodiode beyond a "
                         f"wall (kept: the RSS model has no walls)")
    L_true = obs.position(X_true)

    # --- measurements at the truth
    t_meas = time.perf_counter()
    f_true, _, visible = obs.terms(L_true)
    R_true = noise.variance(f_true)
    z = f_true + np.sqrt(R_true) * child_generator(ss, 2).standard_normal(f_true.shape)
    z = np.where(visible, z, np.nan)
    R_true_obs = np.where(visible, R_true, np.nan)
    # each photodiode is one observation: one outside the FOV is one invalid observation (the others update)
    faults = inject_faults(z, f_true, np.sqrt(R_true), obs.angular, child_generator(ss, FAULT_CHILD),
                           config.dropout, config.outliers, config.outlier_sigma)
    z = faults.z
    measurement_wall = time.perf_counter() - t_meas
    valid = np.all(visible, axis=1)
    reason = np.full(n, "", dtype=object)
    for k in np.flatnonzero(~valid):
        dropped = np.flatnonzero(~visible[k]) + 1
        reason[k] = ("no photodiode sees the LED (predict-only)" if dropped.size == visible.shape[1] else
                     f"photodiode(s) {', '.join(map(str, dropped))} outside the FOV (dropped)")
    reason = reason.astype(str)
    n_invalid = int(np.count_nonzero(~valid))
    if n_invalid:
        notes.append(f"{n_invalid} of {n} steps with photodiodes outside the FOV; first: {reason[~valid][0]}")

    # --- filter (R at the predicted state)
    sig0 = initial_sigma(config, dim)
    if sig0.shape != (process.nx,) or not np.all(np.isfinite(sig0) & (sig0 > 0)):
        raise TrackingError(f"initial_sigma must give {process.nx} values > 0 for the robot state "
                            f"{process.state_names}, got {config.initial_sigma!r}")
    P0 = np.diag(sig0**2)
    draw = sig0 * child_generator(ss, 1).standard_normal(process.nx)
    x_hat0 = X_true[0] + draw
    P0_bound = P0
    z_filter = z
    if initialise == "mle":
        # the MLE starts from the prior draw (the robot's rough start pose); a fix inconsistent with that prior
        # (a local minimum of 4.5) is refused
        start = obs.position(x_hat0)
        fixed = snapshot_fix(obs, z[0], start)
        if fixed is not None:
            d = fixed[0] - x_hat0[:dim]
            if float(d @ np.linalg.solve(P0[:dim, :dim] + fixed[1], d)) > chi2_ppf(0.9999, dim):
                fixed = None
        if fixed is None:
            notes.append("snapshot MLE at step 0 failed or disagrees with the prior: started from the prior draw")
        else:
            # the first snapshot initialises the position (and is not used again); the velocity keeps its prior
            x_hat0[:dim], P0[:dim, :dim] = fixed
            z_filter = z.copy()
            z_filter[0] = np.nan
            # the bound sees the same data: z_0 as a measurement, an uninformative position prior
            P0_bound = np.diag(np.concatenate([np.full(dim, MLE_BOUND_PRIOR_SIGMA**2), sig0[dim:] ** 2]))
    with np.errstate(divide="ignore", invalid="ignore"):
        snr = np.where(visible, f_true**2 / R_true, 0.0)
    return PreparedRun(
        config=config, ss=ss, t_start=t_start, notes=notes, t=t, obs=obs, process=process, X_true=X_true, z=z,
        z_filter=z_filter, R_filter=None, sigma_w2=R_true_obs, bias=np.where(visible, 0.0, np.nan),
        valid_obs=visible, valid=valid, reason=reason, received_power=f_true, member_snr=[snr], faults=faults,
        n_invalid=n_invalid, measurement_wall=measurement_wall, P0=P0, x_hat0=x_hat0, inputs=inputs, offsets=None,
        initiator=None, correlations=None,
        part=RobotPart(scenario=scn, matched_scale=scale, P0_bound=P0_bound, known_height=known,
                       state_names=process.state_names))


def robot_filter(preps: Sequence[PreparedRun], single: bool = False) -> list[FilteredRun]:
    """The robot's filter with R at the predicted state (:mod:`tracking.studies.robot_filter`) for prepared robot
    runs of one study: one run (``single``) through the one-run fixed point, several with their passes together."""
    first = preps[0]
    config = first.config
    if single and len(preps) == 1:
        prs = [filter_with_predicted_noise(first.obs, first.process, config.filter_config(), first.x_hat0, first.P0,
                                           first.z_filter, first.inputs, r_scale=config.r_scale,
                                           seed=filter_seed(first.ss))]
    else:
        inputs = None if first.inputs is None else np.stack([p.inputs for p in preps])
        prs = filter_with_predicted_noise_batched(first.obs, first.process, config.filter_config(),
                                                  np.stack([p.x_hat0 for p in preps]),
                                                  np.stack([p.P0 for p in preps]),
                                                  np.stack([p.z_filter for p in preps]), inputs,
                                                  r_scale=config.r_scale, seeds=[filter_seed(p.ss) for p in preps])
    return [filtered_run(p, pr) for p, pr in zip(preps, prs)]


def filtered_run(prep: PreparedRun, pr: PredictedNoiseRun) -> FilteredRun:
    """A robot run's filter output: the R it used (× ``r_scale``), the photodiodes its updates used, the fixed
    point's record; what the filter left out goes into the run's notes."""
    fr, r_scale = pr.run, prep.config.r_scale
    extra = int(np.count_nonzero(np.isfinite(prep.z_filter) & ~pr.used))
    if extra:
        prep.notes.append(f"filter: {extra} observations left out because the prior puts the LED outside that "
                          f"photodiode's FOV (observed at the truth)")
    if not pr.converged:
        prep.notes.append(f"predicted-state R fixed point not converged after {pr.passes} passes (relative mismatch "
                          f"{pr.mismatch:.3g})")
    return FilteredRun(fr, fr.innovation, fr.innovation_var, pr.R * r_scale if r_scale != 1.0 else pr.R,
                       pr.used & fr.updated[:, None], {"r_passes": pr.passes, "r_mismatch": pr.mismatch})


def robot_bounds(preps: Sequence[PreparedRun], single: bool = False) -> list[RunBounds]:
    """Each robot run's bounds on its truth (module docstring): the snapshot √CRLB and the PCRLB of l_R with the
    variance term (001 eq. 3.4-3.17, 002 eq. 12), and as extras the same without it and the term's largest weight
    ratio per step."""
    return [robot_run_bounds(p) for p in preps]


def robot_run_bounds(prep: PreparedRun) -> RunBounds:
    """One robot run's bounds (:func:`robot_bounds`)."""
    part, n, visible = prep.part, prep.t.shape[0], prep.valid_obs
    dim = part.dim
    sb = snapshot_bounds(prep.obs, prep.obs.position(prep.X_true))
    if prep.config.compute_pcrlb:
        F, Q = prep.process.F, prep.process.Q
        pc = pcrlb(F, Q, part.P0_bound, rss_measurement_information(prep.obs, prep.X_true, visible, exact=True)).bound
        pc_vo = pcrlb(F, Q, part.P0_bound,
                      rss_measurement_information(prep.obs, prep.X_true, visible, exact=False)).bound
        sp = np.sqrt(np.diagonal(pc, axis1=1, axis2=2)[:, :dim])
        sp_vo = np.sqrt(np.diagonal(pc_vo, axis1=1, axis2=2)[:, :dim])
    else:
        pc, sp, sp_vo = None, np.full((n, dim), np.nan), np.full((n, dim), np.nan)
    # σ_w² is σ_n² at the truth where visible (NaN elsewhere, where the ratio is 0)
    ratio = np.max(np.where(visible, 0.5 * prep.obs.noise.slope**2 / prep.sigma_w2, 0.0), axis=1)
    return RunBounds(sb.sqrt_diag(exact=True), pc, sp,
                     {"sqrt_crlb_variance_only": sb.sqrt_diag(exact=False), "sqrt_pcrlb_variance_only": sp_vo,
                      "variance_term_ratio": ratio})
