"""Input profiles u(t) for the kinematic models: speed [m/s] and steering angle [rad] as functions of time.

Every profile is a frozen dataclass that is called with an array of times and returns an array of the same shape
(vectorised). ``breakpoints`` lists the instants where a derivative jumps (the ODE integrator of
:mod:`scenarios.kinematics` restarts there, so it never steps across a kink), and ``integral(t)`` is the exact
∫₀ᵗ u dτ in closed form (checked against quadrature in the tests; e.g. the odometer of a speed profile).

The speed shapes are raised cosines (C¹: value and slope continuous), so there are no acceleration steps; the
steering pulse is a half sine, continuous with a steering-rate step at its two ends (two half sines of opposite
sign joined at their common end make a full-period lane-change steer that is C¹ at the junction).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .errors import ScenarioError, require_finite, require_positive


@runtime_checkable
class Profile(Protocol):
    """A scalar input as a function of time."""

    breakpoints: tuple[float, ...]

    def __call__(self, t) -> np.ndarray: ...

    def integral(self, t) -> np.ndarray: ...


def _t(t) -> np.ndarray:
    return np.asarray(t, dtype=float)


class _Integrable:
    """Mixin: ``integral(t)`` = F(t) − F(0) from the class's antiderivative ``_F``."""

    def integral(self, t) -> np.ndarray:
        """∫₀ᵗ u(τ) dτ (negative for t < 0)."""
        return self._F(_t(t)) - self._F(np.zeros(()))


@dataclass(frozen=True)
class Constant(_Integrable):
    """u(t) = ``value`` for all t."""

    value: float

    def __post_init__(self) -> None:
        require_finite("value", self.value)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return ()

    def __call__(self, t) -> np.ndarray:
        return np.full_like(_t(t), float(self.value))

    def _F(self, t) -> np.ndarray:
        return float(self.value) * _t(t)


class _OnWindow(_Integrable):
    """Mixin of a profile shaped on the window [t0, t1]: its checks, breakpoints and normalised time τ ∈ [0, 1]."""

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            require_finite(name, getattr(self, name))
        require_positive("t1 - t0", self.t1 - self.t0)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (float(self.t0), float(self.t1))

    def _tau(self, t):
        return np.clip((_t(t) - self.t0) / (self.t1 - self.t0), 0.0, 1.0)


@dataclass(frozen=True)
class RaisedCosineStep(_OnWindow):
    """A C¹ transition from ``start`` (t ≤ t0) to ``end`` (t ≥ t1).

    u(t) = start + (end − start) · (1 − cos(π (t − t0) / (t1 − t0))) / 2   on [t0, t1].
    """

    start: float
    end: float
    t0: float
    t1: float

    def __call__(self, t) -> np.ndarray:
        return self.start + (self.end - self.start) * 0.5 * (1.0 - np.cos(np.pi * self._tau(t)))

    def _F(self, t) -> np.ndarray:
        t = _t(t)
        T = self.t1 - self.t0
        tau = self._tau(t)
        # ∫ of the normalised step s(τ) over [0, τ] is (τ − sin(πτ)/π) / 2 (in units of T); after t1 it grows linearly
        inside = T * 0.5 * (tau - np.sin(np.pi * tau) / np.pi)
        after = np.clip(t - self.t1, 0.0, None)
        step_area = inside + after
        return self.start * t + (self.end - self.start) * step_area


@dataclass(frozen=True)
class RaisedCosineBump(_OnWindow):
    """A C¹ bump from ``base`` up to ``peak`` and back on [t0, t1]; ``base`` elsewhere.

    u(t) = base + (peak − base) · (1 − cos(2π (t − t0) / (t1 − t0))) / 2   on [t0, t1].
    Its excess area is (peak − base) (t1 − t0) / 2.
    """

    base: float
    peak: float
    t0: float
    t1: float

    def __call__(self, t) -> np.ndarray:
        return self.base + (self.peak - self.base) * 0.5 * (1.0 - np.cos(2.0 * np.pi * self._tau(t)))

    def _F(self, t) -> np.ndarray:
        t = _t(t)
        T = self.t1 - self.t0
        tau = self._tau(t)
        excess = T * 0.5 * (tau - np.sin(2.0 * np.pi * tau) / (2.0 * np.pi))
        return self.base * t + (self.peak - self.base) * excess


@dataclass(frozen=True)
class SinePulse(_OnWindow):
    """``amplitude`` · sin(π (t − t0) / (t1 − t0)) on [t0, t1] (a half sine, one-signed), 0 elsewhere.

    A single-signed steering pulse: the yaw rate of a bicycle driven by it (at constant speed, small angles)
    rises and falls smoothly, so the heading changes monotonically over the pulse.
    """

    amplitude: float
    t0: float
    t1: float

    def __call__(self, t) -> np.ndarray:
        return self.amplitude * np.sin(np.pi * self._tau(t))

    def _F(self, t) -> np.ndarray:
        T = self.t1 - self.t0
        return self.amplitude * T / np.pi * (1.0 - np.cos(np.pi * self._tau(t)))


@dataclass(frozen=True)
class RampedBraking(_Integrable):
    """Speed under braking whose deceleration builds up smoothly (brake-pressure rise).

    The acceleration is −``decel`` · s(t) with s a :class:`RaisedCosineStep` from 0 (t ≤ t0) to 1
    (t ≥ t0 + ``ramp``), so v(t) = v0 − decel · ∫_{t0}^t s dτ: constant deceleration after the ramp.

    Parameters
    ----------
    v0 : float [m/s]
        Speed before braking.
    decel : float [m/s²]
        Full deceleration (≥ 0).
    t0 : float [s]
        Brake onset.
    ramp : float [s]
        Duration of the deceleration build-up (> 0).
    """

    v0: float
    decel: float
    t0: float
    ramp: float

    def __post_init__(self) -> None:
        require_finite("v0", self.v0)
        require_positive("decel", self.decel, allow_zero=True)
        require_finite("t0", self.t0)
        require_positive("ramp", self.ramp)

    @property
    def _step(self) -> RaisedCosineStep:
        return RaisedCosineStep(0.0, 1.0, self.t0, self.t0 + self.ramp)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return self._step.breakpoints

    def acceleration(self, t) -> np.ndarray:
        """dv/dt [m/s²]."""
        return -self.decel * self._step(t)

    def __call__(self, t) -> np.ndarray:
        return self.v0 - self.decel * self._step._F(_t(t))

    def _F(self, t) -> np.ndarray:
        # an antiderivative of v: v0 t − decel ∫_{t0}^t ∫_{t0}^τ s, the step's second integral in closed form
        t = _t(t)
        T = self.ramp
        a = np.clip(t - self.t0, 0.0, T)          # time spent inside the ramp
        b = np.clip(t - self.t0 - T, 0.0, None)   # time after the ramp
        inside = 0.5 * (a**2 / 2.0 + (T / math.pi) ** 2 * (np.cos(np.pi * a / T) - 1.0))
        ramp_area = T / 2.0                         # ∫ s over the whole ramp
        inside_end = 0.5 * (T**2 / 2.0 - 2.0 * (T / math.pi) ** 2)
        after = inside_end + ramp_area * b + 0.5 * b**2
        second = np.where(b > 0, after, inside)
        return self.v0 * t - self.decel * second


@dataclass(frozen=True)
class Sum(_Integrable):
    """u(t) = Σ parts(t); breakpoints are the union of the parts'."""

    parts: tuple

    def __post_init__(self) -> None:
        if not self.parts or not all(callable(p) for p in self.parts):
            raise ScenarioError("parts must be a non-empty tuple of profiles")

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return tuple(sorted({float(b) for p in self.parts for b in getattr(p, "breakpoints", ())}))

    def __call__(self, t) -> np.ndarray:
        return sum((np.asarray(p(t), dtype=float) for p in self.parts), np.zeros_like(_t(t)))

    def _F(self, t) -> np.ndarray:
        return sum((np.asarray(p.integral(t), dtype=float) for p in self.parts), np.zeros_like(_t(t)))
