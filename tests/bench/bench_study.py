"""Real-time factor of a whole tracked run (tracking.studies.tracked_run.run_study) on one core (pytest-benchmark).

Run: ``pytest tests/bench/bench_study.py --benchmark-only -n 0 -s``.

A run = the scenario's geometry, one measurement draw per step from the procedure's fast path with the variances
already cached (the first call fills the cache), the filter at every step, NEES, the snapshot CRLB and the PCRLB.
Real-time factor = simulated time / CPU time of the run (``time.process_time``, best of ``REPEATS``: one core, not
disturbed by other processes on a shared machine; the wall-clock factor is printed too). Targets (issue 5, full
``platoon``, 6 s at 200 Hz): ≥ 50× with the EKF, ≥ 15× with the UKF. The time split (measurement draw, filter,
the rest) is printed.
"""

from __future__ import annotations

import time

import pytest

from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache

REPEATS = 5
TARGET = {"ekf": 50.0, "ukf": 15.0}


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("method", ["rtof", "pdoa", "aoa2", "aoa1", "rtof+aoa2"])
def test_platoon_real_time_factor(benchmark, method, kind):
    cache = VarianceCache()
    cfg = StudyConfig(scenario="platoon", method=method, filter=kind)
    run_study(cfg, 0, cache=cache)                              # fills the variance cache
    best = None
    for seed in range(1, REPEATS + 1):
        t0, c0 = time.perf_counter(), time.process_time()
        r = run_study(cfg, seed, cache=cache)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if best is None or cpu < best[0]:
            best = (cpu, r, wall)
    benchmark.pedantic(run_study, args=(cfg, 99), kwargs={"cache": cache}, rounds=3, iterations=1)
    cpu, r, wall = best
    rtf = r.duration / cpu
    benchmark.extra_info.update({"real_time_factor": rtf, "wall_real_time_factor": r.duration / wall,
                                 "filter_s": r.filter_wall_time, "measurement_s": r.measurement_wall_time,
                                 "cpu_s": cpu})
    print(f"\n{method:10s} {kind}: {r.n_steps} steps ({r.duration:.2f} s) in {cpu * 1e3:.1f} ms CPU -> {rtf:.0f}x real "
          f"time ({r.duration / wall:.0f}x by wall clock; filter {r.filter_wall_time * 1e3:.1f} ms, measurement "
          f"{r.measurement_wall_time * 1e3:.1f} ms wall)")
    assert rtf >= TARGET[kind]
