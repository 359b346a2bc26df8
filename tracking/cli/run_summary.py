"""What ``vlp-track run`` prints and writes: the summary table, the ``--json`` document and the consistency figures
of one run (time-averaged NEES / NIS against their χ² intervals, the fraction of steps inside the per-step ones)."""

from __future__ import annotations

import numpy as np

from scenarios.registry import ROBOT_SCENARIOS
from tracking.errors import TrackingError
from tracking.filters.imm import mode_labels
from tracking.metrics.consistency import per_step_interval, time_averaged
from tracking.metrics.whiteness import whiteness_test
from tracking.studies.axes import tracked_point

CONFIDENCE = 0.95
"""Two-sided confidence of the NEES / NIS intervals in the summary and the recording."""

JSON_KEYS = ("scenario", "method", "noise", "filter", "seed", "n_steps", "rate_hz", "rmse_x", "rmse_y",
             "mean_sigma_x", "mean_sigma_y", "mean_sqrt_crlb_x", "mean_sqrt_crlb_y", "nees_mean", "nis_mean",
             "invalid_steps", "rrd")
"""Keys every ``--json`` document has ."""



def consistency(result, confidence: float = CONFIDENCE) -> dict:
    """Time-averaged NEES / NIS with their χ² intervals, and the fraction of steps inside the per-step ones.

    The NIS interval χ²(Σ n_z)/n is exact for a consistent filter (white innovations); the NEES one, χ²(n n_x)/n,
    is too narrow because estimation errors are correlated in time (:mod:`tracking.metrics.consistency`): read it
    together with the per-step fraction, which should be near ``confidence``.
    """


    nx = int(np.asarray(result.x_est).shape[1])
    out = {"confidence": confidence, "whiteness": None}
    if getattr(result, "whitened", None) is not None and np.isfinite(result.whitened).any():
        # truth-free, as the NIS: normalised autocorrelation of the whitened innovations (Bar-Shalom §5.4.2)
        out["whiteness"] = whiteness_test(result.whitened, confidence=confidence)
    for name, values, dofs in (("nees", result.nees, np.full(np.shape(result.nees), nx)),
                               ("nis", result.nis, np.asarray(result.nis_dof))):
        v = np.asarray(values, dtype=float)
        d = np.asarray(dofs)
        try:
            ta = time_averaged(v, d, confidence)
        except TrackingError:
            out[name] = {"mean": float("nan"), "interval": [float("nan")] * 2, "steps": 0,
                         "fraction_inside": float("nan")}
            continue
        have = np.isfinite(v) & (d > 0)
        lo, hi = per_step_interval(d[have], np.ones(int(np.count_nonzero(have)), dtype=int), confidence)
        inside = float(np.mean((v[have] >= lo) & (v[have] <= hi)))
        out[name] = {"mean": ta.mean, "interval": ta.interval.as_list(), "steps": ta.steps,
                     "fraction_inside": inside, "dof": float(np.mean(d[have]))}
    return out


def _cm(x) -> str:
    return f"{100 * x:9.3f}" if np.isfinite(x) else f"{'n/a':>9}"


def summary_table(result, cons: dict, run_wall: float, rec_info=None, clock: dict | None = None) -> str:
    """The table printed by ``vlp-track run``."""
    s = summary_values(result)
    c = result.config
    pct = f"{100 * cons['confidence']:g} %"
    robot = c.scenario in ROBOT_SCENARIOS
    point = tracked_point(c)
    axes = ["x", "y"] + (["z"] if "rmse_z" in s else [])
    setting = f" noise={c.noise}" if robot else f" noise={c.noise} trials={c.trials}"
    lines = [f"vlp-track run: scenario={c.scenario} method={c.method}{setting} filter={c.filter} "
             f"truth={c.truth} seed={c.seed}",
             f"{s['n_steps']} steps at {s['rate_hz']:g} Hz ({result.duration:.3f} s); tracked point {point}",
             "",
             f"{'axis':<6}{'RMSE':>9}  {'mean σ':>9}  {'mean √CRLB':>10}  {'mean √PCRLB':>11}   [cm]"]
    for ax in axes:
        lines.append(f"{ax:<6}{_cm(s[f'rmse_{ax}'])}  {_cm(s[f'mean_sigma_{ax}'])}  "
                     f"{_cm(s[f'mean_sqrt_crlb_{ax}']):>10}  {_cm(s[f'mean_sqrt_pcrlb_{ax}']):>11}")
    lines.append("")
    lines.append(f"{'':<14}{'mean':>8}   {pct + ' interval, time average':<30} "
                 f"steps inside the per-step {pct} interval")
    for name, label in (("nees", "NEES"), ("nis", "NIS")):
        d = cons[name]
        if not d["steps"]:
            lines.append(f"{label:<14}{'n/a':>8}   (no step with a finite value)")
            continue
        lo, hi = d["interval"]
        mark = " *" if name == "nees" else ""
        head = f"{label} (dof {d['dof']:.3g})"
        lines.append(f"{head:<14}{d['mean']:8.3f}   {f'[{lo:.3f}, {hi:.3f}]{mark}':<30} "
                     f"{100 * d['fraction_inside']:.1f} % of {d['steps']}")
    lines.append("* too narrow for one run (estimation errors are correlated in time): read the per-step column")
    w = cons.get("whiteness")
    if w is not None:
        rho = ", ".join("n/a" if not np.isfinite(r) else f"{r:+.3f}" for r in w.rho)
        bound = ", ".join("n/a" if not np.isfinite(b) else f"{b:.3f}" for b in w.family_half_width)
        lines.append(f"{'whiteness':<14}rho(lag {', '.join(str(v) for v in w.lags)}) = {rho}; |rho| <= {bound} "
                     f"({pct} over the lags): {'white' if w.white else 'NOT white'}")
    lines.append("")
    diverged = (f"yes, at step {s['divergence_step']} ({s['divergence_reason']})" if s["diverged"] else "no")
    lines.append(f"steps       invalid {s['invalid_steps']}, predict-only (dropped) {s['predict_only_steps']}, "
                 f"gated {s['gated_steps']}, P not positive definite {s['not_pd_steps']}; diverged: {diverged}")
    lines.append(f"            updated {s.get('updated_steps', 0)} (partial {s.get('partial_steps', 0)}), "
                 f"re-initialised {s.get('reinitialised', 0)}; injected dropouts {s.get('injected_dropouts', 0)}, "
                 f"outliers {s.get('injected_outliers', 0)} (observations)")
    if s.get("cholesky_fallbacks") or s.get("eigen_clips"):
        lines.append(f"UKF         {s['cholesky_fallbacks']} Cholesky fallbacks, {s['eigen_clips']} eigenvalue clips")
    lines.append(f"wall time   run {result.wall_time:.3f} s (measurement {result.measurement_wall_time:.3f} s, "
                 f"filter {result.filter_wall_time:.3f} s): {result.real_time_factor:.1f}x real time")
    if rec_info is not None:
        total = result.wall_time + rec_info.wall_time
        beside = " (in a forked process, during the run)" if clock is not None and clock.get("recording_forked") else ""
        lines.append(f"            recording {rec_info.wall_time:.3f} s ({rec_info.n_bytes / 1e6:.1f} MB) + "
                     f"{rec_info.import_time:.2f} s importing rerun{beside}: {result.duration / total:.1f}x real time "
                     "with it")
    if clock is not None:
        lines.append(f"from start  {clock['total']:.3f} s = start-up and imports {clock['startup']:.3f} + measurement "
                     f"{clock['measurement']:.3f} + filter {clock['filter']:.3f} + rest of the run "
                     f"{clock['other']:.3f} + recording {clock['recording']:.3f} s (+ printing): "
                     f"{clock['real_time_factor']:.1f}x real time from process start")
    for note in result.notes:
        lines.append(f"note: {note}")
    reasons, counts = np.unique(np.asarray(result.reason, dtype=str)[~np.asarray(result.valid, dtype=bool)],
                                return_counts=True)
    for r, k in zip(reasons, counts):
        lines.append(f"invalid: {k} steps: {r}")
    return "\n".join(lines)


def summary_values(result) -> dict:
    """``RunResult.summary()`` plus the height axis of a 3-D robot run (``rmse_z``, ``mean_sigma_z``,
    ``mean_sqrt_crlb_z``, ``mean_sqrt_pcrlb_z``), with the same definitions."""
    out = dict(result.summary())
    if getattr(result, "error_z", None) is not None:
        def finite_mean(a):
            a = np.asarray(a, dtype=float)
            return float(np.nanmean(a)) if np.any(np.isfinite(a)) else float("nan")
        e = np.asarray(result.error_z, dtype=float)
        out["rmse_z"] = float(np.sqrt(np.nanmean(e**2))) if np.any(np.isfinite(e)) else float("nan")
        for key, attr in (("mean_sigma_z", "sigma_z"), ("mean_sqrt_crlb_z", "sqrt_crlb_z"),
                          ("mean_sqrt_pcrlb_z", "sqrt_pcrlb_z")):
            v = getattr(result, attr, None)
            out[key] = finite_mean(v) if v is not None else float("nan")
    return out


def summary_json(result, cons: dict, run_wall: float, rec_info=None, clock: dict | None = None) -> dict:
    """The ``--json`` document (:data:`JSON_KEYS` and extras). With ``clock`` (:func:`wall_split`),
    ``real_time_factor`` is measured from process start, and ``<part>_wall_s`` give the split."""
    out = summary_values(result)
    if clock is not None:
        out["real_time_factor"] = clock["real_time_factor"]
        for part in ("startup", "measurement", "filter", "other", "recording", "total", "rerun_import"):
            out[f"{part}_wall_s"] = clock[part]
    out["trials"] = result.config.trials
    out["rrd"] = str(rec_info.path) if rec_info is not None else None
    out["confidence"] = cons["confidence"]
    for name in ("nees", "nis"):
        out[f"{name}_interval"] = cons[name]["interval"]
        out[f"{name}_fraction_inside"] = cons[name]["fraction_inside"]
    out["whiteness"] = None if cons.get("whiteness") is None else cons["whiteness"].summary()
    out["run_wall_time_s"] = run_wall
    out["recording_wall_time_s"] = rec_info.wall_time if rec_info is not None else None
    out["notes"] = list(result.notes)
    if getattr(result, "mode_probability", None) is not None:     # a filter with modes (imm)
        out["mode_probability"] = result.mode_probability
        out["mode_names"] = list(mode_labels(result.config.filter_config(), result.mode_probability.shape[1]))
    if getattr(result, "particles", None) is not None:            # a particle filter: its N (the cloud is recorded)
        out["particles"] = result.config.particles
    missing = [k for k in JSON_KEYS if k not in out]
    if missing:
        raise TrackingError(f"internal: the run's summary lacks the JSON keys {missing}")
    return out
