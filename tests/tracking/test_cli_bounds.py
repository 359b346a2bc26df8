"""``vlp-track bounds``: the JSON and the summary carry the bounds of the estimable parameters where the FIM is
singular (AoA1 in ``platoon``: x11 a number, y11 null), and nothing changes where it has full rank."""

from __future__ import annotations

import json

import numpy as np

import scenarios
from tracking import cli
from tracking.studies.bounds import bound_sweep


def test_bounds_json_and_summary_for_a_singular_fim(tmp_path, capsys):
    path = tmp_path / "b.json"
    assert cli.main(["bounds", "--scenario", "platoon", "--method", "aoa1", "--noise", "high", "--trials", "5",
                     "--json", str(path)]) == 0
    out = capsys.readouterr().out
    doc = json.loads(path.read_text())
    x = np.array([np.nan if v is None else v for v in doc["sqrt_crlb_x11"]])
    assert all(v is None for v in doc["sqrt_crlb_y11"])
    assert not any(doc["valid"])
    singular = np.array(doc["reason"]) == "singular Fisher information"
    assert np.isfinite(x).sum() > 0.5 * singular.sum()
    assert np.all(singular[np.isfinite(x)]) and np.all(x[np.isfinite(x)] > 0)
    sweep = bound_sweep(scenarios.get("platoon"), "aoa1", "high", trials=5)
    np.testing.assert_array_equal(x, sweep.sqrt_crlb_x11)
    assert "sqrt CRLB y11  unbounded" in out
    assert f"singular FIM at {int(singular.sum())} steps" in out
    assert f"x11 at {int(np.isfinite(x).sum())}, y11 at 0" in out
    line = next(ln for ln in out.splitlines() if ln.strip().startswith("sqrt CRLB x11"))
    assert float(line.split()[3]) == float(f"{100 * np.median(x[np.isfinite(x)]):.3g}")


def test_bounds_summary_full_rank_has_no_singular_line(capsys):
    assert cli.main(["bounds", "--scenario", "join", "--method", "rtof", "--noise", "low", "--trials", "5"]) == 0
    out = capsys.readouterr().out
    assert "singular FIM" not in out and "unbounded" not in out
