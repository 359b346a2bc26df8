"""What a tracked run returns (:class:`RunResult`, the robot's :class:`RobotRunResult`) and what a Monte Carlo study
returns (:class:`MonteCarloResult`): arrays over named axes, handed to a user as an ``xarray.Dataset``
(``to_xarray()``).

Axes (dimension names of ``to_xarray()``): ``step`` (time, ``t``), ``axis`` (the tracked point's position axes,
``x``, ``y`` and, for a 3-D robot run, ``z``), ``obs`` (the observations, ``observation_names``), ``state`` and
``state2`` (the state entries, covariances are ``(step, state, state2)``), ``run`` (the runs of a study). The
per-axis names of the public contract (``error_x``, ``sigma_y``, ``sqrt_pcrlb_z``, ...) are read-only views of the
axis arrays (``error[:, axis_index("x")]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from tracking.models.vehicle import STATE_NAMES
from tracking.studies.axes import AXIS_ARRAYS, VEHICLE_AXES, AxisViews, tracked_point


def _xarray():
    import xarray
    return xarray


@dataclass(frozen=True)
class RunResult(AxisViews):
    """A tracked run, time-major (n steps, m observations, k position axes, nx state entries).

    Errors are estimate − truth. The tracked point is TX1 (x11, y11) for a vehicle, the receiver for the robot.

    Attributes
    ----------
    config : StudyConfig
    seed_entropy : int or sequence of int
        Entropy of the run's SeedSequence (with ``seed_spawn_key``, reproduces the run).
    seed_spawn_key : tuple
    t : (n,) [s]
    x_true, x_est : (n, nx)
    P_est : (n, nx, nx)
    nees : (n,)
        NEES of the full state (NaN where the filter stopped).
    nis : (n,)
        NIS at attempted updates (gated included), NaN at predict-only steps.
    nis_dof : (n,) int
    axis_names : tuple[str, ...]
        The k position axes of the tracked point (``("x", "y")``, or ``("x", "y", "z")``).
    error : (n, k) [m]
        Estimate − truth of the tracked point (x̂11 − x11, ŷ11 − y11 for a vehicle).
    sigma : (n, k) [m]
        Filter σ of the tracked point.
    sqrt_crlb : (n, k) [m]
        Snapshot √CRLB from the step's σ_w² (000 eq. 15-17; NaN where invalid or singular).
    sqrt_pcrlb : (n, k) [m]
        √PCRLB (NaN if not computed).
    pcrlb : (n, nx, nx) or None
        The PCRLB matrix.
    z : (n, m)
        Measurements (NaN where invalid).
    R : (n, m)
        The variances the filter used, R_k = diag(R[k]): c_K · r_scale · σ_w² with c_K = (K − 1)/(K − 3)
        (:func:`tracking.studies.config.r_correction_factor`; c_K = 1 with ``r_correction=False`` and for the
        robot, whose σ_n² are not sampled). NaN where not used.
    sigma_w2 : (n, m)
        The sampled σ_w² that set the snapshot CRLB (000 eq. 17); the robot's σ_n² at the true power.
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
        The filter's process model (``F``, ``Q``, ``dt``).
    P0 : (nx, nx)
        The filter's prior covariance at step 0; ``x0`` (nx,) its prior mean (None if not recorded).
    notes : tuple[str, ...]
        Human-readable remarks (validity violations of a matched truth, refused or allowed assumptions).
    wall_time, filter_wall_time, measurement_wall_time : float [s]
    state_names : tuple[str, ...]
        Names of the nx state entries.
    valid_obs : (n, m) bool or None
        Per-observation validity (every member's procedure, its σ_w²); ``valid`` = all of a step's.
    used : (n, m) bool or None
        Observations that entered an accepted update (or a re-initialisation).
    reinitialised : (n,) bool or None
        The track was (re)initiated from the position fix (:mod:`tracking.filters.initiation`).
    dropped, outlier : (n, m) bool or None
        Injected dropouts and outliers (:mod:`tracking.studies.faults`).
    selection : MemberSelection or None
        ``method="best"``: the member used per step (:mod:`tracking.studies.selection`); ``sqrt_crlb`` is its bound.
    mode_probability : (n, r) or None
        Mode probabilities after each step of a filter with modes (``imm``: columns in the order of
        :attr:`tracking.filters.imm.ImmConfig.mode_names`); None for the other filters.
    whitened : (n, m) or None
        Whitened innovations e_k = L_k⁻¹ ν_k, S_k = L_k L_kᵀ, of the accepted updates (NaN elsewhere), the input of
        the truth-free whiteness test (:func:`tracking.metrics.whiteness.whiteness_test`); None: not kept.
    particles : (n, k, nx) or None
        A thinned particle cloud of the state after each step (``pf`` in a single tracked run, for its recording;
        None in Monte Carlo runs and for the other filters).
    """

    config: object
    seed_entropy: object
    seed_spawn_key: tuple
    t: np.ndarray
    x_true: np.ndarray
    x_est: np.ndarray
    P_est: np.ndarray
    nees: np.ndarray
    nis: np.ndarray
    nis_dof: np.ndarray
    axis_names: tuple
    error: np.ndarray
    sigma: np.ndarray
    sqrt_crlb: np.ndarray
    sqrt_pcrlb: np.ndarray
    pcrlb: np.ndarray | None
    z: np.ndarray
    R: np.ndarray
    sigma_w2: np.ndarray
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
    process: object
    P0: np.ndarray
    notes: tuple
    wall_time: float
    filter_wall_time: float
    measurement_wall_time: float
    # keyword-only with defaults: subclasses (the robot's result) add required fields after these
    x0: np.ndarray | None = field(default=None, kw_only=True)
    state_names: tuple = field(default=STATE_NAMES, kw_only=True)
    valid_obs: np.ndarray | None = field(default=None, kw_only=True)
    used: np.ndarray | None = field(default=None, kw_only=True)
    reinitialised: np.ndarray | None = field(default=None, kw_only=True)
    dropped: np.ndarray | None = field(default=None, kw_only=True)
    outlier: np.ndarray | None = field(default=None, kw_only=True)
    selection: object = field(default=None, kw_only=True)
    mode_probability: np.ndarray | None = field(default=None, kw_only=True)
    whitened: np.ndarray | None = field(default=None, kw_only=True)
    particles: np.ndarray | None = field(default=None, kw_only=True)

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
        """Per-axis RMSE, mean σ, mean √CRLB, mean √PCRLB of x and y, NEES / NIS means, counts and timing
        (JSON-ready)."""
        c = self.config
        out = {"scenario": c.scenario, "method": c.method, "noise": c.noise, "filter": c.filter, "truth": c.truth,
               "seed": c.seed, "n_steps": self.n_steps, "rate_hz": 1.0 / self.process.dt}
        for a in VEHICLE_AXES:
            out[f"rmse_{a}"] = finite_rms(self.axis_values("error", a))
        for a in VEHICLE_AXES:
            out[f"mean_sigma_{a}"] = finite_mean(self.axis_values("sigma", a))
        for name in ("sqrt_crlb", "sqrt_pcrlb"):
            for a in VEHICLE_AXES:
                out[f"mean_{name}_{a}"] = finite_mean(self.axis_values(name, a))
        out.update({
            "nees_mean": finite_mean(self.nees), "nis_mean": finite_mean(self.nis),
            "nis_dof_mean": float(np.mean(self.nis_dof[self.nis_dof > 0])) if np.any(self.nis_dof > 0) else 0.0,
            "invalid_steps": self.n_invalid, "predict_only_steps": self.n_predict_only, "gated_steps": self.n_gated,
            "valid_steps": self.n_steps - self.n_invalid, "updated_steps": self.n_updated,
            "partial_steps": self.n_partial, "reinitialised": self._count(self.reinitialised),
            "injected_dropouts": self._count(self.dropped), "injected_outliers": self._count(self.outlier),
            "gated": self.n_gated, "not_pd_steps": self.n_not_pd, "cholesky_fallbacks": self.cholesky_fallbacks,
            "eigen_clips": self.eigen_clips, "diverged": self.diverged, "divergence_step": self.divergence_step,
            "divergence_reason": self.divergence_reason, "wall_time_s": self.wall_time,
            "real_time_factor": self.real_time_factor,
        })
        if self.selection is not None:          # --method best (tracking.studies.selection.MemberSelection)
            out.update(method_steps=self.selection.steps(), method_choice=self.selection.labels())
        return out

    def to_xarray(self):
        """The run as an ``xarray.Dataset`` over ``step``, ``axis``, ``obs``, ``state``, ``state2`` (module
        docstring); the configuration and the run's outcome are its ``attrs``."""
        xr = _xarray()
        state, obs = ("step", "state"), ("step", "obs")
        data = {"x_true": (state, self.x_true), "x_est": (state, self.x_est),
                "P_est": (("step", "state", "state2"), self.P_est), "nees": ("step", self.nees),
                "nis": ("step", self.nis), "nis_dof": ("step", self.nis_dof)}
        data.update({name: (("step", "axis"), getattr(self, name)) for name in AXIS_ARRAYS})
        data.update({name: (obs, getattr(self, name)) for name in ("z", "R", "sigma_w2", "bias", "residual",
                                                                    "residual_var")})
        data.update({name: ("step", getattr(self, name)) for name in ("valid", "updated", "gated")})
        data["reason"] = ("step", np.asarray(self.reason, dtype=str))
        for name in ("valid_obs", "used", "dropped", "outlier"):
            if getattr(self, name) is not None:
                data[name] = (obs, getattr(self, name))
        if self.reinitialised is not None:
            data["reinitialised"] = ("step", self.reinitialised)
        if self.pcrlb is not None:
            data["pcrlb"] = (("step", "state", "state2"), self.pcrlb)
        coords = {"t": ("step", self.t), "axis": list(self.axis_names), "obs": list(self.observation_names),
                  "state": list(self.state_names), "state2": list(self.state_names),
                  "angular": ("obs", np.asarray(self.angular, dtype=bool))}
        attrs = config_attrs(self.config)
        attrs.update({"diverged": int(self.diverged), "divergence_step": int(self.divergence_step),
                      "divergence_reason": self.divergence_reason, "n_invalid": int(self.n_invalid),
                      "n_gated": int(self.n_gated), "notes": "\n".join(self.notes)})
        return xr.Dataset(data, coords=coords, attrs=attrs)


@dataclass(frozen=True)
class RobotRunResult(RunResult):
    """A tracked robot run: :class:`RunResult` (tracked point = the receiver, l_R) plus the robot's extras.

    State arrays (``x_true``, ``x_est``, ``P_est``, ``pcrlb``) are on the physical state [x, y, vx, vy] or
    [x, y, z, vx, vy, vz] (``axis_names`` ``("x", "y")`` or ``("x", "y", "z")``); ``z``, ``R``, ``residual`` are per
    photodiode [W, W²] (``z`` NaN: outside the FOV at the truth; ``R`` NaN: not used by the filter, i.e. that or
    outside the FOV at its prior); ``R`` is r_scale · σ_n² at the filter's predicted power, ``sigma_w2`` σ_n² at
    the true power (the draws' variance, which sets the bounds); ``received_power`` and ``snr`` are (n, N) (true
    f_n [W]; f_n² / σ_n², linear); ``bias`` is 0 (the noise is zero-mean by construction) or NaN where not
    observed; ``valid`` is True where every photodiode sees the LED at the truth.

    Extra attributes
    ----------------
    tracked_point : str
        ``"receiver"``.
    known_height : bool
    sqrt_crlb_variance_only, sqrt_pcrlb_variance_only : (n, k) [m]
        √ of the bounds without the ½ tr(C⁻¹∂C C⁻¹∂C) term (k = 2 or 3 position axes).
    variance_term_ratio : (n,)
        max over photodiodes of ½ slope² / σ_n²: the relative weight the variance term adds.
    r_passes : int
        Passes of the predicted-state R fixed point; ``r_mismatch`` its final relative mismatch.
    matched_scale : float
        Scale s of the matched mean path towards the room centre (1 for scenario truth).
    pd_offsets, pd_normals : (N, 3)
    led, room : (3,) [m]
    noise_model : RobotNoise or ConstantNoise
        The model ``config.noise`` selected: ``"signal-dependent"`` (002 eq. 5, default) or ``"constant"``
        (001 Chapter 4's σ²).
    """

    tracked_point: str
    known_height: bool
    sqrt_crlb_variance_only: np.ndarray
    sqrt_pcrlb_variance_only: np.ndarray
    variance_term_ratio: np.ndarray
    r_passes: int
    r_mismatch: float
    matched_scale: float
    pd_offsets: np.ndarray
    pd_normals: np.ndarray
    led: np.ndarray
    room: np.ndarray
    noise_model: object

    @property
    def R_true(self) -> np.ndarray:
        """σ_n² at the true power, (n, N) [W²] (= ``sigma_w2``)."""
        return self.sigma_w2


@dataclass(frozen=True)
class MonteCarloResult:
    """A Monte Carlo study: its configuration, the runs and their aggregates.

    Attributes
    ----------
    config : StudyConfig
        As given (``cache_dir`` unchanged).
    seed : int
        Study seed; run i used child i of ``SeedSequence(seed).spawn(runs)``.
    runs : int
        M.
    aggregates : Aggregates
    records : tuple of RunRecord
        The runs, in index order.
    computed, loaded : tuple of int
        Indices computed by this call and loaded from ``out_dir``.
    scheduler : str
        ``"serial"``, ``"local dask cluster (W workers)"`` or ``"dask scheduler ADDRESS"``.
    workers : int
        Processes that computed runs (1 serial).
    wall_time : float [s]
        Whole call, cluster start-up included.
    compute_wall_time : float [s]
        From the first computed run's start to the last one's end, as seen by this process (0 if none).
    variance_computations : int
        Variance-cache misses of the computed runs (how often σ_w² were sampled).
    out_dir : str or None
    config_hash : str
    notes : tuple[str, ...]
    """

    config: object
    seed: int
    runs: int
    aggregates: object
    records: tuple
    computed: tuple
    loaded: tuple
    scheduler: str
    workers: int
    wall_time: float
    compute_wall_time: float
    variance_computations: int
    out_dir: str | None
    config_hash: str
    notes: tuple = ()

    def __getattr__(self, name):
        # the aggregates read as attributes of the result (result.anees, result.rmse_x_t, ...)
        if name != "aggregates" and "aggregates" in self.__dict__ and hasattr(self.__dict__["aggregates"], name):
            return getattr(self.__dict__["aggregates"], name)
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def throughput(self) -> float:
        """Runs computed per second of compute wall time (NaN if none was computed)."""
        if not self.computed or self.compute_wall_time <= 0:
            return float("nan")
        return len(self.computed) / self.compute_wall_time

    @property
    def tracked_point(self) -> str:
        return tracked_point(self.config)

    @property
    def consistent(self) -> bool:
        """The family-wise check passed (:attr:`Aggregates.consistency`; False without one)."""
        return self.aggregates.consistency is not None and self.aggregates.consistency.passed

    @property
    def axis_names(self) -> tuple[str, ...]:
        """Position axes of the tracked point (the records' axes)."""
        return self.records[0].axis_names if self.records else VEHICLE_AXES

    def to_xarray(self):
        """The study as an ``xarray.Dataset``: the runs' per-step arrays over ``run``, ``step`` (and ``axis``),
        the aggregates over ``step`` (``anees_t``, ``anis_t`` with their χ² bounds, ``rmse_t`` and
        ``sqrt_pcrlb_t`` over ``axis``); the scalar aggregates and the configuration are its ``attrs``."""
        xr = _xarray()
        a = self.aggregates
        axes = self.axis_names
        rec = self.records
        data = {name: (("run", "step"), np.stack([getattr(r, name) for r in rec]))
                for name in ("nees", "nis", "nis_dof", "valid", "gated")}
        data.update({name: (("run", "step", "axis"), np.stack([getattr(r, name) for r in rec]))
                     for name in AXIS_ARRAYS})
        data.update({"anees_t": ("step", a.nees), "anees_t_lower": ("step", a.nees_lower),
                     "anees_t_upper": ("step", a.nees_upper), "anis_t": ("step", a.nis),
                     "anis_t_lower": ("step", a.nis_lower), "anis_t_upper": ("step", a.nis_upper),
                     "rmse_t": (("step", "axis"), np.stack([getattr(a, f"rmse_{x}_t") for x in axes], axis=1)),
                     "sqrt_pcrlb_t": (("step", "axis"),
                                      np.stack([getattr(a, f"sqrt_pcrlb_{x}_t") for x in axes], axis=1)),
                     "diverged": ("run", np.array([r.diverged for r in rec], dtype=bool))})
        coords = {"run": [r.index for r in rec], "t": ("step", a.t), "axis": list(axes)}
        attrs = config_attrs(self.config)
        attrs.update({"study_seed": int(self.seed), "runs": int(a.runs), "nx": int(a.nx), "anees": a.anees,
                      "anees_interval": list(a.anees_interval.as_list()), "anis": a.anis,
                      "anis_interval": list(a.anis_interval.as_list()), "confidence": a.confidence,
                      "config_hash": self.config_hash})
        return xr.Dataset(data, coords=coords, attrs=attrs)

    def summary(self) -> dict:
        """JSON-ready summary: the keys of ``vlp-track mc --json`` and extras; ``consistent`` (bool) and
        ``verdicts`` ({statistic: {value, interval, inside}}) are the family-wise check at ``family_confidence``
        (:mod:`tracking.metrics.family`)."""
        a = self.aggregates
        c = self.config

        def eff(e):
            return None if e is None else {"ratio": e.ratio, "range": [e.lower, e.upper],
                                           "confidence": e.confidence}
        out = {
            "scenario": c.scenario, "method": c.method, "filter": c.filter, "truth": c.truth, "runs": a.runs,
            "anees": a.anees, "anees_interval": a.anees_interval.as_list(),
            "anis": a.anis, "anis_interval": a.anis_interval.as_list(),
            "rmse_x": a.rmse_x, "rmse_y": a.rmse_y, "sqrt_pcrlb_x": a.sqrt_pcrlb_x, "sqrt_pcrlb_y": a.sqrt_pcrlb_y,
            "diverged": a.diverged,
            "t": a.t, "nees": a.nees, "nis": a.nis, "rmse_x_t": a.rmse_x_t, "sqrt_pcrlb_x_t": a.sqrt_pcrlb_x_t,
            # extras
            "noise": c.noise, "trials": c.trials, "seed": self.seed, "start": c.start, "duration": c.duration,
            "tracked_point": self.tracked_point, "confidence": a.confidence, "nx": a.nx, "n_steps": int(a.t.size),
            "anees_runs_used": a.anees_runs_used, "anees_final": a.anees_final,
            "anees_final_interval": a.anees_final_interval.as_list(),
            "anees_fraction_inside": a.anees_fraction_inside, "anis_dof": a.anis_dof,
            "anis_fraction_inside": a.anis_fraction_inside, "anis_accepted": a.anis_accepted,
            "anis_accepted_interval": a.anis_accepted_interval.as_list(),
            "nees_lower": a.nees_lower, "nees_upper": a.nees_upper, "nis_lower": a.nis_lower,
            "nis_upper": a.nis_upper, "rmse_y_t": a.rmse_y_t, "sqrt_pcrlb_y_t": a.sqrt_pcrlb_y_t,
            "efficiency_x": eff(a.efficiency_x), "efficiency_y": eff(a.efficiency_y),
            "diverged_runs": list(a.diverged_runs),
            "computed_runs": len(self.computed), "loaded_runs": len(self.loaded), "scheduler": self.scheduler,
            "workers": self.workers, "wall_time_s": self.wall_time, "compute_wall_time_s": self.compute_wall_time,
            "throughput_runs_per_s": self.throughput, "variance_computations": self.variance_computations,
            "out": self.out_dir, "config_hash": self.config_hash, "notes": list(self.notes),
        }
        # the family-wise check of tracking.testing.assert_consistent (``vlp-track mc --check``)
        check = a.consistency
        out["consistent"] = None if check is None else check.passed
        out["verdicts"] = None if check is None else check.verdicts()
        out["family_confidence"] = None if check is None else check.confidence
        out["per_statistic_confidence"] = None if check is None else check.per_statistic_confidence
        out["whiteness"] = None if a.whiteness is None else a.whiteness.summary()
        if a.rmse_z_t is not None:
            out.update({"rmse_z": a.rmse_z, "sqrt_pcrlb_z": a.sqrt_pcrlb_z, "rmse_z_t": a.rmse_z_t,
                        "sqrt_pcrlb_z_t": a.sqrt_pcrlb_z_t, "efficiency_z": eff(a.efficiency_z)})
        return out


def finite_mean(a) -> float:
    """Mean over the finite entries (NaN where there is none; None gives NaN)."""
    if a is None:
        return float("nan")
    a = np.asarray(a, dtype=float)
    return float(np.nanmean(a)) if np.any(np.isfinite(a)) else float("nan")


def finite_rms(a) -> float:
    """√(mean of squares) over the finite entries (NaN where there is none; None gives NaN)."""
    if a is None:
        return float("nan")
    a = np.asarray(a, dtype=float)
    return float(np.sqrt(np.nanmean(a**2))) if np.any(np.isfinite(a)) else float("nan")


def config_attrs(config) -> dict:
    """The fields of a :class:`~tracking.studies.config.StudyConfig` as ``attrs`` of a Dataset (numbers and
    strings as they are, None as ``""``, tuples as strings, so the Dataset writes to netCDF)."""
    out = {}
    for name in config.__dataclass_fields__:
        v = getattr(config, name)
        if v is None:
            v = ""
        elif isinstance(v, bool):
            v = int(v)
        elif not isinstance(v, (int, float, str)):
            v = repr(v)
        out[name] = v
    return out
