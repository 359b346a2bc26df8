"""A platoon chain: N vehicles in one lane, each follower tracking the vehicle ahead of it over VLC.

Vehicles are numbered from the front: 0 is the leader, N − 1 the tail. Every vehicle is a 5 m car of
:mod:`scenarios.highway` (receivers on its front face, L apart; transmitters on its rear face, D apart), driven by
the kinematic bicycle of :mod:`scenarios.kinematics` on a straight road with zero steering.

Link i (i = 1 … N − 1) is the pair (ego = vehicle i, target = vehicle i − 1): a
:class:`~scenarios.vehicles.VehicleScenario` built by :func:`scenarios.vehicles.vehicle_scenario`, so every
pair model, validity flag and procedure applies to it unchanged. Its gap (receiver line of vehicle i to the
rear-centre of vehicle i − 1) grows smoothly from ``gap_start`` + (i − 1) ``gap_step`` to ``gap_end`` + (i − 1)
``gap_step`` over the scenario with the raised-cosine relative speed of ``platoon`` (000 Fig. 4): the tail drives at
``ego_speed``, and vehicle j's speed is the tail's plus the relative-speed bumps of every link behind it. With
N = 2 the single link is ``platoon`` with the same parameters, bit for bit (the same profiles and start poses).

``scenarios.get("platoon-chain", link=i)`` returns link i alone (the pair a tracker runs on);
``link=0`` (default) returns the whole :class:`ChainScenario`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .errors import ScenarioError, require_finite, require_positive
from .highway import EGO_SPEED, RATE_HZ, driving_start, rear_axle_from_rear_centre
from .kinematics import OnTimeBase
from .profiles import Constant, RaisedCosineBump
from .vehicles import (
    FOV_DEG,
    HEADING_STEP_TOL,
    MIN_DISTANCE,
    PARALLEL_TOL,
    VehicleBody,
    VehicleScenario,
    freeze_arrays,
    vehicle_scenario,
)

MIN_VEHICLES = 2
MAX_VEHICLES = 10


def _whole(value) -> bool:
    """An integer, or a float with an integral value (``--set n_vehicles=5`` parses as 5.0); not a bool."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        return False
    return math.isfinite(value) and float(value).is_integer()


def rx1_from_tx1(rx_body: VehicleBody, tx_body: VehicleBody) -> np.ndarray:
    """o: a vehicle's own RX1 relative to its own TX1, in its ego frame (000 Fig. 1: +x right, +y forward) [m].

    The body frame is (forward, left), the ego frame (right, forward); for the corner lights of
    :mod:`scenarios.vehicles` this is (−(L − D)/2, vehicle length).
    """
    rx1 = rx_body.front_lights()[0]
    tx1 = tx_body.rear_lights()[0]
    return np.array([-(rx1[1] - tx1[1]), rx1[0] - tx1[0]])


@dataclass(frozen=True)
class ChainScenario(OnTimeBase):
    """Ground truth of a platoon chain (module docstring). Arrays are time-major and read-only.

    Attributes
    ----------
    name, rate_hz, t
        As in :class:`.kinematics.OnTimeBase`.
    poses : (N, n, 3) [m, m, rad]
        Rear-axle centre and heading of every vehicle in the road frame, leader first.
    links : tuple of VehicleScenario
        ``links[i − 1]`` is link i (ego = vehicle i, target = vehicle i − 1).
    rx1_from_tx1 : (2,) [m]
        o of :func:`rx1_from_tx1` (every vehicle has the same body).
    leader_tx1 : (N − 1, n, 2) [m]
        The leader's TX1 in the ego frame of follower k (row k − 1), from the road-frame geometry: the truth
        of the composed chain (:mod:`tracking.models.pose_composition`).
    parameters : Mapping[str, float]
    """

    poses: np.ndarray
    links: tuple
    rx1_from_tx1: np.ndarray
    leader_tx1: np.ndarray
    parameters: MappingProxyType = field(default_factory=lambda: MappingProxyType({}))

    @property
    def n_vehicles(self) -> int:
        return int(self.poses.shape[0])

    def summary(self) -> dict:
        """Duration, steps and each link's summary (for the CLI)."""
        return {"name": self.name, "rate_hz": self.rate_hz, "duration_s": self.duration, "steps": self.n_steps,
                "n_vehicles": self.n_vehicles, "links": [link.summary() for link in self.links]}


def platoon_chain(*, n_vehicles: int = 4, link: int = 0, rate_hz: float = RATE_HZ, duration: float = 6.0,
                  ego_speed: float = EGO_SPEED, gap_start: float = 5.0, gap_end: float = 18.0,
                  gap_step: float = 0.0, lateral_offset: float = 0.0, L: float = 1.6, D: float = 1.6,
                  fov_deg: float = FOV_DEG, vehicle_length: float = 5.0, wheelbase: float = 2.9,
                  rear_overhang: float = 1.1, max_steer_deg: float = 35.0, parallel_tol: float = PARALLEL_TOL,
                  heading_step_tol: float = HEADING_STEP_TOL,
                  min_distance: float = MIN_DISTANCE) -> ChainScenario | VehicleScenario:
    """A platoon of ``n_vehicles`` (module docstring); with ``link`` ≥ 1 only that link's pair scenario.

    Parameters
    ----------
    n_vehicles : int
        N, 2 … 10 (4).
    link : int
        0: the whole chain; i in 1 … N − 1: link i as a VehicleScenario (ego = vehicle i, target = vehicle i − 1).
    rate_hz, duration : float [Hz], [s]
        200 Hz, 6 s.
    ego_speed : float [m/s]
        Speed of the tail vehicle N − 1 (27.78 m/s).
    gap_start, gap_end : float [m]
        Gap of link 1 at t = 0 and t = T (5 m, 18 m), > 0.
    gap_step : float [m]
        Added to both gaps of each link further back: link i has gap_start + (i − 1) gap_step (0 m).
    lateral_offset : float [m]
        Lateral offset of each vehicle's centre line from the one behind it (0 m: one lane).
    L, D, fov_deg, vehicle_length, wheelbase, rear_overhang, max_steer_deg, parallel_tol, heading_step_tol,
    min_distance
        As in :func:`scenarios.highway.platoon`.
    """
    if not (_whole(n_vehicles) and MIN_VEHICLES <= n_vehicles <= MAX_VEHICLES):
        raise ScenarioError(f"n_vehicles must be an integer in [{MIN_VEHICLES}, {MAX_VEHICLES}], got {n_vehicles!r}")
    n_vehicles = int(n_vehicles)
    if not (_whole(link) and 0 <= link <= n_vehicles - 1):
        raise ScenarioError(f"link must be an integer in [0, {n_vehicles - 1}] (0: the whole chain), got {link!r}")
    link = int(link)
    rx_body, tx_body, t, ego_speed = driving_start(rate_hz, duration, ego_speed, L, D, vehicle_length, wheelbase,
                                                   rear_overhang, max_steer_deg)
    gap_start = require_positive("gap_start", gap_start)
    gap_end = require_positive("gap_end", gap_end)
    gap_step = require_finite("gap_step", gap_step)
    lateral_offset = require_finite("lateral_offset", lateral_offset)
    T = float(t[-1])
    starts = [gap_start + (i - 1) * gap_step if i > 1 else gap_start for i in range(1, n_vehicles)]
    ends = [gap_end + (i - 1) * gap_step if i > 1 else gap_end for i in range(1, n_vehicles)]
    if min(starts) <= 0 or min(ends) <= 0:
        raise ScenarioError(f"gap_step = {gap_step!r} m makes a link's gap <= 0 over {n_vehicles} vehicles; choose "
                            f"gap_step > {-min(gap_start, gap_end) / max(n_vehicles - 2, 1):.3f} m")
    dv_max = [2.0 * (e - s) / T for s, e in zip(starts, ends)]          # link i's raised-cosine relative speed
    # vehicle j's speed bump is the sum of the links behind it (j + 1 … N − 1); its start pose follows from the
    # start of the one behind it, so a single link integrates only its own two vehicles
    speeds, start_poses = [Constant(ego_speed)] * n_vehicles, [(0.0, 0.0, 0.0)] * n_vehicles
    bump = 0.0
    for j in range(n_vehicles - 2, -1, -1):
        bump = bump + dv_max[j]
        if ego_speed + bump <= 0:
            raise ScenarioError(f"gap_end = {gap_end!r} m would need vehicle {j}'s speed {ego_speed + bump:.3f} m/s "
                                "<= 0; choose a larger gap_end")
        speeds[j] = RaisedCosineBump(base=ego_speed, peak=ego_speed + bump, t0=0.0, t1=T) if bump != 0.0 \
            else Constant(ego_speed)
        behind = start_poses[j + 1]
        start_poses[j] = rear_axle_from_rear_centre(tx_body, behind[0] + rx_body.front + starts[j],
                                                    behind[1] + lateral_offset, 0.0)
    needed = range(n_vehicles) if not link else (int(link) - 1, int(link))
    trajectories = {j: (rx_body if j == n_vehicles - 1 else tx_body).model.simulate(
        t, speeds[j], Constant(0.0), start_poses[j]) for j in needed}
    params = dict(n_vehicles=n_vehicles, rate_hz=float(rate_hz), duration=float(duration), ego_speed=ego_speed,
                  gap_start=gap_start, gap_end=gap_end, gap_step=gap_step, lateral_offset=lateral_offset, L=L, D=D)

    def pair(i: int) -> VehicleScenario:
        return vehicle_scenario("platoon-chain", rate_hz, trajectories[i], trajectories[i - 1], rx_body, tx_body,
                                fov_deg=fov_deg, parallel_tol=parallel_tol, heading_step_tol=heading_step_tol,
                                min_distance=min_distance, parameters={**params, "link": i})
    if link:
        return pair(int(link))
    links = tuple(pair(i) for i in range(1, n_vehicles))
    leader_tx1 = np.stack([_leader_tx1(trajectories[0], trajectories[k], rx_body, tx_body)
                           for k in range(1, n_vehicles)])
    return freeze_arrays(ChainScenario(
        name="platoon-chain", rate_hz=float(rate_hz), t=t.copy(),
        poses=np.stack([trajectories[j].pose for j in range(n_vehicles)]),
        links=links, rx1_from_tx1=rx1_from_tx1(rx_body, tx_body), leader_tx1=leader_tx1,
        parameters=MappingProxyType(params)))


def _leader_tx1(leader, follower, rx_body: VehicleBody, tx_body: VehicleBody) -> np.ndarray:
    """The leader's TX1 in the follower's ego frame (origin its RX1, +x its right, +y forward), (n, 2) [m]."""
    tx1 = leader.point_position(tx_body.rear_lights()[0])
    rx1 = follower.point_position(rx_body.front_lights()[0])
    h = follower.heading
    rel = tx1 - rx1
    return np.stack([rel[:, 0] * np.sin(h) - rel[:, 1] * np.cos(h), rel[:, 0] * np.cos(h) + rel[:, 1] * np.sin(h)],
                    axis=-1)
