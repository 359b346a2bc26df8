"""The family-wise consistency check of M runs: which statistics, at what confidence, in which intervals.

One implementation for :func:`tracking.testing.assert_consistent` and ``vlp-track mc`` (``--check``, the ``--json``
``verdicts``), so the two give the same verdict on the same runs. Over M independent runs of one study
(Bar-Shalom, Li & Kirubarajan 2001, §5.4; :mod:`tracking.metrics.consistency`):

* **ANEES at the last step**: M · ANEES ~ χ²(M n_x);
* **time-averaged ANIS**: the innovations of a consistent filter are white, so the NIS summed over runs and steps is
  χ²(Σ dof);
* **RMSE / √PCRLB per axis** of the tracked point: for an efficient estimator with Gaussian errors, the time average
  of e²/PCRLB over the runs lies in √(χ²(M)/M) (:func:`tracking.metrics.consistency.efficiency`; conservative).

The k statistics are tested together at a *family-wise* confidence c: each at 1 − (1 − c)/k (Bonferroni), so a
consistent filter fails the whole check with probability at most 1 − c. Diverged runs fail it too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking.errors import TrackingError
from tracking.metrics.consistency import anees, anis, efficiency
from tracking.metrics.whiteness import DEFAULT_LAGS, whiteness_test

DEFAULT_FAMILY_CONFIDENCE = 0.95
"""Family-wise confidence of the check when none is given."""


@dataclass(frozen=True)
class Statistic:
    """One tested statistic: its value, the interval it must lie in, and whether it does."""

    name: str
    value: float
    lower: float
    upper: float

    @property
    def inside(self) -> bool:
        return bool(self.lower <= self.value <= self.upper)

    def line(self) -> str:
        mark = "inside" if self.inside else "OUTSIDE"
        return f"{self.name} = {self.value:.4g}, interval [{self.lower:.4g}, {self.upper:.4g}]: {mark}"

    def as_json(self) -> dict:
        """``{"value", "interval": [lower, upper], "inside"}`` (an entry of ``vlp-track mc --json``'s ``verdicts``)."""
        return {"value": float(self.value), "interval": [float(self.lower), float(self.upper)],
                "inside": self.inside}


@dataclass(frozen=True)
class ConsistencyReport:
    """What the family-wise check measured.

    Attributes
    ----------
    statistics : tuple[Statistic, ...]
        ANEES at the last step, time-averaged ANIS, RMSE/√PCRLB per axis.
    runs : int
    confidence : float
        Family-wise confidence of the whole check.
    per_statistic_confidence : float
        1 − (1 − confidence)/k.
    diverged : tuple[int, ...]
        Indices of runs that reported divergence.
    untested : tuple[str, ...]
        Statistics that could not be tested, each with the reason (runs without truth: the ANEES and RMSE).
    """

    statistics: tuple
    runs: int
    confidence: float
    per_statistic_confidence: float
    diverged: tuple
    untested: tuple = ()

    @property
    def passed(self) -> bool:
        return not self.diverged and all(s.inside for s in self.statistics)

    def failures(self) -> list[str]:
        out = [s.line() for s in self.statistics if not s.inside]
        if self.diverged:
            out.append(f"{len(self.diverged)} of {self.runs} runs diverged (runs {list(self.diverged)[:10]})")
        return out

    def verdicts(self) -> dict:
        """Statistic name → :meth:`Statistic.as_json`."""
        return {s.name: s.as_json() for s in self.statistics}

    def __str__(self) -> str:
        head = (f"consistency over {self.runs} runs, family-wise confidence {self.confidence:g} "
                f"(each statistic at {self.per_statistic_confidence:.4g}):")
        return "\n".join([head] + ["  " + s.line() for s in self.statistics]
                         + ([f"  diverged runs: {list(self.diverged)}"] if self.diverged else [])
                         + [f"  not tested: {u}" for u in self.untested])


def check_confidence(confidence) -> float:
    """``confidence`` as a float in (0, 1), else a TrackingError naming it."""
    try:
        c = float(confidence)
    except (TypeError, ValueError):
        raise TrackingError(f"confidence must be a number in (0, 1), got {confidence!r}") from None
    if not (0.0 < c < 1.0):
        raise TrackingError(f"confidence must lie in (0, 1), got {confidence!r}")
    return c


def per_statistic_confidence(confidence: float, k: int) -> float:
    """Bonferroni: each of ``k`` statistics at 1 − (1 − confidence)/k (module docstring)."""
    return 1.0 - (1.0 - check_confidence(confidence)) / int(k)


def family_report(nees_runs, nx: int, nis_runs, dof_runs, errors: dict, pcrlb: dict, diverged=(),
                  confidence: float = DEFAULT_FAMILY_CONFIDENCE, whitened=None,
                  lags=DEFAULT_LAGS) -> ConsistencyReport:
    """The family-wise check of M runs (module docstring).

    Parameters
    ----------
    nees_runs : (M, n) or None
        NEES per run and step (NaN where the filter stopped); None: runs without truth, whose ANEES and RMSE are
        reported as not tested (``errors`` is then ignored).
    nx : int
        State dimension n_x (the NEES dof).
    nis_runs, dof_runs : (M, n)
        NIS at attempted updates (NaN elsewhere) and its dof.
    errors, pcrlb : dict axis → (M, n) [m], [m²]
        Estimation error of the tracked point and its PCRLB variance, per axis (``"x"``, ``"y"``, ``"z"``).
    diverged : sequence of int
        Indices of runs that reported divergence.
    confidence : float
        Family-wise confidence in (0, 1).
    whitened : (M, n, m), optional
        Whitened innovations of the runs (:attr:`tracking.studies.results.RunResult.whitened`): adds the
        whiteness test (:mod:`tracking.metrics.whiteness`, Bar-Shalom et al. 2001 §5.4.2) as one statistic,
        max over ``lags`` of |ρ̄(l)| √n_l, inside [0, z] with z the normal quantile at the statistic's confidence
        shared by the lags (Bonferroni).

    Returns
    -------
    ConsistencyReport
        A statistic that no run produced (no finite NEES, no update) has value NaN and is outside.

    Raises
    ------
    TrackingError
        A confidence outside (0, 1), or an axis without any finite PCRLB (nothing to test RMSE against).
    """
    truth = nees_runs is not None
    axes = [ax for ax in ("x", "y", "z") if ax in errors] if truth else []
    k = 1 + int(truth) + len(axes) + int(whitened is not None)
    each = per_statistic_confidence(confidence, k)
    M = int(np.shape(nis_runs)[0])
    nan = float("nan")
    stats = []
    untested = () if truth else ("ANEES at the last step (no truth)", "RMSE/sqrt(PCRLB) (no truth)")
    try:
        if truth:
            a = anees(np.asarray(nees_runs, dtype=float), int(nx), each)
            stats.append(Statistic("ANEES at the last step", float(a.final), a.final_interval.lower,
                                   a.final_interval.upper))
    except TrackingError:           # no finite NEES in any run
        stats.append(Statistic("ANEES at the last step", nan, nan, nan))
    try:
        b = anis(np.asarray(nis_runs, dtype=float), np.asarray(dof_runs), each)
        stats.append(Statistic("time-averaged ANIS", float(b.time_average), b.time_average_interval.lower,
                               b.time_average_interval.upper))
    except TrackingError:           # no update in any run
        stats.append(Statistic("time-averaged ANIS", nan, nan, nan))
    for ax in axes:
        bound = np.asarray(pcrlb[ax], dtype=float)
        if not np.any(np.isfinite(bound)):
            raise TrackingError("results carry no PCRLB (compute_pcrlb=False): RMSE/sqrt(PCRLB) cannot be tested")
        e = efficiency(np.asarray(errors[ax], dtype=float), bound, each)
        stats.append(Statistic(f"RMSE/sqrt(PCRLB) of {ax}", float(e.ratio), e.lower, e.upper))
    if whitened is not None:
        w = whiteness_test(whitened, lags, each)
        ok = np.isfinite(w.rho)
        # |ρ̄(l)| / (z / √n_l) · z: one number against the shared quantile z, whatever n_l of each lag
        z = float(w.family_half_width[ok][0] * np.sqrt(w.pairs[ok][0])) if ok.any() else nan
        value = float(np.max(np.abs(w.rho[ok]) * np.sqrt(w.pairs[ok]))) if ok.any() else nan
        stats.append(Statistic(f"whiteness max|rho|*sqrt(n) over lags {', '.join(map(str, w.lags))}", value,
                               0.0, z))
    return ConsistencyReport(statistics=tuple(stats), runs=M, confidence=check_confidence(confidence),
                             per_statistic_confidence=each, diverged=tuple(int(i) for i in diverged),
                             untested=untested)
