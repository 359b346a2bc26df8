"""Benchmarks of the RToF procedure (run with ``pytest tests/bench/bench_procedures_rtof.py --benchmark-only -n 0``).

* Cost per window (one 5 ms window = one measured [d11, d12, d21, d22]) of the fast path against the waveform path,
  as a ratio measured in one run: the fast path must be ≥ 1000× cheaper.
* A whole platoon-like scenario on the fast path, 4000 steps (20 s at 200 Hz) × K = 100 trials through
  :func:`measurement.procedures.base.measure`: must take well under a second.
"""

import time

import numpy as np

from measurement.link import link_geometry
from measurement.presets import TABLE_I_HIGH, TABLE_I_LOW
from measurement.procedures.base import measure
from measurement.procedures.rtof import RToFProcedure


def platoon_link(n: int):
    """Target straight ahead, longitudinally parallel, receding from 5 m to 18 m over n steps at 200 Hz."""
    y = np.linspace(5.0, 18.0, n)
    tx = np.zeros((n, 2, 2))
    tx[:, 0, 1] = y
    tx[:, 1, 0] = 1.6
    tx[:, 1, 1] = y
    return link_geometry(np.arange(n) / 200.0, tx, np.zeros(n), 1.6)


def test_rtof_cost_per_window_fast_vs_waveform(benchmark):
    """Both paths timed alternately, best of five each, in CPU time of this process (``time.process_time``, so that
    other jobs on a shared machine do not skew the ratio); pytest-benchmark reports the fast path's wall time."""
    proc, params = RToFProcedure(), TABLE_I_LOW
    rng = np.random.default_rng(1)
    wave_link, wave_draws = platoon_link(4), 250
    fast_link, fast_draws = platoon_link(2000), 100
    t_wave = t_fast = np.inf
    for _ in range(5):
        t0 = time.process_time()
        proc.sample(wave_link, params, rng, wave_draws, "waveform")
        t_wave = min(t_wave, (time.process_time() - t0) / (4 * wave_draws))
        t0 = time.process_time()
        proc.sample(fast_link, params, rng, fast_draws, "fast")
        t_fast = min(t_fast, (time.process_time() - t0) / (2000 * fast_draws))
    benchmark.pedantic(lambda: proc.sample(fast_link, params, rng, fast_draws, "fast"), rounds=3, iterations=1)
    ratio = t_wave / t_fast
    benchmark.extra_info.update({"waveform_s_per_window": t_wave, "fast_s_per_window": t_fast, "ratio": ratio})
    print(f"\nRToF cost per window: waveform {t_wave * 1e6:.1f} µs, fast {t_fast * 1e9:.1f} ns, ratio {ratio:.0f}")
    assert ratio >= 1000.0


def test_rtof_scenario_fast_path_4000_steps_k100(benchmark):
    """measure() over 4000 steps × K = 100, both noise conditions; asserted on CPU time (best of three)."""
    proc = RToFProcedure()
    link = platoon_link(4000)
    rng = np.random.default_rng(2)

    def run():
        return [measure(proc, link, params, rng, trials=100, path="fast") for params in (TABLE_I_LOW, TABLE_I_HIGH)]

    cpu = np.inf
    for _ in range(3):
        t0 = time.process_time()
        out = run()
        cpu = min(cpu, (time.process_time() - t0) / 2)
    assert all(m.valid.all() for m in out)
    benchmark.pedantic(run, rounds=2, iterations=1)
    benchmark.extra_info.update({"cpu_seconds_per_condition": cpu, "real_time_factor": 20.0 / cpu})
    print(f"\nRToF 4000 steps x K=100, one noise condition: {cpu:.3f} s CPU ({20.0 / cpu:.0f}x faster than real time)")
    assert cpu < 0.5
