"""Two-step position fix (000 Fig. 2): exact on noise-free data, and attaining the CRLB at moderate noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from measurement.bounds import crlb, fisher_information
from measurement.errors import MeasurementError
from measurement.estimators import PositionFix, initial_guess, position_fix, position_fixes
from measurement.geometry import AoA1, AoA2, PDoA, RToF

L = D = 1.6

# Noise small enough for G to be locally linear over the noise spread (the CRLB is attainable only then):
# checked with 20000 draws per geometry, where the variance ratio stayed within ±2.1 % of 1 and |bias| < 0.02 σ.
# The second-order bias grows ∝ σ; AoA1 (long range, short relative-displacement baseline) departs first: with
# twice the AoA1 noise below, its 15 m geometry (√CRLB ≈ 0.35 m) had |bias| ≈ 0.04 σ, which 8000 draws resolve.
SIGMA_RANGE = 2e-3       # [m], RToF ranges
SIGMA_DIFF = 0.5e-3      # [m], PDoA range differences
SIGMA_ANGLE = 0.5e-3     # [rad], AoA2 bearings
SIGMA_AOA1_ANGLE = 0.25e-3   # [rad], AoA1 bearings
SIGMA_ALPHA = 0.5e-3     # [rad], AoA1 relative heading
SIGMA_DTR = 2.5e-3       # [m], AoA1 travelled distance

# target 5-15 m ahead: (TX1, relative heading ψ [deg], AoA1 relative displacement over Δt [m])
GEOMETRIES = [((-0.5, 5.0), 10.0, (0.8, -1.0)),
              ((1.0, 10.0), 0.0, (-1.2, 0.5)),
              ((-3.0, 15.0), -20.0, (0.0, -2.0))]   # d_x = 0, d_y < 0: α = π, on the branch cut


def tx_pair(xy, psi_deg):
    psi = math.radians(psi_deg)
    x, y = xy
    return np.array([[x, y], [x + D * math.cos(psi), y + D * math.sin(psi)]])


def case(method, geometry):
    """(model, true P, variances) of ``method`` at one of GEOMETRIES."""
    xy, psi, d = geometry
    tx = tx_pair(xy, psi)
    if method == "rtof":
        return RToF(L), tx.ravel(), np.full(4, SIGMA_RANGE**2)
    if method == "aoa2":
        return AoA2(L), tx.ravel(), np.full(4, SIGMA_ANGLE**2)
    if method == "pdoa":
        return PDoA(L, D), tx_pair(xy, 0.0)[0], np.full(2, SIGMA_DIFF**2)
    if method == "aoa1":
        var = np.array([SIGMA_AOA1_ANGLE**2] * 4 + [SIGMA_ALPHA**2, SIGMA_DTR**2])
        return AoA1(), np.concatenate([tx[0], tx[0] + d, tx[1]]), var
    raise KeyError(method)


METHODS = ("rtof", "aoa2", "pdoa", "aoa1")


def draw_observations(model, P, var, M, rng):
    z = model.h(P) + rng.standard_normal((M, len(var))) * np.sqrt(var)
    ang = np.asarray(model.angular)
    z[:, ang] = np.angle(np.exp(1j * z[:, ang]))             # measured angles live in (−π, π]
    return z


def check_attains_crlb(method, geometry, M, rng):
    """Sample covariance of P̂ against the CRLB, with tolerances from the sampling distributions only.

    * each diagonal entry: (M − 1) s²/σ² ~ χ²_{M−1} if var(P̂) = CRLB; two-sided level 2·Φ(−4) (a ±4σ band);
    * each mean error: |ē| ≤ 4 √(CRLB_mm / M);
    * all entries together: Σ_k e_kᵀ CRLB⁻¹ e_k ~ χ²_{M p} (checks the off-diagonal terms as well).
    """
    model, P, var = case(method, geometry)
    z = draw_observations(model, P, var, M, rng)
    fixes = position_fixes(model, z, var)
    assert fixes.success.all(), f"{int((~fixes.success).sum())} of {M} fixes failed"
    e = fixes.P_hat - P
    C = crlb(fisher_information(model.jacobian(P), var))
    alpha = 2.0 * stats.norm.sf(4.0)
    lo, hi = stats.chi2.ppf([alpha / 2, 1 - alpha / 2], M - 1)
    ratio = (M - 1) * np.var(e, axis=0, ddof=1) / np.diag(C)
    names = model.parameter_names
    assert np.all((ratio > lo) & (ratio < hi)), (
        f"{method}: var(P̂)/CRLB = {dict(zip(names, np.round(ratio / (M - 1), 4).tolist()))}, band "
        f"[{lo / (M - 1):.4f}, {hi / (M - 1):.4f}]")
    bias = e.mean(axis=0) / np.sqrt(np.diag(C) / M)
    assert np.all(np.abs(bias) < 4.0), f"{method}: bias / (σ/√M) = {dict(zip(names, np.round(bias, 2).tolist()))}"
    p = len(P)
    nees = np.einsum("ki,ij,kj->", e, np.linalg.inv(C), e)
    lo, hi = stats.chi2.ppf([alpha / 2, 1 - alpha / 2], M * p)
    assert lo < nees < hi, f"{method}: Σ NEES = {nees:.1f}, band [{lo:.1f}, {hi:.1f}] (M p = {M * p})"
    # the covariance returned with each fix is the CRLB at P̂ (≈ the CRLB at P for small errors)
    np.testing.assert_allclose(fixes.cov.mean(axis=0), C, rtol=0.05, atol=1e-3 * np.max(np.abs(C)))


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("geometry", GEOMETRIES[:2], ids=["5m", "10m"])
def test_position_fix_attains_crlb(method, geometry, rng):
    check_attains_crlb(method, geometry, 2000, rng)


@pytest.mark.slow
@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("geometry", GEOMETRIES, ids=["5m", "10m", "15m"])
def test_position_fix_attains_crlb_large_sample(method, geometry, rng):
    check_attains_crlb(method, geometry, 8000, rng)


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("geometry", GEOMETRIES, ids=["5m", "10m", "15m"])
def test_noise_free_fix_is_exact(method, geometry):
    model, P, var = case(method, geometry)
    fix = position_fix(model, model.h(P), var)
    assert isinstance(fix, PositionFix) and fix.success
    np.testing.assert_allclose(fix.P_hat, P, atol=1e-8)
    np.testing.assert_allclose(fix.cov, crlb(fisher_information(model.jacobian(P), var)), rtol=1e-6)
    P_hat, cov, success = fix                                       # the contract's (P_hat, cov, success)
    assert success and P_hat.shape == P.shape and cov.shape == (len(P), len(P))


@pytest.mark.parametrize("method", ["rtof", "aoa2", "aoa1"])
def test_initial_guess_is_exact_without_noise(method):
    for geometry in GEOMETRIES:
        model, P, _ = case(method, geometry)
        np.testing.assert_allclose(initial_guess(model, model.h(P)), P, atol=1e-9)


def test_pdoa_initial_guess_is_far_field():
    """The PDoA start uses cos θ ≈ −Δd/D; its error falls with range (the neglected term is O(D³/d²))."""
    model = PDoA(L, D)
    errs = []
    for y in (5.0, 10.0, 20.0, 40.0):
        P = np.array([1.0, y])
        errs.append(np.linalg.norm(initial_guess(model, model.h(P)) - P))
    assert np.all(np.diff(errs) < 0)
    assert errs[-1] < 0.05 * 40.0


def test_angles_are_wrapped_in_the_residual():
    """z and z + 2π in every angle give the same fix; a TX near θ = ±π (far left, on the baseline side) works."""
    model, P, var = case("aoa1", GEOMETRIES[2])
    z = model.h(P)
    shifted = z.copy()
    ang = np.asarray(model.angular)
    shifted[ang] += 2 * math.pi
    np.testing.assert_allclose(position_fix(model, shifted, var, P0=P + 0.05).P_hat, P, atol=1e-8)
    model = AoA2(L)
    P = np.array([-12.0, 0.3, -10.4, 0.3])
    z = model.h(P)
    z_other_side = z.copy()
    z_other_side[0] -= 2 * math.pi
    fix = position_fix(model, z_other_side, np.full(4, 1e-6), P0=P + np.array([0.5, 0.4, 0.5, 0.4]))
    assert fix.success
    np.testing.assert_allclose(fix.P_hat, P, atol=1e-7)


def test_batch_equals_single_fixes(rng):
    model, P, var = case("rtof", GEOMETRIES[1])
    z = draw_observations(model, P, var, 5, rng)
    batch = position_fixes(model, z, var)
    for k in range(5):
        single = position_fix(model, z[k], var)
        np.testing.assert_allclose(batch.P_hat[k], single.P_hat, rtol=1e-14)
        np.testing.assert_allclose(batch.cov[k], single.cov, rtol=1e-14)
    assert batch.P_hat.shape == (5, 4) and batch.cov.shape == (5, 4, 4) and batch.success.shape == (5,)


def test_singular_geometry_is_reported_not_a_number():
    """A TX on the receiver baseline has no finite CRLB: the fix says so (success False, NaN covariance)."""
    model = RToF(L)
    P = np.array([5.0, 0.0, 1.0, 9.0])
    fix = position_fix(model, model.h(P), np.full(4, 1e-6), P0=P)
    assert not fix.success
    assert np.all(np.isnan(fix.cov))


def test_failed_initial_guess_raises_single_and_is_flagged_in_batch():
    model = AoA2(L)
    z = np.array([0.3, 0.3, 0.2, 0.2])     # bearings from RX2 smaller than from RX1: the rays diverge
    with pytest.raises(MeasurementError, match="pass P0"):
        position_fix(model, z, np.full(4, 1e-6))
    batch = position_fixes(model, np.stack([z, AoA2(L).h([0.3, 8.0, 1.9, 8.0])]), np.full(4, 1e-6))
    np.testing.assert_array_equal(batch.success, [False, True])
    assert np.all(np.isnan(batch.P_hat[0]))


def test_bad_input_raises():
    model, P, var = case("rtof", GEOMETRIES[0])
    z = model.h(P)
    with pytest.raises(MeasurementError, match="z must have shape"):
        position_fix(model, z[:3], var)
    with pytest.raises(MeasurementError, match="z must be finite"):
        position_fix(model, np.array([np.nan, 1.0, 1.0, 1.0]), var)
    for bad in (0.0, -1e-6, np.nan):
        with pytest.raises(MeasurementError, match="variances"):
            position_fix(model, z, np.array([1e-6, bad, 1e-6, 1e-6]))
    with pytest.raises(MeasurementError, match="variances must have shape"):
        position_fix(model, z, var[:2])
    with pytest.raises(MeasurementError, match="P0 must have shape"):
        position_fix(model, z, var, P0=P[:2])
    with pytest.raises(MeasurementError, match="P0 must be finite"):
        position_fix(model, z, var, P0=np.full(4, np.nan))
    with pytest.raises(MeasurementError, match="Z must have shape"):
        position_fixes(model, z, var)
    with pytest.raises(MeasurementError, match="variances"):
        position_fixes(model, z[None], np.zeros(4))

    class Custom:
        parameter_names = ("x",)
        observation_names = ("g",)
        angular = (False,)

        def h(self, P):
            return np.asarray(P, dtype=float)

        def jacobian(self, P):
            return np.eye(1)

    with pytest.raises(MeasurementError, match="pass P0"):
        position_fix(Custom(), [1.0], [1.0])

    class Underdetermined(Custom):
        parameter_names = ("x", "y")

    with pytest.raises(MeasurementError, match="at least as many observations"):
        position_fix(Underdetermined(), [1.0], [1.0], P0=[0.0, 0.0])
    fix = position_fix(Custom(), [1.0], [4.0], P0=[0.0])
    assert fix.success and fix.P_hat[0] == pytest.approx(1.0) and fix.cov[0, 0] == pytest.approx(4.0)


def test_initial_guess_is_the_models_own():
    """The estimator asks the model for its closed form (no list of known model classes): a user's model with an
    ``initial_guess`` gets it called, one without is refused with a pointer to P0."""
    class Ranges(RToF):
        def initial_guess(self, z):
            return np.full(4, 7.0)

    model = Ranges(1.6)
    np.testing.assert_array_equal(initial_guess(model, model.h(np.array([0.5, 8.0, 2.0, 8.0]))), np.full(4, 7.0))

    class Bare:
        observation_names = ("d",)

    with pytest.raises(MeasurementError, match="pass P0"):
        initial_guess(Bare(), [1.0])
