"""``vlp-track run``: one tracked run — a summary table, a rerun recording, optionally JSON.

With no arguments: scenario ``platoon``, RToF, low noise, EKF, seed 0, scenario truth; the recording goes to
``vlp-track-run.rrd`` in the current directory (``--rrd PATH`` to change, ``--no-rrd`` to skip) and the command
that opens it is printed (``rerun PATH``). ``--spawn`` also opens the native viewer on it; without a display it
only warns.

``--json PATH`` keys: ``scenario``, ``method``, ``noise``, ``filter``, ``seed``, ``n_steps``, ``rate_hz``,
``rmse_x``, ``rmse_y``, ``mean_sigma_x``, ``mean_sigma_y``, ``mean_sqrt_crlb_x``, ``mean_sqrt_crlb_y``,
``nees_mean``, ``nis_mean``, ``invalid_steps``, ``rrd`` (x, y of the tracked point: TX1 for vehicles, the receiver
for the robot; lengths in m; ``rrd`` is null with ``--no-rrd``), plus ``truth``, ``trials``, ``mean_sqrt_pcrlb_x/y``,
``nees_interval`` / ``nis_interval`` ([lo, hi] of the time averages at ``confidence``), the per-step fractions
inside their intervals, step counts and wall times, and how the measurements arrived: ``valid_steps`` (every
observation valid), ``updated_steps`` (at least one observation used), ``partial_steps`` (updated with a strict
subset), ``reinitialised`` (track (re)initiations from the position fix), ``injected_dropouts`` and
``injected_outliers`` (observations, ``--dropout P``, ``--outliers P``, ``--outlier-sigma S``) and ``gated``
(updates rejected by the χ² gate). A filter with modes (``--filter imm``) adds ``mode_probability`` (per step, one
probability per mode) and ``mode_names``.

Robot scenarios (``robot``, ``robot-loop``; ``robot-3d`` with an unknown receiver height and a 3-D state) run the
SIMO RSS tracker of :mod:`tracking.studies.robot_run` (``--method rss``, the default there); its ``--noise`` is
``signal-dependent`` (002 eq. 5, the default) or ``constant`` (001 Chapter 4's σ²), and ``low`` / ``high`` are
refused (as ``signal-dependent`` / ``constant`` are for vehicles); ``--trials`` and ``--path`` do not apply to it
(its noise models are analytic) and are ignored with a note. A 3-D run adds
``rmse_z``, ``mean_sigma_z``, ``mean_sqrt_crlb_z``, ``mean_sqrt_pcrlb_z`` to the table and the JSON.

``--measurements-out FILE`` (``.csv``, or ``.parquet`` with pyarrow) writes the run's measurements as a table, with
everything its filter started from, so that ``vlp-track track`` reproduces the run (:mod:`tracking.studies.track`,
docs/MEASUREMENTS.md); vehicle scenarios only.

``--scenario platoon-chain``: one row per follower, JSON ``chain`` and ``links`` (:mod:`tracking.cli.chain`);
``--method best`` adds ``method_steps`` and ``method_choice`` (:mod:`tracking.studies.selection`).

The NEES and NIS lines compare the time averages with χ²(Σ dof)/n at 95 % (exact for the NIS of a consistent
filter; too narrow for the NEES, whose errors are correlated in time) and give the fraction of steps inside the
per-step 95 % interval (:func:`consistency`).

Bad input — an unknown scenario, method, filter or noise name (the valid ones are listed), a method outside its
assumptions in the scenario (PDoA outside ``platoon``, AoA1 in ``lane-change``; refused with the reason unless
``--allow-invalid``), an unwritable output path (checked before any work) — is one line on stderr and exit
status 2; files are written atomically, so no partial file is left behind.
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

from scenarios.highway import RATE_HZ
from tracking.cli.chain import run_chain_command
from tracking.cli.choices import check_method, choice, filter_help, method_help, noise_choice, scenario_help
from tracking.cli.clock import process_start_time
from tracking.cli.options import add_study_options, command_parser, int_range, scenario_overrides
from tracking.cli.recorder import add_n_sigma_option, add_recording_options, recorded, recording_output
from tracking.cli.run_summary import CONFIDENCE, consistency, summary_json, summary_table
from tracking.errors import TrackingError
from tracking.filters.registry import filter_names
from tracking.io import atomic_write_json, check_distinct, check_memory, check_writable, memory_limit
from tracking.studies.config import StudyConfig
from tracking.studies.measurement_table import write_measurements
from tracking.studies.track import ROBOT_REFUSAL, run_with_table
from tracking.studies.tracked_run import run_study

VEHICLE_SCENARIOS = ("platoon", "join", "lane-change")
CHAIN_SCENARIOS = ("platoon-chain",)
ROBOT_SCENARIOS = ("robot", "robot-loop", "robot-3d")
SCENARIOS = VEHICLE_SCENARIOS + CHAIN_SCENARIOS + ROBOT_SCENARIOS
"""Scenario names accepted by ``--scenario`` (``robot-3d``: unknown receiver height, a 3-D state)."""

TRUTHS = ("scenario", "matched")
DEFAULT_RRD = "vlp-track-run.rrd"


def add_parser(sub) -> argparse.ArgumentParser:
    p = command_parser(sub, "run",
                       "Simulate a scenario's VLP measurements at 200 Hz, track them with the --filter whose R "
                       "comes from the same sampled variances that set each step's CRLB, print RMSE against the "
                       "filter's sigma, sqrt(CRLB) and sqrt(PCRLB), NEES/NIS against their chi-square intervals, and "
                       "write a rerun recording with a stored layout (open it with: rerun PATH).")
    p.add_argument("--scenario", default="platoon", metavar="NAME", help=scenario_help())
    p.add_argument("--method", default=None, metavar="M", help=method_help() + " (default: rtof; robot: rss)")
    p.add_argument("--noise", default=None, metavar="LEVEL",
                   help="vehicles: channel condition of 000 Table I, low or high (default: low); robot: "
                        "signal-dependent (002 eq. 5 with signal shot noise, default) or constant (001 Chapter 4's "
                        "sigma^2 per photodiode)")
    p.add_argument("--filter", default="ekf", metavar="F", help=filter_help())
    p.add_argument("--truth", default="scenario", metavar="T",
                   help="scenario: the Ackermann ground truth; matched: drawn from the filter's process model "
                        "(default: scenario)")
    p.add_argument("--seed", type=int_range(0), default=0, metavar="N",
                   help="seed of the run's random draws: measurement noise, initial error, matched truth "
                        "(default: 0)")
    p.add_argument("--trials", type=int_range(4), default=None, metavar="K",
                   help="procedure draws per step used to sample the variances sigma_w^2 that set R and the CRLB "
                        "(default: 100; vehicles only, the robot's variances are analytic)")
    p.add_argument("--coupling", choices=("tight", "loose"), default="tight",
                   help="tight: the filter updates with the measured parameters (ranges, angles); loose: with a "
                        "per-step two-step position fix whose R is its CRLB")
    p.add_argument("--start", type=_start_time, default="valid", metavar="S|valid",
                   help="where tracking starts: 'valid' = the first step at which the method's measurement is valid "
                        "(the filter is not asked to coast through an initial gap it never saw), or a time in seconds")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="track only the first S seconds of the scenario (default: all of it)")
    p.add_argument("--path", default="fast", metavar="P",
                   help="signal simulation: fast (sufficient statistics) or waveform (10 MHz samples, slow) "
                        "(default: fast)")
    add_n_sigma_option(p)
    add_recording_options(p, DEFAULT_RRD, "also open the native rerun viewer on the recording (a warning where no "
                                          "display exists)")
    p.add_argument("--json", default=None, metavar="PATH", help="write the summary as JSON")
    p.add_argument("--measurements-out", default=None, metavar="FILE",
                   help="write the run's measurements as a table (FILE.csv, or FILE.parquet with pyarrow): t, each "
                        "observation and its variance, the truth, and what the filter started from; vlp-track "
                        "track --measurements FILE reproduces the run (vehicle scenarios)")
    add_study_options(p)
    p.add_argument("--allow-invalid", action="store_true",
                   help="run a method outside its assumptions (PDoA outside platoon, AoA1 in lane-change) to "
                        "study the resulting bias")
    p.set_defaults(func=run)

    return p


def validate(args) -> dict:
    """Check every option before any work; returns the normalised settings. Raises TrackingError."""

    scenario = choice("--scenario", args.scenario, SCENARIOS)
    robot = scenario in ROBOT_SCENARIOS
    method = args.method if args.method is not None else ("rss" if robot else "rtof")
    method = check_method(method, scenario, robot, args.allow_invalid)
    noise = noise_choice(args.noise, "robot" if robot else "vehicle", scenario)
    filt = choice("--filter", args.filter, filter_names())
    truth = choice("--truth", args.truth, TRUTHS)
    path = choice("--path", args.path, ("fast", "waveform"))
    check_run_numbers(args)
    ignored = [opt for opt, v in (("--trials", args.trials),) if robot and v is not None]
    if robot and path != "fast":
        ignored.append("--path")
    check_duration(args.duration)
    if args.trials is not None and not robot:
        check_trials_memory(args.trials, method)
    rrd = recording_output(args, DEFAULT_RRD)
    if args.json is not None:
        check_writable(args.json, "--json")
    table_out = getattr(args, "measurements_out", None)
    if table_out is not None:
        check_table_output(table_out, scenario, robot)
    check_distinct({"--rrd": rrd, "--json": args.json, "--measurements-out": table_out})
    return dict(scenario=scenario, method=method, noise=noise, filter=filt, truth=truth, path=path, rrd=rrd,
                robot=robot, trials=100 if args.trials is None else args.trials, ignored=tuple(ignored),
                overrides=scenario_overrides(scenario, args.set))


def run(args) -> int:
    # the process's start is read once: each reading of /proc/uptime has 10 ms steps, so two readings could make the
    # total shorter than its own parts
    started = process_start_time()
    startup = max(time.time() - started, 0.0)   # interpreter, imports, argument parsing: what the user waited for first
    s = validate(args)
    if s["scenario"] in CHAIN_SCENARIOS:
        return run_chain_command(study_config(args, s), args.json, s["rrd"], args.n_sigma,
                                 spawn_viewer if args.spawn else None)
    table = None

    def compute():
        nonlocal table
        if getattr(args, "measurements_out", None) is None:
            return run_study(study_config(args, s))
        result, table = run_with_table(study_config(args, s))
        return result
    done = recorded(args, s, compute)
    result, run_wall, rec_info = done.result, done.run_wall, done.recording
    cons = consistency(result, CONFIDENCE)
    clock = wall_split(startup, max(time.time() - started, startup), run_wall, result, rec_info,
                       overlapped=done.forked)
    print(summary_table(result, cons, run_wall, rec_info, clock))
    for opt in s["ignored"]:
        print(f"note: {opt} does not apply to the robot (its noise models are analytic): ignored")
    if rec_info is not None:
        path = str(rec_info.path.resolve())
        print(f"recording: {path}")
        print(f"open it with: rerun {_quote(path)}")
    if args.json is not None:
        atomic_write_json(args.json, summary_json(result, cons, run_wall, rec_info, clock))
        print(f"wrote {args.json}")
    if table is not None:
        print(f"wrote {write_measurements(table, args.measurements_out)} (vlp-track track --measurements FILE "
              f"--method {s['method']} reproduces this run)")
    if args.spawn and rec_info is not None:
        warning = spawn_viewer(rec_info.path)
        if warning:
            print(f"vlp-track run: warning: {warning}", file=sys.stderr)
    return 0


def check_table_output(path, scenario: str, robot: bool) -> None:
    """``--measurements-out``: a writable path whose format can be written, of a scenario a table can hold."""
    if robot:
        raise TrackingError(f"--measurements-out: scenario {scenario!r}: {ROBOT_REFUSAL}")
    if scenario in CHAIN_SCENARIOS:
        raise TrackingError(f"--measurements-out: scenario {scenario!r} is several tracked links, not one run: "
                            f"a table holds one run (use a pair scenario: platoon, join, lane-change)")
    check_writable(path, "--measurements-out")
    if Path(path).suffix.lower() == ".parquet" and importlib.util.find_spec("pyarrow") is None:
        raise TrackingError(f"--measurements-out {str(path)!r}: Parquet needs pyarrow (pip install pyarrow); or "
                            f"write FILE.csv")


def wall_split(startup: float, total: float, run_wall: float, result, rec_info=None, overlapped: bool = False
               ) -> dict:
    """Where the wall time from process start went [s], and the real-time factor over all of it.

    ``startup``: process start (:func:`tracking.cli.clock.process_start_time`, read once) to the start of the
    command (interpreter, imports, parsing); ``measurement`` and ``filter``: the run's own timers; ``other``: the
    rest of the run (truth, variances' cache look-up, bounds, PCRLB); ``recording``: writing the .rrd, its rerun
    import included; ``total``: process start to the end of the work. ``real_time_factor`` = simulated duration /
    ``total``. ``overlapped``: rerun was imported by the recording process during the run
    (:mod:`tracking.cli.recorder`), so ``recording`` is only the wait for it after the run; ``rerun_import`` is that
    import, ``recording_forked`` the flag.
    """
    if rec_info is None:
        recording = 0.0
    else:
        recording = rec_info.wall_time + (0.0 if overlapped else rec_info.import_time)
    out = {"startup": startup, "measurement": result.measurement_wall_time, "filter": result.filter_wall_time,
           "other": max(run_wall - result.measurement_wall_time - result.filter_wall_time, 0.0),
           "recording": recording, "total": total,
           "rerun_import": 0.0 if rec_info is None else rec_info.import_time, "recording_forked": bool(overlapped)}
    out["real_time_factor"] = result.duration / total if total > 0 else math.inf
    return out


def check_run_numbers(args) -> None:
    """The numbers of a tracked run that ``run`` and ``mc`` check alike, in this order: ``--seed`` >= 0,
    ``--r-scale`` finite and > 0, ``--trials`` >= 4 when given."""
    if args.seed < 0:
        raise TrackingError(f"--seed must be >= 0, got {args.seed}")
    if not (math.isfinite(args.r_scale) and args.r_scale > 0):
        raise TrackingError(f"--r-scale must be finite and > 0, got {args.r_scale}")
    if args.trials is not None and args.trials < 4:
        raise TrackingError(f"--trials must be >= 4 (the filter's R = (K-1)/(K-3) sigma_w^2), got {args.trials}")


def check_duration(duration, option: str = "--duration") -> None:
    """Refuse a window that is not finite and > 0, or shorter than two steps (one step has no time axis: no rate,
    no real-time factor); None: the whole scenario."""
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise TrackingError(f"{option} must be finite and > 0 s, got {duration}")
    if duration is not None and duration < 2 / RATE_HZ - 1e-9:
        raise TrackingError(f"{option} must be at least two steps, {2 / RATE_HZ:g} s at {RATE_HZ:g} Hz, got "
                            f"{duration:g}")


BYTES_PER_DRAW = 16
"""Bytes per drawn observation in the variance sampling (measured peak 3.4 .. 7.5 x 8 bytes, see cli/bounds.py)."""


def check_trials_memory(trials: int, method: str, option: str = "--trials") -> None:
    """Refuse a K whose one block of draws (one step x K x observations, tracking.studies.variances.sampled_variances)
    would not fit in memory."""
    per_trial = 6 * (method.count("+") + 1) * BYTES_PER_DRAW   # at most 6 observations per method
    check_memory(per_trial * trials, option, trials, largest=max(2, memory_limit() // per_trial))


def _start_time(text: str):
    """``--start``: 'valid' or a non-negative number of seconds."""
    if text == "valid":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be 'valid' or a time in seconds, got {text!r}") from None
    if not (value >= 0 and value == value and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be >= 0 s, got {text!r}")
    return value


def study_config(args, s) -> StudyConfig:
    """The StudyConfig of the validated settings ``s``."""
    return StudyConfig(scenario=s["scenario"], method=s["method"], noise=s["noise"], filter=s["filter"],
                       truth=s["truth"], trials=s["trials"], path=s["path"], duration=args.duration,
                       # outside the method's assumptions no step may be valid: study the bias from t = 0
                       start=0.0 if (args.allow_invalid and args.start == "valid") else args.start,
                       coupling=args.coupling, r_scale=args.r_scale, qrx=args.qrx, aoa1_dt=args.aoa1_dt,
                       dropout=args.dropout,
                       outliers=args.outliers, outlier_sigma=args.outlier_sigma,
                       allow_invalid=args.allow_invalid, seed=args.seed, scenario_overrides=s["overrides"],
                       q_long=args.q_long, q_lat=args.q_lat, q_yaw=args.q_yaw,
                       particles=args.particles)


def _quote(path: str) -> str:
    import shlex
    return shlex.quote(path)


# ---------------------------------------------------------------------------------------------------------------
# viewer


def rerun_executable() -> str | None:
    """The ``rerun`` CLI of this environment (next to the interpreter), else the one on PATH."""
    here = Path(sys.executable).parent / "rerun"
    if here.exists():
        return str(here)
    return shutil.which("rerun")


def spawn_viewer(path, wait: float = 1.5) -> str | None:
    """Open the native viewer on ``path`` in the background; returns a warning instead of failing.

    Without a display (Linux: neither ``DISPLAY`` nor ``WAYLAND_DISPLAY``) the viewer cannot open a window, so it
    is not started. A viewer that exits within ``wait`` seconds with an error is reported too.
    """
    exe = rerun_executable()
    if exe is None:
        return f"the rerun viewer is not installed; open the recording elsewhere with: rerun {path}"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return f"no display (DISPLAY and WAYLAND_DISPLAY are unset): not opening the viewer; open it with: " \
               f"rerun {path}"
    try:
        proc = subprocess.Popen([exe, str(path)], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, start_new_session=True)
    except OSError as exc:
        return f"cannot start the viewer ({exc.strerror}); open it with: rerun {path}"
    try:
        rc = proc.wait(timeout=wait)
    except subprocess.TimeoutExpired:
        return None     # still running: the window is up
    err = (proc.stderr.read() or b"").decode(errors="replace").strip().splitlines()
    if rc != 0:
        last = err[-1] if err else f"exit status {rc}"
        return f"the viewer exited at once ({last[:200]}); open it with: rerun {path}"
    return None
