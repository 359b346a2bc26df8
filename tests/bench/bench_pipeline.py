"""Cost of the run pipeline where it is largest (pytest-benchmark; ratios measured in one run, no timing assertion).

Run: ``pytest tests/bench/bench_pipeline.py --benchmark-only -n 0 -p no:randomly -s``.

* **matched-truth Monte Carlo run / bare filterpy EKF loop**: the marginal CPU cost of one more run of the default
  study with ``truth="matched"`` (``platoon``, RToF, EKF, 1201 steps at 200 Hz: its own truth, its σ_w² sampled at
  that truth with K = 100 draws per step, its measurement, the one filter loop, NEES, snapshot bound and PCRLB on
  its truth, its record) through :func:`tracking.studies.montecarlo.tasks.compute_chunk`, as
  (cost of N2 runs − cost of N1 runs) / (N2 − N1), one chunk each; against filterpy's ``ExtendedKalmanFilter``
  filtering the same number of steps of a 6-state, 4-range model (:func:`bare_ekf`, ``predict`` / ``update`` and
  nothing else). Goal (docs/BENCHMARKS.md): ≤ 0.25.
* **AoA1 at its 100 ms baseline with the IEKF / AoA2 with the EKF**: the CPU time of
  ``vlp-track mc --scenario join --method aoa1 --aoa1-dt 0.1 --filter iekf`` against the same study with
  ``--method aoa2 --filter ekf`` (``RUNS`` runs each, variances cached, as a study after its first run). Goal ≤ 2.

Each side is measured ``REPEATS`` times, alternating, best of each; the clock is the process's CPU time
(``time.process_time``), so other processes on a shared machine do not enter.
"""

from __future__ import annotations

import time

from tests.bench.bare_filterpy import bare_ekf, rtof_problem
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo import run_monte_carlo
from tracking.studies.montecarlo.tasks import child_seed, compute_chunk
from tracking.studies.tracked_run import prepare_study
from tracking.studies.variances import VarianceCache

STEPS = 1201
N1, N2 = 4, 20
RUNS = 8
REPEATS = 3
MATCHED_GOAL = 0.25
AOA1_GOAL = 2.0


def chunk_cost(config, cache, shared, runs: int, offset: int) -> float:
    idx = list(range(offset, offset + runs))
    t0 = time.process_time()
    compute_chunk(config, [child_seed(0, i) for i in idx], idx, cache, shared)
    return time.process_time() - t0


def test_matched_run_vs_bare_filterpy(benchmark):
    config = StudyConfig(truth="matched")
    cache = VarianceCache()
    shared = prepare_study(config, cache)
    chunk_cost(config, cache, shared, 1, 0)                  # imports, first-use tables
    problem = rtof_problem(STEPS)
    bare, marginal = [], []
    for r in range(REPEATS):
        bare.append(bare_ekf(*problem))
        c1 = chunk_cost(config, cache, shared, N1, 1000 * r + 1)
        c2 = chunk_cost(config, cache, shared, N2, 1000 * r + 500)
        marginal.append((c2 - c1) / (N2 - N1))
    benchmark.pedantic(chunk_cost, args=(config, cache, shared, N1, 9000), rounds=1, iterations=1)
    ratio = min(marginal) / min(bare)
    benchmark.extra_info.update({"marginal_ms_per_run": min(marginal) * 1e3, "bare_ekf_ms": min(bare) * 1e3,
                                 "ratio": ratio, "goal": MATCHED_GOAL})
    print(f"\nmatched-truth Monte Carlo run: {min(marginal) * 1e3:.1f} ms CPU per additional {STEPS}-step run; "
          f"bare filterpy EKF {STEPS} steps: {min(bare) * 1e3:.1f} ms; ratio {ratio:.2f} (goal <= {MATCHED_GOAL})")


def study_cost(config, cache) -> float:
    t0 = time.process_time()
    study = run_monte_carlo(config, RUNS, seed=1, progress=False, cache=cache)
    assert study.runs == RUNS
    return time.process_time() - t0


def test_aoa1_iekf_study_vs_aoa2_ekf(benchmark):
    aoa1 = StudyConfig(scenario="join", method="aoa1", aoa1_dt=0.1, filter="iekf")
    aoa2 = StudyConfig(scenario="join", method="aoa2", filter="ekf")
    cache = VarianceCache()
    for config in (aoa1, aoa2):
        run_monte_carlo(config, 1, seed=0, progress=False, cache=cache)      # variances, imports
    t1, t2 = [], []
    for _ in range(REPEATS):
        t1.append(study_cost(aoa1, cache))
        t2.append(study_cost(aoa2, cache))
    benchmark.pedantic(study_cost, args=(aoa2, cache), rounds=1, iterations=1)
    ratio = min(t1) / min(t2)
    benchmark.extra_info.update({"aoa1_iekf_s": min(t1), "aoa2_ekf_s": min(t2), "ratio": ratio, "goal": AOA1_GOAL})
    print(f"\njoin, {RUNS} runs: AoA1 (dt 0.1 s) + IEKF {min(t1):.2f} s CPU, AoA2 + EKF {min(t2):.2f} s; ratio "
          f"{ratio:.2f} (goal <= {AOA1_GOAL})")
