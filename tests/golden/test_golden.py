"""The CLI's numbers are reproduced bit for bit (``make_golden.py`` recorded them before the core was reorganised)."""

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


def _diff(expected, actual, where="") -> list[str]:
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = [f"{where}.{k}: missing" for k in expected if k not in actual]
        out += [f"{where}.{k}: unexpected" for k in actual if k not in expected]
        for k in expected:
            if k in actual:
                out += _diff(expected[k], actual[k], f"{where}.{k}")
        return out
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{where}: length {len(actual)} != {len(expected)}"]
        out = []
        for i, (e, a) in enumerate(zip(expected, actual)):
            out += _diff(e, a, f"{where}[{i}]")
            if len(out) > 5:
                break
        return out
    return [] if expected == actual else [f"{where}: {actual!r} != {expected!r}"]


@pytest.mark.parametrize("name", sorted(make_golden.CASES))
def test_golden_output(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with gzip.open(HERE / "data" / f"{name}.json.gz", "rt") as fh:
        expected = json.load(fh)
    actual = json.loads(json.dumps(make_golden.run_case(make_golden.CASES[name]), sort_keys=True))
    problems = _diff(expected, actual)
    assert not problems, f"vlp-track {' '.join(make_golden.CASES[name])}: " + "; ".join(problems[:6])
