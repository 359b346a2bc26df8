"""tools/aoa1_linearisation.py: its ``ekf`` variant is the registered EKF, so what the other variants change is only
the linearisation point (docs/TRACKERS.md, "What was tried for AoA1")."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from tracking import filter_names

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("aoa1_linearisation", ROOT / "tools" / "aoa1_linearisation.py")
tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tool)


def test_the_ekf_variant_is_the_registered_ekf_and_the_truth_point_is_not():
    res = tool.measure("join", 0, 1, ["ekf", "oracle"])
    ekf, registered, oracle = res["ekf"].per_step, res["EKF (registered)"].per_step, res["oracle"].per_step
    assert np.allclose(ekf, registered, rtol=1e-9, atol=0.0, equal_nan=True)
    assert not np.allclose(oracle, registered, rtol=1e-3, equal_nan=True)
    assert not any(name.startswith("lin_") for name in filter_names())           # unregistered after use
