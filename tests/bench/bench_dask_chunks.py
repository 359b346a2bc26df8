"""Two local Dask workers against serial, whole study wall clock (cluster start and shutdown included), at two study
sizes (pytest-benchmark).

Run: ``pytest tests/bench/bench_dask_chunks.py --benchmark-only -n 0 -p no:randomly -s``.

A study = ``runs`` full ``platoon`` runs (6 s at 200 Hz, RToF, EKF, fast path, PCRLB included), scenario truth, in
this process (imports done). Serial: :func:`tracking.studies.montecarlo.run_monte_carlo` with no workers. Dask:
``workers=2`` (a new local cluster each time; runs in chunks of
:func:`tracking.studies.montecarlo.tasks.chunk_size`, the shared study work scattered once). Wall time of the call
(:attr:`MonteCarloResult.wall_time`), the two alternated, best of ``REPEATS``; printed with the ratio dask / serial
(< 1: the cluster pays off). No timing assertion. The end-to-end numbers of docs/MONTE_CARLO.md's "when a cluster is
worth it" table are ``vlp-track mc`` from the command line (process start included), measured as it says.
"""

from __future__ import annotations

import pytest

from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo import run_monte_carlo
from tracking.studies.montecarlo.tasks import chunk_size

REPEATS = 2


@pytest.mark.parametrize("runs", [20, 100])
def test_two_workers_against_serial(benchmark, runs):
    cfg = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth="scenario")
    run_monte_carlo(cfg, 1, seed=0, progress=False)                                 # imports, memo
    serial, dask = [], []
    for rep in range(REPEATS):
        serial.append(run_monte_carlo(cfg, runs, seed=rep, progress=False).wall_time)
        dask.append(run_monte_carlo(cfg, runs, seed=rep, workers=2, progress=False).wall_time)
    benchmark.pedantic(run_monte_carlo, args=(cfg, runs), kwargs={"seed": 0, "workers": 2, "progress": False},
                       rounds=1, iterations=1)
    s, d = min(serial), min(dask)
    benchmark.extra_info.update({"serial_s": s, "dask_s": d, "ratio": d / s, "chunk": chunk_size(runs, 2)})
    print(f"\n{runs} runs: serial {s:.2f} s, 2 workers {d:.2f} s (chunks of {chunk_size(runs, 2)}), "
          f"dask / serial = {d / s:.2f}; best of {REPEATS}")
