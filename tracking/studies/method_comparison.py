"""Which method at each step: 2-D RMSE and √PCRLB over time of every single method, ``best`` and ``all``.

:func:`compare_methods` runs M scenario-truth runs (seeds ``SeedSequence(seed).spawn(M)``, the set-up shared) of
each method in a driving scenario, each from its own first valid step (``start="valid"``; ``best`` and ``all`` from
the first step where any member is valid), and stacks per step the 2-D RMSE of TX1 over the runs,
√(mean_m (e_x² + e_y²)), and the 2-D √PCRLB, √(PCRLB_xx + PCRLB_yy). :func:`common_window` compares them on the
steps every method tracked; :func:`markdown_table` writes the table of ``docs/CHAIN.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking.errors import TrackingError
from tracking.methods.registry import check_scenario, method_specs
from tracking.methods.selection import ALL_VEHICLE_METHODS
from tracking.studies.config import StudyConfig
from tracking.studies.study_setup import prepare_study
from tracking.studies.tracked_run import run_study

__all__ = ["MethodTrack", "common_window", "compare_methods", "markdown_table", "scenario_methods"]


@dataclass(frozen=True)
class MethodTrack:
    """M runs of one method (module docstring).

    Attributes
    ----------
    method : str
    t : (n,) [s]
    rmse : (n,) [m]
        2-D RMSE of TX1 over the runs at each step.
    sqrt_pcrlb : (n,) [m]
        2-D √PCRLB (the runs share it: scenario truth).
    method_steps : dict or None
        ``best``: steps each member was used (the choice depends on the geometry and σ_w² only, the same in every
        scenario-truth run).
    switches : (s,) [s]
        ``best``: times at which the member changes.
    choice : (n,) int or None
        ``best``: index into ``members`` of the member used at each step (−1: none).
    members : tuple of str
        The fusion's members (``best`` / ``all``), else the method itself.
    runs, diverged : int
    """

    method: str
    t: np.ndarray
    rmse: np.ndarray
    sqrt_pcrlb: np.ndarray
    method_steps: dict | None
    switches: np.ndarray
    choice: np.ndarray | None
    members: tuple
    runs: int
    diverged: int


def method_specs_names(method: str) -> tuple[str, ...]:
    """The member names of a method, fusion or alias."""
    return tuple(spec.name for spec in method_specs(method))


def scenario_methods(scenario: str) -> tuple[str, ...]:
    """The single methods valid in ``scenario`` (000 Section IV), then ``best`` and ``all``."""
    return tuple(m for m in ALL_VEHICLE_METHODS if check_scenario(m, scenario)[0]) + ("best", "all")


def compare_methods(scenario: str, methods=None, runs: int = 5, seed: int = 0, trials: int = 100,
                    noise: str = "low") -> dict[str, MethodTrack]:
    """M runs of every method (module docstring); ``methods`` default :func:`scenario_methods`."""
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 1:
        raise TrackingError(f"runs must be an integer >= 1, got {runs!r}")
    out = {}
    for method in methods or scenario_methods(scenario):
        config = StudyConfig(scenario=scenario, method=method, noise=noise, trials=trials, start="valid")
        shared = prepare_study(config)
        results = [run_study(config, child, shared=shared)
                   for child in np.random.SeedSequence(int(seed)).spawn(int(runs))]
        r0 = results[0]
        err2 = np.stack([r.error_x**2 + r.error_y**2 for r in results])
        pc = np.sqrt(r0.sqrt_pcrlb_x**2 + r0.sqrt_pcrlb_y**2)
        sel = r0.selection
        with np.errstate(invalid="ignore"):
            rmse = np.sqrt(np.nanmean(err2, axis=0))
        out[method] = MethodTrack(
            method=method, t=r0.t, rmse=rmse, sqrt_pcrlb=pc,
            method_steps=None if sel is None else sel.steps(),
            switches=np.empty(0) if sel is None else r0.t[sel.switches()],
            choice=None if sel is None else np.asarray(sel.choice), members=tuple(method_specs_names(method)),
            runs=int(runs),
            diverged=sum(bool(r.diverged) for r in results))
    return out


def common_window(tracks: dict[str, MethodTrack]) -> dict[str, tuple[float, float]]:
    """Method → (time-RMS of the RMSE, time-RMS of √PCRLB) [m] over the steps every method tracked."""
    t = None
    for tr in tracks.values():
        t = tr.t if t is None else np.intersect1d(t, tr.t)
    if t is None or t.size == 0:
        raise TrackingError("the methods share no tracked step")
    out = {}
    for name, tr in tracks.items():
        ix = np.searchsorted(tr.t, t)
        out[name] = (float(np.sqrt(np.nanmean(tr.rmse[ix]**2))), float(np.sqrt(np.nanmean(tr.sqrt_pcrlb[ix]**2))))
    return out


def markdown_table(scenario: str, tracks: dict[str, MethodTrack]) -> str:
    """The comparison table: per method its window, RMSE and √PCRLB on its own steps and on the common steps, and
    the fraction of steps ``best`` gave each member."""
    common = common_window(tracks)
    t_common = None
    for tr in tracks.values():
        t_common = tr.t if t_common is None else np.intersect1d(t_common, tr.t)
    lines = [f"{scenario} (M = {next(iter(tracks.values())).runs} runs; common steps {t_common[0]:.3f} .. "
             f"{t_common[-1]:.3f} s, {t_common.size} steps)", "",
             "| method | tracked from | steps | 2-D RMSE (own steps) | √PCRLB (own) | 2-D RMSE (common) | "
             "√PCRLB (common) | chosen by best |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    best = tracks.get("best")
    chosen = {} if best is None or best.method_steps is None else best.method_steps
    n_best = sum(chosen.values()) if chosen else 0
    for name, tr in tracks.items():
        own = (float(np.sqrt(np.nanmean(tr.rmse**2))), float(np.sqrt(np.nanmean(tr.sqrt_pcrlb**2))))
        frac = f"{100 * chosen[name] / n_best:.1f} %" if name in chosen and n_best else "—"
        lines.append(f"| {name} | {tr.t[0]:.3f} s | {tr.t.size} | {100 * own[0]:.3f} cm | {100 * own[1]:.3f} cm | "
                     f"{100 * common[name][0]:.3f} cm | {100 * common[name][1]:.3f} cm | {frac} |")
    if chosen and chosen.get("none"):
        lines.append(f"| (none valid) | | | | | | | {100 * chosen['none'] / n_best:.1f} % |")
    return "\n".join(lines)
