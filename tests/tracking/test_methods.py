"""Method registry and the tracker's measurement function: state → P maps, kernels, Jacobians, fusion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from measurement.geometry import AoA1, AoA2, PDoA, RToF
from measurement.procedures import METHODS as PROCEDURES
from tracking.errors import TrackingError
from tracking.methods.observation import observation_function
from tracking.methods.registry import check_scenario, fusion_members, get_method, method_names
from tracking.methods.vehicle import aoa1_parameters, pdoa_parameters, two_tx_parameters
from tracking.models.vehicle import IPSI, NX

L = D = 1.6
DT = 0.005
SETTINGS = settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
METHODS = ("pdoa", "rtof", "aoa2", "aoa1")


@st.composite
def states(draw):
    """Valid vehicle states: target ahead (y11 in [2, 25] m), heading within ±0.5 rad, relative speed ≥ 0.5 m/s
    (AoA1's α needs a displacement)."""
    x = draw(st.floats(-6.0, 6.0))
    y = draw(st.floats(2.0, 25.0))
    speed = draw(st.floats(0.5, 8.0))
    direction = draw(st.floats(-math.pi, math.pi))
    psi = draw(st.floats(-0.5, 0.5))
    omega = draw(st.floats(-0.5, 0.5))
    return np.array([x, y, speed * math.sin(direction), speed * math.cos(direction), psi, omega])


def central_difference(f, x, step):
    cols = []
    for k in range(x.size):
        e = np.zeros_like(x)
        e[k] = step
        cols.append((f(x + e) - f(x - e)) / (2 * step))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("mapping,p", [(pdoa_parameters, 2), (two_tx_parameters, 4), (aoa1_parameters, 6)])
@SETTINGS
@given(x=states())
def test_parameter_map_jacobians_match_finite_differences(mapping, p, x):
    P, dP = mapping(x[None, :], D, DT)
    assert P.shape == (1, p) and dP.shape == (1, p, NX)
    step = 1e-6
    fd = central_difference(lambda s: mapping(s[None, :], D, DT)[0][0], x, step)
    # a central difference of a row of size |P_i| carries a rounding error of about ε |P_i| / step (3.5e-9 for a
    # 16 m row), beside which an entry of 0.007 is not resolved to 1e-7 relative; truncation is O(step²)
    rounding = 8 * np.finfo(float).eps * (1.0 + np.abs(P[0]))[:, None] / step
    assert np.all(np.abs(dP[0] - fd) <= 1e-7 * np.abs(fd) + rounding + 1e-9), (dP[0], fd)


@pytest.mark.parametrize("name", METHODS)
@SETTINGS
@given(x=states())
def test_kernel_equals_observation_model_composition(name, x):
    """The fast kernels are the geometry models composed with the state maps (to rounding)."""
    obs = observation_function(name, L, D, DT)
    h, H = obs.h_and_jacobian(x)
    h_ref, H_ref = obs.model_h_and_jacobian(x)
    np.testing.assert_allclose(h, h_ref, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(H, H_ref, rtol=1e-10, atol=1e-10 * np.abs(H_ref).max())
    np.testing.assert_allclose(obs.h_batch(x[None, :])[0], h_ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("name", METHODS)
@SETTINGS
@given(x=states())
def test_state_jacobian_matches_finite_differences(name, x):
    """H = ∂G/∂P · ∂P/∂x against central differences of h(x) (angles differenced on the circle)."""
    obs = observation_function(name, L, D, DT)
    _, H = obs.h_and_jacobian(x)
    step = np.array([1e-6, 1e-6, 1e-5, 1e-5, 1e-7, 1e-5])

    cols = []
    for k in range(NX):
        e = np.zeros(NX)
        e[k] = step[k]
        diff = obs.residual(obs.h(x + e), obs.h(x - e))
        cols.append(diff / (2 * step[k]))
    fd = np.stack(cols, axis=-1)
    scale = np.abs(fd).max(axis=1, keepdims=True)
    assert np.all(np.abs(H - fd) <= 1e-5 * np.abs(fd) + 1e-6 * scale + 1e-12), (H, fd)


def test_known_values_of_the_state_maps():
    x = np.array([0.4, 9.0, 0.3, 2.0, 0.1, 0.2])
    c, s = math.cos(0.1), math.sin(0.1)
    P, _ = two_tx_parameters(x[None], D, DT)
    np.testing.assert_allclose(P[0], [0.4, 9.0, 0.4 + D * c, 9.0 + D * s])
    P, _ = aoa1_parameters(x[None], D, DT)
    psi_p = 0.1 - DT * 0.2
    xa, ya = 0.4 - DT * 0.3, 9.0 - DT * 2.0
    np.testing.assert_allclose(P[0], [xa, ya, 0.4, 9.0, xa + D * math.cos(psi_p), ya + D * math.sin(psi_p)])
    obs = observation_function("aoa1", L, D, DT)
    h = obs.h(x)
    # α = atan2(d_x, d_y) and d_tr = |d| with d = v Δt: the odometry rows observe the relative velocity
    assert h[4] == pytest.approx(math.atan2(0.3, 2.0))
    assert h[5] == pytest.approx(DT * math.hypot(0.3, 2.0))
    # PDoA ignores the heading (parallel-vehicles model) and equals 000 eq. (6)
    obs = observation_function("pdoa", L, D, DT)
    x2 = x.copy()
    x2[IPSI] = 0.4
    np.testing.assert_array_equal(obs.h(x), obs.h(x2))
    np.testing.assert_allclose(obs.h(x), PDoA(L, D).h([0.4, 9.0]))


def test_models_are_the_geometry_classes():
    assert isinstance(observation_function("pdoa", L, D, DT).models[0], PDoA)
    assert isinstance(observation_function("rtof", L, D, DT).models[0], RToF)
    assert isinstance(observation_function("aoa2", L, D, DT).models[0], AoA2)
    assert isinstance(observation_function("aoa1", L, D, DT).models[0], AoA1)


def test_fusion_stacks_members():
    fused = observation_function("rtof+aoa2", L, D, DT)
    r, a = observation_function("rtof", L, D, DT), observation_function("aoa2", L, D, DT)
    x = np.array([0.2, 8.0, 0.0, 1.0, 0.05, 0.0])
    h, H = fused.h_and_jacobian(x)
    np.testing.assert_array_equal(h, np.concatenate([r.h(x), a.h(x)]))
    np.testing.assert_array_equal(H, np.concatenate([r.h_and_jacobian(x)[1], a.h_and_jacobian(x)[1]]))
    assert fused.observation_names[:4] == ("rtof.d11", "rtof.d12", "rtof.d21", "rtof.d22")
    np.testing.assert_array_equal(fused.angular, [False] * 4 + [True] * 4)
    assert fused.slices == (slice(0, 4), slice(4, 8))
    assert fused.member("aoa2").name == "aoa2"
    X = np.stack([x, x + 0.1])
    np.testing.assert_allclose(fused.h_batch(X), fused.h(X), rtol=1e-12)
    np.testing.assert_allclose(fused.jacobian(X)[1], fused.h_and_jacobian(X[1])[1], rtol=1e-10, atol=1e-12)


def test_residual_wraps_angles_only():
    obs = observation_function("rtof+aoa2", L, D, DT)
    z = np.array([10.0, 0, 0, 0, math.pi - 0.01, 0, 0, 0])
    zhat = np.array([4.0, 0, 0, 0, -math.pi + 0.01, 0, 0, 0])
    r = obs.residual(z, zhat)
    assert r[0] == pytest.approx(6.0)
    assert r[4] == pytest.approx(-0.02)


def test_registry_and_validity_table():
    assert set(method_names("vehicle")) == set(PROCEDURES)
    assert method_names("robot") == ("rss",)
    ok, why = check_scenario("pdoa", "join")
    assert not ok and "parallel" in why
    ok, why = check_scenario("aoa1", "lane-change")
    assert not ok and "heading" in why
    assert check_scenario("pdoa", "platoon") == (True, "")
    assert check_scenario("rtof+aoa1", "join") == (True, "")
    ok, why = check_scenario("rtof+pdoa", "lane-change")
    assert not ok and why.startswith("pdoa:")
    assert get_method("AoA2").name == "aoa2"


def test_bad_names_list_the_valid_ones():
    with pytest.raises(TrackingError, match=r"aoa1.*aoa2.*pdoa.*rtof"):
        get_method("tdoa")
    with pytest.raises(TrackingError, match="distinct"):
        fusion_members("rtof+rtof")
    with pytest.raises(TrackingError, match="non-empty"):
        fusion_members("rtof+")
    with pytest.raises(TrackingError, match="L must"):
        observation_function("rtof", 0.0, D, DT)
    with pytest.raises(TrackingError, match="state must"):
        observation_function("rtof", L, D, DT).h(np.zeros(5))


def test_validated_path_refuses_degenerate_geometry():
    """The validated model path (used for bounds) raises on a TX at a receiver; kernels are for filters only."""
    from measurement.errors import MeasurementError
    obs = observation_function("rtof", L, D, DT)
    with pytest.raises(MeasurementError):
        obs.h(np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0]))




@pytest.mark.parametrize("name", METHODS)
def test_kernel_on_a_stack_of_any_shape_equals_the_single_states(name, rng):
    """One kernel per method: a (2, 3, 6) stack (numpy) gives, state by state, the single-state call (math), and the
    h-only call gives the same h."""
    kernel = get_method(name).kernel
    X = np.column_stack([rng.uniform(-2, 3, 6), rng.uniform(4, 9, 6), rng.normal(0, 1, 6), rng.normal(2, 1, 6),
                         rng.normal(0, 0.2, 6), rng.normal(0, 0.1, 6)])
    h, H = kernel.h_and_jacobian(X.reshape(2, 3, NX), L, D, DT)
    assert h.shape[:2] == (2, 3) and H.shape[:2] == (2, 3) and H.shape[-1] == NX and H.flags.c_contiguous
    np.testing.assert_allclose(kernel.h(X.reshape(2, 3, NX), L, D, DT), h, rtol=0.0, atol=0.0)
    for i, x in enumerate(X):
        h1, H1 = kernel.h_and_jacobian(x, L, D, DT)
        np.testing.assert_allclose(h.reshape(6, -1)[i], h1, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(H.reshape((6,) + H.shape[2:])[i], H1, rtol=1e-13, atol=1e-15)
        np.testing.assert_allclose(kernel.h(x, L, D, DT), h1, rtol=0.0, atol=0.0)


@pytest.mark.parametrize("name", METHODS)
def test_the_spec_builds_the_model_by_the_model_class(name):
    model = get_method(name).model_factory(L, D)
    assert type(model).from_separations(L, D) == model
    assert model == {"pdoa": PDoA(L, D), "rtof": RToF(L), "aoa2": AoA2(L), "aoa1": AoA1()}[name]
