"""tracking.metrics.whiteness: the truth-free whiteness test of the innovations (Bar-Shalom et al. 2001 §5.4.2)
holds its false-alarm rate on white innovations, detects correlated ones, and whitens with S."""

from __future__ import annotations

import numpy as np
import pytest

from tracking.errors import TrackingError
from tracking.metrics.whiteness import whitened_innovations, whiteness


def _random_covariances(rng, n, m):
    A = rng.standard_normal((n, m, m)) * 0.6
    return A @ np.swapaxes(A, 1, 2) + np.eye(m)


def _innovations(rng, S, phi=0.0):
    """ν_k = L_k e_k with e an AR(1) sequence of coefficient phi (white for phi = 0), unit variance."""
    n, m, _ = S.shape
    w = rng.standard_normal((n, m))
    e = np.empty_like(w)
    e[0] = w[0]
    for k in range(1, n):
        e[k] = phi * e[k - 1] + np.sqrt(1 - phi**2) * w[k]
    return np.einsum("nij,nj->ni", np.linalg.cholesky(S), e)


def test_whitening_gives_unit_covariance(rng):
    n, m = 4000, 3
    S = np.broadcast_to(np.array([[4.0, 1.8, 0.0], [1.8, 1.0, 0.2], [0.0, 0.2, 0.5]]), (n, m, m))
    nu = _innovations(rng, S)
    e = whitened_innovations(nu, S, np.ones((n, m), bool))
    cov = e.T @ e / n
    # each entry of a sample covariance of n unit normals has standard deviation <= sqrt(2/n)
    assert np.max(np.abs(cov - np.eye(m))) < 5 * np.sqrt(2 / n)


def test_false_alarm_rate_on_white_innovations(rng):
    """300 white sequences: lag-1 rejections at 95 % inside the binomial 3σ band around 5 %."""
    trials, n, m = 300, 400, 3
    rejected = 0
    family = 0
    for _ in range(trials):
        S = _random_covariances(rng, n, m)
        w = whiteness(_innovations(rng, S), S, np.ones((n, m), bool), lags=(1, 2, 5), confidence=0.95)
        rejected += not w.inside[0]
        family += not w.white
    p, sd = 0.05, np.sqrt(0.05 * 0.95 / trials)
    assert abs(rejected / trials - p) < 3 * sd
    # Bonferroni over 3 lags: the family-wise false-alarm rate is at most 5 % (and not far below for independent lags)
    assert family / trials < p + 3 * sd


def test_correlated_innovations_are_detected(rng):
    n, m = 2000, 2
    S = _random_covariances(rng, n, m)
    w = whiteness(_innovations(rng, S, phi=0.2), S, np.ones((n, m), bool))
    assert not w.white and not w.inside[0]
    assert 0.15 < w.rho[0] < 0.25                               # ρ(1) = φ for an AR(1) sequence
    assert w.pairs[0] == (n - 1) * m


def test_runs_are_pooled_and_masks_respected(rng):
    runs, n, m = 5, 300, 3
    S = np.stack([_random_covariances(rng, n, m) for _ in range(runs)])
    nu = np.stack([_innovations(rng, s) for s in S])
    used = np.ones((runs, n, m), bool)
    used[:, ::7] = False                                         # predict-only steps
    used[:, 3::11, 2] = False                                    # partial updates: observation 2 missing
    nu = np.where(used, nu, np.nan)
    w = whiteness(nu, S, used, lags=(1,))
    full = used.all(axis=2)
    partial = used.any(axis=2) & ~full
    # pairs only between steps with the same used observations
    same_full = full[:, :-1] & full[:, 1:]
    same_partial = partial[:, :-1] & partial[:, 1:]
    assert w.pairs[0] == 3 * same_full.sum() + 2 * same_partial.sum()
    assert w.white


def test_bad_input_is_refused(rng):
    S = _random_covariances(rng, 10, 2)
    nu = _innovations(rng, S)
    with pytest.raises(TrackingError, match="lags"):
        whiteness(nu, S, np.ones((10, 2), bool), lags=(0,))
    with pytest.raises(TrackingError, match="confidence"):
        whiteness(nu, S, np.ones((10, 2), bool), confidence=1.0)
    with pytest.raises(TrackingError, match="must be"):
        whiteness(nu, S[:, :1], np.ones((10, 2), bool))


def test_lag_longer_than_the_run_is_untestable(rng):
    S = _random_covariances(rng, 5, 2)
    w = whiteness(_innovations(rng, S), S, np.ones((5, 2), bool), lags=(1, 10))
    assert np.isfinite(w.rho[0]) and np.isnan(w.rho[1]) and w.pairs[1] == 0
    d = w.as_dict()
    assert d["rho"][1] is None and d["lags"] == [1, 10] and isinstance(d["white"], bool)
