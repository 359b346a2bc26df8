"""The cloud-carrying particle filter (tracking/filters/particle_cloud.py): its cloud's moments approach the Kalman
filter's at the Monte Carlo rate on a linear-Gaussian model, a run does not depend on its stack, each particle's
delayed-state clones are its own past values, a gated step keeps the prior cloud, and it is registered only by
whoever uses it."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from tracking.errors import TrackingError
from tracking.filters.loop import run_filters
from tracking.filters.particle_cloud import StackCloudParticleFilter, cloud_filter
from tracking.filters.protocol import FilterConfig
from tracking.filters.registry import filter_names, register_filter, stack_factory, unregister_filter
from tracking.models.delayed_state import DelayedStateProcess
from tracking.models.vehicle import NX, ProcessModel

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_filters import P0, X0, kalman_reference, linear_problem  # noqa: E402
from test_particle import assert_independent_of_stack  # noqa: E402

NAME = "cpf-test"


@pytest.fixture
def registered():
    """The cloud filter (and a regularised one) registered for one test only."""
    register_filter(NAME, cloud_filter())
    register_filter(NAME + "-h", cloud_filter(0.1))
    yield NAME
    unregister_filter(NAME)
    unregister_filter(NAME + "-h")


def test_registered_only_on_request(registered):
    assert issubclass(stack_factory(NAME), StackCloudParticleFilter) and stack_factory(NAME).jitter == 0.0
    assert stack_factory(NAME + "-h").jitter == 0.1
    unregister_filter(NAME)
    unregister_filter(NAME + "-h")
    assert not [n for n in filter_names() if n.startswith(NAME)]
    with pytest.raises(TrackingError, match=r"jitter must be a number in \[0, 1\), got 1.5"):
        cloud_filter(1.5)


def test_cloud_approaches_the_kalman_filter_at_the_monte_carlo_rate(rng, registered):
    """Linear-Gaussian model, 30 steps: the cloud's mean and variances at the last step against the Kalman
    filter's over 16 runs (one data set, 16 seeds). Their errors are Monte Carlo errors ∝ 1/√N, so the RMS of the
    normalised errors at N = 250 is 4 times that at N = 4000; each RMS is over 16 runs × 12 entries, its relative
    sampling error ≈ 1/√(2 · 16 · 12) ≈ 5 % if they were independent, ≈ 13 % if only the 16 runs were: 3 of
    those on the ratio, (1 ± 0.55) × 4."""
    process, obs, X, z, var = linear_problem(rng, n=30)
    xs, Ps = kalman_reference(process, z, var)
    sd = np.sqrt(np.diag(Ps[-1]))
    B = 16
    x0 = np.broadcast_to(X0, (B, NX)).copy()
    Pb = np.broadcast_to(P0, (B, NX, NX)).copy()
    zb, vb = np.broadcast_to(z, (B,) + z.shape).copy(), np.broadcast_to(var, (B,) + var.shape).copy()
    rms = {}
    for n in (250, 4000):
        runs = run_filters(obs, process, FilterConfig(kind=NAME, gate_probability=None, particles=n), x0, Pb, zb,
                           vb, seeds=[np.random.SeedSequence([11, b]) for b in range(B)])
        e_mean = np.array([(r.x[-1] - xs[-1]) / sd for r in runs])
        e_var = np.array([np.diag(r.P[-1]) / sd**2 - 1.0 for r in runs])
        rms[n] = float(np.sqrt(np.mean(np.concatenate([e_mean, e_var]) ** 2)))
    assert 1.8 < rms[250] / rms[4000] < 6.2, rms
    assert rms[4000] < 0.25, rms                       # the limit is the Kalman filter's, not another


def test_a_run_does_not_depend_on_its_stack(rng, registered):
    """Three runs filtered together equal each filtered alone, bit for bit, with and without regularisation."""
    for name in (NAME, NAME + "-h"):
        assert_independent_of_stack(FilterConfig(kind=name, particles=64), rng)


class CloneObservation:
    """h(x_aug) = (x11 − x11 of the clone, y11, ψ − ψ of the clone) on the delayed state of lag 1, clones (x11,
    y11, ψ) at entries 6, 7, 8: a relative measurement as AoA1's, linear for the test."""

    n_obs = 3
    angular = (False, False, False)

    def h_batch(self, X, offsets=None):
        X = np.asarray(X)
        return np.stack([X[:, 0] - X[:, 6], X[:, 1], X[:, 4] - X[:, 8]], axis=1)


def test_clones_are_each_particles_own_past(rng):
    """On the delayed state (no process noise on ψ, ω: AoA1's matched model) every particle's clone is, bit for
    bit, the current block (x11, y11, ψ) it had one step before — through predictions, resampling updates and a
    gated (not applied) update — and its ψ, ω follow from that same past particle without noise."""
    base = ProcessModel(q_long=0.5, q_lat=0.2, q_yaw=0.0)
    process = DelayedStateProcess(base=base, lag=1, clone=(0, 1, 4))
    x0, P = process.prior(X0, P0)
    filt = StackCloudParticleFilter(CloneObservation(), process, FilterConfig(kind="pf", particles=300),
                                    np.stack([x0, x0]), np.stack([P, P]), seeds=[1, 2])
    R = np.array([[1e-6, 1e-4, 1e-5]] * 2)                  # narrow: the updates resample
    dt = process.dt
    for k in range(12):
        before = filt.X.copy()
        filt.predict(slice(None))
        assert np.array_equal(filt.X[:, :, 6:9], before[:, :, [0, 1, 4]])
        z = np.array([obs + 1e-3 * rng.standard_normal(3) for obs in CloneObservation().h_batch(filt.x)])
        up = filt.update(slice(None), z, R, None)
        if k % 4 == 3:
            continue                                        # gated: not applied
        filt.set_state(slice(None), up.x, up.P)
        for b in range(2):
            past = before[b][:, [0, 1, 4]]
            rows = np.array([np.flatnonzero((past == c).all(axis=1))[0] for c in filt.X[b, :, 6:9]])
            assert np.array_equal(filt.X[b, :, 5], before[b, rows, 5])
            assert np.allclose(filt.X[b, :, 4], before[b, rows, 4] + dt * before[b, rows, 5], rtol=0, atol=1e-15)
    assert filt.resamples.min() > 5


def test_a_gated_step_keeps_the_prior_cloud(rng, registered):
    """An outlier rejected by the loop's χ² gate leaves the predicted cloud in place: the loop's numbers at that
    step and the next equal those of a filter driven by hand that never applies that update, bit for bit."""
    process, obs, X, z, var = linear_problem(rng, n=14)
    z[10] += 5.0
    config = FilterConfig(kind=NAME, gate_probability=0.999, particles=200)
    out = run_filters(obs, process, config, X0[None], P0[None], z[None], var[None], seeds=[5])[0]
    assert out.gated[10] and out.updated[[9, 11]].all()
    filt = StackCloudParticleFilter(obs, process, config, X0[None], P0[None], seeds=[5])
    for k in range(12):
        if k:
            filt.predict(slice(None))
        if k == 10:
            kept = (filt.X.copy(), filt.log_w.copy(), filt.x.copy(), filt.P.copy())
            filt.update(slice(None), z[k][None], var[k][None], None)
            assert all(np.array_equal(a, b) for a, b in zip(kept, (filt.X, filt.log_w, filt.x, filt.P)))
            assert np.array_equal(out.x[k], filt.x[0]) and np.array_equal(out.P[k], filt.P[0])
            continue
        up = filt.update(slice(None), z[k][None], var[k][None], None)
        filt.set_state(slice(None), up.x, up.P)
    assert np.array_equal(out.x[11], filt.x[0]) and np.array_equal(out.P[11], filt.P[0])
