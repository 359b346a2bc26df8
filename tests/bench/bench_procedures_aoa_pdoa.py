"""Benchmarks of the PDoA, AoA2 and AoA1 procedures (pytest-benchmark; skipped by the default run).

Run: ``pytest tests/bench/bench_procedures_aoa_pdoa.py --benchmark-only -n 0``.

* ``test_cost_per_window_ratio``: cost of one 5 ms window on each path, in one run. The fast path is timed by
  pytest-benchmark on a scenario-sized batch (1000 steps × 100 draws, vectorised as the procedures run it); the
  waveform path by ``perf_counter`` on a few windows (it costs ~N = 50 000 samples per channel). Target: ≥ 1000×.
* ``test_scenario_fast``: a whole 4000-step scenario (20 s at 200 Hz: the target pulls away from 5 to 31 m at
  1.3 m/s, fast enough for AoA1's validity) × K = 100 on the fast path through
  :func:`measurement.procedures.base.measure` — variances depend only on geometry and condition, so this is the
  cost of computing them once per scenario. Target: well under 1 s per method. (On a scenario where every step is
  invalid the NaN draws make ``base.residual``'s ``wrap_angle`` several times slower.)
"""

import time

import numpy as np
import pytest

from measurement.link import link_geometry
from measurement.presets import TABLE_I_HIGH
from measurement.procedures.aoa import AoA2Procedure
from measurement.procedures.aoa1 import AoA1Procedure
from measurement.procedures.base import measure
from measurement.procedures.pdoa import PDoAProcedure

PROCEDURES = {"pdoa": PDoAProcedure(), "aoa2": AoA2Procedure(), "aoa1": AoA1Procedure()}


def platoon(n: int, gap0: float = 5.0, gap1: float = 18.0, v_ego: float = 25.0) -> object:
    """Straight platoon-like geometry: TX1 from gap0 to gap1 ahead, parallel, with odometry (200 Hz)."""
    dt = 1 / 200
    y = np.linspace(gap0, gap1, n)
    tx = np.zeros((n, 2, 2))
    tx[:, 0, 1] = y
    tx[:, 1] = tx[:, 0] + [1.6, 0.0]
    ego = np.full(n, v_ego * dt)
    tgt = ego + np.diff(y, prepend=y[0])
    ego[0] = tgt[0] = 0.0
    return link_geometry(np.arange(n) * dt, tx, np.zeros(n), 1.6, ego_step_distance=ego, target_step_distance=tgt)


@pytest.mark.parametrize("method", list(PROCEDURES))
def test_cost_per_window_ratio(benchmark, method):
    proc = PROCEDURES[method]
    params = TABLE_I_HIGH
    n_fast, k_fast = 1000, 100
    link = platoon(n_fast)
    rng = np.random.default_rng(1)
    benchmark.pedantic(proc.sample, args=(link, params, rng, k_fast), kwargs={"path": "fast"}, rounds=5,
                       warmup_rounds=1)
    fast = benchmark.stats.stats.mean / (n_fast * k_fast)
    small = platoon(2)
    k_wave = 10
    t0 = time.perf_counter()
    proc.sample(small, params, rng, k_wave, path="waveform")
    wave = (time.perf_counter() - t0) / (2 * k_wave)
    ratio = wave / fast
    benchmark.extra_info.update({"fast_s_per_window": fast, "waveform_s_per_window": wave, "ratio": ratio})
    print(f"\n{method}: fast {fast * 1e6:.3f} us/window, waveform {wave * 1e3:.2f} ms/window, ratio {ratio:.0f}")
    assert ratio >= 1000


@pytest.mark.parametrize("method", list(PROCEDURES))
def test_scenario_fast(benchmark, method):
    proc = PROCEDURES[method]
    link = platoon(4000, 5.0, 31.0)
    rng = np.random.default_rng(2)
    res = benchmark.pedantic(measure, args=(proc, link, TABLE_I_HIGH, rng), kwargs={"trials": 100}, rounds=3,
                             warmup_rounds=1)
    mean = benchmark.stats.stats.mean
    benchmark.extra_info.update({"steps": 4000, "trials": 100, "seconds": mean, "valid_steps": int(res.valid.sum())})
    print(f"\n{method}: 4000 steps x 100 trials in {mean:.3f} s ({int(res.valid.sum())} valid steps)")
    assert mean < 1.0
