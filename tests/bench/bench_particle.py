"""Per-step cost of the particle filter ``pf`` against the EKF adapter, as ratios measured in one run
(pytest-benchmark).

Run: ``pytest tests/bench/bench_particle.py --benchmark-only -s``.

Both filter the same 400-step measurement sequence (``tests/bench/bench_filters.problem``: RToF and AoA1 with the
methods' fast kernels) through :func:`tracking.filters.run.run_filter`; the PF at N = 250, 1000 and 4000
particles. Timed alternately, best of ``REPEATS``, on the process's CPU clock (``time.process_time``), so other
processes on a shared machine do not enter. Target (DESIGN.md): a particle filter run ≤ 20 × an EKF run, at the N
the consistency studies use (:data:`tracking.filters.protocol.DEFAULT_PARTICLES`).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from tracking.filters.protocol import DEFAULT_PARTICLES, FilterConfig
from tracking.filters.run import run_filter
from tracking.methods.observation import observation_function
from tracking.models.vehicle import ProcessModel, sample_trajectory

STEPS = 400
REPEATS = 2
X0 = np.array([0.2, 8.0, 0.1, 1.5, 0.02, 0.0])
P0 = np.diag([0.1, 0.1, 0.3, 0.3, 0.02, 0.01]) ** 2


def problem(method):
    process = ProcessModel(q_long=0.5, q_lat=0.05, q_yaw=1e-3)
    obs = observation_function(method, 1.6, 1.6, process.dt)
    rng = np.random.default_rng(7)
    X = sample_trajectory(X0, STEPS, rng, process)
    var = np.tile(np.where(obs.angular, 1e-3, 0.02) ** 2, (STEPS, 1))
    if method == "aoa1":
        var[:, 4] = 0.1**2
        var[:, 5] = 1.5e-3**2
    z = obs.h(X) + np.sqrt(var) * rng.standard_normal(var.shape)
    return process, obs, z, var


def cpu_time(process, obs, z, var, config):
    t0 = time.process_time()
    run_filter(obs, process, config, X0, P0, z, var)
    return time.process_time() - t0


@pytest.mark.parametrize("method", ["rtof", "aoa1"])
def test_particle_cost_per_step(benchmark, method):
    process, obs, z, var = problem(method)
    ekf = FilterConfig(kind="ekf")
    pfs = {n: FilterConfig(kind="pf", particles=n, seed=0) for n in sorted({250, 1000, 4000, DEFAULT_PARTICLES})}
    times = {"ekf": []} | {n: [] for n in pfs}
    for _ in range(REPEATS):
        times["ekf"].append(cpu_time(process, obs, z, var, ekf))
        for n, cfg in pfs.items():
            times[n].append(cpu_time(process, obs, z, var, cfg))
    benchmark.pedantic(run_filter, args=(obs, process, pfs[1000], X0, P0, z, var), rounds=1, iterations=1)
    base = min(times["ekf"])
    ratios = {n: min(times[n]) / base for n in pfs}
    benchmark.extra_info.update({"ekf_us_per_step": base / STEPS * 1e6}
                                | {f"pf{n}_ratio": r for n, r in ratios.items()})
    print(f"\n{method}: EKF {base / STEPS * 1e6:.1f} us/step; PF " +
          ", ".join(f"N={n}: {min(times[n]) / STEPS * 1e6:.0f} us/step ({r:.1f}x)" for n, r in ratios.items()))
    assert ratios[DEFAULT_PARTICLES] <= 20.0
