"""Exceptions of the ``measurement`` package; every one is a ``ValueError`` naming the bad parameter."""

from __future__ import annotations

import math
import warnings

import numpy as np


class MeasurementError(ValueError):
    """Bad input to a measurement-package function (names the parameter, its value and the valid range)."""


class GeometryValidityError(MeasurementError):
    """The geometry lies outside a model's validity (FOV, far field, parallel / constant-heading assumption)."""


class SingularGeometryError(MeasurementError):
    """The Fisher information is rank-deficient or numerically singular: no finite CRLB exists."""


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 200 else text[:197] + "..."


def as_real_array(name: str, value) -> np.ndarray:
    """``value`` as a float array, refusing what ``np.asarray(value, dtype=float)`` would silently mangle or reject
    with an anonymous error: strings, complex numbers (numpy drops the imaginary part), ``None``, ragged nesting.

    Raises
    ------
    MeasurementError
        Naming ``name``: it must be a real number or a rectangular array of real numbers.
    """
    need = "a real number or a rectangular array of real numbers"
    if isinstance(value, (str, bytes)):
        raise MeasurementError(f"{name} must be {need}, got the string {_shown(value)}")
    if value is None:
        raise MeasurementError(f"{name} must be {need}, got None")
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise MeasurementError(f"{name} must be {need}, got {_shown(value)}") from None
    kind = arr.dtype.kind
    if kind in "biuf":
        return np.asarray(arr, dtype=float)
    if kind == "c":
        raise MeasurementError(f"{name} must be real (not complex), got {_shown(value)}")
    if kind == "O":
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                return np.asarray(value, dtype=float)
            except (TypeError, ValueError, Warning):
                pass
    raise MeasurementError(f"{name} must be {need}, got {_shown(value)} (dtype {arr.dtype})")


def require_real(name: str, value) -> float:
    """``value`` as a Python float, refusing strings, complex numbers, ``None``, booleans and arrays of size ≠ 1.

    NaN and inf pass (the caller checks its own range)."""
    if isinstance(value, (bool, np.bool_)):
        raise MeasurementError(f"{name} must be a real number, got the boolean {value!r}")
    arr = as_real_array(name, value)
    if arr.size != 1 or arr.ndim > 1:
        raise MeasurementError(f"{name} must be a real number (a scalar), got shape {arr.shape}")
    return float(arr.reshape(()))


def require_bool(name: str, value) -> bool:
    """``value`` as a bool; only ``True`` / ``False`` (or numpy booleans) are accepted, not ``'no'``, 0 or None."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise MeasurementError(f"{name} must be a bool (True or False), got {_shown(value)} ({type(value).__name__})")


def require_positive(name: str, value, *, allow_zero: bool = False) -> None:
    """Raise :class:`MeasurementError` unless every element of ``value`` is finite and > 0 (>= 0 if allowed)."""
    arr = as_real_array(name, value)
    bad = ~np.isfinite(arr) | ((arr < 0) if allow_zero else (arr <= 0))
    if np.any(bad):
        bound = ">= 0" if allow_zero else "> 0"
        shown = arr if arr.ndim == 0 else arr[bad].ravel()[0]
        raise MeasurementError(f"{name} must be finite and {bound}, got {float(shown)!r}")


def require_positive_fields(obj, names, *, allow_zero: bool = False, unit: str = "") -> None:
    """Raise :class:`MeasurementError` naming the first attribute of ``obj`` among ``names`` that is not a finite
    number > 0 (>= 0 if allowed); ``unit`` (e.g. ``" [Hz]"``) follows the bound in the message. A dataclass's
    ``__post_init__`` check of its scalar fields, value shown as given."""
    bound = ">= 0" if allow_zero else "> 0"
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and (value >= 0 if allow_zero else value > 0)):
            raise MeasurementError(f"{name} must be finite and {bound}{unit}, got {value!r}")


def require_finite(name: str, value) -> np.ndarray:
    """Return ``value`` as a float array, raising :class:`MeasurementError` if any element is NaN or inf (or if it
    is not real: see :func:`as_real_array`)."""
    arr = as_real_array(name, value)
    if not np.all(np.isfinite(arr)):
        raise MeasurementError(f"{name} must be finite (no NaN or inf), got {arr.tolist()!r}")
    return arr


def require_range(name: str, value: float, lo: float, hi: float) -> None:
    """Raise :class:`MeasurementError` unless ``lo <= value <= hi``."""
    value = require_real(name, value)
    if not (math.isfinite(value) and lo <= value <= hi):
        raise MeasurementError(f"{name} must lie in [{lo}, {hi}], got {value!r}")
