"""``vlp-track mc``: a Monte Carlo consistency study — ANEES / ANIS against χ² intervals, RMSE against √PCRLB.

Serial by default; ``--workers W`` starts a local Dask cluster of W single-threaded worker processes,
``--scheduler ADDRESS`` uses an existing Dask cluster (``dask[distributed]``). Run i uses child i of
``SeedSequence(--seed).spawn(--runs)``, so the numbers are the same whichever way the runs are scheduled. With
``--out DIR`` every finished run is saved there as it finishes and a rerun with the same DIR and settings resumes
(only the missing runs are computed); other settings in the same DIR are refused, naming what differs. A progress
bar (runs done, rate, ETA) goes to stderr (``--no-progress`` to hide it). Definitions of every number:
:mod:`tracking.studies.montecarlo`.

The local cluster listens on 127.0.0.1 only and serves no dashboard unless ``--dashboard ADDR`` asks for one. A
``--runs`` whose records cannot fit in half of this machine's memory is refused before any work
(:mod:`tracking.studies.montecarlo.resources`). ``--json`` may name a file inside a ``--out`` that does not exist
yet (the study creates it), but not one of the study's own files there, whatever path leads to it (a symlink, ``..``,
a hard link: paths are compared by the file they resolve to).

``--json PATH`` keys: ``scenario``, ``method``, ``filter``, ``truth``, ``runs``, ``anees``, ``anees_interval``
([lo, hi]), ``anis``, ``anis_interval``, ``rmse_x``, ``rmse_y``, ``sqrt_pcrlb_x``, ``sqrt_pcrlb_y`` (m,
time-averaged; x, y of the tracked point: TX1 for vehicles, the receiver for the robot), ``diverged`` (count), and
the per-step arrays ``t``, ``nees``, ``nis``, ``rmse_x_t``, ``sqrt_pcrlb_x_t``; extras (noise, seed, the per-step
intervals, the y arrays, efficiency ratios, timing, ...) from
:meth:`tracking.studies.montecarlo.MonteCarloResult.summary`, among them the family-wise consistency check of
:func:`tracking.testing.assert_consistent` (:mod:`tracking.metrics.family`): ``consistent`` (bool), ``verdicts``
({statistic: {value, interval, inside}}), ``family_confidence``, ``per_statistic_confidence``; and
``whiteness`` (lags, rho, bound, pairs, confidence, passed: the truth-free whiteness test of the innovations of all
runs, :mod:`tracking.metrics.whiteness`, reported beside the check). The printed table shows the same check;
``--check`` exits 3 when it fails (the study ran and its files are written).

Bad input — an unknown scenario, method, filter, noise or truth name (the valid ones are listed), ``--runs`` < 1,
``--workers`` < 1, both ``--workers`` and ``--scheduler``, an unwritable ``--out`` or ``--json``, a ``--out`` that
holds a different study or is in use by a running study, ``--runs`` above the memory limit, ``--dashboard``
without ``--workers``, a method outside its assumptions in the scenario (PDoA outside ``platoon``, AoA1 in
``lane-change``; refused with the reason unless ``--allow-invalid``) — is one line on stderr and exit status 2,
with nothing written.
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

import scenarios
from tracking.cli.chain import mc_chain
from tracking.cli.choices import check_method, choice, filter_help, method_help, noise_choice, scenario_help
from tracking.cli.options import add_study_options, command_parser, scenario_overrides
from tracking.cli.run import check_duration, check_run_numbers, check_trials_memory
from tracking.errors import TrackingError
from tracking.filters.registry import filter_names
from tracking.io import atomic_write_json, check_writable, resolve_output
from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo import check_out_dir, check_study_size, run_monte_carlo
from tracking.studies.montecarlo.cluster import check_dashboard
from tracking.studies.montecarlo.store import VARIANCE_DIR, is_store_file

TRUTHS = ("scenario", "matched")

EXIT_INCONSISTENT = 3
"""Exit status of ``mc --check`` when the family-wise consistency check fails."""

JSON_KEYS = ("scenario", "method", "filter", "truth", "runs", "anees", "anees_interval", "anis", "anis_interval",
             "rmse_x", "rmse_y", "sqrt_pcrlb_x", "sqrt_pcrlb_y", "diverged", "t", "nees", "nis", "rmse_x_t",
             "sqrt_pcrlb_x_t")
"""Keys every ``--json`` document has (issue 5)."""


def add_parser(sub) -> argparse.ArgumentParser:
    p = command_parser(sub, "mc",
                       "Run R tracked runs of one configuration (seeds from one SeedSequence), then test their "
                       "consistency: ANEES at the last step, time-averaged ANIS and RMSE/sqrt(PCRLB) per axis against "
                       "family-wise 95 % intervals (the test of tracking.testing.assert_consistent; --check makes an "
                       "inconsistent study exit 3), besides the time-averaged ANEES and the number of diverged "
                       "runs. Serial by default, on a "
                       "local Dask cluster with --workers, or on an existing one with --scheduler; identical numbers "
                       "either way. With --out, finished runs are saved as they finish and a rerun resumes.")
    p.add_argument("--scenario", required=True, metavar="S", help=scenario_help())
    p.add_argument("--method", required=True, metavar="M", help=method_help())
    p.add_argument("--filter", required=True, metavar="F", help=filter_help())
    p.add_argument("--runs", required=True, type=int, metavar="R", help="number of Monte Carlo runs M (>= 1)")
    p.add_argument("--noise", default=None, metavar="N",
                   help="vehicles: channel condition of 000 Table I, low or high (default low); robot: "
                        "signal-dependent (002 eq. 5, default) or constant (001 Chapter 4's sigma^2)")
    p.add_argument("--truth", default="scenario", metavar="T",
                   help="scenario: the Ackermann ground truth; matched: drawn from the filter's process model")
    group = p.add_mutually_exclusive_group()
    group.add_argument("--workers", type=int, default=None, metavar="W",
                       help="start a local Dask cluster of W single-threaded worker processes (default: serial)")
    group.add_argument("--scheduler", default=None, metavar="ADDRESS",
                       help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--connect-timeout", type=float, default=30.0, metavar="S",
                   help="seconds to wait for --scheduler's Dask handshake, then for it to have a worker, and the "
                        "longest a study waits with no worker left")
    p.add_argument("--dashboard", default=None, metavar="ADDR",
                   help="serve the local cluster's Dask dashboard at ADDR, e.g. 127.0.0.1:8787 (needs --workers and "
                        "bokeh; ':8787' listens on every interface). Default: no dashboard; the local cluster "
                        "listens on 127.0.0.1 only")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="save each finished run in DIR (study.json + run-NNNNNN.npz) and resume from it")
    p.add_argument("--json", default=None, metavar="PATH", help="write the study summary as JSON")
    p.add_argument("--seed", type=int, default=0, metavar="N",
                   help="study seed; run i uses child i of SeedSequence(N)")
    p.add_argument("--trials", type=int, default=100, metavar="K",
                   help="procedure draws per step used to sample the variances sigma_w^2 (R and the bounds); "
                        "the sampled R biases the NIS by about 2/(K-3)")
    p.add_argument("--start", type=float, default=0.0, metavar="S",
                   help="start of the scenario window [s] (default: 0)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="length of the scenario window [s] (default: to the scenario's end)")
    p.add_argument("--path", default="fast", metavar="P",
                   help="signal simulation: fast (sufficient statistics) or waveform (10 MHz samples, slow)")
    add_study_options(p)
    p.add_argument("--allow-invalid", action="store_true",
                   help="study a method outside its assumptions (PDoA outside platoon, AoA1 in lane-change)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    p.add_argument("--check", action="store_true",
                   help="a CI gate: exit status 3 when the study is not consistent, i.e. a statistic of the "
                        "family-wise check (ANEES at the last step, time-averaged ANIS, RMSE/sqrt(PCRLB) per axis, "
                        "each at 1 - 0.05/k: the test of tracking.testing.assert_consistent) lies outside its "
                        "interval or a run diverged; without it the verdict is printed and in --json, exit 0")
    p.set_defaults(func=run)

    return p


def build_config(args):
    """Validate every option before any work; returns the StudyConfig. Raises TrackingError."""

    valid_scenarios = (tuple(scenarios.VEHICLE_SCENARIOS) + tuple(scenarios.CHAIN_SCENARIOS)
                       + tuple(scenarios.ROBOT_SCENARIOS))
    scenario = choice("--scenario", args.scenario, valid_scenarios)
    robot = scenario in scenarios.ROBOT_SCENARIOS
    method = check_method(args.method, scenario, robot, args.allow_invalid)
    filt = choice("--filter", args.filter, filter_names())
    noise = noise_choice(args.noise, "robot" if robot else "vehicle", scenario)
    truth = choice("--truth", args.truth, TRUTHS)
    path = choice("--path", args.path, ("fast", "waveform"))
    if args.runs < 1:
        raise TrackingError(f"--runs must be >= 1, got {args.runs}")
    if args.workers is not None and args.workers < 1:
        raise TrackingError(f"--workers must be >= 1, got {args.workers}")
    if not (math.isfinite(args.connect_timeout) and args.connect_timeout > 0):
        raise TrackingError(f"--connect-timeout must be finite and > 0 s, got {args.connect_timeout}")
    if args.scheduler is not None and not args.scheduler.strip():
        raise TrackingError("--scheduler must be a Dask scheduler address such as tcp://host:8786, got ''")
    check_run_numbers(args)
    if not (math.isfinite(args.start) and args.start >= 0):
        raise TrackingError(f"--start must be finite and >= 0 s, got {args.start}")
    check_duration(args.duration)
    check_trials_memory(args.trials, method)
    if args.workers is not None and args.workers > 8 * (os.cpu_count() or 1):
        raise TrackingError(f"--workers must be <= {8 * (os.cpu_count() or 1)} (8 per core), got {args.workers}")
    for option, value in (("--out", args.out), ("--json", args.json)):
        if value is not None and not str(value).strip():
            raise TrackingError(f"{option} must be a path, got ''")
    if args.workers is not None or args.scheduler is not None:
        try:
            import distributed  # noqa: F401
        except ImportError:
            raise TrackingError("--workers / --scheduler need dask[distributed]: pip install 'vlp-track[dask]'"
                                ) from None
    if args.dashboard is not None:
        if args.workers is None:
            raise TrackingError(f"--dashboard {args.dashboard!r} is the dashboard of the local cluster: it needs "
                                "--workers")
        check_dashboard(args.dashboard)
    if args.out is not None:
        check_out_dir(args.out, "--out")
    if args.json is not None:
        _check_json(args.json, args.out)
    config = StudyConfig(scenario=scenario, method=method, noise=noise, filter=filt, truth=truth, trials=args.trials,
                       path=path, start=args.start, duration=args.duration, allow_invalid=args.allow_invalid,
                       seed=args.seed, r_scale=args.r_scale, qrx=args.qrx, aoa1_dt=args.aoa1_dt,
                       dropout=args.dropout,
                       outliers=args.outliers, outlier_sigma=args.outlier_sigma,
                       scenario_overrides=scenario_overrides(scenario, args.set), q_long=args.q_long,
                       q_lat=args.q_lat, q_yaw=args.q_yaw, particles=args.particles)
    check_study_size(config, args.runs, dask=args.workers is not None or args.scheduler is not None,
                     option="--runs")
    return config


def _check_json(path, out) -> None:
    """--json must be creatable and must not be a file of the study store in --out. Paths are compared by the file
    they resolve to (symlinks, ``..``, hard links), never by their spelling. A name inside a --out that does not
    exist yet (the study creates it) is fine, unless it is one the store owns (study.json, run-NNNNNN.npz,
    variances/)."""
    if out is not None:
        try:
            target, store = resolve_output(path), os.path.realpath(out)
        except OSError:
            target = store = None           # check_writable names the option and the reason
        if target is not None:
            if target == store:
                raise TrackingError(f"--json {path!r} names the --out directory {out!r}; give it a file path")
            rel = os.path.relpath(target, store)
            first = rel.split(os.sep)[0]
            if (first not in (os.curdir, os.pardir) and is_store_file(first)) or _hard_link_into(target, store):
                via = "" if os.path.abspath(path) == target else f" (-> {target})"
                raise TrackingError(f"--json {path!r}{via} would overwrite a file of the study store in --out "
                                    f"{out!r} ({rel}); give it another path")
            if os.path.dirname(target) == store and not os.path.exists(store):
                return                          # the study creates --out (checked by check_out_dir)
    check_writable(path, "--json")


def _hard_link_into(target: str, store: str) -> bool:
    """Whether the existing file ``target`` is also a file of the study store (a hard link to it)."""
    try:
        st = os.stat(target)
    except OSError:
        return False
    if st.st_nlink < 2 or not os.path.isdir(store):
        return False
    folders = [store] + ([os.path.join(store, VARIANCE_DIR)] if os.path.isdir(os.path.join(store, VARIANCE_DIR))
                         else [])
    for folder in folders:
        with os.scandir(folder) as entries:
            for entry in entries:
                if (folder != store or is_store_file(entry.name)) and entry.is_file(follow_symlinks=False) \
                        and os.path.samestat(entry.stat(follow_symlinks=False), st):
                    return True
    return False


def run(args) -> int:

    config = build_config(args)
    if config.scenario in scenarios.CHAIN_SCENARIOS:
        return mc_chain(args, config)
    t0 = time.perf_counter()
    result = run_monte_carlo(config, args.runs, seed=args.seed, workers=args.workers, scheduler=args.scheduler,
                             out_dir=args.out, progress=not args.no_progress,
                             timeout=args.connect_timeout, dashboard=args.dashboard, out_name="--out")
    wall = time.perf_counter() - t0
    print(summary_text(result, wall))
    if args.json is not None:
        atomic_write_json(args.json, summary_json(result))
        print(f"wrote {args.json}")
    if args.check and not result.consistent:
        return EXIT_INCONSISTENT
    return 0


def summary_json(result) -> dict:
    """The ``--json`` document (:data:`JSON_KEYS` and extras)."""
    out = result.summary()
    missing = [k for k in JSON_KEYS if k not in out]
    if missing:
        raise TrackingError(f"internal: the study's summary lacks the JSON keys {missing}")
    return out


def _length(x, scale: float) -> str:
    return f"{scale * x:9.3f}" if x is not None and np.isfinite(x) else f"{'n/a':>9}"


def _verdict(value: float, lower: float, upper: float, rmse: bool = False) -> str:
    if not (np.isfinite(value) and np.isfinite(lower)):
        return "n/a"
    if value < lower:
        return "below (RMSE under the bound)" if rmse else "below (conservative)"
    if value > upper:
        return "above (RMSE over the bound)" if rmse else "above (over-confident)"
    return "inside"


def check_lines(result) -> list[str]:
    """The family-wise check (:mod:`tracking.metrics.family`, the test of ``assert_consistent``) as table lines."""
    check = result.aggregates.consistency
    if check is None:
        return ["consistency check: not possible (the runs carry no PCRLB)"]
    k = len(check.statistics)
    lines = [f"consistency check, family-wise {100 * check.confidence:g} % (Bonferroni: each of {k} statistics at "
             f"{100 * check.per_statistic_confidence:.4g} %)",
             f"{'':<26}{'value':>9}   {'interval':<22}verdict"]
    for st in check.statistics:
        iv = f"[{st.lower:.3f}, {st.upper:.3f}]" if np.isfinite(st.lower) else "n/a"
        lines.append(f"{st.name:<26}{st.value:9.3f}   {iv:<22}"
                     f"{_verdict(st.value, st.lower, st.upper, rmse=st.name.startswith('RMSE'))}")
    if check.diverged:
        lines.append(f"{'diverged runs':<26}{len(check.diverged):9d}   (a diverged run fails the check)")
    if check.passed:
        lines.append("verdict: CONSISTENT")
    else:
        lines.append(f"verdict: NOT CONSISTENT ({len(check.failures())} of {k + bool(check.diverged)} failed)")
    if result.config.truth != "matched":
        lines.append("note: --truth scenario: the truth is not drawn from the filter's model, so these intervals "
                     "are a yardstick, not a test with a known error rate (use --truth matched)")
    return lines


def summary_text(result, wall: float) -> str:
    """The table printed by ``vlp-track mc``."""
    a = result.aggregates
    c = result.config
    robot = result.tracked_point == "receiver"
    pct = f"{100 * a.confidence:g} %"
    setting = f" noise={c.noise}" if robot else f" noise={c.noise} trials={c.trials}"
    dt = float(a.t[1] - a.t[0]) if a.t.size > 1 else float("nan")
    lines = [f"vlp-track mc: scenario={c.scenario} method={c.method}{setting} filter={c.filter} truth={c.truth} "
             f"runs={result.runs} seed={result.seed}",
             f"{a.t.size} steps per run ({a.t[0]:.3f} .. {a.t[-1]:.3f} s, {1 / dt:g} Hz); tracked point "
             f"{result.tracked_point}; {result.scheduler}", ""]
    lines += check_lines(result)
    lines += ["", f"{'other statistics':<16}{'value':>9}   {pct + ' interval':<22}{'verdict':<24}"
                  f"steps inside per-step {pct} interval"]
    ai = a.anees_interval
    lines.append(f"{f'ANEES (n_x {a.nx})':<16}{a.anees:9.3f}   {f'[{ai.lower:.3f}, {ai.upper:.3f}] *':<22}"
                 f"{_verdict(a.anees, ai.lower, ai.upper):<24}{100 * a.anees_fraction_inside:.1f} %")
    lines.append(f"{f'ANIS (dof {a.anis_dof:.3g})':<16}{a.anis:9.3f}   {'(tested above)':<22}{'':<24}"
                 f"{100 * a.anis_fraction_inside:.1f} %")
    gated_any = any(r.n_gated for r in result.records)
    if gated_any and np.isfinite(a.anis_accepted):
        ci = a.anis_accepted_interval
        lines.append(f"{'  accepted only':<16}{a.anis_accepted:9.3f}   {f'[{ci.lower:.3f}, {ci.upper:.3f}] +':<22}"
                     f"{_verdict(a.anis_accepted, ci.lower, ci.upper):<24}")
    w = a.whiteness
    if w is not None:
        rho = ", ".join("n/a" if not np.isfinite(v) else f"{v:+.4f}" for v in w.rho)
        bound = ", ".join("n/a" if not np.isfinite(v) else f"{v:.4f}" for v in w.family_half_width)
        lines.append(f"{'whiteness':<16}rho(lag {', '.join(map(str, w.lags))}) = {rho}; |rho| <= {bound}: "
                     f"{'white' if w.white else 'NOT white'} (innovations of all runs; not part of the check)")
    lines.append(f"* time-averaged ANEES against the M-run interval of one step (M = {a.anees_runs_used}), "
                 "conservative for the time average; not part of the check")
    if gated_any:
        lines.append("+ NIS of the updates the chi2 gate accepted, against the chi2 truncated at the gate; the ANIS "
                     "of the check also counts the rejected ones")
    lines.append("")
    axes = [("x", a.rmse_x, a.sqrt_pcrlb_x), ("y", a.rmse_y, a.sqrt_pcrlb_y)]
    if a.rmse_z is not None:
        axes.append(("z", a.rmse_z, a.sqrt_pcrlb_z))
    sizes = [v for _, r, b in axes for v in (r, b) if v is not None and np.isfinite(v)]
    scale, unit = (1e3, "mm") if sizes and max(sizes) < 0.01 else (1e2, "cm")
    lines.append(f"{'axis':<6}{'RMSE':>9}  {'sqrt PCRLB':>10}  {'ratio':>7}   [{unit}]")
    for ax, rmse, bound in axes:
        ratio = rmse / bound if np.isfinite(rmse) and np.isfinite(bound) and bound > 0 else float("nan")
        r = f"{ratio:7.3f}" if np.isfinite(ratio) else f"{'n/a':>7}"
        lines.append(f"{ax:<6}{_length(rmse, scale)}  {_length(bound, scale):>10}  {r}")
    lines.append("RMSE and sqrt PCRLB: sqrt of the time average of the per-step mean squares over the runs; the "
                 "check tests sqrt(mean(e^2/PCRLB)) instead")
    lines.append("")
    div = f", runs {', '.join(map(str, a.diverged_runs[:10]))}{' ...' if a.diverged > 10 else ''}" \
        if a.diverged else ""
    lines.append(f"diverged    {a.diverged} of {result.runs} runs{div}")
    invalid = sum(r.n_invalid for r in result.records)
    gated = sum(r.n_gated for r in result.records)
    lines.append(f"steps       invalid {invalid}, gated {gated} (over all runs)")
    rate = result.throughput
    thr = f"{rate:.2f} runs/s" if np.isfinite(rate) else "n/a"
    sim = result.runs and len(result.computed) * a.t.size * dt
    rtf = f", {sim / result.compute_wall_time:.0f}x real time" if result.compute_wall_time > 0 else ""
    lines.append(f"wall time   {wall:.2f} s: {len(result.computed)} runs computed, {len(result.loaded)} loaded; "
                 f"throughput {thr} on {result.workers} process(es){rtf}; variance draws "
                 f"{result.variance_computations}")
    if result.out_dir:
        lines.append(f"saved in    {result.out_dir}")
    if not robot and np.isfinite(a.anis_dof) and getattr(c, "r_correction", False):
        lines.append(f"note: the filter's R = (K-1)/(K-3) x sampled sigma_w^2 (K = {c.trials}): no sampled-R bias "
                     "in the NIS (tracking.studies.config.r_correction_factor)")
    elif not robot and np.isfinite(a.anis_dof):
        # E[σ²/σ̂²] = (K − 1)/(K − 3) for a K-trial sample variance: the part of S that R makes up is inflated
        k = c.trials
        lines.append(f"note: R from K = {k} sampled variances inflates the NIS by up to (K-1)/(K-3) - 1 = "
                     f"{100 * (2 / (k - 3)):.2f} % ({a.anis_dof * (k - 1) / (k - 3):.3f} for dof "
                     f"{a.anis_dof:.3g}); --trials raises K" if k > 3 else
                     f"note: K = {k} sampled variances: E[sigma^2/sigma_hat^2] is infinite for K <= 3")
    for note in result.notes:
        lines.append(f"note: {note}")
    run_notes = sorted({n for r in result.records for n in r.notes})
    for note in run_notes[:5]:
        lines.append(f"run note: {note}")
    return "\n".join(lines)
