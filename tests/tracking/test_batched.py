"""The one filter loop over stacks of runs (tracking.filters.loop, kalman, per_run; studies/batch.py): runs
filtered together against each run alone (run_study: a stack of one with single-state linearisations) and against
an independent per-run reference (per_run_reference: the per-run loop over filterpy objects): every run's
estimates, covariances, NEES, NIS and innovations equal to 1e-9 relative, every mask identical; the vectorised
kernels against finite differences; the Monte Carlo chunking bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from tests.tracking.per_run_reference import run_filter as reference_run_filter
from tracking.cli.commands import main
from tracking.errors import TrackingError
from tracking.filters.filterpy_adapter import FastSigmaPoints, FilterpyEKF
from tracking.filters.initiation import FixInitiator
from tracking.filters.kalman import StackEKF, StackUKF
from tracking.filters.loop import run_filters
from tracking.filters.numerics import RobustSqrt
from tracking.filters.per_run import PerRunStack
from tracking.filters.protocol import FilterConfig
from tracking.filters.registry import register_filter, stack_factory, unregister_filter
from tracking.methods.observation import observation_function
from tracking.methods.registry import method_names
from tracking.metrics.pcrlb import pcrlb, pcrlb_batched
from tracking.models.vehicle import ProcessModel
from tracking.studies.batch import run_studies_batched
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo import run_monte_carlo
from tracking.studies.montecarlo.tasks import child_seed
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache

CACHE = VarianceCache()
RTOL = 1e-9


def assert_close(a, b, scale, what, rtol=RTOL):
    """|a − b| <= rtol (|a| + scale): relative to the entry, or to its natural scale (σ) where it is near 0."""
    assert np.array_equal(np.isnan(a), np.isnan(b)), f"{what}: NaN pattern differs"
    m = np.isfinite(a)
    bound = rtol * (np.abs(a) + np.broadcast_to(scale, a.shape))
    bad = np.abs(a - b)[m] > bound[m]
    assert not bad.any(), f"{what}: {bad.sum()} entries differ by more than {rtol:g} relative"


def assert_same_filter_run(a, b):
    sd = np.sqrt(np.abs(np.diagonal(a.P, axis1=1, axis2=2)))
    assert_close(a.x, b.x, sd, "x")
    assert_close(a.P, b.P, sd[:, :, None] * sd[:, None, :], "P")
    assert_close(a.nis, b.nis, 0.0, "NIS")
    assert_close(a.innovation, b.innovation, np.sqrt(np.abs(a.innovation_var)), "innovation")
    assert_close(a.innovation_var, b.innovation_var, 0.0, "innovation variance")
    for f in ("updated", "gated", "not_pd", "reinitialised", "used", "nis_dof"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    for f in ("cholesky_fallbacks", "eigen_clips", "diverged", "divergence_step", "divergence_reason"):
        assert getattr(a, f) == getattr(b, f), f


def assert_same_result(a, b, rtol=RTOL):
    sd = np.sqrt(np.abs(np.diagonal(a.P_est, axis1=1, axis2=2)))
    assert_close(a.x_est, b.x_est, sd, "x", rtol)
    assert_close(a.P_est, b.P_est, sd[:, :, None] * sd[:, None, :], "P", rtol)
    assert_close(a.nees, b.nees, 0.0, "NEES", rtol)
    assert_close(a.nis, b.nis, 0.0, "NIS", rtol)
    assert_close(a.residual, b.residual, np.sqrt(np.abs(a.residual_var)), "innovation", rtol)
    for f in ("updated", "gated", "reinitialised", "used", "nis_dof", "dropped", "outlier", "valid_obs"):
        assert np.array_equal(getattr(a, f), getattr(b, f)), f
    for f in ("n_gated", "n_not_pd", "n_predict_only", "cholesky_fallbacks", "eigen_clips", "diverged",
              "divergence_step", "divergence_reason", "notes"):
        assert getattr(a, f) == getattr(b, f), f
    for f in ("sqrt_crlb_x", "sqrt_crlb_y", "z"):          # computed from the truth and the measurement alone
        assert np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True), f
    for f in ("sqrt_pcrlb_x", "sqrt_pcrlb_y"):              # the PCRLB recursions of a batch run together
        assert_close(getattr(a, f), getattr(b, f), 0.0, f, rtol)
    assert_close(a.error_x, b.error_x, sd[:, 0], "error_x", rtol)
    assert_close(a.R, b.R, 0.0, "R", rtol)                 # the robot's R at the filter's predicted state


# --- the vectorised kernels


@pytest.mark.parametrize("method", [*method_names("vehicle"), "rtof+aoa2"])     # the robot's: test_robot*
def test_batch_kernels_equal_the_single_state_kernels_and_finite_differences(method, rng):
    obs = observation_function(method, 1.6, 1.6, 0.005)
    X = np.column_stack([rng.uniform(-2, 3, 7), rng.uniform(4, 9, 7), rng.normal(0, 1, 7), rng.normal(2, 1, 7),
                         rng.normal(0, 0.2, 7), rng.normal(0, 0.1, 7)])
    offsets = rng.normal(0, 1e-3, (7, 6))
    for off in (None, offsets):
        h, H = obs.h_and_jacobian_batch(X, off)
        for i, x in enumerate(X):
            h1, H1 = obs.h_and_jacobian(x, None if off is None else off[i])
            np.testing.assert_allclose(h[i], h1, rtol=1e-14, atol=1e-15)
            np.testing.assert_allclose(H[i], H1, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(h, obs.h_batch(X, off), rtol=1e-14, atol=1e-15)
        eps = 1e-6
        for j in range(6):
            d = np.zeros(6)
            d[j] = eps
            fd = (obs.h_and_jacobian_batch(X + d, off)[0] - obs.h_and_jacobian_batch(X - d, off)[0]) / (2 * eps)
            np.testing.assert_allclose(H[:, :, j], fd, rtol=1e-6, atol=1e-8)




# --- the study path: run_studies_batched against run_study


CASES = [
    dict(scenario="platoon", method="pdoa", filter="ekf", duration=0.6, dropout=0.2, outliers=0.05),
    dict(scenario="platoon", method="rtof", filter="ukf", duration=0.6),
    dict(scenario="lane-change", method="aoa2", filter="ekf", duration=0.6, dropout=0.2, outliers=0.05),
    dict(scenario="platoon", method="aoa1", filter="ukf", truth="matched", duration=0.6),
    dict(scenario="platoon", method="aoa1", filter="ekf", truth="matched", duration=0.6, dropout=0.1),
    dict(scenario="lane-change", method="rtof+aoa2", filter="ukf", duration=0.6, dropout=0.2, outliers=0.05),
    dict(scenario="join", method="rtof", filter="ekf", start=0.0, duration=1.2, truth="matched"),
    dict(scenario="join", method="rtof+aoa2", filter="ukf", start=0.0, duration=1.2, dropout=0.1),
]


@pytest.mark.parametrize("kw", CASES, ids=lambda kw: "-".join(str(v) for v in kw.values()))
def test_batched_study_equals_per_run_study(kw):
    config = StudyConfig(**kw)
    seeds = [np.random.SeedSequence(11, spawn_key=(i,)) for i in range(3)]
    got = run_studies_batched(config, seeds, cache=CACHE)
    for s, b in zip(seeds, got):
        assert_same_result(run_study(config, s, cache=CACHE), b)


@pytest.mark.parametrize("kind", ["ekf", "ukf", "iekf"])
def test_reinitiation_and_divergence_paths_equal_per_run(kind):
    """A long gap (re-initiation from the fix after it), a persistent +3 m range bias on one run (20 gated updates
    declare divergence, forced re-initiation) and a clean run, filtered together, equal the per-run reference
    (filterpy objects, one run at a time) run by run."""
    base = run_study(StudyConfig(method="rtof", filter=kind, duration=3.0), 3, cache=CACHE)
    obs = observation_function("rtof", 1.6, 1.6, base.process.dt)
    R = base.R                                  # the filter's R, c_K σ_w²
    z = np.repeat(base.z[None], 3, axis=0)
    z[0, 100:400] = np.nan
    z[1, 200:] += 3.0
    x0 = np.repeat(base.x_est[:1], 3, axis=0)
    fc = FilterConfig(kind=kind)
    inits = [FixInitiator(obs, divergence_sigma=10 * np.asarray(base.config.initial_sigma)) for _ in range(3)]
    got = run_filters(obs, base.process, fc, x0, base.P0, z, np.repeat(R[None], 3, axis=0), initiators=inits)
    assert got[0].reinitialised[400] and got[1].diverged and got[1].n_reinitialised >= 2
    for b in range(3):
        ref = reference_run_filter(obs, base.process, fc, x0[b], base.P0, z[b], R, initiator=inits[b])
        assert_same_filter_run(ref, got[b])


# --- registration and Monte Carlo chunks


class MyEKF(FilterpyEKF):
    """A user's filter (here filterpy's EKF under another class): the loop wraps one object per run."""


def test_a_user_filter_runs_in_the_one_loop_one_object_per_run():
    register_filter("mine", MyEKF)
    try:
        assert stack_factory("ekf") is StackEKF and stack_factory("ukf") is StackUKF
        assert stack_factory("mine").func is PerRunStack
        config = StudyConfig(method="rtof", filter="mine", duration=0.2, dropout=0.1)
        seeds = [np.random.SeedSequence(2, spawn_key=(i,)) for i in range(2)]
        got = run_studies_batched(config, seeds, cache=CACHE)          # B objects behind the stack interface
        for s, b in zip(seeds, got):
            a = run_study(config, s, cache=CACHE)
            assert b.nees.tobytes() == a.nees.tobytes()                 # the same objects, bit for bit
            assert_same_result(run_study(config.with_(filter="ekf"), s, cache=CACHE), b)   # the built-in EKF
    finally:
        unregister_filter("mine")


@pytest.mark.parametrize("kw", [dict(method="rtof", dropout=0.1),
                                dict(method="aoa1", filter="ukf", truth="matched", outliers=0.05)],
                         ids=["rtof-ekf-dropout", "aoa1-ukf-matched-outliers"])
def test_chunk_size_changes_no_number_and_runs_equal_run_study(tmp_path, kw):
    config = StudyConfig(duration=0.3, **kw)
    by_chunk = [run_monte_carlo(config, 7, seed=4, progress=False, cache=CACHE, chunk_runs=c) for c in (1, 3, 7)]
    for other in by_chunk[1:]:
        assert all(a.arrays_equal(b) for a, b in zip(by_chunk[0].records, other.records))
    for i, rec in enumerate(by_chunk[0].records):
        alone = run_study(config, child_seed(4, i), cache=CACHE)
        np.testing.assert_allclose(rec.nees, alone.nees, rtol=RTOL)
        np.testing.assert_allclose(rec.nis, alone.nis, rtol=RTOL)
    # resume: bit for bit
    d = tmp_path / "study"
    run_monte_carlo(config, 3, seed=4, out_dir=d, progress=False, chunk_runs=2)
    resumed = run_monte_carlo(config, 7, seed=4, out_dir=d, progress=False, chunk_runs=3)
    assert resumed.loaded == (0, 1, 2)
    assert all(a.arrays_equal(b) for a, b in zip(by_chunk[0].records, resumed.records))
    with pytest.raises(TypeError, match="filter_path"):
        run_monte_carlo(config, 2, progress=False, filter_path="batched")


@pytest.mark.parametrize("kw", [dict(scenario="robot", filter="ekf", duration=0.8, dropout=0.1, outliers=0.05),
                                dict(scenario="robot-3d", filter="ukf", duration=0.8, truth="matched")],
                         ids=["robot-ekf-faults", "robot-3d-ukf-matched"])
def test_batched_robot_study_equals_per_run_study(kw):
    """The robot's SIMO RSS with R at the predicted state: each run's fixed-point passes, its R, and the results
    equal the per-run study."""
    config = StudyConfig(method="rss", **kw)
    seeds = [np.random.SeedSequence(12, spawn_key=(i,)) for i in range(3)]
    got = run_studies_batched(config, seeds, cache=CACHE)
    for s, b in zip(seeds, got):
        a = run_study(config, s, cache=CACHE)
        assert_same_result(a, b)
        assert a.r_passes == b.r_passes
        np.testing.assert_allclose(b.R, a.R, rtol=RTOL)


def test_ukf_square_root_fallbacks_are_counted_per_run(rng):
    """A stack whose second covariance is indefinite: that run's square root falls back (symmetrise, then clip the
    eigenvalues) and is counted as RobustSqrt counts it; the other runs' sigma points are the Cholesky ones."""
    obs = observation_function("rtof", 1.6, 1.6, 0.005)
    process = ProcessModel(q_long=0.5, q_lat=0.05, q_yaw=1e-3)
    A = rng.normal(size=(6, 6))
    P = A @ A.T + 6 * np.eye(6)
    filt = StackUKF(obs, process, FilterConfig(kind="ukf"), np.zeros((3, 6)), np.stack([P, P, P]))
    bad = P - 2 * np.linalg.eigvalsh(P)[-1] * np.outer(np.eye(6)[0], np.eye(6)[0])   # one negative eigenvalue
    x = rng.normal(size=(3, 6))
    filt.sigma_points(np.arange(3), x, np.stack([P, bad, P]))
    assert filt.cholesky_fallbacks.tolist() == [0, 1, 0] and filt.eigen_clips.tolist() == [0, 1, 0]
    ref = FastSigmaPoints(6, alpha=1.0, beta=2.0, kappa=0.0, sqrt_method=RobustSqrt(1e-12))
    for b, Pb in enumerate((P, bad, P)):
        np.testing.assert_allclose(filt.sigmas_f[b], ref.sigma_points(x[b], Pb), rtol=1e-12, atol=1e-12)


def test_cli_has_no_filter_path():
    """``vlp-track mc --filter-path`` is gone: there is one filter loop."""
    try:
        code = main(["mc", "--no-progress", "--scenario", "platoon", "--method", "aoa2", "--filter", "ukf", "--runs",
                     "2", "--duration", "0.1", "--filter-path", "batched"])
    except SystemExit as exc:
        code = exc.code
    assert code == 2


SLOW_GRID = [(m, s) for s in ("platoon", "join", "lane-change") for m in ("rtof", "aoa2", "rtof+aoa2")] + \
    [("pdoa", "platoon"), ("aoa1", "platoon"), ("aoa1", "join")]


@pytest.mark.slow
@pytest.mark.parametrize("truth", ["scenario", "matched"])
@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("method,scenario", SLOW_GRID)
def test_batched_grid_equals_per_run(method, scenario, kind, truth):
    """The bigger grid: every method in every scenario where it is valid, both filters, both truths, 2 s from
    t = 0 (join: the initial gap and the track's initiation), dropouts and outliers on."""
    config = StudyConfig(scenario=scenario, method=method, filter=kind, truth=truth, start=0.0, duration=2.0,
                         dropout=0.05, outliers=0.02)
    seeds = [np.random.SeedSequence(21, spawn_key=(i,)) for i in range(2)]
    for s, b in zip(seeds, run_studies_batched(config, seeds, cache=CACHE)):
        a = run_study(config, s, cache=CACHE)
        assert np.array_equal(a.reinitialised, b.reinitialised)
        assert_same_result(a, b, UKF_AFTER_FORCED_RTOL if kind == "ukf" and a.reinitialised[1:].any() else RTOL)


UKF_AFTER_FORCED_RTOL = 1e-8
"""Agreement of the two UKF paths after a forced re-initiation. Its prior, inflated by ten initial σ in every
direction, leaves P with a condition number of ~1e8 (2.2e8 measured in ``aoa2``/``platoon``, matched, seed 21 run 0,
where a start on an outlier is re-initiated at step 2), and the two paths' sigma-point square roots (LAPACK
``dpotrf`` through scipy and numpy) round differently by ε · cond(P): 1.2e-9 of |x| + σ measured there, against
≤ 1e-11 elsewhere in that run."""


def test_pcrlb_batched_equals_the_per_run_recursion(rng):
    """pcrlb_batched on 4 runs (own P0, own J_z with predict-only steps) equals pcrlb run by run."""
    process = ProcessModel(q_long=0.5, q_lat=0.05, q_yaw=1e-3)
    n, runs = 60, 4
    H = rng.normal(size=(runs, n, 4, 6))
    Jz = np.einsum("bnmi,bnmj->bnij", H, H) / 0.02**2
    Jz[:, 10:20] = 0.0
    Jz[1, 30:35] = 0.0
    P0 = np.stack([np.diag(rng.uniform(0.01, 1.0, 6)) for _ in range(runs)])
    got = pcrlb_batched(process.F, process.Q, P0, Jz)
    for b in range(runs):
        ref = pcrlb(process.F, process.Q, P0[b], Jz[b])
        np.testing.assert_allclose(got[b].bound, ref.bound, rtol=1e-10, atol=1e-12 * np.abs(ref.bound).max())
        np.testing.assert_allclose(got[b].information, ref.information, rtol=1e-9,
                                   atol=1e-12 * np.abs(ref.information).max())


def test_keep_records_only_the_leading_state_and_refuses_a_bad_count(rng):
    """``run_filters(..., keep=)`` records x[:keep], P[:keep, :keep] of the same filter: equal to the full record
    sliced, bit for bit (a delayed-state filter keeps its current state this way)."""
    process = ProcessModel(q_long=0.5, q_lat=0.05, q_yaw=1e-3)
    obs = observation_function("rtof", 1.6, 1.6, process.dt)
    x0 = np.array([[0.2, 8.0, 0.1, 1.5, 0.02, 0.0]] * 2)
    P0 = np.diag([0.1, 0.1, 0.3, 0.3, 0.02, 0.01]) ** 2
    X = np.tile(x0[0], (30, 1))
    var = np.full((2, 30, 4), 0.02**2)
    z = obs.h_batch(X)[None] + np.sqrt(var) * rng.standard_normal(var.shape)
    config = FilterConfig(kind="ekf")
    full = run_filters(obs, process, config, x0, P0, z, var)
    kept = run_filters(obs, process, config, x0, P0, z, var, keep=2)
    for a, b in zip(full, kept):
        np.testing.assert_array_equal(a.x[:, :2], b.x)
        np.testing.assert_array_equal(a.P[:, :2, :2], b.P)
        np.testing.assert_array_equal(a.nis, b.nis)
    for bad in (0, 7):
        with pytest.raises(TrackingError, match="keep must lie in 1..6"):
            run_filters(obs, process, config, x0, P0, z, var, keep=bad)
