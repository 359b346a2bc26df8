"""Loosely coupled tracking (position fix + R = its CRLB) against the tightly coupled filter."""

import numpy as np
import pytest

from tracking.errors import TrackingError
from tracking.filters.loose import FixObservation, position_fix_sequence
from tracking.methods.observation import observation_function
from tracking.metrics.consistency import anees
from tracking.studies.batch import run_studies_batched
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study

RUNS = 10


def _study(method, coupling, kind):
    cfg = StudyConfig(scenario="platoon", method=method, truth="matched", duration=1.0, coupling=coupling,
                      filter=kind, trials=400)
    return [run_study(cfg, s) for s in np.random.SeedSequence(11).spawn(RUNS)]


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("method", ["rtof", "aoa2"])
def test_loose_matches_tight_where_the_fix_is_efficient(method, kind):
    """In the locally linear regime the fix carries all the information of G (its covariance is the CRLB), so the
    loose and tight filters agree, in error and in NEES, run by run on the same truth and measurements (the
    tight filter's consistency itself is checked in test_consistency_checks.py)."""
    tight, loose = _study(method, "tight", kind), _study(method, "loose", kind)
    for axis in ("error_x", "error_y"):
        rt = np.sqrt(np.mean([getattr(r, axis) ** 2 for r in tight]))
        rl = np.sqrt(np.mean([getattr(r, axis) ** 2 for r in loose]))
        assert 0.9 < rl / rt < 1.1, (axis, rl, rt)
    a_loose = anees(np.array([r.nees for r in loose]), 6).time_average
    a_tight = anees(np.array([r.nees for r in tight]), 6).time_average
    assert abs(a_loose / a_tight - 1) < 0.05, (a_loose, a_tight)
    assert not any(r.diverged for r in loose)
    # the NIS of the fixes has dof = len(P) = 4
    assert all(np.all(r.nis_dof[r.updated] == 4) for r in loose)


def test_loose_refuses_a_fusion():
    with pytest.raises(TrackingError, match="one method"):
        FixObservation(observation_function("rtof+aoa2", 1.6, 1.6, 0.005))


def test_fix_observation_jacobian_matches_finite_differences():
    obs = FixObservation(observation_function("aoa2", 1.6, 1.6, 0.005))
    x = np.array([0.3, 8.0, 0.1, 2.0, 0.02, 0.01])
    h, H = obs.h_and_jacobian(x)
    eps = 1e-6
    num = np.stack([(obs.h_and_jacobian(x + eps * e)[0] - obs.h_and_jacobian(x - eps * e)[0]) / (2 * eps)
                    for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(H, num, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(obs.h_batch(x[None])[0], h)
    hb, Hb = obs.h_and_jacobian_batch(np.stack([x, x + 0.01]))
    np.testing.assert_allclose(hb[0], h)
    np.testing.assert_allclose(Hb[0], H)


def test_fix_sequence_covariance_and_missing_steps(rng):
    """The fixes carry the full CRLB as variances and correlations; a step with a missing observation has none
    (predict-only) and is not counted as a failed fix."""
    base = observation_function("rtof", 1.6, 1.6, 0.005)
    obs = FixObservation(base)
    X = np.tile([0.3, 8.0, 0.0, 1.0, 0.0, 0.0], (5, 1))
    var = np.full((5, 4), 0.02**2)
    z = base.h_batch(X) + np.sqrt(var) * rng.standard_normal(var.shape)
    z[2, 1] = np.nan
    fixes = position_fix_sequence(obs, z, var, X[0])
    assert fixes.failed == 0
    assert np.all(np.isnan(fixes.z[2])) and np.all(np.isnan(fixes.variances[2]))
    np.testing.assert_array_equal(fixes.correlations[2], np.eye(4))
    for k in (0, 1, 3, 4):
        C = fixes.correlations[k] * np.sqrt(np.outer(fixes.variances[k], fixes.variances[k]))
        np.linalg.cholesky(C)
        np.testing.assert_allclose(np.diagonal(fixes.correlations[k]), 1.0)
        assert np.all(np.abs(fixes.z[k] - obs.h_batch(X[:1])[0]) < 0.5)


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_loose_runs_filtered_together_equal_each_alone(kind):
    """Loose coupling goes through the one loop like every other method: a Monte Carlo chunk's runs, filtered
    together, equal the same runs filtered one at a time."""
    cfg = StudyConfig(scenario="platoon", method="rtof", truth="matched", duration=0.5, coupling="loose",
                      filter=kind, trials=50)
    seeds = np.random.SeedSequence(5).spawn(3)
    together = run_studies_batched(cfg, seeds)
    for seed, r in zip(seeds, together):
        alone = run_study(cfg, seed)
        np.testing.assert_allclose(r.x_est, alone.x_est, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(r.nis, alone.nis, rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(r.updated, alone.updated)
        assert np.count_nonzero(r.updated) > 0
