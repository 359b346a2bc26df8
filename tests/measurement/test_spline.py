"""measurement.spline.CubicSpline against scipy.interpolate.CubicSpline (not-a-knot): the same coefficients and the
same values, first, second and third derivatives on dense grids (inside, on the knots, extrapolated, NaN), for
random knots and for the two tables the package evaluates (the lens QRX response, the counter's G(σ))."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.interpolate as si

from measurement.errors import MeasurementError
from measurement.presets import vehicle_preset
from measurement.procedures.counter_design import PhaseCounterDesign
from measurement.procedures.counter_fast import QUANTISATION_LOG_SIGMA, read_quantisation_table
from measurement.procedures.qrx_planoconvex import load_table
from measurement.spline import CubicSpline


def _grid(x: np.ndarray) -> np.ndarray:
    span = x[-1] - x[0]
    return np.concatenate([np.linspace(x[0] - 0.2 * span, x[-1] + 0.2 * span, 20001), x, [np.nan]])


def _assert_same(x, y):
    ours, ref = CubicSpline(x, y), si.CubicSpline(x, y)
    np.testing.assert_array_equal(ours.c, ref.c)
    q = _grid(np.asarray(x, dtype=float))
    for nu in range(4):
        a, b = ours(q, nu), ref(q, nu)
        scale = np.nanmax(np.abs(b))
        # bit for bit here (same operations in the same order); 1e-15 of the scale is the documented promise
        assert np.nanmax(np.abs(a - b)) <= 1e-15 * scale, nu
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))


@pytest.mark.parametrize("n", [4, 5, 9, 64, 1701])
def test_equal_to_scipy_on_random_knots(rng, n):
    x = np.sort(rng.uniform(-3.0, 3.0, n))
    _assert_same(x, rng.normal(size=n))


def test_equal_to_scipy_on_uneven_knots(rng):
    x = np.cumsum(10.0 ** rng.uniform(-4, 1, 40))
    _assert_same(x, np.sin(x) + 1e-3 * rng.normal(size=x.size))


def test_equal_to_scipy_on_the_shipped_tables():
    psi, fm, fp = (np.asarray(a, dtype=float) for a in load_table())
    x = np.radians(psi)
    _assert_same(x, fm + fp)
    _assert_same(x[30:-30], ((fp - fm) / (fp + fm))[30:-30])
    G, _ = read_quantisation_table(PhaseCounterDesign.for_params(vehicle_preset("low")))
    _assert_same(np.linspace(*QUANTISATION_LOG_SIGMA), G)


def test_reproduces_a_cubic_exactly_and_scalars():
    x = np.linspace(-1.0, 2.0, 7)
    s = CubicSpline(x, 2 * x**3 - x + 0.5)        # not-a-knot reproduces any cubic
    q = np.linspace(-2.0, 3.0, 101)
    np.testing.assert_allclose(s(q), 2 * q**3 - q + 0.5, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s(q, 1), 6 * q**2 - 1, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(s(q, 2), 12 * q, rtol=1e-12, atol=1e-11)
    np.testing.assert_allclose(s(q, 3), 12.0, rtol=1e-12)
    assert np.ndim(s(0.3)) == 0


@pytest.mark.parametrize("x,y", [([0, 1, 2], [0, 1, 2]), ([0, 1, 1, 2], [0, 1, 2, 3]),
                                 ([0, 1, 2, 3], [0, np.nan, 1, 2]), ([0, 1, 2, 3], [0, 1, 2])])
def test_bad_input(x, y):
    with pytest.raises(MeasurementError):
        CubicSpline(x, y)


def test_bad_derivative_order():
    with pytest.raises(MeasurementError, match="nu"):
        CubicSpline([0, 1, 2, 3], [0, 1, 0, 1])(0.5, 4)
