"""Marginal cost of one Monte Carlo run on the batched path against a bare filterpy EKF loop (pytest-benchmark).

Run: ``pytest tests/bench/bench_batched.py --benchmark-only -n 0 -s``.

* **ours**: runs of the default study (``StudyConfig()``: ``platoon``, RToF, EKF, 1201 steps at 200 Hz, PCRLB and
  snapshot bounds included) through :func:`tracking.studies.montecarlo.tasks.compute_chunk` on the batched path —
  measurement, filter, metrics and the run's record, everything a Monte Carlo run costs once the study's variances
  are cached. Marginal cost = (cost of N2 runs − cost of N1 runs) / (N2 − N1), N1 = 8, N2 = 40 (one chunk each);
* **bare**: filterpy's ``ExtendedKalmanFilter`` filtering 1201 steps of a comparable 6-state, 4-range model (the
  RToF ranges of :mod:`tracking.methods.vehicle` on a trajectory of the process model), ``predict`` / ``update``
  per step and nothing else.

The two are measured alternately, best of ``REPEATS``, in one run; the clock is the process's CPU time
(``time.process_time``), so other processes on a shared machine do not enter. Goal: ratio ≤ 0.5 (printed; no
timing assertion). Also printed: the serial throughput of ``run_monte_carlo`` on both paths.
"""

from __future__ import annotations

import time

from tests.bench.bare_filterpy import bare_ekf, rtof_problem
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo import run_monte_carlo
from tracking.studies.montecarlo.tasks import child_seed, compute_chunk
from tracking.studies.variances import VarianceCache

STEPS = 1201
N1, N2 = 8, 40
REPEATS = 3
GOAL = 0.5


def chunk_cost(config, cache, runs: int, offset: int) -> float:
    idx = list(range(offset, offset + runs))
    t0 = time.process_time()
    compute_chunk(config, [child_seed(0, i) for i in idx], idx, cache)
    return time.process_time() - t0


def test_batched_marginal_run_vs_bare_filterpy(benchmark):
    config = StudyConfig()
    assert config.duration is None
    cache = VarianceCache()
    compute_chunk(config, [child_seed(0, 0)], [0], cache)          # the study's variances, imports
    problem = rtof_problem(STEPS)
    bare, marginal = [], []
    for r in range(REPEATS):
        bare.append(bare_ekf(*problem))
        c1 = chunk_cost(config, cache, N1, 1000 * r)
        c2 = chunk_cost(config, cache, N2, 1000 * r + 500)
        marginal.append((c2 - c1) / (N2 - N1))
    benchmark.pedantic(chunk_cost, args=(config, cache, N1, 9000), rounds=1, iterations=1)
    ratio = min(marginal) / min(bare)
    t0 = time.perf_counter()
    study = run_monte_carlo(config, N2, seed=1, progress=False, cache=cache)
    t1 = time.perf_counter()
    rates = {"runs_per_s": N2 / (t1 - t0)}
    assert study.runs == N2
    benchmark.extra_info.update({"marginal_ms_per_run": min(marginal) * 1e3, "bare_ekf_ms": min(bare) * 1e3,
                                 "ratio": ratio, "goal": GOAL, **rates})
    print(f"\none filter loop: {min(marginal) * 1e3:.1f} ms CPU per additional {STEPS}-step run (measurement, filter, "
          f"metrics); bare filterpy EKF {STEPS} steps: {min(bare) * 1e3:.1f} ms; ratio {ratio:.2f} (goal <= {GOAL})")
    print(f"serial run_monte_carlo: {rates['runs_per_s']:.1f} runs/s")
