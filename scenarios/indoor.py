"""Robot paths in the room of 001 Chapter 4, with the SIMO receiver's layout *specification*.

Room frame (001 Chapter 4): a 4 × 4 × 3 m empty room, origin at the centre of the floor, z up; one LED at
l_T = (0, 0, 3) facing down (m = 1, P_T = 3 W, in ``measurement.presets.KOKDOGAN_ROOM``). The receiver sits on a
robot; ``receiver`` is its reference point l_R (the centre of the photodiode layout, 001 eq. 3.19-3.21), at the
known height 0.5 m unless stated otherwise, so H = 3 − 0.5 = 2.5 m (001 eq. 3.18).

Receiver layout: only its specification is stored here (plain numbers: N, R, β, shift ψ̄ of 001 eq. 3.19-3.25, or
concentric circles, or explicit offsets and normals); ``measurement.layouts`` turns it into offsets a_n and
normals n_R,n. The layout's orientation is fixed in the room frame, as in 001 where the shift ψ̄ is a constant;
``heading`` is the robot's direction of travel. A receiver that turns with the robot is the same layout with the
per-step shift ψ̄ + heading[k] (:meth:`RobotScenario.layout_shift`).

Paths (all sampled at t = k / rate, positions and velocities analytic):

``robot`` — the diagonal traverse of 001 Fig. 4.6 (Section 4.5: "the VLC receiver ... is moved along the room
    diagonally", CRLB and MLE RMSE against the distance from the room centre). The receiver moves along the
    diagonal from corner (−a, −a) through the centre to (a, a), a = 2 − margin with margin = the layout radius
    R = 0.05 m so that every photodiode stays inside the room; the distance from the centre therefore spans
    [0, D_max] with D_max = √2 (2 − R) = 2.758 m, the value of 001 Section 4.3. Speed: raised-cosine start and
    stop ramps of 1 s around a cruise speed, 12 s in total (cruise 0.50 m/s). Layout: N = 12, R = 0.05 m
    (001 Section 4.5) with the elevation β* = 26.68° of 001 eq. (4.3), which keeps the LED inside every
    photodiode's 75° FOV everywhere on the path. Height 0.5 m; ``known_height=False`` gives the 3-D setting of
    Fig. 4.6 (height unknown to the estimator, true height still 0.5 m).
``robot-loop`` — a smooth closed loop at walking speed: an ellipse with semi-axes 1.6 m and 0.8 m whose major axis
    lies on the room diagonal, traversed once in 20 s at a constant angular rate (speed 0.25-0.50 m/s, heading
    smooth), distance from the centre 0.8-1.6 m, known height 0.5 m.
``robot-3d`` — the loop with a varying height z(t) = 0.5 + 0.2 sin(4πt / T) m (two height cycles per loop), for
    the 3-D (unknown height) case.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .errors import ScenarioError, require_positive, require_range
from .kinematics import OnTimeBase, time_base
from .vehicles import freeze_arrays

ROOM_SIZE = (4.0, 4.0, 3.0)
"""Room dimensions (x, y, z) [m] (001 Chapter 4)."""

LED_POSITION = (0.0, 0.0, 3.0)
"""l_T [m]: the LED on the ceiling centre, facing down."""

RECEIVER_HEIGHT = 0.5
"""Known receiver height [m] (001 Chapter 4)."""

BETA_STAR_DEG = 26.68
"""Elevation β* of 001 eq. (4.3) for R = 0.05 m, θ_FOV = 75°, H = 2.5 m, D_max = 2.758 m, as printed in 001
Section 4.3 (checked against the formula in the tests)."""

RATE_HZ = 200.0


@dataclass(frozen=True)
class UniformCircular:
    """Uniform circular layout of 001 eq. (3.19)-(3.25): N photodiodes at radius R, elevation β, shift ψ̄.

    Attributes
    ----------
    N : int
        Number of photodiodes (≥ 1).
    R : float [m]
        Radius (≥ 0).
    beta : float [rad]
        Elevation angle of every photodiode (tilt of its normal from +z, outwards along ψ_n), in (−π/2, π/2).
    shift : float [rad]
        ψ̄, angle of the first photodiode (001: 0 ≤ ψ̄ < 2π/N).
    """

    N: int = 12
    R: float = 0.05
    beta: float = math.radians(BETA_STAR_DEG)
    shift: float = 0.0

    def __post_init__(self) -> None:
        if isinstance(self.N, bool) or not isinstance(self.N, (int, np.integer)) or self.N < 1:
            raise ScenarioError(f"N must be an integer >= 1, got {self.N!r}")
        require_positive("R", self.R, allow_zero=True)
        require_range("beta", self.beta, -0.5 * math.pi, 0.5 * math.pi, open_lo=True, open_hi=True)
        require_range("shift", self.shift, -2 * math.pi, 2 * math.pi)

    @property
    def radius(self) -> float:
        return float(self.R)


@dataclass(frozen=True)
class Concentric:
    """Several uniform circles with a common elevation (001 Proposition 1, Fig. 4.2).

    Attributes
    ----------
    radii : tuple[float, ...] [m]
    counts : tuple[int, ...]
        Photodiodes on each circle.
    beta : float [rad]
    shifts : tuple[float, ...] [rad], optional
        ψ̄ of each circle; by default circle c is turned by c · 2π / (counts[c] · n_circles), so equal circles
        interleave (scenario C of Fig. 4.2 becomes one uniform 12-photodiode circle instead of coincident ones).
    """

    radii: tuple[float, ...]
    counts: tuple[int, ...]
    beta: float = 0.0
    shifts: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if len(self.radii) == 0 or len(self.radii) != len(self.counts):
            raise ScenarioError(f"radii and counts must be non-empty and of equal length, got {len(self.radii)} "
                                f"and {len(self.counts)}")
        for r in self.radii:
            require_positive("radii", r, allow_zero=True)
        for c in self.counts:
            if isinstance(c, bool) or not isinstance(c, (int, np.integer)) or c < 1:
                raise ScenarioError(f"counts must be integers >= 1, got {c!r}")
        require_range("beta", self.beta, -0.5 * math.pi, 0.5 * math.pi, open_lo=True, open_hi=True)
        if self.shifts is not None and len(self.shifts) != len(self.radii):
            raise ScenarioError(f"shifts must have one entry per circle ({len(self.radii)}), got {len(self.shifts)}")

    @property
    def circle_shifts(self) -> tuple[float, ...]:
        if self.shifts is not None:
            return tuple(float(s) for s in self.shifts)
        n = len(self.radii)
        return tuple(c * 2.0 * math.pi / (self.counts[c] * n) for c in range(n))

    @property
    def N(self) -> int:
        return int(sum(self.counts))

    @property
    def radius(self) -> float:
        return float(max(self.radii))


@dataclass(frozen=True)
class CustomLayout:
    """Arbitrary photodiode offsets a_n (from the reference point) and unit normals, room-frame axes.

    Attributes
    ----------
    offsets : tuple of (x, y, z) [m]
    normals : tuple of (x, y, z)
        Normalised on construction is *not* done: they must already have unit length (1e-9).
    """

    offsets: tuple[tuple[float, float, float], ...]
    normals: tuple[tuple[float, float, float], ...]

    def __post_init__(self) -> None:
        off = np.asarray(self.offsets, dtype=float)
        nor = np.asarray(self.normals, dtype=float)
        if off.ndim != 2 or off.shape[1] != 3 or off.shape != nor.shape or off.shape[0] < 1:
            raise ScenarioError(f"offsets and normals must both have shape (N, 3), got {off.shape} and {nor.shape}")
        if not (np.all(np.isfinite(off)) and np.all(np.isfinite(nor))):
            raise ScenarioError("offsets and normals must be finite")
        if np.any(np.abs(np.linalg.norm(nor, axis=1) - 1.0) > 1e-9):
            raise ScenarioError("normals must be unit vectors")

    @property
    def N(self) -> int:
        return len(self.offsets)

    @property
    def radius(self) -> float:
        off = np.asarray(self.offsets, dtype=float)
        return float(np.max(np.hypot(off[:, 0], off[:, 1])))


def proposition1_layout(scenario: str) -> Concentric:
    """The 12-photodiode, three-circle layouts A, B, C of 001 Fig. 4.2 (β = 0, 4 photodiodes per circle).

    A: radii 0.05, 0.10, 0.15 m; B: 0.10, 0.10, 0.15 m; C: 0.15, 0.15, 0.15 m (001 Section 4.2).
    """
    radii = {"A": (0.05, 0.10, 0.15), "B": (0.10, 0.10, 0.15), "C": (0.15, 0.15, 0.15)}
    try:
        r = radii[scenario]
    except KeyError:
        raise ScenarioError(f"scenario must be one of {sorted(radii)}, got {scenario!r}") from None
    return Concentric(radii=r, counts=(4, 4, 4), beta=0.0)


Layout = UniformCircular | Concentric | CustomLayout


@dataclass(frozen=True)
class RobotScenario(OnTimeBase):
    """Ground truth of a robot carrying a SIMO receiver in the room (time-major, read-only arrays).

    Attributes
    ----------
    name, rate_hz, t
        As in :class:`.kinematics.OnTimeBase`.
    receiver : (n, 3) [m]
        Reference point l_R of the receiver in the room frame.
    velocity : (n, 3) [m/s]
        d l_R / dt (analytic).
    heading : (n,) [rad]
        Direction of travel, counter-clockwise from the room's +x, unwrapped (smooth).
    yaw_rate : (n,) [rad/s]
        d heading / dt (analytic).
    led : (3,) [m]
        l_T = (0, 0, 3).
    room : (3,) [m]
        Room size (4, 4, 3).
    known_height : bool
        True if the estimator may take the receiver height as known (2-D problem, 001 eq. 3.11-3.17).
    layout : UniformCircular | Concentric | CustomLayout
        Receiver layout specification (room-frame orientation, see the module docstring).
    parameters : Mapping[str, float]
    """

    receiver: np.ndarray
    velocity: np.ndarray
    heading: np.ndarray
    yaw_rate: np.ndarray
    led: np.ndarray
    room: np.ndarray
    known_height: bool
    layout: Layout
    parameters: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))

    @property
    def speed(self) -> np.ndarray:
        """|velocity| [m/s], shape (n,)."""
        return np.linalg.norm(self.velocity, axis=1)

    @property
    def distance_from_centre(self) -> np.ndarray:
        """D = √(d_x² + d_y²) of 001 eq. (3.24), horizontal distance from the room centre (under the LED) [m]."""
        return np.hypot(self.receiver[:, 0] - self.led[0], self.receiver[:, 1] - self.led[1])

    @property
    def H(self) -> np.ndarray:
        """Vertical LED-receiver distance l_T(3) − l_R(3) of 001 eq. (3.18) [m], shape (n,)."""
        return self.led[2] - self.receiver[:, 2]

    def layout_shift(self, rotates_with_robot: bool = False) -> np.ndarray:
        """Per-step layout shift ψ̄ [rad], shape (n,): constant, or ψ̄ + heading if the receiver turns with the robot.

        Only for uniform circular layouts (whose orientation is the single number ψ̄).
        """
        if not isinstance(self.layout, UniformCircular):
            raise ScenarioError(f"layout_shift needs a UniformCircular layout, got {type(self.layout).__name__}")
        base = np.full(self.n_steps, float(self.layout.shift))
        return base + self.heading if rotates_with_robot else base

    def summary(self) -> dict:
        """Duration, steps and ranges of distance from the centre, height and speed (for the CLI)."""
        return {
            "name": self.name,
            "rate_hz": self.rate_hz,
            "duration_s": self.duration,
            "steps": self.n_steps,
            "distance_from_centre_m": (float(self.distance_from_centre.min()),
                                       float(self.distance_from_centre.max())),
            "height_m": (float(self.receiver[:, 2].min()), float(self.receiver[:, 2].max())),
            "speed_m_s": (float(self.speed.min()), float(self.speed.max())),
            "known_height": bool(self.known_height),
            "photodiodes": int(self.layout.N),
        }


def _check_inside(name: str, receiver: np.ndarray, margin: float) -> None:
    half = np.array(ROOM_SIZE[:2]) / 2.0 - margin
    worst = float(np.max(np.abs(receiver[:, :2]) - half))
    if worst > 1e-12:
        raise ScenarioError(f"{name} takes the receiver {worst:.3f} m beyond the room walls (room "
                            f"{ROOM_SIZE[0]} × {ROOM_SIZE[1]} m, keeping {margin} m for the layout radius)")
    z = receiver[:, 2]
    if np.any(z <= 0) or np.any(z >= ROOM_SIZE[2]):
        raise ScenarioError(f"{name} puts the receiver outside 0 < z < {ROOM_SIZE[2]} m "
                            f"(z in [{z.min():.3f}, {z.max():.3f}] m)")


def _layout(layout) -> Layout:
    if layout is None:
        return UniformCircular()
    if not isinstance(layout, (UniformCircular, Concentric, CustomLayout)):
        raise ScenarioError(f"layout must be a UniformCircular, Concentric or CustomLayout, got {layout!r}")
    return layout


def _result(name, rate_hz, t, pos, vel, heading, yaw_rate, known_height, layout, params) -> RobotScenario:
    result = RobotScenario(name=name, rate_hz=float(rate_hz), t=t, receiver=pos, velocity=vel, heading=heading,
                           yaw_rate=yaw_rate, led=np.array(LED_POSITION), room=np.array(ROOM_SIZE),
                           known_height=bool(known_height), layout=layout, parameters=MappingProxyType(params))
    return freeze_arrays(result)


def robot_diagonal(*, rate_hz: float = RATE_HZ, duration: float = 12.0, ramp: float = 1.0,
                   height: float = RECEIVER_HEIGHT, known_height: bool = True, margin: float | None = None,
                   layout=None) -> RobotScenario:
    """The diagonal traverse of 001 Fig. 4.6, corner (−a, −a) → (a, a) with a = 2 − margin.

    The path length S = 2√2 a is covered with a speed v(t) that rises from 0 over ``ramp`` as a raised cosine,
    cruises, and falls back to 0 at t = T (cruise speed S / (T − ramp)).

    Parameters
    ----------
    rate_hz : float [Hz]
        200.
    duration : float [s]
        T (12 s); must exceed 2 · ramp.
    ramp : float [s]
        Start / stop ramp (1 s), > 0.
    height : float [m]
        Receiver height (0.5 m), in (0, 3).
    known_height : bool
        Whether the estimator may take the height as known (True; False for 001 Fig. 4.6's 3-D CRLB).
    margin : float [m], optional
        Distance kept from the walls (default: the layout radius, 0.05 m).
    layout : UniformCircular | Concentric | CustomLayout, optional
        Default ``UniformCircular(N=12, R=0.05, beta=26.68°)``.
    """
    layout = _layout(layout)
    t = time_base(rate_hz, duration)
    ramp = require_positive("ramp", ramp)
    T = float(t[-1])
    if 2 * ramp >= T:
        raise ScenarioError(f"duration must exceed 2 · ramp = {2 * ramp!r} s, got {duration!r}")
    height = require_range("height", height, 0.0, ROOM_SIZE[2], open_lo=True, open_hi=True)
    margin = layout.radius if margin is None else require_positive("margin", margin, allow_zero=True)
    a = ROOM_SIZE[0] / 2.0 - margin
    if a <= 0:
        raise ScenarioError(f"margin must be < {ROOM_SIZE[0] / 2} m, got {margin!r}")
    S = 2.0 * math.sqrt(2.0) * a
    v_cruise = S / (T - ramp)
    # s(t): raised-cosine ramps; the area of each ramp is v·ramp/2, so cruise covers S − v·ramp
    tau_up = np.clip(t / ramp, 0.0, 1.0)
    tau_dn = np.clip((T - t) / ramp, 0.0, 1.0)
    v = v_cruise * 0.5 * (1.0 - np.cos(np.pi * np.minimum(tau_up, tau_dn)))
    s_up = v_cruise * ramp * 0.5 * (tau_up - np.sin(np.pi * tau_up) / np.pi)
    s_dn = v_cruise * ramp * 0.5 * (tau_dn - np.sin(np.pi * tau_dn) / np.pi)
    s = np.where(t <= ramp, s_up, np.where(t >= T - ramp, S - s_dn, v_cruise * ramp / 2 + v_cruise * (t - ramp)))
    u = np.array([1.0, 1.0]) / math.sqrt(2.0)
    xy = -a + s[:, None] * u[None, :]
    pos = np.column_stack([xy, np.full(t.size, height)])
    vel = np.column_stack([v[:, None] * u[None, :], np.zeros(t.size)])
    heading = np.full(t.size, math.pi / 4)
    _check_inside("the diagonal", pos, margin)
    params = dict(rate_hz=float(rate_hz), duration=float(duration), ramp=ramp, height=height, margin=margin,
                  half_diagonal=a, path_length=S, cruise_speed=v_cruise, d_max=math.sqrt(2.0) * a)
    return _result("robot", rate_hz, t, pos, vel, heading, np.zeros(t.size), known_height, layout, params)


def _loop(name, rate_hz, duration, semi_major, semi_minor, orientation, height, height_amplitude, height_cycles,
          known_height, margin, layout) -> RobotScenario:
    layout = _layout(layout)
    t = time_base(rate_hz, duration)
    T = float(duration)
    a = require_positive("semi_major", semi_major)
    b = require_positive("semi_minor", semi_minor)
    if b > a:
        raise ScenarioError(f"semi_minor must not exceed semi_major = {a!r} m, got {b!r}")
    phi = float(orientation)
    height = require_range("height", height, 0.0, ROOM_SIZE[2], open_lo=True, open_hi=True)
    dh = require_positive("height_amplitude", height_amplitude, allow_zero=True)
    cycles = require_positive("height_cycles", height_cycles, allow_zero=True)
    if cycles != round(cycles):
        raise ScenarioError(f"height_cycles must be a whole number (the loop must close), got {height_cycles!r}")
    margin = layout.radius if margin is None else require_positive("margin", margin, allow_zero=True)
    w = 2.0 * math.pi / T
    c, s = math.cos(phi), math.sin(phi)
    ex, ey = a * np.cos(w * t), b * np.sin(w * t)
    vx, vy = -a * w * np.sin(w * t), b * w * np.cos(w * t)
    ax_, ay_ = -a * w**2 * np.cos(w * t), -b * w**2 * np.sin(w * t)
    pos = np.column_stack([c * ex - s * ey, s * ex + c * ey,
                           height + dh * np.sin(cycles * w * t)])
    vel = np.column_stack([c * vx - s * vy, s * vx + c * vy, dh * cycles * w * np.cos(cycles * w * t)])
    heading = np.unwrap(np.arctan2(vel[:, 1], vel[:, 0]))
    # planar curvature rate: ψ̇ = (v × a) / |v|² (rotation-invariant, so in ellipse coordinates)
    yaw_rate = (vx * ay_ - vy * ax_) / (vx**2 + vy**2)
    _check_inside(f"the loop (semi_major = {a!r} m)", pos, margin)
    params = dict(rate_hz=float(rate_hz), duration=float(duration), semi_major=a, semi_minor=b,
                  orientation=phi, height=height, height_amplitude=dh, height_cycles=cycles, margin=margin,
                  max_speed=a * w, min_speed=b * w)
    return _result(name, rate_hz, t, pos, vel, heading, yaw_rate, known_height, layout, params)


def robot_loop(*, rate_hz: float = RATE_HZ, duration: float = 20.0, semi_major: float = 1.6,
               semi_minor: float = 0.8, orientation: float = math.pi / 4, height: float = RECEIVER_HEIGHT,
               known_height: bool = True, margin: float | None = None, layout=None) -> RobotScenario:
    """A smooth closed elliptical loop at walking speed, once round in ``duration``.

    Parameters
    ----------
    rate_hz : float [Hz]
    duration : float [s]
        Period of the loop (20 s); speed between ω·semi_minor and ω·semi_major, ω = 2π / duration.
    semi_major, semi_minor : float [m]
        Ellipse semi-axes (1.6 m, 0.8 m).
    orientation : float [rad]
        Direction of the major axis (π/4: along the room diagonal).
    height : float [m]
        Receiver height (0.5 m).
    known_height : bool
    margin : float [m], optional
        Distance kept from the walls (default: the layout radius).
    layout : optional
        Default ``UniformCircular(N=12, R=0.05, beta=26.68°)``.
    """
    return _loop("robot-loop", rate_hz, duration, semi_major, semi_minor, orientation, height, 0.0, 0.0,
                 known_height, margin, layout)


def robot_3d(*, rate_hz: float = RATE_HZ, duration: float = 20.0, semi_major: float = 1.6, semi_minor: float = 0.8,
             orientation: float = math.pi / 4, height: float = RECEIVER_HEIGHT, height_amplitude: float = 0.2,
             height_cycles: float = 2.0, margin: float | None = None, layout=None) -> RobotScenario:
    """The loop of :func:`robot_loop` with z(t) = height + height_amplitude · sin(height_cycles · 2πt / duration).

    The height is unknown to the estimator (``known_height`` is False: 3-D CRLB, 001 eq. 3.4-3.10).
    """
    require_positive("height_amplitude", height_amplitude)
    return _loop("robot-3d", rate_hz, duration, semi_major, semi_minor, orientation, height, height_amplitude,
                 height_cycles, False, margin, layout)
