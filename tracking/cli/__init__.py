"""The ``vlp-track`` command line: one module per subcommand (``add_parser(subparsers)``, ``run(args) -> int``)."""

from tracking.cli.main import build_parser, entry, main

__all__ = ["build_parser", "entry", "main"]
