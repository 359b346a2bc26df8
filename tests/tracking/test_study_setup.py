"""The seed-independent work of a study done once (tracking.studies.study_setup): a run with the shared object is
bit for bit the run without it, the shared object is immutable and refuses another configuration, and the Monte Carlo
chunks (tracking.studies.montecarlo.tasks) cut the runs without changing a number."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from tracking.errors import TrackingError
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo.tasks import (
    CHUNKS_PER_WORKER,
    MAX_CHUNK,
    child_seed,
    chunk_size,
    chunks,
    compute_chunk,
    compute_run,
)
from tracking.studies.study_setup import prepare_study
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache

BASE = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth="scenario", duration=0.5, trials=20)
CONFIGS = {
    "scenario-rtof-ekf": BASE,
    "scenario-fusion-ukf": BASE.with_(scenario="lane-change", method="rtof+aoa2", filter="ukf"),
    "scenario-dropout": BASE.with_(dropout=0.2, outliers=0.05),
    "scenario-loose": BASE.with_(method="aoa2", coupling="loose"),
    "matched-truth-ukf": BASE.with_(truth="matched", filter="ukf"),
    "matched-nominal": BASE.with_(truth="matched", matched_variances="nominal"),
    "matched-aoa1-free": BASE.with_(method="aoa1", truth="matched", start="valid", matched_input=False),
    "matched-aoa1-input": BASE.with_(method="aoa1", truth="matched", start="valid"),
    "robot": StudyConfig(scenario="robot", method="rss", filter="ekf", truth="matched", duration=0.25),
}
VOLATILE = {"wall_time", "filter_wall_time", "measurement_wall_time"}


def assert_identical(a, b):
    """Every field of two RunResults equal, arrays bit for bit (dtype, shape and bytes)."""
    assert type(a) is type(b)
    for f in dataclasses.fields(a):
        if f.name in VOLATILE:
            continue
        va, vb = getattr(a, f.name), getattr(b, f.name)
        if isinstance(va, np.ndarray):
            assert va.dtype == vb.dtype and va.shape == vb.shape and va.tobytes() == vb.tobytes(), f.name
        elif isinstance(va, tuple) and va and isinstance(va[0], np.ndarray):
            assert len(va) == len(vb) and all(x.tobytes() == y.tobytes() for x, y in zip(va, vb)), f.name
        elif isinstance(va, float) and np.isnan(va):
            assert np.isnan(vb), f.name
        elif f.name == "process":
            assert np.array_equal(va.F, vb.F) and np.array_equal(va.Q, vb.Q), f.name
        else:
            assert va == vb, f.name


@pytest.mark.parametrize("name", list(CONFIGS))
def test_run_with_shared_equals_run_without(name):
    config = CONFIGS[name]
    shared = prepare_study(config, VarianceCache())
    for i in range(2):
        seed = child_seed(3, i)
        alone = run_study(config, seed, cache=VarianceCache())
        assert_identical(run_study(config, seed, cache=VarianceCache(), shared=shared), alone)
    # the shared object is not changed by the runs: a run after them is still the lone run
    assert_identical(run_study(config, child_seed(3, 0), cache=VarianceCache(), shared=shared),
                     run_study(config, child_seed(3, 0), cache=VarianceCache()))


def test_shared_arrays_are_read_only_and_runs_get_their_own():
    shared = prepare_study(BASE, VarianceCache())
    m = shared.setup.measurement
    for a in (m.R, m.bias, m.valid_obs, m.valid, m.reason, m.sqrt_crlb_xy, m.pcrlb, shared.setup.X_nominal,
              shared.setup.P0):
        assert not a.flags.writeable
        with pytest.raises(ValueError):
            a.flat[0] = a.flat[0]
    r = run_study(BASE, 0, shared=shared)
    for a in (r.sigma_w2, r.bias, r.valid, r.reason, r.x_true, r.pcrlb, r.P0, r.t):
        assert a.flags.writeable
    assert not np.shares_memory(r.sigma_w2, m.R) and not np.shares_memory(r.pcrlb, m.pcrlb)


def test_shared_of_a_scenario_study_holds_its_bounds():
    """The shared PCRLB and snapshot CRLB are the ones a run reports (scenario truth, no dropouts); with dropouts the
    PCRLB is every run's own (None in the shared object) and differs between runs that lose different
    observations."""
    shared = prepare_study(BASE, VarianceCache())
    r = run_study(BASE, 1, shared=shared)
    assert r.pcrlb.tobytes() == shared.setup.measurement.pcrlb.tobytes()
    assert r.sqrt_crlb_x.tobytes() == np.ascontiguousarray(shared.setup.measurement.sqrt_crlb_xy[:, 0]).tobytes()
    cfg = BASE.with_(dropout=0.3)
    dropped = prepare_study(cfg, VarianceCache())
    assert dropped.setup.measurement.pcrlb is None
    a, b = run_study(cfg, 1, shared=dropped), run_study(cfg, 2, shared=dropped)
    assert not np.array_equal(a.pcrlb, b.pcrlb)


def test_shared_counts_its_variance_draws_and_refuses_another_config():
    cache = VarianceCache()
    shared = prepare_study(BASE, cache)
    assert shared.variance_computations == 1 and cache.misses == 1
    assert prepare_study(BASE, cache).variance_computations == 0          # the memo's entry
    run_study(BASE.with_(seed=7), 0, cache=cache, shared=shared)           # the seed plays no part
    assert cache.misses == 1                                               # nothing drawn again by the run
    with pytest.raises(TrackingError, match="another configuration"):
        run_study(BASE.with_(trials=21), 0, shared=shared)
    with pytest.raises(TrackingError, match="another configuration"):
        run_study(CONFIGS["robot"], 0, shared=shared)
    assert prepare_study(CONFIGS["robot"]).setup is None
    with pytest.raises(TrackingError, match="StudyConfig"):
        prepare_study("platoon")


@pytest.mark.parametrize(("runs", "workers", "expected"), [
    (1, 2, 1), (8, 2, 1), (9, 2, 2), (20, 2, 3), (100, 2, 13), (128, 2, 16), (400, 2, 50), (1000, 2, MAX_CHUNK),
    (400, 8, 13), (5, 1, 2), (0, 2, 1), (3, 0, 1)])
def test_chunk_size_rule(runs, workers, expected):
    assert chunk_size(runs, workers) == expected
    if runs >= 1 and workers >= 1:
        assert expected == max(1, min(MAX_CHUNK, math.ceil(runs / (CHUNKS_PER_WORKER * workers))))


@pytest.mark.parametrize("size", [1, 3, 7, 10])
def test_chunks_partition_indices_in_order(size):
    idx = [0, 2, 3, 5, 8, 9, 11]
    parts = chunks(idx, size)
    assert [i for p in parts for i in p] == idx
    assert all(len(p) == size for p in parts[:-1]) and 1 <= len(parts[-1]) <= size


@pytest.mark.parametrize("name", ["scenario-rtof-ekf", "matched-truth-ukf", "robot"])
def test_compute_chunk_equals_run_by_run(name):
    config = CONFIGS[name]
    idx = [4, 1, 6]
    seeds = [child_seed(9, i) for i in idx]
    cache = VarianceCache()
    recs = compute_chunk(config, seeds, idx, cache, None)              # prepares the shared work itself
    assert [r.index for r in recs] == idx
    shared = prepare_study(config, VarianceCache())
    for rec, ss, i in zip(recs, seeds, idx):
        assert rec.arrays_equal(compute_run(config, ss, i, VarianceCache()))          # a chunk of one, bit for bit
        assert rec.arrays_equal(compute_chunk(config, [ss], [i], VarianceCache(), shared)[0])
    draws = [r.variance_computations for r in recs]
    assert draws == ([1, 0, 0] if name.startswith("scenario") else [0, 0, 0] if name == "robot" else [1, 1, 1])
    with pytest.raises(ValueError, match="same length"):
        compute_chunk(config, seeds[:2], idx, cache, shared)
