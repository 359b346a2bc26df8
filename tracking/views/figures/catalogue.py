"""Every reproduced seed figure and the tracking figures, written to one directory (``vlp-track figures``).

:func:`make_all` builds each figure of :data:`FIGURES` from the project's own computations (no digitised seed
data), writes it as ``NAME.png`` atomically, and writes ``captions.md`` (one section per figure: the file, the
seed figure it reproduces, its set-up, and where our numbers differ from the seed's) and ``index.json`` beside
them.

============================  =========================================================================
name                          reproduces
============================  =========================================================================
``000-fig4-platoon``          000 Fig. 4 (platoon): trajectory + √CRLB of x11, y11, low and high noise
``000-fig5-join``             000 Fig. 5 (join)
``000-fig6-lane-change``      000 Fig. 6 (lane change)
``001-fig4-1a``, ``-1b``      001 Fig. 4.1 (a) Lemma 1 / 2, (b) Corollary 1 / 2 vs the exact 2-D CRLB
``001-fig4-3``                001 Fig. 4.3: scenarios A / B / C of Fig. 4.2
``001-fig4-4``                001 Fig. 4.4: CRLB contour vs β and distance
``001-fig4-5``                001 Fig. 4.5: room-average CRLB vs N for several radii
``001-fig4-6``                001 Fig. 4.6: RMSE of the MLE vs the 3-D CRLB for three β (Monte Carlo)
``002-fig2`` … ``002-fig6``   002 Figs. 2-6: RSN in the noise variance; ranging √CRLB with / without RSN,
                              vs P_t, their ratio, vs the Lambertian order
``aoa1-baseline``             not in the seeds: AoA1's snapshot √CRLB (000 eq. 12-13, 15-17, 24) against its
                              baseline Δt, join and platoon (the argument for the default Δt)
``tracking-SCENARIO-METHOD``  not in the seeds: RMSE vs √PCRLB vs √CRLB and NEES with χ² bounds over M
                              matched Monte Carlo runs (EKF, low noise)
``methods-SCENARIO``          not in the seeds: 2-D RMSE and √PCRLB over time of each method, best and all,
                              and the member best uses at each step (join, lane-change)
``chain-growth``              not in the seeds: composed error and bound against the follower index of a
                              platoon chain
``trackers-lane-change``      not in the seeds: every registered tracker on the same lane-change runs (AoA2,
                              scenario truth): error, ±σ and ±√PCRLB over time, the IMM's mode probabilities
============================  =========================================================================

``quick=True`` uses fewer trials, grid points, Monte Carlo draws and runs (the figures keep their layout); the
captions state the sizes used.

The builders import their figure module when called (every figure module imports matplotlib, which this
module does not need for :func:`figure_names` / :func:`check_names`); the shared pieces (:class:`FigureResult`,
captions, PNG rendering) live in :mod:`tracking.views.figures.rendering`, below every figure module.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from tracking.errors import TrackingError
from tracking.io import atomic_write_bytes, atomic_write_json, check_writable_dir
from tracking.views.figures import rss_ranging, simo_rss
from tracking.views.figures.aoa1_baseline import aoa1_baseline_figure
from tracking.views.figures.method_choice import chain_growth_figure, method_choice_figure
from tracking.views.figures.rendering import FigureUnavailableError, png_bytes
from tracking.views.figures.trackers import tracker_comparison_figure
from tracking.views.figures.tracking import method_tracking_figure
from tracking.views.figures.vehicle import scenario_bounds_figure

# ---------------------------------------------------------------------------------------------------------------
# registry

def _vehicle(name):
    def build(quick: bool):
        return [scenario_bounds_figure(name, trials=20 if quick else 100)]
    return build


def _kokdogan(func_name):
    def build(quick: bool):
        return [getattr(simo_rss, func_name)(quick=quick)]
    return build


def _amini(func_name):
    def build(quick: bool):
        return [getattr(rss_ranging, func_name)(quick=quick)]
    return build


def _tracking(scenario, method):
    def build(quick: bool):
        return [method_tracking_figure(scenario, method, quick=quick)]
    return build


FIGURES: dict[str, Callable] = {
    "000-fig4-platoon": _vehicle("platoon"),
    "000-fig5-join": _vehicle("join"),
    "000-fig6-lane-change": _vehicle("lane-change"),
    "001-fig4-1a": _kokdogan("kokdogan_fig_4_1a"),
    "001-fig4-1b": _kokdogan("kokdogan_fig_4_1b"),
    "001-fig4-3": _kokdogan("kokdogan_fig_4_3"),
    "001-fig4-4": _kokdogan("kokdogan_fig_4_4"),
    "001-fig4-5": _kokdogan("kokdogan_fig_4_5"),
    "001-fig4-6": _kokdogan("kokdogan_fig_4_6"),
    "002-fig2": _amini("amini_fig_2"),
    "002-fig3": _amini("amini_fig_3"),
    "002-fig4": _amini("amini_fig_4"),
    "002-fig5": _amini("amini_fig_5"),
    "002-fig6": _amini("amini_fig_6"),
    "aoa1-baseline": lambda quick: [aoa1_baseline_figure(quick=quick)],
    "tracking-platoon-pdoa": _tracking("platoon", "pdoa"),
    "tracking-platoon-rtof": _tracking("platoon", "rtof"),
    "tracking-platoon-aoa2": _tracking("platoon", "aoa2"),
    "tracking-join-aoa1": _tracking("join", "aoa1"),
    "methods-join": lambda quick: [method_choice_figure("join", quick=quick)],
    "methods-lane-change": lambda quick: [method_choice_figure("lane-change", quick=quick)],
    "chain-growth": lambda quick: [chain_growth_figure(quick=quick)],
    "trackers-lane-change": lambda quick: [tracker_comparison_figure("lane-change", "aoa2", quick=quick)],
}
"""Figure name → builder(quick) returning a list of :class:`FigureResult`; it raises
:class:`FigureUnavailableError` when the figure cannot be made in this installation (skipped with the reason)."""


def figure_names() -> tuple[str, ...]:
    return tuple(FIGURES)


def check_names(only) -> tuple[str, ...]:
    """The requested figure names (all if ``only`` is empty), refusing unknown ones with the valid list."""
    if not only:
        return figure_names()
    unknown = [n for n in only if n not in FIGURES]
    if unknown:
        raise TrackingError(f"unknown figure name(s) {unknown}; valid names: {', '.join(FIGURES)}")
    return tuple(dict.fromkeys(only))


def captions_markdown(entries: list[dict], skipped: list[dict] = ()) -> str:
    """The ``captions.md`` text: one section per written figure, then the skipped ones with the reason."""
    lines = ["# Reproduced figures", "",
             "Every figure is computed by vlp-track itself (no digitised seed data). Each caption names the seed "
             "figure, its set-up, and where our numbers differ from the seed's.", ""]
    for e in entries:
        lines += [f"## {e['name']}", "", f"![{e['name']}]({e['file']})", "", f"*Reproduces:* {e['seed_figure']}", "",
                  e["caption"], ""]
        for note in e["notes"]:
            lines += [f"> note: {note}", ""]
    if skipped:
        lines += ["## Skipped", ""] + [f"- {s['name']}: {s['reason']}" for s in skipped] + [""]
    return "\n".join(lines)


def make_all(out_dir, quick: bool = False, only=None, log: Callable[[str], None] | None = None
             ) -> list[tuple[Path, str]]:
    """Write every figure (or those named in ``only``) to ``out_dir``, with ``captions.md`` and ``index.json``.

    Parameters
    ----------
    out_dir : path
        Created if needed; checked for writability before any computation.
    quick : bool
        Smaller trial counts, grids and Monte Carlo sizes (for tests; the captions state the sizes).
    only : sequence of str, optional
        Names from :data:`FIGURES`; unknown names raise :class:`TrackingError` before any work.
    log : callable, optional
        Receives one line per written figure and every note (e.g. ``print``).

    Returns
    -------
    list of (Path, str)
        Each PNG written and its caption, in :data:`FIGURES` order.
    """
    names = check_names(only)
    out = check_writable_dir(out_dir)
    say = log or (lambda line: None)
    entries, written, skipped = [], [], []
    for name in names:
        start = time.perf_counter()
        try:
            results = FIGURES[name](quick)
        except FigureUnavailableError as exc:
            skipped.append({"name": name, "reason": str(exc)})
            say(f"skipped {name}: {exc}")
            continue
        for res in results:
            path = out / f"{res.name}.png"
            atomic_write_bytes(path, png_bytes(res.figure))
            seconds = time.perf_counter() - start
            entries.append({"name": res.name, "file": path.name, "seed_figure": res.seed_figure,
                            "caption": res.caption, "notes": list(res.notes), "seconds": round(seconds, 3)})
            written.append((path, res.caption))
            say(f"wrote {path} ({seconds:.1f} s)")
            for note in res.notes:
                say(f"  note: {note}")
    atomic_write_bytes(out / "captions.md", captions_markdown(entries, skipped).encode())
    atomic_write_json(out / "index.json", {"quick": bool(quick), "figures": entries, "skipped": skipped})
    return written
