"""How fast the composed error grows along a platoon chain, against the √k of independent position errors.

If every link only added an independent position error of the same variance σ² (headings known exactly), the
leader's position in follower k's frame would have variance k σ²: the bound would grow like √k. The composition of
:mod:`tracking.models.pose_composition` also carries each link's heading error ψ̃_i with the lever arm |o + Q_{i−1}|
(the distance from link i's target to the leader), which grows along the chain: with equal links at gap g the
heading term of follower k is Σ_{i<k} σ_ψ² (i (g + ℓ))², of order k³, so the bound tends to k^{3/2}.

:func:`chain_growth` measures it: M runs of :func:`tracking.studies.chain.chain_monte_carlo`, and per follower k
the composed 2-D RMSE, the composed √PCRLB, the same bound with the links' heading blocks removed (the translation
part alone: exactly √k times link 1's for equal links), and the log-log slope of the bound against k.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking.studies.chain import chain_monte_carlo
from tracking.studies.config import StudyConfig

__all__ = ["ChainGrowth", "chain_growth", "growth_exponent", "markdown_table"]


@dataclass(frozen=True)
class ChainGrowth:
    """Per follower k = 1 … N − 1 (module docstring); lengths [m], time-RMS over the steps.

    Attributes
    ----------
    config : StudyConfig
    runs : int
    k : (K,) int
    rmse_composed, sqrt_pcrlb_composed : (K,)
    sqrt_pcrlb_translation : (K,)
        The composed bound with every link's ψ row and column of its PCRLB set to 0
        (``bound_translation`` of :class:`tracking.studies.chain.ChainResult`).
    rmse_link, anees : (K,)
        Each link's own 2-D RMSE; the composed ANEES (dof 2).
    exponent, exponent_translation : float
        Slopes of log bound against log k (0.5 for √k).
    """

    config: StudyConfig
    runs: int
    k: np.ndarray
    rmse_composed: np.ndarray
    sqrt_pcrlb_composed: np.ndarray
    sqrt_pcrlb_translation: np.ndarray
    rmse_link: np.ndarray
    anees: np.ndarray
    exponent: float
    exponent_translation: float


def growth_exponent(k, values) -> float:
    """Least-squares slope of log(values) against log(k)."""
    k = np.asarray(k, dtype=float)
    v = np.asarray(values, dtype=float)
    ok = np.isfinite(v) & (v > 0)
    if ok.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(k[ok]), np.log(v[ok]), 1)[0])


def chain_growth(method: str = "rtof", n_vehicles: int = 10, runs: int = 10, seed: int = 0, trials: int = 100,
                 truth: str = "matched", duration: float | None = None, filter: str = "ekf") -> ChainGrowth:
    """The measurement of the module docstring."""
    config = StudyConfig(scenario="platoon-chain", method=method, truth=truth, trials=trials, filter=filter,
                         duration=duration, scenario_overrides={"n_vehicles": int(n_vehicles)})
    mc = chain_monte_carlo(config, runs, seed=seed)
    followers = mc.followers()
    k = np.arange(1, len(followers) + 1)
    bound = np.array([f["sqrt_pcrlb_composed"] for f in followers])
    trans = np.array([f["sqrt_pcrlb_translation"] for f in followers])
    return ChainGrowth(config=config, runs=int(runs), k=k,
                       rmse_composed=np.array([f["rmse_composed"] for f in followers]),
                       sqrt_pcrlb_composed=bound, sqrt_pcrlb_translation=trans,
                       rmse_link=np.array([f["rmse"] for f in followers]),
                       anees=np.array([f["anees"] for f in followers]), exponent=growth_exponent(k, bound),
                       exponent_translation=growth_exponent(k, trans))


def markdown_table(g: ChainGrowth) -> str:
    """The chain table of ``docs/CHAIN.md``."""
    lines = [f"platoon-chain, N = {g.k.size + 1}, {g.config.method}, {g.config.filter}, truth {g.config.truth}, "
             f"M = {g.runs} runs", "",
             "| follower k | link RMSE | composed RMSE | composed √PCRLB | translation-only √PCRLB | √k · link-1 "
             "bound | composed ANEES |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for i, k in enumerate(g.k):
        lines.append(f"| {k} | {100 * g.rmse_link[i]:.2f} cm | {100 * g.rmse_composed[i]:.2f} cm | "
                     f"{100 * g.sqrt_pcrlb_composed[i]:.2f} cm | {100 * g.sqrt_pcrlb_translation[i]:.2f} cm | "
                     f"{100 * np.sqrt(k) * g.sqrt_pcrlb_composed[0]:.2f} cm | {g.anees[i]:.3f} |")
    lines.append("")
    lines.append(f"log-log slope of the composed bound against k: {g.exponent:.2f} (translation only: "
                 f"{g.exponent_translation:.2f}; √k is 0.5)")
    return "\n".join(lines)
