"""Cost of one IMM run against one EKF run on the same measurements (pytest-benchmark).

Run: ``pytest tests/bench/bench_imm.py --benchmark-only -n 0 -s``.

Both filter one prepared scenario-truth run (:func:`tracking.studies.vehicle_run.prepare_vehicle_run`: the same
measurements, R, prior and track initiator) through :func:`tracking.filters.loop.run_filter`, the IMM with its
default modes (:class:`tracking.filters.imm.ImmConfig`, one EKF per mode). The two are timed alternately, best of
``REPEATS``, in one run, on the process's CPU time (``time.process_time``), so the ratio is robust to the load of a
shared machine. An r-mode IMM runs r EKF predictions and updates per step plus the mixing, the likelihoods and the
combination; the bound is ``MAX_RATIO_PER_MODE`` × r.
"""

from __future__ import annotations

import time

import pytest

from tracking.filters.loop import run_filter
from tracking.filters.protocol import FilterConfig
from tracking.studies.config import StudyConfig
from tracking.studies.vehicle_run import prepare_vehicle_run

REPEATS = 3
MAX_RATIO_PER_MODE = 4.0
"""IMM / EKF cost per run, per mode. Measured 2.2 and 2.6 (platoon/rtof, 1201 steps), 3.7 and 2.4 (lane-change/aoa2)
in two runs on a shared machine: the mixing, likelihoods and combination are some 40 numpy calls on 6 × 6 matrices
per step, comparable with the mode filters' own updates."""


def filtered(prep, kind):
    t0 = time.process_time()
    fr = run_filter(prep.obs, prep.process, FilterConfig(kind=kind), prep.x_hat0, prep.P0, prep.z, prep.R_filter,
                    prep.inputs, initiator=prep.initiator)
    return time.process_time() - t0, fr


@pytest.mark.parametrize("scenario, method", [("platoon", "rtof"), ("lane-change", "aoa2")])
def test_imm_cost_per_run(benchmark, scenario, method):
    prep = prepare_vehicle_run(StudyConfig(scenario=scenario, method=method), 0)
    ekf, imm = [], []
    for _ in range(REPEATS):
        ekf.append(filtered(prep, "ekf")[0])
        t, fr = filtered(prep, "imm")
        imm.append(t)
    n_modes = fr.mode_probability.shape[1]
    benchmark.pedantic(filtered, args=(prep, "imm"), rounds=1, iterations=1)
    ratio = min(imm) / min(ekf)
    steps = prep.z.shape[0]
    benchmark.extra_info.update({"imm_s_per_run": min(imm), "ekf_s_per_run": min(ekf), "ratio": ratio,
                                 "n_modes": n_modes, "steps": steps})
    print(f"\n{scenario}/{method} ({steps} steps): IMM ({n_modes} modes) {min(imm):.3f} s per run, EKF "
          f"{min(ekf):.3f} s, ratio {ratio:.2f} ({ratio / n_modes:.2f} per mode)")
    assert ratio <= MAX_RATIO_PER_MODE * n_modes
