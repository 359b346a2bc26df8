r"""Indoor figures of the seeds, recomputed: 001 (Kökdoğan, SIMO RSS) Figs. 4.1, 4.3-4.6 and 002 (Amini et al.,
RSS ranging with received-signal shot noise) Figs. 2-6.

Every curve comes from :mod:`measurement.rss` (closed forms, generic FIM, MLE) and :mod:`measurement.noise`; no
seed data is digitised. Each function returns a :class:`tracking.views.figures.catalogue.FigureResult` whose caption
states the
seed figure, the set-up and where our numbers differ from the seed's text, with the numbers computed here (so a
change in the physics changes the caption, never silently the figure alone).

Set-up shared by the 001 figures (001 Chapter 4, :data:`measurement.presets.KOKDOGAN_ROOM`): room 4 × 4 × 3 m,
LED at (0, 0, 3) m facing down, m = 1, P_T = 3 W, PDs of 25 mm² with a 75° FOV, receiver at the known height
0.5 m (H = 2.5 m), σ² = 1.8043e-16 W² for every PD (the midpoint of the thesis's range 1.8012-1.8074e-16, which
it computes per position from its refs. [37, 38]; the ±0.09 % spread of √CRLB is below the line width). The receiver is
moved along the room diagonal x = y ("in a single direction, due to the symmetry"), up to D_max = √2 (2 − R), so
that every PD stays inside the room.

The 002 figures use :data:`measurement.presets.AMINI_TABLE_1` (m = 1, P_t = 1 W unless stated), the receiver
facing up, the LED facing down, ℓ the horizontal and h the vertical distance, d = √(ℓ² + h²). "RSN" is the bound
of 002 eq. (12) with the square root of eq. (13) corrected (seeds README): std ≥ σ0² / (|∂P0/∂d| √(σ0² +
2(qB)²)); "constant noise" is σ_T / |∂P0/∂d| (002 ref. [20], eq. 16 there).
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from measurement import layouts, rss
from measurement.noise import amini_noise_components
from measurement.presets import AMINI_TABLE_1, KOKDOGAN_ROOM
from tracking.views.figures.catalogue import FigureResult, attach_caption, fmt

ROOM = KOKDOGAN_ROOM
L_T = np.asarray(ROOM.led_position, dtype=float)
H = ROOM.led_position[2] - ROOM.receiver_height_m
"""LED height above the receiver plane, 2.5 m (001 Chapter 4)."""
HALF_WIDTH = 0.5 * ROOM.room_size_m[0]
THESIS_SIGMA2_RANGE = (1.8012e-16, 1.8074e-16)
"""σ²_min, σ²_max [W²] over the room as printed in 001 Chapter 4 (our σ² is their midpoint)."""
SIGMA_SPREAD = 0.5 * (THESIS_SIGMA2_RANGE[1] / ROOM.sigma2 - 1.0)
"""Largest relative change of √CRLB (∝ σ) from using the midpoint instead of the thesis's per-position σ_n²."""
CM = 100.0


def _setup_001(where: str = "along the room diagonal x = y", known_height: bool = True) -> str:
    height = (f"at the known height {ROOM.receiver_height_m:g} m (H = {H:g} m)" if known_height else
              f"at height {ROOM.receiver_height_m:g} m, estimated (3-D)")
    return (f"001 Chapter 4 room: LED at (0, 0, 3) m, m = {ROOM.lambertian_order:g}, P_T = {ROOM.tx_power_w:g} W, "
            f"S = {ROOM.pd_area_m2 * 1e6:g} mm², FOV {ROOM.fov_deg:g}°, σ² = {ROOM.sigma2:.5g} W² for every PD "
            f"(thesis: {THESIS_SIGMA2_RANGE[0]:.5g}-{THESIS_SIGMA2_RANGE[1]:.5g} W² per position, i.e. √CRLB "
            f"within ±{100 * SIGMA_SPREAD:.2g} %); receiver {height}, {where}")


def _plain_log_ticks(axis) -> None:
    """Plain numbers (not 4×10⁰) on a log axis; minor labels only when it spans less than 1.5 decades."""
    from matplotlib.ticker import FuncFormatter, NullFormatter

    lo, hi = sorted(axis.get_view_interval())
    label = FuncFormatter(lambda v, _: f"{v:g}")
    axis.set_major_formatter(label)
    axis.set_minor_formatter(label if lo > 0 and hi / lo < 30 else NullFormatter())


def _diagonal(D) -> np.ndarray:
    """Receiver positions (n, 3) at horizontal distance D from the room centre along x = y, at the known height."""
    D = np.atleast_1d(np.asarray(D, dtype=float))
    c = D / math.sqrt(2.0)
    return np.stack([c, c, np.full_like(c, ROOM.receiver_height_m)], axis=1)


def _max_distance(R: float) -> float:
    return rss.room_max_horizontal_distance(HALF_WIDTH, R)


def _room_args():
    return ROOM.lambertian_order, ROOM.tx_power_w, ROOM.pd_area_m2, ROOM.sigma2


def _crlb_from_fim(F: np.ndarray, rcond: float = 1e-12) -> np.ndarray:
    """trace(F⁻¹) per (…, k, k) FIM, NaN where F is singular (fewer PDs in view than unknowns) [m²]."""
    eig = np.linalg.eigvalsh(F)
    ok = (eig[..., -1] > 0) & (eig[..., 0] > rcond * eig[..., -1])
    out = np.full(F.shape[:-2], np.nan)
    if np.any(ok):
        out[ok] = np.trace(np.linalg.inv(F[ok]), axis1=-2, axis2=-1)
    return out


def _rel(a, b) -> np.ndarray:
    return np.abs(np.asarray(a) / np.asarray(b) - 1.0)


def _first_exceeding(D, err, level) -> float:
    """Smallest D at which ``err`` exceeds ``level`` (inf if never)."""
    idx = np.flatnonzero(np.asarray(err) > level)
    return float(D[idx[0]]) if idx.size else math.inf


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
    m, P_T, S, s2 = _room_args()
    beta = math.radians(beta_deg)
    D = np.linspace(0.0, _max_distance(R), n_points)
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
    _plain_log_ticks(ax.yaxis)
    e_near, e_far = _rel(near, exact), _rel(far, exact)
    k15 = int(np.argmin(np.abs(D - 1.5)))
    beyond = D >= 1.5
    caption = (
        f"Reproduces 001 Fig. 4.1({panel}): accuracy of {near_name} and {far_name} against the exact 2-D CRLB. "
        f"Set-up: {_setup_001()}, D from 0 to {D[-1]:.3f} m; uniform circular layout N = {data['N']}, "
        f"R = {data['R']:g} m, β = {beta_deg:g}° (the LED is inside every PD's FOV, eq. 4.1, at "
        f"{int(data['in_fov'].sum())}/{D.size} positions; the closed forms assume it everywhere). "
        f"Computed: {near_name} equals the exact bound at D = 0 (relative difference {e_near[0]:.1e}), stays within "
        f"10 % up to D = {_first_exceeding(D, e_near, 0.10):.2f} m and is {fmt(exact[-1] / near[-1])}× too small at "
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
    m, P_T, S, s2 = _room_args()
    R_max = max(max(r) for r in layouts.FIG_4_2_RADII.values())
    D = np.linspace(0.0, _max_distance(R_max), n_points)
    out = {"D": D, "radii": np.array([layouts.FIG_4_2_RADII[k] for k in "ABC"])}
    for key in "ABC":
        radii = layouts.FIG_4_2_RADII[key]
        offsets, _ = layouts.concentric(radii, 4, 0.0)
        pts = _diagonal(D)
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
    _plain_log_ticks(ax.yaxis)
    a, b, c = data["exact_A"], data["exact_B"], data["exact_C"]
    order_holds = bool(np.all((c < b) & (b < a)))
    e_prop = np.max([_rel(data[f"prop1_{k}"], data[f"exact_{k}"]) for k in "ABC"], axis=0)
    far = D >= 1.0
    k = int(np.argmin(np.abs(D - 0.1)))
    caption = (
        "Reproduces 001 Fig. 4.3 (scenarios of Fig. 4.2): exact known-height CRLB (3.13)-(3.17) of three layouts "
        "of 12 identical vertical PDs on 3 concentric circles of 4, with Proposition 1 (3.79) dashed (log scale). "
        f"Set-up: {_setup_001()}, D from 0 to {D[-1]:.3f} m; radii A = (5, 10, 15) cm, B = (10, 10, 15) cm, "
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
    m, P_T, S, s2 = _room_args()
    R = layouts.FIG_4_2_RADII["C"][0]
    beta_deg = np.linspace(-beta_max_deg, beta_max_deg, n_beta)
    D = np.linspace(0.0, _max_distance(R), n_d)
    pts = _diagonal(D)
    out = np.full((n_beta, n_d), np.nan)
    visible = np.zeros((n_beta, n_d), dtype=int)
    for i, b in enumerate(beta_deg):
        offsets, normals = layouts.concentric(layouts.FIG_4_2_RADII["C"], 4, math.radians(b))
        F = rss.simo_fim(pts, L_T, offsets, normals, m, P_T, S, s2, known_height=True, fov=ROOM.fov_rad)
        out[i] = np.sqrt(_crlb_from_fim(F))
        visible[i] = rss.simo_in_fov(pts, L_T, offsets, normals, ROOM.fov_rad).sum(axis=1)
    lo, hi = rss.fov_tilt_interval(D, R, H, ROOM.fov_rad)
    return {"beta_deg": beta_deg, "D": D, "sqrt_crlb": out, "beta_fov_min_deg": np.degrees(lo),
            "beta_fov_max_deg": np.degrees(hi), "n_visible": visible, "R": R}


def _weak_direction(D: float, beta_deg: float) -> tuple[float, float]:
    """(λ_min(β = 0) / λ_min(β), angle [deg] between the weak eigenvector at β and the radial direction) of the
    scenario C known-height FIM at distance D on the diagonal."""
    m, P_T, S, s2 = _room_args()
    p = _diagonal(D)[0]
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
        f"the FOV indicator of (2.1) (PDs that do not see the LED contribute nothing). Set-up: {_setup_001()}; "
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
    m, P_T, S, s2 = _room_args()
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
        f"tilted by β*_D (4.2) at each position. Set-up: {_setup_001('over a grid of the room')}; average over a "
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
    m, P_T, S, s2 = _room_args()
    beta_star = rss.tilt_for_room(_max_distance(R), R, H, ROOM.fov_rad)
    betas = np.array([beta_star if b is None else math.radians(b) for b in betas_deg])
    D = np.linspace(0.0, 0.98 * _max_distance(R), n_positions)
    pts = _diagonal(D)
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
        f"Set-up: {_setup_001(known_height=False)}, D from 0 to {D[-1]:.2f} m; uniform circle N = {data['N']}, "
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


# ---------------------------------------------------------------------------------------------------------------
# 002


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
    _plain_log_ticks(ax.yaxis)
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
    from scipy.optimize import minimize_scalar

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
    _plain_log_ticks(ax.yaxis)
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
