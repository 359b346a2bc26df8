"""Monte Carlo throughput (tracking.studies.montecarlo.run_monte_carlo): serial, 1 and 2 local Dask workers
(pytest-benchmark).

Run: ``pytest tests/bench/bench_montecarlo.py --benchmark-only -n 0 -s``.

A study = ``RUNS`` full ``platoon`` runs (6 s at 200 Hz, RToF, EKF, fast path, PCRLB included). Throughput = runs
computed per second of compute wall time (:attr:`MonteCarloResult.throughput`: from the first task to the last
result, after the cluster has started and every worker has imported the pipeline; cluster start-up is printed
separately). Each configuration is measured ``REPEATS`` times, alternating, best of each (a shared machine
disturbs single measurements). Target (issue 5): 2 workers ≥ 1.7 × the throughput of 1 worker. Also printed: the
variance draws of a scenario-truth study with the shared variances broadcast once vs each worker's own memo, and
the same runs on a plain 1- and 2-process pool (no Dask): the ceiling the machine allows at that moment (other jobs
on a shared machine lower it; compare the Dask ratio with it), and how many of the machine's cores were busy during
each best study (all processes: ≈ 1 + the serial overhead during a 1-worker study on an otherwise idle machine; ≈ 2
means another job held the second core and no ratio above ~1 was possible).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest
from distributed import LocalCluster

from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo import compute_run, run_monte_carlo
from tracking.studies.variances import VarianceCache

RUNS = 40
REPEATS = 3
TARGET_RATIO = 1.7


def _cpu_ticks():
    """(busy, total) CPU ticks of the whole machine (Linux /proc/stat; None elsewhere)."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
    except OSError:
        return None
    return sum(v) - v[3] - v[4], sum(v)


def _cores_busy(before, after) -> float:
    """Average number of busy cores between two :func:`_cpu_ticks` readings (all processes, ours included)."""
    if before is None or after is None or after[1] == before[1]:
        return float("nan")
    return (after[0] - before[0]) / (after[1] - before[1]) * os.cpu_count()


def _pool_throughput(cfg, n_proc: int, runs: int) -> float:
    """Runs per second of the same runs on a plain process pool (no Dask): what the machine allows right now."""
    children = np.random.SeedSequence(4000).spawn(runs + n_proc)
    with ProcessPoolExecutor(n_proc, mp_context=multiprocessing.get_context("spawn")) as pool:
        list(pool.map(compute_run, [cfg] * n_proc, children[:n_proc], range(n_proc)))      # imports, variances
        t0 = time.perf_counter()
        list(pool.map(compute_run, [cfg] * runs, children[n_proc:], range(runs)))
        return runs / (time.perf_counter() - t0)


def _cluster(n):
    t0 = time.perf_counter()
    c = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=None,
                     scheduler_kwargs={"dashboard_address": ":0"}, silence_logs=logging.ERROR)
    return c, time.perf_counter() - t0


@pytest.mark.parametrize("truth", ["matched", "scenario"])
def test_montecarlo_throughput(benchmark, truth):
    cfg = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth=truth)
    c1, start1 = _cluster(1)
    c2, start2 = _cluster(2)
    try:
        run_monte_carlo(cfg, 2, seed=99, progress=False)                            # imports, scenario memo
        for c in (c1, c2):
            run_monte_carlo(cfg, 2, seed=99, scheduler=c.scheduler_address, progress=False)
        best = {"serial": 0.0, "1 worker": 0.0, "2 workers": 0.0}
        busy = {name: float("nan") for name in best}
        results = {}
        for rep in range(REPEATS):
            seed = 1000 + rep
            # serial: a fresh memo, so that the shared variances are drawn once per study, as on Dask
            for name, kw in (("serial", {"cache": VarianceCache()}), ("1 worker", {"scheduler": c1.scheduler_address}),
                             ("2 workers", {"scheduler": c2.scheduler_address})):
                ticks = _cpu_ticks()
                r = run_monte_carlo(cfg, RUNS, seed=seed, progress=False, **kw)
                results[name] = r
                if r.throughput > best[name]:
                    best[name], busy[name] = r.throughput, _cores_busy(ticks, _cpu_ticks())
        memo = run_monte_carlo(cfg, RUNS, seed=2000, scheduler=c2.scheduler_address, progress=False,
                               broadcast_variances=False)
        benchmark.pedantic(run_monte_carlo, args=(cfg, RUNS), kwargs={"seed": 3000, "progress": False,
                           "scheduler": c2.scheduler_address}, rounds=1, iterations=1)
    finally:
        c1.close()
        c2.close()
    pool = {n: _pool_throughput(cfg, n, RUNS) for n in (1, 2)}
    ratio = best["2 workers"] / best["1 worker"]
    per_run = sum(rec.wall_time for rec in results["serial"].records) / RUNS
    benchmark.extra_info.update({f"throughput_{k.replace(' ', '_')}": v for k, v in best.items()})
    benchmark.extra_info.update({"ratio_2_over_1": ratio, "load_average": os.getloadavg(),
                                 "pool_ratio_2_over_1": pool[2] / pool[1]})
    print(f"\n{truth} truth, {RUNS} runs of platoon/rtof/ekf ({results['serial'].aggregates.t.size} steps, mean "
          f"run {per_run * 1e3:.0f} ms), load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    for name, v in best.items():
        print(f"  {name:>9}: {v:6.2f} runs/s (best of {REPEATS}); variance draws "
              f"{results[name].variance_computations}; machine cores busy meanwhile {busy[name]:.2f} "
              f"(all processes)")
    print(f"  2 workers / 1 worker: {ratio:.2f} (target >= {TARGET_RATIO}); cluster start-up {start1:.1f} s "
          f"(1 worker), {start2:.1f} s (2 workers)")
    print(f"  plain process pool (no Dask, each process its own variance memo): {pool[1]:.2f} runs/s with 1, "
          f"{pool[2]:.2f} with 2 processes: ratio {pool[2] / pool[1]:.2f} (the machine's ceiling right now)")
    print(f"  shared variances broadcast once: {results['2 workers'].variance_computations} draw(s); each "
          f"worker's own memo: {memo.variance_computations} draw(s), {memo.throughput:.2f} runs/s")
    assert ratio >= TARGET_RATIO, (
        f"2 workers give {ratio:.2f}x the throughput of 1 (target {TARGET_RATIO}); a plain 2-process pool gave "
        f"{pool[2] / pool[1]:.2f}x at the same time, load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
