"""The ``vlp-track`` command line: ``scenario``, ``bounds``, ``run``, ``mc``, ``figures``.

Every error caused by bad input (a ``ValueError``) is one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from tracking import __version__
from tracking.cli.common import COMMANDS


class OneLineParser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="vlp-track",
        description="Tracking and fusing visible light positioning (VLP) measurements: VLC physics, "
                    "Cramér-Rao bounds, EKF/UKF trackers and their consistency.")
    parser.add_argument("--version", action="version", version=f"vlp-track {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=OneLineParser)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"tracking.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"tracking.cli.{name}":
                raise
            continue
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extras = parser.parse_known_args(argv)
    if extras:
        # name the subcommand whose options were wrong (argparse would blame the top-level parser)
        prog = f"vlp-track {args.command}" if args.command else "vlp-track"
        print(f"{prog}: error: unrecognized arguments: {' '.join(extras)}", file=sys.stderr)
        return 2
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:
        print(f"vlp-track {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # output piped into e.g. `head`: not an error of ours; silence the interpreter's flush at exit
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115
        return 0
    except KeyboardInterrupt:
        print(f"vlp-track {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
