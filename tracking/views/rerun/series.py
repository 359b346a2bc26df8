"""The time series of a run (``/series``, ``/log``): error, ±σ, ±√CRLB, ±√PCRLB per axis; NEES and NIS with
their per-step two-sided χ² bounds (:func:`tracking.metrics.consistency.chi2_interval` with one run); residuals
(innovations) against ±σ_w = ±√R_jj; received power and SNR per link with the invalid steps marked, and the
reason logged as text whenever the validity changes.
"""

from __future__ import annotations

import numpy as np

from tracking.filters.imm import mode_labels
from tracking.methods.registry import scenario_platform
from tracking.metrics.consistency import chi2_interval, per_step_interval
from tracking.views.rerun.columns import send_scalars, style_lines, style_points, time_column
from tracking.views.rerun.entities import (
    COLORS,
    DEFAULT_CONFIDENCE,
    entity_name,
    point_name,
    series_axes,
)

_LINK_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75), (227, 119, 194),
                (127, 127, 127), (188, 189, 34), (23, 190, 207), (0, 0, 128))
"""Series colours of the links (no red: red marks invalid steps)."""


def log_time_series(rec, result, confidence: float = DEFAULT_CONFIDENCE) -> None:
    """Error, ±σ, ±√CRLB, ±√PCRLB per axis; NEES, NIS with χ² bounds; residuals vs ±σ_w (``/series``)."""
    t = np.asarray(result.t, dtype=float)
    point = point_name(result)
    for ax, label in series_axes(result):
        base = f"series/{ax}"
        err = getattr(result, f"error_{ax}")
        sig = getattr(result, f"sigma_{ax}")
        crlb = getattr(result, f"sqrt_crlb_{ax}")
        pcrlb = getattr(result, f"sqrt_pcrlb_{ax}")
        style_lines(rec, f"{base}/error", [f"{label} error ({point}) [m]"], [COLORS["error"]], [1.5])
        style_lines(rec, f"{base}/sigma", ["+σ filter", "−σ filter"], [COLORS["sigma"]] * 2)
        style_lines(rec, f"{base}/sqrt_crlb", ["+√CRLB", "−√CRLB"], [COLORS["crlb"]] * 2)
        style_lines(rec, f"{base}/sqrt_pcrlb", ["+√PCRLB", "−√PCRLB"], [COLORS["pcrlb"]] * 2)
        send_scalars(rec, f"{base}/error", t, err)
        send_scalars(rec, f"{base}/sigma", t, np.stack([sig, -np.asarray(sig)], axis=1))
        send_scalars(rec, f"{base}/sqrt_crlb", t, np.stack([crlb, -np.asarray(crlb)], axis=1))
        send_scalars(rec, f"{base}/sqrt_pcrlb", t, np.stack([pcrlb, -np.asarray(pcrlb)], axis=1))

    nx = int(np.asarray(result.x_est).shape[1])
    iv = chi2_interval(nx, 1, confidence)
    pct = f"{100 * confidence:g} %"
    style_lines(rec, "series/nees/value", ["NEES"], [COLORS["error"]], [1.5])
    style_lines(rec, "series/nees/bounds", [f"χ²({nx}) {pct} lower", f"χ²({nx}) {pct} upper"],
                 [COLORS["bound"]] * 2)
    send_scalars(rec, "series/nees/value", t, result.nees)
    ones = np.ones_like(t)
    send_scalars(rec, "series/nees/bounds", t, np.stack([iv.lower * ones, iv.upper * ones], axis=1))

    dof = np.asarray(result.nis_dof)
    lo, hi = per_step_interval(dof, (dof > 0).astype(int), confidence)
    style_lines(rec, "series/nis/value", ["NIS"], [COLORS["error"]], [1.5])
    style_lines(rec, "series/nis/bounds", [f"χ²(n_z) {pct} lower", f"χ²(n_z) {pct} upper"], [COLORS["bound"]] * 2)
    send_scalars(rec, "series/nis/value", t, result.nis)
    send_scalars(rec, "series/nis/bounds", t, np.stack([lo, hi], axis=1))
    gated = np.asarray(result.gated, dtype=bool)
    if gated.any():
        style_points(rec, "series/nis/gated", "gated (rejected) update", COLORS["gated"])
        send_scalars(rec, "series/nis/gated", t, result.nis, keep=gated)
    log_events(rec, result)
    log_mode_probability(rec, result)

    for j, name in enumerate(result.observation_names):
        base = f"series/residual/{entity_name(name)}"
        sw = np.sqrt(np.asarray(result.sigma_w2, dtype=float)[:, j])
        style_lines(rec, f"{base}/value", [f"residual {name}"], [COLORS["residual"]], [1.5])
        style_lines(rec, f"{base}/sigma_w", ["+σ_w", "−σ_w"], [COLORS["sigma_w"]] * 2)
        send_scalars(rec, f"{base}/value", t, np.asarray(result.residual, dtype=float)[:, j])
        send_scalars(rec, f"{base}/sigma_w", t, np.stack([sw, -sw], axis=1))


def mode_entities(result) -> list[tuple[str, str]]:
    """(entity path, mode name) of the run's mode probabilities (``filter/mode_probability/{mode}``); empty for a
    filter without modes."""
    mp = getattr(result, "mode_probability", None)
    if mp is None:
        return []
    names = mode_labels(result.config.filter_config(), int(np.shape(mp)[1]))
    return [(f"filter/mode_probability/{entity_name(name)}", name) for name in names]


def log_mode_probability(rec, result) -> None:
    """One scalar series per mode of a filter with modes (the IMM): its probability after each step."""
    t = np.asarray(result.t, dtype=float)
    for j, (path, name) in enumerate(mode_entities(result)):
        style_lines(rec, path, [f"P({name})"], [_LINK_COLORS[j % len(_LINK_COLORS)]], [1.5])
        send_scalars(rec, path, t, np.asarray(result.mode_probability, dtype=float)[:, j])


def log_events(rec, result) -> None:
    """How the measurements arrived, as markers on the timeline: ``/series/events/{dropped,outliers}`` (number of
    injected dropouts / outliers at the step), ``/series/events/gated`` (1 at a gated update),
    ``/series/events/reinitialised`` (1 where the track was (re)initiated from the position fix) and a
    ``/log/tracking`` TextLog line at each re-initialisation and at the detected divergence."""
    import rerun as rr
    t = np.asarray(result.t, dtype=float)
    n = t.shape[0]
    marks = (("dropped", getattr(result, "dropped", None), "dropped observations"),
             ("outliers", getattr(result, "outlier", None), "injected outliers"),
             ("gated", np.asarray(result.gated, dtype=bool)[:, None], "gated update"),
             ("reinitialised", getattr(result, "reinitialised", None), "re-initialised from the position fix"))
    for name, mask, legend in marks:
        if mask is None:
            continue
        mask = np.asarray(mask, dtype=bool).reshape(n, -1)
        count = mask.sum(axis=1).astype(float)
        if not count.any():
            continue
        style_points(rec, f"series/events/{name}", legend, COLORS["event_" + name])
        send_scalars(rec, f"series/events/{name}", t, count, keep=count > 0)
    reinit = getattr(result, "reinitialised", None)
    rows = [] if reinit is None else [(int(k), "track (re)initiated from the two-step position fix", "INFO")
                                      for k in np.flatnonzero(reinit)]
    if result.diverged and result.divergence_step >= 0:
        rows.append((int(result.divergence_step), f"divergence detected: {result.divergence_reason}", "WARN"))
    if rows:
        rows.sort()
        rec.send_columns("log/tracking", indexes=time_column(t[[r[0] for r in rows]]),
                         columns=rr.TextLog.columns(text=[r[1] for r in rows], level=[r[2] for r in rows]))


def _link_labels(shape, robot: bool) -> list[tuple[tuple[int, ...], str, str]]:
    """(index, entity suffix, legend) for each link of a (n, a[, b]) power array."""
    out = []
    if len(shape) == 2:
        for i in range(shape[1]):
            out.append(((i,), f"pd{i + 1}" if robot else f"rx{i + 1}", f"PD {i + 1}" if robot else f"RX{i + 1}"))
        return out
    for i in range(shape[1]):
        for j in range(shape[2]):
            if robot:
                out.append(((i, j), f"pd{i + 1}/led{j + 1 if shape[2] > 1 else ''}",
                            f"PD {i + 1} ← LED{j + 1 if shape[2] > 1 else ''}"))
            else:
                out.append(((i, j), f"rx{i + 1}/tx{j + 1}", f"RX{i + 1} ← TX{j + 1}"))
    return out


def log_power_snr(rec, result) -> None:
    """Received power [W] and SNR [dB] per receiver and transmitter, invalid steps marked (``/series/power``,
    ``/series/snr``); the reason logged as text whenever the validity changes (``/log/validity``)."""
    import rerun as rr
    t = np.asarray(result.t, dtype=float)
    robot = scenario_platform(result.config.scenario) == "robot"
    valid = np.asarray(result.valid, dtype=bool)
    power = None if result.received_power is None else np.asarray(result.received_power, dtype=float)
    snr = None if result.snr is None else np.asarray(result.snr, dtype=float)
    for kind, arr in (("power", power), ("snr", snr)):
        if arr is None or arr.ndim < 2:
            continue
        if kind == "snr":
            with np.errstate(divide="ignore", invalid="ignore"):
                arr = 10.0 * np.log10(np.where(arr > 0, arr, np.nan))
        unit = "W" if kind == "power" else "dB"
        links = _link_labels(arr.shape, robot)
        for c, (idx, suffix, legend) in enumerate(links):
            path = f"series/{kind}/{suffix}"
            style_lines(rec, path, [f"{legend} [{unit}]"], [_LINK_COLORS[c % len(_LINK_COLORS)]])
            send_scalars(rec, path, t, arr[(slice(None),) + idx])
        if (~valid).any():
            flat = arr.reshape(arr.shape[0], -1)
            finite = np.isfinite(flat)
            floor = float(np.min(flat[finite])) if finite.any() else 0.0
            with np.errstate(invalid="ignore"):
                at = np.where(finite.any(axis=1), np.nanmin(np.where(finite, flat, np.nan), axis=1), floor)
            style_points(rec, f"series/{kind}/invalid", "invalid step", COLORS["invalid"])
            send_scalars(rec, f"series/{kind}/invalid", t, at, keep=~valid)
    # the reason, whenever it changes (a handful of rows)
    reason = np.asarray(result.reason, dtype=str)
    change = np.flatnonzero(np.concatenate([[True], reason[1:] != reason[:-1]]))
    if change.size and not (change.size == 1 and reason[0] == ""):
        texts = [reason[k] or "valid" for k in change]
        levels = ["WARN" if reason[k] else "INFO" for k in change]
        rec.send_columns("log/validity", indexes=time_column(t[change]),
                         columns=rr.TextLog.columns(text=texts, level=levels))
