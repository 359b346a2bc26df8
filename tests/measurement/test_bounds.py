"""Fisher information and CRLB (000 eq. 14-17), rank checks, and the rank claims of 000 Sec. III-B-1 / III-B-4."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from measurement.bounds import (
    DEFAULT_RCOND,
    SingularGeometryError,
    crlb,
    crlb_std,
    estimable_crlb,
    fim_rank,
    fisher_information,
    fused_fisher_information,
    position_crlb_std,
)
from measurement.errors import MeasurementError
from measurement.errors import SingularGeometryError as ErrorsSingular
from measurement.geometry import AoA1, AoA2, PDoA, RToF

SETTINGS = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])


@st.composite
def two_tx(draw, parallel=False):
    """(L, D, tx (2, 2)) as in test_geometry: target 1-30 m ahead, lateral −6..6 m, |ψ| ≤ 40°, L, D in [1, 2.5]."""
    L = draw(st.floats(1.0, 2.5))
    D = draw(st.floats(1.0, 2.5))
    x = draw(st.floats(-6.0, 6.0))
    y = draw(st.floats(1.0, 30.0))
    psi = 0.0 if parallel else draw(st.floats(-math.radians(40), math.radians(40)))
    tx = np.array([[x, y], [x + D * math.cos(psi), y + D * math.sin(psi)]])
    assume(np.min(np.hypot(tx[:, 0, None] - np.array([0.0, L]), tx[:, 1, None])) >= 0.5)
    assume(np.min(tx[:, 1]) >= 0.5)
    return L, D, tx


def is_psd(A, rtol=1e-9):
    w = np.linalg.eigvalsh(0.5 * (A + A.T))
    return bool(w[0] >= -rtol * max(abs(w[-1]), 1e-300))


def test_singular_error_is_reexported():
    assert SingularGeometryError is ErrorsSingular
    assert issubclass(SingularGeometryError, ValueError)


# --- fisher_information -------------------------------------------------------------------------------------------

def test_fisher_information_equals_eq17_sum(rng):
    """F_mm' = Σ_h (1/σ_h²) ∂G_h/∂P_m ∂G_h/∂P_m' (000 eq. 17 without its minus sign), written as a plain sum."""
    for m, p in [(2, 2), (4, 4), (6, 6), (6, 8), (5, 3)]:
        J = rng.normal(size=(m, p))
        var = rng.uniform(0.1, 3.0, size=m)
        F = fisher_information(J, var)
        ref = np.zeros((p, p))
        for a in range(p):
            for b in range(p):
                ref[a, b] = sum(J[h, a] * J[h, b] / var[h] for h in range(m))
        np.testing.assert_allclose(F, ref, rtol=1e-12, atol=1e-14)
        assert np.array_equal(F, F.T)
        assert is_psd(F)


def test_fisher_information_stacks_and_broadcasts(rng):
    J = rng.normal(size=(7, 4, 4))
    var = rng.uniform(0.5, 2.0, size=(7, 4))
    F = fisher_information(J, var)
    assert F.shape == (7, 4, 4)
    for k in range(7):
        np.testing.assert_allclose(F[k], fisher_information(J[k], var[k]), rtol=1e-14)
    Fb = fisher_information(J, var[0])
    for k in range(7):
        np.testing.assert_allclose(Fb[k], fisher_information(J[k], var[0]), rtol=1e-14)


@pytest.mark.parametrize("bad", [0.0, -1e-6, float("nan"), float("inf")])
def test_fisher_information_rejects_bad_variances(bad):
    J = np.eye(3)
    with pytest.raises(MeasurementError, match="variances"):
        fisher_information(J, [1.0, bad, 1.0])


def test_fisher_information_rejects_bad_shapes():
    with pytest.raises(MeasurementError, match="variances must have shape"):
        fisher_information(np.eye(3), [1.0, 1.0])
    with pytest.raises(MeasurementError, match="J must have shape"):
        fisher_information(np.ones(3), [1.0, 1.0, 1.0])
    with pytest.raises(MeasurementError, match="J must be finite"):
        fisher_information(np.array([[1.0, np.nan], [0.0, 1.0]]), [1.0, 1.0])


# --- crlb and the rank rule ---------------------------------------------------------------------------------------

def test_crlb_is_the_inverse(rng):
    A = rng.normal(size=(5, 6, 4))
    F = fisher_information(A, np.ones(6))
    C = crlb(F)
    for k in range(5):
        np.testing.assert_allclose(C[k] @ F[k], np.eye(4), atol=1e-10)
        np.testing.assert_allclose(C[k], np.linalg.inv(F[k]), rtol=1e-9)
        assert np.array_equal(C[k], C[k].T)
    np.testing.assert_allclose(crlb_std(F), np.sqrt(np.diagonal(C, axis1=1, axis2=2)), rtol=1e-15)


def test_crlb_threshold_is_the_documented_condition_number():
    """λ ≤ rcond·λ_max counts as zero (rcond = 1e-12): cond 1e11 is inverted, cond 1e13 is singular of rank 1."""
    assert DEFAULT_RCOND == 1e-12
    np.testing.assert_allclose(crlb(np.diag([1.0, 1e-11])), np.diag([1.0, 1e11]), rtol=1e-12)
    with pytest.raises(SingularGeometryError, match="rank 1 of 2"):
        crlb(np.diag([1.0, 1e-13]))
    with pytest.raises(SingularGeometryError, match="rank 0 of 3"):
        crlb(np.zeros((3, 3)))
    assert fim_rank(np.diag([1.0, 1e-13, 2.0])) == 2
    np.testing.assert_array_equal(fim_rank(np.stack([np.eye(3), np.diag([1.0, 0.0, 0.0])])), [3, 1])


def test_crlb_stacked_reports_the_singular_step():
    F = np.stack([np.eye(2), np.eye(2), np.diag([1.0, 0.0])])
    with pytest.raises(SingularGeometryError, match=r"rank 1 of 2 at step 2 \(1 of 3 steps singular\)"):
        crlb(F)


def test_crlb_rejects_non_fisher_matrices():
    with pytest.raises(MeasurementError, match="symmetric") as info:
        crlb(np.array([[1.0, 0.5], [0.0, 1.0]]))
    assert not isinstance(info.value, SingularGeometryError)
    with pytest.raises(MeasurementError, match="positive semi-definite"):
        crlb(np.diag([1.0, -0.5]))
    with pytest.raises(MeasurementError, match="F must have shape"):
        crlb(np.ones((2, 3)))
    with pytest.raises(MeasurementError, match="F must be finite"):
        crlb(np.array([[1.0, np.nan], [np.nan, 1.0]]))
    with pytest.raises(MeasurementError, match="rcond"):
        crlb(np.eye(2), rcond=0.0)


@pytest.mark.parametrize("shape", [(0, 0), (3, 0, 0)])
@pytest.mark.parametrize("func", [crlb, crlb_std, fim_rank, estimable_crlb, lambda F: fused_fisher_information([F])],
                         ids=["crlb", "crlb_std", "fim_rank", "estimable_crlb", "fused"])
def test_an_empty_fisher_information_is_refused_naming_the_parameter(func, shape):
    # numpy's own reductions fail on p = 0 with an anonymous "zero-size array" ValueError
    with pytest.raises(MeasurementError, match=r"(F|fims\[0\]) must have shape .* p >= 1 parameters, got shape"):
        func(np.zeros(shape))


# --- the two rank claims of 000 ----------------------------------------------------------------------------------

@SETTINGS
@given(two_tx(parallel=True))
def test_pdoa_with_free_tx2_is_rank_two(geom):
    """000 Sec. III-B-1: two range differences cannot fix four coordinates. The 4 × 4 FIM has rank exactly 2
    (the number of observations), so no CRLB; with TX2 = TX1 + (D, 0) the 2 × 2 FIM is full rank."""
    L, D, tx = geom
    model = PDoA(L, D)
    var = np.array([1e-6, 2e-6])
    F4 = fisher_information(model.jacobian_free_tx2(model.expand(tx[0])), var)
    assert F4.shape == (4, 4)
    assert fim_rank(F4) == 2
    with pytest.raises(SingularGeometryError, match="rank 2 of 4"):
        crlb(F4)
    F2 = fisher_information(model.jacobian(tx[0]), var)
    assert fim_rank(F2) == 2
    assert np.all(np.isfinite(crlb(F2)))


@SETTINGS
@given(two_tx())
def test_pdoa_free_tx2_stays_rank_two_for_any_heading(geom):
    """The rank deficiency is counting, not geometry: it holds for non-parallel vehicles too."""
    L, D, tx = geom
    F4 = fisher_information(PDoA(L, D).jacobian_free_tx2(tx.ravel()), [1e-6, 1e-6])
    assert fim_rank(F4) == 2


@st.composite
def aoa1_geometry(draw):
    _, _, tx = draw(two_tx())
    s = draw(st.floats(0.3, 3.0))
    phi = draw(st.floats(-math.pi, math.pi))
    d = s * np.array([math.sin(phi), math.cos(phi)])
    later = tx + d
    assume(np.min(np.hypot(*later.T)) >= 0.5)
    # keep the two bearings of each TX visibly apart, else the full-rank 6 × 6 case is ill-conditioned, not singular
    for j in range(2):
        cross = abs(tx[j, 0] * later[j, 1] - tx[j, 1] * later[j, 0]) / (np.hypot(*tx[j]) * np.hypot(*later[j]))
        assume(cross > 0.02)
    return np.concatenate([tx[0], later[0], tx[1]])


@SETTINGS
@given(aoa1_geometry())
def test_aoa1_with_eight_coordinates_is_rank_six(P):
    """000 Sec. III-B-4: with (x12(t+Δt), y12(t+Δt)) free, θ12(t+Δt) is their only observation and θ12(t) the only
    one of (x12(t), y12(t)): the 8 × 8 FIM has rank 6, its null space spanned by the radial directions of TX2 at
    t and at t + Δt (moving a TX along its bearing line changes no observation). The constant-heading constraint
    ties TX2's translation to TX1's and removes both: the 6 × 6 FIM is full rank."""
    model = AoA1()
    var = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-4])
    P8 = model.expand(P)
    F8 = fisher_information(model.jacobian_extended(P8), var)
    assert fim_rank(F8) == 6
    with pytest.raises(SingularGeometryError, match="rank 6 of 8"):
        crlb(F8)
    for block in (slice(4, 6), slice(6, 8)):
        v = np.zeros(8)
        v[block] = P8[block] / np.hypot(*P8[block])
        assert np.linalg.norm(F8 @ v) <= 1e-10 * np.linalg.norm(F8, 2)
    F6 = fisher_information(model.jacobian(P), var)
    assert fim_rank(F6) == 6
    assert np.all(np.isfinite(crlb(F6)))


@pytest.mark.parametrize("cls", [RToF, AoA2])
def test_tx_on_the_receiver_baseline_is_singular(cls):
    """A TX on the x-axis (y = 0): both range gradients / both bearing gradients are parallel, rank 3 of 4."""
    model = cls(1.6)
    P = np.array([5.0, 0.0, 1.0, 9.0])
    F = fisher_information(model.jacobian(P), np.full(4, 1e-4))
    assert fim_rank(F) == 3
    with pytest.raises(SingularGeometryError, match="rank 3 of 4"):
        crlb(F)


# --- CRLB values against closed forms ------------------------------------------------------------------------------

@SETTINGS
@given(two_tx(), st.floats(1e-3, 1e-1), st.floats(1e-3, 1e-1))
def test_rtof_crlb_closed_form(geom, s1, s2):
    """For one TX seen by two ranges with unit gradients u1, u2 at angle β: F = u1u1ᵀ/σ1² + u2u2ᵀ/σ2²,
    det F = sin²β/(σ1²σ2²), so tr F⁻¹ = tr F / det F = (σ1² + σ2²)/sin²β."""
    L, _, tx = geom
    var = np.array([s1**2, s1**2, s2**2, s2**2])              # d11, d12 (RX1) and d21, d22 (RX2)
    C = crlb(fisher_information(RToF(L).jacobian(tx.ravel()), var))
    for j in range(2):
        u1 = tx[j] / np.hypot(*tx[j])
        u2 = (tx[j] - [L, 0.0]) / np.hypot(*(tx[j] - [L, 0.0]))
        sin2 = (u1[0] * u2[1] - u1[1] * u2[0]) ** 2
        block = C[2 * j:2 * j + 2, 2 * j:2 * j + 2]
        assert np.trace(block) == pytest.approx((s1**2 + s2**2) / sin2, rel=1e-7)
    assert np.all(C[0:2, 2:4] == 0)


@SETTINGS
@given(two_tx(), st.floats(1e-4, 1e-2), st.floats(1e-4, 1e-2))
def test_aoa2_crlb_closed_form(geom, s1, s2):
    """Bearings: ∇θ_i = n_i/ρ_i (n_i ⊥ the line of sight), so tr F⁻¹ = (σ1²ρ1² + σ2²ρ2²)/sin²β per TX."""
    L, _, tx = geom
    var = np.array([s1**2, s1**2, s2**2, s2**2])
    C = crlb(fisher_information(AoA2(L).jacobian(tx.ravel()), var))
    for j in range(2):
        r1, r2 = tx[j], tx[j] - [L, 0.0]
        rho1, rho2 = np.hypot(*r1), np.hypot(*r2)
        sin2 = ((r1[0] * r2[1] - r1[1] * r2[0]) / (rho1 * rho2)) ** 2
        block = C[2 * j:2 * j + 2, 2 * j:2 * j + 2]
        assert np.trace(block) == pytest.approx((s1**2 * rho1**2 + s2**2 * rho2**2) / sin2, rel=1e-7)


@SETTINGS
@given(two_tx(), st.floats(0.1, 10.0))
def test_position_crlb_std_scales_with_sigma(geom, k):
    L, D, tx = geom
    for model, P, var in [(RToF(L), tx.ravel(), np.full(4, 1e-4)), (AoA2(L), tx.ravel(), np.full(4, 1e-6)),
                          (PDoA(L, D), tx[0], np.full(2, 1e-6))]:
        s = position_crlb_std(model, P, var)
        np.testing.assert_allclose(position_crlb_std(model, P, var * k * k), k * s, rtol=1e-9)
        stacked = position_crlb_std(model, np.stack([P, P]), np.stack([var, var * 4]))
        np.testing.assert_allclose(stacked, [s, 2 * s], rtol=1e-9)


def test_pdoa_bound_grows_with_range():
    """Straight ahead, the range differences flatten with distance: √CRLB of y11 grows with y11."""
    model = PDoA(1.6, 1.6)
    P = np.array([[0.0, y] for y in (3.0, 6.0, 12.0, 24.0)])
    s = position_crlb_std(model, P, np.full(2, 1e-6))
    assert np.all(np.diff(s[:, 1]) > 0)


# --- fusion ------------------------------------------------------------------------------------------------------

@SETTINGS
@given(two_tx(), st.floats(1e-3, 5e-2), st.floats(1e-4, 5e-3))
def test_fusion_bound_is_below_each_method(geom, sd, sa):
    """F_sum − F_k is PSD, so CRLB_k − CRLB_sum is PSD and every diagonal entry of the fused bound is smaller."""
    L, _, tx = geom
    P = tx.ravel()
    F_r = fisher_information(RToF(L).jacobian(P), np.full(4, sd**2))
    F_a = fisher_information(AoA2(L).jacobian(P), np.full(4, sa**2))
    F = fused_fisher_information([F_r, F_a])
    np.testing.assert_allclose(F, F_r + F_a, rtol=1e-15)
    C = crlb(F)
    for Fk in (F_r, F_a):
        assert is_psd(F - Fk)
        Ck = crlb(Fk)
        assert is_psd(Ck - C, rtol=1e-7)
        assert np.all(np.diag(C) <= np.diag(Ck) * (1 + 1e-9))


def test_fusion_adds_the_missing_direction():
    """A TX on the baseline (y = 0) is singular for RToF alone and for AoA2 alone (rank 3 of 4), but ranges constrain
    along the line of sight and bearings across it, so the fused FIM is full rank. PDoA with TX2 free (rank 2)
    fused with RToF (rank 4) is full rank too."""
    P = np.array([5.0, 0.0, 1.0, 9.0])
    F_r = fisher_information(RToF(1.6).jacobian(P), np.full(4, 1e-4))
    F_a = fisher_information(AoA2(1.6).jacobian(P), np.full(4, 1e-6))
    assert fim_rank(F_r) == 3 and fim_rank(F_a) == 3
    assert fim_rank(fused_fisher_information([F_r, F_a])) == 4
    P4 = np.array([0.3, 8.0, 1.9, 8.0])
    F = fused_fisher_information([fisher_information(PDoA(1.6, 1.6).jacobian_free_tx2(P4), np.full(2, 1e-6)),
                                  fisher_information(RToF(1.6).jacobian(P4), np.full(4, 1e-4))])
    assert fim_rank(F) == 4


def test_fusion_rejects_mismatched_parameter_vectors():
    with pytest.raises(MeasurementError, match="same shape"):
        fused_fisher_information([np.eye(2), np.eye(4)])
    with pytest.raises(MeasurementError, match="empty"):
        fused_fisher_information([])
    with pytest.raises(MeasurementError, match=r"fims\[1\] must be symmetric"):
        fused_fisher_information([np.eye(2), np.array([[1.0, 1.0], [0.0, 1.0]])])


def test_stacked_scenario_bound_has_no_loop_and_matches_steps():
    """A whole scenario at once: (n, p) parameters → (n, p) √CRLB equal to per-step evaluation."""
    model = AoA1()
    t = np.linspace(0.0, 1.0, 50)
    P = np.stack([0.3 + 0 * t, 8.0 + t, 0.8 + 0 * t, 7.5 + t, 1.9 + 0 * t, 8.0 + t], axis=1)
    var = np.array([1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-4])
    s = position_crlb_std(model, P, var)
    assert s.shape == (50, 6)
    for k in (0, 17, 49):
        np.testing.assert_allclose(s[k], position_crlb_std(model, P[k], var), rtol=1e-12)
