"""The Gaussian-sum filter (``gsf``, :mod:`tracking.filters.gaussian_sum`): one component is its filter, the split
keeps the prior's moments and lies along the least observed direction, the weights stay normalised, the mixture's
moments are the direct sums, and the loop's gate undoes an update of the whole bank."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tracking.errors import TrackingError
from tracking.filters.filterpy_adapter import FilterpyEKF, FilterpyUKF
from tracking.filters.gaussian_sum import GsfConfig, given_direction, split_direction
from tracking.filters.loop import run_filter
from tracking.filters.protocol import FilterConfig
from tracking.filters.registry import get_filter, register_filter, unregister_filter
from tracking.models.vehicle import IPSI, NX, ProcessModel
from tracking.studies.config import StudyConfig
from tracking.studies.vehicle_run import prepare_vehicle_run


class StateObservation:
    """z = the state without its heading ψ, + noise: a linear observation that leaves ψ alone unobserved."""

    name = "state-but-heading"
    n_obs = NX - 1
    angular = np.zeros(NX - 1, dtype=bool)
    any_angular = False
    H = np.delete(np.eye(NX), IPSI, axis=0)

    def h_and_jacobian(self, x, offset=None):
        return self.H @ x, self.H.copy()

    def h_batch(self, X, offset=None):
        return np.asarray(X) @ self.H.T


class RangeObservation:
    """z = |(x11, y11)|: the range of TX1, a nonlinear observation whose weights the components' likelihoods move."""

    name = "range"
    n_obs = 1
    angular = np.zeros(1, dtype=bool)
    any_angular = False

    def h_and_jacobian(self, x, offset=None):
        r = math.hypot(x[0], x[1])
        H = np.zeros((1, x.shape[0]))
        H[0, :2] = x[:2] / r
        return np.array([r]), H

    def h_batch(self, X, offset=None):
        return np.hypot(X[:, 0], X[:, 1])[:, None]


def gsf_filter(obs, x0, P0, **gsf):
    config = FilterConfig(kind="gsf", gsf=GsfConfig(**gsf))
    return get_filter("gsf")(obs, ProcessModel(), config, x0, P0)


PRIOR_X = np.array([1.0, 8.0, 0.5, -0.2, 0.1, 0.0])
PRIOR_P = np.diag([0.04, 0.25, 0.01, 0.01, 0.003, 1e-4])


def direct_moments(f):
    """The mixture's mean and covariance summed component by component (no helper of the filter)."""
    w = f.weights
    X = [np.asarray(c.x, dtype=float) for c in f.filters]
    x = sum(wi * xi for wi, xi in zip(w, X))
    P = sum(wi * (np.asarray(c.P) + np.outer(xi - x, xi - x)) for wi, c, xi in zip(w, f.filters, X))
    return x, P


@pytest.fixture(scope="module")
def prepared():
    return prepare_vehicle_run(StudyConfig(scenario="lane-change", method="aoa2", duration=0.3, trials=20), 3)


class PerRunEKF(FilterpyEKF):
    """The built-in filterpy EKF as a user's filter: run per run, as the GSF's components."""


class PerRunUKF(FilterpyUKF):
    """The built-in filterpy UKF as a user's filter (per run)."""


@pytest.mark.parametrize("component, per_run", [("ekf", PerRunEKF), ("ukf", PerRunUKF)])
def test_one_component_is_its_filter(prepared, component, per_run):
    def filtered(config):
        return run_filter(prepared.obs, prepared.process, config, prepared.x_hat0, prepared.P0, prepared.z,
                          prepared.R_filter, prepared.inputs, initiator=prepared.initiator)

    register_filter("per-run-reference", per_run)
    try:
        ref = filtered(FilterConfig(kind="per-run-reference"))
    finally:
        unregister_filter("per-run-reference")
    one = filtered(FilterConfig(kind="gsf", gsf=GsfConfig(n_components=1, component_filter=component)))
    np.testing.assert_allclose(one.x, ref.x, rtol=0, atol=1e-12 * np.max(np.abs(ref.x)))
    np.testing.assert_allclose(one.P, ref.P, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref.P)))
    np.testing.assert_allclose(one.nis, ref.nis, rtol=1e-12)
    np.testing.assert_array_equal(one.gated, ref.gated)


@pytest.mark.parametrize("n, tau", [(2, 0.5), (7, 0.35), (11, 0.2)])
def test_nodes_keep_the_prior_moments(n, tau):
    u, w = GsfConfig(n_components=n, component_sigma=tau).nodes()
    assert w.shape == u.shape == (n,) and np.all(w > 0)
    assert w.sum() == pytest.approx(1.0, abs=1e-15)
    assert abs(w @ u) < 1e-15
    assert w @ u**2 + tau**2 == pytest.approx(1.0, rel=1e-14)


def test_split_lies_along_the_unobserved_direction():
    # every state but ψ observed: the split is along ψ, one prior σ long (g = P a with aᵀ P a = 1)
    g = split_direction(PRIOR_P, StateObservation.H, np.eye(NX - 1) * 1e-4)
    assert np.allclose(g / g[IPSI], np.eye(NX)[IPSI], atol=1e-9)
    assert g[IPSI] ** 2 == pytest.approx(PRIOR_P[IPSI, IPSI], rel=1e-9)     # one prior σ along ψ


def test_a_given_direction_extends_to_the_clones_by_regression(rng):
    # a 6-state prior with 3 clones, correlated as a delayed state's: the split is ∝ d on the state, one σ long,
    # and its clone part is the regression E[clones | state moved along d]
    A = rng.standard_normal((9, 9))
    P = A @ A.T + 9 * np.eye(9)
    d = np.array([0.0, -1.6, 0.0, 0.0, 1.0, 0.0])
    g = given_direction(P, d)
    np.testing.assert_allclose(g[:6] / g[4], d, atol=1e-12)
    a = np.linalg.solve(P[:6, :6], g[:6])
    np.testing.assert_allclose(g[6:], P[6:, :6] @ a, rtol=1e-12)
    assert float(g[:6] @ a) == pytest.approx(1.0, rel=1e-12)          # one prior σ along the split
    with pytest.raises(TrackingError, match="direction"):
        given_direction(P[:4, :4], d)


def test_split_and_update_keep_moments_and_normalised_weights(rng):
    f = gsf_filter(RangeObservation(), PRIOR_X, PRIOR_P, n_components=7, merge_distance=0.0, prune_weight=0.0)
    f.predict()
    x_prior, P_prior = f.x.copy(), f.P.copy()
    f.split(np.array([[1e-4]]))                             # the bank before any update: the prior's moments
    x, P = direct_moments(f)
    np.testing.assert_allclose(x, x_prior, rtol=0, atol=1e-12)
    np.testing.assert_allclose(P, P_prior, rtol=0, atol=1e-12)
    f.x, f.P = x_prior.copy(), P_prior.copy()               # back to one component, split at the update
    assert f.n_components == 1 and f.split_pending
    for _ in range(20):
        f.predict()
        f.update(np.array([8.2 + 0.01 * rng.standard_normal()]), R=np.array([[1e-4]]))
        assert f.weights.sum() == pytest.approx(1.0, abs=1e-12) and np.all(f.weights >= 0)
        x, P = direct_moments(f)
        np.testing.assert_allclose(f.x, x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(f.P, P, rtol=0, atol=1e-12 * np.abs(P).max())
    assert f.n_components == 7 and f.weights.max() > 2 * f.weights.min()   # the likelihoods moved the weights


def test_moments_wrap_the_heading():
    x = PRIOR_X.copy()
    x[IPSI] = math.pi - 0.01
    f = gsf_filter(StateObservation(), x, PRIOR_P, n_components=5, merge_distance=0.0)
    f.update(StateObservation.H @ x, R=np.eye(NX - 1) * 1e-4)      # the split is along ψ, the one unobserved
    for c in f.filters:                                    # components holding ψ wrapped, some just past π
        c.x[IPSI] = math.remainder(c.x[IPSI], 2 * math.pi)
    assert any(c.x[IPSI] < 0 for c in f.filters)
    f.predict()                                            # ω = 0: ψ unchanged, the mixture recombined
    assert abs(math.remainder(f.x[IPSI] - x[IPSI], 2 * math.pi)) < 1e-9      # π − 0.01, not pulled towards 0
    assert f.P[IPSI, IPSI] == pytest.approx(PRIOR_P[IPSI, IPSI], rel=1e-6)   # the spread about π, not ±π


def test_gate_restores_the_bank_and_reinitiation_collapses_it(rng):
    f = gsf_filter(RangeObservation(), PRIOR_X, PRIOR_P, n_components=5)
    f.predict()
    x0, P0 = f.x.copy(), f.P.copy()
    f.update(np.array([8.3]), R=np.array([[1e-4]]))
    assert f.n_components > 1 and not np.allclose(f.x, x0)
    f.x, f.P = x0.copy(), P0.copy()                          # the gate's rejection: the prior, by value
    assert f.n_components == 1 and f.split_pending
    np.testing.assert_array_equal(f.x, x0)
    f.update(np.array([8.3]), R=np.array([[1e-4]]))
    w = f.weights.copy()
    f.predict()
    f.x = PRIOR_X + 1.0                                      # a re-initiation: one component, split at next update
    f.P = PRIOR_P
    assert f.n_components == 1 and f.split_pending and len(w) > 1
    np.testing.assert_array_equal(f.x, PRIOR_X + 1.0)


@pytest.mark.parametrize("field, value", [("n_components", 0), ("component_sigma", 1.0), ("span", -1.0),
                                          ("prune_weight", 1.0), ("merge_distance", math.nan),
                                          ("component_filter", "gsf"), ("direction", (0.0, 0.0))])
def test_bad_settings_name_the_parameter(field, value):
    with pytest.raises(TrackingError, match=field):
        GsfConfig(**{field: value})
    with pytest.raises(TrackingError, match="component_filter"):
        FilterConfig(kind="gsf", gsf=GsfConfig(component_filter="nope"))
