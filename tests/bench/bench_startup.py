"""Start-up cost of the command line, as a ratio to ``python -c "import numpy"`` measured in the same run.

Run: ``python -m pytest tests/bench/bench_startup.py --benchmark-only -n 0 -p no:randomly -s``.

Each command runs in a fresh subprocess (interpreter start-up and imports included, what a user waits for);
the figure is the best wall time of ``REPEATS`` alternating runs (a shared machine only ever slows a run down).
Target (DESIGN.md, Performance): ``vlp-track --help`` ≤ 3× ``import numpy``. ``vlp-track run --help`` (which
imports the run's physics, filterpy, numpy, scipy.linalg and scipy.special) is printed beside it, for information.

``test_run_real_time_factor_from_process_start``: ``vlp-track run`` on its defaults (recording included), ``RUNS``
times; the median of the factor it prints (simulated 6 s / process start → end of work) and of the factor over the
wall clock of the subprocess (start → exit, teardown included), against the 8× target — reported, not asserted.
"""

from __future__ import annotations

import json
import os
import statistics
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


RUN_TARGET = 8.0
"""``vlp-track run`` on its defaults, recording included, from process start (DESIGN.md, Performance)."""


def _run_default(tmp: Path) -> dict:
    out = tmp / "run.json"
    subprocess.run([*CLI, "run", "--rrd", str(tmp / "run.rrd"), "--json", str(out)], stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, check=True, env={**os.environ, "RERUN_ANALYTICS": "off"})
    return json.loads(out.read_text())


RUNS = 5


def _timed_run(tmp: Path) -> dict:
    t0 = time.perf_counter()
    doc = _run_default(tmp)
    doc["exit_wall_s"] = time.perf_counter() - t0
    return doc


def test_run_real_time_factor_from_process_start(benchmark, tmp_path):
    """The factor ``vlp-track run`` prints (duration / process start → end of work) and the factor to the exit of the
    process, medians of ``RUNS``, with the printed split. Reported against the 8× target, not asserted (a shared
    2-core machine: other processes only ever slow a run down)."""
    docs = [_timed_run(tmp_path) for _ in range(RUNS - 1)]
    docs.append(benchmark.pedantic(_timed_run, args=(tmp_path,), rounds=1, iterations=1))
    duration = docs[0]["n_steps"] / docs[0]["rate_hz"]
    keys = [k for k in docs[0] if k.endswith("_wall_s") and not k.startswith(("run_", "recording_wall_time"))]
    med = {k: statistics.median(d[k] for d in docs) for k in keys}
    printed = statistics.median(d["real_time_factor"] for d in docs)
    to_exit = duration / med["exit_wall_s"]
    benchmark.extra_info.update({"real_time_factor": printed, "real_time_factor_to_exit": to_exit,
                                 "target": RUN_TARGET, "meets_target": to_exit >= RUN_TARGET, **med})
    print(f"\nvlp-track run (defaults, recording), median of {RUNS}: {printed:.2f}x real time from process start "
          f"to the end of the work (printed), {to_exit:.2f}x to the exit of the process (target {RUN_TARGET}x); "
          + ", ".join(f"{k} {v:.3f}" for k, v in med.items()))
    for d in docs:
        assert abs(d["real_time_factor"] - duration / d["total_wall_s"]) <= 1e-9 * d["real_time_factor"]
        assert d["total_wall_s"] <= d["exit_wall_s"]


IMPORTS = {"import numpy": "import numpy", "import numpy, scipy.linalg": "import numpy, scipy.linalg",
           "run path (tracking.cli.run)": "import tracking.cli.run", "rerun": "import rerun, rerun.blueprint"}


def _import_walls() -> dict[str, float]:
    best = dict.fromkeys(IMPORTS, float("inf"))
    for _ in range(REPEATS):
        for name, code in IMPORTS.items():
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], check=True)
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def test_run_path_imports_over_import_numpy(benchmark):
    """The start-up budget of ``run``: a fresh interpreter importing the run path, and rerun, against ``import
    numpy`` (best of ``REPEATS``, interleaved). For information."""
    best = benchmark.pedantic(_import_walls, rounds=1, iterations=1)
    ratios = {k: v / best["import numpy"] for k, v in best.items()}
    benchmark.extra_info.update({**{f"{k}_s": v for k, v in best.items()}, **{f"{k}_over_numpy": r
                                                                            for k, r in ratios.items()}})
    print("\n" + "\n".join(f"{k:30s} {best[k] * 1e3:8.1f} ms  {ratios[k]:5.2f}x import numpy" for k in best))
    assert ratios["import numpy"] == 1.0
