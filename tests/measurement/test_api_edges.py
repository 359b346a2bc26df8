"""Bad input at the API edges raises MeasurementError naming the parameter (audit cases and their neighbours)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from measurement.bounds import MIN_INVERTIBLE, crlb, fim_rank, fisher_information
from measurement.errors import MeasurementError, SingularGeometryError, as_real_array, require_bool
from measurement.geometry import MAX_COORDINATE, METHODS, AoA1, AoA2, PDoA, RToF
from measurement.layouts import uniform_circular
from measurement.presets import KOKDOGAN_ROOM
from measurement.rss import (
    RANGE_MAX_DISTANCE,
    crlb_uniform_circular,
    crlb_vertical_circular_far_from_axis,
    range_crlb_std,
    range_fisher_information,
    simo_crlb,
    simo_fim,
    simo_fim_signal_dependent,
    simo_rss,
)

ROOM = KOKDOGAN_ROOM
L_T = np.array(ROOM.led_position)
OFFSETS, NORMALS = uniform_circular(8, 0.05, np.deg2rad(20.0))
SIMO = dict(l_T=L_T, offsets=OFFSETS, normals=NORMALS, m=ROOM.lambertian_order, P_T=ROOM.tx_power_w,
            areas=ROOM.pd_area_m2)
L_R = np.array([0.5, 0.3, 0.5])
MODELS = {"pdoa": (PDoA(1.6, 1.4), 2), "rtof": (RToF(1.6), 4), "aoa2": (AoA2(1.6), 4), "aoa1": (AoA1(), 6)}
GOOD_P = {"pdoa": [0.3, 5.0], "rtof": [0.3, 5.0, 1.7, 5.1], "aoa2": [0.3, 5.0, 1.7, 5.1],
          "aoa1": [0.3, 5.0, 0.5, 5.2, 1.7, 5.0]}


# ---------------------------------------------------------------------------------------------- bounds.py
def test_fisher_information_refuses_overflow_to_inf():
    with pytest.raises(MeasurementError, match="J and variances.*overflows"):
        fisher_information([[1e200]], [1])


def test_fisher_information_refuses_subnormal_variance():
    with pytest.raises(MeasurementError, match=r"variances must be >= 5.56e-309.*1e-320"):
        fisher_information(np.eye(2), 1e-320)


@pytest.mark.parametrize("bad", [[1 + 1j, 1.0], "1.0", [None, 1.0]])
def test_fisher_information_refuses_non_real_variances(bad):
    with pytest.raises(MeasurementError, match="variances"):
        fisher_information(np.eye(2), bad)


@pytest.mark.parametrize("bad", [[[1 + 2j, 0], [0, 1]], "eye"])
def test_fisher_information_refuses_non_real_jacobian(bad):
    with pytest.raises(MeasurementError, match="J must"):
        fisher_information(bad, [1.0, 1.0])


def test_crlb_of_a_fim_whose_inverse_overflows_is_singular():
    with pytest.raises(SingularGeometryError, match="overflows"):
        crlb(1e-320 * np.eye(2))
    assert fim_rank(1e-320 * np.eye(2)) == 0
    assert MIN_INVERTIBLE == pytest.approx(5.56e-309, rel=1e-3)


def test_crlb_refuses_complex_and_string_fim():
    with pytest.raises(MeasurementError, match="F must be real"):
        crlb(np.eye(2) * (1 + 1j))
    with pytest.raises(MeasurementError, match="F must be"):
        crlb("eye")


@settings(max_examples=50, deadline=None)
@given(st.floats(min_value=-320, max_value=300))
def test_crlb_is_finite_or_singular_at_every_scale(log10_scale):
    F = 10.0**log10_scale * np.array([[2.0, 0.5], [0.5, 1.0]])
    try:
        C = crlb(F)
    except SingularGeometryError:
        return
    assert np.all(np.isfinite(C))


# --------------------------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("method", list(MODELS))
def test_models_refuse_coordinates_beyond_max_coordinate(method):
    model, p = MODELS[method]
    P = np.full(p, 1e160)
    for f in (model.h, model.jacobian):
        with pytest.raises(MeasurementError, match=r"P coordinates must satisfy \|x\| <= 1e\+09 m"):
            f(P)


def test_aoa2_jacobian_at_1e160_is_refused_not_zero():
    with pytest.raises(MeasurementError, match="MAX_COORDINATE"):
        AoA2(1.6).jacobian(np.full(4, 1e160))


@pytest.mark.parametrize("method", list(MODELS))
def test_models_jacobian_is_nonzero_and_finite_up_to_max_coordinate(method):
    model, _ = MODELS[method]
    P = np.array(GOOD_P[method]) * (0.5 * MAX_COORDINATE / 5.2)
    J = model.jacobian(P)
    assert np.all(np.isfinite(J)) and np.any(J != 0)


@pytest.mark.parametrize("method", list(MODELS))
@pytest.mark.parametrize("bad, what", [("complex", "must be real"), ("string", "string"), ("none", "P must be")])
def test_models_refuse_complex_string_and_none(method, bad, what):
    model, p = MODELS[method]
    P = {"complex": np.array(GOOD_P[method], dtype=complex) + 1j, "string": "0.3, 5.0",
         "none": [None] * p}[bad]
    for f in (model.h, model.jacobian):
        with pytest.raises(MeasurementError, match=what):
            f(P)


@pytest.mark.parametrize("cls", [RToF, AoA2])
@pytest.mark.parametrize("L", ["1.6", 1.6 + 0j, 1e300, None])
def test_model_separations_refuse_strings_complex_huge(cls, L):
    with pytest.raises(MeasurementError, match="L must"):
        cls(L)


def test_pdoa_separations_refuse_bad_D():
    with pytest.raises(MeasurementError, match="D must"):
        PDoA(1.6, "1.4")


def test_residual_and_parameters_from_tx_refuse_non_real():
    with pytest.raises(MeasurementError, match="z must be real"):
        AoA2(1.6).residual(np.zeros(4) + 1j, np.zeros(4))
    with pytest.raises(MeasurementError, match="tx"):
        RToF(1.6).parameters_from_tx("tx")
    assert set(METHODS) == set(MODELS)


# ------------------------------------------------------------------------------------------------- rss
def test_range_crlb_std_refuses_huge_distance():
    with pytest.raises(MeasurementError, match=r"d must be <= RANGE_MAX_DISTANCE = 10000 m, got 1e\+308"):
        range_crlb_std(1e308, 1)
    with pytest.raises(MeasurementError, match="must be <= RANGE_MAX_DISTANCE"):
        range_crlb_std(2e4, 2e4)


def test_range_crlb_std_refuses_an_underflowing_received_current():
    with pytest.raises(MeasurementError, match="d = .* h = .* received current P0"):
        range_fisher_information(1e-100, 1e-200)


@settings(max_examples=40, deadline=None)
@given(st.floats(min_value=0.5, max_value=RANGE_MAX_DISTANCE), st.floats(min_value=0.0, max_value=1.0))
def test_range_crlb_std_is_finite_or_refused(d, frac):
    h = max(frac * d, 1e-3)
    try:
        out = range_crlb_std(d, min(h, d))
    except MeasurementError:
        return
    assert np.isfinite(out) and out > 0


@pytest.mark.parametrize("d", ["3", 3 + 0j, None])
def test_range_crlb_std_refuses_string_complex_none(d):
    with pytest.raises(MeasurementError, match="^d must"):
        range_crlb_std(d, 1.0)


@pytest.mark.parametrize("value", ["no", "yes", 0, 1, None, "True"])
def test_simo_fim_known_height_accepts_only_bools(value):
    with pytest.raises(MeasurementError, match="known_height must be a bool"):
        simo_fim(L_R, sigma2=ROOM.sigma2, known_height=value, **SIMO)
    with pytest.raises(MeasurementError, match="known_height must be a bool"):
        simo_fim_signal_dependent(L_R, known_height=value, **SIMO)


def test_simo_fim_known_height_accepts_numpy_bools():
    a = simo_fim(L_R, sigma2=ROOM.sigma2, known_height=np.bool_(True), **SIMO)
    b = simo_fim(L_R, sigma2=ROOM.sigma2, known_height=True, **SIMO)
    assert a.shape == (2, 2) and np.array_equal(a, b)
    assert require_bool("x", np.bool_(False)) is False


@pytest.mark.parametrize("m", [None, "1", 1 + 0j, True, [1.0, 2.0]])
def test_simo_fim_m_must_be_a_real_number(m):
    args = dict(SIMO, m=m)
    with pytest.raises(MeasurementError, match="^m must"):
        simo_fim(L_R, sigma2=ROOM.sigma2, known_height=True, **args)


@pytest.mark.parametrize("name, value", [("l_R", [0.5, 0.3 + 1j, 0.5]), ("l_R", "here"), ("P_T", "1"),
                                         ("areas", 1e-6 + 0j), ("fov", None), ("fov", "1.2")])
def test_simo_rss_refuses_non_real_inputs(name, value):
    args = dict(SIMO, l_R=L_R)
    args[name] = value
    with pytest.raises(MeasurementError, match=f"^{name} must"):
        simo_rss(**args)


def test_simo_fim_refuses_subnormal_sigma2():
    with pytest.raises(MeasurementError, match="sigma2 must be >="):
        simo_fim(L_R, sigma2=1e-320, known_height=True, **SIMO)


def test_simo_refuses_an_overflowing_rss():
    with pytest.raises(MeasurementError, match="overflow"):
        simo_rss(L_R, **dict(SIMO, m=400.0, P_T=1e300))


def test_simo_crlb_far_away_is_singular_not_silent():
    with pytest.raises(SingularGeometryError):
        simo_crlb([1e160, 0.0, 0.5], sigma2=ROOM.sigma2, known_height=True, **SIMO)


@pytest.mark.parametrize("name", ["H", "R", "beta"])
@pytest.mark.parametrize("value", ["1", 1 + 0j, None])
def test_closed_forms_refuse_non_real_scalars(name, value):
    args = dict(d_x=0.2, d_y=0.1, H=2.5, N=8, R=0.05, beta=0.3, m=1.0, P_T=1.0, S=1e-4, sigma2=1e-16)
    args[name] = value
    with pytest.raises(MeasurementError, match=f"^{name} must"):
        crlb_uniform_circular(**args)
    with pytest.raises(MeasurementError, match="^D must"):
        crlb_vertical_circular_far_from_axis("2", 2.5, 8, 0.05, 1.0, 1.0, 1e-4, 1e-16)


def test_as_real_array_keeps_real_input_bit_identical():
    x = np.array([0.1, -2.5, 1e-300])
    assert as_real_array("x", x) is x or np.array_equal(as_real_array("x", x), x)
    assert as_real_array("x", [1, 2]).dtype == float
    with pytest.raises(MeasurementError, match="ragged"):
        as_real_array("ragged", [[1.0, 2.0], [3.0]])
