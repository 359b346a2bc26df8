"""The continuous white-noise acceleration model (Bar-Shalom, Li & Kirubarajan 2001, §6.2.2): the one process-noise
model of every state here. Over a step dt, a position–velocity pair driven by white acceleration noise of unit PSD
has the covariance block [[dt³/3, dt²/2], [dt²/2, dt]]; a model's Q is this block ⊗ its acceleration PSD
(:class:`tracking.models.vehicle.ProcessModel`, :class:`tracking.models.robot.RobotProcessModel`)."""

from __future__ import annotations

import math

import numpy as np


def cwna_block(dt: float) -> np.ndarray:
    """The 2 × 2 continuous white-noise block [[dt³/3, dt²/2], [dt²/2, dt]] [s³, s², s] (unit PSD)."""
    return np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])


def cwna_block_cholesky(dt: float) -> np.ndarray:
    """Lower Cholesky factor of :func:`cwna_block`: [[√(dt³/3), 0], [√(3 dt)/2, √(dt/4)]]."""
    return np.array([[math.sqrt(dt**3 / 3.0), 0.0], [math.sqrt(3.0 * dt) / 2.0, math.sqrt(dt / 4.0)]])
