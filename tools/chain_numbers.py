"""Print the tables of docs/CHAIN.md: every method, ``best`` and ``all`` in join and lane-change, and the error of
the composed leader position along a 10-vehicle platoon chain.

Usage: ``python tools/chain_numbers.py [RUNS] [CHAIN_RUNS]`` (defaults 5 and 10; scenario truth for the methods,
matched truth for the chain, EKF, low noise, K = 100 trials, seed 0).
"""

from __future__ import annotations

import sys
import time

from tracking.studies import chain_growth, method_comparison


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
    main(*(int(a) for a in sys.argv[1:3]))
