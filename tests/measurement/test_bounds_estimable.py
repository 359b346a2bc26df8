"""Bounds of the estimable components of a singular Fisher information (Stoica & Marzetta 2001): closed forms, the
full-rank case unchanged, the tolerance rule, a Monte Carlo estimator reaching the pseudo-inverse bound, and AoA1
with TX1 moving along its own bearing (000 eq. 12-13, 24)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from measurement.bounds import (
    DEFAULT_RCOND,
    SingularGeometryError,
    crlb,
    estimable_crlb,
    estimable_crlb_std,
    fisher_information,
    function_crlb,
)
from measurement.geometry import AoA1

EPS = np.finfo(float).eps


def random_orthogonal(rng, p):
    Q, R = np.linalg.qr(rng.standard_normal((p, p)))
    return Q * np.sign(np.diag(R))


# --- closed forms ---------------------------------------------------------------------------------------------------

@pytest.mark.parametrize("a", [1e-6, 0.3, 4.0, 2.5e8])
def test_two_parameter_rank_one_fim(a):
    """F = a [[1, 1], [1, 1]] is the information of one observation z = θ1 + θ2 + w, σ² = 1/a. Its null space is
    (1, −1)/√2, so neither θ1 nor θ2 (nor θ1 − θ2) is estimable; F⁺ = [[1, 1], [1, 1]] / (4a) (eigenvalue 2a on
    (1, 1)/√2), so the bound of θ1 + θ2 is (1, 1) F⁺ (1, 1)ᵀ = 1/a = σ², and of the mean (θ1 + θ2)/2 it is 1/(4a)."""
    F = a * np.ones((2, 2))
    eb = estimable_crlb(F)
    assert eb.rank == 1
    np.testing.assert_array_equal(eb.estimable, [False, False])
    assert np.all(np.isnan(eb.crlb))
    np.testing.assert_allclose(eb.leak, [np.sqrt(0.5)] * 2, rtol=1e-12)
    assert np.all(np.isnan(estimable_crlb_std(F)))
    np.testing.assert_allclose(function_crlb(F, [1.0, 1.0]), [[1.0 / a]], rtol=1e-12)
    np.testing.assert_allclose(function_crlb(F, [0.5, 0.5]), [[0.25 / a]], rtol=1e-12)
    with pytest.raises(SingularGeometryError, match="not estimable"):
        function_crlb(F, [1.0, -1.0])
    with pytest.raises(SingularGeometryError, match="not estimable"):
        function_crlb(F, [1.0, 0.0])


def test_block_diagonal_with_one_singular_block():
    """F = blkdiag(A, b [[1, 1], [1, 1]]): θ1, θ2 are orthogonal to the null space (0, 0, 1, −1)/√2 and their
    bound is A⁻¹ exactly (the singular block carries no information about them); θ3, θ4 are not estimable."""
    A = np.array([[2.0, 0.5], [0.5, 1.0]])
    F = np.zeros((4, 4))
    F[:2, :2] = A
    F[2:, 2:] = 5.0
    eb = estimable_crlb(F)
    assert eb.rank == 3
    np.testing.assert_array_equal(eb.estimable, [True, True, False, False])
    np.testing.assert_allclose(eb.crlb[:2, :2], np.linalg.inv(A), rtol=1e-13, atol=0)
    np.testing.assert_allclose(eb.crlb[:2, :2], [[4 / 7, -2 / 7], [-2 / 7, 8 / 7]], rtol=1e-13)
    assert np.all(np.isnan(eb.crlb[2:])) and np.all(np.isnan(eb.crlb[:, 2:]))
    np.testing.assert_array_equal(eb.leak[:2], [0.0, 0.0])
    # θ3 + θ4 is estimable: F⁺ of the block is [[1, 1], [1, 1]] / (4b), so (1, 1) F⁺ (1, 1)ᵀ = 1/b
    np.testing.assert_allclose(function_crlb(F, [0, 0, 1.0, 1.0]), [[1 / 5.0]], rtol=1e-12)


def test_matches_numpy_pinv_on_a_random_singular_fim(rng):
    """The estimable block of F⁺ equals numpy's SVD pseudo-inverse (an independent algorithm)."""
    p, r = 6, 4
    J = rng.standard_normal((r, p))
    J[:, 4:] = 0.0                                     # θ5, θ6 unobserved: the null space is e5, e6 exactly
    F = fisher_information(J, rng.uniform(0.5, 2.0, r))
    eb = estimable_crlb(F)
    np.testing.assert_array_equal(eb.estimable, [True] * 4 + [False] * 2)
    np.testing.assert_allclose(eb.crlb[:4, :4], np.linalg.pinv(F)[:4, :4], rtol=1e-10)


# --- the full-rank case is unchanged ------------------------------------------------------------------------------

def test_full_rank_is_bit_identical_to_crlb(rng):
    J = rng.standard_normal((40, 8, 4))
    var = rng.uniform(0.1, 3.0, (40, 8))
    F = fisher_information(J, var)
    eb = estimable_crlb(F)
    np.testing.assert_array_equal(eb.crlb, crlb(F))
    assert eb.estimable.all() and np.all(eb.rank == 4) and np.all(eb.tolerance == 0) and np.all(eb.leak == 0)
    np.testing.assert_array_equal(estimable_crlb(F[3]).crlb, crlb(F[3]))
    # a stack mixing full-rank and singular steps: the full-rank rows are still crlb's, bit for bit
    mixed = F.copy()
    mixed[::3, :, 3] = mixed[::3, 3, :] = 0.0
    eb = estimable_crlb(mixed)
    full = np.ones(40, bool)
    full[::3] = False
    np.testing.assert_array_equal(eb.crlb[full], crlb(mixed[full]))
    assert np.all(np.isnan(eb.crlb[~full][:, 3])) and not eb.estimable[~full][:, 3].any()
    assert eb.estimable[~full][:, :3].all()


# --- the tolerance rule ---------------------------------------------------------------------------------------------

def test_singular_limit_of_regular_fims():
    """F_γ = F + γ n nᵀ (a prior of information γ on the null direction n) is regular; F_γ⁻¹ = F⁺ + n nᵀ / γ, so
    the bound of an estimable θ_i (nᵀe_i = 0) does not depend on γ and equals (F⁺)_ii, while a non-estimable one
    grows as (nᵀe_i)² / γ: the pseudo-inverse bound is the singular limit of the regular ones."""
    A = np.array([[3.0, 1.0, 0.2], [1.0, 2.0, 0.1], [0.2, 0.1, 1.5]])
    n = np.array([0.0, 0.0, 0.6, 0.8, 0.0])
    B = np.zeros((5, 5))
    idx = [0, 1, 4]
    B[np.ix_(idx, idx)] = A
    B[2:4, 2:4] = 7.0 * np.outer([0.8, -0.6], [0.8, -0.6])
    eb = estimable_crlb(B)
    np.testing.assert_array_equal(eb.estimable, [True, True, False, False, True])
    for gamma in (1e-6, 1e-2, 1.0, 1e3):
        C = crlb(B + gamma * np.outer(n, n))
        np.testing.assert_allclose(np.diag(C)[idx], np.diag(eb.crlb)[idx], rtol=1e-9)
        np.testing.assert_allclose(C[2, 2], 1 / 7.0 * 0.64 + 0.36 / gamma, rtol=1e-9)


def test_exactly_orthogonal_components_pass_the_tolerance(rng):
    """A parameter orthogonal to the null space in exact arithmetic leaves a rounding leak ‖Nᵀe_i‖ of order
    ε λ_max / gap (Davis-Kahan); the tolerance τ = p ε λ_max / gap admits it for retained condition numbers up
    to 1e10 and arbitrary rotations of the estimable block."""
    p = 6
    worst = 0.0
    for _ in range(200):
        n = np.zeros(p)
        n[4:] = random_orthogonal(rng, 2)[:, 0]                       # null direction in span(e5, e6)
        basis = np.linalg.svd(np.eye(p) - np.outer(n, n))[0][:, :5]    # orthonormal basis of n⊥
        basis = basis @ random_orthogonal(rng, 5)                      # dense: mixes every coordinate
        lam = 10.0 ** rng.uniform(-10, 0, 5)
        lam[rng.integers(5)] = 1.0
        F = (basis * lam) @ basis.T
        eb = estimable_crlb(0.5 * (F + F.T))
        assert eb.rank == 5
        assert eb.estimable[:4].all(), (eb.leak, eb.tolerance)
        assert not eb.estimable[4:].any()
        worst = max(worst, float(np.max(eb.leak[:4] / eb.tolerance)))
    assert 0 < worst < 1


def test_component_above_the_rounding_leak_is_not_estimable(rng):
    """A real component c along a null direction makes the bound arbitrarily large (c² / λ for a null eigenvalue
    λ → 0): a leak above τ is reported unbounded, below τ estimable."""
    p = 4
    Q = random_orthogonal(rng, p)
    lam = np.array([0.0, 1e-3, 0.5, 1.0])
    for c, expected in ((0.0, True), (1e-6, False), (1e-2, False)):
        n = Q[:, 0]
        e = np.zeros(p)
        e[0] = 1.0
        # rotate so that e1 has exactly component c along the null direction
        u = Q[:, 1]
        target = c * n + np.sqrt(1 - c * c) * u
        H = np.eye(p) - 2 * np.outer(target - e, target - e) / np.dot(target - e, target - e)   # H e1 = target
        F = H @ (Q * lam) @ Q.T @ H
        eb = estimable_crlb(F)
        assert eb.estimable[0] == expected, (c, eb.leak[0], eb.tolerance)


def test_near_threshold_retained_eigenvalue_does_not_admit_a_null_parameter():
    """The failure of an rcond-based tolerance (δ / gap → 1 when a retained eigenvalue sits just above δ): with
    eigenvalues (1, 1.2 δ, 0) and θ2 half in the null direction, θ2 must stay unbounded."""
    s = np.sqrt(0.5)
    V = np.array([[1.0, 0, 0], [0, s, s], [0, s, -s]])
    F = (V * np.array([1.0, 1.2 * DEFAULT_RCOND, 0.0])) @ V.T
    eb = estimable_crlb(F)
    assert eb.rank == 2
    np.testing.assert_array_equal(eb.estimable, [True, False, False])
    np.testing.assert_allclose(eb.crlb[0, 0], 1.0, rtol=1e-9)


# --- Monte Carlo: an estimator reaches the pseudo-inverse bound -----------------------------------------------------

def test_monte_carlo_estimator_reaches_the_pseudo_inverse_bound(rng):
    """z = Hθ + w, w ~ N(0, diag σ²), with H of rank 2 on three parameters (θ1, θ2 enter only as θ1 + θ2). The
    weighted minimum-norm least-squares estimate θ̂ = (HᵀR⁻¹H)⁺ HᵀR⁻¹ z is unbiased for the estimable θ3 and
    θ1 + θ2 and efficient (Gauss-Markov): their sample variances over M draws match Uᵀ F⁺ U within the χ²_{M−1}
    interval at 1e-6 two-sided."""
    H = np.array([[1.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 2.0], [2.0, 2.0, -1.0]])
    sigma2 = np.array([0.04, 0.09, 0.25, 0.01])
    theta = np.array([0.3, -1.2, 2.0])
    F = fisher_information(H, sigma2)
    eb = estimable_crlb(F)
    np.testing.assert_array_equal(eb.estimable, [False, False, True])
    M = 20000
    z = H @ theta + rng.standard_normal((M, 4)) * np.sqrt(sigma2)
    est = (np.linalg.pinv(F) @ (H.T / sigma2) @ z.T).T
    lo, hi = stats.chi2.ppf([0.5e-6, 1 - 0.5e-6], M - 1) / (M - 1)
    for U, g_true in ((np.array([0, 0, 1.0]), theta[2]), (np.array([1.0, 1.0, 0]), theta[0] + theta[1])):
        g = est @ U
        bound = float(function_crlb(F, U)[0, 0])
        ratio = np.var(g, ddof=1) / bound
        assert lo < ratio < hi, (U, ratio, lo, hi)
        assert abs(g.mean() - g_true) < 5.3 * np.sqrt(bound / M)
    np.testing.assert_allclose(eb.crlb[2, 2], float(function_crlb(F, [0, 0, 1.0])[0, 0]), rtol=1e-12)


# --- AoA1 with TX1 moving along its own bearing -------------------------------------------------------------------

def test_aoa1_tx1_straight_ahead_bounds_x11_only():
    """AoA1 (000 eq. 12-13, 24) with TX1 straight ahead of RX1 (x11 = 0) moving radially: the bearings of TX1 at
    t and t + Δt do not change under a common shift of y11, y11(t+Δt), so the null vector is (0, 1, 0, 1, 0, 0)/√2.
    x11 and x11(t+Δt) are orthogonal to it: bounded, with the bound a prior on the null direction would give."""
    model = AoA1()
    P = np.array([0.0, 8.0, 0.0, 8.05, 1.6, 8.0])
    var = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-4, 1e-6])
    F = fisher_information(model.jacobian(P), var)
    eb = estimable_crlb(F)
    assert eb.rank == 5
    assert eb.estimable[0] and eb.estimable[2]
    assert not eb.estimable[1] and not eb.estimable[3]
    n = np.array([0, 1.0, 0, 1.0, 0, 0]) / np.sqrt(2)
    np.testing.assert_allclose(F @ n, 0.0, atol=1e-12 * np.abs(F).max())
    for gamma in (1e-3 * F.max(), F.max()):
        C = crlb(F + gamma * np.outer(n, n))
        np.testing.assert_allclose(C[0, 0], eb.crlb[0, 0], rtol=1e-6)
