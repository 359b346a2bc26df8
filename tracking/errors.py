"""Exceptions of the ``tracking`` package (``ValueError`` subclasses naming the bad parameter) and the checks that
raise them."""

import math


class TrackingError(ValueError):
    """Bad input to a tracking-package function or CLI option."""


class FilterDivergedError(RuntimeError):
    """A filter's covariance lost positive definiteness or its NIS stayed excessive (reported, not hidden)."""


def require_nonnegative(name: str, value) -> float:
    """``value`` as a float if it is finite and >= 0, else a TrackingError naming ``name`` (process-noise PSDs)."""
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise TrackingError(f"{name} must be finite and >= 0, got {value!r}")
    return value


class FilterProtocolError(TrackingError):
    """A registered filter that does not follow the filter protocol (:mod:`tracking.filters.probe`): names the
    filter and what it lacks."""
