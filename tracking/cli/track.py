"""``vlp-track track``: a tracker on a measurement table — the summary, recording and ``--json`` of ``vlp-track run``.

``--measurements FILE`` is a table in the format of docs/MEASUREMENTS.md (``.csv``, or ``.parquet`` with pyarrow),
for example one written by ``vlp-track run --measurements-out FILE``; on such a file the estimates (RMSE, ANIS, ...)
are the run's to rounding (:mod:`tracking.studies.track`). ``--method`` names the method whose observations the
file holds (it must match the file's ``method``); ``--filter`` defaults to the run's filter, else ``ekf``.

Without truth columns the table prints NaN (``n/a``) for RMSE, NEES and the bounds, and only the truth-free checks
apply: the NIS against its χ² interval and the whiteness test of the innovations (JSON ``whiteness``: lags, rho, bound,
pairs, passed). The JSON keys are ``vlp-track run``'s. A file that cannot be used — missing, a missing column, a
value that is not a number, time going backwards, a step off the file's rate, a variance ≤ 0 — is one line on
stderr naming the file, the column and the row, and exit status 2; so is a robot method (its R is re-evaluated at
the filter's own prediction, not a column of the measurements).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from tracking.cli.choices import choice, filter_help, method_help
from tracking.cli.clock import process_start_time
from tracking.cli.options import command_parser
from tracking.cli.recorder import add_n_sigma_option, add_recording_options, recorded, recording_output
from tracking.cli.run import spawn_viewer, wall_split
from tracking.cli.run_summary import CONFIDENCE, consistency, summary_json, summary_table
from tracking.errors import TrackingError
from tracking.filters.registry import filter_names
from tracking.io import atomic_write_json, check_distinct, check_writable
from tracking.studies.track import track

DEFAULT_RRD = "vlp-track-track.rrd"


def add_parser(sub):
    p = command_parser(sub, "track",
                       "Track the measurements of a table (t, one column per observation, its variance, optional "
                       "truth; docs/MEASUREMENTS.md) with a registered filter, and print the summary of vlp-track "
                       "run: RMSE and NEES where the table has the truth, NIS and the whiteness of the innovations "
                       "(no truth needed) against their intervals.")
    p.add_argument("--measurements", required=True, metavar="FILE",
                   help="the measurement table: FILE.csv or FILE.parquet (vlp-track run --measurements-out writes one)")
    p.add_argument("--method", required=True, metavar="M", help=method_help() + "; must match the file's")
    p.add_argument("--filter", default=None, metavar="F",
                   help=filter_help() + " (default: the filter of the run that wrote the file, else ekf)")
    p.add_argument("--json", default=None, metavar="PATH", help="write the summary as JSON (vlp-track run's keys)")
    add_recording_options(p, DEFAULT_RRD, "also open the native rerun viewer on the recording")
    add_n_sigma_option(p)
    p.set_defaults(func=run)
    return p


def validate(args) -> dict:
    """Check the options before any work; returns the settings. Raises TrackingError."""
    if args.filter is not None:
        choice("--filter", args.filter, filter_names())
    path = Path(args.measurements)
    if not path.is_file():
        what = "is not a regular file" if path.exists() else "no such file"
        raise TrackingError(f"--measurements {args.measurements!r}: {what}")
    rrd = recording_output(args, DEFAULT_RRD)
    if args.json is not None:
        check_writable(args.json, "--json")
    check_distinct({"--measurements": args.measurements, "--rrd": rrd, "--json": args.json})
    return {"rrd": rrd}


def run(args) -> int:
    started = process_start_time()
    startup = max(time.time() - started, 0.0)
    s = validate(args)
    done = recorded(args, s, lambda: track(args.measurements, args.method, args.filter), without_truth=True)
    result, run_wall, rec_info = done.result, done.run_wall, done.recording
    cons = consistency(result, CONFIDENCE)
    clock = wall_split(startup, max(time.time() - started, startup), run_wall, result, rec_info,
                       overlapped=done.forked)
    table = summary_table(result, cons, run_wall, rec_info, clock).split("\n")
    c = result.config
    truth = "truth in the file" if np.isfinite(result.nees).any() else "no truth: the truth-free checks only"
    print(f"vlp-track track: {args.measurements} method={c.method} filter={c.filter} ({truth})")
    print("\n".join(table[1:]))
    if rec_info is not None:
        print(f"recording: {rec_info.path.resolve()}")
    if args.json is not None:
        doc = summary_json(result, cons, run_wall, rec_info, clock)
        doc["measurements"] = str(args.measurements)
        atomic_write_json(args.json, doc)
        print(f"wrote {args.json}")
    if args.spawn and rec_info is not None:
        warning = spawn_viewer(rec_info.path)
        if warning:
            print(f"vlp-track track: warning: {warning}")
    return 0
