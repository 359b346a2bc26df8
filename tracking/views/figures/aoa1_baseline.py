"""AoA1's snapshot bound against its baseline Δt (not in the seeds; the argument for the default Δt).

000 does not state the Δt between AoA1's two bearing windows (000 eq. 12-13, Jacobian 24). The two bearings of
TX1 triangulate it over the baseline d_tr = |v_rel| Δt, so with bearings of σ_θ at range r the range error is of
order r² σ_θ / (d_tr sin γ) (γ the angle of the displacement to the line of sight): the bound falls as 1/Δt until
the odometry (σ = √d σ_d over d steps, :class:`measurement.procedures.aoa1.VehicleSensors`) and the heading
sensor take over, and the procedure's validity (FOV, a constant heading over Δt) removes steps. The figure is the
median over the valid steps of √CRLB (000 eq. 15-17 with the sampled σ_w², the estimable components where the
FIM is singular) of x11, y11 and the 2-D √(CRLB_x11 + CRLB_y11), for ``join`` and ``platoon`` in low and high
noise, against Δt.

Measured (``vlp-track figures --only aoa1-baseline``, K = 100; the same numbers as ``vlp-track bounds --scenario
join --method aoa1 --noise low --aoa1-dt S``): in ``join`` (low noise) the 2-D median is 3.5 m at 5 ms, 37 cm at
50 ms, 20 cm at 100 ms, 13 cm at 200 ms and 11 cm at 500 ms (high noise: 13.4 m, 1.3 m, 68 cm, 37 cm, 20 cm);
in ``platoon`` y11 is never estimable (TX1 moves along its own bearing: the singular FIM) and x11 stays at
1-2.4 cm (low noise) for Δt ≤ 200 ms; at 500 ms no step of ``platoon`` keeps a constant heading over Δt.
The recommended :data:`RECOMMENDED_AOA1_DT` = 100 ms (``--aoa1-dt 0.1``) is the shortest Δt of the grid at which
``join``'s 2-D bound meets 000's "≤ 30 cm" (000 Sec. IV-B) in low noise, with x11 at cm level in both scenarios;
the delayed-state filter then holds 20 clones (66 states, :mod:`tracking.models.delayed_state`). Doubling Δt to 200 ms
gains a factor 1.5 for twice the state (126 states) and fewer valid steps; 000's high-noise claim needs ≈ 500 ms.
The CLI default stays one step (:data:`tracking.studies.config.DEFAULT_AOA1_DT`): at 100 ms the default EKF is
not consistent (use ``--filter iekf`` or ``ukf``).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

import scenarios
from tracking.studies.bounds import bound_sweep
from tracking.views.figures.rendering import FigureResult, attach_caption

RECOMMENDED_AOA1_DT = 0.1
"""The baseline [s] this study recommends (module docstring); the CLI default stays one step
(:data:`tracking.studies.config.DEFAULT_AOA1_DT`)."""

BASELINES_S = (0.005, 0.01, 0.025, 0.05, 0.1, 0.2, 0.5)
"""The Δt grid [s] of the study."""

SCENARIOS = ("join", "platoon")
NOISES = ("low", "high")


def baseline_medians(scenario_name: str, noise: str, baselines=BASELINES_S, trials: int = 100, seed: int = 0
                     ) -> dict:
    """Median over the steps of √CRLB of x11, y11 and 2-D [m] for each Δt, and the number of steps bounded.

    Returns
    -------
    dict
        ``x11``, ``y11``, ``r2d`` (len(baselines),) [m] (NaN where no step bounds the quantity) and ``steps``
        (len(baselines),) int: steps where x11 is bounded.
    """
    scn = scenarios.get(scenario_name)
    out = {"x11": [], "y11": [], "r2d": [], "steps": []}
    for dt in baselines:
        sw = bound_sweep(scn, "aoa1", noise, trials=trials, seed=seed, aoa1_dt=dt)
        x, y = sw.sqrt_crlb_x11, sw.sqrt_crlb_y11
        r = np.sqrt(x**2 + y**2)
        for key, v in (("x11", x), ("y11", y), ("r2d", r)):
            out[key].append(float(np.median(v[np.isfinite(v)])) if np.isfinite(v).any() else float("nan"))
        out["steps"].append(int(np.count_nonzero(np.isfinite(x))))
    return {k: np.asarray(v) for k, v in out.items()}


def aoa1_baseline_figure(quick: bool = False, seed: int = 0) -> FigureResult:
    """The figure of the module docstring (K = 100 trials, 20 with ``quick``)."""
    trials = 20 if quick else 100
    ms = 1e3 * np.asarray(BASELINES_S)
    fig = Figure(figsize=(13.0, 4.6), layout="constrained")
    axes = fig.subplots(1, 3)
    data = {"dt_ms": ms}
    styles = {"join": "tab:orange", "platoon": "tab:blue"}
    for sc in SCENARIOS:
        for noise in NOISES:
            med = baseline_medians(sc, noise, trials=trials, seed=seed)
            for ax, key in zip(axes, ("x11", "y11", "r2d")):
                ax.loglog(ms, 100 * med[key], marker="o", color=styles[sc], ls="-" if noise == "low" else "--",
                          label=f"{sc}, {noise} noise")
                data[f"{sc}_{noise}_{key}"] = med[key]
            data[f"{sc}_{noise}_steps"] = med["steps"]
    for ax, title in zip(axes, ("x11", "y11", "2-D (x11, y11)")):
        ax.axhline(30.0, color="grey", lw=0.8, ls=":")
        ax.axhline(10.0, color="grey", lw=0.8, ls="-.")
        ax.axvline(1e3 * RECOMMENDED_AOA1_DT, color="k", lw=0.8)
        ax.set_xlabel("AoA1 baseline dt [ms]")
        ax.set_ylabel(f"median sqrt CRLB {title} [cm]")
        ax.set_title(f"AoA1: {title}")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    j = data["join_low_r2d"]
    i = int(np.argmin(np.abs(np.asarray(BASELINES_S) - RECOMMENDED_AOA1_DT)))
    caption = (f"Not in the seeds. AoA1's snapshot bound (000 eq. 15-17 with the Jacobian of eq. 24 and the model of "
               f"eq. 12-13, sampled sigma_w^2 with K = {trials}) against the baseline dt between its two windows, "
               f"which 000 does not state: median over the bounded steps of sqrt CRLB of x11, y11 and the 2-D "
               f"sqrt(CRLB_x11 + CRLB_y11), join and platoon, low (solid) and high (dashed) noise; dotted 30 cm "
               f"(000 Sec. IV-B: <= 30 cm in join), dash-dotted 10 cm; the vertical line is the recommended "
               f"dt = {1e3 * RECOMMENDED_AOA1_DT:g} ms (--aoa1-dt 0.1; the CLI default is one 5 ms step). "
               f"Join, low noise, 2-D: {100 * j[0]:.0f} cm at "
               f"{ms[0]:g} ms, {100 * j[i]:.0f} cm at the recommended dt. Platoon's y11 is not estimable at any "
               f"dt (its FIM is singular: TX1 moves along its own bearing), so its y11 and 2-D curves are absent.")
    attach_caption(fig, caption)
    return FigureResult("aoa1-baseline", fig, "none (AoA1 baseline study)", caption, data)
