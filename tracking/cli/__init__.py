"""The ``vlp-track`` command line: one module per subcommand (``add_parser(subparsers)``, ``run(args) -> int``).

:func:`entry` is the console script. Before anything imports numpy it gives the BLAS and OpenMP thread pools one
thread each, unless the environment already sets them: the command's linear algebra is on small matrices (6 × 6
states, AoA1's 66 × 66 delayed state, stacks of a Monte Carlo chunk), where OpenBLAS's extra threads spin instead of
working. Measured on this 2-core machine: ``eigvalsh`` of a 66 × 66 matrix 8 ms of CPU with the default 2 threads
against 0.12 ms with one; ``vlp-track mc --scenario join --method aoa1 --aoa1-dt 0.1 --filter iekf --runs 30``
2.15 s of user CPU against 1.54 s (wall 1.94 s against 1.64 s). A local Dask cluster's workers inherit the setting.
:func:`main` and :func:`build_parser` (``tracking.cli.commands``) are imported on first use, so that the console script
sets the threads first.
"""

from __future__ import annotations

import importlib
import os

__all__ = ["BLAS_THREAD_VARIABLES", "build_parser", "entry", "main"]

BLAS_THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""The thread-pool sizes :func:`entry` sets to 1 where the environment does not set them."""


def entry() -> None:
    """The ``vlp-track`` console script: one BLAS thread unless the environment says otherwise (module docstring),
    then :func:`tracking.cli.commands.entry`."""
    for name in BLAS_THREAD_VARIABLES:
        os.environ.setdefault(name, "1")
    importlib.import_module("tracking.cli.commands").entry()


def __getattr__(name: str):
    if name in ("build_parser", "main"):
        return getattr(importlib.import_module("tracking.cli.commands"), name)
    raise AttributeError(f"module 'tracking.cli' has no attribute {name!r}")
