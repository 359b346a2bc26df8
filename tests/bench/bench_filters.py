"""Per-step cost of the EKF / UKF adapter (tracking.filters) against bare filterpy (pytest-benchmark).

Run: ``pytest tests/bench/bench_filters.py --benchmark-only -n 0 -s``.

Both sides filter the same 1000-step measurement sequence of one method with the same h / H functions (the
method's fast kernels): bare filterpy is its ``predict`` / ``update`` called in a loop (EKF: ``update(z,
HJacobian, Hx, R, residual)``; UKF: ``MerweScaledSigmaPoints`` with scipy's Cholesky, ``hx`` per sigma point,
``residual_z`` for angles); the adapter adds shapes, per-step R, gating, NIS, the PD check, bookkeeping, and
vectorises the UKF's sigma-point loops. The two are timed alternately, best of ``REPEATS``, in one run, so the
ratio is robust to the machine's load; the clock is the process's CPU time (``time.process_time``), so other
processes on a shared machine do not enter. Target: adapter ≤ 1.3 × bare per step.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from filterpy.kalman import MerweScaledSigmaPoints, UnscentedKalmanFilter

from tests.bench.bare_filterpy import P0, X0, bare_ekf
from tracking.filters.loop import run_filter
from tracking.filters.protocol import FilterConfig
from tracking.methods.observation import observation_function
from tracking.models.vehicle import NX, ProcessModel, sample_trajectory

N = 1000
REPEATS = 5


def problem(method):
    process = ProcessModel(q_long=0.5, q_lat=0.05, q_yaw=1e-3)
    obs = observation_function(method, 1.6, 1.6, process.dt)
    rng = np.random.default_rng(7)
    X = sample_trajectory(X0, N, rng, process)
    var = np.tile(np.where(obs.angular, 1e-3, 0.02) ** 2, (N, 1))
    if method == "aoa1":
        var[:, 4] = 0.1**2
        var[:, 5] = 1.5e-3**2
    z = obs.h(X) + np.sqrt(var) * rng.standard_normal(var.shape)
    return process, obs, z, var


def bare_ukf(process, obs, z, var):
    points = MerweScaledSigmaPoints(NX, alpha=1.0, beta=2.0, kappa=0.0)
    F = process.F
    single = observation_function(obs.name, obs.L, obs.D, obs.dt)
    f = UnscentedKalmanFilter(NX, obs.n_obs, process.dt, hx=lambda s: single.h_and_jacobian(s)[0],
                              fx=lambda s, dt: F @ s, points=points,
                              residual_z=obs.residual if obs.any_angular else None)
    f.x, f.P, f.Q = X0.copy(), P0.copy(), process.Q
    f.sigmas_f = points.sigma_points(f.x, f.P)
    t0 = time.process_time()
    for k in range(N):
        if k:
            f.predict()
        f.update(z[k], R=np.diag(var[k]))
    return time.process_time() - t0


def adapter(process, obs, z, var, kind):
    t0 = time.process_time()
    run_filter(obs, process, FilterConfig(kind=kind), X0, P0, z, var)
    return time.process_time() - t0


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("method", ["pdoa", "rtof", "aoa2", "aoa1", "rtof+aoa2"])
def test_adapter_cost_per_step(benchmark, method, kind):
    process, obs, z, var = problem(method)
    bare_fn = bare_ekf if kind == "ekf" else bare_ukf
    bare, ours = [], []
    for _ in range(REPEATS):
        bare.append(bare_fn(process, obs, z, var))
        ours.append(adapter(process, obs, z, var, kind))
    benchmark.pedantic(run_filter, args=(obs, process, FilterConfig(kind=kind), X0, P0, z, var), rounds=3,
                       iterations=1)
    ratio = min(ours) / min(bare)
    benchmark.extra_info.update({"adapter_us_per_step": min(ours) / N * 1e6, "bare_us_per_step": min(bare) / N * 1e6,
                                 "ratio": ratio})
    print(f"\n{method:10s} {kind}: adapter {min(ours) / N * 1e6:6.1f} us/step, bare filterpy "
          f"{min(bare) / N * 1e6:6.1f} us/step, ratio {ratio:.2f}")
    assert ratio <= 1.3
