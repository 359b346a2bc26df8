"""The structured products of tracking.filters.structure against the dense ones (random SPD stacks), the stack
filters with and without the declarations, and the declarations of the delayed-state model and observation."""

from __future__ import annotations

import numpy as np
import pytest

from tracking import StudyConfig
from tracking.errors import TrackingError
from tracking.filters.kalman import StackEKF, StackIEKF, joseph
from tracking.filters.protocol import FilterConfig
from tracking.filters.structure import CopyPredict, as_slice, clone_rows, copy_runs, jacobian_columns, joseph_columns
from tracking.methods.delayed_observation import DelayedObservation
from tracking.methods.kernels import AOA1_CLONE, AOA1_DELAYED
from tracking.methods.observation import observation_function
from tracking.metrics.pcrlb import pcrlb_covariance
from tracking.models.delayed_state import DelayedStateProcess
from tracking.models.vehicle import ProcessModel
from tracking.studies.montecarlo import run_monte_carlo
from tracking.studies.variances import VarianceCache

L, D = 1.6, 1.6


def spd_stack(rng, r, n, rank=None):
    A = rng.standard_normal((r, n, rank or n))
    return A @ A.swapaxes(1, 2) / n + (0.0 if rank else 1e-3 * np.eye(n))


def relative(a, b):
    return np.max(np.abs(a - b)) / np.max(np.abs(b))


@pytest.mark.parametrize("full_R", [False, True])
def test_joseph_on_columns_is_the_dense_joseph(rng, full_R):
    r, n, q = 5, 17, 4
    cols = np.array([0, 1, 2, 9, 15])
    P = spd_stack(rng, r, n)
    K = rng.standard_normal((r, n, q))
    Hc = rng.standard_normal((r, q, cols.size))
    H = np.zeros((r, q, n))
    H[:, :, cols] = Hc
    R = spd_stack(rng, r, q) if full_R else rng.uniform(0.1, 2.0, (r, q))
    assert relative(joseph_columns(P, K, Hc, cols, R), joseph(P, K, H, R, np.eye(n))) < 1e-12


def test_copy_predict_is_the_dense_prediction(rng):
    proc = DelayedStateProcess(ProcessModel(q_long=0.1, q_lat=0.02, q_yaw=1e-4), 4, AOA1_CLONE)
    F, Q = proc.F, proc.Q
    r, n = 3, proc.nx
    P = spd_stack(rng, r, n)
    x = rng.standard_normal((r, n))
    u = proc.augment_input(rng.standard_normal((r, 6)))
    x_new, P_new = CopyPredict(F, Q, *proc.copies)(x, P, u)
    assert relative(x_new, x @ F.T + u) < 1e-14
    assert relative(P_new, (F @ P) @ F.T + Q) < 1e-14
    # the copies are exact, entry for entry
    np.testing.assert_array_equal(P_new[:, 6:, 6:], ((F @ P) @ F.T)[:, 6:, 6:])
    np.testing.assert_array_equal(x_new[:, 6:], x @ F.T[:, 6:])


def test_copy_predict_scattered_rows_and_refusals(rng):
    """Copy rows that are not a block (dynamic rows between them, sources in any order) and a dynamic row with
    zero columns."""
    n = 7
    F = rng.standard_normal((n, n))
    F[:, 3] = 0.0
    rows, sources = np.array([5, 1, 2]), np.array([0, 6, 4])
    F[rows] = 0.0
    F[rows, sources] = 1.0
    Q = spd_stack(rng, 1, n)[0]
    Q[rows] = 0.0
    Q[:, rows] = 0.0
    P = spd_stack(rng, 4, n)
    x = rng.standard_normal((4, n))
    x_new, P_new = CopyPredict(F, Q, rows, sources)(x, P)
    assert relative(x_new, x @ F.T) < 1e-14
    assert relative(P_new, (F @ P) @ F.T + Q) < 1e-14
    bad = Q.copy()
    bad[rows[0], 0] = bad[0, rows[0]] = 0.1
    with pytest.raises(TrackingError, match="copies"):
        CopyPredict(F, bad, rows, sources)
    with pytest.raises(TrackingError, match="copies"):
        CopyPredict(F, Q, rows, np.array([0, 6, 3]))
    assert copy_runs(np.array([9, 3, 4, 10]), np.array([1, 5, 6, 2])) == [(slice(3, 5), slice(5, 7)),
                                                                        (slice(9, 11), slice(1, 3))]
    assert as_slice(np.array([2, 3, 4])) == slice(2, 5)
    np.testing.assert_array_equal(as_slice(np.array([2, 4])), [2, 4])


class Nonlinear:
    """A nonlinear observation of a few state entries (bearing, range, a product), optionally declaring them."""

    def __init__(self, nx, cols, declare, compact=False):
        self.nx, self.cols = nx, np.asarray(cols)
        self.n_obs = 3
        self.angular = np.array([True, False, False])
        self.name = "nonlinear"
        if declare:
            self.jacobian_columns = self.cols
        if compact:
            self.h_and_jacobian_columns = lambda X, offsets=None: self.evaluate(X, True)

    def evaluate(self, X, compact):
        a, b, c = (X[:, i] for i in self.cols)
        h = np.stack([np.arctan2(b, a), np.hypot(a, b), a * c], axis=1)
        rho2 = a * a + b * b
        Hc = np.zeros((X.shape[0], 3, 3))
        Hc[:, 0, 0], Hc[:, 0, 1] = -b / rho2, a / rho2
        Hc[:, 1, 0], Hc[:, 1, 1] = a / np.sqrt(rho2), b / np.sqrt(rho2)
        Hc[:, 2, 0], Hc[:, 2, 2] = c, a
        if compact:
            return h, Hc
        H = np.zeros((X.shape[0], 3, self.nx))
        H[:, :, self.cols] = Hc
        return h, H

    def h_and_jacobian_batch(self, X, offsets=None):
        return self.evaluate(X, False)


@pytest.mark.parametrize("kind", [StackEKF, StackIEKF])
@pytest.mark.parametrize("compact", [False, True])
def test_filters_on_declared_columns_equal_the_dense_ones(rng, kind, compact):
    r, nx = 6, 12
    cols = [1, 4, 10]

    class Process:
        F = np.eye(nx)
        Q = np.zeros((nx, nx))
        dt = 0.1

    x0 = rng.normal(2.0, 0.3, (r, nx))
    P0 = spd_stack(rng, r, nx) * 0.05
    z = np.stack([np.arctan2(x0[:, 4], x0[:, 1]), np.hypot(x0[:, 1], x0[:, 4]), x0[:, 1] * x0[:, 10]], axis=1)
    z = z + rng.normal(0.0, 0.05, z.shape)
    R = np.full((r, 3), 0.05**2)
    config = FilterConfig(kind="ekf")
    dense = kind(Nonlinear(nx, cols, False), Process, config, x0, P0)
    declared = kind(Nonlinear(nx, cols, True, compact), Process, config, x0, P0)
    assert dense.columns is None and declared.columns.tolist() == cols
    for sel in (None, np.array([0, 2])):
        a = dense.update(slice(None), z if sel is None else z[:, sel], R if sel is None else R[:, sel], sel)
        b = declared.update(slice(None), z if sel is None else z[:, sel], R if sel is None else R[:, sel], sel)
        for got, want in zip(b[:5], a[:5]):
            assert relative(got, want) < 1e-12


def test_jacobian_columns_declaration():
    class Obs:
        jacobian_columns = (0, 3, 2)
    with pytest.raises(TrackingError, match="jacobian_columns"):
        jacobian_columns(Obs, 5)
    Obs.jacobian_columns = range(5)
    assert jacobian_columns(Obs, 5) is None                      # every column: the dense path
    assert jacobian_columns(object(), 5) is None


def test_delayed_observation_declares_its_columns(rng):
    obs = observation_function("rtof+aoa1", L, D, 0.05)
    proc = DelayedStateProcess(ProcessModel(), 5, AOA1_CLONE)
    dobs = DelayedObservation(obs, proc)
    np.testing.assert_array_equal(dobs.jacobian_columns, np.r_[0:6, proc.nx - 3:proc.nx])
    X = np.zeros((4, proc.nx))
    X[:, :6] = [0.4, 7.0, 0.2, 1.5, 0.03, 0.0]
    X[:, proc.oldest] = [0.38, 6.9, 0.03]
    X = X + 0.05 * rng.standard_normal(X.shape)
    h, H = dobs.h_and_jacobian_batch(X)
    hc, Hc = dobs.h_and_jacobian_columns(X)
    np.testing.assert_array_equal(hc, h)
    np.testing.assert_array_equal(Hc, H[:, :, dobs.jacobian_columns])
    rest = np.setdiff1d(np.arange(proc.nx), dobs.jacobian_columns)
    assert not H[:, :, rest].any()
    # the process's copy rows are its clone rows
    rows, sources = proc.copies
    F = proc.F
    np.testing.assert_array_equal(F[rows, sources], 1.0)
    assert np.count_nonzero(F[rows]) == rows.size and rows.tolist() == list(range(6, proc.nx))


def test_delayed_kernel_on_a_stack_is_the_kernel_state_by_state(rng):
    """The (k, 6) stack's path (four bearings as one array) against the general one on a (k, 1, 6) stack, bit for
    bit, and against one state at a time (math) to rounding."""
    now = np.column_stack([rng.uniform(-3, 3, 9), rng.uniform(4, 15, 9), np.zeros(9), np.zeros(9),
                           rng.uniform(-0.3, 0.3, 9), np.zeros(9)])
    prev = np.column_stack([now[:, 0] - rng.uniform(-0.5, 0.5, 9), now[:, 1] - rng.uniform(0.1, 2.0, 9),
                            rng.uniform(-0.3, 0.3, 9)])
    prev[0] = now[0, [0, 1, 4]]                                  # no displacement: zero odometry rows
    stacked = AOA1_DELAYED.h_and_jacobian(now, prev, L, D)
    general = AOA1_DELAYED.h_and_jacobian(now[:, None], prev[:, None], L, D)
    for got, want in zip(stacked, general):
        np.testing.assert_array_equal(got, want[:, 0])
    for k in range(9):
        for got, want in zip(stacked, AOA1_DELAYED.h_and_jacobian(now[k], prev[k], L, D)):
            np.testing.assert_allclose(got[k], want, rtol=1e-14, atol=1e-15)


def dense_pcrlb(F, Q, P0, Jz):
    """The covariance-form recursion with dense products (the reference of the structured one)."""
    out, pred, eye = [], P0, np.eye(F.shape[0])
    for k in range(Jz.shape[0]):
        if k:
            pred = F @ out[-1] @ F.T + Q
        B = np.linalg.solve(eye + pred @ Jz[k], pred) if np.any(Jz[k]) else pred
        out.append(0.5 * (B + B.T))
    return np.array(out)


def test_pcrlb_on_the_delayed_structure_is_the_dense_recursion(rng):
    proc = DelayedStateProcess(ProcessModel(q_long=0.1, q_lat=0.02, q_yaw=1e-4), 3, AOA1_CLONE)
    rows, sources = clone_rows(proc.F, proc.Q)
    np.testing.assert_array_equal(rows, proc.copies[0])
    np.testing.assert_array_equal(sources, proc.copies[1])
    nx = proc.nx
    cols = np.r_[0:6, nx - 3:nx]
    A = rng.standard_normal((30, 6, cols.size))
    Jz = np.zeros((30, nx, nx))
    Jz[:, cols[:, None], cols] = A.swapaxes(1, 2) @ A
    Jz[4:7] = 0.0                                                # predict-only steps
    _, P0 = proc.prior(np.zeros(6), np.diag([0.2, 0.2, 0.5, 0.5, 0.05, 0.02]) ** 2)   # singular (rank 6)
    got = pcrlb_covariance(proc.F, proc.Q, P0, Jz)
    assert relative(got, dense_pcrlb(proc.F, proc.Q, P0, Jz)) < 1e-12


def test_models_without_clones_keep_the_dense_pcrlb(rng):
    """A row copying its own entry (ω without yaw noise) is no clone: the 6-state recursion is today's."""
    for base in (ProcessModel(), ProcessModel(q_lat=0.0, q_yaw=0.0)):
        assert clone_rows(base.F, base.Q)[0].size == 0
    base = ProcessModel(q_yaw=0.0)
    H = rng.standard_normal((20, 3, 6))
    Jz = H.swapaxes(1, 2) @ H
    P0 = np.diag([0.2, 0.2, 0.5, 0.5, 0.05, 0.02]) ** 2
    np.testing.assert_array_equal(pcrlb_covariance(base.F, base.Q, P0, Jz), dense_pcrlb(base.F, base.Q, P0, Jz))


@pytest.mark.parametrize("correlated", [False, True])
def test_delayed_measurement_information_is_the_per_state_one(rng, correlated):
    """The stacked J_z against the per-step H_augᵀ R⁻¹ H_aug (dense, step by step); a step with a transmitter at the
    receiver (a non-finite Jacobian row) leaves that observation out, an invalid step adds nothing."""
    obs = observation_function("aoa1", L, D, 0.05)
    proc = DelayedStateProcess(ProcessModel(), 2, AOA1_CLONE)
    dobs = DelayedObservation(obs, proc)
    n, m = 12, obs.n_obs
    X = np.zeros((n, proc.nx))
    X[:, :6] = [0.4, 7.0, 0.2, 1.5, 0.03, 0.0]
    X[:, proc.oldest] = [0.3, 6.9, 0.03]
    X = X + 0.1 * rng.standard_normal(X.shape)
    X[3, proc.oldest] = [0.0, 0.0, 0.1]                          # TX1 at the receiver: θ(a) has no gradient
    var = rng.uniform(1e-4, 1e-3, (n, m))
    var[5, 2] = np.nan
    valid = np.ones(n, dtype=bool)
    valid[8] = False
    rho = None
    if correlated:
        rho = np.tile(np.eye(m), (n, 1, 1))
        rho[:, 4, 5] = rho[:, 5, 4] = 0.4
    got = dobs.measurement_information(X, var, valid, rho)
    for k in range(n):
        want = np.zeros((proc.nx, proc.nx))
        if valid[k]:
            with np.errstate(invalid="ignore", divide="ignore"):
                H = dobs.h_and_jacobian_batch(X[k:k + 1])[1][0]
            ok = np.isfinite(var[k]) & np.all(np.isfinite(H), axis=1)
            sd = np.sqrt(var[k, ok])
            R = (np.eye(m) if rho is None else rho[k])[np.ix_(ok, ok)] * sd[:, None] * sd[None, :]
            want = H[ok].T @ np.linalg.solve(R, H[ok])
            if k == 3:
                assert not ok[0] and ok[1:].all()
        np.testing.assert_allclose(got[k], want, rtol=1e-10, atol=1e-12 * np.abs(want).max(initial=1.0))
    assert not got[8].any()


@pytest.mark.parametrize("kind", [StackEKF, StackIEKF])
def test_stack_prediction_on_copy_rows_is_the_dense_one(rng, kind):
    """The delayed-state process (copies declared) against the same F and Q without the declaration, for every
    run and for a subset of runs; set_state adopts an update's own arrays and copies anything else."""
    proc = DelayedStateProcess(ProcessModel(q_long=0.1, q_lat=0.02, q_yaw=1e-4), 3, AOA1_CLONE)

    class Dense:
        F, Q, dt = proc.F, proc.Q, proc.dt

    r = 4
    x0 = rng.standard_normal((r, proc.nx))
    P0 = spd_stack(rng, r, proc.nx)
    obs = Nonlinear(proc.nx, [0, 1, proc.nx - 1], True)
    a = kind(obs, proc, FilterConfig(kind="ekf"), x0, P0)
    b = kind(obs, Dense, FilterConfig(kind="ekf"), x0, P0)
    assert a.copy_predict is not None and b.copy_predict is None
    u = proc.augment_input(rng.standard_normal((r, 6)))
    for rows, uu in ((slice(None), u), (np.array([0, 2]), u[[0, 2]]), (slice(None), None)):
        a.predict(rows, uu)
        b.predict(rows, uu)
        assert relative(a.x, b.x) < 1e-14 and relative(a.P, b.P) < 1e-13
    x_new, P_new = a.x + 1.0, a.P * 2.0
    a.set_state(slice(None), x_new, P_new)
    assert a.x is x_new and a.P is P_new
    view = np.broadcast_to(P0[0], P0.shape)
    a.set_state(slice(None), x0, view)
    assert a.P is not view and a.x is not x0                    # a read-only view: both copied in
    np.testing.assert_array_equal(a.P, view)
    np.testing.assert_array_equal(a.x, x0)


def test_delayed_iekf_runs_do_not_depend_on_their_chunk():
    """The structured products are per run: an AoA1 delayed-state IEKF study's records are equal bit for bit in
    chunks of 1 and of 3 runs."""
    config = StudyConfig(scenario="join", method="aoa1", aoa1_dt=0.05, filter="iekf", duration=0.4)
    cache = VarianceCache()
    one, three = (run_monte_carlo(config, 4, seed=2, progress=False, cache=cache, chunk_runs=c) for c in (1, 3))
    assert all(a.arrays_equal(b) for a, b in zip(one.records, three.records))
