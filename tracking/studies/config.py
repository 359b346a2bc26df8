"""What defines a tracked run (:class:`StudyConfig`) and what it returns (:class:`RunResult`).

:func:`tracking.studies.run.run_study` maps (config, seed) to a result; the pipeline is described in
:mod:`tracking.studies.vehicle_run` (vehicles) and :mod:`tracking.studies.robot_run` (the robot).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from measurement.presets import NOISE_CONDITIONS
from measurement.procedures.qrx_designs import DEFAULT_QRX, QRX_DESIGNS
from tracking.errors import TrackingError
from tracking.filters.protocol import DEFAULT_PARTICLES, FilterConfig
from tracking.filters.registry import filter_names
from tracking.methods.registry import method_specs
from tracking.methods.rss import ROBOT_NOISE_MODELS
from tracking.models.delayed import baseline_steps
from tracking.models.vehicle import DEFAULT_DT, NX, ProcessModel

TRUTH_KINDS = ("scenario", "matched")
COUPLINGS = ("tight", "loose")
"""tight: the filter updates with the measured parameters G; loose: with a per-step position fix, R = its CRLB
(:mod:`tracking.filters.loose`)."""
MATCHED_VARIANCES = ("nominal", "truth")

DEFAULT_INITIAL_SIGMA = (0.1, 0.1, 0.3, 0.3, 0.02, 0.01)
"""σ of the initial estimation error per state entry [m, m, m/s, m/s, rad, rad/s]."""

DEFAULT_AOA1_DT = 0.005
"""AoA1's baseline Δt [s] by default: one step. 000 does not state Δt; the bound study
(:mod:`tracking.views.figures.aoa1_baseline`) recommends ``--aoa1-dt 0.1`` (:data:`~tracking.views.figures.
aoa1_baseline.RECOMMENDED_AOA1_DT`: ``join``'s 2-D bound meets 000's ≤ 30 cm, 20 clones) with ``--filter iekf`` or
``ukf``. The default stays one step because the default filter, the EKF, is not consistent at 100 ms (matched M = 30:
ANEES 7.50 in ``join``, 7.92 in ``platoon``, outside [4.83, 7.30]: its first update after the 20 predict-only
steps is one linearisation over a wide prior) and a 66-state UKF is beyond the default consistency grid's budget."""

MATCHED_Q = {"q_long": 0.05, "q_lat": 0.005, "q_yaw": 1e-5}
"""Default process noise of matched studies [m²/s³, m²/s³, rad²/s³] (before the methods' constraints)."""

SCENARIO_Q_TAU = 1.0
"""τ [s] of the scenario Q tuning rule (module docstring)."""

SCENARIO_Q_FLOOR = {"q_long": 0.01, "q_lat": 0.01, "q_yaw": 1e-4}




def noise_choices(platform: str) -> tuple[str, ...]:
    """The noise names of a platform, its default first: vehicles ``low``, ``high`` (000 Table I); robot
    ``signal-dependent`` (002 eq. 5), ``constant`` (001 Chapter 4)."""
    if platform == "robot":
        return ROBOT_NOISE_MODELS
    return tuple(NOISE_CONDITIONS)


def r_correction_factor(trials: int) -> float:
    """c_K = (K − 1)/(K − 3): the filter's R = c_K σ̂² makes the NIS of a sampled-variance R unbiased.

    Derivation. σ̂² is the ddof = 1 variance of K independent Gaussian draws, so (K − 1) σ̂²/σ² ~ χ²(K − 1), and
    the step's measurement error e ~ N(0, σ²) is independent of σ̂² (the tracker's draw is not one of the K).
    For X ~ χ²(ν), E[1/X] = 1/(ν − 2); hence E[σ²/σ̂²] = (K − 1)/(K − 3) and, with R = c σ̂²,

        E[e²/R] = (1/c) · E[σ²/σ̂²] = (1/c) · (K − 1)/(K − 3),

    which is 1 for c = c_K. Where the innovation variance is dominated by R (S = H P Hᵀ + R ≈ R, the measurement
    carries the information: every single-step observation of the vehicle methods against a filter whose P is
    built from many steps), the NIS Σ_j e_j²/R_jj then has expectation m = dof. The same c_K makes the
    information the filter adds per step unbiased, E[Hᵀ R⁻¹ H] = Hᵀ diag(1/σ²) H, so the NEES is not pulled
    either. Without it the NIS is biased up by ≈ 2/(K − 3) (2.1 % at K = 100: ANIS 4.09 against [3.97, 4.03] in
    a 30-run RToF platoon study). Note E[R] = c_K σ² > σ²: R is not an unbiased variance, it is the variance whose
    inverse is unbiased, which is what the filter's gain and the NIS use. The snapshot CRLB keeps 000's definition
    from the sampled σ_w² (no factor).
    """
    K = int(trials)
    if K < 4:
        raise TrackingError(f"trials must be >= 4 for the R correction (K - 3 > 0), got {trials!r}")
    return (K - 1) / (K - 3)


@dataclass(frozen=True)
class StudyConfig:
    """Everything that defines a tracked run except the seed of its random draws.

    Parameters
    ----------
    scenario : str
        ``scenarios.get`` name (``"platoon"``, ``"join"``, ``"lane-change"``).
    method : str
        Method or fusion (``"rtof"``, ``"rtof+aoa2"``).
    noise : str, optional
        Vehicles: ``"low"`` or ``"high"`` (000 Table I; default low). Robot (method ``rss``): ``"signal-dependent"``
        (002 eq. 5 with RSN, the default) or ``"constant"`` (001 Chapter 4's σ²). None: the platform's default; a
        name of the other platform is refused (:func:`noise_choices`).
    filter : str
        ``"ekf"`` or ``"ukf"``.
    truth : str
        ``"scenario"`` (Ackermann truth) or ``"matched"`` (drawn from the filter's process model).
    trials : int
        K, draws per step of the sampled variances (>= 2).
    variance_seed : int
        Seed of the variance draws shared by all runs (scenario truth, and matched with nominal variances).
    path : str
        Procedure sampling path, ``"fast"`` or ``"waveform"``.
    start, duration : float [s]
        Window of the scenario used (``duration=None``: to its end). ``start="valid"`` starts at the first step
        where every member's procedure is valid (:func:`valid_windows`), so that a method invalid at the
        scenario's start (AoA1 in ``platoon``: no relative motion yet) is not initialised by a long predict-only
        phase followed by a very informative nonlinear update, which the EKF / UKF do not survive (the first
        updates are gated and the run is reported diverged).
    q_long, q_lat, q_yaw : float, optional
        Process noise PSDs; None: the matched defaults with the methods' constraints, or the scenario tuning.
    initial_sigma : tuple of 6 float
        σ of the initial error [m, m, m/s, m/s, rad, rad/s].
    gate_probability : float or None
        NIS gate quantile (None: no gating).
    divergence_window : int
        Window of the NIS divergence test [updates].
    ukf_alpha, ukf_beta, ukf_kappa : float
        UKF sigma-point parameters.
    matched_variances : str
        ``"nominal"`` or ``"truth"`` (module docstring).
    matched_input : bool
        Matched truth = scenario path + a deviation drawn from the process model, with the scenario's manoeuvre
        as a known input of both truth and filter (default); False: a free draw from the scenario's start state.
    scenario_overrides : tuple of (name, value)
        Keyword overrides of ``scenarios.get`` (hashable form of a mapping).
    allow_invalid : bool
        Run a method in a scenario outside its assumptions (000 Section IV) instead of refusing.
    cache_dir : str, optional
        Directory of the on-disk variance cache (None: memory only).
    compute_pcrlb : bool
        Compute the PCRLB (skip to save time in benchmarks).
    seed : int
        Default seed when :func:`run_study` is not given one.
    coupling : str
        ``"tight"`` (update with the measured parameters) or ``"loose"`` (with a per-step position fix).
    r_scale : float
        The filter's R is ``r_scale`` × c_K × σ_w² (finite, > 0; default 1): studies of a mistuned filter. The
        bounds keep σ_w² (the CRLB describes the measurement, not the filter's belief about it).
    qrx : str
        QRX design of the AoA procedures (``"planoconvex"``: the lens QRX of 000 ref. [9], default; ``"aperture"``),
        passed to every member procedure that has a ``qrx`` option (:func:`procedure_options`).
    r_correction : bool
        Multiply the sampled σ_w² by c_K = (K − 1)/(K − 3) in the filter's R (default True; needs K ≥ 4), which
        removes the bias of the NIS from an R estimated from K draws (:func:`r_correction_factor`); False: c_K = 1.
    dropout : float
        Probability in [0, 1] that each valid observation is lost (:mod:`tracking.studies.faults`).
    outliers : float
        Probability in [0, 1] that each kept observation is replaced by an outlier of ± ``outlier_sigma`` σ_w.
    outlier_sigma : float
        Outlier size S in units of the observation's σ_w (finite, > 0; default 20).
    aoa1_dt : float [s]
        AoA1's baseline Δt between its two instants (000 eq. 12-13), a positive multiple of the scenario's step
        (default :data:`DEFAULT_AOA1_DT`); the tracker then holds Δt / step clones of the earlier state
        (:mod:`tracking.models.delayed`).
    particles : int
        N of the particle filter ``pf`` (:data:`tracking.filters.protocol.PARTICLES_RANGE`); unused by the others.
    reinitiate : bool
        Track (re)initiation from the two-step position fix at the start, after a gap that makes the prior useless,
        and after a divergence (:mod:`tracking.filters.initiation`; default True).
    """

    scenario: str = "platoon"
    method: str = "rtof"
    noise: str | None = None
    filter: str = "ekf"
    truth: str = "scenario"
    trials: int = 100
    variance_seed: int = 0
    path: str = "fast"
    start: float | str = 0.0
    duration: float | None = None
    q_long: float | None = None
    q_lat: float | None = None
    q_yaw: float | None = None
    initial_sigma: tuple = DEFAULT_INITIAL_SIGMA
    gate_probability: float | None = 0.9999
    divergence_window: int = 200
    ukf_alpha: float = 1.0
    ukf_beta: float = 2.0
    ukf_kappa: float = 0.0
    matched_variances: str = "truth"
    matched_input: bool = True
    scenario_overrides: tuple = ()
    allow_invalid: bool = False
    cache_dir: str | None = None
    compute_pcrlb: bool = True
    seed: int = 0
    coupling: str = "tight"
    r_scale: float = 1.0
    qrx: str = DEFAULT_QRX
    r_correction: bool = True
    dropout: float = 0.0
    outliers: float = 0.0
    outlier_sigma: float = 20.0
    reinitiate: bool = True
    aoa1_dt: float = DEFAULT_AOA1_DT
    particles: int = DEFAULT_PARTICLES

    def __post_init__(self) -> None:
        baseline_steps(self.aoa1_dt, DEFAULT_DT, "aoa1_dt")
        object.__setattr__(self, "aoa1_dt", float(self.aoa1_dt))
        platform = method_specs(self.method)[0].platform
        valid = noise_choices(platform)
        if self.noise is None:
            object.__setattr__(self, "noise", valid[0])
        elif self.noise not in valid:
            raise TrackingError(f"noise must be one of {', '.join(valid)} for {platform} method {self.method!r}, got "
                                f"{self.noise!r}")
        if self.filter not in filter_names():
            raise TrackingError(f"filter must be one of {', '.join(filter_names())}, got {self.filter!r}")
        r = self.r_scale
        if isinstance(r, bool) or not isinstance(r, (int, float, np.integer, np.floating)) or not (
                math.isfinite(r) and r > 0):
            raise TrackingError(f"r_scale must be a finite number > 0 (the filter's R = r_scale × σ_w²), got {r!r}")
        object.__setattr__(self, "r_scale", float(r))
        if self.qrx not in QRX_DESIGNS:
            raise TrackingError(f"qrx must be one of {list(QRX_DESIGNS)}, got {self.qrx!r}")
        for name in ("dropout", "outliers"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not 0.0 <= v <= 1.0:
                raise TrackingError(f"{name} must be a probability in [0, 1], got {v!r}")
            object.__setattr__(self, name, float(v))
        v = self.outlier_sigma
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not (
                math.isfinite(v) and v > 0):
            raise TrackingError(f"outlier_sigma must be a finite number > 0 (units of sigma_w), got {v!r}")
        object.__setattr__(self, "outlier_sigma", float(v))
        if self.coupling not in COUPLINGS:
            raise TrackingError(f"coupling must be one of {list(COUPLINGS)}, got {self.coupling!r}")
        if self.truth not in TRUTH_KINDS:
            raise TrackingError(f"truth must be one of {list(TRUTH_KINDS)}, got {self.truth!r}")
        if self.matched_variances not in MATCHED_VARIANCES:
            raise TrackingError(f"matched_variances must be one of {list(MATCHED_VARIANCES)}, got "
                                f"{self.matched_variances!r}")
        if not isinstance(self.trials, (int, np.integer)) or self.trials < 2:
            raise TrackingError(f"trials must be an integer >= 2, got {self.trials!r}")
        if self.r_correction and self.trials < 4:
            raise TrackingError(f"trials must be >= 4 with r_correction=True (c_K = (K - 1)/(K - 3)), got "
                                f"{self.trials!r}")
        if self.path not in ("fast", "waveform"):
            raise TrackingError(f"path must be 'fast' or 'waveform', got {self.path!r}")
        if not (self.start == "valid" or (isinstance(self.start, (int, float)) and math.isfinite(self.start)
                                          and self.start >= 0)):
            raise TrackingError(f"start must be finite and >= 0 s or 'valid', got {self.start!r}")
        if self.duration is not None and not (math.isfinite(self.duration) and self.duration > 0):
            raise TrackingError(f"duration must be finite and > 0 s or None, got {self.duration!r}")
        for name in ("q_long", "q_lat", "q_yaw"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise TrackingError(f"{name} must be finite and >= 0 or None, got {v!r}")
        sig = tuple(float(s) for s in self.initial_sigma)
        if len(sig) != NX or not all(math.isfinite(s) and s > 0 for s in sig):
            raise TrackingError(f"initial_sigma must hold {NX} finite values > 0, got {self.initial_sigma!r}")
        object.__setattr__(self, "initial_sigma", sig)
        if isinstance(self.scenario_overrides, Mapping):
            object.__setattr__(self, "scenario_overrides", tuple(sorted(self.scenario_overrides.items())))
        FilterConfig(kind=self.filter, ukf_alpha=self.ukf_alpha, ukf_beta=self.ukf_beta, ukf_kappa=self.ukf_kappa,
                     particles=self.particles,
                     gate_probability=self.gate_probability, divergence_window=self.divergence_window)

    @property
    def aoa1_lag(self) -> int:
        """AoA1's baseline in steps of the vehicle scenarios' 200 Hz (000 Section IV)."""
        return baseline_steps(self.aoa1_dt, DEFAULT_DT, "aoa1_dt")

    def procedure_options(self, spec) -> dict:
        """Options of ``spec``'s procedure from this config (:func:`procedure_options`)."""
        return procedure_options(spec, self.qrx, self.aoa1_lag)

    def filter_config(self, seed=None) -> FilterConfig:
        """The filter's settings; ``seed``: the run's filter seed (a filter's own generator, :class:`FilterConfig`)."""
        return FilterConfig(kind=self.filter, ukf_alpha=self.ukf_alpha, ukf_beta=self.ukf_beta,
                            ukf_kappa=self.ukf_kappa, gate_probability=self.gate_probability,
                            divergence_window=self.divergence_window, particles=self.particles, seed=seed)

    def with_(self, **changes) -> StudyConfig:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


@dataclass(frozen=True)
class RunResult:
    """A tracked run, time-major (n steps, m observations, state of :data:`tracking.models.vehicle.STATE_NAMES`).

    Errors are estimate − truth. The tracked point is TX1 (x11, y11).

    Attributes
    ----------
    config : StudyConfig
    seed_entropy : int or sequence of int
        Entropy of the run's SeedSequence (with ``seed_spawn_key``, reproduces the run).
    seed_spawn_key : tuple
    t : (n,) [s]
    x_true, x_est : (n, 6)
    P_est : (n, 6, 6)
    nees : (n,)
        NEES of the full state (NaN where the filter stopped).
    nis : (n,)
        NIS at attempted updates (gated included), NaN at predict-only steps.
    nis_dof : (n,) int
    error_x, error_y : (n,) [m]
        x̂11 − x11, ŷ11 − y11.
    sigma_x, sigma_y : (n,) [m]
        Filter σ of x11, y11.
    sqrt_crlb_x, sqrt_crlb_y : (n,) [m]
        Snapshot √CRLB of x11, y11 from the step's σ_w² (NaN where invalid or singular).
    sqrt_pcrlb_x, sqrt_pcrlb_y : (n,) [m]
        √PCRLB of x11, y11 (NaN if not computed).
    pcrlb : (n, 6, 6) or None
        The PCRLB matrix.
    z, R : (n, m)
        Measurements and the variances used as R = diag(R[k]) (NaN where invalid).
    bias : (n, m)
        Sample mean error of the K variance trials.
    residual, residual_var : (n, m)
        Innovations and their variances diag(S) (NaN where no update was attempted).
    observation_names : tuple[str, ...]
    angular : (m,) bool
    valid : (n,) bool
        Every member's procedure is valid at the (truth) geometry and has a usable σ_w².
    reason : (n,) str
        Why not ('' where valid).
    received_power, snr : (n, 2, 2)
        Of the first member's procedure [W], linear.
    member_snr : tuple of (n, 2, 2)
        SNR of every member's procedure.
    updated, gated : (n,) bool
    n_invalid, n_predict_only, n_gated, n_not_pd, cholesky_fallbacks, eigen_clips : int
    diverged : bool
    divergence_step : int
    divergence_reason : str
    process : ProcessModel
    P0 : (6, 6)
    notes : tuple[str, ...]
        Human-readable remarks (validity violations of a matched truth, refused or allowed assumptions).
    wall_time, filter_wall_time, measurement_wall_time : float [s]
    valid_obs : (n, m) bool or None
        Per-observation validity (every member's procedure, its σ_w²); ``valid`` = all of a step's.
    used : (n, m) bool or None
        Observations that entered an accepted update (or a re-initialisation).
    reinitialised : (n,) bool or None
        The track was (re)initiated from the position fix (:mod:`tracking.filters.initiation`).
    dropped, outlier : (n, m) bool or None
        Injected dropouts and outliers (:mod:`tracking.studies.faults`).
    """

    config: StudyConfig
    seed_entropy: object
    seed_spawn_key: tuple
    t: np.ndarray
    x_true: np.ndarray
    x_est: np.ndarray
    P_est: np.ndarray
    nees: np.ndarray
    nis: np.ndarray
    nis_dof: np.ndarray
    error_x: np.ndarray
    error_y: np.ndarray
    sigma_x: np.ndarray
    sigma_y: np.ndarray
    sqrt_crlb_x: np.ndarray
    sqrt_crlb_y: np.ndarray
    sqrt_pcrlb_x: np.ndarray
    sqrt_pcrlb_y: np.ndarray
    pcrlb: np.ndarray | None
    z: np.ndarray
    R: np.ndarray
    bias: np.ndarray
    residual: np.ndarray
    residual_var: np.ndarray
    observation_names: tuple
    angular: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    received_power: np.ndarray
    snr: np.ndarray
    member_snr: tuple
    updated: np.ndarray
    gated: np.ndarray
    n_invalid: int
    n_predict_only: int
    n_gated: int
    n_not_pd: int
    cholesky_fallbacks: int
    eigen_clips: int
    diverged: bool
    divergence_step: int
    divergence_reason: str
    process: ProcessModel
    P0: np.ndarray
    notes: tuple
    wall_time: float
    filter_wall_time: float
    measurement_wall_time: float
    # keyword-only with defaults: subclasses (the robot's result) add required fields after these
    valid_obs: np.ndarray | None = field(default=None, kw_only=True)
    used: np.ndarray | None = field(default=None, kw_only=True)
    reinitialised: np.ndarray | None = field(default=None, kw_only=True)
    dropped: np.ndarray | None = field(default=None, kw_only=True)
    outlier: np.ndarray | None = field(default=None, kw_only=True)

    @property
    def n_updated(self) -> int:
        """Steps where at least one observation was used (an accepted update or a re-initialisation)."""
        if self.used is not None:
            return int(np.count_nonzero(self.used.any(axis=1)))
        return int(np.count_nonzero(self.updated))

    @property
    def n_partial(self) -> int:
        """Updated steps that used a strict subset of the observations."""
        if self.used is None:
            return 0
        some = self.used.any(axis=1)
        return int(np.count_nonzero(some & ~self.used.all(axis=1)))

    @staticmethod
    def _count(mask) -> int:
        return 0 if mask is None else int(np.count_nonzero(mask))

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """Simulated time covered, n · dt [s]."""
        return self.n_steps * self.process.dt

    @property
    def real_time_factor(self) -> float:
        """Simulated time / wall time of the run."""
        return self.duration / self.wall_time if self.wall_time > 0 else math.inf

    def summary(self) -> dict:
        """Per-axis RMSE, mean σ, mean √CRLB, mean √PCRLB, NEES / NIS means, counts and timing (JSON-ready)."""
        def nanmean(a):
            a = np.asarray(a, dtype=float)
            return float(np.nanmean(a)) if np.any(np.isfinite(a)) else float("nan")

        def rms(a):
            a = np.asarray(a, dtype=float)
            return float(np.sqrt(np.nanmean(a**2))) if np.any(np.isfinite(a)) else float("nan")
        c = self.config
        return {
            "scenario": c.scenario, "method": c.method, "noise": c.noise, "filter": c.filter, "truth": c.truth,
            "seed": c.seed, "n_steps": self.n_steps, "rate_hz": 1.0 / self.process.dt,
            "rmse_x": rms(self.error_x), "rmse_y": rms(self.error_y),
            "mean_sigma_x": nanmean(self.sigma_x), "mean_sigma_y": nanmean(self.sigma_y),
            "mean_sqrt_crlb_x": nanmean(self.sqrt_crlb_x), "mean_sqrt_crlb_y": nanmean(self.sqrt_crlb_y),
            "mean_sqrt_pcrlb_x": nanmean(self.sqrt_pcrlb_x), "mean_sqrt_pcrlb_y": nanmean(self.sqrt_pcrlb_y),
            "nees_mean": nanmean(self.nees), "nis_mean": nanmean(self.nis),
            "nis_dof_mean": float(np.mean(self.nis_dof[self.nis_dof > 0])) if np.any(self.nis_dof > 0) else 0.0,
            "invalid_steps": self.n_invalid, "predict_only_steps": self.n_predict_only, "gated_steps": self.n_gated,
            "valid_steps": self.n_steps - self.n_invalid, "updated_steps": self.n_updated,
            "partial_steps": self.n_partial, "reinitialised": self._count(self.reinitialised),
            "injected_dropouts": self._count(self.dropped), "injected_outliers": self._count(self.outlier),
            "gated": self.n_gated, "not_pd_steps": self.n_not_pd, "cholesky_fallbacks": self.cholesky_fallbacks,
            "eigen_clips": self.eigen_clips, "diverged": self.diverged, "divergence_step": self.divergence_step,
            "divergence_reason": self.divergence_reason, "wall_time_s": self.wall_time,
            "real_time_factor": self.real_time_factor,
        }


def procedure_options(spec, qrx: str = DEFAULT_QRX, lag: int = 1) -> dict:
    """``{"qrx": qrx}`` when the procedure of ``spec`` has a ``qrx`` option (the AoA methods), plus ``{"lag": lag}``
    when it has a baseline in steps (AoA1); ``{}`` for the others."""
    if spec.procedure_factory is None:
        return {}
    proc = spec.procedure_factory()
    out = {"qrx": qrx} if hasattr(proc, "qrx") else {}
    if hasattr(proc, "lag"):
        out["lag"] = int(lag)
    return out
