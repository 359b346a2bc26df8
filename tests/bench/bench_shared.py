"""Per-run cost of a Monte Carlo run with and without the study's shared work (tracking.studies.study_setup).

Run: ``pytest tests/bench/bench_shared.py --benchmark-only -n 0 -p no:randomly -s``.

A run = one full ``platoon`` run (6 s at 200 Hz, RToF, EKF, fast path, PCRLB included) computed by
:func:`tracking.studies.montecarlo.tasks.compute_chunk` with the variances already in the memo, as every run of a
study after the first. "Without" = ``shared=None``: the run prepares the seed-independent work itself (today's
per-run path before the shared object existed); "with" = the study's :class:`~tracking.studies.study_setup.StudyShared`.
CPU time per run (``time.process_time``: one core, less disturbed by other processes on a shared machine), the two
interleaved, best of ``REPEATS`` each; the preparation alone (warm memo) is the saving per run and is timed too.
Printed: ms per run with and without, the ratio, the preparation. No timing assertion.
"""

from __future__ import annotations

import time

import pytest

from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo.tasks import child_seed, compute_chunk
from tracking.studies.study_setup import prepare_study
from tracking.studies.variances import VarianceCache

REPEATS = 7


def _cpu(fn, *args) -> float:
    c0 = time.process_time()
    fn(*args)
    return time.process_time() - c0


@pytest.mark.parametrize("truth", ["scenario", "matched"])
def test_shared_per_run_cost(benchmark, truth):
    cfg = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth=truth)
    cache = VarianceCache()
    shared = prepare_study(cfg, cache)
    compute_chunk(cfg, [child_seed(1, 0)], [0], cache, None)               # imports, memo entries
    with_s, without_s, prepare_s = [], [], []
    for i in range(1, REPEATS + 1):
        seeds, idx = [child_seed(1, i)], [i]
        without_s.append(_cpu(compute_chunk, cfg, seeds, idx, cache, None))
        with_s.append(_cpu(compute_chunk, cfg, seeds, idx, cache, shared))
        prepare_s.append(_cpu(prepare_study, cfg, cache))
    benchmark.pedantic(compute_chunk, args=(cfg, [child_seed(1, 99)], [99], cache, shared), rounds=3, iterations=1)
    w, wo, p = min(with_s), min(without_s), min(prepare_s)
    benchmark.extra_info.update({"with_shared_ms": w * 1e3, "without_shared_ms": wo * 1e3, "ratio": w / wo,
                                 "prepare_ms": p * 1e3})
    print(f"\ntruth={truth}: {w * 1e3:.1f} ms CPU per run with the shared work, {wo * 1e3:.1f} ms without "
          f"(ratio {w / wo:.2f}); preparing it (warm memo) {p * 1e3:.1f} ms; best of {REPEATS}")
