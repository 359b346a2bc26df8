"""The type and range of every :class:`~tracking.studies.config.StudyConfig` field, checked at construction.

A configuration built from Python (a notebook, a script reading its own settings) arrives with whatever types the
caller had: ``"0.9"`` from a text file, ``None`` for a missing value, ``True`` where a number was meant, a numpy
scalar from an array. Each is either taken in its normal form (numpy scalars are numbers, a path-like ``cache_dir``
a string) or refused with a :class:`~tracking.errors.TrackingError` naming the field, its value and what is valid;
never a ``TypeError`` later inside :func:`~tracking.studies.tracked_run.run_study`, and never silently reinterpreted
(a bool is not a number and ``"no"`` is not a bool).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping

import numpy as np

from tracking.errors import TrackingError

__all__ = ["choice", "flag", "integer", "number", "optional_number", "path_text", "positive_sequence",
           "scenario_overrides"]


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 120 else text[:117] + "..."


def _refuse(name: str, valid: str, value):
    raise TrackingError(f"{name} must be {valid}, got {_shown(value)}")


def _is_number(value) -> bool:
    return not isinstance(value, (bool, np.bool_)) and isinstance(value, (int, float, np.integer, np.floating))


def _range_text(lo, hi, lo_open: bool, hi_open: bool) -> str:
    parts = []
    if lo is not None:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi is not None:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    return " and ".join(parts)


def number(name: str, value, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
           hi_open: bool = False, unit: str = "", or_none: bool = False) -> float:
    """``value`` as a float if it is a finite real number (Python or numpy, not a bool or a string) in the range;
    else a TrackingError naming ``name`` and the range (``or_none``: the message says None is valid too)."""
    bound = _range_text(lo, hi, lo_open, hi_open)
    valid = "a finite number" + (f" {bound}" if bound else "") + (f" {unit}" if unit else "") + (
        " or None" if or_none else "")
    if not _is_number(value):
        _refuse(name, valid, value)
    v = float(value)
    if not math.isfinite(v) or (lo is not None and (v < lo or (lo_open and v == lo))) or (
            hi is not None and (v > hi or (hi_open and v == hi))):
        _refuse(name, valid, value)
    return v


def optional_number(name: str, value, lo: float | None = None, hi: float | None = None, *, lo_open: bool = False,
                    hi_open: bool = False, unit: str = "") -> float | None:
    """None, or :func:`number`."""
    if value is None:
        return None
    return number(name, value, lo, hi, lo_open=lo_open, hi_open=hi_open, unit=unit, or_none=True)


def integer(name: str, value, lo: int, hi: int | None = None) -> int:
    """``value`` as an int if it is an integer (Python or numpy, not a bool, not a float) >= ``lo`` (and <= ``hi``
    if given)."""
    if (isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < lo
            or (hi is not None and value > hi)):
        _refuse(name, f"an integer >= {lo}" if hi is None else f"an integer in [{lo}, {hi}]", value)
    return int(value)


def flag(name: str, value) -> bool:
    """``value`` as a bool if it is one (Python or numpy); a string such as ``"no"`` or a number is refused."""
    if not isinstance(value, (bool, np.bool_)):
        _refuse(name, "True or False", value)
    return bool(value)


def choice(name: str, value, valid) -> str:
    """``value`` if it is a string among ``valid``."""
    valid = tuple(valid)
    if not isinstance(value, str) or value not in valid:
        _refuse(name, f"one of {', '.join(map(repr, valid))}", value)
    return value


def path_text(name: str, value) -> str | None:
    """None, or a non-empty path (a string or an ``os.PathLike``) as a string."""
    if value is None:
        return None
    if not isinstance(value, (str, os.PathLike)) or not str(os.fspath(value)).strip():
        _refuse(name, "a directory path (str or os.PathLike) or None", value)
    text = os.fspath(value)
    if isinstance(text, bytes):
        _refuse(name, "a directory path (str or os.PathLike) or None", value)
    return text


def positive_sequence(name: str, value, length: int) -> tuple[float, ...]:
    """``value`` as a tuple of ``length`` finite numbers > 0 (a list, tuple or 1-D array; not a string)."""
    valid = f"a sequence of {length} finite numbers > 0"
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != length:
        _refuse(name, valid, value)
    if not all(_is_number(v) and math.isfinite(float(v)) and float(v) > 0 for v in value):
        _refuse(name, valid, value)
    return tuple(float(v) for v in value)


def scenario_overrides(value) -> tuple:
    """A mapping (as its pairs sorted by name) or pairs of (parameter name, value), as a tuple of pairs; names must
    be strings, values hashable."""
    valid = "a mapping or a sequence of (name, value) pairs with string names"
    if isinstance(value, Mapping):
        value = tuple(sorted(value.items()))
    if isinstance(value, (str, bytes)) or not isinstance(value, (tuple, list)):
        _refuse("scenario_overrides", valid, value)
    pairs = []
    for item in value:
        if not isinstance(item, (tuple, list)) or len(item) != 2 or not isinstance(item[0], str):
            _refuse("scenario_overrides", valid, value)
        pairs.append((item[0], item[1]))
    names = [k for k, _ in pairs]
    if len(set(names)) != len(names):
        _refuse("scenario_overrides", valid + " (each name once)", value)
    try:
        hash(tuple(pairs))          # the config is a key of the variance caches
    except TypeError:
        _refuse("scenario_overrides", valid + " (hashable values)", value)
    return tuple(pairs)
