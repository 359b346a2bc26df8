"""Aggregates of a Monte Carlo study over its runs (:func:`aggregate_runs`): ANEES / ANIS with χ² intervals, RMSE
against √PCRLB, diverged runs. Definitions: :mod:`tracking.studies.montecarlo`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking.errors import TrackingError
from tracking.filters.protocol import FilterConfig
from tracking.metrics.consistency import ChiSquareInterval, accepted_anis, anees, anis, chi2_interval, efficiency
from tracking.metrics.family import ConsistencyReport, family_report
from tracking.metrics.whiteness import Whiteness, whiteness_from_sums

CONFIDENCE = 0.95
"""Default two-sided confidence of the χ² intervals."""

DEFAULT_GATE_PROBABILITY = FilterConfig.gate_probability
"""The filters' default χ² gate (the field's default in :class:`tracking.filters.protocol.FilterConfig`, read from
the class: an instance would load the filter registry's entry points when this module is imported)."""

EFFICIENCY_CONFIDENCE = 0.999
"""Two-sided confidence of the RMSE / √PCRLB sampling range (as in the consistency checks)."""


@dataclass(frozen=True)
class Aggregates:
    """Aggregates over M runs (module docstring). Per-step arrays are (n,), NaN where undefined.

    Attributes
    ----------
    runs : int
        M, the runs aggregated.
    nx : int
        State dimension n_x (NEES dof).
    t : (n,) [s]
    nees, nees_lower, nees_upper : (n,)
        ANEES per step with its two-sided M-run χ² interval.
    nis, nis_lower, nis_upper : (n,)
        ANIS per step (NaN where no run updated) with its χ² interval.
    anees : float
        Time-averaged ANEES.
    anees_interval : ChiSquareInterval
        M-run one-step interval χ²(M n_x)/M (conservative for the time average).
    anees_runs_used : int
        The M of that interval (fewest runs contributing at a step).
    anees_final : float
        ANEES at the last step with data; ``anees_final_interval`` its exact interval.
    anees_fraction_inside, anis_fraction_inside : float
        Fraction of steps whose per-step mean lies inside its own interval.
    anis : float
        Mean NIS over every attempted update of every run.
    anis_interval : ChiSquareInterval
        Exact interval χ²(Σ n_z)/count.
    anis_dof : float
        Mean dof of the NIS.
    anis_accepted : float
        Mean NIS over the accepted updates only (gated ones left out: the statistic to read with injected
        outliers); ``anis_accepted_interval`` its interval under the gate
        (:func:`tracking.metrics.consistency.accepted_anis`).
    rmse_x_t, rmse_y_t : (n,) [m]
    sqrt_pcrlb_x_t, sqrt_pcrlb_y_t : (n,) [m]
    rmse_x, rmse_y, sqrt_pcrlb_x, sqrt_pcrlb_y : float [m]
        Time averages √(mean_k of squares).
    efficiency_x, efficiency_y : Efficiency or None
        :func:`tracking.metrics.consistency.efficiency` of each axis (None without a PCRLB).
    rmse_z_t, sqrt_pcrlb_z_t, rmse_z, sqrt_pcrlb_z, efficiency_z : optional
        Height axis of a 3-D robot study (None otherwise).
    diverged : int
        Runs that diverged; ``diverged_runs`` their indices.
    confidence : float
    consistency : ConsistencyReport or None
        The family-wise check at ``confidence`` (:func:`tracking.metrics.family.family_report`, the test of
        :func:`tracking.testing.assert_consistent`); None when the runs carry no PCRLB.
    whiteness : Whiteness or None
        The whiteness test of the innovations of all runs together at ``confidence``
        (:func:`tracking.metrics.whiteness.whiteness_from_sums`; needs no truth); None if a run kept no sums.
    """

    runs: int
    nx: int
    t: np.ndarray
    nees: np.ndarray
    nees_lower: np.ndarray
    nees_upper: np.ndarray
    nis: np.ndarray
    nis_lower: np.ndarray
    nis_upper: np.ndarray
    anees: float
    anees_interval: object
    anees_runs_used: int
    anees_final: float
    anees_final_interval: object
    anees_fraction_inside: float
    anis: float
    anis_interval: object
    anis_dof: float
    anis_fraction_inside: float
    anis_accepted: float
    anis_accepted_interval: object
    rmse_x_t: np.ndarray
    rmse_y_t: np.ndarray
    sqrt_pcrlb_x_t: np.ndarray
    sqrt_pcrlb_y_t: np.ndarray
    rmse_x: float
    rmse_y: float
    sqrt_pcrlb_x: float
    sqrt_pcrlb_y: float
    diverged: int
    diverged_runs: tuple
    confidence: float
    efficiency_x: object
    efficiency_y: object
    rmse_z_t: np.ndarray | None = None
    sqrt_pcrlb_z_t: np.ndarray | None = None
    rmse_z: float | None = None
    sqrt_pcrlb_z: float | None = None
    efficiency_z: object = None
    consistency: ConsistencyReport | None = None
    whiteness: Whiteness | None = None


def _rms_over_runs(values: np.ndarray) -> np.ndarray:
    """√(mean over runs of values²) per step over the finite entries; NaN where none is finite, (n,)."""
    ok = np.isfinite(values)
    cnt = ok.sum(axis=0)
    s = np.where(ok, values, 0.0) ** 2
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, np.sqrt(s.sum(axis=0) / np.maximum(cnt, 1)), np.nan)


def _rms_over_steps(per_step: np.ndarray) -> float:
    ok = np.isfinite(per_step)
    return float(np.sqrt(np.mean(per_step[ok] ** 2))) if np.any(ok) else float("nan")


def _nan_interval(confidence: float) -> ChiSquareInterval:
    return ChiSquareInterval(float("nan"), float("nan"), float("nan"), 0, confidence)


def aggregate_runs(records, confidence: float = CONFIDENCE,
                   gate_probability: float | None = DEFAULT_GATE_PROBABILITY) -> Aggregates:
    """ANEES / ANIS with χ² intervals, RMSE vs √PCRLB and the divergence count over runs (module docstring).

    Parameters
    ----------
    records : sequence of RunRecord
        The runs, aggregated in the given order (the runner passes them in index order).
    confidence : float
        Two-sided confidence of the ANEES / ANIS intervals, in (0, 1).
    gate_probability : float or None
        The χ² gate of the runs' filter (``FilterConfig.gate_probability``), for the accepted-update ANIS.

    Returns
    -------
    Aggregates
    """
    records = list(records)
    if not records:
        raise TrackingError("records must hold at least one run, got none")
    t = records[0].t
    nx = records[0].nx
    for r in records[1:]:
        if r.t.shape != t.shape or not np.array_equal(r.t, t) or r.nx != nx:
            raise TrackingError(f"run {r.index} has a different time base or state size than run "
                                f"{records[0].index}: not one study")
    M = len(records)

    def stack(name):
        return np.stack([getattr(r, name) for r in records])

    nees_runs = stack("nees")
    try:
        a = anees(nees_runs, nx, confidence)
        have = a.runs_per_step > 0
        used = int(np.min(a.runs_per_step[have]))
        a_iv = chi2_interval(used * nx, used, confidence)
        a_vals = (a.per_step, a.per_step_lower, a.per_step_upper, a.time_average, a_iv, used, a.final,
                  a.final_interval, a.fraction_inside)
    except TrackingError:       # no finite NEES in any run (every filter stopped at once)
        nan = np.full(t.shape, np.nan)
        a_vals = (nan, nan, nan, float("nan"), _nan_interval(confidence), 0, float("nan"),
                  _nan_interval(confidence), float("nan"))
    try:
        b = anis(stack("nis"), stack("nis_dof"), confidence)
        b_vals = (b.per_step, b.per_step_lower, b.per_step_upper, b.time_average, b.time_average_interval, b.dof,
                  b.fraction_inside)
    except TrackingError:       # no update in any run (every step predict-only)
        nan = np.full(t.shape, np.nan)
        b_vals = (nan, nan, nan, float("nan"), _nan_interval(confidence), float("nan"), float("nan"))
    acc_mean, acc_iv = accepted_anis(stack("nis"), stack("nis_dof"), stack("gated"), gate_probability, confidence)

    axes = {}
    for ax in ("x", "y", "z"):
        if getattr(records[0], f"error_{ax}") is None:
            continue
        e = stack(f"error_{ax}")
        sp = stack(f"sqrt_pcrlb_{ax}")
        rmse_t = _rms_over_runs(e)
        pcrlb_t = _rms_over_runs(sp)
        try:
            eff = efficiency(e, sp**2, EFFICIENCY_CONFIDENCE)
        except TrackingError:   # no PCRLB (compute_pcrlb=False)
            eff = None
        axes[ax] = (rmse_t, pcrlb_t, _rms_over_steps(rmse_t), _rms_over_steps(pcrlb_t), eff)
    div = tuple(r.index for r in records if r.diverged)
    try:
        family = family_report(nees_runs, nx, stack("nis"), stack("nis_dof"),
                               {ax: stack(f"error_{ax}") for ax in axes},
                               {ax: stack(f"sqrt_pcrlb_{ax}") ** 2 for ax in axes},
                               diverged=div, confidence=confidence)
    except TrackingError:       # no PCRLB (compute_pcrlb=False): nothing to test the RMSE against
        family = None
    z = axes.get("z")
    # truth-free, beside the family-wise check (which it does not join, so the verdicts stay those of the truth)
    sums = [r.whiteness_sums for r in records if r.whiteness_sums]
    white = whiteness_from_sums(np.sum(sums, axis=0), confidence=confidence) if len(sums) == M else None
    return Aggregates(
        runs=M, nx=nx, t=t.copy(), nees=a_vals[0], nees_lower=a_vals[1], nees_upper=a_vals[2],
        nis=b_vals[0], nis_lower=b_vals[1], nis_upper=b_vals[2],
        anees=a_vals[3], anees_interval=a_vals[4], anees_runs_used=a_vals[5], anees_final=a_vals[6],
        anees_final_interval=a_vals[7], anees_fraction_inside=a_vals[8],
        anis=b_vals[3], anis_interval=b_vals[4], anis_dof=b_vals[5], anis_fraction_inside=b_vals[6],
        anis_accepted=acc_mean, anis_accepted_interval=acc_iv,
        rmse_x_t=axes["x"][0], rmse_y_t=axes["y"][0], sqrt_pcrlb_x_t=axes["x"][1], sqrt_pcrlb_y_t=axes["y"][1],
        rmse_x=axes["x"][2], rmse_y=axes["y"][2], sqrt_pcrlb_x=axes["x"][3], sqrt_pcrlb_y=axes["y"][3],
        efficiency_x=axes["x"][4], efficiency_y=axes["y"][4], diverged=len(div), diverged_runs=div,
        confidence=float(confidence),
        rmse_z_t=None if z is None else z[0], sqrt_pcrlb_z_t=None if z is None else z[1],
        rmse_z=None if z is None else z[2], sqrt_pcrlb_z=None if z is None else z[3],
        efficiency_z=None if z is None else z[4], consistency=family, whiteness=white)

