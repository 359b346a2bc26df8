"""The plano-convex lens QRX of 000 ref. [9]: ray trace against paraxial optics and Fresnel, the shipped table,
the inverse map and its derivatives, the FOV, and the AoA variance against the delta method by Monte Carlo.

Statistical tests: α = 0.001 each (about 30 assertions: family-wise ≤ 3 % by Bonferroni); seeded.
"""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from measurement.errors import MeasurementError
from measurement.presets import TABLE_I_HIGH, TABLE_I_LOW
from measurement.procedures.aoa import AoA2Procedure
from measurement.procedures.aoa1 import AoA1Procedure
from measurement.procedures.qrx_designs import qrx_optics
from measurement.procedures.qrx_planoconvex import PlanoConvexQRX, load_table
from measurement.procedures.qrx_raytrace import (
    PlanoConvexLens,
    fresnel_transmission,
    nbk7_index,
    trace_centroid_x,
    trace_columns,
    trace_focus,
)
from measurement.procedures.receiver import link_budget

from . import chi2_variance_bounds, static_link

ROOT = Path(__file__).resolve().parents[3]
ALPHA = 1e-3
LENS = PlanoConvexLens()
QRX = PlanoConvexQRX.for_params(TABLE_I_LOW)


def test_nbk7_sellmeier_catalogue_values():
    """SCHOTT catalogue: n_d(587.6 nm) = 1.5168, n_F(486.1) = 1.5224, n_C(656.3) = 1.5143."""
    assert nbk7_index(587.56) == pytest.approx(1.51680, abs=2e-5)
    assert nbk7_index(486.13) == pytest.approx(1.52238, abs=2e-5)
    assert nbk7_index(656.27) == pytest.approx(1.51432, abs=2e-5)
    with pytest.raises(MeasurementError, match="wavelength_nm"):
        nbk7_index(100.0)


def test_fresnel_normal_incidence_and_tir():
    n = LENS.index
    assert fresnel_transmission(1.0, n, 1.0, 1.0) == pytest.approx(1 - ((n - 1) / (n + 1)) ** 2, rel=1e-12)
    assert fresnel_transmission(n, 1.0, 0.5, np.nan) == 0.0


def test_focal_length_lensmaker_and_paraxial_focus():
    """A paraxial ray focuses at f − t_c/n behind the flat surface, f = R/(n − 1) (lensmaker, plano-convex);
    the nominal 90 mm holds at the d line."""
    assert LENS.radius_mm / (nbk7_index(587.6) - 1) == pytest.approx(90.0, rel=1e-12)
    f = LENS.focal_length_at_wavelength_mm
    assert trace_focus(LENS, 0.01) == pytest.approx(f - LENS.center_thickness_mm / LENS.index, rel=1e-6)


@pytest.mark.parametrize("deg", [0.5, 1.0, 2.0])
def test_spot_moves_by_detector_distance_tan_psi(deg):
    """Small ψ: the spot centroid moves by ≈ −d_det tan ψ (stop on the flat surface, d_det ≪ f)."""
    psi = math.radians(deg)
    x = trace_centroid_x(LENS, psi, 600)
    expected = -LENS.detector_distance_mm * math.tan(psi)
    assert x == pytest.approx(expected, rel=0.03)


def test_trace_conserves_power_and_symmetry():
    """Normal incidence: columns equal; collected beam area = stop area × (entry/stop area ratio ≈ 1) × T²."""
    m, p = trace_columns(LENS, [0.0, math.radians(20.0), -math.radians(20.0)], 600)
    assert m[0] == pytest.approx(p[0], rel=1e-6)
    assert m[1] == pytest.approx(p[2], rel=1e-9) and p[1] == pytest.approx(m[2], rel=1e-9)
    n = LENS.index
    T = (1 - ((n - 1) / (n + 1)) ** 2) ** 2
    stop = math.pi * (0.5 * LENS.stop_diameter_mm) ** 2
    # the converging lens gathers the stop's light from a slightly larger entry disc: radius ×1/(1 − t_c/(n f))
    entry = stop / (1 - LENS.center_thickness_mm / (n * LENS.focal_length_at_wavelength_mm)) ** 2
    assert m[0] + p[0] == pytest.approx(entry * T, rel=2e-3)


def test_sensitivity_disc_spot_paraxial():
    """Normal incidence: a uniform disc spot of radius r shifted by s gives ρ ≈ 4s/(π r), s = d tan ψ, so
    dθ/dρ ≈ π r / (4 d) with r = r_stop (1 − d/f_b) (the converging beam)."""
    fb = LENS.focal_length_at_wavelength_mm - LENS.center_thickness_mm / LENS.index
    d = LENS.detector_distance_mm
    r = 0.5 * LENS.stop_diameter_mm * (1 - d / fb)
    assert float(QRX.daoa_dratio(0.0)) == pytest.approx(math.pi * r / (4 * d), rel=0.01)


def test_table_shape_and_fov():
    psi, fm, fp = (np.asarray(a) for a in load_table())
    assert psi[0] == -80.0 and psi[-1] == 80.0 and np.allclose(np.diff(psi), 1.0)
    np.testing.assert_array_equal(fm, fp[::-1])
    rho = (fp - fm) / (fp + fm)
    fov = math.degrees(QRX.fov_incidence)
    inside = np.abs(psi) <= fov
    assert np.all(np.diff(rho[inside]) < 0) and np.all(np.abs(rho[inside]) < 1)
    # just beyond the FOV the spot has left one column (|ρ| = 1: the angle is unobservable)
    assert abs(rho[np.searchsorted(psi, fov + 1.0)]) == pytest.approx(1.0, abs=1e-12)
    assert 45.0 < fov < 60.0
    assert float(QRX.collected_fraction(0.0)) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.slow
def test_table_regenerates_equal():
    """tools/make_qrx_table.py --check: a fresh trace reproduces the shipped table exactly (~1 min)."""
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "make_qrx_table.py"), "--check"], cwd=ROOT,
                         capture_output=True, text=True, timeout=900)
    assert out.returncode == 0, out.stdout + out.stderr


@pytest.mark.parametrize("deg", [-50.0, -33.3, -10.0, 0.0, 0.4, 7.7, 25.0, 44.0, 51.5])
def test_inverse_map_recovers_angle(deg):
    psi = math.radians(deg)
    rho = QRX.ratio(psi)
    assert float(QRX.aoa_from_ratio(rho)) == pytest.approx(0.5 * math.pi - psi, abs=1e-11)
    # the spline through the table nodes reproduces them
    assert float(QRX.ratio(math.radians(round(deg)))) == pytest.approx(
        float(np.interp(round(deg), *_table_ratio())), abs=1e-12)


def _table_ratio():
    psi, fm, fp = (np.asarray(a) for a in load_table())
    return psi, (fp - fm) / (fp + fm)


@pytest.mark.parametrize("deg", [-45.0, -20.0, 0.0, 12.0, 38.0, 50.0])
def test_derivatives_central_differences(deg):
    rho = float(QRX.ratio(math.radians(deg)))
    h = 1e-5
    th = lambda r: float(QRX.aoa_from_ratio(r))  # noqa: E731
    d1 = (th(rho + h) - th(rho - h)) / (2 * h)
    d2 = (th(rho + h) - 2 * th(rho) + th(rho - h)) / h**2
    assert float(QRX.daoa_dratio(rho)) == pytest.approx(d1, rel=1e-6)
    assert float(QRX.curvature(rho)) * d1 == pytest.approx(d2, abs=1e-3 * abs(d1) + 2e-3 * abs(d2))


def test_outside_fov_saturated_or_nan():
    assert np.isnan(QRX.aoa_from_ratio(1.0)) and np.isnan(QRX.aoa_from_ratio(np.nan))
    assert np.isnan(QRX.ratio(math.radians(85.0)))
    assert np.all(QRX.cell_fractions(math.radians(85.0)) == 0.0)


def test_link_outside_lens_fov_invalid_with_reason():
    """A target at 60° incidence (inside Table I's ±80°, beyond the lens QRX's FOV) is invalid, with the reason."""
    y = 3.0
    x = -y * math.tan(math.radians(60.0))                      # incidence +60° at RX1 (source on the −x side)
    link = static_link((x, y), n=1)
    v = AoA2Procedure(qrx="planoconvex").validity(link, TABLE_I_LOW)
    assert not v.valid[0]
    assert "outside the planoconvex QRX's angular response" in v.reason[0]
    # the aperture QRX observes it
    assert "angular response" not in AoA2Procedure(qrx="aperture").validity(link, TABLE_I_LOW).reason[0]


def test_qrx_choice_and_bad_name():
    assert isinstance(qrx_optics("planoconvex", TABLE_I_LOW), PlanoConvexQRX)
    assert AoA2Procedure().qrx == "planoconvex" and AoA1Procedure().qrx == "planoconvex"   # 000 Sec. IV: [9]
    with pytest.raises(MeasurementError, match="qrx must be one of"):
        AoA2Procedure(qrx="lens")
    with pytest.raises(MeasurementError, match="qrx must be one of"):
        AoA1Procedure(qrx="lens")


def delta_method_variance(link, params, op):
    """Independent linearisation: finite-difference gradient of g_QRX in the four cell amplitudes."""
    b = link_budget(link, params, op)
    out = np.empty((2, 2))
    for i in range(2):
        for j in range(2):
            A = b.cell_amplitude[0, i, :, j]
            grad = np.empty(4)
            for c in range(4):
                e = np.zeros(4)
                e[c] = 1e-6 * A.sum()
                grad[c] = (op.g_qrx(A + e) - op.g_qrx(A - e)) / (2 * e[c])
            out[i, j] = np.sum(grad**2 * b.cell_iq_var[0, i])
    return out.ravel()


# (TX1 position, ψ): near, far (low SNR), oblique, wide (incidence 31° at RX1, 43° at RX2)
GEOMETRIES = {"5m": ((0.0, 5.0), 0.0), "15m": ((0.0, 15.0), 0.0), "oblique": ((-3.0, 4.0), 0.3),
              "wide": ((-3.0, 5.0), 0.0)}


@pytest.mark.parametrize("params", (TABLE_I_LOW, TABLE_I_HIGH), ids=lambda p: p.condition)
@pytest.mark.parametrize("geom", GEOMETRIES.values(), ids=GEOMETRIES.keys())
def test_monte_carlo_variance_matches_delta_method(rng, params, geom):
    """var θ̂ of K = 20 000 draws lies in the χ² interval of the analytic (dθ/dρ)² var ρ, at several angles and
    SNRs, and the mean error is within 4σ/√K."""
    link = static_link(*geom, n=1)
    proc = AoA2Procedure(qrx="planoconvex")
    validity = proc.validity(link, params)
    assert validity.valid[0], validity.reason[0]
    var = proc.variance(link, params)[0]
    np.testing.assert_allclose(var, delta_method_variance(link, params, QRX), rtol=1e-5)
    K = 20_000
    err = (proc.sample(link, params, rng, K) - proc.truth(link)[:, None])[0]
    for m in range(4):
        lo, hi = chi2_variance_bounds(var[m], K, ALPHA)
        assert lo < np.var(err[:, m], ddof=1) < hi
        assert abs(err[:, m].mean()) < 4 * math.sqrt(var[m] / K)


def test_lens_qrx_more_precise_than_aperture():
    """Same link, same SNR: σ_θ ratio aperture / lens = ratio of the slopes dθ/dρ (11.3 / 1.27 at 0°)."""
    link = static_link((0.0, 8.0), n=1)
    v_lens = AoA2Procedure(qrx="planoconvex").variance(link, TABLE_I_LOW)[0]
    v_ap = AoA2Procedure(qrx="aperture").variance(link, TABLE_I_LOW)[0]
    ratio = np.sqrt(v_ap / v_lens)
    assert np.all((ratio > 7.0) & (ratio < 10.0))
