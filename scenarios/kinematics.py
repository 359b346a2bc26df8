"""Kinematic bicycle model with Ackermann steering (000 Table I: "Ackermann [27] (small sideslip angles)").

State (x, y, h): position of the **rear-axle centre** in the road frame [m] and heading h [rad], counter-clockwise
from the road's +x axis (the driving direction). Inputs: speed v(t) of the rear-axle centre [m/s] and the
steering angle δ(t) of the equivalent front wheel [rad] (positive = steer left). With a wheelbase ℓ:

    ẋ = v cos h,    ẏ = v sin h,    ḣ = ω = v tan δ / ℓ.

Sideslip assumption ("small sideslip", 000 Table I): the tyres roll without lateral slip, so the velocity of each
axle centre lies along its wheel plane (Ackermann geometry, all wheels turning about one instantaneous centre on the
rear-axle line at radius ℓ / tan δ). The body sideslip is then exactly zero at the rear axle and
β = atan(ℓ_r tan δ / ℓ) at a point ℓ_r ahead of it; no tyre forces, load transfer or friction limit are modelled,
which is the usual model below ≈ 0.5 g lateral acceleration. The steering angle is limited to the physical
maximum ``max_steer`` of the model (default 35°).

Time base: the outputs are sampled at t_k = k / rate exactly (:func:`time_base`); the ODE is integrated with
scipy's DOP853 at tight tolerances (rtol = atol = 1e-12), restarting at every kink of the input profiles, so the
samples do not depend on the output rate (no accumulated dt). A fourth state, the odometer s = ∫|v| dt, gives the
distance travelled between steps (the odometry of AoA1, 000 eq. 11).
"""

from __future__ import annotations

import importlib.util
import math
import sys
from dataclasses import dataclass

import numpy as np

from .errors import ScenarioError, require_positive, require_range
from .profiles import Constant
from .trajectory_tables import read_states, table_name


def _lazy_module(name: str):
    """``name`` as a module whose code runs at its first attribute access (the standard library's
    ``importlib.util.LazyLoader``); the module itself if it is already imported."""
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.find_spec(name)
    loader = importlib.util.LazyLoader(spec.loader)
    spec.loader = loader
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    loader.exec_module(module)
    return module


integrate = _lazy_module("scipy.integrate")
"""scipy.integrate, imported when an integration is first needed: the built-in scenarios at their defaults use the
shipped integrations of :mod:`.trajectory_tables` and never import it (0.2-0.4 s of start-up)."""

METHOD = "DOP853"

RTOL = 1e-12
ATOL = 1e-12
STEER_CHECK_OVERSAMPLING = 16
"""The steering limit is checked on a grid this many times finer than the output time base (plus breakpoints)."""


MAX_STEPS = 10_000_000
"""Most time steps a scenario may have: 14 h at 200 Hz. A vehicle scenario keeps a few dozen float arrays per step
(poses, lights, ego-frame geometry), so 1e7 steps is already ~2-4 GB; a request beyond it is refused before any
allocation (``rate_hz=1e12`` would otherwise ask numpy for terabytes and die with a MemoryError)."""


@dataclass(frozen=True)
class OnTimeBase:
    """What every scenario's ground truth starts with (its first fields): its name and its time base, with the
    number of steps and the time covered.

    Attributes
    ----------
    name : str
    rate_hz : float [Hz]
    t : (n,) [s]
        The time base, t_k = k / rate_hz (:func:`time_base`).
    """

    name: str
    rate_hz: float
    t: np.ndarray

    @property
    def n_steps(self) -> int:
        return int(self.t.shape[0])

    @property
    def duration(self) -> float:
        """t[-1] − t[0] [s]."""
        return float(self.t[-1] - self.t[0])


def time_base(rate_hz: float, duration: float) -> np.ndarray:
    """Sample times t_k = k / rate for k = 0 … n−1, n = ⌊duration · rate⌋ + 1 (no accumulated dt).

    Parameters
    ----------
    rate_hz : float [Hz]
        Sampling rate (> 0).
    duration : float [s]
        Scenario length (> 0); the last sample is the largest k / rate ≤ duration.

    Returns
    -------
    (n,) ndarray [s]
    """
    rate_hz = require_positive("rate_hz", rate_hz)
    duration = require_positive("duration", duration)
    # the 1e-9 guards durations that are an integer number of periods up to rounding (6.0 s · 200 Hz = 1200)
    steps = math.floor(duration * rate_hz + 1e-9) + 1
    if not steps <= MAX_STEPS:
        raise ScenarioError(f"rate_hz = {rate_hz!r} Hz with duration = {duration!r} s gives {steps:.6g} time steps; "
                            f"rate_hz · duration must stay below MAX_STEPS = {MAX_STEPS} steps (memory)")
    n = int(steps)
    if n < 2:
        raise ScenarioError(f"duration must span at least one sample period 1/rate_hz = {1.0 / rate_hz!r} s, "
                            f"got {duration!r}")
    return np.arange(n) / rate_hz


def _as_profile(name: str, profile):
    if isinstance(profile, (int, float)):
        return Constant(float(profile))
    if not callable(profile):
        raise ScenarioError(f"{name} must be a number or a profile callable u(t), got {profile!r}")
    return profile


@dataclass(frozen=True)
class BicycleTrajectory:
    """A sampled trajectory of the kinematic bicycle (time-major).

    Attributes
    ----------
    t : (n,) [s]
    pose : (n, 3) [m, m, rad]
        (x, y, h) of the rear-axle centre in the road frame; h counter-clockwise from road +x, unwrapped.
    speed : (n,) [m/s]
        v(t_k) of the rear-axle centre.
    steer : (n,) [rad]
        δ(t_k).
    yaw_rate : (n,) [rad/s]
        ω = v tan δ / ℓ at t_k (analytic, from the inputs).
    odometer : (n,) [m]
        s(t_k) = ∫₀^t_k |v| dt (rear-axle centre path length).
    wheelbase : float [m]
    """

    t: np.ndarray
    pose: np.ndarray
    speed: np.ndarray
    steer: np.ndarray
    yaw_rate: np.ndarray
    odometer: np.ndarray
    wheelbase: float

    @property
    def x(self) -> np.ndarray:
        return self.pose[:, 0]

    @property
    def y(self) -> np.ndarray:
        return self.pose[:, 1]

    @property
    def heading(self) -> np.ndarray:
        return self.pose[:, 2]

    @property
    def step_distance(self) -> np.ndarray:
        """Path length travelled since the previous step, 0 at step 0, shape (n,) [m]."""
        return np.concatenate([[0.0], np.diff(self.odometer)])

    def select(self, index) -> BicycleTrajectory:
        """The trajectory at a subset of samples (slice, mask or index array); the odometer keeps its origin."""
        return BicycleTrajectory(t=self.t[index], pose=self.pose[index], speed=self.speed[index],
                                 steer=self.steer[index], yaw_rate=self.yaw_rate[index],
                                 odometer=self.odometer[index], wheelbase=self.wheelbase)

    def point_position(self, offset) -> np.ndarray:
        """Road-frame position of a body point, shape (n, 2) [m].

        Parameters
        ----------
        offset : (2,) [m]
            (forward, left) offset of the point from the rear-axle centre in the body frame.
        """
        fwd, left = float(offset[0]), float(offset[1])
        c, s = np.cos(self.heading), np.sin(self.heading)
        return np.stack([self.x + fwd * c - left * s, self.y + fwd * s + left * c], axis=-1)

    def point_velocity(self, offset) -> np.ndarray:
        """Road-frame velocity of a body point (rigid body: v_rear + ω × r), shape (n, 2) [m/s]."""
        fwd, left = float(offset[0]), float(offset[1])
        c, s = np.cos(self.heading), np.sin(self.heading)
        rx, ry = fwd * c - left * s, fwd * s + left * c
        return np.stack([self.speed * c - self.yaw_rate * ry, self.speed * s + self.yaw_rate * rx], axis=-1)


@dataclass(frozen=True)
class BicycleModel:
    """Kinematic bicycle (rear-axle reference, Ackermann steering, no tyre slip).

    Parameters
    ----------
    wheelbase : float [m]
        ℓ, distance from the rear to the front axle (default 2.9 m for a 5 m car, 000 Table I).
    max_steer : float [rad]
        Physical limit of |δ| (default 35°, a passenger car's road-wheel lock angle); must lie in (0, π/2).
    """

    wheelbase: float = 2.9
    max_steer: float = math.radians(35.0)

    def __post_init__(self) -> None:
        require_positive("wheelbase", self.wheelbase)
        require_range("max_steer", self.max_steer, 0.0, 0.5 * math.pi, open_lo=True, open_hi=True)

    def turning_radius(self, steer: float) -> float:
        """Radius ℓ / tan δ of the rear-axle centre's circle at constant steering [m] (inf for δ = 0)."""
        steer = float(steer)
        return math.inf if steer == 0.0 else self.wheelbase / math.tan(abs(steer))

    def yaw_rate(self, speed, steer) -> np.ndarray:
        """ω = v tan δ / ℓ [rad/s]."""
        return np.asarray(speed, dtype=float) * np.tan(np.asarray(steer, dtype=float)) / self.wheelbase

    def check_steer(self, steer, t0: float, t1: float, n_samples: int, name: str = "steer") -> None:
        """Raise :class:`ScenarioError` if |δ(t)| exceeds ``max_steer`` anywhere on a fine grid of [t0, t1]."""
        grid = np.linspace(t0, t1, max(2, n_samples * STEER_CHECK_OVERSAMPLING))
        bps = [b for b in getattr(steer, "breakpoints", ()) if t0 <= b <= t1]
        grid = np.concatenate([grid, np.asarray(bps, dtype=float)])
        values = np.asarray(steer(grid), dtype=float)
        if not np.all(np.isfinite(values)):
            raise ScenarioError(f"{name} must be finite on [{t0}, {t1}] s")
        worst = float(np.max(np.abs(values)))
        if worst > self.max_steer:
            raise ScenarioError(f"{name} reaches |δ| = {math.degrees(worst):.3f}° but must stay within the physical "
                                f"limit ±{math.degrees(self.max_steer):.3f}° (max_steer)")

    def simulate(self, t, speed, steer, initial_pose=(0.0, 0.0, 0.0)) -> BicycleTrajectory:
        """Integrate the model and sample it at ``t``.

        Parameters
        ----------
        t : (n,) [s]
            Strictly increasing sample times (normally :func:`time_base`); the initial pose is at ``t[0]``.
        speed, steer : float or profile
            v(t) [m/s] and δ(t) [rad]: numbers (constants) or vectorised callables (see :mod:`scenarios.profiles`).
        initial_pose : (3,) [m, m, rad]
            (x, y, h) of the rear-axle centre at ``t[0]``.

        Returns
        -------
        BicycleTrajectory
        """
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or t.size < 1 or not np.all(np.isfinite(t)):
            raise ScenarioError(f"t must be a finite 1-D array of sample times, got shape {t.shape}")
        if t.size > 1 and not np.all(np.diff(t) > 0):
            raise ScenarioError("t must be strictly increasing")
        pose0 = np.asarray(initial_pose, dtype=float)
        if pose0.shape != (3,) or not np.all(np.isfinite(pose0)):
            raise ScenarioError(f"initial_pose must be three finite numbers (x, y, heading), got {initial_pose!r}")
        speed = _as_profile("speed", speed)
        steer = _as_profile("steer", steer)
        self.check_steer(steer, float(t[0]), float(t[-1]), t.size)
        v_samples = np.asarray(speed(t), dtype=float)
        if not np.all(np.isfinite(v_samples)):
            raise ScenarioError("speed must be finite at every sample time")

        states = read_states(table_name(self.wheelbase, t, speed, steer, pose0, METHOD, RTOL, ATOL), t.size)
        if states is None:
            states = self.integrate_states(t, speed, steer, pose0)
        steer_samples = np.asarray(steer(t), dtype=float)
        return BicycleTrajectory(t=t, pose=states[:, :3].copy(), speed=v_samples, steer=steer_samples,
                                 yaw_rate=self.yaw_rate(v_samples, steer_samples), odometer=states[:, 3].copy(),
                                 wheelbase=float(self.wheelbase))

    def integrate_states(self, t: np.ndarray, speed, steer, pose0: np.ndarray) -> np.ndarray:
        """(x, y, h, odometer) at ``t`` [m, m, rad, m], shape (n, 4): DOP853 at rtol = atol = 1e-12, restarted at
        every kink of the profiles (checked inputs: see :meth:`simulate`)."""
        ell = self.wheelbase

        def rhs(tau, state):
            v = float(speed(np.asarray(tau)))
            d = float(steer(np.asarray(tau)))
            h = state[2]
            return [v * math.cos(h), v * math.sin(h), v * math.tan(d) / ell, abs(v)]

        # restart the integrator at every kink of the inputs so no step straddles a derivative jump
        knots = sorted({float(b) for p in (speed, steer) for b in getattr(p, "breakpoints", ())
                        if t[0] < b < t[-1]})
        edges = [float(t[0]), *knots, float(t[-1])]
        states = np.empty((t.size, 4))
        states[0] = [*pose0, 0.0]
        y0 = states[0].copy()
        for a, b in zip(edges[:-1], edges[1:]):
            if b <= a:
                continue
            idx = np.nonzero((t > a) & (t <= b))[0]
            sol = integrate.solve_ivp(rhs, (a, b), y0, method=METHOD, rtol=RTOL, atol=ATOL,
                                      t_eval=t[idx] if idx.size else None, dense_output=True)
            if not sol.success:  # pragma: no cover - DOP853 on smooth bounded inputs does not fail
                raise ScenarioError(f"kinematic integration failed on [{a}, {b}] s: {sol.message}")
            if idx.size:
                states[idx] = sol.y.T
            y0 = sol.sol(b)
        return states
