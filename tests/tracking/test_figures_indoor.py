"""Indoor figures (001 Figs. 4.1-4.6, 002 Figs. 2-6): the numbers drawn equal the underlying physics, computed
independently here where possible (the generic FIM for the closed forms, 002's formulas written out for the
ranging bounds), and every figure renders to a non-trivial PNG with a caption naming its seed figure."""

from __future__ import annotations

import io
import math

import numpy as np
import pytest
from matplotlib.image import imread
from scipy.optimize import minimize_scalar

from measurement import layouts, rss
from measurement.presets import AMINI_TABLE_1, KOKDOGAN_ROOM
from tracking.views.figures import rss_ranging as fa
from tracking.views.figures import simo_rss as fi
from tracking.views.figures.rendering import png_bytes

ROOM = KOKDOGAN_ROOM
L_T = np.array(ROOM.led_position)
ARGS = (ROOM.lambertian_order, ROOM.tx_power_w, ROOM.pd_area_m2)


def _diag(D):
    c = D / math.sqrt(2.0)
    return np.array([c, c, ROOM.receiver_height_m])


def _amini_std(d, h, p, rsn: bool) -> np.ndarray:
    """002 eq. (4), (5), (12)-(14) written out here (not via measurement.rss)."""
    B, q, m = p.bandwidth_hz, p.q, p.lambertian_order
    P0 = p.responsivity_a_per_w * p.tx_power_w * (m + 1) * p.area_m2 / (2 * math.pi) * h ** (m + 1) / d ** (m + 3)
    dP0 = (m + 3) * P0 / d
    eta_s = p.eta_f_per_m2 * p.area_m2
    th = (8 * math.pi * p.k_b * p.temperature_k / p.open_loop_gain * eta_s * p.i_2 * B**2
          + 16 * math.pi**2 * p.k_b * p.temperature_k * p.gamma_fet / p.g_m * eta_s**2 * p.i_3 * B**3)
    sT2 = th + 2 * q * p.responsivity_a_per_w * p.p_bs_w_per_m2_nm * p.area_m2 * p.filter_bandwidth_nm * B \
        + 2 * q * p.i_dc_a * B
    if not rsn:
        return np.sqrt(sT2) / dP0
    s02 = sT2 + 2 * q * B * P0
    return s02 / (dP0 * np.sqrt(s02 + 2 * (q * B) ** 2))


# ---------------------------------------------------------------------------------------------------------------
# 002


def test_fig3_curves_equal_range_crlb_std_and_002_formulas():
    data = fa.amini_fig_3_data(21, 41)
    E, H = np.meshgrid(data["ell"], data["h"])
    d = np.hypot(E, H)
    assert data["rsn"].shape == data["constant"].shape == (41, 21)
    np.testing.assert_array_equal(data["rsn"], rss.range_crlb_std(d, H, rsn=True))
    np.testing.assert_array_equal(data["constant"], rss.range_crlb_std(d, H, rsn=False))
    # element by element through the scalar API, at a few grid points
    for i, j in [(0, 0), (20, 10), (40, 20)]:
        assert data["rsn"][i, j] == rss.range_crlb_std(float(d[i, j]), float(H[i, j]))
    # and independently from 002's equations
    np.testing.assert_allclose(data["rsn"], _amini_std(d, H, AMINI_TABLE_1, True), rtol=1e-12)
    np.testing.assert_allclose(data["constant"], _amini_std(d, H, AMINI_TABLE_1, False), rtol=1e-12)
    assert np.all(data["rsn"] > data["constant"])       # RSN only adds noise


def test_fig3_caption_reports_the_computed_ratio():
    res = fa.amini_fig_3(quick=True)
    ratio = res.data["rsn"] / res.data["constant"]
    assert f"{ratio.max():.7f}" in res.caption and "002 Fig. 3" in res.caption
    assert "considerable" in res.caption                    # the seed's claim is named where it differs


def test_fig2_variance_below_the_led_and_rsn_share():
    data = fa.amini_fig_2_data(h=2.0, half_width=1.0, n=21)
    p = AMINI_TABLE_1.with_(lambertian_order=50.0)
    centre = data["sigma0_sq"][10, 10]
    P0 = p.responsivity_a_per_w * p.tx_power_w * 51 * p.area_m2 / (2 * math.pi) / 2.0**2   # d = h: h^51 / h^53
    assert centre == pytest.approx(data["sigma_t_sq"] + 2 * p.q * p.bandwidth_hz * P0, rel=1e-12)
    assert data["sigma_t_sq"] == pytest.approx(1.36e-13, rel=0.01)                          # 002 text
    assert np.unravel_index(np.argmax(data["sigma0_sq"]), data["sigma0_sq"].shape) == (10, 10)
    assert np.all(np.diff(data["rsn_share"], axis=1) <= 0)  # the RSN share falls with ℓ at every height


def test_fig4_slope_tends_from_minus_one_to_minus_half():
    data = fa.amini_fig_4_data(sweep=np.geomspace(1e-2, 1e8, 41), n_ell=5, n_h=5)
    assert data["slope"][0] == pytest.approx(-1.0, abs=1e-3)      # σ_SS² ≪ σ_T²: ∝ 1/P_t
    assert data["slope"][-1] == pytest.approx(-0.5, abs=0.02)     # RSN dominates: ∝ 1/√P_t
    assert np.all(np.diff(data["mean_rsn"]) < 0)
    mean_const = [np.mean(_amini_std(np.hypot(*np.meshgrid(np.linspace(1, 2, 5), np.linspace(1, 3, 5))),
                                     np.meshgrid(np.linspace(1, 2, 5), np.linspace(1, 3, 5))[1],
                                     AMINI_TABLE_1.with_(tx_power_w=P), False)) for P in data["P_t"][:3]]
    np.testing.assert_allclose(data["mean_constant"][:3], mean_const, rtol=1e-12)


def test_fig5_ratio_grows_with_power():
    data = fa.amini_fig_5_data(powers=(1.0, 100.0, 1e4), sweep=np.geomspace(1, 1e4, 5), n_ell=11, n_h=21)
    r = data["ratio"]
    assert np.all(r > 1) and np.all(np.diff(r, axis=0) > 0)
    # ratio − 1 ∝ P_t while RSN is small: 100× the power, 100× the excess (to 5 %)
    assert (r[1] - 1) / (r[0] - 1) == pytest.approx(100.0, rel=0.05)
    assert np.all(np.diff(data["ratio_mean"]) > 0)


def test_fig6_minimiser_matches_the_mopt_formula_for_constant_noise():
    geos = ((1.0, 1.0), (1.0, 2.0), (2.0, 3.0))
    data = fa.amini_fig_6_data(m=np.linspace(1, 80, 159), geometries=geos)
    for (ell, h), m_opt, m_min in zip(geos, data["m_opt"], data["m_min"]):
        d = math.hypot(ell, h)
        res = minimize_scalar(lambda m, d=d, h=h: _amini_std(d, h, AMINI_TABLE_1.with_(lambertian_order=m), False),
                              bounds=(1, 80), method="bounded", options={"xatol": 1e-9})
        assert res.x == pytest.approx(m_opt, abs=1e-4)      # the formula is the constant-noise optimum
        assert m_min == pytest.approx(m_opt, abs=0.02)      # RSN hardly moves it under Table 1
    assert np.all(data["second_difference_min"] >= 0)


# ---------------------------------------------------------------------------------------------------------------
# 001


@pytest.mark.parametrize("beta_deg", [20.0, 0.0])
def test_fig4_1_exact_curve_equals_the_generic_fim(beta_deg):
    data = fi.kokdogan_fig_4_1_data(beta_deg, n_points=9)
    offsets, normals = layouts.uniform_circular(8, 0.15, math.radians(beta_deg))
    for D, exact in zip(data["D"], data["exact"]):
        generic = rss.simo_crlb(_diag(D), L_T, offsets, normals, *ARGS, ROOM.sigma2, known_height=True)
        assert exact == pytest.approx(math.sqrt(generic), rel=1e-9)
    # near-axis form exact at D = 0 and poor far away; far form good far away (001 Fig. 4.1 conclusions)
    assert data["near"][0] == pytest.approx(data["exact"][0], rel=1e-9)
    assert data["exact"][-1] / data["near"][-1] > 2.0
    assert data["far"][-1] == pytest.approx(data["exact"][-1], rel=0.02)


def test_fig4_3_order_and_generic_fim():
    data = fi.kokdogan_fig_4_3_data(7)
    assert np.all(data["exact_C"] < data["exact_B"]) and np.all(data["exact_B"] < data["exact_A"])
    offsets, normals = layouts.concentric(layouts.FIG_4_2_RADII["B"], 4, 0.0)
    for D, v in zip(data["D"], data["exact_B"]):
        generic = rss.simo_crlb(_diag(D), L_T, offsets, normals, *ARGS, ROOM.sigma2, known_height=True)
        assert v == pytest.approx(math.sqrt(generic), rel=1e-9)


def test_fig4_4_grid_equals_simo_crlb_and_blanks_where_unobservable():
    data = fi.kokdogan_fig_4_4_data(n_beta=9, n_d=5)
    C = data["sqrt_crlb"]
    for i, b in enumerate(data["beta_deg"]):
        offsets, normals = layouts.concentric(layouts.FIG_4_2_RADII["C"], 4, math.radians(b))
        for j, D in enumerate(data["D"]):
            if data["n_visible"][i, j] < 2:
                assert np.isnan(C[i, j])
                continue
            expect = rss.simo_crlb(_diag(D), L_T, offsets, normals, *ARGS, ROOM.sigma2, known_height=True)
            assert C[i, j] == pytest.approx(math.sqrt(expect), rel=1e-9)
    # inside (4.1) every PD sees the LED
    inside = ((data["beta_deg"][:, None] >= data["beta_fov_min_deg"][None, :] + 1e-9)
              & (data["beta_deg"][:, None] <= data["beta_fov_max_deg"][None, :] - 1e-9))
    assert np.all(data["n_visible"][inside] == 12)


def test_fig4_5_scales_as_one_over_sqrt_n_and_matches_a_direct_average():
    data = fi.kokdogan_fig_4_5_data(Ns=(4, 8, 16), radii=(0.02,), n_grid=5)
    c = data["sqrt_crlb_avg"][0]
    np.testing.assert_allclose(c * np.sqrt([4, 8, 16]), c[0] * 2.0, rtol=0.01)
    R, N = 0.02, 8
    g = np.linspace(-(2 - R), 2 - R, 5)
    vals = []
    for x in g:
        for y in g:
            beta = rss.tilt_for_position(math.hypot(x, y), R, fi.H)
            offsets, normals = layouts.uniform_circular(N, R, beta)
            vals.append(rss.simo_crlb(np.array([x, y, 0.5]), L_T, offsets, normals, *ARGS, ROOM.sigma2,
                                      known_height=True))
    assert c[1] == pytest.approx(math.sqrt(np.mean(vals)), rel=1e-6)


def test_fig4_6_mle_attains_the_3d_bound_within_sampling_error():
    rng = np.random.default_rng(20261214)
    data = fi.kokdogan_fig_4_6_data(rng, draws=60, n_positions=3)
    crlb = data["sqrt_crlb"] ** 2
    # pooled over independent points: Σ(MSE − CRLB) / √Σ se² is ≈ N(0, 1) for an efficient estimator
    z = float(np.sum(data["mse"] - crlb) / math.sqrt(np.sum(data["mse_se"] ** 2)))
    assert abs(z) < 4.0, z
    assert np.all(data["success"] == 1.0)
    assert np.all((data["rmse_lo"] <= data["rmse"]) & (data["rmse"] <= data["rmse_hi"]))
    offsets, normals = layouts.uniform_circular(12, 0.05, 0.0)
    expect = rss.simo_crlb(_diag(data["D"][1]), L_T, offsets, normals, *ARGS, ROOM.sigma2, known_height=False)
    assert data["sqrt_crlb"][0, 1] == pytest.approx(math.sqrt(expect), rel=1e-12)


# ---------------------------------------------------------------------------------------------------------------
# every figure: caption, labels, PNG


FIGURE_FUNCTIONS = {
    "001-fig4-1a": (fi.kokdogan_fig_4_1a, "001 Fig. 4.1(a)"),
    "001-fig4-1b": (fi.kokdogan_fig_4_1b, "001 Fig. 4.1(b)"),
    "001-fig4-3": (fi.kokdogan_fig_4_3, "001 Fig. 4.3"),
    "001-fig4-4": (fi.kokdogan_fig_4_4, "001 Fig. 4.4"),
    "001-fig4-5": (fi.kokdogan_fig_4_5, "001 Fig. 4.5"),
    "001-fig4-6": (fi.kokdogan_fig_4_6, "001 Fig. 4.6"),
    "002-fig2": (fa.amini_fig_2, "002 Fig. 2"),
    "002-fig3": (fa.amini_fig_3, "002 Fig. 3"),
    "002-fig4": (fa.amini_fig_4, "002 Fig. 4"),
    "002-fig5": (fa.amini_fig_5, "002 Fig. 5"),
    "002-fig6": (fa.amini_fig_6, "002 Fig. 6"),
}


@pytest.mark.parametrize("name", list(FIGURE_FUNCTIONS))
def test_every_indoor_figure_has_caption_units_and_renders(name):
    func, seed_fig = FIGURE_FUNCTIONS[name]
    res = func(quick=True)
    assert res.name == name and res.seed_figure == seed_fig
    assert f"Reproduces {seed_fig}" in res.caption
    assert "Set-up:" in res.caption and "Differences from the seed" in res.caption and "Computed" in res.caption
    axes = [ax for ax in res.figure.axes if ax.get_label() != "<colorbar>"]
    assert axes
    for ax in axes:
        if hasattr(ax, "get_zlabel") or not ax.get_xlabel():   # 3-D axes label x, y, z; colorbars have one
            continue
        assert "[" in ax.get_xlabel() or ax.get_xlabel().startswith(("number", "Lambertian")), ax.get_xlabel()
        assert "[" in ax.get_ylabel(), ax.get_ylabel()
        assert ax.get_legend() is not None or name == "001-fig4-4" or "relative increase" in ax.get_title()
    png = png_bytes(res.figure)
    img = imread(io.BytesIO(png))
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 30_000
    assert img.shape[0] > 400 and img.shape[1] > 600 and float(np.std(img[..., :3])) > 0.05
