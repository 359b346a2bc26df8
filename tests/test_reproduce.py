"""The cross-machine rule of tools/reproduce.py, on the shipped numbers themselves: every golden output and every
shipped table still compares equal when each of its floats moves by a few ulp (what another processor's kernels
do), and a change of 1e-6 anywhere is caught."""

from __future__ import annotations

import gzip
import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

from tools.reproduce import CROSS_MACHINE_RTOL, differences, text_differences

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = sorted((ROOT / "tests" / "golden" / "data").glob("*.json.gz"))
CSV_TABLES = sorted((ROOT / "measurement" / "data").glob("*.csv"))
NPY_TABLES = sorted((ROOT / "scenarios" / "data").glob("trajectory_*.npy"))
ULPS = 4

_spec = importlib.util.spec_from_file_location("make_golden", ROOT / "tests" / "golden" / "make_golden.py")
make_golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(make_golden)


def _nudge(x: float, k: int) -> float:
    """x moved by ULPS units in the last place, up or down by the parity of k."""
    for _ in range(ULPS):
        x = float(np.nextafter(x, np.inf if k % 2 else -np.inf))
    return x


def _perturb(doc, counter):
    """A copy of a JSON document with every finite float moved by a few ulp."""
    if isinstance(doc, dict):
        return {k: _perturb(v, counter) for k, v in doc.items()}
    if isinstance(doc, list):
        return [_perturb(v, counter) for v in doc]
    if isinstance(doc, float) and np.isfinite(doc) and doc != 0.0:
        counter[0] += 1
        return _nudge(doc, counter[0])
    return doc


def _float_paths(doc, path=()):
    """Paths of every finite non-zero float of a document, with its value."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _float_paths(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _float_paths(v, (*path, i))
    elif isinstance(doc, float) and np.isfinite(doc) and doc != 0.0:
        yield path, doc


def _set(doc, path, value):
    for p in path[:-1]:
        doc = doc[p]
    doc[path[-1]] = value


def _load(path: Path):
    with gzip.open(path, "rt") as fh:
        return json.load(fh)


def test_there_is_something_to_check():
    assert len(GOLDEN) >= 10 and CSV_TABLES and NPY_TABLES


@pytest.mark.parametrize("path", GOLDEN, ids=lambda p: p.name.split(".")[0])
def test_golden_output_survives_a_few_ulp_and_catches_1e6(path):
    name = path.name.split(".")[0]
    doc = _load(path)
    counter = [0]
    assert not make_golden.compare(name, doc, _perturb(doc, counter))
    assert counter[0] > 0
    rtol, keys = make_golden.LOOSER.get(name, (CROSS_MACHINE_RTOL, None))
    floats = list(_float_paths(doc))
    # the largest float of the document and one from the middle: a relative change of 1e-6 (of ten times a
    # looser case's tolerance) is reported
    for where, value in (max(floats, key=lambda f: abs(f[1])), floats[len(floats) // 2]):
        step = 1e-6 if keys is not None and where[0] not in keys else max(1e-6, 10 * rtol)
        changed = _load(path)
        _set(changed, where, value * (1 + step))
        assert make_golden.compare(name, doc, changed), f"a {step:g} change at {where} went unnoticed"


def test_looser_cases_are_few_and_exist():
    assert set(make_golden.LOOSER) <= set(make_golden.CASES) and len(make_golden.LOOSER) <= 2
    assert all(rtol <= 1e-5 for rtol, _ in make_golden.LOOSER.values())


def test_non_numbers_are_exact():
    doc = {"method": "rtof", "steps": 1201, "diverged": False, "x": [1.0, 2.0], "none": None}
    assert not differences(doc, json.loads(json.dumps(doc)))
    for key, other in (("method", "pdoa"), ("steps", 1202), ("diverged", True), ("none", 0.0)):
        assert differences(doc, {**doc, key: other}), key
    assert differences(doc, {**doc, "x": [1.0, 2.0, 3.0]})
    assert differences({"a": 1.0}, {"a": 1.0, "b": 2.0})
    assert not differences([float("nan"), 1.0], [float("nan"), 1.0])
    assert differences([float("nan"), 1.0], [0.0, 1.0])


def test_array_tolerance_is_relative_to_the_array_scale():
    e = np.array([1.0, 1e-12, 0.0])
    assert not differences(e, e + np.array([0.0, 5e-10, 5e-10]))   # below 1e-9 of the largest entry
    assert differences(e, e + np.array([0.0, 0.0, 2e-9]))
    assert CROSS_MACHINE_RTOL == 1e-9


def _perturb_text(text: str) -> str:
    counter = [0]

    def nudge(m):
        x = float(m.group(0))
        if x == 0.0 or not np.isfinite(x):
            return m.group(0)
        counter[0] += 1
        return repr(_nudge(x, counter[0]))

    # numbers with a fractional part or an exponent (knots like -9.99 are inputs, and stay as printed)
    return re.sub(r"-?\d+\.\d+e[-+]\d+|-?\d+\.\d{6,}", nudge, text)


@pytest.mark.parametrize("path", CSV_TABLES, ids=lambda p: p.name)
def test_shipped_csv_table_survives_a_few_ulp_and_catches_1e6(path):
    text = path.read_text()
    nudged = _perturb_text(text)
    assert nudged != text
    assert not text_differences(text, nudged)
    lines = text.splitlines()
    row = next(i for i, line in enumerate(lines) if line and line[0] in "-0123456789" and "," in line)
    fields = lines[row].split(",")
    j = max(range(1, len(fields)), key=lambda k: abs(float(fields[k])))
    fields[j] = repr(float(fields[j]) * (1 + 1e-6))
    changed = "\n".join([*lines[:row], ",".join(fields), *lines[row + 1:]]) + "\n"
    assert text_differences(text, changed)
    assert text_differences(text, text.replace("#", "# edited", 1))


@pytest.mark.parametrize("path", NPY_TABLES, ids=lambda p: p.name)
def test_shipped_trajectory_table_survives_a_few_ulp_and_catches_1e6(path):
    states = np.load(path, allow_pickle=False)
    nudged = states.copy()
    for _ in range(ULPS):
        nudged = np.nextafter(nudged, np.where(np.arange(nudged.size).reshape(nudged.shape) % 2, np.inf, -np.inf))
    assert not np.array_equal(nudged, states)
    assert not differences(states, nudged)
    changed = states.copy()
    i = np.unravel_index(np.argmax(np.abs(states)), states.shape)
    changed[i] *= 1 + 1e-6
    assert differences(states, changed)
