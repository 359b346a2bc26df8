"""What defines a tracked run (:class:`StudyConfig`), and the factor c_K of the filter's R.

:func:`tracking.studies.tracked_run.run_study` maps (config, seed) to a :class:`tracking.studies.results.RunResult`; the
pipeline is described in :mod:`tracking.studies.vehicle_run` (vehicles) and :mod:`tracking.studies.robot_run` (the
robot).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial

import scenarios
from measurement.presets import NOISE_CONDITIONS
from measurement.procedures.qrx_designs import DEFAULT_QRX, QRX_DESIGNS
from tracking.errors import TrackingError
from tracking.filters.protocol import DEFAULT_PARTICLES, PARTICLES_RANGE, FilterConfig
from tracking.filters.registry import filter_names
from tracking.methods.registry import method_specs
from tracking.methods.rss import ROBOT_NOISE_MODELS
from tracking.models.delayed_state import baseline_steps
from tracking.models.vehicle import DEFAULT_DT, NX
from tracking.studies import config_checks as checks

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
        (:mod:`tracking.models.delayed_state`).
    reinitiate : bool
        Track (re)initiation from the two-step position fix at the start, after a gap that makes the prior useless,
        and after a divergence (:mod:`tracking.filters.initiation`; default True).
    particles : int
        N of the particle filter ``pf``, in :data:`tracking.filters.protocol.PARTICLES_RANGE` (default
        :data:`~tracking.filters.protocol.DEFAULT_PARTICLES`); read by no other filter.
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
        # every field's type and range, named in the message (tracking.studies.config_checks)
        put = partial(object.__setattr__, self)
        put("scenario", checks.choice("scenario", self.scenario, scenarios.names()))
        if not isinstance(self.method, str):
            raise TrackingError(f"method must be a method name or a fusion joined by '+' (e.g. 'rtof+aoa2'), got "
                                f"{self.method!r}")
        put("aoa1_dt", checks.number("aoa1_dt", self.aoa1_dt, 0.0, lo_open=True, unit="s"))
        baseline_steps(self.aoa1_dt, DEFAULT_DT, "aoa1_dt")
        platform = method_specs(self.method)[0].platform
        valid = noise_choices(platform)
        if self.noise is None:
            put("noise", valid[0])
        elif not isinstance(self.noise, str) or self.noise not in valid:
            raise TrackingError(f"noise must be one of {', '.join(valid)} for {platform} method {self.method!r}, got "
                                f"{self.noise!r}")
        put("filter", checks.choice("filter", self.filter, filter_names()))
        put("truth", checks.choice("truth", self.truth, TRUTH_KINDS))
        put("trials", checks.integer("trials", self.trials, 2))
        if self.r_correction is True and self.trials < 4:
            raise TrackingError(f"trials must be >= 4 with r_correction=True (c_K = (K - 1)/(K - 3)), got "
                                f"{self.trials!r}")
        put("variance_seed", checks.integer("variance_seed", self.variance_seed, 0))
        put("path", checks.choice("path", self.path, ("fast", "waveform")))
        if not (isinstance(self.start, str) and self.start == "valid"):
            try:
                put("start", checks.number("start", self.start, 0.0, unit="s"))
            except TrackingError:
                raise TrackingError(f"start must be a finite number >= 0 s or 'valid', got {self.start!r}") from None
        put("duration", checks.optional_number("duration", self.duration, 0.0, lo_open=True, unit="s"))
        for name in ("q_long", "q_lat", "q_yaw"):
            put(name, checks.optional_number(name, getattr(self, name), 0.0))
        put("initial_sigma", checks.positive_sequence("initial_sigma", self.initial_sigma, NX))
        put("gate_probability", checks.optional_number("gate_probability", self.gate_probability, 0.0, 1.0,
                                                       lo_open=True, hi_open=True))
        put("divergence_window", checks.integer("divergence_window", self.divergence_window, 1))
        put("ukf_alpha", checks.number("ukf_alpha", self.ukf_alpha, 0.0, 1.0, lo_open=True))
        put("ukf_beta", checks.number("ukf_beta", self.ukf_beta, 0.0))
        put("ukf_kappa", checks.number("ukf_kappa", self.ukf_kappa))
        put("matched_variances", checks.choice("matched_variances", self.matched_variances, MATCHED_VARIANCES))
        put("scenario_overrides", checks.scenario_overrides(self.scenario_overrides))
        put("cache_dir", checks.path_text("cache_dir", self.cache_dir))
        put("seed", checks.integer("seed", self.seed, 0))
        put("particles", checks.integer("particles", self.particles, *PARTICLES_RANGE))
        put("coupling", checks.choice("coupling", self.coupling, COUPLINGS))
        put("r_scale", checks.number("r_scale", self.r_scale, 0.0, lo_open=True))
        put("qrx", checks.choice("qrx", self.qrx, QRX_DESIGNS))
        for name in ("dropout", "outliers"):
            put(name, checks.number(name, getattr(self, name), 0.0, 1.0))
        put("outlier_sigma", checks.number("outlier_sigma", self.outlier_sigma, 0.0, lo_open=True, unit="(sigma_w)"))
        for name in ("matched_input", "allow_invalid", "compute_pcrlb", "r_correction", "reinitiate"):
            put(name, checks.flag(name, getattr(self, name)))
        self.filter_config()

    @property
    def aoa1_lag(self) -> int:
        """AoA1's baseline in steps of the vehicle scenarios' 200 Hz (000 Section IV)."""
        return baseline_steps(self.aoa1_dt, DEFAULT_DT, "aoa1_dt")

    def procedure_options(self, spec) -> dict:
        """Options of ``spec``'s procedure from this config (:func:`procedure_options`)."""
        return procedure_options(spec, self.qrx, self.aoa1_lag)

    def filter_config(self) -> FilterConfig:
        return FilterConfig(kind=self.filter, ukf_alpha=self.ukf_alpha, ukf_beta=self.ukf_beta,
                            ukf_kappa=self.ukf_kappa, gate_probability=self.gate_probability,
                            divergence_window=self.divergence_window, particles=self.particles)

    def with_(self, **changes) -> StudyConfig:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def check_prepared_for(self, prepared: StudyConfig) -> None:
        """Refuse the seed-independent work of a study prepared for ``prepared``: another configuration in any field
        but ``seed`` (every run of a study shares it whatever its seed)."""
        if replace(self, seed=prepared.seed) != prepared:
            raise TrackingError("shared was prepared for another configuration (tracking.studies.study_setup."
                                "prepare_study of this config gives the right one)")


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
