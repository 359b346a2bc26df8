"""Cost of the rerun recording against the run it records (pytest-benchmark), measured as a ratio in one run.

Run: ``pytest tests/bench/bench_recording.py --benchmark-only -n 0 -s``.

For each case the run (tracking.studies.tracked_run.run_study, variances cached as in a Monte Carlo study, and also
uncached as in a fresh ``vlp-track run``) and the in-memory recording of it
(tracking.views.rerun.writer.recording_bytes: logging, blueprint, encoding; rerun already imported) are timed by CPU
time (``time.process_time``, best of ``REPEATS``).
Target (issue 6: "logging must not dominate run time"): the recording costs less than the uncached run it
records, and at most ``MAX_RATIO_CACHED`` times the cached one.
"""

from __future__ import annotations

import time

import pytest

from scenarios.registry import get
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache
from tracking.views import rerun as recording

REPEATS = 5
MAX_RATIO_UNCACHED = 1.0
MAX_RATIO_CACHED = 1.5


def best_cpu(fn, repeats=REPEATS):
    best = None
    for _ in range(repeats):
        c0 = time.process_time()
        out = fn()
        dt = time.process_time() - c0
        best = dt if best is None or dt < best else best
    return best, out


@pytest.mark.parametrize("method,kind", [("rtof", "ekf"), ("rtof+aoa2", "ukf"), ("aoa1", "ekf")])
def test_recording_cost_vs_run(benchmark, method, kind):
    cfg = StudyConfig(scenario="platoon", method=method, filter=kind)
    uncached, _ = best_cpu(lambda: run_study(cfg, 1, cache=VarianceCache()), repeats=2)
    cache = VarianceCache()
    run_study(cfg, 0, cache=cache)
    cached, result = best_cpu(lambda: run_study(cfg, 1, cache=cache))
    scn = get("platoon")
    recording.recording_bytes(result, scenario=scn)                       # imports rerun, warms its caches
    rec, (data, _) = best_cpu(lambda: recording.recording_bytes(result, scenario=scn))
    benchmark.pedantic(recording.recording_bytes, args=(result,), kwargs={"scenario": scn}, rounds=3, iterations=1)
    benchmark.extra_info.update({"run_cpu_s": cached, "run_uncached_cpu_s": uncached, "recording_cpu_s": rec,
                                 "ratio_cached": rec / cached, "ratio_uncached": rec / uncached,
                                 "bytes": len(data)})
    print(f"\n{method:10s} {kind}: {result.n_steps} steps; run {cached * 1e3:.0f} ms CPU (uncached "
          f"{uncached * 1e3:.0f} ms), recording {rec * 1e3:.0f} ms ({len(data) / 1e6:.1f} MB): "
          f"{rec / cached:.2f}x the cached run, {rec / uncached:.2f}x the uncached one")
    assert rec / uncached <= MAX_RATIO_UNCACHED
    assert rec / cached <= MAX_RATIO_CACHED
