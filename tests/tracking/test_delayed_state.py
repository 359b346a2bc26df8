"""Delayed-state (stochastic cloning) AoA1: the shift-register model, the exact h on (x_k, S x_{k−d}) and its
Jacobians, the filter against the exact Gaussian posterior, the PSD covariance handling, the AoA1 procedure's
baseline and the configuration of Δt."""

from __future__ import annotations

import numpy as np
import pytest

import scenarios
from measurement.geometry import AoA1
from measurement.link import link_geometry
from measurement.presets import TABLE_I_LOW
from measurement.procedures.aoa1 import AoA1Procedure, baseline_distances, sensor_covariance
from tracking import StudyConfig, cli
from tracking.errors import TrackingError
from tracking.filters.iterated import IteratedEKF
from tracking.filters.loop import run_filter
from tracking.filters.numerics import RobustSqrt, psd_to_rounding
from tracking.filters.protocol import FilterConfig
from tracking.methods.delayed_observation import DelayedInitiator, DelayedObservation
from tracking.methods.kernels import AOA1_CLONE, AOA1_DELAYED
from tracking.methods.observation import observation_function
from tracking.models.delayed_state import DelayedStateProcess, baseline_steps
from tracking.models.vehicle import IX, ProcessModel, sample_trajectory

L, D = 1.6, 1.6


def test_shift_register_structure(rng):
    base = ProcessModel(q_long=0.1, q_lat=0.02, q_yaw=1e-4)
    proc = DelayedStateProcess(base, 3, AOA1_CLONE)
    assert proc.nx == 6 + 3 * 3
    x = rng.standard_normal(proc.nx)
    y = proc.F @ x
    np.testing.assert_allclose(y[:6], base.F @ x[:6])
    np.testing.assert_array_equal(y[proc.clone_slice(1)], x[list(AOA1_CLONE)])
    np.testing.assert_array_equal(y[proc.clone_slice(2)], x[proc.clone_slice(1)])
    np.testing.assert_array_equal(y[proc.clone_slice(3)], x[proc.clone_slice(2)])
    Q = proc.Q
    np.testing.assert_array_equal(Q[:6, :6], base.Q)
    assert not np.any(Q[6:]) and not np.any(Q[:, 6:])
    # the register along a true trajectory: F_aug x_aug,k = x_aug,k+1 up to the process noise of x_k
    X = sample_trajectory(np.array([0.5, 6.0, 0.1, -1.0, 0.02, 0.0]), 12, rng, base)
    XA = proc.true_states(X)
    for k in range(3, 11):
        for j in (1, 2, 3):
            np.testing.assert_array_equal(XA[k, proc.clone_slice(j)], X[k - j, list(AOA1_CLONE)])
        np.testing.assert_allclose((proc.F @ XA[k])[6:], XA[k + 1, 6:], atol=1e-15)
    x0, P0 = proc.prior(X[0], np.diag([0.1, 0.1, 0.3, 0.3, 0.02, 0.01]) ** 2)
    np.testing.assert_allclose(x0, XA[0])
    assert np.linalg.matrix_rank(P0) == 6 and psd_to_rounding(P0)


def test_delayed_kernel_against_the_model_and_finite_differences(rng):
    nows, prevs, singles = [], [], []
    for _ in range(20):
        now = np.array([rng.uniform(-3, 3), rng.uniform(4, 15), 0.0, 0.0, rng.uniform(-0.3, 0.3), 0.0])
        prev = np.array([now[0] - rng.uniform(-0.5, 0.5), now[1] - rng.uniform(0.1, 2.0), rng.uniform(-0.3, 0.3)])
        h, Hn, Hp = AOA1_DELAYED.h_and_jacobian(now, prev, L, D)
        nows.append(now)
        prevs.append(prev)
        singles.append((h, Hn, Hp))
        # 000 eq. (12)-(13) through measurement.geometry.AoA1 at P = [TX1(t−Δt), TX1(t), TX2(t−Δt)]
        P = np.array([prev[0], prev[1], now[0], now[1], prev[0] + D * np.cos(prev[2]), prev[1] + D * np.sin(prev[2])])
        np.testing.assert_allclose(h, AoA1().h(P), atol=1e-13)
        np.testing.assert_allclose(AOA1_DELAYED.h(now[None], prev[None], L, D)[0], h, atol=1e-13)
        eps = 1e-6
        for i in range(6):
            e = np.zeros(6)
            e[i] = eps
            fd = (AOA1_DELAYED.h(now + e, prev, L, D) - AOA1_DELAYED.h(now - e, prev, L, D)) / (2 * eps)
            np.testing.assert_allclose(Hn[:, i], fd, rtol=1e-6, atol=1e-7)
        for i in range(3):
            e = np.zeros(3)
            e[i] = eps
            fd = (AOA1_DELAYED.h(now, prev + e, L, D) - AOA1_DELAYED.h(now, prev - e, L, D)) / (2 * eps)
            np.testing.assert_allclose(Hp[:, i], fd, rtol=1e-6, atol=1e-7)
    # the same kernel on a stack (numpy) and on one state (math): the same formulas, equal to rounding
    stacked = AOA1_DELAYED.h_and_jacobian(np.reshape(nows, (4, 5, 6)), np.reshape(prevs, (4, 5, 3)), L, D)
    for got, want in zip(stacked, zip(*singles)):
        np.testing.assert_allclose(got.reshape((20,) + got.shape[2:]), np.array(want), rtol=1e-14, atol=1e-15)


class LinearRelative:
    """A linear two-instant observation z_k = A x_k + B S x_{k−d} + v (for the exact-posterior check)."""

    def __init__(self, A, B, process):
        self.A, self.B, self.p = A, B, process
        self.n_obs = A.shape[0]
        self.angular = np.zeros(self.n_obs, dtype=bool)
        self.any_angular = False
        self.name = "linear"

    def H(self):
        H = np.zeros((self.n_obs, self.p.nx))
        H[:, :6] = self.A
        H[:, self.p.oldest] = self.B
        return H

    def h_and_jacobian(self, x, offset=None):
        H = self.H()
        return H @ x, H

    def h_batch(self, X, offset=None):
        return X @ self.H().T


@pytest.mark.parametrize("kind", ["ekf", "ukf", "iekf"])
def test_delayed_filter_is_the_exact_gaussian_posterior(rng, kind):
    """With a linear relative measurement the delayed-state filter's x_N, P_N equal the conditional mean and
    covariance of the joint Gaussian of (x_0 … x_N, z) computed in one batch (no recursion, no clones)."""
    base = ProcessModel(q_long=0.2, q_lat=0.05, q_yaw=1e-3)
    d, N = 2, 7
    proc = DelayedStateProcess(base, d, AOA1_CLONE)
    A = rng.standard_normal((2, 6))
    B = rng.standard_normal((2, 3))
    obs = LinearRelative(A, B, proc)
    P0 = np.diag([0.1, 0.1, 0.3, 0.3, 0.02, 0.01]) ** 2
    m0 = np.array([0.5, 6.0, 0.1, -1.0, 0.02, 0.01])
    Rv = np.diag([1e-3, 4e-3])
    z = np.full((N + 1, 2), np.nan)
    z[d:] = rng.standard_normal((N + 1 - d, 2)) * 0.05
    var = np.where(np.isfinite(z), np.diag(Rv)[None, :], np.nan)
    x_aug0, P_aug0 = proc.prior(m0, P0)
    fr = run_filter(obs, proc, FilterConfig(kind=kind, gate_probability=None), x_aug0, P_aug0, z, var)
    # batch: the stacked states X = T (x_0, w_0 … w_{N−1}) are linear in independent Gaussians
    F, Q = base.F, base.Q
    nw = 6 * (N + 1)
    T = np.zeros((N + 1, 6, nw))
    T[0, :, :6] = np.eye(6)
    for k in range(1, N + 1):
        T[k] = F @ T[k - 1]
        T[k, :, 6 * k:6 * k + 6] += np.eye(6)
    C0 = np.zeros((nw, nw))
    C0[:6, :6] = P0
    for k in range(1, N + 1):
        C0[6 * k:6 * k + 6, 6 * k:6 * k + 6] = Q
    mu0 = np.zeros(nw)
    mu0[:6] = m0
    S = np.zeros((3, 6))
    S[np.arange(3), list(AOA1_CLONE)] = 1.0
    Hz = np.concatenate([A @ T[k] + B @ S @ T[k - d] for k in range(d, N + 1)])
    Rz = np.kron(np.eye(N + 1 - d), Rv)
    K = C0 @ Hz.T @ np.linalg.inv(Hz @ C0 @ Hz.T + Rz)
    mu = mu0 + K @ (z[d:].ravel() - Hz @ mu0)
    C = C0 - K @ Hz @ C0
    np.testing.assert_allclose(fr.x[N, :6], T[N] @ mu, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(fr.P[N, :6, :6], T[N] @ C @ T[N].T, rtol=1e-7, atol=1e-12)
    # the back-step filter of a 6-state model would lose the cross-covariance: the clones' block is exact too
    np.testing.assert_allclose(fr.P[N, proc.oldest, :6], S @ T[N - d] @ C @ T[N].T, rtol=1e-7, atol=1e-12)
    assert not fr.diverged and fr.eigen_clips == 0


def test_psd_covariance_handling(rng):
    G = rng.standard_normal((5, 3)) * np.array([1e-3, 1.0, 1e2])
    A = G @ G.T                                                     # rank 3, badly scaled
    assert psd_to_rounding(A)
    U = RobustSqrt()(A)
    np.testing.assert_allclose(U.T @ U, A, rtol=1e-9, atol=1e-12 * np.abs(A).max())
    B = A - 1e-3 * np.abs(A).max() * np.eye(5)
    assert not psd_to_rounding(B)
    sq = RobustSqrt()
    sq(B)
    assert sq.eigen_clips == 1 and sq.psd_roots == 0


def test_initiator_conditions_the_clones(rng):
    base = ProcessModel(q_long=0.2, q_lat=0.05, q_yaw=1e-3)
    proc = DelayedStateProcess(base, 2, AOA1_CLONE)
    x0, P0 = proc.prior(np.array([0.5, 6.0, 0.1, -1.0, 0.02, 0.01]), np.diag([0.1, 0.1, 0.3, 0.3, 0.02, 0.01]) ** 2)
    x, P = x0, P0
    for _ in range(3):
        x, P = proc.F @ x, proc.F @ P @ proc.F.T + proc.Q
    Hk = rng.standard_normal((6, 6))
    Rk = np.eye(6) * 1e-4
    # an initiator that returns the exact Gaussian update of x_k with a linear measurement of x_k: the wrapped
    # result must equal the same update applied to the whole augmented state
    zk = rng.standard_normal(6) * 0.01

    def init(k, xk, Pk, z, variances, usable, forced):
        K = Pk @ Hk.T @ np.linalg.inv(Hk @ Pk @ Hk.T + Rk)
        return xk + K @ (zk - Hk @ xk), Pk - K @ Hk @ Pk

    xa, Pa = DelayedInitiator(init, 6)(0, x, P, None, None, None, False)
    Ha = np.zeros((6, proc.nx))
    Ha[:, :6] = Hk
    K = P @ Ha.T @ np.linalg.inv(Ha @ P @ Ha.T + Rk)
    np.testing.assert_allclose(xa, x + K @ (zk - Ha @ x), atol=1e-12)
    np.testing.assert_allclose(Pa, P - K @ Ha @ P, atol=1e-12)


def test_iekf_is_the_ekf_on_a_linear_measurement(rng):
    base = ProcessModel()
    proc = DelayedStateProcess(base, 1, AOA1_CLONE)
    obs = LinearRelative(rng.standard_normal((2, 6)), rng.standard_normal((2, 3)), proc)
    x0, P0 = proc.prior(np.array([0.5, 6.0, 0.1, -1.0, 0.02, 0.01]), np.eye(6) * 0.01)
    z = rng.standard_normal((5, 2))
    var = np.full((5, 2), 0.01)
    a = run_filter(obs, proc, FilterConfig(kind="ekf", gate_probability=None), x0, P0, z, var)
    b = run_filter(obs, proc, FilterConfig(kind="iekf", gate_probability=None), x0, P0, z, var)
    np.testing.assert_allclose(b.x, a.x, atol=1e-12)
    np.testing.assert_allclose(b.P, a.P, atol=1e-14)
    np.testing.assert_allclose(b.nis, a.nis, rtol=1e-9)
    assert IteratedEKF is not None


def test_delayed_observation_stacks_a_fusion():
    obs = observation_function("rtof+aoa1", L, D, 0.05)
    proc = DelayedStateProcess(ProcessModel(), 10, AOA1_CLONE)
    dobs = DelayedObservation(obs, proc)
    x = np.zeros(proc.nx)
    x[:6] = [0.4, 7.0, 0.2, 1.5, 0.03, 0.0]
    x[proc.oldest] = [0.38, 6.9, 0.03]
    h, H = dobs.h_and_jacobian(x)
    hr, Hr = obs.member("rtof").h_and_jacobian(x[:6])
    np.testing.assert_allclose(h[obs.slices[0]], hr)
    np.testing.assert_allclose(H[obs.slices[0], :6], Hr)
    assert not np.any(H[obs.slices[0], 6:])
    ha, Hn, Hp = AOA1_DELAYED.h_and_jacobian(x[:6], x[proc.oldest], L, D)
    np.testing.assert_allclose(h[obs.slices[1]], ha)
    np.testing.assert_allclose(H[obs.slices[1], proc.oldest], Hp)
    np.testing.assert_allclose(dobs.h_batch(x[None])[0], h, atol=1e-13)
    # the stacked call (a Monte Carlo chunk's linearisation) state by state
    X = x + 0.01 * np.random.default_rng(3).standard_normal((5, proc.nx))
    hs, Hs = dobs.h_and_jacobian_batch(X)
    for k in range(5):
        h1, H1 = dobs.h_and_jacobian(X[k])
        np.testing.assert_allclose(hs[k], h1, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(Hs[k], H1, rtol=1e-13, atol=1e-15)


def test_procedure_baseline_pairs_the_instants(rng):
    scn = scenarios.get("join")
    link = link_geometry(scn.t, scn.tx, scn.relative_heading, scn.L, scn.ego_step_distance, scn.target_step_distance)
    for lag in (1, 4, 20):
        proc = AoA1Procedure(lag=lag)
        G = proc.truth(link)
        assert np.all(np.isnan(G[:lag])) and np.all(np.isfinite(G[lag:]))
        P = AoA1().parameters_from_tx(link.tx[:-lag], link.tx[lag:])
        np.testing.assert_allclose(G[lag:], AoA1().h(P), atol=1e-12)
        d_tt, d_rr = baseline_distances(link, lag)
        np.testing.assert_allclose(d_tt[lag:], [scn.target_step_distance[k - lag + 1:k + 1].sum()
                                                for k in range(lag, scn.n_steps)], rtol=1e-12)
        v = proc.validity(link, TABLE_I_LOW)
        assert not v.valid[:lag].any()
    # the odometry's variance over d steps is d σ_d² per distance: the sampled variance of d̂_tr against the
    # first-order one, tolerance from the sample size (var of a sample variance: 2σ⁴/(K−1), 5 σ)
    lag, K = 10, 4000
    proc = AoA1Procedure(lag=lag)
    k = 200
    sub = link_geometry(scn.t[k - lag:k + 1], scn.tx[k - lag:k + 1], scn.relative_heading[k - lag:k + 1], scn.L,
                        scn.ego_step_distance[k - lag:k + 1], scn.target_step_distance[k - lag:k + 1])
    draws = proc.sample(sub, TABLE_I_LOW, rng, K)[lag]
    d_tt, d_rr = baseline_distances(sub, lag)
    C = sensor_covariance(d_tt[lag], d_rr[lag], sub.relative_heading[lag], proc.baseline_sensors)
    for j, c in ((4, C[0, 0]), (5, C[1, 1])):
        assert abs(np.var(draws[:, j], ddof=1) / c - 1) < 5 * np.sqrt(2 / (K - 1))
    rho = np.corrcoef(draws[:, 4], draws[:, 5])[0, 1]
    r1 = proc.correlation(sub, TABLE_I_LOW)[lag, 4, 5]
    assert abs(rho - r1) < 5 * (1 - r1**2) / np.sqrt(K)


def test_baseline_configuration():
    assert baseline_steps(0.1, 0.005) == 20
    assert baseline_steps(0.005, 0.005) == 1
    # not a positive number at all: StudyConfig's field check names it first
    for bad in (0.0, -0.005, float("nan"), True):
        with pytest.raises(TrackingError, match=r"aoa1_dt must be a (finite )?(number|positive)"):
            StudyConfig(method="aoa1", scenario="join", aoa1_dt=bad)
    with pytest.raises(TrackingError, match="aoa1_dt must be a positive multiple of the step 0.005 s"):
        StudyConfig(method="aoa1", scenario="join", aoa1_dt=0.007)
    assert StudyConfig(method="aoa1", scenario="join", aoa1_dt=0.05).aoa1_lag == 10


@pytest.mark.parametrize("command", ["bounds", "run", "mc"])
def test_cli_refuses_a_baseline_off_the_step(command, capsys, tmp_path):
    args = {"bounds": ["bounds", "--scenario", "join", "--method", "aoa1", "--noise", "low", "--trials", "5"],
            "run": ["run", "--no-rrd", "--scenario", "join", "--method", "aoa1"],
            "mc": ["mc", "--scenario", "join", "--method", "aoa1", "--filter", "ekf", "--runs", "2",
                   "--out", str(tmp_path / "mc")]}[command]
    assert cli.main(args + ["--aoa1-dt", "0.007"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "aoa1_dt must be a positive multiple of the step 0.005 s" in err[0] and "0.007" in err[0]


def test_delayed_kernel_without_displacement_is_finite():
    """A clone equal to the current state (a track's first steps, no relative motion yet): h is defined, the
    odometry rows have no gradient (0), the bearing rows keep theirs (a fusion evaluates every member's h)."""
    x = np.array([0.3, 6.0, 0.0, 0.0, 0.0, 0.0])
    h, Hn, Hp = AOA1_DELAYED.h_and_jacobian(x, np.array([0.3, 6.0, 0.0]), 1.6, 1.6)
    assert np.all(np.isfinite(h)) and np.all(np.isfinite(Hn)) and np.all(np.isfinite(Hp))
    assert h[5] == 0.0 and not Hn[4:].any() and not Hp[4:].any()
    assert Hn[1, IX] != 0.0 and Hp[0, 0] != 0.0
    # on a stack, the zero-displacement row beside a moving one: the same zeros, no 0/0
    X = np.stack([x, x + np.array([0.1, 0.2, 0, 0, 0, 0])])
    hs, Hns, Hps = AOA1_DELAYED.h_and_jacobian(X, np.array([[0.3, 6.0, 0.0]] * 2), 1.6, 1.6)
    assert np.all(np.isfinite(Hns)) and not Hns[0, 4:].any() and not Hps[0, 4:].any() and Hns[1, 4:].any()
    np.testing.assert_allclose(hs[0], h, rtol=1e-15, atol=0.0)


def test_centred_platoon_has_an_unobservable_range_heading_direction():
    """In the centred platoon (TX1 straight ahead, x11 = 0, ψ = 0, moving along its own bearing) the delayed-state
    AoA1 observation has the exact first-order null direction δ = (δy11 = −D cos ψ, δψ = 1) on the current state and
    on its clone: the far lamp TX2 = TX1 + D (cos ψ, sin ψ) keeps its bearing when the range shrinks by D δψ, TX1
    keeps its bearing 0, and the displacement (α, d_tr) does not change. The constant-velocity / constant-turn-rate
    dynamics carry δ unchanged (F δ = δ), so the linearised system is unobservable along δ at every step. A
    Jacobian taken at an estimate off this geometry (ψ̂ ≠ 0 or x̂11 ≠ 0) does see δ: the spurious information that
    makes the Cartesian EKF and UKF of AoA1 alone in ``platoon`` overconfident in y11 and ψ."""
    r, vy = 9.0, -0.4
    now = np.array([0.0, r, 0.0, vy, 0.0, 0.0])
    prev = np.array([0.0, r - 0.005 * vy, 0.0])
    delta_now = np.array([0.0, -D, 0.0, 0.0, 1.0, 0.0])
    delta_prev = np.array([0.0, -D, 1.0])
    h, Hn, Hp = AOA1_DELAYED.h_and_jacobian(now, prev, L, D)
    scale = np.abs(Hn).max() + np.abs(Hp).max()
    assert np.abs(Hn @ delta_now + Hp @ delta_prev).max() <= 1e-12 * scale
    psi_gain = abs(Hp[2, 2])            # |∂θ12/∂ψ| = D²/r² here: the size of a first-order heading signal
    process = ProcessModel(dt=0.005)
    np.testing.assert_allclose(process.F @ delta_now, delta_now, atol=0.0)
    # first order only: along δ the bearings of TX2 change at second order, the curvature the EKF linearises away
    eps = 1e-3
    dh = AOA1_DELAYED.h(now + eps * delta_now, prev + eps * delta_prev, L, D) - h
    assert 0.0 < np.abs(dh).max() < 10 * eps**2
    # off the degenerate geometry the Jacobian has a component along δ: information the data do not carry
    for off_now, off_prev in ((np.array([0, 0, 0, 0, 0.05, 0]), np.array([0, 0, 0.05])),
                              (np.array([0.3, 0, 0, 0, 0, 0]), np.array([0.3, 0, 0]))):
        _, Hn2, Hp2 = AOA1_DELAYED.h_and_jacobian(now + off_now, prev + off_prev, L, D)
        assert np.abs(Hn2 @ delta_now + Hp2 @ delta_prev).max() > 0.1 * psi_gain
