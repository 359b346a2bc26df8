"""The interacting multiple model filter (``imm``, :mod:`tracking.filters.imm`): one mode is its filter, angles are
mixed on the circle, mode probabilities follow a manoeuvre, the loop's assignments (gate, re-initiation) act on every
mode, and the mode probabilities reach the result, ``vlp-track run --json`` and the recording."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from tracking import cli
from tracking.errors import TrackingError
from tracking.filters.filterpy_adapter import FilterpyEKF, FilterpyUKF
from tracking.filters.gaussian_sum import GsfConfig
from tracking.filters.imm import ImmConfig
from tracking.filters.loop import run_filter
from tracking.filters.mixture import moment_match
from tracking.filters.protocol import FilterConfig
from tracking.filters.registry import get_filter, register_filter, unregister_filter
from tracking.models.vehicle import IPSI, NX, ProcessModel
from tracking.studies.config import StudyConfig
from tracking.studies.vehicle_run import prepare_vehicle_run

ONE_MODE = dict(mode_names=("only",), q_scales=(1.0,), sojourn_s=(1.0,))
TWO_MODES = dict(mode_names=("quiet", "manoeuvre"), q_scales=(1e-4, 1.0), sojourn_s=(4.0, 1.0))


class PositionObservation:
    """z = (x11, y11) + noise: a linear observation of the vehicle state (the synthetic manoeuvre)."""

    name = "position"
    n_obs = 2
    angular = np.zeros(2, dtype=bool)
    any_angular = False
    H = np.eye(2, NX)

    def h_and_jacobian(self, x, offset=None):
        return self.H @ x, self.H.copy()

    def h_batch(self, X, offset=None):
        return np.asarray(X) @ self.H.T


def imm_filter(process, imm: ImmConfig, x0, P0, obs=None):
    config = FilterConfig(kind="imm", imm=imm)
    return get_filter("imm")(obs or PositionObservation(), process, config, x0, P0)


@pytest.fixture(scope="module")
def prepared():
    return prepare_vehicle_run(StudyConfig(scenario="lane-change", method="aoa2", duration=0.3, trials=20), 3)


def filtered(prep, config):
    return run_filter(prep.obs, prep.process, config, prep.x_hat0, prep.P0, prep.z, prep.R_filter, prep.inputs,
                      initiator=prep.initiator)


class PerRunEKF(FilterpyEKF):
    """The built-in filterpy EKF as a user's filter: the loop runs it per run (not on stacks), as the IMM's modes."""


class PerRunUKF(FilterpyUKF):
    """The built-in filterpy UKF as a user's filter (per run)."""


@pytest.mark.parametrize("mode_filter, per_run", [("ekf", PerRunEKF), ("ukf", PerRunUKF)])
def test_one_mode_is_its_filter(prepared, mode_filter, per_run):
    # the reference runs the mode's own filterpy object through the same per-run wrapper as the IMM's modes; the
    # built-in on stacks agrees with it to rounding only (tests/tracking/test_batched.py)
    register_filter("per-run-reference", per_run)
    try:
        ref = filtered(prepared, FilterConfig(kind="per-run-reference"))
    finally:
        unregister_filter("per-run-reference")
    one = filtered(prepared, FilterConfig(kind="imm", imm=ImmConfig(**ONE_MODE, mode_filter=mode_filter)))
    scale = np.max(np.abs(ref.x))
    np.testing.assert_allclose(one.x, ref.x, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(one.P, ref.P, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref.P)))
    np.testing.assert_allclose(one.nis, ref.nis, rtol=1e-12)
    np.testing.assert_array_equal(one.gated, ref.gated)
    np.testing.assert_array_equal(one.mode_probability, np.ones((ref.x.shape[0], 1)))
    assert ref.mode_probability is None


def test_mixing_wraps_angles():
    eps = 0.1
    X = np.zeros((2, NX))
    X[:, IPSI] = [math.pi - eps, -(math.pi - eps)]
    P = np.array([np.eye(NX) * 1e-4] * 2)
    angular = ProcessModel().angular_state
    x, Pm = moment_match(X.copy(), P, np.array([0.5, 0.5]), angular, 0)
    assert abs(x[IPSI] - math.pi) < 1e-12                        # plain addition would give 0
    assert Pm[IPSI, IPSI] == pytest.approx(1e-4 + eps**2)       # the spread of ±ε about π, not of ±(π − ε)
    # the same inside the filter: two modes at ±(π − ε), mixed half and half, predict ψ ≈ π
    imm = imm_filter(ProcessModel(), ImmConfig(**TWO_MODES, transition=((0.5, 0.5), (0.5, 0.5))), X[0], P[0])
    imm.filters[1].x = X[1].copy()
    imm.mu = np.array([0.5, 0.5])
    imm.predict()
    for f in imm.filters:
        assert abs(f.x[IPSI] - math.pi) < 1e-12
    assert abs(imm.x[IPSI] - math.pi) < 1e-12


def synthetic_manoeuvre(rng, dt=0.005, n=1200, start=500, stop=700, accel=8.0, sigma=0.02):
    """Straight at constant velocity, a lateral acceleration of ``accel`` from ``start`` to ``stop``, straight again;
    position measured with σ = ``sigma``."""
    a = np.zeros(n)
    a[start:stop] = accel
    vx = np.concatenate([[0.0], np.cumsum(a[:-1]) * dt])
    x = np.concatenate([[0.0], np.cumsum(vx[:-1]) * dt])
    truth = np.zeros((n, NX))
    truth[:, 0], truth[:, 1], truth[:, 2] = x, 10.0, vx
    z = truth[:, :2] + sigma * rng.standard_normal((n, 2))
    return truth, z, np.full((n, 2), sigma**2)


def test_mode_probabilities_sum_to_one_and_follow_a_manoeuvre(rng):
    truth, z, var = synthetic_manoeuvre(rng)
    process = ProcessModel(q_long=64.0, q_lat=64.0, q_yaw=1e-4)     # a_peak² τ with τ = 1 s
    imm = FilterConfig(kind="imm", imm=ImmConfig(**TWO_MODES))
    fr = run_filter(PositionObservation(), process, imm, truth[0], np.diag([1e-4, 1e-4, 1e-2, 1e-2, 1e-4, 1e-4]), z,
                    var)
    mp = fr.mode_probability
    assert mp.shape == (truth.shape[0], 2)
    np.testing.assert_allclose(mp.sum(axis=1), 1.0, rtol=0, atol=1e-12)
    manoeuvre = mp[:, 1]
    # straight: the quiet mode; during the manoeuvre the manoeuvre mode rises (a constant acceleration is also
    # followed by the quiet mode, started from the mixed state, so it does not take over for good)
    assert np.mean(manoeuvre[200:500]) < 0.05 and np.mean(manoeuvre[900:]) < 0.05
    assert np.mean(manoeuvre[500:700]) > 0.3
    assert np.mean(manoeuvre[500:700]) > 10 * max(np.mean(manoeuvre[200:500]), np.mean(manoeuvre[900:]))
    assert not fr.diverged


def test_restoring_the_prior_restores_every_mode_and_reinitiation_resets_them():
    imm = imm_filter(ProcessModel(), ImmConfig(), np.zeros(NX), np.eye(NX) * 0.01)
    imm.predict()
    before = [(f.x.copy(), f.P.copy()) for f in imm.filters]
    mu_before = imm.mode_probability
    x_prior, P_prior = imm.x, imm.P
    imm.update(np.array([0.3, -0.2]), R=np.eye(2) * 1e-4)
    assert not np.allclose(imm.x, x_prior) and not np.array_equal(imm.mode_probability, mu_before)
    imm.x, imm.P = x_prior, P_prior                                  # the χ² gate undoes the update
    for f, (x, P) in zip(imm.filters, before):
        np.testing.assert_array_equal(f.x, x)
        np.testing.assert_array_equal(f.P, P)
    np.testing.assert_array_equal(imm.mode_probability, mu_before)
    x_new, P_new = np.arange(NX, dtype=float), np.eye(NX) * 0.5        # a re-initiation
    imm.update(np.array([0.3, -0.2]), R=np.eye(2) * 1e-4)
    imm.x, imm.P = x_new, P_new
    for f in imm.filters:
        np.testing.assert_array_equal(f.x, x_new)
        np.testing.assert_array_equal(f.P, P_new)
    np.testing.assert_allclose(imm.mode_probability, ImmConfig().initial(ProcessModel().dt))


def test_transition_matrix_and_initial_probabilities_follow_the_sojourn_times():
    c = ImmConfig(**TWO_MODES)
    T = c.transition_matrix(0.005)
    np.testing.assert_allclose(T.sum(axis=1), 1.0)
    np.testing.assert_allclose(np.diag(T), np.exp(-0.005 / np.array([4.0, 1.0])))
    pi = c.initial(0.005)
    np.testing.assert_allclose(pi @ T, pi, atol=1e-15)
    assert pi[0] == pytest.approx(0.8, rel=1e-3)                     # π ∝ sojourn time for two modes


@pytest.mark.parametrize("bad, match", [
    (dict(q_scales=(1.0,)), "q_scales"), (dict(sojourn_s=(1.0, 1.0, -1.0)), "sojourn_s"),
    (dict(transition=((0.5, 0.6, 0.0),) * 3), "transition"), (dict(initial_probability=(0.3, 0.3, 0.3)), "initial"),
    (dict(mode_names=("a", "a")), "mode_names"), (dict(mode_filter="imm"), "mode_filter")])
def test_bad_settings_are_refused(bad, match):
    with pytest.raises(TrackingError, match=match):
        ImmConfig(**bad)


def test_an_unknown_mode_filter_is_refused():
    with pytest.raises(TrackingError, match="imm.mode_filter"):
        FilterConfig(kind="imm", imm=ImmConfig(mode_filter="nope"))


def test_run_json_and_recording_carry_the_mode_probabilities(tmp_path, monkeypatch):
    monkeypatch.setenv("RERUN_ANALYTICS", "off")
    out, rrd = tmp_path / "run.json", tmp_path / "run.rrd"
    assert cli.main(["run", "--scenario", "lane-change", "--method", "aoa2", "--filter", "imm", "--duration", "0.2",
                     "--trials", "20", "--json", str(out), "--rrd", str(rrd)]) == 0
    doc = json.loads(out.read_text())
    assert doc["mode_names"] == list(ImmConfig().mode_names) == ["quiet", "moderate", "manoeuvre"]
    mp = np.array(doc["mode_probability"], dtype=float)
    assert mp.shape == (doc["n_steps"], 3)
    np.testing.assert_allclose(mp.sum(axis=1), 1.0, atol=1e-12)
    from rerun.chunk import RrdReader
    store = RrdReader(str(rrd)).store()
    for j, name in enumerate(doc["mode_names"]):
        chunks = store.stream().filter(content=f"/filter/mode_probability/{name}", is_static=False).to_chunks()
        values = np.concatenate([np.concatenate(c.to_record_batch().column("Scalars:scalars").to_pylist())
                                 for c in chunks])
        np.testing.assert_array_equal(values, mp[:, j])
    ekf = tmp_path / "ekf.json"
    assert cli.main(["run", "--scenario", "lane-change", "--method", "aoa2", "--duration", "0.2", "--trials", "20",
                     "--json", str(ekf), "--no-rrd"]) == 0
    assert "mode_probability" not in json.loads(ekf.read_text())


def test_a_gated_update_leaves_the_modes_as_a_missing_measurement(rng):
    truth, z, var = synthetic_manoeuvre(rng, n=400, start=150, stop=250)
    process = ProcessModel(q_long=64.0, q_lat=64.0, q_yaw=1e-4)
    config = FilterConfig(kind="imm", imm=ImmConfig(**TWO_MODES))
    P0 = np.diag([1e-4, 1e-4, 1e-2, 1e-2, 1e-4, 1e-4])
    outlier, missing = z.copy(), z.copy()
    outlier[200] += 5.0                                              # 250 σ: rejected by the χ² gate
    missing[200] = np.nan
    gated = run_filter(PositionObservation(), process, config, truth[0], P0, outlier, var)
    skipped = run_filter(PositionObservation(), process, config, truth[0], P0, missing, var)
    assert gated.gated[200] and gated.n_gated == 1
    np.testing.assert_array_equal(gated.x, skipped.x)
    np.testing.assert_array_equal(gated.P, skipped.P)
    np.testing.assert_array_equal(gated.mode_probability, skipped.mode_probability)


@pytest.mark.parametrize("field", ["imm", "gsf"])
def test_a_bank_refuses_components_that_draw_at_random(field):
    """A bank builds its components once per run without the run's seed: a particle filter there would give every
    run the same draws, so it is refused, naming the field and the filters it accepts."""
    bank = {"imm": dict(imm=ImmConfig(mode_filter="pf")), "gsf": dict(gsf=GsfConfig(component_filter="pf"))}[field]
    name = "imm.mode_filter" if field == "imm" else "gsf.component_filter"
    with pytest.raises(TrackingError, match=rf"{name} must be one of .*ekf.*got 'pf': it draws from a generator"):
        FilterConfig(kind=field, **bank)
    with pytest.raises(TrackingError, match=rf"{name} must be one of"):
        FilterConfig(kind=field, **{"imm": dict(imm=ImmConfig(mode_filter="nope")),
                                    "gsf": dict(gsf=GsfConfig(component_filter="nope"))}[field])
