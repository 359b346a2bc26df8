r"""001 (Kökdoğan, SIMO RSS) Figs. 4.1, 4.3-4.6, recomputed.

Every curve comes from :mod:`measurement.rss` (closed forms, generic FIM, MLE); no seed data is digitised. Each
function returns a :class:`tracking.views.figures.rendering.FigureResult` whose caption states the seed figure, the
set-up and where our numbers differ from the seed's text, with the numbers computed here (so a change in the
physics changes the caption, never silently the figure alone).

Set-up shared by the 001 figures (001 Chapter 4, :data:`measurement.presets.KOKDOGAN_ROOM`): room 4 × 4 × 3 m,
LED at (0, 0, 3) m facing down, m = 1, P_T = 3 W, PDs of 25 mm² with a 75° FOV, receiver at the known height
0.5 m (H = 2.5 m), σ² = 1.8043e-16 W² for every PD (the midpoint of the thesis's range 1.8012-1.8074e-16, which
it computes per position from its refs. [37, 38]; the ±0.09 % spread of √CRLB is below the line width). The receiver is
moved along the room diagonal x = y ("in a single direction, due to the symmetry"), up to D_max = √2 (2 − R), so
that every PD stays inside the room.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from measurement import layouts, rss
from tracking.views.figures.rendering import CM, FigureResult, attach_caption, fmt, plain_log_ticks
from tracking.views.figures.simo_room import (
    HALF_WIDTH,
    L_T,
    ROOM,
    SIGMA_SPREAD,
    H,
    crlb_from_fim,
    diagonal_positions,
    first_exceeding,
    max_distance,
    relative_error,
    room_args,
    setup_caption,
)

# ---------------------------------------------------------------------------------------------------------------
# 001 Fig. 4.1


def kokdogan_fig_4_1_data(beta_deg: float, N: int = 8, R: float = 0.15, n_points: int = 131) -> dict:
    """√CRLB [m] of 001 Fig. 4.1: exact 2-D (3.29)-(3.32) and the near-/far-axis closed forms vs distance.

    β ≠ 0: Lemma 1 (3.33) and Lemma 2 (3.43); β = 0: Corollary 1 (3.55) and Corollary 2 (3.64).

    Returns
    -------
    dict
        ``D`` (n,) [m]; ``exact``, ``near``, ``far`` (n,) [m] (√ of the CRLB); ``beta`` [rad]; ``N``, ``R``.
    """
    m, P_T, S, s2 = room_args()
    beta = math.radians(beta_deg)
    D = np.linspace(0.0, max_distance(R), n_points)
    d = D / math.sqrt(2.0)
    exact = np.array([rss.crlb_uniform_circular(x, x, H, N, R, beta, m, P_T, S, s2) for x in d])
    if beta_deg != 0:
        near = np.full_like(D, rss.crlb_circular_near_axis(H, N, R, beta, m, P_T, S, s2))
        far = np.array([rss.crlb_circular_far_from_axis(x, x, H, N, R, beta, m, P_T, S, s2) for x in d])
    else:
        near = np.full_like(D, rss.crlb_vertical_circular_near_axis(H, N, R, m, P_T, S, s2))
        far = np.array([rss.crlb_vertical_circular_far_from_axis(x, H, N, R, m, P_T, S, s2) for x in D])
    lo, hi = rss.fov_tilt_interval(D, R, H, ROOM.fov_rad)
    in_fov = (lo <= beta) & (beta <= hi)
    return {"D": D, "exact": np.sqrt(exact), "near": np.sqrt(near), "far": np.sqrt(far), "beta": beta, "N": N,
            "R": R, "in_fov": in_fov}


def _fig_4_1(panel: str, beta_deg: float, quick: bool) -> FigureResult:
    data = kokdogan_fig_4_1_data(beta_deg, n_points=41 if quick else 131)
    D, exact, near, far = data["D"], data["exact"], data["near"], data["far"]
    near_name, far_name = (("Lemma 1 (3.33)", "Lemma 2 (3.43)") if beta_deg else
                           ("Corollary 1 (3.55)", "Corollary 2 (3.64)"))
    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.add_subplot()
    ax.semilogy(D, CM * exact, "k-", lw=2, label="exact 2-D CRLB (3.29)-(3.32)")
    ax.semilogy(D, CM * near, "--", color="tab:blue", lw=1.5, label=f"{near_name}, D ≪ R")
    ax.semilogy(D, CM * far, ":", color="tab:red", lw=2, label=f"{far_name}, D ≫ R")
    ax.set_xlabel("distance from the room centre D (along x = y) [m]")
    ax.set_ylabel("√CRLB [cm]")
    ax.set_title(f"001 Fig. 4.1({panel}): N = {data['N']}, R = {data['R']:g} m, β = {beta_deg:g}°", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    plain_log_ticks(ax.yaxis)
    e_near, e_far = relative_error(near, exact), relative_error(far, exact)
    k15 = int(np.argmin(np.abs(D - 1.5)))
    beyond = D >= 1.5
    caption = (
        f"Reproduces 001 Fig. 4.1({panel}): accuracy of {near_name} and {far_name} against the exact 2-D CRLB. "
        f"Set-up: {setup_caption()}, D from 0 to {D[-1]:.3f} m; uniform circular layout N = {data['N']}, "
        f"R = {data['R']:g} m, β = {beta_deg:g}° (the LED is inside every PD's FOV, eq. 4.1, at "
        f"{int(data['in_fov'].sum())}/{D.size} positions; the closed forms assume it everywhere). "
        f"Computed: {near_name} equals the exact bound at D = 0 (relative difference {e_near[0]:.1e}), stays within "
        f"10 % up to D = {first_exceeding(D, e_near, 0.10):.2f} m and is {fmt(exact[-1] / near[-1])}× too small at "
        f"D = {D[-1]:.2f} m; {far_name} is within {100 * e_far.max():.2g} % of the exact bound over the whole range "
        f"(within {100 * e_far[beyond].max():.2g} % for D ≥ 1.5 m; {fmt(far[0] / exact[0])}× the exact bound at "
        f"D = 0). Differences from the seed: none in the conclusions (the D ≫ R form holds over most of the room, "
        f"the D ≪ R form only near the axis); the thesis's per-position σ_n² would move the curves by at most "
        f"{100 * SIGMA_SPREAD:.2g} %. "
        f"Exact √CRLB: {CM * exact[0]:.3g} cm at D = 0, {CM * exact[k15]:.3g} cm at D = {D[k15]:.2f} m.")
    attach_caption(fig, caption)
    return FigureResult(f"001-fig4-1{panel}", fig, f"001 Fig. 4.1({panel})", caption, data)


def kokdogan_fig_4_1a(quick: bool = False) -> FigureResult:
    """001 Fig. 4.1(a): exact 2-D CRLB vs Lemma 1 and Lemma 2 (N = 8, R = 0.15 m, β = 20°)."""
    return _fig_4_1("a", 20.0, quick)


def kokdogan_fig_4_1b(quick: bool = False) -> FigureResult:
    """001 Fig. 4.1(b): exact 2-D CRLB vs Corollary 1 and Corollary 2 (N = 8, R = 0.15 m, β = 0)."""
    return _fig_4_1("b", 0.0, quick)


# ---------------------------------------------------------------------------------------------------------------
# 001 Fig. 4.3


def kokdogan_fig_4_3_data(n_points: int = 131) -> dict:
    """√CRLB [m] of scenarios A, B, C of 001 Fig. 4.2 (12 vertical PDs on 3 circles of 4) vs distance.

    Exact: the known-height closed form (3.13)-(3.17); approximate: Proposition 1 (3.79) (D ≫ R).

    Returns
    -------
    dict
        ``D`` (n,) [m], ``exact_A`` … ``exact_C`` and ``prop1_A`` … ``prop1_C`` (n,) [m], ``radii`` (3, 3) [m].
    """
    m, P_T, S, s2 = room_args()
    R_max = max(max(r) for r in layouts.FIG_4_2_RADII.values())
    D = np.linspace(0.0, max_distance(R_max), n_points)
    out = {"D": D, "radii": np.array([layouts.FIG_4_2_RADII[k] for k in "ABC"])}
    for key in "ABC":
        radii = layouts.FIG_4_2_RADII[key]
        offsets, _ = layouts.concentric(radii, 4, 0.0)
        pts = diagonal_positions(D)
        out[f"exact_{key}"] = np.sqrt([rss.crlb_known_height_vertical(p, L_T, offsets, m, P_T, S, s2) for p in pts])
        out[f"prop1_{key}"] = np.sqrt([rss.crlb_vertical_concentric_far_from_axis(p[0], p[1], H, radii, 4, m, P_T, S,
                                                                                  s2) for p in pts])
    return out


def kokdogan_fig_4_3(quick: bool = False) -> FigureResult:
    """001 Fig. 4.3: CRLB vs distance from the room centre for scenarios A, B, C of Fig. 4.2."""
    data = kokdogan_fig_4_3_data(41 if quick else 131)
    D = data["D"]
    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.add_subplot()
    colors = {"A": "tab:blue", "B": "tab:orange", "C": "tab:green"}
    for key in "ABC":
        radii = ", ".join(f"{r * CM:g}" for r in layouts.FIG_4_2_RADII[key])
        ax.plot(D, CM * data[f"exact_{key}"], color=colors[key], lw=2.5, alpha=0.8,
                label=f"scenario {key}: R = {radii} cm, exact (3.13)-(3.17)")
    for key in "ABC":
        ax.plot(D, CM * data[f"prop1_{key}"], color="k", lw=0.8, ls="--",
                label="Proposition 1 (3.79), D ≫ R" if key == "A" else None)
    ax.set_xlabel("distance from the room centre D (along x = y) [m]")
    ax.set_ylabel("√CRLB [cm]")
    ax.set_title("001 Fig. 4.3: 12 vertical PDs on 3 circles of 4 (β = 0)", fontsize=10)
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7)
    plain_log_ticks(ax.yaxis)
    a, b, c = data["exact_A"], data["exact_B"], data["exact_C"]
    order_holds = bool(np.all((c < b) & (b < a)))
    e_prop = np.max([relative_error(data[f"prop1_{k}"], data[f"exact_{k}"]) for k in "ABC"], axis=0)
    far = D >= 1.0
    k = int(np.argmin(np.abs(D - 0.1)))
    caption = (
        "Reproduces 001 Fig. 4.3 (scenarios of Fig. 4.2): exact known-height CRLB (3.13)-(3.17) of three layouts "
        "of 12 identical vertical PDs on 3 concentric circles of 4, with Proposition 1 (3.79) dashed (log scale). "
        f"Set-up: {setup_caption()}, D from 0 to {D[-1]:.3f} m; radii A = (5, 10, 15) cm, B = (10, 10, 15) cm, "
        "C = (15, 15, 15) cm; the circles are staggered by 2π k / 12 (the thesis's drawing is lost; with equal radii "
        "C is one uniform circle of 12). "
        f"Computed: C < B < A at {'every' if order_holds else 'not every'} D (thesis: C optimal for all D); "
        f"A/C = {fmt(np.min(a / c))}…{fmt(np.max(a / c))}, B/C = {fmt(np.min(b / c))}…{fmt(np.max(b / c))} in "
        f"√CRLB; at D = {D[k]:.2f} m: {CM * a[k]:.3g} / {CM * b[k]:.3g} / {CM * c[k]:.3g} cm (A / B / C). "
        f"Proposition 1 (with F = ½ Σ R_k² N_k, corrected from the printed ½ Σ R_k² N_k², see measurement.rss) is "
        f"within {100 * e_prop.max():.2g} % of the exact bound of every scenario over the whole range "
        f"({100 * e_prop[far].max():.2g} % for D ≥ 1 m), so its ordering C < B < A carries over. "
        "Differences from the seed: none found.")
    attach_caption(fig, caption)
    return FigureResult("001-fig4-3", fig, "001 Fig. 4.3", caption, data)


# ---------------------------------------------------------------------------------------------------------------
# 001 Fig. 4.4


def kokdogan_fig_4_4_data(n_beta: int = 161, n_d: int = 131, beta_max_deg: float = 80.0) -> dict:
    """√CRLB [m] over (β, D) for the scenario C layout (12 PDs, R = 0.15 m), FOV indicator of (2.1) included.

    The exact known-height FIM (3.6) with the PDs outside their FOV contributing nothing; NaN where fewer than two
    PDs see the LED (singular FIM).

    Returns
    -------
    dict
        ``beta_deg`` (nb,), ``D`` (nd,) [m], ``sqrt_crlb`` (nb, nd) [m], ``beta_fov_min_deg`` and
        ``beta_fov_max_deg`` (nd,) — the interval (4.1) —, ``n_visible`` (nb, nd).
    """
    m, P_T, S, s2 = room_args()
    R = layouts.FIG_4_2_RADII["C"][0]
    beta_deg = np.linspace(-beta_max_deg, beta_max_deg, n_beta)
    D = np.linspace(0.0, max_distance(R), n_d)
    pts = diagonal_positions(D)
    out = np.full((n_beta, n_d), np.nan)
    visible = np.zeros((n_beta, n_d), dtype=int)
    for i, b in enumerate(beta_deg):
        offsets, normals = layouts.concentric(layouts.FIG_4_2_RADII["C"], 4, math.radians(b))
        F = rss.simo_fim(pts, L_T, offsets, normals, m, P_T, S, s2, known_height=True, fov=ROOM.fov_rad)
        out[i] = np.sqrt(crlb_from_fim(F))
        visible[i] = rss.simo_in_fov(pts, L_T, offsets, normals, ROOM.fov_rad).sum(axis=1)
    lo, hi = rss.fov_tilt_interval(D, R, H, ROOM.fov_rad)
    return {"beta_deg": beta_deg, "D": D, "sqrt_crlb": out, "beta_fov_min_deg": np.degrees(lo),
            "beta_fov_max_deg": np.degrees(hi), "n_visible": visible, "R": R}


def _weak_direction(D: float, beta_deg: float) -> tuple[float, float]:
    """(λ_min(β = 0) / λ_min(β), angle [deg] between the weak eigenvector at β and the radial direction) of the
    scenario C known-height FIM at distance D on the diagonal."""
    m, P_T, S, s2 = room_args()
    p = diagonal_positions(D)[0]
    lam = []
    for b in (0.0, beta_deg):
        offsets, normals = layouts.concentric(layouts.FIG_4_2_RADII["C"], 4, math.radians(b))
        w, V = np.linalg.eigh(rss.simo_fim(p, L_T, offsets, normals, m, P_T, S, s2, known_height=True))
        lam.append((w[0], V[:, 0]))
    radial = np.array([1.0, 1.0]) / math.sqrt(2.0)
    angle = math.degrees(math.acos(min(1.0, abs(float(lam[1][1] @ radial)))))
    return float(lam[0][0] / lam[1][0]), angle


def kokdogan_fig_4_4(quick: bool = False) -> FigureResult:
    """001 Fig. 4.4: CRLB contour vs elevation angle β and distance from the room centre."""
    data = kokdogan_fig_4_4_data(*((41, 41) if quick else (161, 131)))
    B, D, C = data["beta_deg"], data["D"], CM * data["sqrt_crlb"]
    fig = Figure(figsize=(6.8, 4.8), layout="constrained")
    ax = fig.add_subplot()
    levels = np.geomspace(np.nanmin(C), min(np.nanmax(C), 100 * np.nanmin(C)), 25)
    from matplotlib.colors import LogNorm
    cs = ax.contourf(D, B, np.where(np.isfinite(C), C, np.nan), levels=levels, norm=LogNorm(), cmap="viridis",
                     extend="max")
    ax.contour(D, B, C, levels=levels[::3], colors="k", linewidths=0.4, alpha=0.6)
    cb = fig.colorbar(cs, ax=ax)
    cb.set_label("√CRLB [cm]")
    nice = [v * 10.0**e for e in range(-3, 4) for v in (1, 2, 5)]
    ticks = [v for v in nice if levels[0] <= v <= levels[-1]]
    cb.set_ticks(ticks)
    cb.set_ticklabels([f"{v:g}" for v in ticks])
    cb.minorticks_off()
    ax.plot(D, data["beta_fov_max_deg"], "w--", lw=1.5, label="(4.1) upper edge = β*_D (4.2)")
    ax.plot(D, data["beta_fov_min_deg"], "w:", lw=1.5, label="(4.1) lower edge")
    ax.set_ylim(B[0], B[-1])
    ax.set_xlabel("distance from the room centre D (along x = y) [m]")
    ax.set_ylabel("elevation angle β [deg]")
    ax.set_title("001 Fig. 4.4: scenario C layout (N = 12, R = 0.15 m), FOV 75°", fontsize=10)
    ax.legend(fontsize=7, loc="lower left", facecolor="0.4", labelcolor="w", framealpha=0.7)
    # claims of 001 Section 4.3, checked on the grid
    inside = (B[:, None] >= data["beta_fov_min_deg"][None, :]) & (B[:, None] <= data["beta_fov_max_deg"][None, :])
    Cin = np.where(inside, C, np.nan)
    i0 = int(np.argmin(np.abs(B)))
    pos, neg = B > 0, B < 0
    mono, not_mono_D, shortfall = [], [], []      # "decreasing in β > 0 where (4.1) holds", at each D
    for j in range(D.size):
        sel = pos & inside[:, j]
        if np.count_nonzero(sel) >= 2:
            ok = bool(np.all(np.diff(C[sel, j]) < 0))
            mono.append(ok)
            if not ok:
                not_mono_D.append(D[j])
                shortfall.append(data["beta_fov_max_deg"][j] - B[sel][np.argmin(C[sel, j])])
    best = np.nanargmin(Cin, axis=0)
    at_edge = int(np.sum(B[best] >= data["beta_fov_max_deg"] - (B[1] - B[0])))
    gain = C[i0] / np.nanmin(Cin, axis=0)
    # negative β: the ridge where the inward tilt cancels the horizontal sensitivity of the LED-facing PDs
    ridge = np.nanargmax(np.where(neg[:, None], Cin, np.nan), axis=0)
    ridge_ratio = C[ridge, np.arange(D.size)] / C[i0]
    with np.errstate(invalid="ignore"):
        n_in = np.sum(neg[:, None] & inside, axis=1)
        worse = np.where(n_in > 0, np.sum(neg[:, None] & inside & (C > C[i0][None, :]), axis=1) / np.maximum(n_in, 1),
                         0.0)
    worse_betas = B[neg & (worse > 0.5)]
    pairs, small = [], []    # "positive β slightly better than negative": −β / +β where both are inside (4.1)
    for i in np.flatnonzero(pos):
        k = int(np.argmin(np.abs(B + B[i])))
        both = inside[i] & inside[k]
        r = C[k, both] / C[i, both]
        pairs.append(r)
        if B[i] >= 30:
            small.append(r)
    ratio = np.concatenate(pairs) if pairs else np.array([np.nan])
    ratio30 = np.concatenate(small) if small else np.array([np.nan])
    j1 = int(np.argmin(np.abs(D - 1.0)))
    i20, im20 = int(np.argmin(np.abs(B - 20))), int(np.argmin(np.abs(B + 20)))
    drop, tangential = _weak_direction(D[j1], B[ridge[j1]])
    worse_text = (f"every β from {worse_betas.min():g}° to {worse_betas.max():g}° is worse than β = 0 at most distances"
                  if worse_betas.size else "no negative β is worse than β = 0")
    caption = (
        "Reproduces 001 Fig. 4.4: exact known-height √CRLB (3.6) over the elevation angle β and the distance D, with "
        f"the FOV indicator of (2.1) (PDs that do not see the LED contribute nothing). Set-up: {setup_caption()}; "
        f"scenario C layout (12 PDs, R = 0.15 m), β from {B[0]:g}° to {B[-1]:g}° ({B.size} × {D.size} grid; β > 0 "
        "tilts each PD outwards, 001 eq. 3.25); blank where fewer than two PDs see the LED; colours clipped at 100× "
        "the minimum. "
        f"Computed: within (4.1) √CRLB decreases monotonically in β > 0 at {sum(mono)}/{len(mono)} distances (thesis: "
        f"decreasing); the best β inside (4.1) is its upper edge β*_D at {at_edge}/{D.size} distances and gains "
        f"{fmt(np.nanmin(gain))}-{fmt(np.nanmax(gain))}× over β = 0; at D = {D[j1]:.2f} m: {C[i0, j1]:.3g} cm (β = 0), "
        f"{C[i20, j1]:.3g} cm (+20°), {C[im20, j1]:.3g} cm (−20°). "
        "Differences from the seed: (i) the thesis says the CRLB improves as β moves away from 0 in both directions; "
        f"here a ridge at β = {B[ridge].min():g}…{B[ridge].max():g}° (there the FIM is nearly singular in the "
        f"tangential direction: at D = {D[j1]:.2f} m its small eigenvalue is {fmt(drop, 2)}× smaller at "
        f"β = {B[ridge[j1]]:g}° than at β = 0, with eigenvector {tangential:.0f}° from the radial direction) makes "
        f"the bound {fmt(np.nanmin(ridge_ratio))}-"
        f"{fmt(np.nanmax(ridge_ratio))}× the β = 0 value, and {worse_text}; only below about "
        f"{worse_betas.min() if worse_betas.size else 0:g}° does a negative tilt help. (ii) The thesis calls positive "
        f"β 'slightly' better than its negative counterpart; the ratio √CRLB(−β)/√CRLB(+β) is "
        f"{fmt(np.nanmin(ratio))}-{fmt(np.nanmax(ratio))} (median {fmt(np.nanmedian(ratio))}) over the pairs inside "
        f"(4.1), {fmt(np.nanmin(ratio30))}-{fmt(np.nanmax(ratio30))} for |β| ≥ 30°: 'slightly' holds only at large "
        "|β|. "
        + (f"(iii) The decrease in β > 0 fails at D = {min(not_mono_D):.2f}…{max(not_mono_D):.2f} m, where the "
           f"minimum lies {fmt(min(shortfall), 2)}-{fmt(max(shortfall), 2)}° below the edge β*_D. "
           if not_mono_D else "")
        + "Discontinuities follow the edges of (4.1) (white lines), as the thesis says.")
    attach_caption(fig, caption)
    return FigureResult("001-fig4-4", fig, "001 Fig. 4.4", caption, data)


# ---------------------------------------------------------------------------------------------------------------
# 001 Fig. 4.5


FIG_4_5_RADII = (0.01, 0.02, 0.03, 0.04, 0.05)
"""Radii of our Fig. 4.5 [m] (the thesis's list is lost; its text discusses R = 1-5 cm, e.g. "R = 2 cm")."""


def kokdogan_fig_4_5_data(Ns=tuple(range(3, 21)), radii=FIG_4_5_RADII, n_grid: int = 21) -> dict:
    """√CRLB_avg [m] of 001 Fig. 4.5: the exact 2-D CRLB (3.29)-(3.32) averaged over a grid of the room, with
    β = β*_D (4.2) at every point, then square-rooted (001 Section 4.4).

    Grid: ``n_grid`` × ``n_grid`` points over |x|, |y| ≤ 2 − R at the known height.

    Returns
    -------
    dict
        ``N`` (nN,), ``R`` (nR,) [m], ``sqrt_crlb_avg`` (nR, nN) [m], ``n_grid``.
    """
    m, P_T, S, s2 = room_args()
    Ns = np.asarray(Ns, dtype=int)
    out = np.empty((len(radii), Ns.size))
    for a, R in enumerate(radii):
        g = np.linspace(-(HALF_WIDTH - R), HALF_WIDTH - R, n_grid)
        X, Y = np.meshgrid(g, g)
        Dh = np.hypot(X, Y).ravel()
        betas = rss.tilt_for_position(Dh, R, H, ROOM.fov_rad)
        for b, N in enumerate(Ns):
            vals = [rss.crlb_uniform_circular(x, y, H, int(N), R, be, m, P_T, S, s2)
                    for x, y, be in zip(X.ravel(), Y.ravel(), np.atleast_1d(betas))]
            out[a, b] = math.sqrt(float(np.mean(vals)))
    return {"N": Ns, "R": np.asarray(radii, dtype=float), "sqrt_crlb_avg": out, "n_grid": n_grid}


def kokdogan_fig_4_5(quick: bool = False) -> FigureResult:
    """001 Fig. 4.5: room-average √CRLB vs the number of PDs N for several layout radii R."""
    data = (kokdogan_fig_4_5_data(Ns=(3, 4, 6, 8, 12, 16, 20), n_grid=9) if quick else kokdogan_fig_4_5_data())
    Ns, radii, C = data["N"], data["R"], CM * data["sqrt_crlb_avg"]
    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.add_subplot()
    for a, R in enumerate(radii):
        ax.plot(Ns, C[a], "o-", ms=3, lw=1.5, label=f"R = {R * CM:g} cm")
    ref = C[-1, Ns.tolist().index(12)] * np.sqrt(12.0 / Ns) if 12 in Ns else None
    if ref is not None:
        ax.plot(Ns, ref, "k:", lw=1, label=f"∝ 1/√N (through R = {radii[-1] * CM:g} cm, N = 12)")
    ax.axhline(3.5, color="0.4", ls="--", lw=0.8)
    ax.axhline(2.0, color="0.4", ls="-.", lw=0.8)
    ax.text(Ns[-1], 3.5, "3.5 cm", ha="right", va="bottom", fontsize=7, color="0.3")
    ax.text(Ns[-1], 2.0, "2 cm", ha="right", va="bottom", fontsize=7, color="0.3")
    ax.set_xlabel("number of PDs N")
    ax.set_ylabel("√CRLB_avg [cm]")
    ax.set_title("001 Fig. 4.5: room average, β = β*_D (4.2) at each position", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    scaled = C * np.sqrt(Ns)[None, :]
    ge4 = Ns >= 4
    spread = np.max(scaled[:, ge4] / scaled[:, ge4].min(axis=1, keepdims=True)) - 1.0
    need, first = [], []
    for a, R in enumerate(radii):
        below = Ns[C[a] <= 2.0]
        first.append(int(below.min()) if below.size else None)
        need.append(f"R = {R * CM:g} cm: N ≥ {below.min()}" if below.size else f"R = {R * CM:g} cm: none ≤ {Ns[-1]}")
    reached = [n for n in first if n is not None]
    at12 = (f"; at N = 12: {C[0, Ns.tolist().index(12)]:.3g} cm (R = {radii[0] * CM:g} cm) to "
            f"{C[-1, Ns.tolist().index(12)]:.3g} cm (R = {radii[-1] * CM:g} cm)" if 12 in Ns else "")
    verdict = (f"every radius reaches 2 cm by N = {max(reached)}" if len(reached) == len(radii) else
               "not every radius reaches 2 cm in the range")
    caption = (
        "Reproduces 001 Fig. 4.5: √ of the room-average exact 2-D CRLB (3.29)-(3.32) vs N for several radii, each PD "
        f"tilted by β*_D (4.2) at each position. Set-up: {setup_caption('over a grid of the room')}; average over a "
        f"{data['n_grid']} × {data['n_grid']} grid of |x|, |y| ≤ 2 − R (the thesis's grid is not given), "
        f"N = {Ns[0]}…{Ns[-1]}, R = {', '.join(f'{r * CM:g}' for r in radii)} cm (the thesis's radii are not listed). "
        f"Computed: √CRLB_avg · √N is constant to {100 * spread:.2g} % for N ≥ 4 (thesis: ∝ 1/√N), it decreases "
        f"with R, and the largest value is {C.max():.3g} cm (thesis: all configurations below 3.5 cm). "
        f"Smallest N reaching 2 cm: {'; '.join(need)}{at12}. "
        f"Differences from the seed: the thesis says 2 cm needs at least N = 12 and R ≥ 2 cm; here {verdict}, "
        "i.e. our averages are lower than the thesis's (its averaging region, grid and per-position σ_n² are not "
        "given, so the difference is reported, not resolved).")
    attach_caption(fig, caption)
    return FigureResult("001-fig4-5", fig, "001 Fig. 4.5", caption, data)


# ---------------------------------------------------------------------------------------------------------------
# 001 Fig. 4.6


FIG_4_6_BETAS_DEG = (0.0, 10.0, None)
"""β of our Fig. 4.6 [deg]; None is β* (4.3) of the room, 26.68° (the thesis's three values are not given)."""


def kokdogan_fig_4_6_data(rng: np.random.Generator, draws: int = 300, n_positions: int = 8, N: int = 12,
                          R: float = 0.05, betas_deg=FIG_4_6_BETAS_DEG) -> dict:
    """RMSE of the 3-D MLE (4.5) and the 3-D √CRLB (3.4)-(3.10) along the room diagonal, 001 Fig. 4.6.

    The receiver height is unknown (3-D); ``draws`` noisy RSS vectors per position, each solved with
    :func:`measurement.rss.simo_mle` from x0 = (0, 0, 0) as in the thesis (which uses 25 000).

    Returns
    -------
    dict
        ``D`` (nD,) [m], ``beta_deg`` (nb,), ``rmse`` and ``sqrt_crlb`` (nb, nD) [m], ``rmse_lo``, ``rmse_hi``
        (nb, nD) [m] (≈ 95 % interval of the RMSE from the sample spread of ‖e‖²), ``mse`` and ``mse_se`` (nb, nD)
        [m²] — the mean of ‖e‖² and its standard error —, ``success`` (nb, nD) — the fraction of converged
        solves —, ``draws``.
    """
    m, P_T, S, s2 = room_args()
    beta_star = rss.tilt_for_room(max_distance(R), R, H, ROOM.fov_rad)
    betas = np.array([beta_star if b is None else math.radians(b) for b in betas_deg])
    D = np.linspace(0.0, 0.98 * max_distance(R), n_positions)
    pts = diagonal_positions(D)
    shape = (betas.size, D.size)
    rmse, lo, hi, bound, success, mse_all, se_all = (np.empty(shape) for _ in range(7))
    for i, beta in enumerate(betas):
        offsets, normals = layouts.uniform_circular(N, R, beta)
        for j, p in enumerate(pts):
            f = rss.simo_rss(p, L_T, offsets, normals, m, P_T, S, ROOM.fov_rad)
            z = f + math.sqrt(s2) * rng.standard_normal((draws, N))
            res = rss.simo_mle(z, L_T, offsets, normals, m, P_T, S, s2, fov=ROOM.fov_rad)
            sq = np.sum((res.estimate - p) ** 2, axis=1)
            mse = float(np.mean(sq))
            se = float(np.std(sq, ddof=1) / math.sqrt(draws))
            rmse[i, j] = math.sqrt(mse)
            mse_all[i, j], se_all[i, j] = mse, se
            lo[i, j] = math.sqrt(max(mse - 1.96 * se, 0.0))
            hi[i, j] = math.sqrt(mse + 1.96 * se)
            success[i, j] = float(np.mean(res.success))
            bound[i, j] = math.sqrt(rss.simo_crlb(p, L_T, offsets, normals, m, P_T, S, s2, known_height=False,
                                                  fov=ROOM.fov_rad))
    return {"D": D, "beta_deg": np.degrees(betas), "rmse": rmse, "rmse_lo": lo, "rmse_hi": hi, "sqrt_crlb": bound,
            "success": success, "draws": draws, "N": N, "R": R, "mse": mse_all, "mse_se": se_all}


def kokdogan_fig_4_6(quick: bool = False, seed: int = 46) -> FigureResult:
    """001 Fig. 4.6: RMSE of the MLE vs √CRLB (3-D, unknown height) for three β, Monte Carlo."""
    rng = np.random.default_rng(seed)
    data = (kokdogan_fig_4_6_data(rng, draws=40, n_positions=4) if quick else
            kokdogan_fig_4_6_data(rng, draws=300, n_positions=8))
    D = data["D"]
    fig = Figure(figsize=(6.4, 4.4), layout="constrained")
    ax = fig.add_subplot()
    colors = ("tab:blue", "tab:orange", "tab:green")
    for i, b in enumerate(data["beta_deg"]):
        c = colors[i % 3]
        ax.plot(D, CM * data["sqrt_crlb"][i], "-", color=c, lw=1.5, label=f"√CRLB (3-D), β = {b:.4g}°")
        err = CM * np.stack([data["rmse"][i] - data["rmse_lo"][i], data["rmse_hi"][i] - data["rmse"][i]])
        ax.errorbar(D, CM * data["rmse"][i], yerr=err, fmt="o", color=c, ms=4, capsize=2, lw=1,
                    label=f"RMSE of the MLE, β = {b:.4g}°")
    ax.set_yscale("log")
    ax.set_xlabel("distance from the room centre D (along x = y) [m]")
    ax.set_ylabel("3-D position error [cm]")
    ax.set_title(f"001 Fig. 4.6: N = {data['N']}, R = {data['R'] * CM:g} cm, unknown height, "
                 f"{data['draws']} draws / point", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    ratio = data["rmse"] / data["sqrt_crlb"]
    inside = (data["rmse_lo"] <= data["sqrt_crlb"]) & (data["sqrt_crlb"] <= data["rmse_hi"])
    caption = (
        "Reproduces 001 Fig. 4.6: RMSE of the MLE (4.5) (scipy least_squares, Levenberg-Marquardt, from x0 = (0, 0, 0) "
        "as the thesis's lsqnonlin) against the 3-D √CRLB (3.4)-(3.10), height unknown. "
        f"Set-up: {setup_caption(known_height=False)}, D from 0 to {D[-1]:.2f} m; uniform circle N = {data['N']}, "
        f"R = {data['R'] * CM:g} cm, "
        f"β = {', '.join(f'{b:.4g}°' for b in data['beta_deg'])} (the thesis's three β are not given; the last is "
        f"β* of (4.3)); {data['draws']} draws per point (thesis: 25 000); error bars: ≈ 95 % sampling interval "
        "of the RMSE. "
        f"Computed: RMSE / √CRLB = {fmt(ratio.min())}…{fmt(ratio.max())}; the bound lies inside the sampling interval "
        f"at {int(inside.sum())}/{inside.size} points; {100 * data['success'].mean():.1f} % of the solves converged. "
        "Differences from the seed: none in the conclusion (the MLE attains the CRLB); with far fewer draws our "
        "points scatter by a few per cent.")
    attach_caption(fig, caption)
    return FigureResult("001-fig4-6", fig, "001 Fig. 4.6", caption, data)
