"""What defines a tracked run (:class:`StudyConfig`), and the factor c_K of the filter's R.

:func:`tracking.studies.run.run_study` maps (config, seed) to a :class:`tracking.studies.results.RunResult`; the
pipeline is described in :mod:`tracking.studies.vehicle_run` (vehicles) and :mod:`tracking.studies.robot_run` (the
robot).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np

from measurement.presets import NOISE_CONDITIONS
from measurement.procedures.qrx_designs import DEFAULT_QRX, QRX_DESIGNS
from tracking.errors import TrackingError
from tracking.filters.protocol import FilterConfig
from tracking.filters.registry import filter_names
from tracking.methods.registry import method_specs
from tracking.methods.rss import ROBOT_NOISE_MODELS
from tracking.models.delayed import baseline_steps
from tracking.models.vehicle import DEFAULT_DT, NX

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
                     gate_probability=self.gate_probability, divergence_window=self.divergence_window)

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
                            divergence_window=self.divergence_window)

    def with_(self, **changes) -> StudyConfig:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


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
