"""A track start that took an outlier (:mod:`tracking.filters.loop`, the tentative track). One step carries no
redundancy against an outlier (four RToF ranges for the four coordinates of two lamps) and the prior at the start is
wide, so the outlier is absorbed and the next, correct measurements are gated. The track is tentative until a later
update is accepted; a gated update of a tentative track re-initiates it at the next measured step, on the per-run
and the batched path alike, instead of 20 rejected updates and a reported divergence."""

from __future__ import annotations

import numpy as np
import pytest

from tracking.filters.loop import run_filter
from tracking.filters.protocol import FilterConfig
from tracking.studies.batch import run_studies_batched
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache

CACHE = VarianceCache()
# run 24 of `vlp-track mc --scenario platoon --method rtof --filter ekf --truth matched --runs 30 --outliers 0.05`:
# its first step has two outlying ranges that the 10 cm prior absorbs (NIS 18.9, below the gate's 23.5)
CONFIG = StudyConfig(scenario="platoon", method="rtof", filter="ekf", truth="matched", outliers=0.05)
SEED = np.random.SeedSequence(0).spawn(30)[24]


def test_a_start_on_an_outlier_is_reinitiated_at_once_not_diverged():
    r = run_study(CONFIG, SEED, cache=CACHE)
    assert r.outlier[0].sum() == 2 and r.updated[0] and not r.gated[0], "the start must take the outliers"
    assert r.nees[0] > 100, "the absorbed outliers put the start off"
    assert r.gated[1], "the next, correct measurement is rejected"
    assert r.reinitialised[2] and not r.diverged, (np.flatnonzero(r.reinitialised)[:5], r.divergence_reason)
    late = r.nees[100:]
    assert np.all(np.isfinite(late)) and np.mean(late) < 12.0, np.mean(late)


def test_the_batched_path_reinitiates_the_same_steps():
    per_run = run_study(CONFIG, SEED, cache=CACHE)
    batched = run_studies_batched(CONFIG, [SEED], cache=CACHE)[0]
    assert np.array_equal(per_run.reinitialised, batched.reinitialised)
    assert np.array_equal(per_run.gated, batched.gated) and per_run.diverged == batched.diverged
    assert np.allclose(per_run.x_est, batched.x_est, rtol=1e-9, atol=1e-12)


class Identity:
    """h(x) = x (two non-angular observations) with the names run_filter reads."""

    name = "identity"
    n_obs = 2
    angular = np.zeros(2, dtype=bool)
    any_angular = False

    def h_and_jacobian(self, x, offset=None):
        return np.array(x, dtype=float), np.eye(2)

    def h_batch(self, X, offset=None):
        return np.array(X, dtype=float)


class Process:
    F = np.eye(2)
    Q = np.zeros((2, 2))
    dt = 1.0


class FromMeasurement:
    """Initiates from the measurement itself (x = z, P = R); records when and whether it was forced."""

    def __init__(self, first: bool):
        self.first = first
        self.calls = []

    def __call__(self, k, x, P, z, variances, usable, forced):
        self.calls.append((k, forced))
        if forced or (self.first and not self.calls[:-1]):
            return np.array(z, dtype=float), np.diag(variances)
        return None


@pytest.mark.parametrize("first", [False, True], ids=["start-by-update", "start-by-initiation"])
def test_a_gated_update_of_a_tentative_track_forces_a_reinitiation(first):
    """Step 0 is 5 σ off (accepted: the prior is wide), steps 1.. are on the truth 0: step 1 is gated, and step 2
    is a forced re-initiation. Once confirmed, a gated outlier is just gated."""
    n = 12
    z = np.zeros((n, 2))
    z[0] = 5e-2                                     # σ_w = 1 cm: 5 σ
    z[6] = 1.0                                      # a 100 σ outlier once the track is confirmed
    var = np.full((n, 2), 1e-4)
    init = FromMeasurement(first)
    fr = run_filter(Identity(), Process(), FilterConfig(), np.zeros(2), np.eye(2) * 1.0, z, var, initiator=init)
    assert fr.gated[1] and fr.reinitialised[2] and (2, True) in init.calls, (fr.gated, init.calls)
    assert fr.gated[6] and not fr.reinitialised[7] and not fr.diverged, (fr.gated, fr.reinitialised)
    assert abs(fr.x[-1]).max() < 5e-3


def test_without_an_initiator_nothing_is_reinitiated():
    z = np.zeros((6, 2))
    z[0] = 5e-2
    fr = run_filter(Identity(), Process(), FilterConfig(), np.zeros(2), np.eye(2), z, np.full((6, 2), 1e-4))
    assert fr.gated[1:].all() and not fr.reinitialised.any()
