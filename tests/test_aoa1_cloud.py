"""tools/aoa1_cloud.py: the AoA1 study of the cloud particle filter registers it for one study only and reports the
numbers of docs/TRACKERS.md ("What was tried for AoA1: a particle filter that carries its cloud")."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from tracking import filter_names

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("aoa1_cloud", ROOT / "tools" / "aoa1_cloud.py")
tool = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(tool)


def test_a_short_study_reports_finite_numbers_and_unregisters():
    out = tool.study("join", 2, 0, tool.NAME, 100, 0.1, 0.1)
    assert np.isfinite(out["anees"]) and np.isfinite(out["anis"]) and out["per_run"].shape == (2,)
    assert out["interval"][0] < out["interval"][1] and out["cpu"] > 0
    assert tool.NAME not in filter_names()
    ekf = tool.study("join", 2, 0, "ekf", 100, 0.0, 0.1)
    assert ekf["anees"] != out["anees"]
