"""Print the trackers' comparison table of docs/SECTION_IV.md: per method and scenario, every tracker on matched and
on scenario truth, with ANEES, ANIS (each against its two-sided 95 % χ² interval), RMSE / √PCRLB of x11 and y11
(against the 99.9 % range of an efficient estimator) and the cost per run, measured in this process.

Usage: ``python tools/tracker_table.py [--runs M] [--seed S] [--filters ekf,ukf,...] [--cells S:M,...]
[--truths matched,scenario]`` (defaults: M = 30 runs per cell of ``SeedSequence(20261214).spawn(M)``, every
registered filter, the cells of :data:`DEFAULT_CELLS`, both truths; low noise, K = 100 trials, each run over the
whole valid window, ``start="valid"``). Through the public API: ``tracking.run_monte_carlo(StudyConfig(...), M)``,
serial. The cost per run is the wall time of that call over M with the runs' σ_w² already in the process's
variance cache: before the rows of a (scenario, method, truth) the same M runs are made once with the first filter,
untimed for the rows, and the difference between that call and the same filter's timed one, over M, is reported as
the σ_w² sampling per run (matched truth samples σ_w² at each run's own truth; scenario truth once per scenario).
So a row's cost is the tracker's, and a study's run costs it plus the sampling column.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, replace

from tracking import StudyConfig, filter_names, get_filter, run_monte_carlo

DEFAULT_CELLS = (("lane-change", "aoa2"), ("lane-change", "rtof"), ("lane-change", "rtof+aoa2"), ("join", "aoa2"),
                 ("join", "aoa1"), ("platoon", "aoa2"), ("platoon", "rtof"))
"""(scenario, method) of the table: every method of the matched table above it in docs/SECTION_IV.md that is
valid in its scenario, minus ``rtof+aoa2`` in ``platoon`` (its 1201 steps would add about a quarter to the time of
the whole table, for a fusion the lane change already shows); the shortest first, so that a time-boxed run that
is stopped has printed the most rows."""

TRUTHS = ("matched", "scenario")
STUDY_SEED = 20261214
"""The seed of the matched table of docs/SECTION_IV.md, so that the EKF / UKF rows can be read against it."""
RUNS = 30


@dataclass(frozen=True)
class TrackerRow:
    """One row: a tracker on one (scenario, method, truth) over M runs.

    Attributes
    ----------
    scenario, method, truth, filter : str
    runs, steps : int
        M and the steps of each run.
    anees_final : float
        ANEES at the last step; ``anees_final_interval`` (lower, upper) its exact χ²(M n_x)/M interval.
    anees_mean : float
        Time average of the per-step ANEES.
    anis : float
        Mean NIS over every attempted update; ``anis_interval`` (lower, upper) its exact interval.
    ratio_x, ratio_y : float
        √(mean over steps and runs of e² / PCRLB) of x11, y11; ``ratio_range`` (lower, upper) its range for an
        efficient estimator.
    diverged : int
        Runs whose filter reported divergence.
    seconds_per_run : float [s]
        Wall time of a run with its σ_w² cached.
    sampling_seconds_per_run : float [s]
        What sampling the σ_w² adds per run (module docstring); the same for every filter of a cell and truth.
    """

    scenario: str
    method: str
    truth: str
    filter: str
    runs: int
    steps: int
    anees_final: float
    anees_final_interval: tuple
    anees_mean: float
    anis: float
    anis_interval: tuple
    ratio_x: float
    ratio_y: float
    ratio_range: tuple
    diverged: int
    seconds_per_run: float
    sampling_seconds_per_run: float = float("nan")


def study_config(scenario: str, method: str, truth: str, filter: str) -> StudyConfig:
    return StudyConfig(scenario=scenario, method=method, truth=truth, filter=filter, start="valid")


def timed_study(config, runs: int, seed: int):
    """(MonteCarloResult, wall time [s]) of a serial study."""
    start = time.perf_counter()
    mc = run_monte_carlo(config, runs, seed=seed, progress=False)
    return mc, time.perf_counter() - start


def tracker_row(scenario: str, method: str, truth: str, filter: str, runs: int = RUNS,
                seed: int = STUDY_SEED) -> TrackerRow:
    """Measure one row (module docstring); its σ_w² are sampled in this call unless the process's variance cache
    holds them (:func:`tracker_rows` fills it first)."""
    config = study_config(scenario, method, truth, filter)
    mc, seconds = timed_study(config, runs, seed)
    a = mc.aggregates
    eff = a.efficiency_x
    return TrackerRow(
        scenario=scenario, method=method, truth=truth, filter=filter, runs=a.runs, steps=int(a.t.size),
        anees_final=a.anees_final, anees_final_interval=tuple(a.anees_final_interval.as_list()),
        anees_mean=a.anees, anis=a.anis, anis_interval=tuple(a.anis_interval.as_list()),
        ratio_x=float("nan") if eff is None else eff.ratio,
        ratio_y=float("nan") if a.efficiency_y is None else a.efficiency_y.ratio,
        ratio_range=(float("nan"), float("nan")) if eff is None else (eff.lower, eff.upper),
        diverged=a.diverged, seconds_per_run=seconds / runs)


def tracker_rows(cells=DEFAULT_CELLS, filters=None, truths=TRUTHS, runs: int = RUNS, seed: int = STUDY_SEED,
                 log=None, on_rows=None) -> list[TrackerRow]:
    """Every row of the table: for each cell, each truth, each filter (default: every registered filter,
    ``tracking.filter_names()``, so one registered later appears without an edit here). ``on_rows`` receives
    each (cell, truth) block of rows as soon as it is measured."""
    filters = filter_names() if filters is None else tuple(filters)
    if not filters or not cells or not truths:
        raise ValueError(f"cells, filters and truths must each name at least one, got {len(cells)} cells, "
                         f"{len(filters)} filters, {len(truths)} truths")
    for name in filters:
        get_filter(name)                       # an unknown name fails before any run, listing the valid ones
    for scenario, method in cells:             # so does a bad scenario, method or truth
        for truth in truths:
            study_config(scenario, method, truth, filters[0])
    rows = []
    for scenario, method in cells:
        for truth in truths:
            _, first = timed_study(study_config(scenario, method, truth, filters[0]), runs, seed)
            block = [tracker_row(scenario, method, truth, name, runs, seed) for name in filters]
            sampling = max(0.0, first / runs - block[0].seconds_per_run)
            block = [replace(r, sampling_seconds_per_run=sampling) for r in block]
            rows += block
            if on_rows is not None:
                on_rows(block)
            if log is not None:
                log(f"{scenario} {method} {truth}: " + ", ".join(f"{r.filter} {1e3 * r.seconds_per_run:.0f}"
                                                                 for r in block)
                    + f" ms/run, σ_w² sampling {1e3 * sampling:.0f} ms/run")
    return rows


def _ratio(value: float, interval) -> str:
    """The value, bold above its interval, italic below."""
    lo, hi = interval
    if value > hi:
        return f"**{value:.3g}**"
    if value < lo:
        return f"*{value:.3g}*"
    return f"{value:.3g}"


def _verdict(value: float, interval) -> str:
    """:func:`_ratio` followed by the interval."""
    lo, hi = interval
    return f"{_ratio(value, interval)} [{lo:.3g}, {hi:.3g}]"


TABLE_HEADER = ("| method / scenario | truth | filter | steps | ANEES (last step) | ANEES (time mean) | ANIS | "
                "RMSE/√PCRLB x11, y11 [range] | diverged | ms / run | σ_w² ms / run |\n"
                "|---|---|---|---|---|---|---|---|---|---|---|")


def markdown_rows(rows) -> list[str]:
    """One Markdown table line per row; a statistic above its interval is bold, below it italic."""
    lines = []
    for r in rows:
        lo, hi = r.ratio_range
        lines.append(
            f"| {r.method} / {r.scenario} | {r.truth} | {r.filter.upper()} | {r.steps} | "
            f"{_verdict(r.anees_final, r.anees_final_interval)} | {r.anees_mean:.3g} | "
            f"{_verdict(r.anis, r.anis_interval)} | {_ratio(r.ratio_x, r.ratio_range)}, "
            f"{_ratio(r.ratio_y, r.ratio_range)} [{lo:.3g}, {hi:.3g}] | {r.diverged} | "
            f"{1e3 * r.seconds_per_run:.3g} | {1e3 * r.sampling_seconds_per_run:.3g} |")
    return lines


def markdown_table(rows) -> str:
    """The rows as a Markdown table (:data:`TABLE_HEADER`, :func:`markdown_rows`)."""
    return "\n".join([TABLE_HEADER, *markdown_rows(rows)])


def parse_cells(text: str) -> tuple:
    """``"platoon:aoa2,join:aoa1"`` → ((scenario, method), ...)."""
    cells = []
    for item in text.split(","):
        scenario, sep, method = item.strip().partition(":")
        if not sep or not scenario or not method:
            raise ValueError(f"cells must be SCENARIO:METHOD[,SCENARIO:METHOD...], got {item!r} in {text!r}")
        cells.append((scenario, method))
    return tuple(cells)


def parse_args(argv):
    p = argparse.ArgumentParser(prog="tools/tracker_table.py", description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=RUNS, help="M, runs per row (default %(default)s)")
    p.add_argument("--seed", type=int, default=STUDY_SEED, help="study seed (default %(default)s)")
    p.add_argument("--filters", default=None, help="comma-separated filter names (default: every registered one)")
    p.add_argument("--cells", default=None, help="SCENARIO:METHOD,... (default: the table's cells)")
    p.add_argument("--truths", default=",".join(TRUTHS), help="comma-separated truths (default %(default)s)")
    return p.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(sys.argv[1:] if argv is None else argv)
    try:
        cells = DEFAULT_CELLS if args.cells is None else parse_cells(args.cells)
        filters = None if args.filters is None else tuple(f.strip() for f in args.filters.split(","))
        truths = tuple(t.strip() for t in args.truths.split(","))
        start = time.perf_counter()
        printed = []

        def emit(block):
            if not printed:             # the header comes with the first rows: bad input prints nothing on stdout
                print(TABLE_HEADER)
            printed.extend(block)
            print("\n".join(markdown_rows(block)), flush=True)

        rows = tracker_rows(cells, filters, truths, args.runs, args.seed,
                            log=lambda line: print(line, file=sys.stderr, flush=True), on_rows=emit)
    except ValueError as exc:
        print(f"tools/tracker_table.py: error: {exc}", file=sys.stderr)
        return 2
    print(f"\n{len(rows)} rows, M = {args.runs}, seed {args.seed}, {time.perf_counter() - start:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
