"""Matplotlib figures of the vehicle studies: 000 Figs. 4-6 (relative trajectory + √CRLB of x11, y11).

:func:`bounds_figure` draws any set of :class:`tracking.studies.bounds.BoundSweep` (used by ``vlp-track bounds
--png``); :func:`scenario_bounds_figure` computes every applicable method of a scenario in both noise conditions
(000 Section IV: PDoA only in ``platoon``, AoA1 not in ``lane-change``) and returns the figure with a caption that
compares our numbers with the paper's conclusions. "cm-level" is read as a 2-D bound √(CRLB_x11 + CRLB_y11) below
10 cm. Where a method's FIM is singular (AoA1 in ``platoon``), the curve of each estimable parameter is its
pseudo-inverse bound (Stoica & Marzetta 2001) and a parameter bounded at no step is labelled "not estimable".

Figures are built on :class:`matplotlib.figure.Figure` directly (no pyplot state), so they can be made from any
thread or process.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

import scenarios
from measurement.bounds import fisher_information
from measurement.procedures.qrx_designs import DEFAULT_QRX, QRX_LABELS
from scenarios.plotting import plot_relative_trajectory
from tracking.methods.registry import get_method, method_names
from tracking.studies.bounds import applicability, bound_sweep, observation_model
from tracking.views.figures.rendering import FigureResult, attach_caption

SEED_FIGURE = {"platoon": "000 Fig. 4", "join": "000 Fig. 5", "lane-change": "000 Fig. 6"}

CM_LEVEL = 0.10
"""2-D √CRLB [m] below which a bound counts as "cm-level" in the captions."""

SEED_CLAIMS = {
    "platoon": "000 Sec. IV-A: PDoA cannot reach cm-level under any realistic condition; RToF and AoA2 give cm-level "
               "2-D accuracy in low noise up to ≈ 12 m and > 10 cm in high noise; AoA1 is cm-level laterally but "
               "not longitudinally and resilient to high noise; RToF is cm-level longitudinally but not laterally "
               "in high noise.",
    "join": "000 Sec. IV-B: RToF, AoA2 and AoA1 all ≤ 30 cm (2-D) in low noise; AoA1 sustains this in high noise, "
            "RToF and AoA2 stay in [30, 100] cm.",
    "lane-change": "000 Sec. IV-C: RToF and AoA2 cm-level for the majority of the trajectory in both conditions, "
                   "AoA2 generally better than RToF; the accuracy degrades until about 0.2 s where the target's beam "
                   "points away from the ego receivers.",
}


def bounds_figure(scenario, sweeps_by_noise: dict, caption: str | None = None):
    """000 Figs. 4-6: trajectory panel, then √CRLB of x11 (middle) and y11 (bottom) per noise condition.

    Parameters
    ----------
    scenario : VehicleScenario
    sweeps_by_noise : dict
        ``{"low": [BoundSweep, ...], "high": [...]}``; one line per method.
    caption : str, optional
        Text under the figure (which seed figure it reproduces and where numbers differ).

    Returns
    -------
    matplotlib.figure.Figure
    """
    noises = [n for n in ("low", "high") if n in sweeps_by_noise]
    fig = Figure(figsize=(5.2 * max(len(noises), 1), 9.5), layout="constrained")
    grid = fig.add_gridspec(3, max(len(noises), 1), height_ratios=[1.3, 1, 1])
    plot_relative_trajectory(scenario, ax=fig.add_subplot(grid[0, :]))
    for c, noise in enumerate(noises):
        for r, (axis, label) in enumerate((("x11", "lateral"), ("y11", "longitudinal")), start=1):
            ax = fig.add_subplot(grid[r, c])
            for sweep in sweeps_by_noise[noise]:
                style = get_method(sweep.method).style
                values = sweep.sqrt_crlb[:, 0 if axis == "x11" else 1]
                singular = sweep.reason == "singular Fisher information"
                if np.any(np.isfinite(values)):
                    name = style["label"] + (" (F⁺ where singular)" if np.any(singular & np.isfinite(values))
                                             else "")
                elif np.any(singular):
                    name = f"{style['label']} (not estimable)"
                else:
                    name = f"{style['label']} (no valid step)"
                ax.semilogy(sweep.t, values, color=style["color"], label=name, lw=1.2)
            ax.axhline(0.01, color="0.5", ls=":", lw=1)
            ax.axhline(0.10, color="0.5", ls="--", lw=0.8)
            ax.set_xlim(float(scenario.t[0]), float(scenario.t[-1]))      # same time axis in every panel
            ax.set_title(f"{noise} noise: √CRLB of {axis} ({label})", fontsize=9)
            ax.set_xlabel("time [s]")
            ax.set_ylabel("√CRLB [m]")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7, loc="best")
    title = f"{scenario.name}: bounds from sampled σ_w² (reproduces {SEED_FIGURE.get(scenario.name, '000')})"
    fig.suptitle(title, fontsize=10)
    if caption:
        attach_caption(fig, caption)
    return fig


def _two_d(sweep) -> np.ndarray:
    return np.hypot(sweep.sqrt_crlb_x11, sweep.sqrt_crlb_y11)


def _cm(x) -> str:
    return f"{100 * x:.3g}" if np.isfinite(x) else "n/a"


def sweep_statistics(sweep) -> dict:
    """Summary numbers of one sweep for the captions [m]: medians, 2-D range, validity."""
    v = sweep.valid
    two = _two_d(sweep)
    out = {"valid": int(v.sum()), "steps": int(v.size)}
    if v.any():
        out.update(median_x=float(np.nanmedian(sweep.sqrt_crlb_x11)), median_y=float(np.nanmedian(sweep.sqrt_crlb_y11)),
                   min_2d=float(np.nanmin(two)), median_2d=float(np.nanmedian(two)), max_2d=float(np.nanmax(two)))
    for key, values in (("x", sweep.sqrt_crlb_x11), ("y", sweep.sqrt_crlb_y11)):
        fin = values[np.isfinite(values) & ~v]          # bounded at singular steps only (estimable, F⁺)
        out[f"estimable_{key}"] = int(fin.size)
        if fin.size:
            out[f"estimable_median_{key}"] = float(np.median(fin))
            out[f"estimable_min_{key}"] = float(np.min(fin))
    reasons, counts = np.unique(sweep.reason[~v], return_counts=True)
    out["invalid"] = {str(r): int(c) for r, c in zip(reasons, counts)}
    return out


def _stat_text(sweep) -> str:
    s = sweep_statistics(sweep)
    name = get_method(sweep.method).label
    if s["valid"] == 0:
        why = "; ".join(f"{c} × {r}" for r, c in s["invalid"].items())
        return f"{name} {sweep.noise}: no valid step ({why}){_estimable_text(s)}"
    text = (f"{name} {sweep.noise}: median √CRLB x11 {_cm(s['median_x'])} cm, y11 {_cm(s['median_y'])} cm, 2-D "
            f"{_cm(s['min_2d'])}-{_cm(s['max_2d'])} cm, valid {s['valid']}/{s['steps']}")
    if s["invalid"]:
        reason, count = max(s["invalid"].items(), key=lambda rc: rc[1])
        short = reason if len(reason) <= 90 else reason[:87] + "..."
        text += f" (most invalid steps: {count} × {short})"
    return text


def _estimable_text(s: dict) -> str:
    parts = [f"{axis} bounded at {s[f'estimable_{k}']} singular steps (median {_cm(s[f'estimable_median_{k}'])} cm, "
             f"min {_cm(s[f'estimable_min_{k}'])} cm)" if s[f"estimable_{k}"] else f"{axis} not estimable"
             for k, axis in (("x", "x11"), ("y", "y11"))]
    if not s["estimable_x"] and not s["estimable_y"] and "singular Fisher information" not in s["invalid"]:
        return ""
    return "; pseudo-inverse bound where the FIM is singular: " + ", ".join(parts)


def _max_gap_below(sweep, level: float) -> float:
    two = _two_d(sweep)
    gap = sweep.P[:, 1]
    ok = sweep.valid & (two < level)
    return float(gap[ok].max()) if ok.any() else float("nan")


def _at_gap(sweep, gap_m: float) -> float:
    k = int(np.argmin(np.abs(sweep.P[:, 1] - gap_m)))
    return float(_two_d(sweep)[k])


def _resilience_text(by: dict) -> str:
    if ("aoa1", "low") not in by or ("aoa1", "high") not in by:
        return ""
    lo, hi = by["aoa1", "low"].sqrt_crlb_x11, by["aoa1", "high"].sqrt_crlb_x11
    both = np.isfinite(lo) & np.isfinite(hi)
    if not both.any():
        return ""
    return (f"; high noise raises AoA1's x11 bound by a median factor {float(np.median(hi[both] / lo[both])):.3g} "
            "over low noise (the paper calls AoA1 resilient to high noise)")


def _finite_at_gap(sweep, values, gap_m: float) -> float:
    """``values`` at the bounded step whose gap y11 is closest to ``gap_m`` (NaN if none is bounded)."""
    ok = np.isfinite(values)
    if not ok.any():
        return float("nan")
    k = np.flatnonzero(ok)[int(np.argmin(np.abs(sweep.P[ok, 1] - gap_m)))]
    return float(values[k])


def _fraction(mask, valid) -> float:
    return float(np.count_nonzero(mask & valid) / max(np.count_nonzero(valid), 1))


def singular_direction(sweep, L: float = 1.6, D: float = 1.6):
    """At the first step whose Fisher information was singular: (step, P there, unit null vector of the FIM).

    None if no step was singular or its variances are not finite.
    """
    idx = np.flatnonzero(sweep.reason == "singular Fisher information")
    for k in idx:
        var = sweep.variances[k]
        if np.all(np.isfinite(var)) and np.all(var > 0):
            model = observation_model(sweep.method, L, D)
            F = fisher_information(model.jacobian(sweep.P[k]), var)
            w, V = np.linalg.eigh(F)
            vec = V[:, 0] * np.sign(V[np.argmax(np.abs(V[:, 0])), 0])
            return int(k), sweep.P[k], vec
    return None


def _null_text(sweep) -> str:
    found = singular_direction(sweep)
    if found is None:
        return ""
    k, P, vec = found
    names = sweep.parameter_names
    comps = ", ".join(f"{v:+.2f} {n}" for v, n in zip(vec, names) if abs(v) > 0.05)
    return (f" (its FIM is singular with null direction ({comps}) at e.g. step {k}, P = "
            f"({', '.join(f'{p:.2f}' for p in P)}) m: TX1 straight ahead of RX1 and moving radially, so a common "
            "radial shift of TX1 at t and t + Δt changes no observation)")


def compare_with_seed(scenario_name: str, sweeps_by_noise: dict) -> str:
    """Our numbers against the conclusions of 000 Section IV for ``scenario_name`` (one sentence per claim)."""
    by = {(s.method, s.noise): s for noise in sweeps_by_noise for s in sweeps_by_noise[noise]}
    parts = []
    if scenario_name == "platoon":
        if ("pdoa", "low") in by:
            smallest = sweep_statistics(by["pdoa", "low"]).get("min_2d", np.nan)
            parts.append(f"PDoA's smallest 2-D bound is {_cm(smallest)}"
                         f" cm (low noise, at the 5 m gap) and {_cm(_at_gap(by['pdoa', 'low'], 12.0))} cm at 12 m")
        for m in ("rtof", "aoa2"):
            if (m, "low") in by:
                g = _max_gap_below(by[m, "low"], CM_LEVEL)
                parts.append(f"{get_method(m).label} low noise: 2-D < 10 cm up to a gap of {g:.1f} m (paper "
                             f"≈ 12 m; {_cm(_at_gap(by[m, 'low'], 12.0))} cm at 12 m)")
            if (m, "high") in by:
                parts.append(f"{get_method(m).label} high noise: {_cm(_at_gap(by[m, 'high'], 5.0))} cm at 5 m, "
                             f"{_cm(_at_gap(by[m, 'high'], 12.0))} cm at 12 m")
        if ("rtof", "high") in by:
            s = sweep_statistics(by["rtof", "high"])
            parts.append(f"RToF high noise: median y11 {_cm(s.get('median_y', np.nan))} cm vs x11 "
                         f"{_cm(s.get('median_x', np.nan))} cm (paper: cm-level longitudinally only)")
        empty = [noise for noise in ("low", "high") if ("aoa1", noise) in by and by["aoa1", noise].valid.sum() == 0]
        if empty:
            lateral = []
            for noise in empty:
                sw = by["aoa1", noise]
                x = sw.sqrt_crlb_x11
                if np.any(np.isfinite(x)):
                    lateral.append(f"{_cm(_finite_at_gap(sw, x, 6.0))} cm near a 6 m gap and median "
                                   f"{_cm(float(np.nanmedian(x)))} cm in {noise} noise")
            parts.append(f"AoA1's FIM is singular at every step where its procedure is valid "
                         f"({' and '.join(empty)} noise){_null_text(by['aoa1', empty[0]])}; y11 is not estimable, "
                         "x11 is orthogonal to the null direction and its pseudo-inverse bound (Stoica & Marzetta "
                         "2001) is " + ("; ".join(lateral) if lateral else "not finite either")
                         + ": cm-level laterally at close range, degrading with the gap, and no longitudinal bound, "
                         "as the paper's 'cm-level laterally, not longitudinally' reads"
                         + _resilience_text(by))
    elif scenario_name == "join":
        for m in ("rtof", "aoa2", "aoa1"):
            for noise in ("low", "high"):
                if (m, noise) in by:
                    sw = by[m, noise]
                    two = _two_d(sw)
                    f30 = _fraction(two <= 0.30, sw.valid)
                    band = _fraction((two > 0.30) & (two <= 1.0), sw.valid)
                    parts.append(f"{get_method(m).label} {noise}: {100 * f30:.0f} % of valid steps ≤ 30 cm, "
                                 f"{100 * band:.0f} % in (30, 100] cm")
    elif scenario_name == "lane-change":
        for noise in ("low", "high"):
            if ("rtof", noise) in by and ("aoa2", noise) in by:
                r, a = by["rtof", noise], by["aoa2", noise]
                both = r.valid & a.valid
                better = _fraction(_two_d(a) < _two_d(r), both)
                parts.append(f"{noise} noise: AoA2 below RToF at {100 * better:.0f} % of the steps; < 10 cm at "
                             f"{100 * _fraction(_two_d(r) < CM_LEVEL, r.valid):.0f} % (RToF) and "
                             f"{100 * _fraction(_two_d(a) < CM_LEVEL, a.valid):.0f} % (AoA2) of the steps")
        if ("aoa2", "low") in by:
            a = by["aoa2", "low"]
            two = _two_d(a)
            k = int(np.nanargmax(np.where(a.valid, two, np.nan)))
            parts.append(f"AoA2's worst 2-D bound (low noise) is at t = {a.t[k]:.2f} s")
    return "; ".join(parts) + "."


def scenario_bounds_figure(scenario_name: str, trials: int = 100, seed: int = 0):
    """000 Fig. 4, 5 or 6 for ``scenario_name``: every applicable method, low and high noise, K = ``trials``.

    A method whose measurement procedure cannot be imported is skipped with a note (the figure is still made).

    Returns
    -------
    tracking.views.figures.rendering.FigureResult
    """
    scenario = scenarios.get(scenario_name)
    methods = [m for m in method_names("vehicle") if not applicability(m, scenario_name)]
    notes, sweeps = [], {"low": [], "high": []}
    used = []
    for method in methods:
        try:
            for noise in ("low", "high"):
                sweeps[noise].append(bound_sweep(scenario, method, noise, trials=trials, seed=seed))
            used.append(method)
        except (ImportError, AttributeError) as exc:
            sweeps["low"] = [s for s in sweeps["low"] if s.method != method]
            notes.append(f"{scenario_name}: method {method} skipped, its measurement procedure is not available "
                         f"({type(exc).__name__}: {exc})")
    excluded = [f"{get_method(m).label} ({applicability(m, scenario_name)})" for m in method_names("vehicle")
                if applicability(m, scenario_name)]
    stats = "; ".join(_stat_text(s) for noise in ("low", "high") for s in sweeps[noise])
    caption = (
        f"Reproduces {SEED_FIGURE[scenario_name]}: relative trajectory of the target (top) and the per-step √CRLB of "
        "x11 (lateral) and y11 (longitudinal) of every applicable method, from variances σ_w² sampled with K = "
        f"{trials} runs of each method's measurement procedure (fast path) per 5 ms step, 000 eq. (15)/(17). Set-up: "
        f"000 Table I, scenario '{scenario_name}' ({scenario.t.size} steps at {scenario.rate_hz:g} Hz, gap "
        f"{scenario.tx[:, 0, 1].min():.1f}-{scenario.tx[:, 0, 1].max():.1f} m), methods "
        f"{', '.join(get_method(m).label for m in used) or 'none'}"
        + (f"; excluded as in the paper: {'; '.join(excluded)}" if excluded else "")
        + f"; AoA angles from {QRX_LABELS[DEFAULT_QRX]}, the default (000 Sec. IV: \"QRXs in [9] are used\")"
        + f". Dotted / dashed lines: 1 cm and 10 cm. Computed: {stats}. "
        f"Seed: {SEED_CLAIMS[scenario_name]} Ours: {compare_with_seed(scenario_name, sweeps)}"
        + (f" Skipped: {'; '.join(notes)}." if notes else ""))
    fig = bounds_figure(scenario, sweeps, caption)
    data = {f"{s.method}_{s.noise}_sqrt_crlb": s.sqrt_crlb for noise in sweeps for s in sweeps[noise]}
    data["t"] = scenario.t
    return FigureResult(f"{SEED_FIGURE[scenario_name].split()[0]}-fig{SEED_FIGURE[scenario_name].split()[-1]}-"
                        f"{scenario_name}", fig, SEED_FIGURE[scenario_name], caption, data, tuple(notes))
