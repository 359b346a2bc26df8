"""The CLI's numbers are reproduced (``make_golden.py`` recorded them before the core was reorganised).

On the machine that recorded them the JSON is identical; on another processor numpy's and OpenBLAS's kernels move
floats by a few ulp, so numbers are compared to the cross-machine rule of ``tools/reproduce.py`` (relative 1e-9),
and strings, integers and booleans exactly; ``make_golden.LOOSER`` names the two cases (keys) held to a looser
tolerance on another processor, each with its measured reason."""

from __future__ import annotations

import gzip
import importlib.util
import json
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("make_golden", HERE / "make_golden.py")
make_golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_golden)


@pytest.mark.parametrize("name", sorted(make_golden.CASES))
def test_golden_output(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with gzip.open(HERE / "data" / f"{name}.json.gz", "rt") as fh:
        expected = json.load(fh)
    actual = json.loads(json.dumps(make_golden.run_case(make_golden.CASES[name]), sort_keys=True))
    actual = {k: v for k, v in actual.items() if k in expected or k not in make_golden.ADDED_KEYS}
    problems = make_golden.compare(name, expected, actual)
    assert not problems, f"vlp-track {' '.join(make_golden.CASES[name])}: " + "; ".join(problems[:6])
