"""One tracked run: scenario or matched truth → signal-level measurements → EKF / UKF → consistency and bounds.

:func:`run_study` is a plain function of (:class:`StudyConfig`, seed) returning a :class:`RunResult`, so a Monte
Carlo runner can map it over ``SeedSequence.spawn`` children (serially or on Dask): everything random comes from
the seed, and a run's numbers do not depend on which process computes it.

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
4. **Filter** (:func:`tracking.filters.adapter.run_filter`), initial estimate x̂₀ = x₀ + e, e ~ N(0, P₀),
   P₀ = diag(``initial_sigma``²).
5. **Bounds and consistency**: NEES against the truth; the snapshot CRLB of (x11, y11) at each step from the same
   step's σ_w² (:func:`snapshot_crlb`, ``measurement.bounds``); the PCRLB (:mod:`tracking.metrics.pcrlb`) with J_z on
   the
   truth.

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

import functools
import hashlib
import io
import math
import time
import zlib
from collections import OrderedDict
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tracking.errors import TrackingError
from tracking.filters.adapter import FILTER_KINDS, FilterConfig, run_filter
from tracking.methods.registry import (
    BUILTIN_METHODS,
    MethodSpec,
    check_scenario,
    get_method,
    method_names,
    observation_function,
)
from tracking.metrics.pcrlb import measurement_information, pcrlb
from tracking.models.vehicle import (
    IOMEGA,
    IPSI,
    IVX,
    IVY,
    IX,
    IY,
    NX,
    ProcessModel,
    sample_trajectory,
    state_error,
    state_from_scenario,
    tx_from_state,
)

TRUTH_KINDS = ("scenario", "matched")
COUPLINGS = ("tight", "loose")
"""tight: the filter updates with the measured parameters G; loose: with a per-step position fix, R = its CRLB
(:mod:`tracking.filters.loose`)."""
MATCHED_VARIANCES = ("nominal", "truth")

DEFAULT_INITIAL_SIGMA = (0.1, 0.1, 0.3, 0.3, 0.02, 0.01)
"""σ of the initial estimation error per state entry [m, m, m/s, m/s, rad, rad/s]."""

MATCHED_Q = {"q_long": 0.05, "q_lat": 0.005, "q_yaw": 1e-5}
"""Default process noise of matched studies [m²/s³, m²/s³, rad²/s³] (before the methods' constraints)."""

SCENARIO_Q_TAU = 1.0
"""τ [s] of the scenario Q tuning rule (module docstring)."""

SCENARIO_Q_FLOOR = {"q_long": 0.01, "q_lat": 0.01, "q_yaw": 1e-4}


# ---------------------------------------------------------------------------------------------------------------
# configuration and result


@dataclass(frozen=True)
class StudyConfig:
    """Everything that defines a tracked run except the seed of its random draws.

    Parameters
    ----------
    scenario : str
        ``scenarios.get`` name (``"platoon"``, ``"join"``, ``"lane-change"``).
    method : str
        Method or fusion (``"rtof"``, ``"rtof+aoa2"``).
    noise : str
        ``"low"`` or ``"high"`` (000 Table I).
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
    """

    scenario: str = "platoon"
    method: str = "rtof"
    noise: str = "low"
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

    def __post_init__(self) -> None:
        method_names(self.method)
        from measurement.presets import NOISE_CONDITIONS
        if self.noise not in NOISE_CONDITIONS:
            raise TrackingError(f"noise must be one of {sorted(NOISE_CONDITIONS)}, got {self.noise!r}")
        if self.filter not in FILTER_KINDS:
            raise TrackingError(f"filter must be one of {list(FILTER_KINDS)}, got {self.filter!r}")
        if self.coupling not in COUPLINGS:
            raise TrackingError(f"coupling must be one of {list(COUPLINGS)}, got {self.coupling!r}")
        if self.truth not in TRUTH_KINDS:
            raise TrackingError(f"truth must be one of {list(TRUTH_KINDS)}, got {self.truth!r}")
        if self.matched_variances not in MATCHED_VARIANCES:
            raise TrackingError(f"matched_variances must be one of {list(MATCHED_VARIANCES)}, got "
                                f"{self.matched_variances!r}")
        if not isinstance(self.trials, (int, np.integer)) or self.trials < 2:
            raise TrackingError(f"trials must be an integer >= 2, got {self.trials!r}")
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

    def filter_config(self) -> FilterConfig:
        return FilterConfig(kind=self.filter, ukf_alpha=self.ukf_alpha, ukf_beta=self.ukf_beta,
                            ukf_kappa=self.ukf_kappa, gate_probability=self.gate_probability,
                            divergence_window=self.divergence_window)

    def with_(self, **changes) -> StudyConfig:
        """A copy with some fields changed (validated again)."""
        from dataclasses import replace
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
            "not_pd_steps": self.n_not_pd, "cholesky_fallbacks": self.cholesky_fallbacks,
            "eigen_clips": self.eigen_clips, "diverged": self.diverged, "divergence_step": self.divergence_step,
            "divergence_reason": self.divergence_reason, "wall_time_s": self.wall_time,
            "real_time_factor": self.real_time_factor,
        }


# ---------------------------------------------------------------------------------------------------------------
# variance cache


@dataclass(frozen=True)
class SampledVariances:
    """K-trial statistics of a procedure over a link geometry (what :class:`VarianceCache` stores), with the
    geometry-only link budget (received power [W], SNR), which the run reports."""

    variances: np.ndarray
    bias: np.ndarray
    valid: np.ndarray
    reason: np.ndarray
    trials: int
    received_power: np.ndarray
    snr: np.ndarray


class VarianceCache:
    """Memo of :func:`sampled_variances` in memory (LRU, ``max_entries``) and optionally on disk (``.npz``).

    The values depend only on the key (procedure, preset, K, variance seed, path, geometry digest), so the cache
    changes no number: a hit returns exactly what a recomputation would. Disk files are written atomically.
    """

    def __init__(self, max_entries: int = 64) -> None:
        self.max_entries = int(max_entries)
        self._mem: OrderedDict[str, SampledVariances] = OrderedDict()
        self.hits = 0
        self.misses = 0

    def get(self, key: str, cache_dir: str | None = None) -> SampledVariances | None:
        if key in self._mem:
            self._mem.move_to_end(key)
            self.hits += 1
            return self._mem[key]
        if cache_dir is not None:
            path = Path(cache_dir) / f"variances-{key}.npz"
            if path.exists():
                with np.load(path, allow_pickle=False) as f:
                    value = SampledVariances(f["variances"], f["bias"], f["valid"], f["reason"], int(f["trials"]),
                                             f["received_power"], f["snr"])
                self._put_mem(key, value)
                self.hits += 1
                return value
        self.misses += 1
        return None

    def put(self, key: str, value: SampledVariances, cache_dir: str | None = None) -> None:
        self._put_mem(key, value)
        if cache_dir is not None:
            from tracking.io import atomic_write_bytes, check_writable_dir
            check_writable_dir(cache_dir, "cache_dir")
            buf = io.BytesIO()
            np.savez(buf, variances=value.variances, bias=value.bias, valid=value.valid,
                     reason=value.reason.astype(str), trials=np.int64(value.trials),
                     received_power=value.received_power, snr=value.snr)
            atomic_write_bytes(Path(cache_dir) / f"variances-{key}.npz", buf.getvalue())

    def _put_mem(self, key, value) -> None:
        self._mem[key] = value
        self._mem.move_to_end(key)
        while len(self._mem) > self.max_entries:
            self._mem.popitem(last=False)

    def clear(self) -> None:
        self._mem.clear()


DEFAULT_CACHE = VarianceCache()
"""Per-process memo used when no cache is passed (a memo of a pure function: it cannot change results)."""


def geometry_digest(link) -> str:
    """Hex digest of everything in a LinkGeometry the procedures read."""
    h = hashlib.blake2b(digest_size=16)
    for arr in (link.t, link.tx, link.rx, link.relative_heading, link.ego_step_distance, link.target_step_distance):
        a = np.ascontiguousarray(arr, dtype=float)
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def variance_key(procedure, params, trials: int, seed_entropy, path: str, link) -> str:
    """Cache key of the sampled variances (hex)."""
    text = repr((type(procedure).__module__, repr(procedure), repr(params), int(trials), repr(seed_entropy), path,
                 geometry_digest(link)))
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def sampled_variances(procedure, link, params, rng: np.random.Generator, trials: int, path: str = "fast",
                      max_elements: int = 4_000_000) -> SampledVariances:
    """σ_w² (ddof = 1) and the bias of K = ``trials`` draws per step; NaN where the procedure is invalid.

    Draws are made in blocks of steps (bounded memory); a block after the first starts one step early and drops
    that row, so procedures that use the previous step (AoA1) see it.
    """
    from measurement.procedures.base import residual as proc_residual
    truth = procedure.truth(link)
    validity = procedure.validity(link, params)
    n, m = truth.shape
    var = np.full((n, m), np.nan)
    bias = np.full((n, m), np.nan)
    rows = max(1, int(max_elements) // (int(trials) * m))
    for a in range(0, n, rows):
        b = min(n, a + rows)
        lo = max(a - 1, 0)
        sub = link.select(slice(lo, b))
        draws = procedure.sample(sub, params, rng, int(trials), path=path)[a - lo:]
        err = proc_residual(procedure, draws, truth[a:b, None, :])
        var[a:b] = np.var(err, axis=1, ddof=1)
        bias[a:b] = np.mean(err, axis=1)
    bad = ~validity.valid | ~np.all(np.isfinite(var) & (var > 0), axis=1)
    var[bad] = np.nan
    bias[bad] = np.nan
    reason = np.asarray(validity.reason, dtype=str).copy()
    extra = bad & validity.valid
    if np.any(extra):
        reason = reason.astype(object)
        reason[extra] = "sampled variance not finite and positive"
        reason = reason.astype(str)
    return SampledVariances(var, bias, ~bad, reason, int(trials), procedure.received_power(link, params),
                            procedure.snr(link, params))


def cached_variances(procedure, link, params, trials: int, seed_entropy, path: str, cache: VarianceCache,
                     cache_dir: str | None) -> SampledVariances:
    """:func:`sampled_variances` through ``cache`` (the variance generator is built from ``seed_entropy``)."""
    key = variance_key(procedure, params, trials, seed_entropy, path, link)
    hit = cache.get(key, cache_dir)
    if hit is not None:
        return hit
    rng = np.random.default_rng(np.random.SeedSequence(seed_entropy))
    value = sampled_variances(procedure, link, params, rng, trials, path)
    cache.put(key, value, cache_dir)
    return value


# ---------------------------------------------------------------------------------------------------------------
# process models


def scenario_process(scenario, dt: float, window=slice(None)) -> ProcessModel:
    """The per-scenario Q tuning of the module docstring, from the scenario's relative kinematics."""
    v = scenario.tx1_relative_velocity[window]
    w = scenario.relative_yaw_rate[window]
    if v.shape[0] >= 2:
        a = np.gradient(v, dt, axis=0)
        alpha = np.gradient(w, dt)
        peak_lat, peak_long = float(np.max(np.abs(a[:, 0]))), float(np.max(np.abs(a[:, 1])))
        peak_yaw = float(np.max(np.abs(alpha)))
    else:
        peak_lat = peak_long = peak_yaw = 0.0
    return ProcessModel(
        dt=dt,
        q_long=max(peak_long**2 * SCENARIO_Q_TAU, SCENARIO_Q_FLOOR["q_long"]),
        q_lat=max(peak_lat**2 * SCENARIO_Q_TAU, SCENARIO_Q_FLOOR["q_lat"]),
        q_yaw=max(peak_yaw**2 * SCENARIO_Q_TAU, SCENARIO_Q_FLOOR["q_yaw"]))


def matched_process(specs, x0: np.ndarray, dt: float, q_long=None, q_lat=None, q_yaw=None
                    ) -> tuple[ProcessModel, np.ndarray, list[str]]:
    """Process model and initial truth of a matched study, with the methods' assumptions imposed.

    Returns (model, x0, notes): PDoA → ψ₀ = ω₀ = 0, q_yaw = 0; AoA1 → ω₀ = 0, q_yaw = 0, q_lat = 0 about the
    target's heading ψ₀ (``ref_heading``), velocity kept as it is (the scenario's relative velocity has no
    sideslip when the ego drives straight). An explicit q that contradicts an assumption is kept, with a note:
    the drawn truth then leaves the method's validity and the procedure reports it.
    """
    x0 = np.array(x0, dtype=float)
    q = {"q_long": MATCHED_Q["q_long"] if q_long is None else q_long,
         "q_lat": MATCHED_Q["q_lat"] if q_lat is None else q_lat,
         "q_yaw": MATCHED_Q["q_yaw"] if q_yaw is None else q_yaw}
    notes = []
    ref = 0.0
    if any(s.requires_parallel for s in specs):
        x0[IPSI] = x0[IOMEGA] = 0.0
        if q_yaw is None:
            q["q_yaw"] = 0.0
        elif q_yaw > 0:
            notes.append("q_yaw > 0 with a parallel-vehicles method (PDoA): the matched truth leaves its validity")
    if any(s.requires_constant_heading for s in specs):
        x0[IOMEGA] = 0.0
        if q_yaw is None:
            q["q_yaw"] = 0.0
        elif q_yaw > 0:
            notes.append("q_yaw > 0 with a constant-heading method (AoA1): the matched truth leaves its validity")
    if any(s.requires_no_sideslip for s in specs):
        ref = float(x0[IPSI])
        if q_lat is None:
            q["q_lat"] = 0.0
        elif q_lat > 0:
            notes.append("q_lat > 0 with AoA1: the target slides sideways, its odometry model (000 eq. 11) no "
                         "longer holds and the procedure marks those steps invalid")
    return ProcessModel(dt=dt, ref_heading=ref, **q), x0, notes


# ---------------------------------------------------------------------------------------------------------------
# bounds


SNAPSHOT_SIZE = 8
_SNAPSHOT_X11, _SNAPSHOT_Y11 = 2, 3


def truth_parameters(spec: MethodSpec, X: np.ndarray, D: float, dt: float) -> np.ndarray:
    """The method's true P at every step: the state map, except that AoA1's previous instant is the previous
    true state (the back-step is only used at step 0)."""
    if spec.previous_instant:
        prev = np.empty_like(X)
        prev[1:] = X[:-1]
        prev[0] = X[0]
        prev[0, [IX, IY]] -= dt * X[0, [IVX, IVY]]
        prev[0, IPSI] -= dt * X[0, IOMEGA]
        tp = tx_from_state(prev, D)
        return np.concatenate([tp[:, 0], X[:, [IX, IY]], tp[:, 1]], axis=1)
    return spec.parameters(X, D, dt)[0]


def snapshot_crlb(obs, X_true: np.ndarray, variances: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """√CRLB of (x11, y11) at the current instant per step from the step's σ_w² (000 eq. 15-17), (n, 2) [m].

    Each member's FIM J_iᵀ diag(1/σ²) J_i (``measurement.bounds.fisher_information``) is placed in the common
    snapshot vector S = [x11(t−Δt), y11(t−Δt), x11(t), y11(t), x12(t−Δt), y12(t−Δt), x12(t), y12(t)] at the columns
    of its P; a fusion adds them (independent noise: 000 eq. 17 sums over observations). Columns no member observes
    are dropped; the CRLB (``measurement.bounds.crlb``) is taken where the FIM has full rank and NaN elsewhere
    (rank-deficient or invalid steps). Each member keeps its own model (AoA1 with its constant-heading TX2), so the
    fused bound is never above a member's alone (the Schur complement of an added PSD information is PSD).
    """
    from measurement.bounds import crlb, fim_rank, fisher_information
    n = X_true.shape[0]
    F = np.zeros((n, SNAPSHOT_SIZE, SNAPSHOT_SIZE))
    used = np.zeros(SNAPSHOT_SIZE, dtype=bool)
    ok = np.asarray(valid, dtype=bool).copy()
    for spec, model, sl in zip(obs.specs, obs.models, obs.slices):
        cols = np.asarray(spec.snapshot_columns)
        var = variances[:, sl]
        good = ok & np.all(np.isfinite(var) & (var > 0), axis=1)
        ok &= good
        if not np.any(good):
            continue
        P = truth_parameters(spec, X_true[good], obs.D, obs.dt)
        Fi = fisher_information(model.jacobian(P), var[good])
        F[np.ix_(np.flatnonzero(good), cols, cols)] += Fi
        used[cols] = True
    out = np.full((n, 2), np.nan)
    if not np.any(ok):
        return out
    keep = np.flatnonzero(used)
    Fk = F[np.ix_(np.flatnonzero(ok), keep, keep)]
    rank = np.atleast_1d(fim_rank(Fk))
    full = rank == keep.size
    if np.any(full):
        C = crlb(Fk[full])
        ix = [int(np.flatnonzero(keep == _SNAPSHOT_X11)[0]), int(np.flatnonzero(keep == _SNAPSHOT_Y11)[0])]
        rows = np.flatnonzero(ok)[full]
        out[rows, 0] = np.sqrt(C[:, ix[0], ix[0]])
        out[rows, 1] = np.sqrt(C[:, ix[1], ix[1]])
    return out


def true_measurement_information(obs, X_true: np.ndarray, variances: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """J_z,k = H(x_k)ᵀ R_k⁻¹ H(x_k) on the truth (validated models), zero at invalid steps, (n, 6, 6)."""
    var = np.where(np.asarray(valid, dtype=bool)[:, None], variances, np.nan)
    H = np.zeros((X_true.shape[0], obs.n_obs, NX))
    good = np.all(np.isfinite(var), axis=1)
    if np.any(good):
        H[good] = obs.jacobian(X_true[good])
    return measurement_information(H, var)


# ---------------------------------------------------------------------------------------------------------------
# the run


@functools.lru_cache(maxsize=16)
def _scenario(name: str, overrides: tuple):
    """``scenarios.get`` memoised per process (a deterministic function of its arguments; results are read-only)."""
    import scenarios
    return scenarios.get(name, **dict(overrides))


def _seed_sequence(seed) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, (int, np.integer)) and seed >= 0:
        return np.random.SeedSequence(int(seed))
    raise TrackingError(f"seed must be an integer >= 0 or a numpy.random.SeedSequence, got {seed!r}")


def _child(ss: np.random.SeedSequence, i: int) -> np.random.Generator:
    """The i-th child of ``ss`` without mutating it (same as ``ss.spawn``'s i-th child from a fresh sequence)."""
    return np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (i,),
                                                        pool_size=ss.pool_size))


def _method_entropy(base: int, method: str, extra=()) -> list[int]:
    """Entropy of one method's variance draw: the same for the method alone and inside a fusion."""
    return [int(base), zlib.crc32(method.encode())] + [int(e) for e in extra]


def _window(scenario, start: float, duration: float | None) -> slice:
    t = scenario.t
    k0 = int(np.searchsorted(t, start - 1e-9))
    if k0 >= t.shape[0]:
        raise TrackingError(f"start must lie in [0, {float(t[-1])}] s for scenario {scenario.name!r}, got {start!r}")
    k1 = t.shape[0] if duration is None else int(np.searchsorted(t, start + duration - 1e-9))
    k1 = max(k1, k0 + 1)
    return slice(k0, min(k1, t.shape[0]))


def matched_odometry(X: np.ndarray, ego_step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ego, target) step distances of a matched truth [m], (n,) each.

    The ego keeps the scenario's step distance d_rr (it drives straight); the target moves, in the ego frame, by
    the relative displacement of TX1 plus the ego's (0, d_rr), and d_tt is the length of that move. When the
    truth has no sideslip (AoA1's matched model) this move lies along the target's heading and AoA1's sensor model
    (000 eq. 11) holds exactly.
    """
    n = X.shape[0]
    d_rr = np.asarray(ego_step, dtype=float).copy()
    move = np.zeros((n, 2))
    move[1:] = X[1:, [IX, IY]] - X[:-1, [IX, IY]]
    move[:, 1] += d_rr
    d_tt = np.hypot(move[:, 0], move[:, 1])
    d_tt[0] = 0.0
    return d_rr, d_tt


def valid_windows(scenario: str, method: str, noise: str = "low", registry: Mapping[str, MethodSpec] = BUILTIN_METHODS,
                  overrides: tuple = ()) -> list[tuple[float, float]]:
    """Intervals [t_start, t_end] [s] of the scenario where every member's procedure is valid at every step.

    Computed from the procedures' validity on the scenario's own geometry (no sampling). Useful to place a study
    window where the method applies (e.g. AoA1 in ``platoon`` needs a relative speed that the scenario reaches
    only after its start).
    """
    from measurement.link import link_geometry
    from measurement.presets import vehicle_preset
    scn = _scenario(scenario, tuple(overrides))
    link = link_geometry(scn.t, scn.tx, scn.relative_heading, scn.L, scn.ego_step_distance,
                         scn.target_step_distance)
    params = vehicle_preset(noise)
    ok = np.ones(scn.n_steps, dtype=bool)
    for part in method_names(method):
        ok &= get_method(part, registry).procedure_factory().validity(link, params).valid
    edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(int), [0]])))
    return [(float(scn.t[a]), float(scn.t[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


def _link_from_states(X, t, L, D, ego_step, target_step):
    from measurement.link import link_geometry
    return link_geometry(t, tx_from_state(X, D), X[:, IPSI], L, ego_step, target_step)


def run_study(config: StudyConfig, seed=None, cache: VarianceCache | None = None,
              registry: Mapping[str, MethodSpec] = BUILTIN_METHODS) -> RunResult:
    """One tracked run (module docstring).

    Parameters
    ----------
    config : StudyConfig
    seed : int or numpy.random.SeedSequence, optional
        The run's seed (``config.seed`` if None). Children 0..3 of its SeedSequence draw the matched truth, the
        initial error, the measurement and (``matched_variances="truth"``) the variances.
    cache : VarianceCache, optional
        Variance memo (default: the per-process :data:`DEFAULT_CACHE`).
    registry : mapping
        Method registry (default :data:`tracking.methods.registry.BUILTIN_METHODS`).

    Returns
    -------
    RunResult

    Raises
    ------
    TrackingError
        Bad configuration, or a method outside its assumptions in the scenario (000 Section IV) unless
        ``config.allow_invalid``.
    """
    if config.method == "rss":
        # the robot's SIMO RSS tracker (001 receiver, 002 noise): same calling convention, same RunResult type
        from tracking.studies.robot import run_robot_study

        return run_robot_study(config, seed, cache, registry)

    import scenarios
    from measurement.presets import vehicle_preset

    t_start = time.perf_counter()
    ss = _seed_sequence(config.seed if seed is None else seed)
    cache = DEFAULT_CACHE if cache is None else cache
    notes: list[str] = []

    ok, why = check_scenario(config.method, config.scenario, registry)
    if not ok:
        if not config.allow_invalid:
            raise TrackingError(f"method {config.method!r} is not valid in scenario {config.scenario!r}: {why} "
                                f"(allow_invalid=True studies the resulting bias)")
        notes.append(f"allowed outside its assumptions: {why}")

    scn = _scenario(config.scenario, tuple(config.scenario_overrides))
    if not hasattr(scn, "tx1_relative_velocity"):
        raise TrackingError(f"scenario {config.scenario!r} is not a vehicle scenario (valid: "
                            f"{list(scenarios.VEHICLE_SCENARIOS)})")
    dt = 1.0 / float(scn.rate_hz)
    start = config.start
    if start == "valid":
        windows = valid_windows(config.scenario, config.method, config.noise, registry,
                                tuple(config.scenario_overrides))
        if not windows:
            raise TrackingError(f"start='valid': method {config.method!r} is valid at no step of scenario "
                                f"{config.scenario!r} ({config.noise} noise)")
        start = windows[0][0]
    win = _window(scn, start, config.duration)
    t = scn.t[win].copy()
    n = t.shape[0]
    obs = observation_function(config.method, scn.L, scn.D, dt, registry)
    params = vehicle_preset(config.noise)
    procedures = [spec.procedure_factory() for spec in obs.specs]

    from measurement.link import link_geometry
    nominal_link = link_geometry(t, scn.tx[win], scn.relative_heading[win], scn.L, scn.ego_step_distance[win],
                                 scn.target_step_distance[win])
    X_nominal = state_from_scenario(scn)[win]

    # --- truth and process model
    if config.truth == "scenario":
        X_true = X_nominal
        link = nominal_link
        if None in (config.q_long, config.q_lat, config.q_yaw):
            tuned = scenario_process(scn, dt, win)
            process = ProcessModel(dt=dt,
                                   q_long=tuned.q_long if config.q_long is None else config.q_long,
                                   q_lat=tuned.q_lat if config.q_lat is None else config.q_lat,
                                   q_yaw=tuned.q_yaw if config.q_yaw is None else config.q_yaw)
        else:
            process = ProcessModel(dt=dt, q_long=config.q_long, q_lat=config.q_lat, q_yaw=config.q_yaw)
        inputs = None
    else:
        process, x0, more = matched_process(obs.specs, X_nominal[0], dt, config.q_long, config.q_lat, config.q_yaw)
        notes += more
        if config.matched_input:
            base = X_nominal.copy()
            base[0] = x0
            dev = sample_trajectory(np.zeros(NX), n, _child(ss, 0), process)
            X_true = base + dev
            inputs = np.zeros((n, NX))
            inputs[1:] = base[1:] - process.predict_state(base[:-1])
        else:
            X_true = sample_trajectory(x0, n, _child(ss, 0), process)
            inputs = None
        d_rr, d_tt = matched_odometry(X_true, scn.ego_step_distance[win])
        link = _link_from_states(X_true, t, scn.L, scn.D, d_rr, d_tt)

    # --- variances (R), validity and the measurement
    t_meas = time.perf_counter()
    R_parts, bias_parts, z_parts, valid, reasons = [], [], [], np.ones(n, dtype=bool), []
    member_snr, power = [], None
    meas_rng = _child(ss, 2)
    for i, (spec, proc) in enumerate(zip(obs.specs, procedures)):
        on_run_link = config.truth == "scenario" or config.matched_variances == "truth"
        if config.truth == "matched" and config.matched_variances == "truth":
            entropy = [int(e) for e in np.atleast_1d(ss.entropy)] + list(ss.spawn_key) + [3, i]
            sv = cached_variances(proc, link, params, config.trials, entropy, config.path, cache, None)
        else:
            sv = cached_variances(proc, nominal_link, params, config.trials, _method_entropy(config.variance_seed,
                                  spec.name), config.path, cache, config.cache_dir)
        if config.truth == "matched":
            validity = proc.validity(link, params)
            member_valid = validity.valid & sv.valid
            member_reason = np.where(validity.valid, np.where(sv.valid, "", "nominal geometry: " + sv.reason),
                                     validity.reason)
        else:
            member_valid, member_reason = sv.valid, sv.reason
        draws = proc.sample(link, params, meas_rng, 1, path=config.path)[:, 0, :]
        truth_G = proc.truth(link)
        from measurement.procedures.base import residual as proc_residual
        zi = truth_G + proc_residual(proc, draws, truth_G)
        ang = np.asarray(proc.angular, dtype=bool)
        if ang.any():
            zi[:, ang] = np.pi - np.mod(np.pi - zi[:, ang], 2 * np.pi)
        Ri = np.where(member_valid[:, None], sv.variances, np.nan)
        zi = np.where(member_valid[:, None], zi, np.nan)
        R_parts.append(Ri)
        bias_parts.append(np.where(member_valid[:, None], sv.bias, np.nan))
        z_parts.append(zi)
        valid &= member_valid
        prefix = f"{spec.name}: " if len(obs.specs) > 1 else ""
        reasons.append(np.where(member_valid, "", np.char.add(prefix, np.asarray(member_reason, dtype=str))))
        member_snr.append(sv.snr if on_run_link else proc.snr(link, params))
        if power is None:
            power = sv.received_power if on_run_link else proc.received_power(link, params)
    R = np.concatenate(R_parts, axis=1)
    z = np.concatenate(z_parts, axis=1)
    bias = np.concatenate(bias_parts, axis=1)
    reason = reasons[0]
    for r in reasons[1:]:
        reason = np.where(reason == "", r, np.where(r == "", reason, np.char.add(np.char.add(reason, "; "), r)))
    measurement_wall = time.perf_counter() - t_meas
    n_invalid = int(np.count_nonzero(~valid))
    if config.truth == "matched" and n_invalid:
        notes.append(f"matched truth: {n_invalid} of {n} steps outside the method's validity (predict-only); "
                     f"first reason: {reason[~valid][0]}")

    # --- filter
    P0 = np.diag(np.square(config.initial_sigma))
    x_hat0 = X_true[0] + np.linalg.cholesky(P0) @ _child(ss, 1).standard_normal(NX)
    offsets = None
    if inputs is not None and any(spec.previous_instant for spec in obs.specs):
        offsets = process.backstep(inputs)           # F⁻¹ u_k: the known part of x_{k−1} − F⁻¹ x_k
        offsets[0] = 0.0
    if config.coupling == "loose":
        from tracking.filters.loose import run_loose_filter

        fr = run_loose_filter(obs, process, config.filter_config(), x_hat0, P0, z, R, inputs)
        notes.append("loose coupling: the filter updated with per-step position fixes (R = their CRLB); NIS is the "
                     "fixes' (dof = len(P)); per-observation residuals are not available")
        residual = np.full_like(z, np.nan)
        residual_var = np.full_like(z, np.nan)
    else:
        fr = run_filter(obs, process, config.filter_config(), x_hat0, P0, z, R, inputs, offsets)
        residual, residual_var = fr.innovation, fr.innovation_var

    # --- consistency and bounds
    from tracking.metrics.consistency import nees as nees_fn
    nees = nees_fn(X_true, fr.x, fr.P)
    err = -state_error(X_true, fr.x)
    crlb_xy = snapshot_crlb(obs, X_true, R, valid)
    if config.compute_pcrlb:
        Jz = true_measurement_information(obs, X_true, R, valid)
        pb = pcrlb(process.F, process.Q, P0, Jz)
        pc = pb.bound
        sp = np.sqrt(np.diagonal(pc, axis1=1, axis2=2)[:, [IX, IY]])
    else:
        pc, sp = None, np.full((n, 2), np.nan)
    wall = time.perf_counter() - t_start
    return RunResult(
        config=config, seed_entropy=ss.entropy, seed_spawn_key=tuple(ss.spawn_key), t=t, x_true=X_true,
        x_est=fr.x, P_est=fr.P, nees=nees, nis=fr.nis,
        nis_dof=fr.nis_dof, error_x=err[:, IX], error_y=err[:, IY],
        sigma_x=np.sqrt(fr.P[:, IX, IX]), sigma_y=np.sqrt(fr.P[:, IY, IY]),
        sqrt_crlb_x=crlb_xy[:, 0], sqrt_crlb_y=crlb_xy[:, 1], sqrt_pcrlb_x=sp[:, 0], sqrt_pcrlb_y=sp[:, 1],
        pcrlb=pc, z=z, R=R, bias=bias, residual=residual, residual_var=residual_var,
        observation_names=obs.observation_names, angular=obs.angular.copy(), valid=valid, reason=reason,
        received_power=power, snr=member_snr[0], member_snr=tuple(member_snr), updated=fr.updated, gated=fr.gated,
        n_invalid=n_invalid, n_predict_only=int(np.count_nonzero(fr.nis_dof == 0)), n_gated=fr.n_gated,
        n_not_pd=int(np.count_nonzero(fr.not_pd)), cholesky_fallbacks=fr.cholesky_fallbacks,
        eigen_clips=fr.eigen_clips, diverged=fr.diverged, divergence_step=fr.divergence_step,
        divergence_reason=fr.divergence_reason, process=process, P0=P0, notes=tuple(notes), wall_time=wall,
        filter_wall_time=fr.wall_time, measurement_wall_time=measurement_wall)
