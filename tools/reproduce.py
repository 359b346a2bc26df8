"""Numbers reproduced on another machine: the comparison the golden outputs and the shipped tables are held to.

Bit-for-bit identity is a promise *within one machine* (serial ≡ Dask, resume, chunk sizes; see
``docs/RELIABILITY.md``). Across machines it cannot be: numpy and OpenBLAS choose their kernels per processor
(AVX2 vs AVX-512 sums, fused multiply-adds), which moves results by a few ulp and, through a filter's 1201 steps,
by ~1e-14 relative. Numbers recorded on one machine are therefore compared on another to the relative tolerance
:data:`CROSS_MACHINE_RTOL` = 1e-9: five orders of magnitude above those differences and far below any physics
(the smallest physical effect the tests resolve, a 0.03 % bound change of 002, is 3e-4).

The rule: each number is within ``rtol`` of the largest magnitude among the numbers it is listed with (its
array in a JSON document, its column in a CSV table); a lone number within ``rtol`` of itself; NaN equals NaN;
strings, booleans, integers and ``None`` are compared exactly. Used by ``tests/golden/test_golden.py`` and by the
``--check`` of ``tools/make_counter_tables.py``, ``make_scenario_tables.py`` and ``make_qrx_table.py``.
"""

from __future__ import annotations

import math
import re

import numpy as np

CROSS_MACHINE_RTOL = 1e-9
"""Relative tolerance of a number reproduced on another processor (module docstring)."""

_NUMBER = re.compile(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|[-+]?(?:nan|inf)\b", re.IGNORECASE)


def _is_number(x) -> bool:
    return isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, (bool, np.bool_))


def _numeric_leaves(x) -> bool:
    """True for a (nested) list of numbers only, at least one of them a float (an array to compare as one)."""
    if isinstance(x, (list, tuple)):
        return len(x) > 0 and all(_numeric_leaves(v) if isinstance(v, (list, tuple)) else _is_number(v) for v in x)
    return False


def _array_problems(expected: np.ndarray, actual: np.ndarray, rtol: float, where: str) -> list[str]:
    if expected.shape != actual.shape:
        return [f"{where}: shape {actual.shape} != {expected.shape}"]
    finite = np.isfinite(expected)
    scale = float(np.max(np.abs(expected[finite]))) if finite.any() else 0.0
    same_nonfinite = np.where(finite, True, (expected == actual) | (np.isnan(expected) & np.isnan(actual)))
    close = np.where(finite, np.abs(actual - expected) <= rtol * scale, same_nonfinite)
    if close.all():
        return []
    bad = np.argwhere(~close)
    out = []
    for idx in bad[:3]:
        i = tuple(int(k) for k in idx)
        out.append(f"{where}{list(i)}: {actual[i]!r} != {expected[i]!r} (rtol {rtol:g} of {scale:.6g})")
    if len(bad) > 3:
        out.append(f"{where}: {len(bad)} numbers differ")
    return out


def differences(expected, actual, rtol: float = CROSS_MACHINE_RTOL, where: str = "") -> list[str]:
    """Where ``actual`` differs from ``expected`` beyond the cross-machine rule (module docstring); [] if nowhere.

    ``expected`` and ``actual`` are JSON-like documents (dicts, lists, numbers, strings, booleans, None) or arrays.
    """
    if isinstance(expected, np.ndarray) or isinstance(actual, np.ndarray):
        return _array_problems(np.asarray(expected, float), np.asarray(actual, float), rtol, where)
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = [f"{where}.{k}: missing" for k in expected if k not in actual]
        out += [f"{where}.{k}: unexpected" for k in actual if k not in expected]
        for k in expected:
            if k in actual:
                out += differences(expected[k], actual[k], rtol, f"{where}.{k}")
        return out
    if _numeric_leaves(expected) and _numeric_leaves(actual):
        try:
            e, a = np.asarray(expected, float), np.asarray(actual, float)
        except ValueError:                                    # ragged: compare element by element
            pass
        else:
            if e.dtype == float and e.ndim >= 1:
                return _array_problems(e, a, rtol, where)
    if isinstance(expected, (list, tuple)) and isinstance(actual, (list, tuple)):
        if len(expected) != len(actual):
            return [f"{where}: length {len(actual)} != {len(expected)}"]
        out = []
        for i, (e, a) in enumerate(zip(expected, actual)):
            out += differences(e, a, rtol, f"{where}[{i}]")
            if len(out) > 5:
                break
        return out
    if isinstance(expected, float) and _is_number(actual):
        if math.isnan(expected):
            return [] if math.isnan(actual) else [f"{where}: {actual!r} != nan"]
        if abs(actual - expected) <= rtol * abs(expected) or actual == expected:
            return []
        return [f"{where}: {actual!r} != {expected!r} (rtol {rtol:g})"]
    if type(expected) is not type(actual) or expected != actual:
        return [f"{where}: {actual!r} != {expected!r}"]
    return []


def _row_numbers(line: str) -> list[float] | None:
    """The fields of a CSV data row as numbers, or None if the line is not one."""
    fields = line.split(",")
    try:
        return [float(f) for f in fields]
    except ValueError:
        return None


def text_differences(expected: str, actual: str, rtol: float = CROSS_MACHINE_RTOL) -> list[str]:
    """Where two CSV tables with comment lines differ beyond the cross-machine rule; [] if nowhere.

    Data rows (every comma-separated field a number) are compared column by column (:func:`differences` on each
    column); in any other line the text between numbers must be equal and each number within ``rtol`` of itself.
    """
    e_lines, a_lines = expected.splitlines(), actual.splitlines()
    if len(e_lines) != len(a_lines):
        return [f"{len(a_lines)} lines != {len(e_lines)}"]
    out: list[str] = []
    e_rows, a_rows = [], []
    for i, (e, a) in enumerate(zip(e_lines, a_lines)):
        er, ar = _row_numbers(e), _row_numbers(a)
        if er is not None and ar is not None and len(er) == len(ar):
            e_rows.append(er)
            a_rows.append(ar)
            continue
        if _NUMBER.sub("#", e) != _NUMBER.sub("#", a):
            out.append(f"line {i + 1}: {a!r} != {e!r}")
            continue
        en = [float(m) for m in _NUMBER.findall(e)]
        an = [float(m) for m in _NUMBER.findall(a)]
        for k, (x, y) in enumerate(zip(en, an)):
            out += differences(x, y, rtol, f"line {i + 1}, number {k + 1}")
    if e_rows:
        try:
            E, A = np.array(e_rows, float), np.array(a_rows, float)
        except ValueError:
            return out + ["data rows of unequal length"]
        if E.shape != A.shape:
            return out + [f"data rows {A.shape} != {E.shape}"]
        for j in range(E.shape[1]):
            out += _array_problems(E[:, j], A[:, j], rtol, f"column {j + 1}")
    return out
