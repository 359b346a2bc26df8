"""Exceptions of the ``scenarios`` package and the validation helpers that raise them.

Every error is a :class:`ScenarioError` (a ``ValueError``) whose message names the parameter, its value and the
valid range, so the CLI can print it as one line.
"""

from __future__ import annotations

import math

import numpy as np


class ScenarioError(ValueError):
    """Bad input to a scenario, a kinematic model or the registry (names the parameter, value and valid range)."""


def _real(name: str, value) -> float:
    """``value`` as a float; strings ('1.5' would pass ``float``), booleans, complex numbers and None are refused."""
    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise ScenarioError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name} must be a real number, got {value!r}") from None


def require_positive(name: str, value, *, allow_zero: bool = False) -> float:
    """Return ``value`` as a float, raising :class:`ScenarioError` unless it is finite and > 0 (>= 0 if allowed)."""
    v = _real(name, value)
    if not math.isfinite(v) or (v < 0 if allow_zero else v <= 0):
        bound = ">= 0" if allow_zero else "> 0"
        raise ScenarioError(f"{name} must be finite and {bound}, got {value!r}")
    return v


def require_finite(name: str, value) -> float:
    """Return ``value`` as a float, raising :class:`ScenarioError` if it is not a finite real number."""
    v = _real(name, value)
    if not math.isfinite(v):
        raise ScenarioError(f"{name} must be finite, got {value!r}")
    return v


def require_range(name: str, value, lo: float, hi: float, *, open_lo: bool = False, open_hi: bool = False) -> float:
    """Return ``value`` as a float, raising :class:`ScenarioError` unless it lies in the interval lo..hi."""
    v = require_finite(name, value)
    below = v <= lo if open_lo else v < lo
    above = v >= hi if open_hi else v > hi
    if below or above:
        interval = f"{'(' if open_lo else '['}{lo}, {hi}{')' if open_hi else ']'}"
        raise ScenarioError(f"{name} must lie in {interval}, got {value!r}")
    return v


def require_array_finite(name: str, value) -> np.ndarray:
    """Return ``value`` as a float array, raising :class:`ScenarioError` if any element is NaN or inf."""
    if isinstance(value, (str, bytes)):
        raise ScenarioError(f"{name} must be an array of real numbers, got the string {value!r}")
    try:
        raw = np.asarray(value)
        if raw.dtype.kind not in "biuf":
            raise TypeError
        arr = np.asarray(raw, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{name} must be a rectangular array of real numbers, got {value!r}") from None
    if not np.all(np.isfinite(arr)):
        raise ScenarioError(f"{name} must be finite (no NaN or inf)")
    return arr
