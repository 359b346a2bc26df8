"""The benchmarks' reference: filterpy's ``ExtendedKalmanFilter`` over a measurement sequence, ``predict`` /
``update`` per step and nothing else, on a 6-state vehicle trajectory of the process model (used by
bench_batched.py, bench_pipeline.py and bench_filters.py; not a test module)."""

from __future__ import annotations

import time

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from tracking.methods.observation import observation_function
from tracking.models.vehicle import NX, ProcessModel, sample_trajectory

X0 = np.array([0.2, 8.0, 0.1, 1.5, 0.02, 0.0])
P0 = np.diag([0.1, 0.1, 0.3, 0.3, 0.02, 0.01]) ** 2


def rtof_problem(steps: int):
    """(process, obs, z, var): a trajectory of the process model over ``steps`` and its four RToF ranges with
    2 cm noise."""
    process = ProcessModel(q_long=0.5, q_lat=0.05, q_yaw=1e-3)
    obs = observation_function("rtof", 1.6, 1.6, process.dt)
    rng = np.random.default_rng(7)
    X = sample_trajectory(X0, steps, rng, process)
    var = np.full((steps, 4), 0.02**2)
    z = obs.h(X) + np.sqrt(var) * rng.standard_normal(var.shape)
    return process, obs, z, var


def bare_ekf(process, obs, z, var) -> float:
    """CPU seconds of filterpy's EKF over ``z`` from (X0, P0); angular observations with the method's wrapped
    residual (filterpy's default, np.subtract, otherwise)."""
    f = ExtendedKalmanFilter(NX, obs.n_obs)
    f.x, f.P, f.F, f.Q = X0.copy(), P0.copy(), process.F, process.Q
    cache = {}

    def HJ(x):
        h, H = obs.h_and_jacobian(x)
        cache["h"] = h
        return H
    residual = obs.residual if obs.any_angular else np.subtract
    t0 = time.process_time()
    for k in range(z.shape[0]):
        if k:
            f.predict()
        f.update(z[k], HJ, lambda x: cache["h"], R=np.diag(var[k]), residual=residual)
    return time.process_time() - t0
