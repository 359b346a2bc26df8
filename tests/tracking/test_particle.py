"""The particle filter ``pf`` (:mod:`tracking.filters.particle`): the linear-Gaussian closed form, the filter protocol
(shapes, gate restore, track re-initiation) and reproducibility from its seed."""

from __future__ import annotations

import numpy as np
import pytest

from tracking.errors import TrackingError
from tracking.filters.particle import ParticleFilter
from tracking.filters.particle_moves import covariance_factor, systematic_resample
from tracking.filters.protocol import FilterConfig
from tracking.filters.run import run_filter


class LinearObservation:
    """h(x) = H x: the closed form is the Kalman filter's."""

    name = "linear"

    def __init__(self, H):
        self.H = np.asarray(H, dtype=float)
        self.n_obs = self.H.shape[0]
        self.angular = np.zeros(self.n_obs, dtype=bool)
        self.any_angular = False

    def h_batch(self, X, offset=None):
        return np.asarray(X) @ self.H.T

    def h_and_jacobian(self, x, offset=None):
        return self.H @ x, self.H


class Process:
    def __init__(self, F, Q, dt=0.1):
        self.F, self.Q, self.dt = np.asarray(F, float), np.asarray(Q, float), dt


def constant_velocity():
    dt = 0.1
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = 0.5 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    return Process(F, Q, dt), LinearObservation([[1.0, 0.0]])


def kalman(F, Q, H, R, x, P, zs):
    for k, z in enumerate(zs):
        if k:
            x, P = F @ x, F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x, P = x + K @ (z - H @ x), (np.eye(x.size) - K @ H) @ P
    return x, P


def pf_error(n, seed, steps=5):
    """|x_pf − x_kf| and ‖P_pf − P_kf‖ after a few steps of a linear model, in units of the Kalman σ."""
    process, obs = constant_velocity()
    R = np.array([[0.01]])                        # 10× tighter than the prior σ: the update is informative
    x0, P0 = np.array([0.0, 1.0]), np.diag([1.0, 0.5])
    zs = np.array([[0.05], [0.17], [0.31], [0.38], [0.52]])[:steps]
    x_kf, P_kf = kalman(process.F, process.Q, obs.H, R, x0, P0, zs)
    f = ParticleFilter(obs, process, FilterConfig(kind="pf", particles=n, seed=seed), x0, P0)
    for k, z in enumerate(zs):
        if k:
            f.predict()
        f.update(z, R=R)
    sd = np.sqrt(np.diagonal(P_kf))
    return np.abs(f.x - x_kf) / sd, np.abs(f.P - P_kf) / np.outer(sd, sd)


def test_linear_gaussian_is_the_kalman_filter_for_any_n():
    """On a linear-Gaussian model the posterior is the Kalman filter's. The sample moments of N particles would
    carry a Monte Carlo error ~σ/√N_eff; the regression moments (Stein's identities, g linear in u) carry none:
    M C_s⁻¹ = −J and ḡ + J ū_s = b for any sample, so N = 250 and N = 4000 agree with the Kalman filter to the
    rounding of the forward differences of log ℓ (measured: 4e-11 σ and σ²)."""
    for n in (250, 4000):
        for seed in range(3):
            dx, dP = pf_error(n, seed)
            assert dx.max() < 1e-8 and dP.max() < 1e-8, (n, seed, dx.max(), dP.max())


def test_sample_moments_would_carry_monte_carlo_error():
    """What the regression removes: the weighted sample moments of the same posterior particles differ from the
    Kalman filter's by ~1/√N_eff, and shrink with N (16 × N: about 4 ×)."""
    process, obs = constant_velocity()
    R = np.array([[0.01]])
    x0, P0 = np.array([0.0, 1.0]), np.diag([1.0, 0.5])
    z = np.array([0.05])
    x_kf, P_kf = kalman(process.F, process.Q, obs.H, R, x0, P0, [z])
    err = {}
    for n in (250, 4000):
        d = []
        for seed in range(6):
            f = ParticleFilter(obs, process, FilterConfig(kind="pf", particles=n, seed=seed), x0, P0)
            f.update(z, R=R)
            d.append((f.X.mean(axis=0) - x_kf) / np.sqrt(np.diagonal(P_kf)))
        err[n] = np.sqrt(np.mean(np.square(d)))
        assert err[n] < 5.0 / np.sqrt(n / 2)           # 5 σ of the mean of N_eff ≥ N/2 equally weighted draws
    assert err[4000] < 0.5 * err[250]


def test_protocol_shapes_and_gate_restore():
    process, obs = constant_velocity()
    rng = np.random.default_rng(3)
    n = 40
    x = np.zeros((n, 2))
    x[0] = [0.0, 1.0]
    for k in range(1, n):
        x[k] = process.F @ x[k - 1] + rng.multivariate_normal(np.zeros(2), process.Q)
    z = x[:, :1] + 0.1 * rng.standard_normal((n, 1))
    z[20] += 50.0                                  # an outlier: gated, the prior restored
    var = np.full((n, 1), 0.01)
    cfg = FilterConfig(kind="pf", particles=300, seed=1)
    out = run_filter(obs, process, cfg, x[0], np.diag([1.0, 0.5]), z, var)
    assert out.x.shape == (n, 2) and out.P.shape == (n, 2, 2) and out.innovation.shape == (n, 1)
    assert out.gated[20] and out.gated.sum() == 1 and not out.diverged
    # gated step: the posterior there is the prediction from step 19
    np.testing.assert_allclose(out.x[20], process.F @ out.x[19], rtol=1e-12)
    np.testing.assert_allclose(out.P[20], process.F @ out.P[19] @ process.F.T + process.Q, rtol=1e-12)
    nees = np.einsum("ki,kij,kj->k", out.x - x, np.linalg.inv(out.P), out.x - x)
    assert np.mean(nees) < 2 * 2.0               # a consistent 2-state filter: E[NEES] = 2


def test_same_seed_same_numbers_other_seed_differs():
    process, obs = constant_velocity()
    z = np.array([[0.0], [0.1], [0.22], [0.29]])
    var = np.full_like(z, 0.01)

    def run(seed):
        return run_filter(obs, process, FilterConfig(kind="pf", particles=200, seed=seed), np.zeros(2),
                          np.eye(2), z, var).x

    a = run(np.random.SeedSequence(7, spawn_key=(5,)))
    np.testing.assert_array_equal(a, run(np.random.SeedSequence(7, spawn_key=(5,))))
    assert not np.array_equal(a, run(np.random.SeedSequence(8, spawn_key=(5,))))


def test_assigned_state_is_the_filters():
    """The loop's assignment (gate restore, re-initiation) replaces the Gaussian the next cloud is drawn from."""
    process, obs = constant_velocity()
    f = ParticleFilter(obs, process, FilterConfig(kind="pf", particles=100, seed=0), np.zeros(2), np.eye(2))
    f.x, f.P = np.array([3.0, -1.0]), np.diag([0.5, 0.2])
    f.predict()
    np.testing.assert_allclose(f.x, process.F @ [3.0, -1.0])
    f.update(np.array([2.9]), R=np.array([[1e-4]]))
    assert abs(f.x[0] - 2.9) < 0.01 and f.y.shape == (1,) and f.S.shape == (1, 1) and f.SI.shape == (1, 1)
    assert f.X.shape == (100, 2)


def test_singular_prior_and_helpers():
    P = np.array([[1.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 4.0]])   # an exact copy: rank 2
    A, A_plus = covariance_factor(P)
    assert A.shape == (3, 2)
    np.testing.assert_allclose(A @ A.T, P, atol=1e-12)
    np.testing.assert_allclose(A_plus @ A, np.eye(2), atol=1e-12)
    idx = systematic_resample(np.array([0.5, 0.0, 0.5]), np.random.default_rng(0))
    assert sorted(set(idx.tolist())) == [0, 2]


@pytest.mark.parametrize("value", [0, 49, 2.5, True, 10**7])
def test_particles_validated(value):
    with pytest.raises(TrackingError, match=r"particles must be an integer in \[50, 1000000\]"):
        FilterConfig(kind="pf", particles=value)


def test_unobserved_static_state_keeps_its_variance():
    """A state without process noise that no observation sees keeps its prior variance exactly (Stein's regression
    moments give it zero information whatever the sample), and a weakly observed one follows the Kalman filter over
    a long run: the plain sample covariance of a resample-move cloud lost 46 % of σ here after 400 steps."""
    dt = 0.1
    F = np.eye(4)
    F[0, 1] = dt
    Q = np.zeros((4, 4))
    Q[:2, :2] = 0.5 * np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]])
    H = np.array([[1.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 0.0]])     # position + offset precisely, offset coarsely
    R = np.diag([1e-4, 1.0])
    rng = np.random.default_rng(0)
    x, P0, zs = np.array([0.0, 1.0, 0.3, 0.0]), np.eye(4), []
    for k in range(200):
        if k:
            x = F @ x
            x[:2] += rng.multivariate_normal(np.zeros(2), Q[:2, :2])
        zs.append(H @ x + rng.multivariate_normal(np.zeros(2), R))
    x_kf, P_kf = kalman(F, Q, H, R, np.zeros(4), P0, zs)
    f = ParticleFilter(LinearObservation(H), Process(F, Q), FilterConfig(kind="pf", particles=300, seed=1),
                       np.zeros(4), P0)
    for k, z in enumerate(zs):
        if k:
            f.predict()
        f.update(z, R=R)
    # to the rounding of the forward differences of log ℓ (|log ℓ| ε_mach / step ~ 1e-7 per step)
    assert f.P[3, 3] == pytest.approx(1.0, abs=1e-5)
    sd = np.sqrt(np.diagonal(P_kf))
    np.testing.assert_allclose(np.sqrt(np.diagonal(f.P)), sd, rtol=0.01)
    assert np.all(np.abs(f.x - x_kf) < 0.05 * sd)


class RangeFromOrigin:
    name = "range"
    n_obs = 1
    angular = np.array([False])
    any_angular = False

    def h_batch(self, X, offset=None):
        return np.hypot(X[:, 0], X[:, 1])[:, None]


def test_gaussian_state_recounts_a_curved_ridge():
    """The limitation of a Gaussian state whatever its update (docs/TRACKERS.md): a static 2-D state, prior σ 0.1 m
    at 5 m, observed by its range (σ 1 mm) every step. The exact posterior is the prior on the arc: the tangential
    coordinate keeps its prior spread. Each exact update of the Gaussian prior sees the arc's curvature
    (sagitta 0.1²/(2·5) = 1 mm) as information, and the re-projection forgets it was used. Measured at M = 40, steps
    10-50: 58 % of the NEES above the χ²(2) 95 % point (5 % for a consistent filter), per-run ANEES median 8.5,
    mean 60. Here M = 8, steps 10-50: more than 15 % above it (a binomial(320, 0.05) exceeds 15 % with probability
    < 1e-9)."""
    class Static:
        F, Q, dt = np.eye(2), np.zeros((2, 2)), 1.0
    rng = np.random.default_rng(0)
    P0, m0, sig = np.diag([0.01, 0.01]), np.array([0.0, 5.0]), 1e-3
    nees = []
    for i in range(8):
        truth = m0 + rng.multivariate_normal(np.zeros(2), P0)
        f = ParticleFilter(RangeFromOrigin(), Static(), FilterConfig(kind="pf", particles=200, seed=i), m0, P0)
        for k in range(50):
            f.update(np.array([np.hypot(*truth) + sig * rng.standard_normal()]), R=np.array([[sig**2]]))
            if k >= 10:
                e = f.x - truth
                nees.append(e @ np.linalg.solve(f.P, e))
    assert np.mean(np.array(nees) > 5.991) > 0.15
