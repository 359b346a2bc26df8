"""Loosely coupled tracking (position fix + R = its CRLB) against the tightly coupled filter."""

import numpy as np
import pytest

from tracking.errors import TrackingError
from tracking.filters.loose import _WhitenedFix
from tracking.methods.observation import observation_function
from tracking.metrics.consistency import anees
from tracking.studies.config import StudyConfig
from tracking.studies.run import run_study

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
        _WhitenedFix(observation_function("rtof+aoa2", 1.6, 1.6, 0.005))


def test_whitened_jacobian_matches_finite_differences(rng):
    obs = observation_function("aoa2", 1.6, 1.6, 0.005)
    w = _WhitenedFix(obs)
    A = rng.normal(size=(4, 4))
    w.W = A @ A.T + 4 * np.eye(4)
    x = np.array([0.3, 8.0, 0.1, 2.0, 0.02, 0.01])
    h, H = w.h_and_jacobian(x)
    eps = 1e-6
    num = np.stack([(w.h_and_jacobian(x + eps * e)[0] - w.h_and_jacobian(x - eps * e)[0]) / (2 * eps)
                    for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(H, num, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(w.h_batch(x[None])[0], h)
