"""The one angle wrap of the package: every angle residual, bearing and heading difference goes through here."""

from __future__ import annotations

import numpy as np

__all__ = ["wrap_angle"]


def wrap_angle(a):
    """Wrap angles to (−π, π].

    Parameters
    ----------
    a : array_like [rad]
        Any real angles, any shape.

    Returns
    -------
    ndarray [rad], shape of ``a``
        π − mod(π − a, 2π): π stays π, −π becomes π.
    """
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)
