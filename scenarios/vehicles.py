"""Vehicle bodies, light-unit placement and the ego-frame geometry of a two-vehicle scenario.

Frames
------
Road frame: X along the road in the driving direction, Y to the left, Z up; headings counter-clockwise from +X.
Vehicle poses are those of the **rear-axle centre** (the reference point of :mod:`scenarios.kinematics`).

Body frame of a vehicle: origin at the rear-axle centre, forward / left. For a body of length ℓ_v with rear overhang
o_r the front face is at forward = ℓ_v − o_r and the rear face at −o_r (default 5 m car, 000 Table I: wheelbase
2.9 m, rear overhang 1.1 m, front overhang 1.0 m).

Light units (000 A1, Fig. 1) sit at the corners: the ego's receivers on its front face, RX1 front-left and RX2
front-right, separated by L; the target's transmitters on its rear face, TX1 rear-left and TX2 rear-right,
separated by D (000 Table I: L = D = 1.6 m). The scenarios here are all "target ahead", so the target's rear face
is the visible one (A1).

Ego frame (000 Fig. 1, docs/ARCHITECTURE.md): origin at RX1, +x towards RX2 (the ego's right), +y forward. It is
right-handed with z up, so it rotates with the ego: a road-frame point P maps to
(x, y) = ((P − RX1) · r_e, (P − RX1) · f_e) with f_e = (cos h_e, sin h_e) and r_e = (sin h_e, −cos h_e). The
relative heading ψ = h_target − h_ego is counter-clockwise, TX2 = TX1 + D (cos ψ, sin ψ), the target's forward
direction is (−sin ψ, cos ψ) and its tail-light beam axis (sin ψ, −cos ψ). Receivers look along +y.

Angles (the same definitions and signs as ``measurement.link``, computed here independently in the road frame):
``aoa[k, i, j]`` θ_ij = atan2(y1j − y_rxi, x1j − x_rxi); ``incidence`` = π/2 − θ_ij (clockwise angle from the RX
normal to the RX→TX line); ``irradiance`` = counter-clockwise angle from the TX beam axis to the TX→RX line, all
wrapped to (−π, π].
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .errors import ScenarioError, require_positive, require_range
from .kinematics import BicycleModel, BicycleTrajectory, OnTimeBase

PARALLEL_TOL = 1e-3
"""|ψ| below which two vehicles count as longitudinally parallel [rad] (0.057°). With D = 1.6 m the PDoA model's
assumption TX2 = TX1 + (D, 0) is then wrong by at most D · tol = 1.6 mm, an order below the cm-level accuracy the
methods are judged on (000 Section IV)."""

HEADING_STEP_TOL = 1e-4
"""|ψ(t_k) − ψ(t_{k−1})| below which the relative heading counts as constant over one step [rad] (AoA1, 000 eq.
12-13). AoA1 predicts TX2(t + Δt) from TX1's displacement; a heading change Δψ moves TX2 by D·Δψ = 0.16 mm at the
tolerance."""

MIN_DISTANCE = 1.0
"""Far-field limit of 000 A4 / Section II-B: every TX→RX distance must be at least 1 m."""

FOV_DEG = 80.0
"""Receiver half field of view (000 Table I: ±80°)."""


def wrap_angle(a) -> np.ndarray:
    """Wrap angles to (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2.0 * np.pi)


@dataclass(frozen=True)
class VehicleBody:
    """A car body with two light units on one face.

    Parameters
    ----------
    length : float [m]
        Overall length (000 Table I: 5 m).
    wheelbase : float [m]
        Rear-to-front axle distance ℓ (2.9 m).
    rear_overhang : float [m]
        Rear face to rear axle (1.1 m); the front overhang is length − wheelbase − rear_overhang (1.0 m).
    light_separation : float [m]
        Distance between the two light units of the face (L for the ego, D for the target; 1.6 m).
    max_steer : float [rad]
        Physical steering limit passed to the :class:`~scenarios.kinematics.BicycleModel` (35°).
    """

    length: float = 5.0
    wheelbase: float = 2.9
    rear_overhang: float = 1.1
    light_separation: float = 1.6
    max_steer: float = math.radians(35.0)

    def __post_init__(self) -> None:
        require_positive("length", self.length)
        require_positive("wheelbase", self.wheelbase)
        require_positive("rear_overhang", self.rear_overhang, allow_zero=True)
        require_positive("light_separation", self.light_separation)
        front = self.length - self.wheelbase - self.rear_overhang
        if front < 0:
            raise ScenarioError(f"wheelbase + rear_overhang must not exceed length = {self.length!r} m, got "
                                f"{self.wheelbase!r} + {self.rear_overhang!r}")

    @property
    def model(self) -> BicycleModel:
        return BicycleModel(wheelbase=self.wheelbase, max_steer=self.max_steer)

    @property
    def front(self) -> float:
        """Forward coordinate of the front face in the body frame [m]."""
        return self.length - self.rear_overhang

    @property
    def rear(self) -> float:
        """Forward coordinate of the rear face in the body frame [m]."""
        return -self.rear_overhang

    def front_lights(self) -> np.ndarray:
        """Body offsets (forward, left) of the front-left and front-right units, shape (2, 2) [m]."""
        h = 0.5 * self.light_separation
        return np.array([[self.front, h], [self.front, -h]])

    def rear_lights(self) -> np.ndarray:
        """Body offsets (forward, left) of the rear-left and rear-right units, shape (2, 2) [m]."""
        h = 0.5 * self.light_separation
        return np.array([[self.rear, h], [self.rear, -h]])


@dataclass(frozen=True)
class VehicleScenario(OnTimeBase):
    """Ground truth of a two-vehicle (ego + target ahead) scenario and the link geometry at every step.

    All arrays are time-major and read-only. Index ``[k, i, j]`` = step k, RX i+1, TX j+1 (the paper's d_ij,
    θ_ij: TX j → RX i).

    Attributes
    ----------
    name, rate_hz, t
        As in :class:`.kinematics.OnTimeBase`.
    ego_pose, target_pose : (n, 3) [m, m, rad]
        Rear-axle centre (x, y) and heading (counter-clockwise from the road's +x, the driving direction) in the
        road frame (Y to the left).
    tx : (n, 2, 2) [m]
        ``tx[k, j] = (x1j, y1j)``: TX j+1 in the ego frame (origin RX1, +x to RX2, +y forward).
    rx : (2, 2) [m]
        ``[[0, 0], [L, 0]]``.
    relative_heading : (n,) [rad]
        ψ = target heading − ego heading.
    distance, aoa, irradiance, incidence : (n, 2, 2) [m, rad, rad, rad]
        d_ij, θ_ij, irradiance angle at TX j towards RX i, incidence angle at RX i from TX j (module docstring).
    ego_step_distance, target_step_distance : (n,) [m]
        Path length of each vehicle's rear-axle centre since the previous step (0 at step 0): AoA1 odometry
        d_rr, d_tt of 000 eq. (11). For the straight constant-heading motion where AoA1 applies every body point
        travels the same distance.
    gap : (n,) [m]
        Longitudinal gap: y of the target's rear-centre (midpoint of TX1, TX2) in the ego frame; equal to y11 for
        parallel vehicles.
    L, D : float [m]
    parallel : (n,) bool
        |ψ| < ``parallel_tol`` (PDoA's assumption, 000 Section II-C).
    constant_heading : (n,) bool
        |ψ_k − ψ_{k−1}| ≤ ``heading_step_tol`` over the step ending at k (AoA1, 000 eq. 12-13); False at step 0,
        which has no previous step.
    far_field : (n,) bool
        Every d_ij ≥ ``min_distance`` (000 A4, point-source approximation).
    in_fov : (n,) bool
        Every TX inside every RX's field of view: |incidence| ≤ ``fov``.
    tx_facing : (n,) bool
        Every TX beam faces every RX: |irradiance| < 90° (otherwise the Lambertian TX sends no power there).
    tx1_relative_velocity : (n, 2) [m/s]
        d/dt of (x11, y11) as seen in the rotating ego frame, computed analytically from the two bicycles' states
        and inputs: ṗ = R_eᵀ (v_TX1 − v_RX1) + ω_e (p_y, −p_x).
    relative_yaw_rate : (n,) [rad/s]
        dψ/dt = ω_target − ω_ego (analytic).
    ego_speed, target_speed : (n,) [m/s]
    ego_yaw_rate, target_yaw_rate : (n,) [rad/s]
    ego_steer, target_steer : (n,) [rad]
    parallel_tol, heading_step_tol, min_distance, fov : float
        The tolerances used for the flags ([rad], [rad], [m], [rad]).
    parameters : Mapping[str, float]
        The scenario's design parameters (SI units), for reports.
    """

    ego_pose: np.ndarray
    target_pose: np.ndarray
    tx: np.ndarray
    rx: np.ndarray
    relative_heading: np.ndarray
    distance: np.ndarray
    aoa: np.ndarray
    irradiance: np.ndarray
    incidence: np.ndarray
    ego_step_distance: np.ndarray
    target_step_distance: np.ndarray
    gap: np.ndarray
    L: float
    D: float
    parallel: np.ndarray
    constant_heading: np.ndarray
    far_field: np.ndarray
    in_fov: np.ndarray
    tx_facing: np.ndarray
    tx1_relative_velocity: np.ndarray
    relative_yaw_rate: np.ndarray
    ego_speed: np.ndarray
    target_speed: np.ndarray
    ego_yaw_rate: np.ndarray
    target_yaw_rate: np.ndarray
    ego_steer: np.ndarray
    target_steer: np.ndarray
    parallel_tol: float = PARALLEL_TOL
    heading_step_tol: float = HEADING_STEP_TOL
    min_distance: float = MIN_DISTANCE
    fov: float = math.radians(FOV_DEG)
    parameters: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))

    def summary(self) -> dict:
        """Duration, steps, gap / distance / relative-heading ranges and validity counts (for the CLI)."""
        psi_deg = np.degrees(self.relative_heading)
        return {
            "name": self.name,
            "rate_hz": self.rate_hz,
            "duration_s": self.duration,
            "steps": self.n_steps,
            "gap_m": (float(self.gap.min()), float(self.gap.max())),
            "distance_m": (float(self.distance.min()), float(self.distance.max())),
            "relative_heading_deg": (float(psi_deg.min()), float(psi_deg.max())),
            "counts": {name: int(np.count_nonzero(getattr(self, name)))
                       for name in ("parallel", "constant_heading", "far_field", "in_fov", "tx_facing")},
        }


def _ego_frame(points, origin, heading) -> np.ndarray:
    """Road-frame points (n, ..., 2) → ego frame (origin (n, 2), heading (n,)); +x = ego right, +y = forward."""
    c, s = np.cos(heading), np.sin(heading)
    shape = (-1,) + (1,) * (points.ndim - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    rel = points - origin.reshape((origin.shape[0],) + (1,) * (points.ndim - 2) + (2,))
    return np.stack([rel[..., 0] * s - rel[..., 1] * c, rel[..., 0] * c + rel[..., 1] * s], axis=-1)


def _signed_angle(a, b) -> np.ndarray:
    """Counter-clockwise angle from vector a to vector b (road frame, last axis = xy), in (−π, π]."""
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    return wrap_angle(np.arctan2(cross, dot))


def vehicle_scenario(name: str, rate_hz: float, ego: BicycleTrajectory, target: BicycleTrajectory,
                     ego_body: VehicleBody, target_body: VehicleBody, *, fov_deg: float = FOV_DEG,
                     parallel_tol: float = PARALLEL_TOL, heading_step_tol: float = HEADING_STEP_TOL,
                     min_distance: float = MIN_DISTANCE, parameters: Mapping[str, float] | None = None,
                     ) -> VehicleScenario:
    """Assemble a :class:`VehicleScenario` from the two sampled bicycles.

    Parameters
    ----------
    name : str
    rate_hz : float [Hz]
    ego, target : BicycleTrajectory
        Sampled on the same time base.
    ego_body, target_body : VehicleBody
        ``ego_body.light_separation`` is L (receivers, front face), ``target_body.light_separation`` is D
        (transmitters, rear face).
    fov_deg : float [deg]
        Receiver half field of view for ``in_fov`` (0, 90].
    parallel_tol, heading_step_tol : float [rad]
        Tolerances of ``parallel`` and ``constant_heading`` (> 0).
    min_distance : float [m]
        Far-field limit (> 0).
    parameters : mapping, optional
        Design parameters stored with the result.
    """
    if ego.t.shape != target.t.shape or not np.array_equal(ego.t, target.t):
        raise ScenarioError("ego and target trajectories must share one time base")
    fov = math.radians(require_range("fov_deg", fov_deg, 0.0, 90.0, open_lo=True))
    parallel_tol = require_positive("parallel_tol", parallel_tol)
    heading_step_tol = require_positive("heading_step_tol", heading_step_tol)
    min_distance = require_positive("min_distance", min_distance)
    L = float(ego_body.light_separation)
    D = float(target_body.light_separation)

    rx_body = ego_body.front_lights()      # RX1 front-left, RX2 front-right
    tx_body = target_body.rear_lights()    # TX1 rear-left, TX2 rear-right
    rx_road = np.stack([ego.point_position(o) for o in rx_body], axis=1)       # (n, i, 2)
    tx_road = np.stack([target.point_position(o) for o in tx_body], axis=1)    # (n, j, 2)
    h_e, h_t = ego.heading, target.heading

    tx = _ego_frame(tx_road, rx_road[:, 0], h_e)                               # (n, j, 2)
    rx = np.array([[0.0, 0.0], [L, 0.0]])
    psi = wrap_angle(h_t - h_e)

    # angles in the road frame, independently of the ego-frame coordinates above
    los = tx_road[:, None, :, :] - rx_road[:, :, None, :]                     # RX i → TX j, (n, i, j, 2)
    distance = np.hypot(los[..., 0], los[..., 1])
    fwd_e = np.stack([np.cos(h_e), np.sin(h_e)], axis=-1)[:, None, None, :]
    right_e = np.stack([np.sin(h_e), -np.cos(h_e)], axis=-1)[:, None, None, :]
    beam = -np.stack([np.cos(h_t), np.sin(h_t)], axis=-1)[:, None, None, :]   # tail lights shine backwards
    aoa = wrap_angle(_signed_angle(np.broadcast_to(right_e, los.shape), los))
    incidence = -_signed_angle(np.broadcast_to(fwd_e, los.shape), los)
    irradiance = _signed_angle(np.broadcast_to(beam, los.shape), -los)

    # analytic relative velocity of TX1 in the rotating ego frame
    v_tx1 = target.point_velocity(tx_body[0])
    v_rx1 = ego.point_velocity(rx_body[0])
    dv = v_tx1 - v_rx1
    p = tx[:, 0]
    w_e = ego.yaw_rate
    vel = np.stack([dv[:, 0] * np.sin(h_e) - dv[:, 1] * np.cos(h_e) + w_e * p[:, 1],
                    dv[:, 0] * np.cos(h_e) + dv[:, 1] * np.sin(h_e) - w_e * p[:, 0]], axis=-1)

    dpsi = np.abs(wrap_angle(np.diff(psi)))
    constant_heading = np.concatenate([[False], dpsi <= heading_step_tol])
    mid = 0.5 * (tx[:, 0] + tx[:, 1])
    return freeze_arrays(VehicleScenario(
        name=name, rate_hz=float(rate_hz), t=ego.t.copy(), ego_pose=ego.pose.copy(), target_pose=target.pose.copy(),
        tx=tx, rx=rx, relative_heading=psi, distance=distance, aoa=aoa, irradiance=irradiance, incidence=incidence,
        ego_step_distance=ego.step_distance, target_step_distance=target.step_distance, gap=mid[:, 1], L=L, D=D,
        parallel=np.abs(psi) < parallel_tol, constant_heading=constant_heading,
        far_field=np.all(distance >= min_distance, axis=(1, 2)),
        in_fov=np.all(np.abs(incidence) <= fov, axis=(1, 2)),
        tx_facing=np.all(np.abs(irradiance) < 0.5 * np.pi, axis=(1, 2)),
        tx1_relative_velocity=vel, relative_yaw_rate=target.yaw_rate - ego.yaw_rate,
        ego_speed=ego.speed.copy(), target_speed=target.speed.copy(), ego_yaw_rate=ego.yaw_rate.copy(),
        target_yaw_rate=target.yaw_rate.copy(), ego_steer=ego.steer.copy(), target_steer=target.steer.copy(),
        parallel_tol=parallel_tol, heading_step_tol=heading_step_tol, min_distance=min_distance, fov=fov,
        parameters=MappingProxyType(dict(parameters or {}))))


def freeze_arrays(result):
    """Freeze the arrays of a result dataclass too (``frozen=True`` only protects the attributes)."""
    for value in vars(result).values():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    return result
