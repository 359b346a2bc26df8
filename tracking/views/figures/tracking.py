r"""Tracking figures the seeds do not have: RMSE vs √PCRLB vs √CRLB over time, and NEES with χ² bounds.

The plotting functions take plain arrays, so they draw any Monte Carlo study (ours or someone else's):

* :func:`plot_rmse` — RMSE over M runs at each step, √(mean e²), against the posterior CRLB √PCRLB (the bound of
  any estimator that uses the whole measurement history and the motion model) and the snapshot √CRLB of the same
  step's measurement alone (000 eq. 15). The shaded band is where the RMSE of an *efficient* estimator with Gaussian
  errors falls with probability ``confidence``: M·MSE/PCRLB ~ χ²(M), so RMSE ∈ √PCRLB · √(χ²_{α/2, 1−α/2}(M)/M)
  (:func:`tracking.metrics.consistency.efficiency`).
* :func:`plot_nees` — the average NEES over runs at each step against its two-sided χ² interval: for a consistent
  filter M·ANEES_k ~ χ²(M n_x), so ANEES_k ∈ χ²_{α/2, 1−α/2}(M_k n_x)/M_k with M_k the runs with a finite NEES at
  step k (Bar-Shalom, Li & Kirubarajan 2001, §5.4; :func:`tracking.metrics.consistency.chi2_interval`).

:func:`matched_runs` is the small driver: M runs of :func:`tracking.studies.tracked_run.run_study` (serially) with
per-run seeds from ``SeedSequence(seed).spawn(M)``, stacked into :class:`MonteCarloTracks`;
:func:`method_tracking_figure` draws one method's figure from it.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import numpy as np
from matplotlib.figure import Figure

from tracking.errors import TrackingError
from tracking.methods.registry import method_specs
from tracking.metrics.consistency import efficiency, per_step_interval
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache
from tracking.views.figures.rendering import CM, FigureResult, FigureUnavailableError, attach_caption, fmt


def _as_runs(errors) -> np.ndarray:
    """Errors as (M, n, k)."""
    e = np.asarray(errors, dtype=float)
    if e.ndim == 2:
        e = e[:, :, None]
    if e.ndim != 3 or e.shape[0] < 1 or e.shape[1] < 1:
        raise TrackingError(f"errors must have shape (M, n) or (M, n, k) with M, n >= 1, got shape {e.shape}")
    return e


def _as_bound(name: str, bound, n: int, k: int) -> np.ndarray:
    b = np.asarray(bound, dtype=float)
    if b.ndim == 1:
        b = b[:, None]
    if b.shape != (n, k):
        raise TrackingError(f"{name} must have shape ({n},) or ({n}, {k}) to match the errors, got shape "
                            f"{np.asarray(bound).shape}")
    if np.any(b[np.isfinite(b)] < 0):
        raise TrackingError(f"{name} must be >= 0 where finite (a square-root bound [m])")
    return b


def _check_t(t, n: int) -> np.ndarray:
    t = np.asarray(t, dtype=float)
    if t.shape != (n,):
        raise TrackingError(f"t must have shape ({n},) (one time per step), got shape {t.shape}")
    return t


def rmse_statistics(errors, sqrt_pcrlb, sqrt_crlb, confidence: float = 0.95) -> dict:
    """Per-step RMSE over runs and the efficient-estimator band, per axis.

    Parameters
    ----------
    errors : (M, n) or (M, n, k) [m]
        Estimate − truth of each run at each step (NaN where a run has no estimate).
    sqrt_pcrlb, sqrt_crlb : (n,) or (n, k) [m]
        √PCRLB and snapshot √CRLB per step (NaN where undefined).
    confidence : float
        Two-sided probability of the band.

    Returns
    -------
    dict
        ``rmse``, ``band_lo``, ``band_hi`` (n, k) [m]; ``ratio`` (k,) — √(mean e²/PCRLB) over steps and runs —,
        ``ratio_lo``, ``ratio_hi`` — its range for an efficient estimator —, ``crlb_ratio`` (k,) — mean over steps
        of RMSE / √CRLB —, ``runs``.
    """
    e = _as_runs(errors)
    M, n, k = e.shape
    P = _as_bound("sqrt_pcrlb", sqrt_pcrlb, n, k)
    C = _as_bound("sqrt_crlb", sqrt_crlb, n, k)
    rmse = np.full((n, k), np.nan)
    ratio, crlb_ratio = np.full(k, np.nan), np.full(k, np.nan)
    lo_f = hi_f = math.nan
    for a in range(k):
        eff = efficiency(e[:, :, a], P[:, a] ** 2, confidence)
        rmse[:, a] = eff.rmse
        ratio[a] = eff.ratio
        lo_f, hi_f = eff.lower, eff.upper
        with np.errstate(invalid="ignore", divide="ignore"):
            r = eff.rmse / C[:, a]
        crlb_ratio[a] = float(np.nanmean(r)) if np.any(np.isfinite(r)) else math.nan
    return {"rmse": rmse, "band_lo": lo_f * P, "band_hi": hi_f * P, "ratio": ratio, "ratio_lo": lo_f,
            "ratio_hi": hi_f, "crlb_ratio": crlb_ratio, "runs": M}


def nees_statistics(nees, dof: int, confidence: float = 0.95) -> dict:
    """Per-step average NEES over runs and its χ² interval.

    Parameters
    ----------
    nees : (M, n)
        NEES of each run at each step (NaN where undefined).
    dof : int
        State dimension n_x (NEES ~ χ²(n_x) per run for a consistent filter).
    confidence : float
        Two-sided confidence of the interval.

    Returns
    -------
    dict
        ``anees``, ``lo``, ``hi`` (n,), ``count`` (n,) runs with a finite NEES, ``inside`` (fraction of steps with
        ANEES in [lo, hi]), ``mean`` (time average of ANEES), ``dof``, ``confidence``.
    """
    x = np.asarray(nees, dtype=float)
    if x.ndim != 2 or x.shape[0] < 1:
        raise TrackingError(f"nees must have shape (M, n) with M >= 1, got shape {x.shape}")
    if isinstance(dof, bool) or int(dof) != dof or int(dof) < 1:
        raise TrackingError(f"dof must be an integer >= 1, got {dof!r}")
    if not 0.0 < float(confidence) < 1.0:
        raise TrackingError(f"confidence must lie in (0, 1), got {confidence!r}")
    dof = int(dof)
    ok = np.isfinite(x)
    count = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        anees = np.where(count > 0, np.where(ok, x, 0.0).sum(axis=0) / count, np.nan)
    lo, hi = per_step_interval(np.maximum(count, 1) * dof, count, confidence)
    fin = np.isfinite(anees)
    inside = float(np.mean((anees[fin] >= lo[fin]) & (anees[fin] <= hi[fin]))) if fin.any() else math.nan
    return {"anees": anees, "lo": lo, "hi": hi, "count": count, "inside": inside,
            "mean": float(np.nanmean(anees)) if fin.any() else math.nan, "dof": dof, "confidence": float(confidence)}


def plot_rmse(ax, t, errors, sqrt_pcrlb, sqrt_crlb, axis: int = 0, axis_name: str = "x11",
              confidence: float = 0.95) -> dict:
    """Draw RMSE vs √PCRLB vs √CRLB of one axis on ``ax`` (log y, cm); returns :func:`rmse_statistics`."""
    stats = rmse_statistics(errors, sqrt_pcrlb, sqrt_crlb, confidence)
    n = stats["rmse"].shape[0]
    t = _check_t(t, n)
    k = stats["rmse"].shape[1]
    P = _as_bound("sqrt_pcrlb", sqrt_pcrlb, n, k)[:, axis]
    C = _as_bound("sqrt_crlb", sqrt_crlb, n, k)[:, axis]
    ax.fill_between(t, CM * stats["band_lo"][:, axis], CM * stats["band_hi"][:, axis], color="tab:blue", alpha=0.2,
                    lw=0, label=f"{100 * confidence:g} % range of an efficient estimator (M = {stats['runs']})")
    ax.semilogy(t, CM * C, color="0.45", lw=1.0, label="√CRLB (snapshot, one step's measurement)")
    ax.semilogy(t, CM * P, color="tab:blue", lw=1.8, label="√PCRLB (posterior, whole history)")
    ax.semilogy(t, CM * stats["rmse"][:, axis], color="k", lw=1.0, label=f"RMSE over {stats['runs']} runs")
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"error of {axis_name} [cm]")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    return stats


def plot_nees(ax, t, nees, dof: int, confidence: float = 0.95) -> dict:
    """Draw the average NEES over runs with its χ² interval on ``ax``; returns :func:`nees_statistics`."""
    stats = nees_statistics(nees, dof, confidence)
    t = _check_t(t, stats["anees"].shape[0])
    M = int(np.max(stats["count"])) if stats["count"].size else 0
    ax.fill_between(t, stats["lo"], stats["hi"], color="tab:green", alpha=0.25, lw=0,
                    label=f"{100 * confidence:g} % χ²({M}·{dof})/{M} interval")
    ax.axhline(dof, color="tab:green", lw=1, ls="--", label=f"n_x = {dof}")
    ax.plot(t, stats["anees"], color="k", lw=0.8, label=f"ANEES over {M} runs")
    top = np.nanmax(stats["hi"]) if np.any(np.isfinite(stats["hi"])) else 2.0 * dof
    peak = np.nanmax(stats["anees"]) if np.any(np.isfinite(stats["anees"])) else top
    ax.set_ylim(0, max(2.0 * top, min(peak * 1.1, 6.0 * top)))
    ax.set_xlabel("time [s]")
    ax.set_ylabel("average NEES [-]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", ncol=3)
    return stats


def tracking_figure(t, errors, sqrt_pcrlb, sqrt_crlb, nees, dof: int, confidence: float = 0.95,
                    axis_names=("x11", "y11"), title: str = ""):
    """A three-panel figure: RMSE vs bounds for each axis, then NEES with its χ² interval.

    Parameters
    ----------
    t : (n,) [s]
    errors : (M, n, k) or (M, n) [m]
        Per-run errors of the k tracked coordinates (``axis_names``).
    sqrt_pcrlb, sqrt_crlb : (n, k) or (n,) [m]
    nees : (M, n)
    dof : int
        State dimension of the NEES.
    confidence : float
    axis_names : sequence of str
    title : str

    Returns
    -------
    (matplotlib.figure.Figure, dict)
        The figure and its statistics: ``rmse`` (from :func:`rmse_statistics`) and ``nees``
        (from :func:`nees_statistics`).
    """
    e = _as_runs(errors)
    k = e.shape[2]
    if len(axis_names) != k:
        raise TrackingError(f"axis_names must name the {k} error coordinates, got {list(axis_names)!r}")
    fig = Figure(figsize=(8.0, 3.0 * (k + 1)), layout="constrained")
    axes = fig.subplots(k + 1, 1, sharex=True)
    stats = {}
    for a in range(k):
        stats["rmse"] = plot_rmse(axes[a], t, e, sqrt_pcrlb, sqrt_crlb, axis=a, axis_name=axis_names[a],
                                  confidence=confidence)
        axes[a].set_title(f"{axis_names[a]}: RMSE vs √PCRLB vs √CRLB", fontsize=9)
        axes[a].set_xlabel("")
    stats["nees"] = plot_nees(axes[-1], t, nees, dof, confidence)
    axes[-1].set_title("NEES of the full state with its χ² interval", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig, stats


# ---------------------------------------------------------------------------------------------------------------
# Monte Carlo driver


@dataclass(frozen=True)
class MonteCarloTracks:
    """M tracked runs of one configuration, stacked (run-major, then time-major).

    Attributes
    ----------
    config : tracking.studies.tracked_run.StudyConfig
    seed : int
        Root seed; run i uses ``SeedSequence(seed).spawn(M)[i]``.
    t : (n,) [s]
    errors : (M, n, 2) [m]
        x̂11 − x11, ŷ11 − y11.
    sqrt_pcrlb, sqrt_crlb : (n, 2) [m]
        √(mean over runs of the per-run PCRLB / snapshot CRLB of x11, y11) (each run's bound is evaluated on its
        own truth).
    nees : (M, n)
    nis, nis_dof : (M, n)
    dof : int
        State dimension of the NEES.
    diverged : int
        Runs whose filter reported divergence.
    invalid_steps : (M,) int
    wall_time : float [s]
    """

    config: object
    seed: int
    t: np.ndarray
    errors: np.ndarray
    sqrt_pcrlb: np.ndarray
    sqrt_crlb: np.ndarray
    nees: np.ndarray
    nis: np.ndarray
    nis_dof: np.ndarray
    dof: int
    diverged: int
    invalid_steps: np.ndarray
    wall_time: float

    @property
    def runs(self) -> int:
        return int(self.errors.shape[0])


def matched_runs(config, runs: int, seed: int = 0) -> MonteCarloTracks:
    """Run :func:`tracking.studies.tracked_run.run_study` ``runs`` (M >= 2) times serially from the root ``seed`` (>= 0,
    child i of its SeedSequence for run i) and stack the results of ``config`` (a
    :class:`~tracking.studies.config.StudyConfig`)."""
    if isinstance(runs, bool) or int(runs) != runs or int(runs) < 2:
        raise TrackingError(f"runs must be an integer >= 2, got {runs!r}")
    if isinstance(seed, bool) or int(seed) != seed or int(seed) < 0:
        raise TrackingError(f"seed must be an integer >= 0, got {seed!r}")
    start = time.perf_counter()
    cache = VarianceCache()           # the runs' set-up and σ_w² memo, owned by this call
    results = [run_study(config, seed=child, cache=cache)
               for child in np.random.SeedSequence(int(seed)).spawn(int(runs))]
    r0 = results[0]

    def stack(name):
        return np.stack([getattr(r, name) for r in results])

    errors = np.stack([stack("error_x"), stack("error_y")], axis=-1)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)         # steps where every run is invalid stay NaN
        pc = np.sqrt(np.nanmean(np.stack([stack("sqrt_pcrlb_x"), stack("sqrt_pcrlb_y")], axis=-1) ** 2, axis=0))
        cr = np.sqrt(np.nanmean(np.stack([stack("sqrt_crlb_x"), stack("sqrt_crlb_y")], axis=-1) ** 2, axis=0))
    return MonteCarloTracks(
        config=config, seed=int(seed), t=r0.t, errors=errors, sqrt_pcrlb=pc, sqrt_crlb=cr, nees=stack("nees"),
        nis=stack("nis"), nis_dof=stack("nis_dof"), dof=int(r0.x_true.shape[1]),
        diverged=int(sum(bool(r.diverged) for r in results)),
        invalid_steps=np.array([r.n_invalid for r in results]), wall_time=time.perf_counter() - start)


TRACKING_RUNS = {False: 50, True: 6}
TRACKING_TRIALS = {False: 100, True: 20}


def method_tracking_figure(scenario: str, method: str, quick: bool = False, noise: str = "low", filter: str = "ekf",
                           seed: int = 0, confidence: float = 0.95):
    """RMSE vs √PCRLB vs √CRLB and NEES of one method over M matched Monte Carlo runs.

    Matched truth (the filter's own process model around the scenario's path, the manoeuvre a known input;
    :mod:`tracking.studies.tracked_run`), so a consistent, efficient filter should sit inside both bands.

    Raises
    ------
    tracking.views.figures.rendering.FigureUnavailableError
        If the tracking study or the method's procedure cannot be imported here.
    """
    try:
        config = StudyConfig(scenario=scenario, method=method, noise=noise, filter=filter, truth="matched",
                             trials=TRACKING_TRIALS[bool(quick)])
        mc = matched_runs(config, TRACKING_RUNS[bool(quick)], seed)
    except (ImportError, AttributeError) as exc:
        raise FigureUnavailableError(f"tracking study for {method} in {scenario} not available "
                                f"({type(exc).__name__}: {exc})") from None
    label = "+".join(spec.label for spec in method_specs(method))
    fig, stats = tracking_figure(mc.t, mc.errors, mc.sqrt_pcrlb, mc.sqrt_crlb, mc.nees, mc.dof, confidence,
                                 title=f"{label} in '{scenario}': {filter.upper()}, {noise} noise, {mc.runs} matched "
                                       "Monte Carlo runs")
    r, ne = stats["rmse"], stats["nees"]
    with np.errstate(invalid="ignore", divide="ignore"):
        gain = np.nanmean(mc.sqrt_crlb / mc.sqrt_pcrlb, axis=0)
    caption = (
        "Not in the seeds (issue 6, tracking figures): RMSE of the tracked TX1 position over M matched Monte Carlo "
        "runs against the posterior CRLB (√PCRLB) and the snapshot CRLB of each step's measurement (√CRLB, "
        "000 eq. 15), and the average NEES of the 6-state filter with its χ² interval. "
        f"Set-up: scenario '{scenario}', method {label}, {filter.upper()}, {noise} noise (000 Table I), truth drawn "
        "from the filter's process model around the scenario path (manoeuvre as known input), measurements from the "
        f"method's procedure with R = the K = {config.trials} sampled σ_w² at each run's truth, M = {mc.runs} runs "
        f"(seeds SeedSequence({seed}).spawn(M)), {mc.t.size} steps at 200 Hz. "
        f"Computed: √(mean e²/PCRLB) = {fmt(r['ratio'][0])} (x11), {fmt(r['ratio'][1])} (y11), range of an "
        f"efficient estimator [{fmt(r['ratio_lo'])}, {fmt(r['ratio_hi'])}] ({100 * confidence:g} %, per step; the time "
        "average is less dispersed); the filter beats the snapshot "
        f"bound by √CRLB/√PCRLB = {fmt(gain[0])} (x11), {fmt(gain[1])} (y11) on average; mean ANEES {fmt(ne['mean'])} "
        f"(n_x = {mc.dof}), inside its per-step interval at {100 * ne['inside']:.0f} % of the steps (≈ "
        f"{100 * confidence:g} % expected for a consistent filter; neighbouring steps are correlated); "
        f"{mc.diverged} diverged runs; invalid (predict-only) steps per run: {int(mc.invalid_steps.min())}-"
        f"{int(mc.invalid_steps.max())}. Differences from the seed: none to compare (000 gives snapshot bounds only).")
    attach_caption(fig, caption)
    data = {"t": mc.t, "errors": mc.errors, "sqrt_pcrlb": mc.sqrt_pcrlb, "sqrt_crlb": mc.sqrt_crlb, "nees": mc.nees,
            "rmse": r["rmse"], "anees": ne["anees"], "nees_lo": ne["lo"], "nees_hi": ne["hi"]}
    return FigureResult(f"tracking-{scenario}-{method}", fig, "none (tracking figure, not in the seeds)", caption,
                        data)
