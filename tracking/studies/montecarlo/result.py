"""The result of a Monte Carlo study (:class:`MonteCarloResult`): configuration, runs, aggregates, timing, and its
JSON summary (the keys of ``vlp-track mc --json``)."""

from __future__ import annotations

from dataclasses import dataclass

from tracking.methods.registry import scenario_platform
from tracking.studies.montecarlo.aggregate import Aggregates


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
    aggregates: Aggregates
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
        return "receiver" if scenario_platform(self.config.scenario) == "robot" else "TX1"

    @property
    def consistent(self) -> bool:
        """The family-wise check passed (:attr:`Aggregates.consistency`; False without one)."""
        return self.aggregates.consistency is not None and self.aggregates.consistency.passed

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
        if a.rmse_z_t is not None:
            out.update({"rmse_z": a.rmse_z, "sqrt_pcrlb_z": a.sqrt_pcrlb_z, "rmse_z_t": a.rmse_z_t,
                        "sqrt_pcrlb_z_t": a.sqrt_pcrlb_z_t, "efficiency_z": eff(a.efficiency_z)})
        return out
