r"""002 (Amini et al., RSS ranging with received-signal shot noise) Figs. 2-6, recomputed.

Every curve comes from :mod:`measurement.rss` and :mod:`measurement.noise`; no seed data is digitised. Each
function returns a :class:`tracking.views.figures.rendering.FigureResult` whose caption states the seed figure, the
set-up and where our numbers differ from the seed's text, with the numbers computed here.

The 002 figures use :data:`measurement.presets.AMINI_TABLE_1` (m = 1, P_t = 1 W unless stated), the receiver
facing up, the LED facing down, ℓ the horizontal and h the vertical distance, d = √(ℓ² + h²). "RSN" is the bound
of 002 eq. (12) with the square root of eq. (13) corrected (seeds README): std ≥ σ0² / (|∂P0/∂d| √(σ0² +
2(qB)²)); "constant noise" is σ_T / |∂P0/∂d| (002 ref. [20], eq. 16 there).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure
from scipy.optimize import minimize_scalar

from measurement import rss
from measurement.noise import amini_noise_components
from measurement.presets import AMINI_TABLE_1
from tracking.views.figures.rendering import CM, FigureResult, attach_caption, fmt, plain_log_ticks


def _setup_002(m: str = "= 1", P_t: str = "= 1 W") -> str:
    p = AMINI_TABLE_1
    return (f"002 Table 1 (B = {p.bandwidth_hz / 1e6:g} MHz, S = {p.area_m2 * 1e4:g} cm², R_p = "
            f"{p.responsivity_a_per_w:g} A/W, P_diff = 0), m {m}, P_t {P_t}")


def amini_fig_2_data(h: float = 2.0, half_width: float = 1.5, n: int = 201, m: float = 50.0, P_t: float = 1.0,
                     heights=(1.0, 2.0, 3.0)) -> dict:
    """σ0² of 002 eq. (5) over a room plane (RSN included), 002 Fig. 2 (m = 50, P_t = 1 W).

    Returns
    -------
    dict
        ``x`` (n,) [m]; ``sigma0_sq`` (n, n) [A²] at vertical distance ``h`` (rows y, columns x); ``sigma_t_sq``
        [A²]; ``ell`` (nl,) [m] and ``rsn_share`` (len(heights), nl) — σ_SS² / σ_T² along ℓ for each height.
    """
    p = AMINI_TABLE_1.with_(lambertian_order=m, tx_power_w=P_t)
    x = np.linspace(-half_width, half_width, n)
    X, Y = np.meshgrid(x, x)
    d = np.sqrt(X**2 + Y**2 + h * h)
    comps = amini_noise_components(rss.range_received_current(d, h, p), p)
    ell = np.linspace(0.0, 2.5, 251)
    share = []
    for hh in heights:
        P0 = rss.range_received_current(np.hypot(ell, hh), hh, p)
        c = amini_noise_components(P0, p)
        share.append(c["signal"] / c["constant"])
    return {"x": x, "sigma0_sq": comps["total"], "sigma_t_sq": float(comps["constant"]), "h": h, "ell": ell,
            "heights": np.asarray(heights, dtype=float), "rsn_share": np.array(share), "m": m, "P_t": P_t}


def amini_fig_2(quick: bool = False) -> FigureResult:
    """002 Fig. 2: influence of RSN on the noise variance over a room (m = 50, P_t = 1 W)."""
    data = amini_fig_2_data(n=61 if quick else 201)
    x, s0, sT = data["x"], data["sigma0_sq"], data["sigma_t_sq"]
    fig = Figure(figsize=(10.5, 4.6), layout="constrained")
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    X, Y = np.meshgrid(x, x)
    scale = 1e-13
    Z = s0 / scale
    ax.plot_surface(X, Y, Z, cmap="viridis", rstride=1, cstride=1, linewidth=0, antialiased=True)
    z0 = sT / scale - 0.35 * (Z.max() - sT / scale)
    ax.contourf(X, Y, Z, zdir="z", offset=z0, levels=15, cmap="viridis")
    ax.set_zlim(z0, Z.max())
    ticks = [-1.0, 0.0, 1.0] if x[-1] >= 1.0 else [x[0], 0.0, x[-1]]
    ax.set_xticks(ticks)
    ax.set_yticks(ticks)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("σ0² [1e-13 A²]")
    ax.set_title(f"σ0² = σ_T² + σ_SS² at h = {data['h']:g} m (m = {data['m']:g}, P_t = {data['P_t']:g} W)",
                 fontsize=9)
    ax2 = fig.add_subplot(1, 2, 2)
    for hh, share in zip(data["heights"], data["rsn_share"]):
        ax2.semilogy(data["ell"], 100 * share, lw=1.5, label=f"h = {hh:g} m")
    ax2.set_xlabel("horizontal distance from the LED ℓ [m]")
    ax2.set_ylabel("σ_SS² / σ_T² [%]")
    ax2.set_ylim(1e-6, 10)
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=8)
    ax2.set_title("RSN share of the noise variance (m = 50)", fontsize=9)
    rel = s0.max() / sT - 1.0
    share0 = data["rsn_share"][:, 0]
    ell = data["ell"]
    k05 = int(np.argmin(np.abs(ell - 0.5)))
    caption = (
        "Reproduces 002 Fig. 2: the influence of the received-signal shot noise (RSN) on the Gaussian noise variance "
        f"σ0² = σ_T² + 2qB(P0 + P_diff) (002 eq. 5) over a room plane. Set-up: {_setup_002('= 50', '= 1 W')}, "
        "receiver facing "
        f"up, LED facing down; left: a {2 * x[-1]:g} × {2 * x[-1]:g} m plane at vertical distance h = {data['h']:g} m "
        "(the seed's room and height are not given) with the contour projected beneath; right: σ_SS² / σ_T² along "
        "ℓ for three heights. "
        f"Computed: σ_T² = {sT:.3g} A² (002 text: 1.36e-13); directly below the LED σ0² exceeds σ_T² by "
        f"{100 * share0[0]:.2g} % (h = 1 m), {100 * share0[1]:.2g} % (h = 2 m), {100 * share0[2]:.2g} % (h = 3 m); "
        f"at ℓ = {ell[k05]:.1f} m it is {100 * data['rsn_share'][1, k05]:.2g} % (h = 2 m); the surface peak is "
        f"{100 * rel:.2g} % above σ_T². "
        "Differences from the seed: the shape agrees (the RSN is visible only just below the LED), but its size "
        "under Table 1 is a few per cent at most, whereas 002 calls it 'not negligible' with 'a noticeable effect'.")
    attach_caption(fig, caption)
    return FigureResult("002-fig2", fig, "002 Fig. 2", caption, data)


def amini_fig_3_data(n_ell: int = 101, n_h: int = 201, params=None) -> dict:
    """√CRLB [m] of the distance on the grid ℓ ∈ [1, 2] m × h ∈ [1, 3] m, with RSN and with constant noise.

    Returns
    -------
    dict
        ``ell`` (nl,), ``h`` (nh,) [m]; ``rsn``, ``rsn_variance_only``, ``constant`` (nh, nl) [m] from
        :func:`measurement.rss.range_crlb_std` at d = √(ℓ² + h²).
    """
    ell = np.linspace(1.0, 2.0, n_ell)
    h = np.linspace(1.0, 3.0, n_h)
    E, Hh = np.meshgrid(ell, h)
    d = np.hypot(E, Hh)
    return {"ell": ell, "h": h,
            "rsn": rss.range_crlb_std(d, Hh, params, rsn=True),
            "rsn_variance_only": rss.range_crlb_std(d, Hh, params, rsn=True, variance_derivative=False),
            "constant": rss.range_crlb_std(d, Hh, params, rsn=False)}


def amini_fig_3(quick: bool = False) -> FigureResult:
    """002 Fig. 3: √CRLB with RSN (eq. 12, 13 corrected) vs the constant-noise formula (m = 1, P_t = 1 W)."""
    data = amini_fig_3_data(*((21, 41) if quick else (101, 201)))
    ell, h, a, c = data["ell"], data["h"], data["rsn"], data["constant"]
    fig = Figure(figsize=(10.5, 4.4), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    for hh, color in zip((1.0, 2.0, 3.0), ("tab:blue", "tab:orange", "tab:green")):
        i = int(np.argmin(np.abs(h - hh)))
        ax.plot(ell, CM * a[i], "-", color=color, lw=2, label=f"RSN, eq. (12), h = {h[i]:g} m")
    for hh in (1.0, 2.0, 3.0):
        i = int(np.argmin(np.abs(h - hh)))
        ax.plot(ell, CM * c[i], "o", color="k", ms=2.5, mfc="none", markevery=max(1, ell.size // 20),
                label="constant noise [20]" if hh == 1.0 else None)
    ax.set_xlabel("horizontal distance ℓ [m]")
    ax.set_ylabel("√CRLB of the distance [cm]")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    plain_log_ticks(ax.yaxis)
    ax.set_title("√CRLB with RSN (lines) and without (circles)", fontsize=9)
    ax2 = fig.add_subplot(1, 2, 2)
    ppm = 1e6 * (a / c - 1.0)
    cs = ax2.contourf(ell, h, ppm, levels=20, cmap="magma")
    cb = fig.colorbar(cs, ax=ax2)
    cb.set_label("√CRLB_RSN / √CRLB_const − 1 [ppm]")
    ax2.set_xlabel("horizontal distance ℓ [m]")
    ax2.set_ylabel("vertical distance h [m]")
    ax2.set_title("relative increase of the bound due to RSN", fontsize=9)
    ratio = a / c
    vo = np.max(np.abs(a / data["rsn_variance_only"] - 1.0))
    caption = (
        "Reproduces 002 Fig. 3: √CRLB of RSS ranging with RSN (002 eq. 12; the square root of eq. 13 corrected as in "
        "the seeds README: std ≥ σ0² / (|∂P0/∂d| √(σ0² + 2(qB)²))) against the constant-noise formula σ_T / |∂P0/∂d| "
        f"(eq. 16 of 002 ref. [20]). Set-up: {_setup_002('= 1', '= 1 W')}, ℓ ∈ [1, 2] m, h ∈ [1, 3] m "
        f"({ell.size} × {h.size} grid). "
        f"Computed: √CRLB from {CM * a.min():.3g} to {CM * a.max():.3g} cm; RSN / constant = {ratio.min():.7f}…"
        f"{ratio.max():.7f} (mean {ratio.mean():.7f}, largest at ℓ = 1 m, h = 1 m); the ½(∂σ0²/∂d / σ0²)² Fisher "
        f"term changes the RSN bound by {vo:.1e} relative. "
        f"Differences from the seed: 002 describes a 'considerable difference' between the two; under its own Table 1 "
        f"the RSN bound is at most {100 * (ratio.max() - 1):.3f} % higher (the curves coincide at this scale; the "
        "right "
        "panel shows the difference in ppm).")
    attach_caption(fig, caption)
    return FigureResult("002-fig3", fig, "002 Fig. 3", caption, data)


AMINI_POWERS_W = (1.0, 10.0, 100.0, 1e3, 1e4)
"""Transmit powers of our 002 Figs. 4-5 [W] (the seed's values are not given in its text)."""

POWER_SWEEP_W = np.geomspace(0.1, 1e6, 71)
"""P_t sweep [W] of the right panels of our 002 Figs. 4-5 (10 points per decade)."""


def _grid_mean_std(P_t: float, n_ell: int, n_h: int, rsn: bool) -> float:
    data = amini_fig_3_data(n_ell, n_h, AMINI_TABLE_1.with_(tx_power_w=P_t))
    return float(np.mean(data["rsn" if rsn else "constant"]))


def amini_fig_4_data(powers=AMINI_POWERS_W, sweep=None, n_ell: int = 51, n_h: int = 101) -> dict:
    """√CRLB [m] vs transmit power, 002 Fig. 4 (m = 1, ℓ ∈ [1, 2] m, h ∈ [1, 3] m).

    Returns
    -------
    dict
        ``ell`` (nl,) [m]; ``powers`` (np,) [W]; ``at_h2`` (np, nl) [m] — the RSN bound at h = 2 m —;
        ``P_t`` (ns,) [W]; ``mean_rsn``, ``mean_constant`` (ns,) [m] — grid means —; ``slope`` (ns,) — the local
        exponent d ln(mean √CRLB) / d ln P_t.
    """
    ell = np.linspace(1.0, 2.0, n_ell)
    at_h2 = np.array([rss.range_crlb_std(np.hypot(ell, 2.0), 2.0, AMINI_TABLE_1.with_(tx_power_w=P)) for P in powers])
    sweep = np.asarray(POWER_SWEEP_W if sweep is None else sweep, dtype=float)
    mean_rsn = np.array([_grid_mean_std(P, n_ell, n_h, True) for P in sweep])
    mean_const = np.array([_grid_mean_std(P, n_ell, n_h, False) for P in sweep])
    slope = np.gradient(np.log(mean_rsn), np.log(sweep))
    return {"ell": ell, "powers": np.asarray(powers, dtype=float), "at_h2": at_h2, "P_t": sweep,
            "mean_rsn": mean_rsn, "mean_constant": mean_const, "slope": slope}


def amini_fig_4(quick: bool = False) -> FigureResult:
    """002 Fig. 4: √CRLB (RSN) for several transmitted optical powers."""
    data = (amini_fig_4_data(sweep=np.geomspace(0.1, 1e6, 29), n_ell=11, n_h=21) if quick else amini_fig_4_data())
    fig = Figure(figsize=(10.5, 4.4), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    for P, row in zip(data["powers"], data["at_h2"]):
        ax.plot(data["ell"], CM * row, lw=1.5, label=f"P_t = {P:g} W")
    ax.set_yscale("log")
    ax.set_xlabel("horizontal distance ℓ [m]")
    ax.set_ylabel("√CRLB of the distance [cm]")
    ax.set_title("RSN bound (12) at h = 2 m", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    top = CM * float(np.max(data["at_h2"]))
    ax.set_ylim(top=50 * top)                          # room for the legend above the curves
    ax.legend(fontsize=7, loc="upper left", ncol=3)
    ax2 = fig.add_subplot(1, 2, 2)
    P = data["P_t"]
    ax2.loglog(P, CM * data["mean_rsn"], "k-", lw=2, label="RSN, eq. (12): mean over ℓ ∈ [1,2], h ∈ [1,3] m")
    ax2.loglog(P, CM * data["mean_constant"], "--", color="tab:red", lw=1.2, label="constant noise [20]")
    ref = CM * data["mean_rsn"][0] * P[0] / P
    ax2.loglog(P, ref, ":", color="tab:blue", lw=1, label="∝ 1/P_t")
    ax2.loglog(P, CM * data["mean_rsn"][-1] * np.sqrt(P[-1] / P), ":", color="tab:green", lw=1, label="∝ 1/√P_t")
    ax2.set_xlabel("transmitted optical power P_t [W]")
    ax2.set_ylabel("mean √CRLB [cm]")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=7, loc="lower left")
    ax2.set_title("scaling with P_t", fontsize=9)
    slope = data["slope"]
    k1 = int(np.argmin(np.abs(P - 1.0)))
    k_half = P[np.flatnonzero(slope > -0.75)[0]] if np.any(slope > -0.75) else math.inf
    excess = data["mean_rsn"] / data["mean_constant"] - 1.0
    practical = P <= 10.0 * (1 + 1e-9)
    caption = (
        "Reproduces 002 Fig. 4: the RSN √CRLB (eq. 12) for several transmitted optical powers. "
        f"Set-up: {_setup_002('= 1', 'varied')}; left: ℓ ∈ [1, 2] m at h = 2 m "
        f"for P_t = {', '.join(f'{p:g}' for p in data['powers'])} W (the seed's powers are not given); right: the "
        "mean over ℓ ∈ [1, 2] m, h ∈ [1, 3] m against P_t with the constant-noise bound. "
        f"Computed: local exponent d ln √CRLB / d ln P_t = {slope[k1]:.4f} at 1 W, {slope[-1]:.3f} at {P[-1]:g} W; "
        f"it crosses −0.75 at P_t ≈ {fmt(k_half, 2)} W. The seed's statement (∝ 1/P_t at low received power, "
        f"∝ 1/√P_t at high) holds, but under Table 1 the 1/√P_t regime needs P_t of order {fmt(k_half, 1)} W: at "
        f"P_t ≤ 10 W the exponent is {slope[practical].max():.4f} or steeper and the RSN bound exceeds the "
        f"constant-noise bound by at most {100 * excess[practical].max():.2g} %. "
        "Differences from the seed: its text suggests the RSN regime matters at ordinary powers; under its own Table 1 "
        "it does not.")
    attach_caption(fig, caption)
    return FigureResult("002-fig4", fig, "002 Fig. 4", caption, data)


def amini_fig_5_data(powers=AMINI_POWERS_W, sweep=None, n_ell: int = 101, n_h: int = 201) -> dict:
    """Ratio of the ℓ-mean √CRLB with RSN to the ℓ-mean without, vs h, for several P_t (002 Fig. 5, m = 1).

    Returns
    -------
    dict
        ``h`` (nh,) [m]; ``powers`` (np,) [W]; ``ratio`` (np, nh) = mean_ℓ √CRLB_RSN / mean_ℓ √CRLB_const;
        ``P_t`` (ns,) [W] and ``ratio_mean`` (ns,) — the same ratio of the means over the whole (ℓ, h) grid.
    """
    out_ratio = []
    for P in powers:
        d = amini_fig_3_data(n_ell, n_h, AMINI_TABLE_1.with_(tx_power_w=P))
        out_ratio.append(d["rsn"].mean(axis=1) / d["constant"].mean(axis=1))
    sweep = np.asarray(POWER_SWEEP_W if sweep is None else sweep, dtype=float)
    ratio_mean = []
    for P in sweep:
        d = amini_fig_3_data(max(11, n_ell // 4), max(21, n_h // 4), AMINI_TABLE_1.with_(tx_power_w=P))
        ratio_mean.append(d["rsn"].mean() / d["constant"].mean())
    return {"h": np.linspace(1.0, 3.0, n_h), "powers": np.asarray(powers, dtype=float), "ratio": np.array(out_ratio),
            "P_t": sweep, "ratio_mean": np.array(ratio_mean)}


def amini_fig_5(quick: bool = False) -> FigureResult:
    """002 Fig. 5: proportion of the RSN ("accurate") to the constant-noise ("inaccurate") √CRLB vs P_t."""
    data = (amini_fig_5_data(sweep=np.geomspace(0.1, 1e6, 29), n_ell=21, n_h=41) if quick else amini_fig_5_data())
    fig = Figure(figsize=(10.5, 4.4), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    for P, row in zip(data["powers"], data["ratio"]):
        ax.semilogy(data["h"], row - 1.0, lw=1.5, label=f"P_t = {P:g} W")
    ax.set_xlabel("vertical distance h [m]")
    ax.set_ylabel("ratio − 1 (means over ℓ ∈ [1, 2] m) [-]")
    ax.set_title("√CRLB_RSN / √CRLB_const − 1", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    ax2 = fig.add_subplot(1, 2, 2)
    P = data["P_t"]
    ax2.loglog(P, data["ratio_mean"] - 1.0, "k-", lw=2, label="mean over ℓ ∈ [1,2], h ∈ [1,3] m")
    ax2.loglog(P, (data["ratio_mean"][0] - 1.0) * P / P[0], ":", color="tab:blue", lw=1, label="∝ P_t")
    ax2.loglog(P, (data["ratio_mean"][-1] - 1.0) * np.sqrt(P / P[-1]), ":", color="tab:green", lw=1,
               label="∝ √P_t")
    ax2.set_xlabel("transmitted optical power P_t [W]")
    ax2.set_ylabel("ratio − 1 [-]")
    ax2.grid(True, which="both", alpha=0.3)
    ax2.legend(fontsize=7)
    ax2.set_title("growth of the ratio with P_t", fontsize=9)
    rm = data["ratio_mean"]
    def at(p):
        return float(np.interp(math.log(p), np.log(P), rm))
    caption = (
        "Reproduces 002 Fig. 5: the proportion of the 'accurate' (RSN, eq. 12) to the 'inaccurate' (constant-noise) "
        "√CRLB, each averaged over the horizontal distance ℓ ∈ [1, 2] m, for several P_t; plotted as ratio − 1 on a "
        f"log scale because the ratio is within {fmt(at(1) - 1, 1)} of 1 at 1 W. Set-up: "
        f"{_setup_002('= 1', '= ' + ', '.join(f'{p:g}' for p in data['powers']) + ' W')}, h ∈ [1, 3] m. "
        f"Computed (grid mean): ratio = {at(1):.6f} at 1 W, {at(10):.5f} at 10 W, {at(100):.4f} at 100 W, "
        f"{at(1e3):.3f} at 1 kW, {at(1e4):.3f} at 10 kW. As the seed says, the ratio grows with P_t and its growth "
        "slows (ratio − 1 ∝ P_t while σ_SS² ≪ σ_T², ∝ √P_t once RSN dominates). "
        f"Differences from the seed: the size — under Table 1 the ratio is at most {at(10):.5f} up to 10 W (the "
        "seed's 'considerable' effect needs hundreds of watts).")
    attach_caption(fig, caption)
    return FigureResult("002-fig5", fig, "002 Fig. 5", caption, data)


FIG_6_GEOMETRIES = ((1.0, 1.0), (2.0, 1.0), (1.0, 2.0), (2.0, 2.0), (1.0, 3.0), (2.0, 3.0))
"""(ℓ, h) pairs [m] of our 002 Fig. 6 (the seed's values are not given)."""


def m_opt_formula(ell, h) -> np.ndarray:
    """m_opt ≈ −(2 + 1/ln cos φ) + √(1 + (1/ln cos φ)²), cos φ = h/d (002 text after Fig. 6, its ref. [23]).

    It maximises (m+1)(m+3) cos^m φ, i.e. minimises the constant-noise bound σ_T / |∂P0/∂d| over m.
    """
    L = np.log(np.asarray(h) / np.hypot(ell, h))
    return -(2.0 + 1.0 / L) + np.sqrt(1.0 + 1.0 / L**2)


def amini_fig_6_data(m=None, geometries=FIG_6_GEOMETRIES, P_t: float = 1.0) -> dict:
    """√CRLB (RSN) [m] vs the Lambertian order m for several (ℓ, h), 002 Fig. 6.

    Returns
    -------
    dict
        ``m`` (nm,); ``geometries`` (ng, 2) [m]; ``rsn`` (ng, nm) [m]; ``m_min`` (ng,) — the grid minimiser —;
        ``m_opt`` (ng,) — the formula, clipped at m ≥ 1 —; ``m_min`` is refined between grid points with
        ``scipy.optimize.minimize_scalar``; ``second_difference_min`` (ng,) — the smallest second
        difference of √CRLB along m (≥ 0 means convex on the grid).
    """
    m = np.linspace(1.0, 80.0, 791) if m is None else np.asarray(m, dtype=float)
    geos = np.asarray(geometries, dtype=float)
    rows = np.array([[rss.range_crlb_std(math.hypot(e, hh), hh, AMINI_TABLE_1.with_(lambertian_order=mm,
                                                                                   tx_power_w=P_t))
                      for mm in m] for e, hh in geos])
    m_min = []
    for (e, hh), row in zip(geos, rows):
        k = int(np.argmin(row))
        lo, hi = m[max(k - 1, 0)], m[min(k + 1, m.size - 1)]
        if k == 0:
            m_min.append(float(m[0]))
            continue
        res = minimize_scalar(lambda mm, e=e, hh=hh: rss.range_crlb_std(
            math.hypot(e, hh), hh, AMINI_TABLE_1.with_(lambertian_order=mm, tx_power_w=P_t)),
            bounds=(lo, hi), method="bounded", options={"xatol": 1e-7})
        m_min.append(float(res.x))
    m_min = np.array(m_min)
    m_opt = np.maximum(m_opt_formula(geos[:, 0], geos[:, 1]), m[0])
    d2 = np.min(np.diff(rows, n=2, axis=1), axis=1)
    return {"m": m, "geometries": geos, "rsn": rows, "m_min": m_min, "m_opt": m_opt, "second_difference_min": d2}


def amini_fig_6(quick: bool = False) -> FigureResult:
    """002 Fig. 6: √CRLB against the Lambertian order for several horizontal and vertical distances."""
    data = amini_fig_6_data(m=np.linspace(1.0, 80.0, 80 if quick else 791))
    m = data["m"]
    fig = Figure(figsize=(6.8, 4.6), layout="constrained")
    ax = fig.add_subplot()
    for (e, hh), row, mmin in zip(data["geometries"], data["rsn"], data["m_min"]):
        line, = ax.semilogy(m, CM * row, lw=1.5, label=f"ℓ = {e:g} m, h = {hh:g} m")
        ax.plot([mmin], [CM * row.min()], "o", color=line.get_color(), ms=5)
    for mo in data["m_opt"]:
        ax.axvline(mo, color="0.5", lw=0.5, ls=":")
    low = CM * data["rsn"].min()
    ax.set_ylim(0.5 * low, 1e3 * low)
    plain_log_ticks(ax.yaxis)
    ax.set_xlabel("Lambertian order m")
    ax.set_ylabel("√CRLB of the distance [cm]")
    ax.set_title("002 Fig. 6: RSN bound (12), P_t = 1 W; dots: minimum, dotted: m_opt formula", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    step = m[1] - m[0]
    dm = np.abs(data["m_min"] - data["m_opt"])
    pairs = "; ".join(f"ℓ = {e:g}, h = {hh:g}: {mm:.4f} vs {mo:.4f}" for (e, hh), mm, mo in
                      zip(data["geometries"], data["m_min"], data["m_opt"]))
    convex = int(np.sum(data["second_difference_min"] >= 0))
    caption = (
        "Reproduces 002 Fig. 6: the RSN √CRLB (eq. 12) against the Lambertian order m ∈ [1, 80] for several "
        f"horizontal and vertical distances. Set-up: {_setup_002('∈ [1, 80]', '= 1 W')}, "
        f"m on a grid of step {step:.2g}. "
        f"Computed minimiser vs the m_opt formula of 002 (its ref. [23], derived for constant noise; clipped at "
        f"m = 1): {pairs}; largest difference {dm.max():.2g}. √CRLB is convex in m on the grid for "
        f"{convex}/{len(dm)} geometries (seed: convex, minimum at m_opt); where m_opt < 1 the bound increases from "
        "m = 1; the y-axis is cut at 1000× the smallest value (at m = 80 the bound grows as cos^-m φ). Differences "
        f"from the seed: none — RSN moves the optimum by at most {dm.max():.2g} under Table 1, so the constant-noise "
        "formula for m_opt stays accurate.")
    attach_caption(fig, caption)
    return FigureResult("002-fig6", fig, "002 Fig. 6", caption, data)
