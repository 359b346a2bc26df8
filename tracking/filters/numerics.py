"""Numerical safeguards shared by the filters: covariance repair, a robust matrix square root for sigma points,
χ² gate thresholds, the windowed NIS divergence test (:func:`nis_divergence`, after the fact) and its online form
over the accepted updates of B runs (:class:`DivergenceMonitor`)."""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dpotrf

from tracking.filters.chi2 import chi2_isf, chi2_ppf, chi2_sf


def repair_covariance(P: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    """Nearest-ish symmetric positive-definite matrix: symmetrise, clip eigenvalues at ``floor`` · λ_max."""
    P = 0.5 * (P + P.T)
    w, V = np.linalg.eigh(P)
    top = max(float(w[-1]), np.finfo(float).tiny)
    w = np.maximum(w, floor * top)
    return (V * w) @ V.T


PSD_TOLERANCE = 1e-9
"""Largest negative eigenvalue of the correlation matrix D^{-1/2} P D^{-1/2} accepted as rounding
(:func:`psd_to_rounding`)."""


def psd_to_rounding(P: np.ndarray, tol: float = PSD_TOLERANCE) -> bool:
    """Whether a symmetric P is positive semi-definite up to rounding: its diagonal is >= 0, a zero variance has a zero
    row, and the correlation matrix C = D^{-1/2} P D^{-1/2} (D = diag P) has eigenvalues >= −``tol``.

    A covariance may be singular by construction: a delayed-state filter (:mod:`tracking.models.delayed_state`) whose
    process noise has zero blocks holds components that are exact functions of others. Scaling to correlations
    makes the test independent of the units of the state (m², rad², …).
    """
    P = 0.5 * (P + P.T)
    d = np.diagonal(P).copy()
    if not np.all(np.isfinite(P)) or np.any(d < 0):
        return False
    zero = d == 0
    if np.any(zero) and np.any(P[zero] != 0):
        return False
    keep = ~zero
    r = 1.0 / np.sqrt(d[keep])
    C = P[np.ix_(keep, keep)] * r[:, None] * r[None, :]
    return bool(C.size == 0 or np.linalg.eigvalsh(C)[0] >= -tol)


class RobustSqrt:
    """Matrix square root U (upper, Uᵀ U = A) for the sigma points, with a counted, documented fallback.

    1. the upper Cholesky factor by LAPACK ``dpotrf`` (what filterpy's default ``scipy.linalg.cholesky`` computes);
    2. on failure: symmetrise A and retry (``fallbacks`` += 1);
    3. on failure again, if A is positive semi-definite to rounding (:func:`psd_to_rounding`: a covariance that is
       singular by construction, e.g. a delayed state): the exact square root diag(√w⁺) Vᵀ D^{1/2} of its
       correlation form C = V diag(w) Vᵀ, w⁺ = max(w, 0) (``psd_roots`` += 1; no information is added or lost);
    4. otherwise: clip the eigenvalues of the symmetrised A at ``floor`` · λ_max and return diag(√w) Vᵀ
       (``eigen_clips`` += 1: A was not positive semi-definite).
    """

    def __init__(self, floor: float = 1e-12) -> None:
        self.floor = float(floor)
        self.fallbacks = 0
        self.eigen_clips = 0
        self.psd_roots = 0

    def __call__(self, A: np.ndarray) -> np.ndarray:
        U, info = dpotrf(A, lower=0, clean=1)
        if info == 0:
            return U
        self.fallbacks += 1
        A = 0.5 * (A + A.T)
        U, info = dpotrf(A, lower=0, clean=1)
        if info == 0:
            return U
        if psd_to_rounding(A):
            self.psd_roots += 1
            d = np.sqrt(np.maximum(np.diagonal(A), 0.0))
            r = np.where(d > 0, 1.0 / np.where(d > 0, d, 1.0), 0.0)
            w, V = np.linalg.eigh(A * r[:, None] * r[None, :])
            return (V * np.sqrt(np.maximum(w, 0.0))).T * d[None, :]
        self.eigen_clips += 1
        w, V = np.linalg.eigh(A)
        top = max(float(w[-1]), np.finfo(float).tiny)
        w = np.maximum(w, self.floor * top)
        return (V * np.sqrt(w)).T


def gate_thresholds(probability: float | None, m: int) -> np.ndarray:
    """χ²(dof) quantiles at ``probability`` for dof = 0..m (index = dof); +inf everywhere if gating is off."""
    out = np.full(m + 1, np.inf)
    if probability is not None:
        out[1:] = chi2_ppf(probability, np.arange(1, m + 1))
    return out


def nis_divergence(nis: np.ndarray, dof: np.ndarray, window: int, probability: float) -> int:
    """First step where the NIS summed over the last ``window`` attempted updates exceeds its χ² bound, or −1.

    Parameters
    ----------
    nis : (n,)
        NIS per step (NaN where no update was attempted).
    dof : (n,) int
        Its degrees of freedom (0 where no update).
    window : int
        Attempted updates per window.
    probability : float
        Upper-tail probability of the bound: χ²(Σ dof).sf(Σ NIS) < ``probability`` flags divergence.
    """
    attempted = np.flatnonzero(dof > 0)
    if attempted.size < window:
        return -1
    s = np.concatenate([[0.0], np.cumsum(nis[attempted])])
    d = np.concatenate([[0], np.cumsum(dof[attempted])])
    win_nis = s[window:] - s[:-window]
    win_dof = d[window:] - d[:-window]
    bad = chi2_sf(win_nis, win_dof) < probability
    if not np.any(bad):
        return -1
    return int(attempted[window - 1 + int(np.argmax(bad))])


class DivergenceMonitor:
    """Online divergence test of the filter loop for B runs, robust to gated outliers.

    Two rules, checked per run as the loop runs:

    1. **NIS of the accepted updates.** The sum of the NIS over the last ``window`` *accepted* updates exceeds
       the ``1 − probability`` quantile of χ²(Σ dof). A consistent filter's innovations are white, so the windowed
       sum is χ²(Σ dof) and the false-alarm probability per window is ``probability``. Updates rejected by the χ²
       gate do not enter: a gated outlier is an outlier of the measurement, not evidence against the state (the
       test over attempted updates, :func:`nis_divergence`, called every run with gated outliers diverged).
    2. **A run of gated updates.** ``gated_run`` consecutive attempted updates all rejected by the gate: the
       measurements persistently disagree with the state (a bias, a lost track), which rule 1 cannot see since
       nothing is accepted. Without outliers a consistent filter gates an update with probability 1 − p_gate
       (1e-4), so a run of N has probability 1e-4^N; if gross outliers make a step gated with probability g, a run
       has probability g^N, below ``probability`` = 1e-6 for N = 20 as long as g ≤ 0.5 (outliers in fewer than
       16 % of the observations of a 4-observation step, 11 % of a 6-observation one). A persistent bias is
       detected after N = 20 steps (0.1 s at 200 Hz).

    Per run: a ring buffer of the last ``window`` accepted NIS and their dof, the running sums (adding the new
    value, then removing the oldest) and the run length of gated updates. :meth:`accepted` / :meth:`gated` take
    the runs ``rows`` (an index array, or ``slice(None)`` for all) and return where a rule fires; :meth:`reset`
    starts afresh (after a re-initialisation, or after reporting).
    """

    def __init__(self, B: int, window: int, probability: float, gated_run: int = 20) -> None:
        self.window = int(window)
        self.probability = float(probability)
        self.gated_run = int(gated_run)
        self.arange = np.arange(B)
        self.nis = np.zeros((B, self.window))
        self.dof = np.zeros((B, self.window), dtype=np.int64)
        self.count = np.zeros(B, dtype=np.int64)
        self.head = np.zeros(B, dtype=np.int64)
        self.sum = np.zeros(B)
        self.dof_sum = np.zeros(B, dtype=np.int64)
        self.run = np.zeros(B, dtype=np.int64)
        self.thresholds = np.full(1, np.nan)        # index: Σ dof; filled as dof sums appear
        self.scalar_thresholds: dict[int, float] = {}
        self.fired_one = np.ones(1, dtype=bool)

    def reset(self, rows) -> None:
        self.count[rows] = self.head[rows] = self.dof_sum[rows] = self.run[rows] = 0
        self.sum[rows] = 0.0

    def threshold(self, dof: np.ndarray) -> np.ndarray:
        """χ²(dof) upper quantile at ``probability`` per entry (computed once per distinct dof)."""
        top = int(dof.max())
        if top >= self.thresholds.size:
            self.thresholds = np.concatenate([self.thresholds, np.full(top + 1 - self.thresholds.size, np.nan)])
        out = self.thresholds[dof]
        missing = np.isnan(out)
        if missing.any():
            new = np.unique(dof[missing])
            self.thresholds[new] = chi2_isf(self.probability, new)
            out = self.thresholds[dof]
        return out

    def accepted(self, rows, nis: np.ndarray, dof: int) -> np.ndarray:
        """Accepted updates of the runs ``rows`` (NIS (r,), ``dof`` each): True where rule 1 fires, or None where it
        fires for none of them."""
        at = self.arange[rows]
        if at.size == 1:
            return self.fired_one if self.accepted_one(int(at[0]), float(nis[0]), dof) else None
        self.run[at] = 0
        pos = self.head[at]
        count = self.count[at]
        s = self.sum[at] + nis
        ds = self.dof_sum[at] + dof
        full = count == self.window
        if np.count_nonzero(full):
            s = np.where(full, s - self.nis[at, pos], s)
            ds = np.where(full, ds - self.dof[at, pos], ds)
        self.nis[at, pos] = nis
        self.dof[at, pos] = dof
        pos += 1
        pos[pos == self.window] = 0
        self.head[at] = pos
        count = np.minimum(count + 1, self.window)
        self.count[at] = count
        self.sum[at], self.dof_sum[at] = s, ds
        ready = count == self.window
        if not np.count_nonzero(ready):
            return None
        fired = ready & (s > self.threshold(np.where(ready, ds, 0)))
        return fired if np.count_nonzero(fired) else None

    def accepted_one(self, b: int, nis: float, dof: int) -> bool:
        """:meth:`accepted` for one run, on Python scalars (the same additions in the same order)."""
        self.run[b] = 0
        pos, count = int(self.head[b]), int(self.count[b])
        s = float(self.sum[b]) + nis
        ds = int(self.dof_sum[b]) + dof
        if count == self.window:
            s = s - float(self.nis[b, pos])
            ds = ds - int(self.dof[b, pos])
        else:
            count += 1
            self.count[b] = count
        self.nis[b, pos] = nis
        self.dof[b, pos] = dof
        self.head[b] = pos + 1 if pos + 1 < self.window else 0
        self.sum[b], self.dof_sum[b] = s, ds
        if count < self.window:
            return False
        thr = self.scalar_thresholds.get(ds)
        if thr is None:
            thr = self.scalar_thresholds[ds] = float(self.threshold(np.array([ds]))[0])
        return s > thr

    def gated(self, rows) -> np.ndarray:
        """Gated updates of the runs ``rows``; True where rule 2 fires."""
        self.run[rows] += 1
        return self.run[rows] >= self.gated_run


def not_positive_definite(P: np.ndarray) -> np.ndarray | None:
    """(r,) bool where P[i] fails a Cholesky factorisation (LAPACK ``dpotrf``, lower triangle) and is not
    positive semi-definite to rounding either (:func:`tracking.filters.numerics.psd_to_rounding`); None if no
    P[i] does."""
    r = P.shape[0]
    if r == 1:
        if dpotrf(P[0], lower=1, clean=0)[1] == 0:
            return None
        bad = np.ones(1, dtype=bool)
    else:
        try:
            np.linalg.cholesky(P)
            return None
        except np.linalg.LinAlgError:
            bad = np.array([dpotrf(Pi, lower=1, clean=0)[1] != 0 for Pi in P], dtype=bool)
    for i in np.flatnonzero(bad).tolist():
        bad[i] = not psd_to_rounding(P[i])
    return bad if bad.any() else None
