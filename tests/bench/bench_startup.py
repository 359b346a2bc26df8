"""Start-up cost of the command line, as a ratio to ``python -c "import numpy"`` measured in the same run.

Run: ``python -m pytest tests/bench/bench_startup.py --benchmark-only -p no:randomly -s``.

Each command runs in a fresh subprocess (interpreter start-up and imports included, what a user waits for);
the figure is the best wall time of ``REPEATS`` alternating runs (a shared machine only ever slows a run down).
Target (DESIGN.md, Performance): ``vlp-track --help`` ≤ 3× ``import numpy``. ``vlp-track run --help`` (which
imports the run's physics, filterpy and with it scipy.stats) is printed beside it, for information.
"""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

REPEATS = 7
TARGET = 3.0
SCRIPT = Path(sys.executable).parent / "vlp-track"
CLI = [str(SCRIPT)] if SCRIPT.exists() else [sys.executable, "-m", "tracking.cli"]
COMMANDS = {"import numpy": [sys.executable, "-c", "import numpy"], "vlp-track --help": [*CLI, "--help"],
            "vlp-track run --help": [*CLI, "run", "--help"]}


def _best_walls() -> dict[str, float]:
    best = dict.fromkeys(COMMANDS, float("inf"))
    for _ in range(REPEATS):
        for name, cmd in COMMANDS.items():
            t0 = time.perf_counter()
            subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def test_help_within_three_times_import_numpy(benchmark):
    best = benchmark.pedantic(_best_walls, rounds=1, iterations=1)
    ratio = best["vlp-track --help"] / best["import numpy"]
    run_ratio = best["vlp-track run --help"] / best["import numpy"]
    benchmark.extra_info.update({"help_over_numpy": ratio, "run_help_over_numpy": run_ratio,
                                 **{f"{k}_s": v for k, v in best.items()}})
    print("\n" + "\n".join(f"{k:22s} {v * 1e3:8.1f} ms" for k, v in best.items()))
    print(f"vlp-track --help / import numpy = {ratio:.2f} (target <= {TARGET}); run --help / import numpy = "
          f"{run_ratio:.2f}")
    assert ratio <= TARGET
