"""Track initiation with precise nonlinear bearings (the plano-convex lens QRX of 000 ref. [9]): the second-order
(linearisation) error that decides initiation, the consistency of the position fix and of the initiated state, and
the matched ``platoon`` AoA2 runs whose first updates were gated before."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.stats import chi2

import scenarios
from measurement.estimators import position_fix
from measurement.geometry import AoA2
from measurement.link import link_geometry
from measurement.presets import vehicle_preset
from measurement.procedures import get_procedure
from measurement.procedures.base import residual
from tracking import StudyConfig, run_study
from tracking.filters.initiation import FixInitiator, iterated_update, second_order_moments
from tracking.methods.observation import observation_function
from tracking.models.vehicle import state_error, state_from_scenario
from tracking.studies.config import DEFAULT_INITIAL_SIGMA
from tracking.studies.variances import VarianceCache

CACHE = VarianceCache()


class Quadratic:
    """h_j(x) = ½ xᵀ A_j x + g_jᵀ x (non-angular): its second-order term is exact."""

    def __init__(self, A, g):
        self.A, self.g = A, g
        self.angular = np.zeros(len(A), dtype=bool)

    def h_batch(self, X, offset=None):
        return 0.5 * np.einsum("ni,jil,nl->nj", X, self.A, X) + X @ self.g.T


class Bearing:
    """θ = atan2(y − y_r, x − x_r) of a point at the first two state entries (angular)."""

    angular = np.array([True])

    def h_batch(self, X, offset=None):
        return np.arctan2(X[:, 1], X[:, 0])[:, None]


def test_second_order_moments_are_exact_for_a_quadratic(rng):
    """b_j = ½ tr(A_j P), v_j = ½ tr((A_j P)²) in closed form (symmetric indefinite A_j, full P)."""
    n, m = 5, 3
    A = rng.standard_normal((m, n, n))
    A = A + A.transpose(0, 2, 1)
    g = rng.standard_normal((m, n))
    B = rng.standard_normal((n, n))
    P = B @ B.T + 0.1 * np.eye(n)
    x = rng.standard_normal(n)
    b, v = second_order_moments(Quadratic(A, g), x, P)
    AP = A @ P
    assert np.allclose(b, 0.5 * np.trace(AP, axis1=1, axis2=2), rtol=1e-9, atol=1e-12)
    assert np.allclose(v, 0.5 * np.einsum("jil,jli->j", AP, AP), rtol=1e-9, atol=1e-12)


def test_a_bearing_has_no_mean_second_order_error_but_an_rms_of_sigma2_over_r2(rng):
    """atan2 is harmonic: with P = σ² I its b vanishes while the realised linearisation error
    θ(x + e) − θ(x) − ∇θ e has RMS σ²/r² (Hessian eigenvalues ±1/r²): the closed form, and a Monte Carlo of the
    realised error (tolerance: 5 standard errors of the sample's mean square)."""
    r, sigma = 5.0, 0.1
    x = np.array([r * np.cos(1.2), r * np.sin(1.2)])
    b, v = second_order_moments(Bearing(), x, sigma**2 * np.eye(2))
    rms = sigma**2 / r**2
    assert abs(b[0]) < 1e-3 * rms                 # the fourth-order remainder of the differences: (σ/r)²
    assert np.sqrt(v[0]) == pytest.approx(rms, rel=1e-3)
    e = sigma * rng.standard_normal((40000, 2))
    grad = np.array([-x[1], x[0]]) / r**2
    lin = np.arctan2(x[1] + e[:, 1], x[0] + e[:, 0]) - np.arctan2(x[1], x[0]) - e @ grad
    sq = lin**2
    assert abs(sq.mean() - v[0]) < 5 * sq.std() / np.sqrt(sq.size)


def _platoon_steps(steps):
    scn = scenarios.get("platoon")
    k = np.asarray(steps)
    link = link_geometry(scn.t[k], scn.tx[k], scn.relative_heading[k], scn.L, scn.ego_step_distance[k],
                         scn.target_step_distance[k])
    return scn, k, link


def _lens_variances(proc, link, params, rng, trials=4000):
    draws = proc.sample(link, params, rng, trials)
    return np.var(residual(proc, draws, proc.truth(link)[:, None, :]), axis=1, ddof=1)


def test_position_fix_covariance_is_consistent_with_the_lens(rng):
    """The fix's covariance, the CRLB at P̂ (:func:`measurement.estimators.position_fix`), is the covariance of the
    fix of the lens QRX's bearings: NEES of M = 400 fixes at 5, 11.5 and 18 m in ``platoon`` (low noise) inside
    the two-sided 99.9 % interval of M · ANEES ~ χ²(4 M)."""
    params = vehicle_preset("low")
    proc = get_procedure("aoa2", qrx="planoconvex")
    scn, k, link = _platoon_steps([0, 600, 1200])
    var = _lens_variances(proc, link, params, rng)
    M = 400
    z = proc.sample(link, params, rng, M)
    model = AoA2(scn.L)
    lo, hi = chi2.ppf([0.0005, 0.9995], 4 * M) / M
    for i in range(k.size):
        truth = scn.tx[k[i]].ravel()
        nees = []
        for j in range(M):
            fix = position_fix(model, z[i, j], var[i])
            d = fix.P_hat - truth
            nees.append(d @ np.linalg.solve(fix.cov, d))
        assert lo <= np.mean(nees) <= hi, (k[i], np.mean(nees), lo, hi)


@pytest.mark.parametrize("step", [0, 600])
def test_initiated_state_is_consistent_with_the_lens(rng, step):
    """The initiated state from the default prior N(x, diag(initial_sigma²)) and one lens AoA2 measurement at
    5 m (where the rule initiates: η > 1) and 11.5 m (η ≈ 0.3; initiated here with ``max_error`` → 0 to test the
    update itself): NEES of the 6-entry state over M = 300 draws (prior error and measurement) inside the
    two-sided 99.9 % interval of χ²(6 M) / M."""
    params = vehicle_preset("low")
    proc = get_procedure("aoa2", qrx="planoconvex")
    scn, k, link = _platoon_steps([step])
    var = _lens_variances(proc, link, params, rng)[0]
    obs = observation_function("aoa2", scn.L, scn.D, 1.0 / scn.rate_hz)
    sigma = np.asarray(DEFAULT_INITIAL_SIGMA)
    init = FixInitiator(obs, divergence_sigma=10 * sigma, max_error=1e-12)
    rule = FixInitiator(obs, divergence_sigma=10 * sigma)
    P0 = np.diag(sigma**2)
    x_true = state_from_scenario(scn)[step]
    M = 300
    z = proc.sample(link, params, rng, M)[0]
    usable = np.ones(4, dtype=bool)
    nees = []
    for j in range(M):
        x0 = x_true + sigma * rng.standard_normal(6)
        assert (rule.linearisation_error(x0, P0, var, usable) > 1.0) == (step == 0)
        x, P = init(0, x0, P0, z[j], var, usable, False)
        e = state_error(x_true[None, :], x[None, :])[0]
        nees.append(e @ np.linalg.solve(P, e))
    lo, hi = chi2.ppf([0.0005, 0.9995], 6 * M) / M
    assert lo <= np.mean(nees) <= hi, (np.mean(nees), lo, hi)


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_matched_platoon_lens_aoa2_starts_from_the_fix(kind):
    """Matched ``platoon`` AoA2 with the lens QRX (K = 277, seeds 0-3, 1 s): every track starts from the fix
    (η ≈ 6-7 from the 10 cm prior), no update is gated and no run diverges. With η from the mean b alone
    (η ≈ 0.9) two of the four EKF and UKF runs had their first updates gated and were re-initialised after 20
    rejections."""
    cfg = StudyConfig(method="aoa2", truth="matched", trials=277, qrx="planoconvex", duration=1.0, filter=kind)
    for seed in range(4):
        r = run_study(cfg, seed, cache=CACHE)
        assert r.reinitialised[0] and r.reinitialised.sum() == 1, seed
        assert r.n_gated == 0 and not r.diverged, (seed, r.n_gated, r.divergence_reason)


class Linear:
    """h(x) = H x (non-angular), with the interface of an observation function."""

    def __init__(self, H):
        self.H = H
        self.angular = np.zeros(H.shape[0], dtype=bool)

    def h_and_jacobian(self, x, offset=None):
        return self.H @ x, self.H


class Bearings:
    """Bearings θ_i = atan2(y − y_i, x − x_i) of the point (x, y) = state[:2] from receivers at ``rx`` (k, 2)."""

    def __init__(self, rx):
        self.rx = np.asarray(rx, dtype=float)
        self.angular = np.ones(len(rx), dtype=bool)

    def h_and_jacobian(self, x, offset=None):
        d = x[:2] - self.rx
        r2 = np.sum(d * d, axis=1)
        H = np.zeros((len(self.rx), x.size))
        H[:, 0], H[:, 1] = -d[:, 1] / r2, d[:, 0] / r2
        return np.arctan2(d[:, 1], d[:, 0]), H


def test_iterated_update_is_the_kalman_update_for_a_linear_h(rng):
    """For h = H x: the Kalman update in closed form, and the MAP cost at it is the NIS νᵀ S⁻¹ ν."""
    H = rng.standard_normal((3, 4))
    x, P = rng.standard_normal(4), np.diag([1.0, 2.0, 3.0, 4.0])
    var = np.array([0.1, 0.2, 0.3])
    z = rng.standard_normal(3)
    xn, Pn, J = iterated_update(Linear(H), x, P, z, var, np.ones(3, dtype=bool))
    S = H @ P @ H.T + np.diag(var)
    K = P @ H.T @ np.linalg.inv(S)
    nu = z - H @ x
    assert np.allclose(xn, x + K @ nu) and np.allclose(Pn, (np.eye(4) - K @ H) @ P)
    assert J == pytest.approx(nu @ np.linalg.solve(S, nu), rel=1e-9)


def test_iterated_update_finds_the_map_of_precise_bearings(rng):
    """Two bearings of 65 µrad (the lens QRX at 5 m) and a 10 cm prior: the Gauss-Newton MAP equals a direct
    minimisation of J (scipy, Nelder-Mead from the truth), where one EKF step misses it by many posterior σ."""
    obs = Bearings([[0.0, 0.0], [1.6, 0.0]])
    truth = np.array([0.3, 5.0, 0.0])
    P = np.diag([0.01, 0.01, 1.0])
    var = np.full(2, 65e-6**2)
    x0 = truth + np.array([0.1, -0.1, 0.0])
    z = obs.h_and_jacobian(truth)[0] + 65e-6 * rng.standard_normal(2)
    use = np.ones(2, dtype=bool)
    xn, Pn, J = iterated_update(obs, x0, P, z, var, use)

    def cost(p):
        x = np.array([p[0], p[1], x0[2]])
        r = z - obs.h_and_jacobian(x)[0]
        return float(np.sum((x - x0)[:2] ** 2 / 0.01) + np.sum(r * r / var))

    ref = minimize(cost, truth[:2], method="Nelder-Mead", options=dict(xatol=1e-10, fatol=1e-12, maxiter=4000))
    sd = np.sqrt(np.diag(Pn)[:2])
    assert np.all(np.abs(xn[:2] - ref.x) < 1e-3 * sd) and J == pytest.approx(ref.fun, rel=1e-6, abs=1e-9)
    ekf = iterated_update(obs, x0, P, z, var, use, iterations=1)[0]       # one step: the EKF update
    assert np.max(np.abs(ekf[:2] - ref.x) / sd) > 3.0
