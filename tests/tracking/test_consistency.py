"""NEES / NIS, their χ² intervals, and the RMSE-vs-bound sampling range (tracking.metrics.consistency)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.stats import binom, chi2

from tracking.errors import TrackingError
from tracking.metrics.consistency import (
    accepted_anis,
    anees,
    anis,
    chi2_interval,
    efficiency,
    nees,
    nis,
    time_averaged,
)
from tracking.models.vehicle import IPSI


def random_spd(rng, n):
    A = rng.normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def test_chi2_interval_values():
    iv = chi2_interval(6 * 20, 20, 0.95)
    lo, hi = chi2.ppf([0.025, 0.975], 120)
    assert (iv.lower, iv.upper) == pytest.approx((lo / 20, hi / 20))
    assert iv.contains(6.0) and not iv.contains(9.0)
    # one run, one step: the plain χ²(n_x) quantiles
    iv1 = chi2_interval(4, 1, 0.99)
    assert iv1.as_list() == pytest.approx(list(chi2.ppf([0.005, 0.995], 4)))
    with pytest.raises(TrackingError, match="confidence"):
        chi2_interval(4, 1, 1.5)
    with pytest.raises(TrackingError, match="dof"):
        chi2_interval(0, 1)


def test_nees_and_nis_equal_explicit_quadratic_forms(rng):
    P = np.stack([random_spd(rng, 6) for _ in range(5)])
    xt = rng.normal(size=(5, 6))
    xe = rng.normal(size=(5, 6))
    e = xt - xe
    expected = np.array([e[k] @ np.linalg.inv(P[k]) @ e[k] for k in range(5)])
    np.testing.assert_allclose(nees(xt, xe, P, angular=np.zeros(6, bool)), expected, rtol=1e-10)
    S = np.stack([random_spd(rng, 3) for _ in range(5)])
    y = rng.normal(size=(5, 3))
    y[2] = np.nan
    out = nis(y, S)
    assert np.isnan(out[2])
    np.testing.assert_allclose(out[[0, 1, 3, 4]], [y[k] @ np.linalg.inv(S[k]) @ y[k] for k in (0, 1, 3, 4)])


def test_nees_wraps_the_heading_error():
    P = np.eye(6)[None]
    xt = np.zeros((1, 6))
    xe = np.zeros((1, 6))
    xt[0, IPSI], xe[0, IPSI] = math.pi - 0.1, -math.pi + 0.1
    assert nees(xt, xe, P)[0] == pytest.approx(0.04)


def test_anees_of_consistent_errors_covers_at_the_stated_rate(rng):
    """Errors drawn from N(0, P): per-step ANEES inside its 95 % interval at ≈ 95 % of the steps (binomial
    tolerance, 1e-4 two-sided), the time average close to n_x and the final-step test passed or failed at rate α."""
    M, n, nx = 20, 2000, 6
    P = random_spd(rng, nx)
    Lc = np.linalg.cholesky(P)
    e = rng.standard_normal((M, n, nx)) @ Lc.T
    values = nees(e, np.zeros_like(e), np.broadcast_to(P, (M, n, nx, nx)), angular=np.zeros(nx, bool))
    a = anees(values, nx, 0.95)
    lo, hi = binom.ppf([5e-5, 1 - 5e-5], n, 0.95) / n
    assert lo <= a.fraction_inside <= hi
    assert a.time_average_interval.contains(a.time_average)
    assert a.per_step_lower[0] == pytest.approx(chi2.ppf(0.025, M * nx) / M)
    assert a.runs == M and a.dof == nx


def test_anees_of_overconfident_errors_fails(rng):
    M, n, nx = 20, 50, 4
    e = 1.3 * rng.standard_normal((M, n, nx))
    a = anees(nees(e, np.zeros_like(e), np.broadcast_to(np.eye(nx), (M, n, nx, nx))), nx)
    assert a.fraction_inside < 0.5
    assert not a.final_interval.contains(a.final) or a.final > nx


def test_anis_with_varying_dof(rng):
    """Σ NIS ~ χ²(Σ dof) with dof that differ per step and run; missing steps are excluded."""
    M, n = 30, 400
    dof = rng.integers(1, 5, size=(M, n))
    dof[:, ::10] = 0
    values = np.where(dof > 0, chi2.rvs(np.maximum(dof, 1), random_state=rng), np.nan)
    a = anis(values, dof, 0.95)
    total = dof.sum()
    assert a.time_average_interval.dof == total
    assert a.time_average_interval.contains(a.time_average)
    assert a.dof == pytest.approx(total / np.count_nonzero(dof))
    assert np.isnan(a.per_step[0])
    with pytest.raises(TrackingError, match="same shape"):
        anis(values, dof[:, :3])


def test_time_averaged_single_run(rng):
    v = chi2.rvs(3, size=500, random_state=rng)
    s = time_averaged(v, 3, 0.95)
    assert s.interval.dof == 1500 and s.steps == 500
    assert s.interval.contains(s.mean)


@pytest.mark.parametrize("correlated", [False, True])
def test_efficiency_range_for_an_efficient_estimator(rng, correlated):
    """Errors drawn from N(0, C_k), white in time or fully correlated (one error per run, the extreme where the
    M-run range is exact): the time-averaged ratio stays in the 99.9 % range up to the binomial tail."""
    M, n, reps = 20, 100, 2000
    C = np.linspace(0.01, 0.04, n) ** 2
    inside = 0
    for _ in range(reps):
        g = rng.standard_normal((M, 1)) if correlated else rng.standard_normal((M, n))
        e = g * np.sqrt(C)
        eff = efficiency(e, C, 0.999)
        inside += eff.lower <= eff.ratio <= eff.upper
    assert inside >= binom.ppf(1e-4, reps, 0.999)
    if correlated:       # exact there: the coverage is not far above 99.9 % either
        assert inside <= binom.ppf(1 - 1e-4, reps, 0.999)
    assert eff.lower == pytest.approx(math.sqrt(chi2.ppf(0.0005, M) / M))
    np.testing.assert_allclose(eff.sqrt_pcrlb, np.sqrt(C))


def test_efficiency_flags_an_inefficient_estimator(rng):
    M, n = 20, 100
    C = np.full(n, 1e-4)
    e = 2.0 * rng.standard_normal((M, n)) * 1e-2
    eff = efficiency(e, C)
    assert eff.ratio > eff.upper
    e_small = 0.3 * rng.standard_normal((M, n)) * 1e-2
    assert efficiency(e_small, C).ratio < eff.lower


def _gated_nis(rng, shape, p):
    """NIS of a consistent filter with dof 2 or 4 per update, and the χ² gate at probability ``p``."""
    dof = rng.choice([2, 4], size=shape)
    v = rng.chisquare(dof)
    return v, dof, v > chi2.ppf(p, dof)


def test_accepted_anis_truncated_moments_match_a_large_sample(rng):
    """E[X | X <= q] = m F_{m+2}(q)/p: at p = 0.99 the accepted mean is visibly below the dof, and the interval of
    one large sample centres on it (the sample mean within 4 standard errors of the formula)."""
    v, dof, g = _gated_nis(rng, (1, 400_000), 0.99)
    mean, iv = accepted_anis(v, dof, g, 0.99)
    centre = 0.5 * (iv.lower + iv.upper)
    keep = ~g
    se = np.std(v[keep]) / math.sqrt(keep.sum())
    assert abs(mean - centre) < 4 * se
    assert centre < np.mean(dof[keep]) - 20 * se      # the truncation is resolved, not hidden in the width
    for m in (2, 4):                                  # the closed form against quadrature of x f_m(x) on [0, q]
        q = chi2.ppf(0.99, m)
        direct = quad(lambda x, m=m: x * chi2.pdf(x, m), 0.0, q, epsabs=0, epsrel=1e-12)[0] / 0.99
        assert m * chi2.cdf(q, m + 2) / 0.99 == pytest.approx(direct, rel=1e-7)


def test_accepted_anis_covers_at_the_stated_rate(rng):
    """400 studies of 2000 gated updates: the 95 % interval holds the accepted mean at the stated rate."""
    inside = 0
    for _ in range(400):
        v, dof, g = _gated_nis(rng, (4, 500), 0.99)
        mean, iv = accepted_anis(v, dof, g, 0.99, confidence=0.95)
        inside += iv.contains(mean)
    assert binom.ppf(0.0005, 400, 0.95) <= inside <= binom.ppf(0.9995, 400, 0.95), inside


def test_accepted_anis_leaves_the_gated_outliers_out(rng):
    v, dof, g = _gated_nis(rng, (3, 2000), 0.9999)
    out = rng.random(v.shape) < 0.05
    v = np.where(out, 400.0 + v, v)                   # 20-σ outliers: all beyond the gate
    g = g | out
    mean, iv = accepted_anis(v, dof, g, 0.9999)
    assert iv.contains(mean)
    assert not anis(v, dof).time_average_interval.contains(anis(v, dof).time_average)


def test_accepted_anis_without_a_gate_is_the_exact_chi2_interval(rng):
    v, dof, _ = _gated_nis(rng, (2, 300), 0.5)
    mean, iv = accepted_anis(v, dof, np.zeros(v.shape, dtype=bool), None)
    exact = chi2_interval(dof.sum(), dof.size)
    assert mean == pytest.approx(v.mean()) and (iv.lower, iv.upper) == (exact.lower, exact.upper)
    with pytest.raises(TrackingError, match="one shape"):
        accepted_anis(v, dof, np.zeros((2, 3), dtype=bool), 0.99)
    m2, iv2 = accepted_anis(v, dof, np.ones(v.shape, dtype=bool), 0.99)
    assert math.isnan(m2) and iv2.count == 0
