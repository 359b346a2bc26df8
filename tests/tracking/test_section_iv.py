"""000 Section IV reproduced: per-step bounds from sampled variances against the paper's conclusions.

Claims that our physics reproduces are asserted; claims it does not reproduce are asserted *as we find them*
with the reason (docs/SECTION_IV.md gives the numbers). "cm-level" is read as a 2-D √CRLB below 10 cm.
"""

import numpy as np
import pytest

import scenarios
from tracking.studies.bounds import bound_sweep

K = 100  # 000 Section IV samples σ_w² from repeated runs; K = 100 is the project's default
QRX = "planoconvex"  # 000 Section IV uses the QRXs of its ref. [9]: the lens QRX (measurement.procedures.qrx_designs)


@pytest.fixture(scope="module")
def sweeps():
    out = {}
    for name, methods in (("platoon", ("pdoa", "rtof", "aoa2", "aoa1")), ("join", ("rtof", "aoa2", "aoa1")),
                          ("lane-change", ("rtof", "aoa2"))):
        sc = scenarios.get(name)
        for method in methods:
            for noise in ("low", "high"):
                out[name, method, noise] = bound_sweep(sc, method, noise, trials=K, seed=1, qrx=QRX)
    return out


def bound_2d(s):
    return np.hypot(s.sqrt_crlb_x11, s.sqrt_crlb_y11)


def test_pdoa_is_never_cm_level_in_platoon(sweeps):
    """000 IV-A: 'the PDoA method cannot provide cm-level accuracy under any realistic condition' (≤ 1 MHz)."""
    low, high = sweeps["platoon", "pdoa", "low"], sweeps["platoon", "pdoa", "high"]
    assert low.valid.all() and high.valid.all()
    assert np.nanmin(bound_2d(low)) > 0.05
    assert np.nanmin(bound_2d(high)) > 0.30
    assert np.nanmedian(bound_2d(low)) > 1.0


def test_rtof_cm_level_up_to_about_12_m_in_platoon(sweeps):
    """000 IV-A: RToF gives 2-D cm-level accuracy in low noise up to ≈ 12 m, not beyond."""
    s = sweeps["platoon", "rtof", "low"]
    gap, b = s.P[:, 1], bound_2d(s)
    assert np.all(b[gap <= 10.0] < 0.10)
    crossing = gap[np.argmax(b >= 0.10)]
    assert 10.0 < crossing < 14.0
    assert np.all(b[gap >= 15.0] > 0.10)


def test_rtof_longitudinal_beats_lateral(sweeps):
    """000 IV-A: 'RToF shows cm-level longitudinal accuracy, but cannot sustain this for the lateral axis'."""
    for noise in ("low", "high"):
        s = sweeps["platoon", "rtof", noise]
        assert np.all(s.sqrt_crlb_y11 < s.sqrt_crlb_x11)
    assert np.nanmax(sweeps["platoon", "rtof", "low"].sqrt_crlb_y11) < 0.05


def test_aoa2_lateral_beats_longitudinal_and_degrades_with_distance(sweeps):
    """Triangulation over the L = 1.6 m baseline: σ_y grows like y²/L, σ_x like y (000 Figs. 4)."""
    s = sweeps["platoon", "aoa2", "low"]
    assert np.all(s.sqrt_crlb_x11 < s.sqrt_crlb_y11)
    gap = s.P[:, 1]
    near, far = gap < 6, gap > 17
    ratio_y = np.median(s.sqrt_crlb_y11[far]) / np.median(s.sqrt_crlb_y11[near])
    ratio_gap = np.median(gap[far]) / np.median(gap[near])
    assert ratio_y > ratio_gap**2  # at least quadratic (SNR falls too)


def test_aoa2_cm_level_up_to_about_12_m_in_platoon(sweeps):
    """000 IV-A: AoA2 cm-level in low noise up to ≈ 12 m. With the lens QRX of 000 ref. [9] (the default) the 2-D
    bound first reaches 10 cm at a 14.1 m gap (the aperture QRX: 8.0 m; docs/SECTION_IV.md)."""
    s = sweeps["platoon", "aoa2", "low"]
    gap, b = s.P[:, 1], bound_2d(s)
    crossing = gap[np.argmax(b >= 0.10)]
    assert 10.0 < crossing < 16.0


def test_lane_change_aoa2_better_than_rtof(sweeps):
    """000 IV-C: AoA2 generally better than RToF in the lane change (lens QRX of [9]: at every step)."""
    for noise in ("low", "high"):
        r, a = sweeps["lane-change", "rtof", noise], sweeps["lane-change", "aoa2", noise]
        both = r.valid & a.valid
        assert np.mean(bound_2d(a)[both] < bound_2d(r)[both]) > 0.9, noise


def test_high_noise_is_worse_for_every_method(sweeps):
    for (name, method, noise), s in sweeps.items():
        if noise != "low" or method == "aoa1":
            continue
        hi = sweeps[name, method, "high"]
        both = s.valid & hi.valid
        assert np.all(bound_2d(hi)[both] > bound_2d(s)[both]), (name, method)


def test_join_rtof_and_aoa2_within_30_cm_in_low_noise(sweeps):
    """000 IV-B: '≤ 30 cm 2D position estimation accuracy under low noise conditions' (RToF, AoA2)."""
    for method in ("rtof", "aoa2"):
        s = sweeps["join", method, "low"]
        b = bound_2d(s)[s.valid]
        assert s.valid.mean() > 0.5
        assert np.median(b) < 0.30, method


def test_aoa1_platoon_has_no_parallax(sweeps):
    """Found here, not in 000: with L = D and the target centred, TX1 is straight ahead of RX1 and moves along its
    bearing, so two bearings 5 ms apart carry no range information: the AoA1 FIM is singular at every step where the
    procedure is valid (its null vector is the common radial shift of TX1 at t and t + Δt)."""
    s = sweeps["platoon", "aoa1", "low"]
    assert not s.valid.any()
    singular = s.reason == "singular Fisher information"
    assert np.sum(singular) > 0.5 * s.t.size


def test_aoa1_platoon_bounds_x11_where_the_fim_is_singular(sweeps):
    """000 IV-A: AoA1 'cm-level laterally but not longitudinally'. The singular direction is pure y (radial shift of
    TX1), so x11 is estimable: its pseudo-inverse bound (Stoica & Marzetta 2001) is finite at most singular steps and
    cm-level at the closest gaps, while y11 is never bounded. Every finite value is at a singular step."""
    for noise in ("low", "high"):
        s = sweeps["platoon", "aoa1", noise]
        singular = s.reason == "singular Fisher information"
        x, y = s.sqrt_crlb_x11, s.sqrt_crlb_y11
        assert np.all(np.isnan(y))
        assert np.all(singular[np.isfinite(x)])
        assert np.mean(np.isfinite(x[singular])) > 0.5, noise
        np.testing.assert_array_equal(np.isfinite(x), s.estimable[:, 0])
        near = np.isfinite(x) & (s.P[:, 1] < 7.0)
        assert near.any() and np.median(x[near]) < 0.10, noise
    lo, hi = sweeps["platoon", "aoa1", "low"].sqrt_crlb_x11, sweeps["platoon", "aoa1", "high"].sqrt_crlb_x11
    both = np.isfinite(lo) & np.isfinite(hi)
    assert np.all(hi[both] > lo[both])


def test_lane_change_rtof_and_aoa2_bounds_exist_through_the_manoeuvre(sweeps):
    for method in ("rtof", "aoa2"):
        s = sweeps["lane-change", method, "low"]
        assert s.valid.mean() > 0.9, method
