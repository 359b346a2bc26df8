"""Whiteness of the innovations: a consistency test that needs no ground truth (Bar-Shalom, Li & Kirubarajan
2001, §5.4.2 and the single-run form of §5.4.3).

For a consistent filter the innovations ν_k = z_k − ẑ_k⁻ are zero-mean, white and have covariance S_k. Whitened
with the Cholesky factor of S_k, e_k = L_k⁻¹ ν_k (S_k = L_k L_kᵀ), they are independent N(0, I). The normalised
sample autocorrelation at lag l ≥ 1,

    ρ̄(l) = Σ e_kᵀ e_{k+l} / √(Σ |e_k|² · Σ |e_{k+l}|²),

summed over every pair of steps (k, k + l) whose updates both used the same observations (and over the runs), is
for a large number n_l of component products approximately N(0, 1/n_l): each product e_kj e_{k+l,j} has variance 1
and the products are uncorrelated, while the denominator tends to n_l. Bar-Shalom's ρ̄ is written for raw ν; with a
vector measurement and S_k varying over the steps the raw form has no simple distribution, whitening gives it one.

The test at confidence 1 − α is |ρ̄(l)| ≤ z_{1−α/2} / √n_l for each lag; for several lags tested together the
family-wise form uses α / (number of lags) (Bonferroni). A filter whose Q is too small or whose R is mistuned leaves
correlated innovations (positive ρ̄(1) when the estimate lags the truth): this detects it from the measurements
alone, where NEES needs the truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.special import erfinv

from tracking.errors import TrackingError

DEFAULT_LAGS = (1, 2, 5, 10)
"""Lags [steps] tested by default: the step after, and a few further (200 Hz: 5 ms to 50 ms)."""


@dataclass(frozen=True, eq=False)
class Whiteness:
    """The whiteness test of one run or a stack of runs (module docstring).

    Attributes
    ----------
    lags : tuple of int
        Lags l [steps].
    rho : (n_lags,) ndarray
        ρ̄(l); NaN where no pair of steps qualified.
    pairs : (n_lags,) ndarray of int
        n_l, the number of component products summed at each lag.
    half_width : (n_lags,) ndarray
        z_{1−α/2} / √n_l at the per-lag confidence.
    family_half_width : (n_lags,) ndarray
        The same at confidence 1 − α / n_lags (Bonferroni over the lags).
    confidence : float
        1 − α.
    """

    lags: tuple[int, ...]
    rho: np.ndarray
    pairs: np.ndarray
    half_width: np.ndarray
    family_half_width: np.ndarray
    confidence: float

    def __eq__(self, other) -> bool:
        # arrays compared bit for bit (NaN where no pair qualified equals NaN): two studies' tests are one test
        if not isinstance(other, Whiteness):
            return NotImplemented
        return (self.lags == other.lags and self.confidence == other.confidence
                and all(np.array_equal(getattr(self, k), getattr(other, k), equal_nan=True)
                        for k in ("rho", "pairs", "half_width", "family_half_width")))

    __hash__ = None

    @property
    def inside(self) -> np.ndarray:
        """Per lag: |ρ̄(l)| inside its per-lag interval (False where no pair qualified)."""
        return np.abs(self.rho) <= self.half_width

    @property
    def white(self) -> bool:
        """Every lag tested is inside its family-wise interval (and at least one lag could be tested)."""
        ok = np.isfinite(self.rho)
        return bool(ok.any() and np.all(np.abs(self.rho[ok]) <= self.family_half_width[ok]))

    def as_dict(self) -> dict:
        """JSON form: lags, rho, pairs, per-lag and family-wise half widths, confidence and the verdict."""
        def floats(a):
            return [None if not np.isfinite(v) else float(v) for v in a]
        return {"lags": list(self.lags), "rho": floats(self.rho), "pairs": [int(v) for v in self.pairs],
                "half_width": floats(self.half_width), "family_half_width": floats(self.family_half_width),
                "confidence": self.confidence, "white": self.white}

    def summary(self) -> dict:
        """The ``whiteness`` entry of ``vlp-track run`` / ``track`` / ``mc --json``: ``lags``, ``rho``, ``bound``
        (the family-wise half width z_{1−α/(2 n_lags)} / √n_l of each lag), ``pairs``, ``confidence`` and
        ``passed`` (:attr:`white`)."""
        d = self.as_dict()
        return {"lags": d["lags"], "rho": d["rho"], "bound": d["family_half_width"], "pairs": d["pairs"],
                "confidence": self.confidence, "passed": self.white}


def _normal_quantile(p: float) -> float:
    return float(np.sqrt(2.0) * erfinv(2.0 * p - 1.0))


def whitened_innovations(innovation, S, used) -> np.ndarray:
    """e_k = L_k⁻¹ ν_k over the used observations of each step (NaN elsewhere).

    Parameters
    ----------
    innovation : (..., n, m) ndarray
        ν_k, NaN where an observation was not used.
    S : (..., n, m, m) ndarray
        Innovation covariances (only the used rows and columns are read).
    used : (..., n, m) bool ndarray
        Observations used by the update of each step.

    Returns
    -------
    (..., n, m) ndarray
        Whitened innovations in the positions of the used observations, NaN elsewhere.
    """
    nu = np.asarray(innovation, dtype=float)
    S = np.asarray(S, dtype=float)
    used = np.asarray(used, dtype=bool)
    if nu.shape != used.shape or S.shape != nu.shape + nu.shape[-1:]:
        raise TrackingError(f"innovation {nu.shape}, S {S.shape} and used {used.shape} must be (..., n, m), "
                            f"(..., n, m, m) and (..., n, m)")
    out = np.full(nu.shape, np.nan)
    flat_nu, flat_S, flat_u, flat_out = (a.reshape((-1,) + a.shape[-k:]) for a, k in
                                         ((nu, 1), (S, 2), (used, 1), (out, 1)))
    # group the steps by their mask, so each group is one batched Cholesky factorisation; a mask is one integer
    # (np.unique over rows of a 2-D array costs more than the whitening itself)
    m = flat_u.shape[1]
    keys = (flat_u.astype(np.int64) @ (np.int64(1) << np.arange(m, dtype=np.int64)) if m <= 62 else
            np.unique(np.packbits(flat_u, axis=1), axis=0, return_inverse=True)[1].ravel())
    for key in np.unique(keys).tolist():
        rows = np.flatnonzero(keys == key)
        sel = flat_u[rows[0]]
        if not sel.any():
            continue
        every = bool(sel.all())
        v = flat_nu[rows] if every else flat_nu[rows][:, sel]
        Ssub = flat_S[rows] if every else flat_S[rows][:, sel][:, :, sel]
        good = np.all(np.isfinite(v), axis=1) & np.all(np.isfinite(Ssub), axis=(1, 2))
        if not good.all():
            rows, v, Ssub = rows[good], v[good], Ssub[good]
        if rows.size == 0:
            continue
        L = np.linalg.cholesky(Ssub)
        e = np.empty_like(v)
        for j in range(v.shape[1]):          # forward substitution L e = ν, vectorised over the steps
            e[:, j] = (v[:, j] - np.einsum("ni,ni->n", L[:, j, :j], e[:, :j])) / L[:, j, j]
        if every:
            flat_out[rows] = e
        else:
            block = flat_out[rows]
            block[:, sel] = e
            flat_out[rows] = block
    return flat_out.reshape(nu.shape)


def filter_whitened(fr) -> np.ndarray | None:
    """The whitened innovations (n, m) of a filtered sequence (:class:`tracking.filters.protocol.FilterRun`: its
    ``innovation``, ``innovation_cov`` and ``used``), or None where the filter kept no S (loose coupling)."""
    if getattr(fr, "innovation_cov", None) is None or fr.used is None:
        return None
    return whitened_innovations(fr.innovation, fr.innovation_cov, fr.used)


def whiteness(innovation, S, used, lags=DEFAULT_LAGS, confidence: float = 0.95) -> Whiteness:
    """The whiteness test of the innovations of one run (n, m) or of runs stacked on a leading axis (module
    docstring; Bar-Shalom et al. 2001 §5.4.2).

    Parameters
    ----------
    innovation, S, used
        As in :func:`whitened_innovations`; a step whose update was skipped (predict only, gated) has ``used``
        all False.
    lags : sequence of int
        Lags ≥ 1 [steps].
    confidence : float
        1 − α of the per-lag intervals, in (0, 1).
    """
    return whiteness_test(whitened_innovations(innovation, S, used), lags, confidence)


def _check_lags(lags) -> tuple[int, ...]:
    lags = tuple(int(v) for v in lags)
    if not lags or min(lags) < 1:
        raise TrackingError(f"lags must be integers >= 1, got {lags!r}")
    return lags


def lag_sums(e, lags=DEFAULT_LAGS) -> np.ndarray:
    """Per lag l: (Σ e_kᵀ e_{k+l}, Σ |e_k|², Σ |e_{k+l}|², n_l) over the qualifying pairs of steps (module
    docstring) of one run (n, m) or of runs stacked (B, n, m); (n_lags, 4). Sums of several studies' runs add up, so
    a Monte Carlo study keeps four numbers per lag and run (:func:`whiteness_from_sums`)."""
    lags = _check_lags(lags)
    e = np.asarray(e, dtype=float)
    if e.ndim == 2:
        e = e[None]
    mask = np.isfinite(e)
    out = np.zeros((len(lags), 4))
    for i, lag in enumerate(lags):
        if lag >= e.shape[1]:
            continue
        a, b = e[:, :-lag], e[:, lag:]
        # only steps whose used observations are the same at both ends: component j pairs with component j
        same = np.all(mask[:, :-lag] == mask[:, lag:], axis=2) & mask[:, :-lag].any(axis=2)
        both = same[..., None] & mask[:, :-lag]
        a0, b0 = np.where(both, a, 0.0), np.where(both, b, 0.0)
        out[i] = (np.sum(a0 * b0), np.sum(a0**2), np.sum(b0**2), both.sum())
    return out


def whiteness_from_sums(sums, lags=DEFAULT_LAGS, confidence: float = 0.95) -> Whiteness:
    """The test of :func:`whiteness_test` from the :func:`lag_sums` of the runs (added up)."""
    confidence = float(confidence)
    if not 0.0 < confidence < 1.0:
        raise TrackingError(f"confidence must lie in (0, 1), got {confidence!r}")
    lags = _check_lags(lags)
    sums = np.asarray(sums, dtype=float)
    if sums.shape != (len(lags), 4):
        raise TrackingError(f"sums must have shape ({len(lags)}, 4) for lags {lags}, got {sums.shape}")
    pairs = sums[:, 3].astype(int)
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = np.where(pairs > 0, sums[:, 0] / np.sqrt(sums[:, 1] * sums[:, 2]), np.nan)
        root = np.where(pairs > 0, np.sqrt(np.maximum(pairs, 1)), np.nan)
    z = _normal_quantile(0.5 + confidence / 2.0)
    zf = _normal_quantile(1.0 - (1.0 - confidence) / (2.0 * len(lags)))
    return Whiteness(lags, rho, pairs, z / root, zf / root, confidence)


def whiteness_test(e, lags=DEFAULT_LAGS, confidence: float = 0.95) -> Whiteness:
    """The whiteness test of whitened innovations e_k (:func:`whitened_innovations`; NaN where an observation was
    not used), of one run (n, m) or of runs stacked on a leading axis (B, n, m); ``lags`` and ``confidence`` as in
    :func:`whiteness`."""
    return whiteness_from_sums(lag_sums(e, lags), lags, confidence)
