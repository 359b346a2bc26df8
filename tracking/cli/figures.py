"""``vlp-track figures --out DIR [--quick] [--only NAME ...] [--json PATH]``: every reproduced seed figure.

Writes one PNG per figure of :data:`tracking.views.figures.catalogue.FIGURES` (000 Figs. 4-6, 001 Figs. 4.1-4.6, 002
Figs. 2-6 and
the tracking figures), plus ``captions.md`` and ``index.json`` in DIR. Each figure is computed by vlp-track itself;
its caption (in the image and in captions.md) names the seed figure, its set-up and where our numbers differ.

``--json PATH`` keys: ``out`` (the directory), ``quick``, ``figures`` (list of ``{name, file, seed_figure, caption,
notes, seconds}``), ``skipped`` (list of ``{name, reason}``) and ``wall_time_s``.

Bad input — an unknown ``--only`` name (the valid ones are listed), an output directory that cannot be created or
written, an unwritable ``--json`` path — is one line on stderr and exit status 2, checked before any computation,
so nothing is written. Files are written atomically (temporary name, then rename).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from tracking.cli.options import command_parser
from tracking.errors import TrackingError
from tracking.io import atomic_write_json, check_writable, check_writable_dir
from tracking.views.figures.catalogue import check_names, figure_names, make_all


def add_parser(sub) -> argparse.ArgumentParser:

    p = command_parser(sub, "figures",
                       "Recompute the figures of the three seeds (000 Figs. 4-6: per-step sqrt(CRLB) of each vehicle "
                       "method; 001 Figs. 4.1, 4.3-4.6: SIMO RSS bounds and the MLE; 002 Figs. 2-6: RSS ranging with "
                       "received-signal shot noise) and the tracking figures (RMSE vs sqrt(PCRLB) vs sqrt(CRLB), NEES "
                       "with chi-square bounds), write them as PNG files with a caption saying which seed figure each "
                       "reproduces, its set-up and where our numbers differ, and list them in captions.md and "
                       "index.json.")
    p.add_argument("--out", required=True, metavar="DIR",
                   help="output directory (created if needed; must be writable, checked before any work)")
    p.add_argument("--quick", action="store_true",
                   help="fewer trials, grid points, Monte Carlo draws and runs (seconds instead of minutes)")
    p.add_argument("--only", nargs="+", metavar="NAME", default=None,
                   help=f"make only these figures; names: {', '.join(figure_names())}")
    p.add_argument("--json", metavar="PATH", default=None,
                   help="write the list of figures (name, file, seed figure, caption, notes, seconds) as JSON")
    p.set_defaults(func=run)
    return p


def run(args) -> int:

    names = check_names(args.only)                   # unknown names: error before anything is created
    if not str(args.out).strip():
        raise TrackingError("--out must be a directory path, got ''")
    if args.json is not None and not str(args.json).strip():
        raise TrackingError("--json must be a file path, got ''")
    # deepest first; lexists: a name too long or a loop of symlinks is reported by check_writable_dir, not here
    created = [d for d in (Path(args.out), *Path(args.out).parents) if not os.path.lexists(d)]
    try:
        out = check_writable_dir(args.out, "--out directory")
        # after --out exists, so that a --json path inside it is accepted
        json_path = check_writable(args.json, "--json") if args.json is not None else None
        if json_path is not None and Path(args.json).resolve().parent == out.resolve() and (
                json_path.name in ("index.json", "captions.md") or json_path.suffix == ".png"):
            raise TrackingError(f"--json {args.json!r} would overwrite a file that figures writes in --out")
    except ValueError:
        for d in created:                            # leave nothing behind: the directories made for --out
            try:
                d.rmdir()
            except OSError:
                break                                # not made (the check failed first), or not empty
        raise
    start = time.perf_counter()
    written = make_all(out, quick=args.quick, only=names, log=print)
    wall = time.perf_counter() - start
    print(f"{len(written)} figures in {out} ({wall:.1f} s); captions in {out / 'captions.md'}")
    if json_path is not None:

        index = json.loads((out / "index.json").read_text())
        atomic_write_json(json_path, {"out": str(out), "quick": bool(args.quick), "figures": index["figures"],
                                      "skipped": index["skipped"], "wall_time_s": wall})
        print(f"wrote {json_path}")
    return 0
