"""Figures not in the seeds: which method at each step (``best``, ``all``), and the error along a platoon chain.

* :func:`method_choice_figure` — 2-D RMSE of TX1 over M scenario-truth runs and the 2-D √PCRLB over time for each
  single method valid in the scenario, ``best`` (one member per step, the smallest snapshot bound) and ``all``
  (every valid member fused) (:mod:`tracking.studies.method_comparison`); below, the member ``best`` used at each
  step.
* :func:`chain_growth_figure` — the composed leader position's RMSE and √PCRLB against the follower index k of a
  platoon chain, with the translation-only bound and √k (:mod:`tracking.studies.chain_growth`).
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from tracking.methods.registry import get_method
from tracking.studies.chain_growth import chain_growth
from tracking.studies.method_comparison import common_window, compare_methods
from tracking.views.figures.rendering import CM, FigureResult, attach_caption, fmt

RUNS = {False: 5, True: 1}
TRIALS = {False: 100, True: 20}
CHAIN = {False: (10, 10, None), True: (4, 2, 2.0)}
"""(N, runs, duration [s] or None: the whole scenario) of the chain figure, full and quick."""

ALIAS_STYLE = {"best": {"color": "black", "label": "best (per step)"},
               "all": {"color": "tab:purple", "label": "all (fused)"}}


def _style(method: str) -> dict:
    if method in ALIAS_STYLE:
        return dict(ALIAS_STYLE[method])
    spec = get_method(method)
    return {"color": spec.style.get("color"), "label": spec.label}


def method_choice_figure(scenario: str, quick: bool = False, seed: int = 0) -> FigureResult:
    """RMSE and √PCRLB over time of every method, ``best`` and ``all`` in ``scenario`` (module docstring)."""
    tracks = compare_methods(scenario, runs=RUNS[bool(quick)], seed=seed, trials=TRIALS[bool(quick)])
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    ax, ax_c = fig.subplots(2, 1, sharex=True, height_ratios=(3, 1))
    for name, tr in tracks.items():
        st = _style(name)
        ax.semilogy(tr.t, CM * tr.rmse, color=st["color"], lw=1.4, label=f"{st['label']} RMSE")
        ax.semilogy(tr.t, CM * tr.sqrt_pcrlb, color=st["color"], lw=1.0, ls="--")
    ax.set_ylabel("2-D RMSE (solid), √PCRLB (dashed) [cm]")
    ax.set_title(f"'{scenario}': each method, best and all ({tracks['best'].runs} runs, EKF, low noise)")
    ax.legend(fontsize="small", ncol=2)
    best = tracks["best"]
    ax_c.step(best.t, best.choice, where="post", color="black", lw=1.0)
    ax_c.set_yticks(range(-1, len(best.members)), ["none", *best.members])
    for t in best.switches:
        ax_c.axvline(t, color="0.7", lw=0.6, zorder=0)
    ax_c.set_xlabel("t [s]")
    ax_c.set_ylabel("best uses")
    common = common_window(tracks)
    steps = best.method_steps
    n = sum(steps.values())
    caption = (
        f"Not in the seeds: the method per step. '{scenario}', scenario truth, M = {best.runs} runs per method "
        f"(seeds SeedSequence({seed}).spawn(M)), K = {TRIALS[bool(quick)]} trials, each method from its first valid "
        "step; best = the valid member with the smallest snapshot tr CRLB(x11, y11) at each step, all = every valid "
        "observation of PDoA, RToF, AoA2 and AoA1 fused. 2-D RMSE on the steps every method tracked: "
        + ", ".join(f"{m} {fmt(CM * v[0])} cm (√PCRLB {fmt(CM * v[1])})" for m, v in common.items())
        + ". best used " + ", ".join(f"{m} {100 * c / n:.0f} %" for m, c in steps.items() if c)
        + f" of its steps, switching {best.switches.size} times.")
    attach_caption(fig, caption)
    data = {"t_" + m: tr.t for m, tr in tracks.items()}
    data.update({"rmse_" + m: tr.rmse for m, tr in tracks.items()})
    data.update({"sqrt_pcrlb_" + m: tr.sqrt_pcrlb for m, tr in tracks.items()})
    data["best_choice"] = best.choice
    return FigureResult(f"methods-{scenario}", fig, "none (tracking figure, not in the seeds)", caption, data)


def chain_growth_figure(quick: bool = False, seed: int = 0) -> FigureResult:
    """Composed RMSE and √PCRLB against the follower index of a platoon chain (module docstring)."""
    n_vehicles, runs, duration = CHAIN[bool(quick)]
    g = chain_growth("rtof", n_vehicles=n_vehicles, runs=runs, seed=seed, trials=TRIALS[bool(quick)],
                     duration=duration)
    fig = Figure(figsize=(6.5, 4.5), layout="constrained")
    ax = fig.add_subplot()
    ax.loglog(g.k, CM * g.rmse_composed, "o-", color="tab:blue", label="composed RMSE")
    ax.loglog(g.k, CM * g.sqrt_pcrlb_composed, "s--", color="tab:red", label="composed √PCRLB")
    ax.loglog(g.k, CM * g.sqrt_pcrlb_translation, "^:", color="tab:green", label="√PCRLB without heading errors")
    ax.loglog(g.k, CM * np.sqrt(g.k) * g.sqrt_pcrlb_composed[0], color="0.5", lw=0.8, label="√k · follower 1")
    ax.set_xlabel("follower k (the leader's TX1 in follower k's frame)")
    ax.set_ylabel("2-D error [cm]")
    ax.set_title(f"platoon-chain, N = {n_vehicles}, RToF, EKF, {runs} matched runs")
    ax.legend(fontsize="small")
    window = "the whole 6 s" if duration is None else f"the first {duration:g} s"
    caption = (
        f"Not in the seeds: the error of the composed leader position along a chain of {n_vehicles} vehicles, each "
        "follower tracking its predecessor with RToF (EKF, low noise, matched truth, K = "
        f"{TRIALS[bool(quick)]}, M = {runs} runs, {window}). The bound grows with k like "
        f"k^{fmt(g.exponent, 2)} (log-log slope), faster than the √k of independent position errors "
        "(translation part alone: "
        f"k^{fmt(g.exponent_translation, 2)}): each link's heading error acts on the distance to the leader.")
    attach_caption(fig, caption)
    data = {"k": g.k, "rmse_composed": g.rmse_composed, "sqrt_pcrlb_composed": g.sqrt_pcrlb_composed,
            "sqrt_pcrlb_translation": g.sqrt_pcrlb_translation, "anees": g.anees}
    return FigureResult("chain-growth", fig, "none (tracking figure, not in the seeds)", caption, data)
