"""The particle filter ``pf`` on stacks: its resampler against filterpy's, its moments against the Kalman filter on
linear-Gaussian models (exact by its regression moments; its particles converging at 1/√N), reproducibility
whatever the stacking, the full R and AoA1's delayed state, and ``run --filter pf`` end to end with the recorded
particle cloud."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from filterpy.monte_carlo import systematic_resample as filterpy_systematic

from tracking.errors import TrackingError
from tracking.filters.loop import run_filter, run_filters
from tracking.filters.particle import ParticleFilter, StackParticleFilter
from tracking.filters.particle_moves import systematic_resample
from tracking.filters.protocol import FilterConfig
from tracking.filters.registry import get_filter, stack_factory
from tracking.methods.observation import observation_function
from tracking.models.vehicle import NX, ProcessModel, sample_trajectory
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo.identity import config_identity
from tracking.studies.montecarlo.runner import run_monte_carlo
from tracking.studies.tracked_run import run_study

sys.path.insert(0, __file__.rsplit("/", 1)[0])
from test_filters import LINEAR, P0, X0, kalman_reference, linear_problem  # noqa: E402
from test_recording import entities, table_patterns  # noqa: E402


def test_resampler_equals_filterpys_on_one_run_and_is_run_by_run(rng):
    w = rng.random((3, 257)) ** 4
    w /= w.sum(axis=1, keepdims=True)
    uniforms = np.empty(3)
    ref = []
    for i in range(3):
        np.random.seed(1000 + i)                 # filterpy draws its offset from numpy's global generator
        ref.append(filterpy_systematic(w[i]))
        np.random.seed(1000 + i)
        uniforms[i] = np.random.random()
    got = systematic_resample(w, uniforms)
    assert np.array_equal(got, np.array(ref))
    assert np.array_equal(got[1:2], systematic_resample(w[1:2], uniforms[1:2]))


def test_registered_with_a_stacked_form():
    assert get_filter("pf") is ParticleFilter
    assert stack_factory("pf") is StackParticleFilter
    with pytest.raises(TrackingError, match=r"particles must be an integer in \[50, 1000000\]"):
        FilterConfig(kind="pf", particles=10)


def test_linear_gaussian_moments_are_the_kalman_filters(rng):
    """On a linear-Gaussian model the regression moments are the Kalman filter's for any sample (to rounding),
    a predict-only step and the unobserved velocities and heading included."""
    process, obs, X, z, var = linear_problem(rng, n=60)
    z[20] = np.nan
    xs, Ps = kalman_reference(process, z, var, skip=(20,))
    out = run_filter(obs, process, FilterConfig(kind="pf", gate_probability=None, particles=60), X0, P0, z, var,
                     seed=1)
    assert np.allclose(out.x, xs, rtol=0, atol=1e-9)
    assert np.allclose(out.P, Ps, rtol=1e-7, atol=1e-14)


def test_full_R_enters_the_likelihood(rng):
    """A correlated R (diag σ ρ diag σ, as AoA1's α̂, d̂_tr) gives the Kalman filter's posterior with that R."""
    process, obs, X, z, var = linear_problem(rng, n=20)
    rho = np.array([[1.0, 0.6, 0.0], [0.6, 1.0, -0.3], [0.0, -0.3, 1.0]])
    corr = np.broadcast_to(rho, (20, 3, 3))
    sd = np.sqrt(var)
    R = rho * sd[:, :, None] * sd[:, None, :]
    ekf = run_filter(obs, process, FilterConfig(kind="ekf", gate_probability=None), X0, P0, z, var,
                     correlations=corr)
    pf = run_filter(obs, process, FilterConfig(kind="pf", gate_probability=None, particles=80), X0, P0, z, var,
                    correlations=corr, seed=2)
    diag = run_filter(obs, process, FilterConfig(kind="pf", gate_probability=None, particles=80), X0, P0, z, var,
                      seed=2)
    assert np.allclose(pf.x, ekf.x, atol=1e-9) and np.allclose(pf.P, ekf.P, rtol=1e-7, atol=1e-14)
    assert not np.allclose(diag.P[-1], pf.P[-1], rtol=1e-3)
    assert R.shape == (20, 3, 3)


def test_particles_converge_to_the_kalman_posterior_as_one_over_sqrt_n(rng):
    """The posterior cloud itself (its weighted sample mean, not the regression moments) approaches the Kalman
    posterior mean at the Monte Carlo rate: RMS error over 16 runs at N = 4000 is 1/4 of that at N = 250
    (√16), within ~3 sampling standard deviations of a ratio of RMS over 16 × 6 errors each (± 10 %)."""
    process = ProcessModel(q_long=0.5, q_lat=0.2, q_yaw=1e-3)
    obs = observation_function("pos", 1.6, 1.6, process.dt, registry=LINEAR)
    B = 16
    z = np.array([0.25, 7.9, 8.1])[None] + 0.08 * rng.standard_normal((B, 3))
    var = np.full((B, 3), 0.08**2)
    x0 = np.broadcast_to(X0, (B, NX)).copy()
    Pb = np.broadcast_to(P0, (B, NX, NX)).copy()
    kf = run_filters(obs, process, FilterConfig(kind="ekf", gate_probability=None), x0, Pb, z[:, None],
                     var[:, None])
    target = np.array([fr.x[0] for fr in kf])
    scale = np.sqrt(np.diagonal(np.array([fr.P[0] for fr in kf]), axis1=1, axis2=2))
    rms = {}
    for n in (250, 4000):
        filt = StackParticleFilter(obs, process, FilterConfig(kind="pf", particles=n), x0.copy(), Pb.copy(),
                                   seeds=[np.random.SeedSequence([7, b]) for b in range(B)])
        filt.update(slice(None), z, var, None)
        _, cloud, w = filt.posterior
        mean = np.einsum("rn,rnx->rx", w, cloud)
        rms[n] = float(np.sqrt(np.mean(((mean - target) / scale) ** 2)))
    ratio = rms[250] / rms[4000]
    assert 2.8 < ratio < 5.7, rms


def test_a_run_does_not_depend_on_its_stack(rng):
    """Three runs filtered together equal each filtered alone (per-run generators, per-run reductions): bit for
    bit."""
    assert_independent_of_stack(FilterConfig(kind="pf", particles=64), rng)


def assert_independent_of_stack(config, rng) -> None:
    """Three RToF runs filtered together by ``config``'s filter equal each run filtered alone, bit for bit."""
    process = ProcessModel(q_long=0.5, q_lat=0.2, q_yaw=1e-3)
    obs = observation_function("rtof", 1.6, 1.6, process.dt)
    X = np.stack([sample_trajectory(np.array([0.2, 8.0 + i, 0.1, 1.5, 0.02, 0.0]), 15, rng, process)
                  for i in range(3)])
    h = np.array([obs.h_batch(X[b]) for b in range(3)])
    var = np.full(h.shape, 1e-4)
    z = h + 1e-2 * rng.standard_normal(h.shape)
    seeds = [np.random.SeedSequence([3, b]) for b in range(3)]
    x0 = X[:, 0] + 0.05
    P = np.broadcast_to(np.diag([0.1, 0.1, 0.3, 0.3, 0.02, 0.01]) ** 2, (3, NX, NX))
    together = run_filters(obs, process, config, x0, P, z, var, seeds=seeds)
    for b in range(3):
        alone = run_filters(obs, process, config, x0[b:b + 1], P[b:b + 1], z[b:b + 1], var[b:b + 1],
                            seeds=seeds[b:b + 1])[0]
        assert np.array_equal(together[b].x, alone.x) and np.array_equal(together[b].P, alone.P)
        assert np.array_equal(together[b].nis, alone.nis, equal_nan=True)
    again = run_filters(obs, process, config, x0, P, z, var, seeds=seeds)
    assert np.array_equal(again[2].x, together[2].x)
    other = run_filters(obs, process, config, x0, P, z, var, seeds=[np.random.SeedSequence([4, b]) for b in range(3)])
    assert not np.array_equal(other[0].x, together[0].x)
    with pytest.raises(TrackingError, match="seeds must hold one seed per run"):
        run_filters(obs, process, config, x0, P, z, var, seeds=seeds[:2])


@pytest.mark.parametrize("coupling", ["tight", "loose"])
def test_monte_carlo_results_do_not_depend_on_the_chunking(coupling):
    """The same pf study serially in chunks of 1 and of 3 runs: identical numbers (each run's filter seeded from
    its own SeedSequence child), with the tight and the loose coupling (the fixes through the same loop)."""
    config = StudyConfig(scenario="platoon", method="rtof", filter="pf", truth="matched", duration=0.1,
                         particles=64, trials=10, coupling=coupling)
    a = run_monte_carlo(config, 3, seed=5, progress=False, chunk_runs=1)
    b = run_monte_carlo(config, 3, seed=5, progress=False, chunk_runs=3)
    for ra, rb in zip(a.records, b.records):
        assert np.array_equal(ra.nees, rb.nees) and np.array_equal(ra.error, rb.error)
        assert np.array_equal(ra.nis, rb.nis, equal_nan=True)
    assert np.isfinite(a.records[0].nees).all()
    ekf = run_monte_carlo(config.with_(filter="ekf"), 3, seed=5, progress=False)
    assert not np.array_equal(ekf.records[0].nees, a.records[0].nees)


def test_aoa1_delayed_state_runs_with_pf():
    """AoA1's delayed state (its clones exact functions of the current state: a singular P) and its correlated
    α̂, d̂_tr through the particle update."""
    r = run_study(StudyConfig(scenario="join", method="aoa1", filter="pf", truth="matched", duration=0.2,
                              particles=100, trials=10), 0)
    assert not r.diverged, r.divergence_reason
    assert np.isfinite(r.nees).all() and r.x_est.shape[1] == NX
    assert r.particles.shape == (r.t.shape[0], 100, NX)


def test_cli_run_pf_writes_the_particle_cloud(tmp_path):
    """``vlp-track run --filter pf --particles N`` end to end: the JSON, and the recording's particle cloud (100
    points per step of TX1, in the ego frame and in the error plane)."""
    from tracking.cli.commands import main
    rrd, out = tmp_path / "pf.rrd", tmp_path / "pf.json"
    assert main(["run", "--scenario", "platoon", "--method", "rtof", "--filter", "pf", "--particles", "200",
                 "--truth", "matched", "--duration", "0.2", "--trials", "10", "--rrd", str(rrd), "--json",
                 str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["filter"] == "pf" and data["particles"] == 200
    reader_cls = pytest.importorskip("rerun.chunk").RrdReader
    store = reader_cls(str(rrd)).store()
    n_steps = data["n_steps"]
    for entity in ("/world/estimate/particles", "/error/particles"):
        chunks = store.stream().filter(content=entity, is_static=False).to_chunks()
        rows = [p for ch in chunks for p in ch.to_record_batch().column("Points2D:positions").to_pylist()]
        assert rows and all(len(p) == 100 for p in rows), entity
        assert len(rows) == n_steps
    pats = table_patterns()
    logged = {e for e in entities(reader_cls(str(rrd))) if not e.startswith("/__")}
    assert not [e for e in logged if not any(p.match(e) for p in pats)]


def test_per_run_factory_is_a_stack_of_one(rng):
    """``get_filter("pf")`` builds one run's filter with filterpy's names; its steps are the stacked filter's."""
    process, obs, X, z, var = linear_problem(rng, n=5)
    config = FilterConfig(kind="pf", particles=50)
    one = get_filter("pf")(obs, process, config, X0, P0, seed=9)
    stack = StackParticleFilter(obs, process, config, X0[None], P0[None], seeds=[9])
    for k in range(5):
        if k:
            one.predict()
            stack.predict(slice(None))
        keep = np.array([True, False, True])                # z and R restricted to the mask, as the protocol
        one.update(z[k][keep], R=np.diag(var[k][keep]), mask=keep)
        up = stack.update(slice(None), z[k][None, [0, 2]], var[k][None, [0, 2]], np.array([0, 2]))
        stack.set_state(slice(None), up.x, up.P)
        assert np.array_equal(one.x, stack.x[0]) and np.array_equal(one.P, stack.P[0])
        assert one.y.shape == (2,) and one.S.shape == (2, 2) and np.allclose(one.SI @ one.S, np.eye(2))


def test_particles_identify_only_a_pf_study():
    """``particles`` changes no number of another filter's study: it is left out of that study's identity (a store
    written before the field existed stays resumable), and it is in a pf study's."""
    assert "particles" not in config_identity(StudyConfig(filter="ekf", particles=100))
    assert config_identity(StudyConfig(filter="pf", particles=100))["particles"] == 100
    assert config_identity(StudyConfig(filter="pf", particles=100)) != config_identity(StudyConfig(filter="pf"))
