"""Cost of the particle filter ``pf`` per run-step against the EKF on the same measurements (pytest-benchmark).

Run: ``pytest tests/bench/bench_particle.py --benchmark-only -n 0 -s``.

One prepared matched-truth platoon/RToF study (:func:`tracking.studies.vehicle_run.prepare_vehicle_run`: the same
measurements, R, priors and track initiators), ``STEPS`` steps, filtered through the one loop
(:func:`tracking.filters.loop.run_filters`) as a Monte Carlo chunk does: ``RUNS`` runs stacked, by the EKF and by
``pf`` at N = 250, 1000 and 4000 (and the default). Each is timed alternately with the EKF, best of ``REPEATS``, on
the process's CPU time (``time.process_time``: robust to the load of a shared machine), in one pytest run; the
ratio is pf / EKF per run-step. The bench records the ratios (``extra_info``) and prints them; it asserts no timing.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from tracking.filters.loop import run_filters
from tracking.filters.protocol import DEFAULT_PARTICLES, FilterConfig
from tracking.studies.config import StudyConfig
from tracking.studies.seeds import filter_seed
from tracking.studies.vehicle_run import prepare_vehicle_run

REPEATS = 2
RUNS = 10
STEPS = 200


@pytest.fixture(scope="module")
def preps():
    config = StudyConfig(scenario="platoon", method="rtof", truth="matched", duration=STEPS * 0.005)
    children = np.random.SeedSequence(0).spawn(RUNS)
    return [prepare_vehicle_run(config, child) for child in children]


def filtered(preps, kind, particles=DEFAULT_PARTICLES) -> float:
    first = preps[0]

    def stack(name):
        return np.stack([getattr(p, name) for p in preps])

    t0 = time.process_time()
    run_filters(first.obs, first.process, FilterConfig(kind=kind, particles=particles), stack("x_hat0"),
                stack("P0"), stack("z"), stack("R_filter"), stack("inputs"), None, [p.initiator for p in preps],
                seeds=[filter_seed(p.ss) for p in preps])
    return time.process_time() - t0


@pytest.mark.parametrize("particles", [250, DEFAULT_PARTICLES, 1000, 4000])
def test_pf_cost_per_run_step(benchmark, preps, particles):
    ekf, pf = [], []
    for _ in range(REPEATS):
        ekf.append(filtered(preps, "ekf"))
        pf.append(filtered(preps, "pf", particles))
    benchmark.pedantic(filtered, args=(preps, "pf", particles), rounds=1, iterations=1)
    per = RUNS * preps[0].z.shape[0]
    ratio = min(pf) / min(ekf)
    benchmark.extra_info.update({"particles": particles, "pf_s_per_run_step": min(pf) / per,
                                 "ekf_s_per_run_step": min(ekf) / per, "ratio": ratio, "runs": RUNS,
                                 "steps": preps[0].z.shape[0]})
    print(f"\nplatoon/rtof matched, {RUNS} runs x {preps[0].z.shape[0]} steps: pf N = {particles}: "
          f"{1e3 * min(pf) / per:.3f} ms per run-step, EKF {1e3 * min(ekf) / per:.4f} ms, ratio {ratio:.1f}")
