"""The EKF / UKF adapter over filterpy: equality with filterpy and with the linear Kalman filter, missing data,
gating, angle wrapping, the UKF square-root fallback and divergence detection."""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter
from scipy.stats import chi2

from tracking.errors import TrackingError
from tracking.filters.filterpy_adapter import FilterpyEKF, FilterpyUKF
from tracking.filters.loop import run_filter
from tracking.filters.numerics import RobustSqrt, gate_thresholds, nis_divergence, repair_covariance
from tracking.filters.protocol import FilterConfig
from tracking.filters.registry import filter_names
from tracking.methods.observation import observation_function
from tracking.methods.spec import MethodSpec
from tracking.methods.vehicle import pdoa_parameters
from tracking.models.vehicle import IPSI, NX, ProcessModel, sample_trajectory

L = D = 1.6
P0 = np.diag([0.1, 0.1, 0.3, 0.3, 0.02, 0.01]) ** 2
X0 = np.array([0.2, 8.0, 0.1, 1.5, 0.02, 0.0])


@dataclass(frozen=True)
class PositionModel:
    """A linear stand-in observation model: G(P) = A P (a direct, noisy position fix)."""

    A: np.ndarray
    parameter_names = ("x11", "y11")
    observation_names = ("zx", "zy", "zs")
    angular = (False, False, False)

    def h(self, P):
        return np.asarray(P) @ self.A.T

    def jacobian(self, P):
        P = np.asarray(P)
        return np.broadcast_to(self.A, P.shape[:-1] + self.A.shape).copy()


A = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]])
LINEAR = MappingProxyType({"pos": MethodSpec("pos", lambda L, D: PositionModel(A), lambda: None, pdoa_parameters)})


def linear_problem(rng, n=300, kind="ekf"):
    process = ProcessModel(q_long=0.5, q_lat=0.2, q_yaw=1e-3)
    obs = observation_function("pos", L, D, process.dt, registry=LINEAR)
    X = sample_trajectory(X0, n, rng, process)
    sd = np.tile([0.05, 0.08, 0.1], (n, 1)) * (1 + 0.5 * np.sin(np.arange(n) / 20))[:, None]   # time-varying R
    z = X[:, :2] @ A.T + sd * rng.standard_normal((n, 3))
    return process, obs, X, z, sd**2


def kalman_reference(process, z, var, skip=()):
    kf = KalmanFilter(dim_x=NX, dim_z=3)
    kf.x, kf.P, kf.F, kf.Q = X0.copy(), P0.copy(), process.F, process.Q
    kf.H = np.zeros((3, NX))
    kf.H[:, :2] = A
    xs, Ps = [], []
    for k in range(z.shape[0]):
        if k:
            kf.predict()
        if k not in skip:
            kf.update(z[k], R=np.diag(var[k]))
        xs.append(kf.x.copy())
        Ps.append(kf.P.copy())
    return np.array(xs), np.array(Ps)


# every registered tracker but the IMM, whose modes differ in Q: a mixture of Kalman filters, not one
SINGLE_MODEL = tuple(k for k in filter_names() if k != "imm")


@pytest.mark.parametrize("kind", SINGLE_MODEL)
def test_linear_model_equals_kalman_filter(rng, kind):
    """On a linear-Gaussian model every single-model filter is the Kalman filter: the EKF and IEKF by construction,
    the UKF because the UT is exact for linear maps, the GSF's components all equal it, the particle filter's
    regression moments are exact there for any sample."""
    process, obs, X, z, var = linear_problem(rng)
    z[40] = np.nan                                           # a missing measurement: predict-only step
    out = run_filter(obs, process, FilterConfig(kind=kind, gate_probability=None), X0, P0, z, var)
    xs, Ps = kalman_reference(process, z, var, skip={40})
    tol = 1e-12 if kind == "ekf" else 1e-9
    np.testing.assert_allclose(out.x, xs, rtol=0, atol=tol * 10)
    np.testing.assert_allclose(out.P, Ps, rtol=tol, atol=tol * np.abs(Ps).max())
    assert not out.updated[40] and np.isnan(out.nis[40]) and out.nis_dof[40] == 0
    assert out.n_updates == z.shape[0] - 1


def bare_ekf(obs, process, z, var):
    f = ExtendedKalmanFilter(NX, obs.n_obs)
    f.x, f.P, f.F, f.Q = X0.copy(), P0.copy(), process.F, process.Q
    xs = []
    for k in range(z.shape[0]):
        if k:
            f.predict()
        f.update(z[k], lambda s: obs.h_and_jacobian(s)[1], lambda s: obs.h_and_jacobian(s)[0], R=np.diag(var[k]),
                 residual=obs.residual)
        xs.append((f.x.copy(), f.P.copy(), float(f.y @ f.SI @ f.y)))
    return xs


def bare_ukf(obs, process, z, var):
    points = MerweScaledSigmaPoints(NX, alpha=1.0, beta=2.0, kappa=0.0)
    F = process.F
    f = UnscentedKalmanFilter(NX, obs.n_obs, process.dt, hx=lambda s: obs.h(s), fx=lambda s, dt: F @ s,
                              points=points, residual_z=obs.residual)
    f.x, f.P, f.Q = X0.copy(), P0.copy(), process.Q
    f.sigmas_f = points.sigma_points(f.x, f.P)
    xs = []
    for k in range(z.shape[0]):
        if k:
            f.predict()
        f.update(z[k], R=np.diag(var[k]))
        xs.append((f.x.copy(), f.P.copy(), float(f.y @ f.SI @ f.y)))
    return xs


@pytest.mark.parametrize("method", ["rtof", "aoa2", "aoa1", "rtof+aoa2"])
@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_adapter_reproduces_bare_filterpy(rng, method, kind):
    """Same numbers as filterpy used directly (its own loops, scipy Cholesky, default UT) on nonlinear models."""
    process = ProcessModel(q_long=0.5, q_lat=0.05, q_yaw=1e-3)
    obs = observation_function(method, L, D, process.dt)
    n = 120
    X = sample_trajectory(X0, n, rng, process)
    var = np.tile(np.where(obs.angular, 1e-3, 0.02) ** 2, (n, 1))
    z = obs.h(X) + np.sqrt(var) * rng.standard_normal(var.shape)
    out = run_filter(obs, process, FilterConfig(kind=kind, gate_probability=None), X0, P0, z, var)
    ref = bare_ekf(obs, process, z, var) if kind == "ekf" else bare_ukf(obs, process, z, var)
    np.testing.assert_allclose(out.x, np.array([r[0] for r in ref]), rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(out.P, np.array([r[1] for r in ref]), rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(out.nis, np.array([r[2] for r in ref]), rtol=1e-7, atol=1e-9)


@pytest.mark.parametrize("kind", filter_names())
def test_partial_fusion_step_uses_the_valid_member(rng, kind):
    """A fusion step where one member is missing updates with the other member exactly as that member alone (every
    registered tracker)."""
    process = ProcessModel()
    fused = observation_function("rtof+aoa2", L, D, process.dt)
    rtof = observation_function("rtof", L, D, process.dt)
    n = 30
    X = sample_trajectory(X0, n, rng, process)
    var = np.tile(np.where(fused.angular, 1e-3, 0.02) ** 2, (n, 1))
    z = fused.h(X) + np.sqrt(var) * rng.standard_normal(var.shape)
    z[:, 4:] = np.nan                                        # AoA2 never valid
    cfg = FilterConfig(kind=kind, gate_probability=None)
    a = run_filter(fused, process, cfg, X0, P0, z, var)
    b = run_filter(rtof, process, cfg, X0, P0, z[:, :4], var[:, :4])
    np.testing.assert_allclose(a.x, b.x, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.nis, b.nis, rtol=1e-10)
    np.testing.assert_array_equal(a.nis_dof, np.full(n, 4))
    assert np.all(np.isnan(a.innovation[:, 4:])) and np.all(np.isfinite(a.innovation[:, :4]))


@pytest.mark.parametrize("kind", filter_names())
def test_gating_rejects_an_outlier_and_counts_it(rng, kind):
    process, obs, X, z, var = linear_problem(rng, n=100)
    z[50] += 40 * np.sqrt(var[50])
    gated = run_filter(obs, process, FilterConfig(kind=kind, gate_probability=0.999), X0, P0, z, var)
    assert gated.gated[50] and gated.n_gated == 1 and not gated.updated[50]
    assert gated.nis[50] > chi2.ppf(0.999, 3)
    # the gated step leaves the prior: the same as dropping that measurement
    z_drop = z.copy()
    z_drop[50] = np.nan
    dropped = run_filter(obs, process, FilterConfig(kind=kind, gate_probability=None), X0, P0, z_drop, var)
    np.testing.assert_allclose(gated.x, dropped.x, rtol=0, atol=1e-9)
    ungated = run_filter(obs, process, FilterConfig(kind=kind, gate_probability=None), X0, P0, z, var)
    assert ungated.updated[50] and ungated.n_gated == 0


@pytest.mark.parametrize("kind", filter_names())
def test_angle_residuals_wrap(kind):
    """A bearing near π measured as its alias near −π gives the same update (wrapped innovation)."""
    process = ProcessModel()
    obs = observation_function("aoa2", L, D, process.dt)
    x0 = np.array([-12.0, 0.2, 0.0, 0.0, 0.0, 0.0])          # TX1 far left: θ11 ≈ π − 0.017
    h = obs.h(x0)
    assert h[0] > 3.1
    z = (h + 2e-3)[None, :]
    z_alias = z.copy()
    z_alias[0, 0] -= 2 * math.pi
    var = np.full((1, 4), 1e-6)
    P = np.diag([0.05, 0.05, 0.1, 0.1, 0.01, 0.01]) ** 2
    a = run_filter(obs, process, FilterConfig(kind=kind), x0, P, z, var)
    b = run_filter(obs, process, FilterConfig(kind=kind), x0, P, z_alias, var)
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
    assert abs(b.innovation[0, 0]) < 0.1 and not b.gated[0]


def test_robust_sqrt_fallbacks():
    s = RobustSqrt()
    A = np.array([[4.0, 1.0], [1.0, 3.0]])
    U = s(A)
    np.testing.assert_allclose(U.T @ U, A)
    np.testing.assert_allclose(U, np.triu(U))
    assert (s.fallbacks, s.eigen_clips) == (0, 0)
    B = np.array([[1.0, 1.0 + 1e-9], [1.0 - 1e-9, 1.0 + 1e-12]])   # asymmetric and (lower triangle) not PD
    s(B)
    assert s.fallbacks == 1
    C = np.array([[1.0, 2.0], [2.0, 1.0]])                  # indefinite: eigenvalues 3, −1
    U = s(C)
    assert s.eigen_clips == 1
    w = np.linalg.eigvalsh(U.T @ U)
    assert w.min() > 0 and w.max() == pytest.approx(3.0)


def test_ukf_counts_a_non_pd_prior_and_reports_divergence(rng):
    """Force an indefinite covariance into the UKF: the sigma points need eigenvalue clipping, counted and reported."""
    process, obs, X, z, var = linear_problem(rng, n=20)
    bad = P0.copy()
    bad[0, 1] = bad[1, 0] = 0.02                              # |ρ| > 1 between x and y: indefinite
    tracker = FilterpyUKF(obs, process, FilterConfig(kind="ukf"), X0, P0)
    tracker.f.P = bad
    tracker.predict()
    assert tracker.sqrt.eigen_clips >= 1
    out = run_filter(obs, process, FilterConfig(kind="ukf"), X0, P0, z, var)
    assert out.eigen_clips == 0 and not out.diverged


def test_repair_covariance():
    C = np.array([[1.0, 2.0], [2.0, 1.0]])
    R = repair_covariance(C)
    assert np.all(np.linalg.eigvalsh(R) > 0)
    np.testing.assert_allclose(R, R.T)


def test_nis_divergence_detects_persistently_large_nis(rng):
    dof = np.full(1000, 4)
    ok = chi2.rvs(4, size=1000, random_state=rng)
    assert nis_divergence(ok, dof, 100, 1e-6) == -1
    bad = ok.copy()
    bad[600:] *= 2.5
    k = nis_divergence(bad, dof, 100, 1e-6)
    assert 600 <= k < 720
    nan = ok.copy()
    nan[::2] = np.nan
    d2 = dof.copy()
    d2[::2] = 0
    assert nis_divergence(nan, d2, 100, 1e-6) == -1


@pytest.mark.parametrize("kind", filter_names())
def test_overconfident_filter_is_reported_diverged(rng, kind):
    process, obs, X, z, var = linear_problem(rng, n=600)
    out = run_filter(obs, process, FilterConfig(kind=kind, gate_probability=None), X0, P0, z, var / 9.0)
    assert out.diverged and "NIS" in out.divergence_reason and out.divergence_step >= 0
    fine = run_filter(obs, process, FilterConfig(kind=kind, gate_probability=None), X0, P0, z, var)
    assert not fine.diverged and fine.divergence_step == -1


def test_non_finite_state_stops_and_is_reported(rng):
    process, obs, X, z, var = linear_problem(rng, n=20)
    z[5] = 1e308
    var[5] = 1e-300
    out = run_filter(obs, process, FilterConfig(kind="ekf", gate_probability=None), X0, P0, z, var)
    assert out.diverged and out.divergence_step <= 6
    assert np.all(np.isnan(out.x[out.divergence_step + 1:]))


def test_gate_thresholds():
    g = gate_thresholds(0.99, 3)
    assert np.isinf(g[0])
    np.testing.assert_allclose(g[1:], chi2.ppf(0.99, [1, 2, 3]))
    assert np.all(np.isinf(gate_thresholds(None, 3)))


def test_bad_configuration():
    with pytest.raises(TrackingError, match="filter must be one of"):
        FilterConfig(kind="no-such-filter")
    with pytest.raises(TrackingError, match="gate_probability"):
        FilterConfig(gate_probability=1.0)
    with pytest.raises(TrackingError, match="ukf_alpha"):
        FilterConfig(ukf_alpha=0.0)
    process = ProcessModel()
    obs = observation_function("rtof", L, D, process.dt)
    with pytest.raises(TrackingError, match="P0 must be positive definite"):
        FilterpyEKF(obs, process, FilterConfig(), X0, -P0)
    with pytest.raises(TrackingError, match=r"shape \(n, 4\)"):
        run_filter(obs, process, FilterConfig(), X0, P0, np.zeros((3, 3)), np.ones((3, 3)))


def test_heading_state_is_not_wrapped_by_the_filter(rng):
    """ψ is carried unwrapped; only its error is wrapped (tracking.models.vehicle.state_error)."""
    process = ProcessModel()
    obs = observation_function("rtof", L, D, process.dt)
    x0 = X0.copy()
    x0[IPSI] = 2 * math.pi + 0.02
    z = obs.h(x0)[None, :]
    out = run_filter(obs, process, FilterConfig(), x0, P0, z, np.full((1, 4), 1e-4))
    assert out.x[0, IPSI] == pytest.approx(2 * math.pi + 0.02, abs=1e-6)
