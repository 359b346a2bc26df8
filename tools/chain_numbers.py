"""Print the tables of docs/CHAIN.md: every method, ``best`` and ``all`` in join and lane-change, and the error of
the composed leader position along a 10-vehicle platoon chain.

Usage: ``python tools/chain_numbers.py [RUNS] [CHAIN_RUNS]`` (defaults 5 and 10; scenario truth for the methods,
matched truth for the chain, EKF, low noise, K = 100 trials, seed 0). ``python tools/chain_numbers.py choice
[RUNS]``: how often ``best`` would choose another member if it evaluated the bounds at the filter's estimate of
each step instead of the true parameters.
"""

from __future__ import annotations

import sys
import time

import numpy as np

import scenarios
from tracking.methods.observation import observation_function
from tracking.studies import chain_growth, method_comparison
from tracking.studies.config import StudyConfig
from tracking.studies.selection import select_members
from tracking.studies.tracked_run import run_study
from tracking.studies.variances import VarianceCache


def choice_at_estimate(runs: int = 5) -> None:
    for scenario in ("join", "lane-change"):
        config = StudyConfig(scenario=scenario, method="best", start="valid")
        sc = scenarios.get(scenario)
        obs = observation_function("best", sc.L, sc.D, config.aoa1_dt)
        same = total = 0
        cache = VarianceCache()
        for child in np.random.SeedSequence(0).spawn(runs):
            r = run_study(config, child, cache)
            alt = select_members(obs, r.x_est, r.R, r.valid_obs, config.aoa1_lag)
            same += int(np.count_nonzero(alt.choice == r.selection.choice))
            total += r.n_steps
        print(f"{scenario}: the choice at the estimate equals the choice at the truth at {same} of {total} steps "
              f"({runs} runs)")


def main(runs: int = 5, chain_runs: int = 10) -> None:
    for scenario in ("join", "lane-change"):
        t0 = time.perf_counter()
        tracks = method_comparison.compare_methods(scenario, runs=runs)
        print(method_comparison.markdown_table(scenario, tracks))
        best = tracks["best"]
        print(f"best switches at t = {', '.join(f'{t:.3f}' for t in best.switches)} s; "
              f"diverged runs: {sum(tr.diverged for tr in tracks.values())}; {time.perf_counter() - t0:.0f} s\n")
    t0 = time.perf_counter()
    g = chain_growth.chain_growth("rtof", n_vehicles=10, runs=chain_runs)
    print(chain_growth.markdown_table(g))
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    if sys.argv[1:2] == ["choice"]:
        choice_at_estimate(*(int(a) for a in sys.argv[2:3]))
    else:
        main(*(int(a) for a in sys.argv[1:3]))
