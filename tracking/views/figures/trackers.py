"""A figure not in the seeds: the trackers side by side on one scenario (``trackers-lane-change``).

:func:`tracker_comparison_figure` runs every registered filter (``tracking.filters.registry.filter_names()``, so a
filter registered later appears without an edit here) on the same M runs of one scenario and method, and draws,
per tracker and per coordinate of TX1, the error of every run, the filter's ±σ (RMS over the runs) and ±√PCRLB
over time; below, the mode probabilities of every filter that has modes (``RunResult.mode_probability``: the IMM),
averaged over the runs. The lane change of 000 Section IV (Fig. 6, Scenario 3) with AoA2 is the default: the
target's evasive manoeuvre is where one process model and a bank of them differ.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
from matplotlib.figure import Figure

from tracking.errors import TrackingError
from tracking.filters.imm import mode_labels
from tracking.filters.registry import filter_names, get_filter
from tracking.methods.registry import method_specs
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache
from tracking.views.figures.rendering import CM, FigureResult, attach_caption, fmt

RUNS = {False: 30, True: 3}
TRIALS = {False: 100, True: 20}
AXES = ("x11", "y11")
SWITCHES_SHOWN = 6
"""Changes of the most probable mode named in the caption (the rest counted)."""
COLORS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown", "tab:pink", "tab:olive")


def _rms(a: np.ndarray) -> np.ndarray:
    """Root mean square over the runs (axis 0), NaN where no run has a value."""
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.sqrt(np.nanmean(a**2, axis=0))


def tracker_runs(config, filters, runs: int, seed: int) -> dict:
    """For each filter name, ``{"error", "sigma", "sqrt_pcrlb"}`` (M, n, 2) [m], ``"mode_probability"`` (M, n, r)
    or None, ``"mode_names"``, ``"diverged"`` (int), ``"t"`` (n,) of M runs of ``config`` with that filter; run i
    of every filter uses child i of ``SeedSequence(seed).spawn(M)`` (the same truth and measurements)."""
    out = {}
    children = np.random.SeedSequence(int(seed)).spawn(int(runs))
    cache = VarianceCache()          # run i's σ_w² drawn once for every filter (the same truth)
    for name in filters:
        cfg = replace(config, filter=name)
        results = [run_study(cfg, seed=child, cache=cache) for child in children]
        mp = [r.mode_probability for r in results]
        has_modes = all(m is not None for m in mp)
        out[name] = {
            "t": results[0].t,
            "error": np.stack([r.error for r in results]), "sigma": np.stack([r.sigma for r in results]),
            "sqrt_pcrlb": np.stack([r.sqrt_pcrlb for r in results]),
            "mode_probability": np.stack(mp) if has_modes else None,
            "mode_names": mode_labels(cfg.filter_config(), mp[0].shape[1]) if has_modes else (),
            "diverged": int(sum(bool(r.diverged) for r in results)),
        }
    return out


def _tracker_panel(ax, t, tr, axis: int, color: str) -> None:
    e = CM * tr["error"][:, :, axis]
    sigma = CM * _rms(tr["sigma"][:, :, axis])
    bound = CM * _rms(tr["sqrt_pcrlb"][:, :, axis])
    for k, run in enumerate(e):
        ax.plot(t, run, color=color, lw=0.4, alpha=0.3, label="error of each run" if k == 0 else None)
    # σ drawn over the runs' errors, whose spread it should match
    ax.plot(t, sigma, color=color, lw=1.6, label="±σ (filter, RMS over runs)")
    ax.plot(t, -sigma, color=color, lw=1.6)
    ax.plot(t, CM * _rms(tr["error"][:, :, axis]), color="k", lw=1.2, label="RMSE")
    ax.plot(t, bound, color="k", lw=1.0, ls="--", label="±√PCRLB")
    ax.plot(t, -bound, color="k", lw=1.0, ls="--")
    ax.grid(True, alpha=0.3)


def _summary(tr) -> dict:
    """Time-and-run averages of one tracker: RMSE (2,) [m], RMSE/√PCRLB (2,), mean e²/σ² (2,)."""
    e, s, p = tr["error"], tr["sigma"], tr["sqrt_pcrlb"]
    with np.errstate(invalid="ignore", divide="ignore"):
        return {"rmse": np.sqrt(np.nanmean(e**2, axis=(0, 1))),
                "ratio": np.sqrt(np.nanmean(e**2 / p**2, axis=(0, 1))),
                "nees_axis": np.nanmean(e**2 / s**2, axis=(0, 1))}


def tracker_comparison_figure(scenario: str = "lane-change", method: str = "aoa2", filters=None,
                              truth: str = "scenario", quick: bool = False, seed: int = 0,
                              runs: int | None = None) -> FigureResult:
    """Every tracker on the same M runs of ``scenario`` / ``method`` (module docstring).

    Parameters
    ----------
    scenario, method : str
    filters : sequence of str, optional
        Registered filter names (default: all, :func:`tracking.filters.registry.filter_names`).
    truth : str
        ``"scenario"`` (the scenario's own manoeuvre, default) or ``"matched"``.
    quick : bool
        M = 3 runs, K = 20 trials instead of 30 and 100.
    seed : int
        Root seed; run i is child i of ``SeedSequence(seed).spawn(M)``.
    runs : int, optional
        M instead of the default of ``quick``.
    """
    filters = filter_names() if filters is None else tuple(filters)
    if not filters:
        raise TrackingError("filters must name at least one registered filter, got none")
    for name in filters:
        get_filter(name)
    M = RUNS[bool(quick)] if runs is None else runs
    if isinstance(M, bool) or int(M) != M or int(M) < 1:
        raise TrackingError(f"runs must be an integer >= 1, got {runs!r}")
    config = StudyConfig(scenario=scenario, method=method, truth=truth, trials=TRIALS[bool(quick)])
    tracks = tracker_runs(config, filters, int(M), seed)
    moded = [n for n in filters if tracks[n]["mode_probability"] is not None]
    t = tracks[filters[0]]["t"]
    fig = Figure(figsize=(10.0, 2.2 * len(filters) + 2.0 * len(moded) + 0.6), layout="constrained")
    grid = fig.add_gridspec(len(filters) + len(moded), 2)
    first = None
    for i, name in enumerate(filters):
        for a, axis_name in enumerate(AXES):
            ax = fig.add_subplot(grid[i, a], sharex=first)
            first = first or ax
            _tracker_panel(ax, t, tracks[name], a, COLORS[i % len(COLORS)])
            ax.set_title(f"{name.upper()}: {axis_name}", fontsize=9)
            ax.set_ylabel("[cm]")
            if i == 0 and a == 0:
                ax.legend(fontsize=6, loc="upper right", ncol=2)
    for j, name in enumerate(moded):
        ax = fig.add_subplot(grid[len(filters) + j, :], sharex=first)
        mu = np.nanmean(tracks[name]["mode_probability"], axis=0)
        for k, mode in enumerate(tracks[name]["mode_names"]):
            ax.plot(t, mu[:, k], lw=1.4, label=mode)
        ax.set_ylim(0, 1)
        ax.set_ylabel("mode probability")
        ax.set_title(f"{name.upper()}: mode probabilities, mean over {M} runs", fontsize=9)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="center right")
    fig.axes[-1].set_xlabel("time [s]")
    label = "+".join(spec.label for spec in method_specs(method))
    fig.suptitle(f"{label} in '{scenario}': trackers on the same {M} runs ({truth} truth, low noise)", fontsize=10)
    stats = {name: _summary(tracks[name]) for name in filters}
    parts = []
    for name in filters:
        s = stats[name]
        parts.append(f"{name.upper()} RMSE {fmt(CM * s['rmse'][0])} / {fmt(CM * s['rmse'][1])} cm, RMSE/√PCRLB "
                     f"{fmt(s['ratio'][0])} / {fmt(s['ratio'][1])}, mean e²/σ² {fmt(s['nees_axis'][0])} / "
                     f"{fmt(s['nees_axis'][1])}, {tracks[name]['diverged']} diverged")
    modes = []
    for name in moded:
        mu = np.nanmean(tracks[name]["mode_probability"], axis=0)
        names = tracks[name]["mode_names"]
        top = np.argmax(np.nan_to_num(mu, nan=-1.0), axis=1)
        starts = np.flatnonzero(np.r_[True, top[1:] != top[:-1]])
        modes.append(f"{name.upper()} spends on average " + ", ".join(
            f"{fmt(m, 2)} in {n}" for n, m in zip(names, np.nanmean(mu, axis=0), strict=True))
            + "; its most probable mode (mean over the runs) is " + ", then ".join(
                f"{names[top[i]]} from t = {t[i]:.3f} s" for i in starts[:SWITCHES_SHOWN])
            + (f" ({starts.size - 1} changes in all)" if starts.size > SWITCHES_SHOWN else ""))
    caption = (
        "Not in the seeds: the trackers on the same runs. "
        f"Set-up: scenario '{scenario}' (000 Section IV; the lane change is 000 Fig. 6, Scenario 3: the target "
        "brakes at 6 m/s² and steers right, its relative heading falls to −9° at 0.8 s and recovers), method "
        f"{label}, {truth} truth, low noise (000 Table I), K = {TRIALS[bool(quick)]} trials, M = {M} runs "
        f"(SeedSequence({seed}).spawn(M); run i has the same truth and measurements for every tracker), "
        f"{t.size} steps at 200 Hz. Per tracker and coordinate of TX1: the error of every run, the filter's ±σ (RMS "
        "over the runs) and ±√PCRLB (on the truth, with the filter's process model and each step's information "
        "from 000 eq. (17)). "
        "Time-and-run averages, x11 / y11: " + "; ".join(parts) + " (mean e²/σ² is 1 for a filter whose σ is right,"
        " below 1 where it is conservative). " + ("; ".join(modes) + ". " if modes else "")
        + "Differences from the seed: none to compare (000 gives snapshot bounds only).")
    attach_caption(fig, caption)
    data = {"t": t}
    for name in filters:
        for key in ("error", "sigma", "sqrt_pcrlb"):
            data[f"{key}_{name}"] = tracks[name][key]
        if tracks[name]["mode_probability"] is not None:
            data[f"mode_probability_{name}"] = tracks[name]["mode_probability"]
    return FigureResult(f"trackers-{scenario}", fig, "none (tracking figure, not in the seeds)", caption, data,
                        notes=tuple(f"{name}: {tracks[name]['diverged']} of {M} runs diverged" for name in filters
                                    if tracks[name]["diverged"]))
