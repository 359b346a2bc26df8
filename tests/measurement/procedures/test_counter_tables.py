"""The shipped quantisation tables of the phase counter (measurement/data/counter_quantisation_*.csv) equal a
fresh computation (to the cross-machine rule of tools/reproduce.py; bit for bit on the machine that made them), and
are used only for their own design."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

from measurement.presets import vehicle_preset
from measurement.procedures import counter_fast as cf
from measurement.procedures.counter_design import PhaseCounterDesign
from tools.reproduce import differences

ROOT = Path(__file__).resolve().parents[3]


def test_table_regenerates_equal():
    """tools/make_counter_tables.py --check: the shipped files are what the script writes today (~0.5 s)."""
    out = subprocess.run([sys.executable, str(ROOT / "tools" / "make_counter_tables.py"), "--check"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stdout + out.stderr


def test_shipped_values_are_the_computed_ones():
    for noise in ("low", "high"):
        design = PhaseCounterDesign.for_params(vehicle_preset(noise))
        shipped = cf.read_quantisation_table(design)
        assert shipped is not None, f"no shipped table for the {noise}-noise design"
        _, G, S0 = cf.quantisation_values(design)
        assert not differences(G, shipped[0]) and not differences(float(S0), shipped[1])
        # and the count variance the procedure uses is the same through the table or the direct sum
        sigma = np.geomspace(1e-4, 30.0, 50)
        delta = np.linspace(0, 1, 50)
        via_table = cf.count_variance(design, sigma, delta)[0]
        exact = cf.count_variance(design, sigma, delta, exact_g=True)[0]
        assert np.allclose(via_table, exact, rtol=1e-5, atol=1e-9)


def test_another_design_has_no_table_and_is_computed():
    design = dataclasses.replace(PhaseCounterDesign(), vernier=61)
    assert cf.quantisation_table_name(design) != cf.quantisation_table_name(PhaseCounterDesign())
    assert cf.read_quantisation_table(design) is None
    sigma = np.geomspace(1e-4, 30.0, 40)
    via_table = cf.count_variance(design, sigma, 0.25)[0]
    exact = cf.count_variance(design, sigma, 0.25, exact_g=True)[0]
    assert np.allclose(via_table, exact, rtol=1e-5, atol=1e-9)


def test_rtof_process_does_not_compute_the_table():
    """A process that draws RToF measurements reads the shipped table: quantisation_values is never called."""
    code = ("import numpy as np\n"
            "from measurement.procedures import counter_fast as cf\n"
            "def boom(*a): raise SystemExit('computed')\n"
            "cf.quantisation_values = boom\n"
            "from measurement.presets import vehicle_preset\n"
            "from measurement.procedures.counter_design import PhaseCounterDesign\n"
            "d = PhaseCounterDesign.for_params(vehicle_preset('low'))\n"
            "print(float(cf.count_variance(d, 0.01, 0.3)[0]))\n")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=120,
                         env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert out.returncode == 0, out.stdout + out.stderr
    assert float(out.stdout) > 0
