"""A linear-Gaussian process model, x_{k+1} = F x_k + w_k with w_k ~ N(0, Q): :class:`LinearGaussianProcess` holds
the model's matrices once and hands out copies, so no caller can change a model another run shares."""

from __future__ import annotations

import numpy as np


class LinearGaussianProcess:
    """``F`` and ``Q`` of a model that stores them as ``_F`` and ``_Q`` (set once, when the model is built)."""

    @property
    def F(self) -> np.ndarray:
        """State transition matrix, (nx, nx) (a copy)."""
        return self._F.copy()

    @property
    def Q(self) -> np.ndarray:
        """Process noise covariance, (nx, nx) [SI units of the state squared] (a copy)."""
        return self._Q.copy()
