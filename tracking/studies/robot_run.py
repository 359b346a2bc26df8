r"""One tracked robot run (method ``rss``): SIMO RSS of 001's receiver, per-photodiode noise from 002 eq. (5) with RSN.

One LED at l_T = (0, 0, 3) m facing down (001 Chapter 4: m = 1, P_T = 3 W), a robot carrying the SIMO receiver of
001 (N photodiodes of 25 mm², FOV 75°, layout from the scenario, by default N = 12, R = 5 cm, β* = 26.68°).
:func:`run_robot_study` is the robot counterpart of :func:`tracking.studies.run.run_study` (same arguments, returns a
:class:`RobotRunResult`, a subclass of :class:`tracking.studies.run.RunResult`).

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
filter also applies, as in :mod:`tracking.studies.run`) and δ a draw of the filter's own process model from δ₀ = 0. The
truth is kept inside the room by construction: the horizontal part of x̄ is scaled towards the room centre by the
largest s ≤ 1 for which x̄ ± 4 σ_δ(t) (σ_δ(t)² = q_h t³/3, the deviation's variance) keeps every photodiode
(layout radius) inside the walls at every step; s is reported (``matched_scale``; 1 whenever the envelope fits,
e.g. the loop, or short windows). Nothing is rejected or reflected (that would break the match); a drawn truth that
still reaches a wall is counted in the notes. Default q_h = q_z = 1e-5 m²/s³ (velocity wander 3 mm/s per √s:
4 σ_δ = 0.10 m after 12 s, 0.21 m after 20 s).
``truth="scenario"``: the scenario's analytic path, with the rule of
:func:`tracking.studies.vehicle_process.scenario_process`: q_h = max(a_h,peak² τ, 0.01), q_z = max(a_z,peak² τ, 0.01)
[m²/s³], τ = 1 s, a_peak the largest horizontal / vertical acceleration (finite differences of the analytic
velocity). ``robot``: a_peak = 0.785 m/s²
(raised-cosine ramps), q_h = 0.617; ``robot-loop``: q_h = 0.025; ``robot-3d``: q_h = 0.025, q_z = 0.01.

Configuration mapping (:class:`tracking.studies.run.StudyConfig` is shared with the vehicles): ``q_long`` → q_h,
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
from dataclasses import dataclass

import numpy as np

from measurement.rss.simo import SimoReceiver
from scenarios.indoor import RobotScenario
from scenarios.registry import ROBOT_SCENARIOS
from tracking.errors import TrackingError
from tracking.filters.chi2 import chi2_ppf
from tracking.methods.rss import (
    ROBOT_METHOD,
    ConstantNoise,
    RobotNoise,
    SimoObservation,
    robot_noise,
    robot_receiver,
)
from tracking.methods.rss_bounds import rss_measurement_information, snapshot_bounds, snapshot_fix
from tracking.metrics.consistency import nees as nees_fn
from tracking.metrics.pcrlb import pcrlb
from tracking.metrics.whiteness import filter_whitened
from tracking.models.robot import MATCHED_Q_ROBOT, RobotProcessModel
from tracking.studies.axes import TRACKED_POINTS
from tracking.studies.config import StudyConfig
from tracking.studies.faults import FAULT_CHILD, InjectedFaults, inject_faults
from tracking.studies.results import RobotRunResult
from tracking.studies.robot_filter import filter_with_predicted_noise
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




# ---------------------------------------------------------------------------------------------------------------
# noise


@dataclass(frozen=True)
class PreparedRobotRun:
    """A robot run up to its filter (:func:`prepare_robot_run`); :func:`finish_robot_run` completes it.

    Arrays are time-major over the window's n steps and the N photodiodes: ``X_true`` (n, nx), ``L_true`` (n, 3)
    the receiver's reference point, ``f_true`` / ``R_true`` (n, N) the true RSS and its σ_n², ``R_true_obs`` the
    same at the visible photodiodes (NaN elsewhere), ``visible`` (n, N), ``z`` (n, N) the measurement after the
    faults, ``z_filter`` what the filter takes (step 0 left out when the snapshot MLE started the track),
    ``inputs`` (n, nx) the matched truth's known input or None. ``P0`` is the filter's prior covariance,
    ``P0_bound`` the PCRLB's, ``scale`` the matched path's scale towards the room centre, ``notes`` the run's list
    of notes.
    """

    config: StudyConfig
    ss: np.random.SeedSequence
    t_start: float
    notes: list
    t: np.ndarray
    n: int
    known: bool
    dim: int
    noise: RobotNoise | ConstantNoise
    receiver: SimoReceiver
    obs: SimoObservation
    scn: RobotScenario
    X_true: np.ndarray
    process: RobotProcessModel
    scale: float
    L_true: np.ndarray
    f_true: np.ndarray
    visible: np.ndarray
    R_true: np.ndarray
    R_true_obs: np.ndarray
    z: np.ndarray
    faults: InjectedFaults
    measurement_wall: float
    valid: np.ndarray
    reason: np.ndarray
    n_invalid: int
    P0: np.ndarray
    x_hat0: np.ndarray
    P0_bound: np.ndarray
    z_filter: np.ndarray
    inputs: np.ndarray | None


def run_robot_study(config, seed=None, cache=None, registry=None, *, window_s: float | None = None,
                    noise: RobotNoise | None = None, initialise: str = "mle") -> RobotRunResult:
    """One tracked robot run with the SIMO RSS tracker (module docstring); the signature of
    :func:`tracking.studies.run.run_study`: :func:`prepare_robot_run`, the filter with R at the predicted state
    (:func:`tracking.studies.robot_filter.filter_with_predicted_noise`), :func:`finish_robot_run`. Parameters as
    :func:`prepare_robot_run`.
    """
    prep = prepare_robot_run(config, seed, cache, registry, window_s=window_s, noise=noise, initialise=initialise)
    pr = filter_with_predicted_noise(prep.obs, prep.process, config.filter_config(), prep.x_hat0, prep.P0,
                                     prep.z_filter, prep.inputs, r_scale=config.r_scale, seed=filter_seed(prep.ss))
    return finish_robot_run(prep, pr)


def prepare_robot_run(config, seed=None, cache=None, registry=None, *, window_s: float | None = None,
                      noise: RobotNoise | None = None, initialise: str = "mle") -> PreparedRobotRun:
    """One robot run up to its filter: truth, process, measurements, faults, the prior (module docstring).

    Parameters
    ----------
    config : tracking.studies.config.StudyConfig
        ``scenario`` in ``scenarios.ROBOT_SCENARIOS``, ``method == "rss"``; the field mapping of the module
        docstring.
    seed : int or numpy.random.SeedSequence, optional
        The run's seed (``config.seed`` if None). Children 0, 1, 2 of its SeedSequence draw the matched deviation,
        the initial error and the measurement noise (as in :func:`tracking.studies.run.run_study`).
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
    PreparedRobotRun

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
    return PreparedRobotRun(config=config, ss=ss, t_start=t_start, notes=notes, t=t, n=n, known=known, dim=dim,
        noise=noise, receiver=receiver, obs=obs, scn=scn, X_true=X_true, process=process, scale=scale,
        L_true=L_true, f_true=f_true, visible=visible, R_true=R_true, R_true_obs=R_true_obs, z=z, faults=faults,
        measurement_wall=measurement_wall, valid=valid, reason=reason, n_invalid=n_invalid, P0=P0, x_hat0=x_hat0,
        P0_bound=P0_bound, z_filter=z_filter, inputs=inputs)


def finish_robot_run(prep: PreparedRobotRun, pr) -> RobotRunResult:
    """Consistency and bounds of a filtered robot run (``pr``: its
    :class:`~tracking.studies.robot_filter.PredictedNoiseRun`) → :class:`RobotRunResult`."""
    config = prep.config
    t_start = prep.t_start
    notes = prep.notes
    t = prep.t
    n = prep.n
    known = prep.known
    dim = prep.dim
    noise = prep.noise
    receiver = prep.receiver
    obs = prep.obs
    scn = prep.scn
    X_true = prep.X_true
    process = prep.process
    scale = prep.scale
    L_true = prep.L_true
    f_true = prep.f_true
    visible = prep.visible
    R_true = prep.R_true
    R_true_obs = prep.R_true_obs
    z = prep.z
    faults = prep.faults
    measurement_wall = prep.measurement_wall
    valid = prep.valid
    reason = prep.reason
    n_invalid = prep.n_invalid
    P0 = prep.P0
    P0_bound = prep.P0_bound
    z_filter = prep.z_filter
    ss = prep.ss
    fr = pr.run
    extra = int(np.count_nonzero(np.isfinite(z_filter) & ~pr.used))
    if extra:
        notes.append(f"filter: {extra} observations left out because the prior puts the LED outside that "
                     f"photodiode's FOV (observed at the truth)")
    if not pr.converged:
        notes.append(f"predicted-state R fixed point not converged after {pr.passes} passes (relative mismatch "
                     f"{pr.mismatch:.3g})")
    nx = process.nx
    x_est, P_est = fr.x, fr.P

    # --- consistency and bounds (truth)
    nees = nees_fn(X_true, x_est, P_est, angular=np.zeros(nx, dtype=bool))
    err = x_est - X_true
    sb = snapshot_bounds(obs, L_true)
    crlb_axes = sb.sqrt_diag(exact=True)
    crlb_axes_vo = sb.sqrt_diag(exact=False)
    if config.compute_pcrlb:
        Jz = rss_measurement_information(obs, X_true, visible, exact=True)
        Jz_vo = rss_measurement_information(obs, X_true, visible, exact=False)
        pc = pcrlb(process.F, process.Q, P0_bound, Jz).bound
        pc_vo = pcrlb(process.F, process.Q, P0_bound, Jz_vo).bound
        sp = np.sqrt(np.diagonal(pc, axis1=1, axis2=2)[:, :dim])
        sp_vo = np.sqrt(np.diagonal(pc_vo, axis1=1, axis2=2)[:, :dim])
    else:
        pc, sp, sp_vo = None, np.full((n, dim), np.nan), np.full((n, dim), np.nan)
    ratio = np.max(np.where(visible, 0.5 * noise.slope**2 / R_true, 0.0), axis=1)
    sigma = np.sqrt(np.diagonal(P_est, axis1=1, axis2=2)[:, :dim])
    with np.errstate(divide="ignore", invalid="ignore"):
        snr = np.where(visible, f_true**2 / R_true, 0.0)
    wall = time.perf_counter() - t_start
    axes = ("x", "y", "z")[:dim]
    return RobotRunResult(
        config=config, seed_entropy=ss.entropy, seed_spawn_key=tuple(ss.spawn_key), t=t, x_true=X_true,
        x_est=x_est, P_est=P_est, nees=nees, nis=fr.nis, nis_dof=fr.nis_dof, axis_names=axes, error=err[:, :dim],
        sigma=sigma, sqrt_crlb=crlb_axes, sqrt_pcrlb=sp, pcrlb=pc, z=z,
        R=pr.R * config.r_scale if config.r_scale != 1.0 else pr.R, sigma_w2=R_true_obs,
        bias=np.where(visible, 0.0, np.nan), residual=fr.innovation, residual_var=fr.innovation_var,
        observation_names=obs.observation_names, angular=obs.angular, valid=valid, reason=reason,
        received_power=f_true, snr=snr, member_snr=(snr,), updated=fr.updated, gated=fr.gated,
        n_invalid=n_invalid, n_predict_only=int(np.count_nonzero(fr.nis_dof == 0)), n_gated=fr.n_gated,
        n_not_pd=int(np.count_nonzero(fr.not_pd)), cholesky_fallbacks=fr.cholesky_fallbacks,
        eigen_clips=fr.eigen_clips, diverged=fr.diverged, divergence_step=fr.divergence_step,
        divergence_reason=fr.divergence_reason, process=process, P0=P0, notes=tuple(notes), wall_time=wall,
        filter_wall_time=fr.wall_time, measurement_wall_time=measurement_wall, x0=prep.x_hat0.copy(),
        state_names=process.state_names, tracked_point=TRACKED_POINTS["robot"], known_height=known,
        sqrt_crlb_variance_only=crlb_axes_vo, sqrt_pcrlb_variance_only=sp_vo,
        variance_term_ratio=ratio, r_passes=pr.passes, r_mismatch=pr.mismatch, matched_scale=scale,
        pd_offsets=receiver.offsets.copy(), pd_normals=receiver.normals.copy(), led=np.asarray(scn.led).copy(),
        room=np.asarray(scn.room).copy(), noise_model=noise, valid_obs=visible.copy(),
        used=pr.used & fr.updated[:, None], reinitialised=fr.reinitialised, dropped=faults.dropped,
        outlier=faults.outlier, mode_probability=fr.mode_probability, whitened=filter_whitened(fr),
        particles=fr.particles)
