"""The measurement sequences of the one filter loop (:func:`tracking.filters.loop.run_filters`), checked once before
any step: their shapes against the observation function and the state, and finite inputs and offsets."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking.errors import TrackingError


@dataclass(frozen=True)
class Sequences:
    """The checked inputs of :func:`run_filters`: z, variances (B, n, m), inputs, offsets (B, n, nx) or None,
    correlations (B, n, m, m) or None."""

    z: np.ndarray
    variances: np.ndarray
    inputs: np.ndarray | None
    offsets: np.ndarray | None
    correlations: np.ndarray | None


def check_sequences(obs, nx: int, z, variances, inputs, offsets, correlations) -> Sequences:
    z = np.asarray(z, dtype=float)
    variances = np.asarray(variances, dtype=float)
    m = obs.n_obs
    if z.ndim != 3 or z.shape[2] != m or variances.shape != z.shape:
        raise TrackingError(f"z and variances must have shape (B, n, {m}) for method {obs.name!r}, got {z.shape} "
                            f"and {variances.shape}")
    B, n = z.shape[:2]
    if inputs is not None:
        inputs = np.asarray(inputs, dtype=float)
        if inputs.shape != (B, n, nx) or not np.all(np.isfinite(inputs[:, 1:])):
            raise TrackingError(f"inputs must be a finite array of shape ({B}, {n}, {nx}), got shape "
                                f"{inputs.shape}")
    if offsets is not None:
        offsets = np.asarray(offsets, dtype=float)
        if offsets.shape != (B, n, nx) or not np.all(np.isfinite(offsets)):
            raise TrackingError(f"offsets must be a finite array of shape ({B}, {n}, {nx}), got shape "
                                f"{offsets.shape}")
    if correlations is not None:
        correlations = np.asarray(correlations, dtype=float)
        if correlations.shape != (B, n, m, m):
            raise TrackingError(f"correlations must have shape ({B}, {n}, {m}, {m}), got {correlations.shape}")
    return Sequences(z, variances, inputs, offsets, correlations)
