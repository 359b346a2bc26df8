"""The console script gives the BLAS thread pools one thread unless the environment sets them (tracking.cli), before
numpy is imported, so that the setting takes effect."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

PROBE = """
import os, sys
import tracking.cli as cli
before = "numpy" in sys.modules
sys.argv = ["vlp-track", "--version"]
try:
    cli.entry()
except SystemExit:
    pass
print(before, *(os.environ.get(k) for k in cli.BLAS_THREAD_VARIABLES))
"""


def probe(**env) -> list[str]:
    base = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS",
                                                             "MKL_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env={**base, **env},
                         timeout=60)
    assert out.returncode == 0, out.stderr
    return out.stdout.split()[-4:]


def test_the_console_script_sets_one_blas_thread_before_numpy():
    assert probe() == ["False", "1", "1", "1"]


@pytest.mark.parametrize("name", ["OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"])
def test_a_thread_count_the_user_set_is_kept(name):
    values = probe(**{name: "2"})
    assert values[0] == "False"
    assert dict(zip(("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"), values[1:]))[name] == "2"
