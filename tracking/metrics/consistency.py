"""Filter consistency: NEES, NIS and their χ² intervals; RMSE against the posterior CRLB.

Definitions (Bar-Shalom, Li & Kirubarajan 2001, §5.4)::

    NEES_k = e_kᵀ P_k⁻¹ e_k,  e_k = x_k − x̂_k (heading error wrapped)
    NIS_k  = y_kᵀ S_k⁻¹ y_k,  y_k = z_k − ẑ_k (angles wrapped)

For a consistent filter e_k ~ N(0, P_k) and y_k ~ N(0, S_k), so NEES_k ~ χ²(n_x) and NIS_k ~ χ²(n_z,k). Over M
independent Monte Carlo runs the averages satisfy

    M · ANEES_k ~ χ²(M n_x),   Σ_m NIS_mk ~ χ²(Σ_m n_z,mk),

and the two-sided interval at confidence 1 − α is ``chi2.ppf([α/2, 1 − α/2], dof) / count``
(:func:`chi2_interval`). Time averages:

* innovations of a consistent filter are white, so the NIS summed over steps and runs is χ²(Σ dof) exactly;
* estimation errors are correlated in time, so the time-averaged NEES over n steps is *not* χ²(n n_x)/n: its
  interval from that formula (``time_average_interval``, given as the conventional "single-run" test) is too
  narrow. The exact tests are the per-step ones (``per_step_*``, ``final_*``).

RMSE vs √PCRLB (:func:`efficiency`): if the estimator is efficient and its errors Gaussian, the mean square error
over M runs at a step is PCRLB · χ²(M)/M, so RMSE/√PCRLB lies in √(chi2.ppf([α/2, 1 − α/2], M)/M). The time average
of the normalised squared error e²/PCRLB over the steps of a run has mean 1 and is less dispersed than one step
(a weighted sum of χ²(1) terms with weights summing to one); its upper tail is bounded by that of a single step,
so the M-run interval of one step is used for the time average too (conservative).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import erfinv

from measurement.angles import wrap_angle as wrap
from tracking.errors import TrackingError
from tracking.filters.chi2 import chi2_ppf, chi2_sf
from tracking.models.vehicle import ANGULAR_STATE


def _check_confidence(confidence: float) -> float:
    confidence = float(confidence)
    if not 0.0 < confidence < 1.0:
        raise TrackingError(f"confidence must lie in (0, 1), got {confidence!r}")
    return confidence


@dataclass(frozen=True)
class ChiSquareInterval:
    """Two-sided interval of the mean of ``count`` statistics whose sum is χ²(``dof``).

    Attributes
    ----------
    lower, upper : float
        chi2.ppf(α/2, dof) / count and chi2.ppf(1 − α/2, dof) / count.
    dof : float
        Total degrees of freedom.
    count : int
        Number of averaged statistics.
    confidence : float
        1 − α.
    """

    lower: float
    upper: float
    dof: float
    count: int
    confidence: float

    def contains(self, value: float) -> bool:
        return bool(self.lower <= value <= self.upper)

    def as_list(self) -> list[float]:
        return [self.lower, self.upper]


def chi2_interval(dof, count, confidence: float = 0.95) -> ChiSquareInterval:
    """Interval of a mean of ``count`` statistics whose sum is χ²(``dof``), at two-sided ``confidence``.

    Parameters
    ----------
    dof : float
        Total degrees of freedom (> 0), e.g. M n_x for the ANEES of M runs.
    count : int
        Number of statistics averaged (> 0), e.g. M.
    confidence : float
        In (0, 1).
    """
    confidence = _check_confidence(confidence)
    dof = float(dof)
    if not (np.isfinite(dof) and dof > 0):
        raise TrackingError(f"dof must be finite and > 0, got {dof!r}")
    if int(count) < 1:
        raise TrackingError(f"count must be >= 1, got {count!r}")
    alpha = 1.0 - confidence
    lo, hi = chi2_ppf([alpha / 2, 1 - alpha / 2], dof)
    return ChiSquareInterval(float(lo) / int(count), float(hi) / int(count), dof, int(count), confidence)


def per_step_interval(dof, count, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """The per-step band of an average of ``count`` statistics whose χ² degrees of freedom sum to ``dof``:
    ``chi2.ppf([α/2, 1 − α/2], dof) / count`` element-wise, NaN where ``count`` is 0 (the ANEES band of M runs with
    dof = M n_x, the NIS band of one run with count 1, ...).

    Parameters
    ----------
    dof : array_like
        Degrees of freedom per step (the sum over the averaged statistics).
    count : array_like of int
        Statistics averaged per step.
    confidence : float
        Two-sided, in (0, 1).

    Returns
    -------
    (lower, upper) : ndarrays of the broadcast shape
    """
    alpha = 1.0 - _check_confidence(confidence)
    dof = np.asarray(dof, dtype=float)
    count = np.asarray(count)
    with np.errstate(invalid="ignore", divide="ignore"):
        lo = np.where(count > 0, chi2_ppf(alpha / 2, np.maximum(dof, 1e-300)) / np.maximum(count, 1), np.nan)
        hi = np.where(count > 0, chi2_ppf(1 - alpha / 2, np.maximum(dof, 1e-300)) / np.maximum(count, 1), np.nan)
    return lo, hi


def state_difference(x_true, x_est, angular=None) -> np.ndarray:
    """x − x̂ per step with the ``angular`` entries wrapped to (−π, π] (the e of NEES); ``angular`` as for
    :func:`nees`."""
    e = np.asarray(x_true, dtype=float) - np.asarray(x_est, dtype=float)
    if angular is None:
        angular = ANGULAR_STATE if e.shape[-1] == ANGULAR_STATE.size else np.zeros(e.shape[-1], dtype=bool)
    angular = np.asarray(angular, dtype=bool)
    if angular.any():
        e[..., angular] = wrap(e[..., angular])
    return e


def nees(x_true, x_est, P, angular=None) -> np.ndarray:
    """NEES eᵀ P⁻¹ e per step (angle errors wrapped); NaN where the estimate or P is not finite.

    Parameters
    ----------
    x_true, x_est : (n, nx) or (..., n, nx)
    P : (n, nx, nx) or (..., n, nx, nx)
    angular : (nx,) bool, optional
        Entries whose errors wrap to (−π, π]; default: the vehicle state's heading
        (:data:`tracking.models.vehicle.ANGULAR_STATE`) when nx = 6, none otherwise.

    Returns
    -------
    ndarray, (n,) or (..., n)
    """
    return nees_of(state_difference(x_true, x_est, angular), P)


def nees_of(e, P) -> np.ndarray:
    """eᵀ P⁻¹ e per step of state differences e (n, nx) (:func:`state_difference`); NaN where e or P is not
    finite."""
    e = np.asarray(e, dtype=float)
    P = np.asarray(P, dtype=float)
    out = np.full(e.shape[:-1], np.nan)
    ok = np.all(np.isfinite(e), axis=-1) & np.all(np.isfinite(P), axis=(-2, -1))
    if np.any(ok):
        sol = np.linalg.solve(P[ok], e[ok][..., None])[..., 0]
        out[ok] = np.einsum("...i,...i->...", e[ok], sol)
    return out


def nis(innovation, S) -> np.ndarray:
    """NIS yᵀ S⁻¹ y per step from innovations (n, m) and their covariances (n, m, m); NaN where y is NaN."""
    y = np.asarray(innovation, dtype=float)
    S = np.asarray(S, dtype=float)
    out = np.full(y.shape[:-1], np.nan)
    ok = np.all(np.isfinite(y), axis=-1)
    if np.any(ok):
        sol = np.linalg.solve(S[ok], y[ok][..., None])[..., 0]
        out[ok] = np.einsum("...i,...i->...", y[ok], sol)
    return out


@dataclass(frozen=True)
class AverageConsistency:
    """ANEES or ANIS over M runs, per step and averaged over time, with χ² intervals.

    Attributes
    ----------
    per_step : (n,)
        Mean over the runs at each step (NaN where no run contributes).
    per_step_lower, per_step_upper : (n,)
        Two-sided χ² interval of each per-step mean.
    runs_per_step : (n,) int
        Runs contributing at each step.
    fraction_inside : float
        Fraction of the steps (with data) whose mean lies inside its interval (≈ confidence if consistent).
    final, final_interval : float, ChiSquareInterval
        The last step with data: the exact single-step test.
    time_average, time_average_interval : float, ChiSquareInterval
        Mean over all steps and runs (normalised by the mean dof for NIS); see the module docstring for when
        the interval is exact (NIS) or too narrow (NEES).
    dof : float
        Degrees of freedom of one statistic (n_x for NEES; mean n_z for NIS).
    runs : int
    confidence : float
    """

    per_step: np.ndarray
    per_step_lower: np.ndarray
    per_step_upper: np.ndarray
    runs_per_step: np.ndarray
    fraction_inside: float
    final: float
    final_interval: ChiSquareInterval
    time_average: float
    time_average_interval: ChiSquareInterval
    dof: float
    runs: int
    confidence: float


def _average(values: np.ndarray, dofs: np.ndarray, confidence: float) -> AverageConsistency:
    confidence = _check_confidence(confidence)
    have = np.isfinite(values) & (dofs > 0)
    counts = have.sum(axis=0)
    sums = np.where(have, values, 0.0).sum(axis=0)
    dsum = np.where(have, dofs, 0).sum(axis=0).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        per_step = np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    lo, hi = per_step_interval(dsum, counts, confidence)
    steps = np.flatnonzero(counts > 0)
    if steps.size == 0:
        raise TrackingError("no finite statistic in any run: nothing to average (all steps predict-only?)")
    inside = (per_step[steps] >= lo[steps]) & (per_step[steps] <= hi[steps])
    last = int(steps[-1])
    final_iv = chi2_interval(dsum[last], counts[last], confidence)
    total = float(np.sum(sums))
    total_count = int(np.sum(counts))
    total_dof = float(np.sum(dsum))
    mean_dof = total_dof / total_count
    # normalise the time average to the mean dof so that it reads like a per-step value
    tav = total / total_count
    tav_iv = chi2_interval(total_dof, total_count, confidence)
    return AverageConsistency(
        per_step=per_step, per_step_lower=lo, per_step_upper=hi, runs_per_step=counts,
        fraction_inside=float(np.mean(inside)), final=float(per_step[last]), final_interval=final_iv,
        time_average=tav, time_average_interval=tav_iv, dof=mean_dof, runs=int(values.shape[0]),
        confidence=confidence)


def anees(nees_runs, nx: int, confidence: float = 0.95) -> AverageConsistency:
    """ANEES over M runs: M·ANEES_k ~ χ²(M n_x) per step.

    Parameters
    ----------
    nees_runs : (M, n)
        NEES of each run at each step (NaN excluded, e.g. a run that stopped).
    nx : int
        State dimension n_x.
    confidence : float
        Two-sided confidence of the intervals (default 0.95).
    """
    v = np.atleast_2d(np.asarray(nees_runs, dtype=float))
    if int(nx) < 1:
        raise TrackingError(f"nx must be >= 1, got {nx!r}")
    return _average(v, np.full(v.shape, int(nx)), confidence)


def anis(nis_runs, dof_runs, confidence: float = 0.95) -> AverageConsistency:
    """ANIS over M runs with per-step degrees of freedom (Σ NIS ~ χ²(Σ dof)).

    Parameters
    ----------
    nis_runs : (M, n)
        NIS (NaN at predict-only steps).
    dof_runs : (M, n) int
        Observations used at each step (0 at predict-only steps).
    confidence : float
    """
    v = np.atleast_2d(np.asarray(nis_runs, dtype=float))
    d = np.atleast_2d(np.asarray(dof_runs))
    if v.shape != d.shape:
        raise TrackingError(f"nis_runs and dof_runs must have the same shape, got {v.shape} and {d.shape}")
    return _average(v, d, confidence)


def accepted_anis(nis_runs, dof_runs, gated_runs, gate_probability: float | None,
                  confidence: float = 0.95) -> tuple[float, ChiSquareInterval]:
    """Mean NIS over the *accepted* updates of M runs, with its interval under the χ² gate.

    A gate that rejects NIS > q_m = chi2.ppf(p, m) keeps, for a consistent filter, NIS ~ χ²(m) truncated to
    [0, q_m]. With F_m the χ²(m) distribution function and F_m(q_m) = p, the truncated moments are
    (E Xʳ = F_{m+2r}(q) Γ(m/2 + r) 2ʳ / (Γ(m/2) F_m(q)))::

        E[X | X ≤ q_m] = m F_{m+2}(q_m) / p,      E[X² | X ≤ q_m] = m (m + 2) F_{m+4}(q_m) / p.

    The sum over the N accepted updates has the summed means and variances (white innovations), and, N being
    large, the two-sided interval of the mean is (Σ μ ± z √Σ σ²) / N, z = Φ⁻¹(1 − α/2). Without a gate
    (``gate_probability`` None) nothing is rejected and the interval is the exact χ²(Σ m)/N one of :func:`anis`.
    Outliers that the gate rejects are left out, so this is the statistic to read when faults are injected; the
    mean over every attempted update (:func:`anis`) also counts the rejected NIS.

    Parameters
    ----------
    nis_runs, dof_runs : (M, n)
        As for :func:`anis`.
    gated_runs : (M, n) bool
        The update was rejected by the gate.
    gate_probability : float or None
        The gate's χ² probability p.
    confidence : float

    Returns
    -------
    (mean, interval)
        NaN and an interval of NaN when no update was accepted.
    """
    confidence = _check_confidence(confidence)
    v = np.atleast_2d(np.asarray(nis_runs, dtype=float))
    d = np.atleast_2d(np.asarray(dof_runs))
    g = np.atleast_2d(np.asarray(gated_runs, dtype=bool))
    if not v.shape == d.shape == g.shape:
        raise TrackingError(f"nis_runs, dof_runs and gated_runs must have one shape, got {v.shape}, {d.shape} and "
                            f"{g.shape}")
    keep = np.isfinite(v) & (d > 0) & ~g
    count = int(np.count_nonzero(keep))
    if count == 0:
        nan = float("nan")
        return nan, ChiSquareInterval(nan, nan, nan, 0, confidence)
    m = d[keep].astype(float)
    mean = float(np.sum(v[keep]) / count)
    if gate_probability is None:
        return mean, chi2_interval(float(np.sum(m)), count, confidence)
    p = float(gate_probability)
    dofs, per = np.unique(m, return_counts=True)
    q = chi2_ppf(p, dofs)
    mu = dofs * (1.0 - chi2_sf(q, dofs + 2)) / p
    second = dofs * (dofs + 2) * (1.0 - chi2_sf(q, dofs + 4)) / p
    total, var = float(np.sum(per * mu)), float(np.sum(per * (second - mu**2)))
    z = float(np.sqrt(2.0) * erfinv(confidence))
    half = z * np.sqrt(var)
    return mean, ChiSquareInterval((total - half) / count, (total + half) / count, float(np.sum(m)), count,
                                   confidence)


@dataclass(frozen=True)
class SingleRunConsistency:
    """Time-averaged NEES or NIS of one run with the conventional χ²(Σ dof)/n interval (module docstring)."""

    mean: float
    interval: ChiSquareInterval
    steps: int


def time_averaged(values, dofs, confidence: float = 0.95) -> SingleRunConsistency:
    """Mean of one run's NEES or NIS over its steps, with the interval χ²(Σ dof)/n_steps.

    Exact for the NIS of a consistent filter (white innovations); for the NEES the errors are correlated in
    time and the interval is too narrow (it is the conventional single-run test, to be read with care).

    Parameters
    ----------
    values : (n,)
    dofs : (n,) int or int
        Degrees of freedom per step (n_x for NEES).
    confidence : float
    """
    v = np.asarray(values, dtype=float)
    d = np.broadcast_to(np.asarray(dofs), v.shape)
    have = np.isfinite(v) & (d > 0)
    if not np.any(have):
        raise TrackingError("values has no finite entry with dof > 0")
    steps = int(np.count_nonzero(have))
    return SingleRunConsistency(float(np.mean(v[have])), chi2_interval(float(np.sum(d[have])), steps, confidence),
                                steps)


@dataclass(frozen=True)
class Efficiency:
    """RMSE against √PCRLB for one scalar (e.g. x11) over M runs.

    Attributes
    ----------
    rmse : (n,)
        √(mean over runs of e²) per step.
    sqrt_pcrlb : (n,)
    ratio_per_step : (n,)
        rmse / sqrt_pcrlb.
    ratio : float
        √(mean over steps and runs of e² / PCRLB): the time-averaged normalised RMSE.
    lower, upper : float
        √(chi2.ppf([α/2, 1 − α/2], M) / M): the range of ``ratio`` for an efficient estimator (module docstring).
    runs : int
    confidence : float
    """

    rmse: np.ndarray
    sqrt_pcrlb: np.ndarray
    ratio_per_step: np.ndarray
    ratio: float
    lower: float
    upper: float
    runs: int
    confidence: float


def efficiency(errors, pcrlb_variance, confidence: float = 0.999) -> Efficiency:
    """RMSE over runs vs √PCRLB, with the sampling range of an efficient estimator.

    Parameters
    ----------
    errors : (M, n)
        Estimation errors of one scalar in each run [unit].
    pcrlb_variance : (n,) or (M, n)
        Its PCRLB variance [unit²] (per run if the bound was evaluated on each run's truth).
    confidence : float
        Two-sided confidence of the sampling range (default 0.999).
    """
    confidence = _check_confidence(confidence)
    e = np.atleast_2d(np.asarray(errors, dtype=float))
    C = np.broadcast_to(np.asarray(pcrlb_variance, dtype=float), e.shape)
    ok = np.isfinite(e) & np.isfinite(C) & (C > 0)
    if not np.any(ok):
        raise TrackingError("errors and pcrlb_variance have no finite pair with a positive bound")
    M = e.shape[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        cnt = ok.sum(axis=0)
        rmse = np.sqrt(np.where(ok, e**2, 0.0).sum(axis=0) / cnt)
        bound = np.sqrt(np.where(ok, C, 0.0).sum(axis=0) / cnt)
        rmse = np.where(cnt > 0, rmse, np.nan)
        bound = np.where(cnt > 0, bound, np.nan)
        ratio_k = rmse / bound
    ratio = float(np.sqrt(np.mean((e[ok] ** 2) / C[ok])))
    alpha = 1.0 - confidence
    lo, hi = np.sqrt(chi2_ppf([alpha / 2, 1 - alpha / 2], M) / M)
    return Efficiency(rmse=rmse, sqrt_pcrlb=bound, ratio_per_step=ratio_k, ratio=ratio, lower=float(lo),
                      upper=float(hi), runs=M, confidence=confidence)
