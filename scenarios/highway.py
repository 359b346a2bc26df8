"""The three highway scenarios of 000 Section IV (Figs. 4-6), built from two kinematic bicycles.

Road and vehicles (all scenarios): a straight highway with 3.5 m lanes; road frame X forward, Y left, the ego on
the lane centre Y = 0 driving straight along +X at 100 km/h (27.78 m/s), its rear axle at the origin at t = 0.
Both vehicles are 5 m cars (000 Table I; wheelbase 2.9 m, rear overhang 1.1 m, front overhang 1.0 m, steering
limit 35°) with L = D = 1.6 m between the light units at the corners (ego receivers front, target transmitters
rear: :mod:`scenarios.vehicles`). The *gap* is the longitudinal distance from the ego's receiver line to the
target's rear-centre (the midpoint of its two tail lights), i.e. y of that midpoint in the ego frame; for parallel
vehicles it is the y distance between the RX line and the TX line. Sampling: 200 Hz, t = k / rate.

``platoon`` (000 Fig. 4, Scenario 1)
    Same lane, both straight and longitudinally parallel (ψ = 0 exactly). The target's speed is the ego's plus a
    raised-cosine bump Δv(t) = Δv_max (1 − cos 2πt/T) / 2 (zero relative speed and acceleration at both ends) with
    Δv_max = 2 (gap_end − gap_start) / T, so the gap grows smoothly from 5 m to 18 m over T = 6 s
    (Δv_max = 4.33 m/s, peak relative acceleration π Δv_max / T = 2.27 m/s²).
``join`` (000 Fig. 5, Scenario 2)
    The target starts at close range in the adjacent (left) lane, rear-centre 3 m ahead of the ego's receivers and
    3.5 m to the left, and drives a straight oblique path at constant speed and constant heading (zero steering)
    that brings its rear-centre onto the ego's lane centre 5 m ahead after T = 2 s. The relative heading is
    therefore constant and non-zero: ψ = atan2(−3.5, v_ego T + 2) = −3.48° (target speed 28.83 m/s).
``lane-change`` (000 Fig. 6, Scenario 3)
    The target leads on the left lane (rear-centre 10 m ahead of the ego's receivers, 3.5 m left, straight, at the
    ego's speed) and starts an evasive lane change towards the right lane while braking heavily, ``lead_in`` =
    0.2 s before the scenario window opens at t = 0 (so the manoeuvre is already under way "early on"):
    deceleration 6 m/s² reached through a 0.2 s raised-cosine brake ramp, and steering
    δ(t) = −δ₀ sin(2π(t + 0.2 s) / 2 s), one full-period lane-change steer of 2 s. ψ varies throughout the 1 s
    window: it falls from −0.9° to −9.0° while the target steers right (until t = 0.8 s) and rises again during
    the counter-steer (−8.3° at t = 1 s). δ₀ = atan(a_y ℓ / v₀²) = 1.57° for a_y = 7.5 m/s² at the initial
    speed (the realised peak lateral acceleration is 6.3 m/s², the target having slowed when the steer peaks);
    braking plus steering stay inside the friction circle of a dry road (peak √(a_x² + a_y²) ≈ 8.7 m/s² < 1 g),
    which a kinematic model does not enforce by itself.

    As the target yaws right its rear swings out and its m = 11 tail-light beam (20° half-power angle) turns away
    from the ego's receivers, which sit behind it and to the right: the received power falls while the gap closes
    (10 m → 6.2 m), until the target's lateral motion re-aligns the beam. With these friction-limited inputs the
    total received power (four links) bottoms out 8 % below its t = 0 value at t ≈ 0.29 s, and the weakest link
    (TX1 → RX2) 28 % below at t ≈ 0.45 s (checked in ``tests/scenarios/test_highway.py``). 000 Fig. 6 reports
    degradation up to the 0.2 s mark; a deeper or earlier dip needs yaw rates beyond tyre friction at 100 km/h.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ScenarioError, require_finite, require_positive, require_range
from .kinematics import time_base
from .profiles import Constant, RaisedCosineBump, RampedBraking, SinePulse, Sum
from .vehicles import (
    FOV_DEG,
    HEADING_STEP_TOL,
    MIN_DISTANCE,
    PARALLEL_TOL,
    VehicleBody,
    VehicleScenario,
    vehicle_scenario,
)

LANE_WIDTH = 3.5
"""Lane width [m]."""

EGO_SPEED = 100.0 / 3.6
"""Ego speed [m/s] (100 km/h)."""

RATE_HZ = 200.0
"""Estimation rate of 000 Section IV [Hz]."""


def vehicle_bodies(L, D, vehicle_length, wheelbase, rear_overhang, max_steer_deg) -> tuple[VehicleBody, VehicleBody]:
    """The receiving and transmitting car bodies of the driving scenarios, each parameter checked by name."""
    L = require_positive("L", L)
    D = require_positive("D", D)
    max_steer = math.radians(require_range("max_steer_deg", max_steer_deg, 0.0, 90.0, open_lo=True, open_hi=True))
    common = dict(length=require_positive("vehicle_length", vehicle_length),
                  wheelbase=require_positive("wheelbase", wheelbase),
                  rear_overhang=require_positive("rear_overhang", rear_overhang, allow_zero=True),
                  max_steer=max_steer)
    return VehicleBody(light_separation=L, **common), VehicleBody(light_separation=D, **common)


def driving_start(rate_hz, duration, ego_speed, L, D, vehicle_length, wheelbase, rear_overhang,
                  max_steer_deg) -> tuple[VehicleBody, VehicleBody, np.ndarray, float]:
    """What every driving scenario starts from, checked in this order: the receiving and transmitting car bodies
    (:func:`vehicle_bodies`), the time base and the ego speed (> 0) [m/s]."""
    ego_body, target_body = vehicle_bodies(L, D, vehicle_length, wheelbase, rear_overhang, max_steer_deg)
    return ego_body, target_body, time_base(rate_hz, duration), require_positive("ego_speed", ego_speed)


def lane_offset(name: str, value) -> float:
    """A lateral offset from the ego's lane centre within three lanes either side [m]."""
    return require_range(name, value, -3 * LANE_WIDTH, 3 * LANE_WIDTH)


def straight_ego(body: VehicleBody, t, speed: float):
    """The ego's trajectory: straight along the road X axis from the origin at constant ``speed``."""
    return body.model.simulate(t, Constant(speed), Constant(0.0), (0.0, 0.0, 0.0))


def rear_axle_from_rear_centre(body: VehicleBody, x, y, heading) -> tuple[float, float, float]:
    """Pose of the rear axle whose rear-face centre is at (x, y) with the given heading."""
    o = body.rear_overhang
    return x + o * math.cos(heading), y + o * math.sin(heading), heading


def _finish(name, rate_hz, ego, target, ego_body, target_body, fov_deg, parallel_tol, heading_step_tol,
            min_distance, parameters) -> VehicleScenario:
    return vehicle_scenario(name, rate_hz, ego, target, ego_body, target_body, fov_deg=fov_deg,
                            parallel_tol=parallel_tol, heading_step_tol=heading_step_tol,
                            min_distance=min_distance, parameters=parameters)


def platoon(*, rate_hz: float = RATE_HZ, duration: float = 6.0, ego_speed: float = EGO_SPEED,
            gap_start: float = 5.0, gap_end: float = 18.0, lateral_offset: float = 0.0, L: float = 1.6,
            D: float = 1.6, fov_deg: float = FOV_DEG, vehicle_length: float = 5.0, wheelbase: float = 2.9,
            rear_overhang: float = 1.1, max_steer_deg: float = 35.0, parallel_tol: float = PARALLEL_TOL,
            heading_step_tol: float = HEADING_STEP_TOL, min_distance: float = MIN_DISTANCE) -> VehicleScenario:
    """Scenario 1 of 000 (Fig. 4): straight same-lane platooning, the target pulling away from 5 m to 18 m.

    Parameters
    ----------
    rate_hz : float [Hz]
        Sampling rate (200).
    duration : float [s]
        T (6 s).
    ego_speed : float [m/s]
        Constant ego speed (27.78 m/s = 100 km/h).
    gap_start, gap_end : float [m]
        Gap at t = 0 and t = T (5 m, 18 m); both > 0.
    lateral_offset : float [m]
        Lateral offset of the target's centre line from the ego's (road Y, positive left; 0 = centred in the same
        lane, as 000). With L = D and no offset, TX1 is exactly ahead of RX1 and moves along its bearing: AoA1 then
        sees no parallax and its Fisher information is singular (see ``tracking.studies.bounds``).
    L, D : float [m]
        Receiver and transmitter separations (1.6 m).
    fov_deg : float [deg]
        Receiver half field of view (80°).
    vehicle_length, wheelbase, rear_overhang : float [m]
        Car body (5, 2.9, 1.1 m).
    max_steer_deg : float [deg]
        Physical steering limit (35°).
    parallel_tol, heading_step_tol, min_distance : float
        Tolerances of the validity flags (see :mod:`scenarios.vehicles`).

    Returns
    -------
    VehicleScenario
    """
    ego_body, target_body, t, ego_speed = driving_start(rate_hz, duration, ego_speed, L, D, vehicle_length, wheelbase,
                                                        rear_overhang, max_steer_deg)
    gap_start = require_positive("gap_start", gap_start)
    gap_end = require_positive("gap_end", gap_end)
    T = float(t[-1])
    dv_max = 2.0 * (gap_end - gap_start) / T
    if ego_speed + dv_max <= 0:
        raise ScenarioError(f"gap_end = {gap_end!r} m would need a target speed {ego_speed + dv_max:.3f} m/s <= 0; "
                            f"choose gap_end > {gap_start - ego_speed * T / 2:.3f} m")
    target_speed = RaisedCosineBump(base=ego_speed, peak=ego_speed + dv_max, t0=0.0, t1=T)
    ego = straight_ego(ego_body, t, ego_speed)
    lateral_offset = require_finite("lateral_offset", lateral_offset)
    start = rear_axle_from_rear_centre(target_body, ego_body.front + gap_start, lateral_offset, 0.0)
    target = target_body.model.simulate(t, target_speed, Constant(0.0), start)
    params = dict(rate_hz=float(rate_hz), duration=float(duration), ego_speed=ego_speed, gap_start=gap_start,
                  gap_end=gap_end, lateral_offset=lateral_offset,
                  relative_speed_peak=dv_max, relative_acceleration_peak=math.pi * dv_max / T,
                  L=ego_body.light_separation, D=target_body.light_separation)
    return _finish("platoon", rate_hz, ego, target, ego_body, target_body, fov_deg, parallel_tol,
                   heading_step_tol, min_distance, params)


def join(*, rate_hz: float = RATE_HZ, duration: float = 2.0, ego_speed: float = EGO_SPEED,
         gap_start: float = 3.0, gap_end: float = 5.0, lateral_start: float = LANE_WIDTH, lateral_end: float = 0.0,
         L: float = 1.6, D: float = 1.6, fov_deg: float = FOV_DEG, vehicle_length: float = 5.0,
         wheelbase: float = 2.9, rear_overhang: float = 1.1, max_steer_deg: float = 35.0,
         parallel_tol: float = PARALLEL_TOL, heading_step_tol: float = HEADING_STEP_TOL,
         min_distance: float = MIN_DISTANCE) -> VehicleScenario:
    """Scenario 2 of 000 (Fig. 5): the target joins in front of the ego with a constant non-zero heading difference.

    The target's rear-centre moves on a straight line from (gap_start, lateral_start) to (gap_end, lateral_end)
    relative to the ego's receiver line and lane centre (lateral positive to the left) at constant speed and zero
    steering, so ψ = atan2(lateral_end − lateral_start, ego_speed · T + gap_end − gap_start) is constant.

    Parameters
    ----------
    rate_hz, duration : float [Hz], [s]
        200 Hz, T = 2 s.
    ego_speed : float [m/s]
        27.78 m/s.
    gap_start, gap_end : float [m]
        Gap at t = 0 and t = T (3 m, 5 m); > 0.
    lateral_start, lateral_end : float [m]
        Lateral offset of the target's rear-centre from the ego's lane centre at t = 0 and t = T (3.5 m = adjacent
        left lane, 0 m = in front of the ego); they must differ (otherwise the vehicles are parallel).
    L, D, fov_deg, vehicle_length, wheelbase, rear_overhang, max_steer_deg, parallel_tol, heading_step_tol,
    min_distance
        As in :func:`platoon`.
    """
    ego_body, target_body, t, ego_speed = driving_start(rate_hz, duration, ego_speed, L, D, vehicle_length, wheelbase,
                                                        rear_overhang, max_steer_deg)
    gap_start = require_positive("gap_start", gap_start)
    gap_end = require_positive("gap_end", gap_end)
    lateral_start = lane_offset("lateral_start", lateral_start)
    lateral_end = lane_offset("lateral_end", lateral_end)
    T = float(t[-1])
    dx = ego_speed * T + gap_end - gap_start
    dy = lateral_end - lateral_start
    if dy == 0.0:
        raise ScenarioError(f"lateral_end must differ from lateral_start = {lateral_start!r} m (join needs a "
                            f"non-zero heading difference), got {lateral_end!r}")
    if dx <= 0:
        raise ScenarioError(f"gap_end = {gap_end!r} m would make the target drive backwards; choose gap_end > "
                            f"{gap_start - ego_speed * T:.3f} m")
    heading = math.atan2(dy, dx)
    speed = math.hypot(dx, dy) / T
    ego = straight_ego(ego_body, t, ego_speed)
    start = rear_axle_from_rear_centre(target_body, ego_body.front + gap_start, lateral_start, heading)
    target = target_body.model.simulate(t, Constant(speed), Constant(0.0), start)
    params = dict(rate_hz=float(rate_hz), duration=float(duration), ego_speed=ego_speed, target_speed=speed,
                  gap_start=gap_start, gap_end=gap_end, lateral_start=lateral_start, lateral_end=lateral_end,
                  relative_heading=heading, L=ego_body.light_separation, D=target_body.light_separation)
    return _finish("join", rate_hz, ego, target, ego_body, target_body, fov_deg, parallel_tol, heading_step_tol,
                   min_distance, params)


def lane_change(*, rate_hz: float = RATE_HZ, duration: float = 1.0, ego_speed: float = EGO_SPEED,
                target_speed: float = EGO_SPEED, gap_start: float = 10.0, lateral_start: float = LANE_WIDTH,
                decel: float = 6.0, brake_ramp: float = 0.2, lane_change_period: float = 2.0,
                lateral_acceleration: float = 7.5, steer_amplitude: float | None = None, lead_in: float = 0.2,
                L: float = 1.6,
                D: float = 1.6, fov_deg: float = FOV_DEG, vehicle_length: float = 5.0, wheelbase: float = 2.9,
                rear_overhang: float = 1.1, max_steer_deg: float = 35.0, parallel_tol: float = PARALLEL_TOL,
                heading_step_tol: float = HEADING_STEP_TOL, min_distance: float = MIN_DISTANCE) -> VehicleScenario:
    """Scenario 3 of 000 (Fig. 6): the leading target on the left lane brakes heavily while changing lanes rightwards.

    Parameters
    ----------
    rate_hz, duration : float [Hz], [s]
        200 Hz, T = 1 s.
    ego_speed : float [m/s]
        Constant ego speed, 27.78 m/s, ego straight on the centre lane.
    target_speed : float [m/s]
        Target speed before braking (27.78 m/s); it must stay > 0 over the scenario.
    gap_start : float [m]
        Gap at the start of the manoeuvre, t = −``lead_in`` (10 m).
    lateral_start : float [m]
        Lateral offset of the target's rear-centre at the start of the manoeuvre (3.5 m: left lane centre).
    decel : float [m/s²]
        Full braking deceleration (6 m/s²), ≥ 0.
    brake_ramp : float [s]
        Build-up time of the deceleration (0.2 s), > 0.
    lane_change_period : float [s]
        Period P of the steering δ(t) = −δ₀ sin(2πt / P) (2 s), > 0; the steer ends at t = P.
    lateral_acceleration : float [m/s²]
        Peak lateral acceleration at ``target_speed`` that sets δ₀ = atan(a_y ℓ / v₀²) (7.5 m/s²), > 0.
    steer_amplitude : float [rad], optional
        δ₀ directly (overrides ``lateral_acceleration``); must not exceed the steering limit.
    lead_in : float [s]
        Time between the start of the manoeuvre (braking and steering, from a straight in-lane state with gap
        ``gap_start``) and t = 0 (0.2 s), ≥ 0.
    L, D, fov_deg, vehicle_length, wheelbase, rear_overhang, max_steer_deg, parallel_tol, heading_step_tol,
    min_distance
        As in :func:`platoon`.
    """
    ego_body, target_body, t, ego_speed = driving_start(rate_hz, duration, ego_speed, L, D, vehicle_length, wheelbase,
                                                        rear_overhang, max_steer_deg)
    target_speed = require_positive("target_speed", target_speed)
    gap_start = require_positive("gap_start", gap_start)
    lateral_start = lane_offset("lateral_start", lateral_start)
    decel = require_positive("decel", decel, allow_zero=True)
    brake_ramp = require_positive("brake_ramp", brake_ramp)
    period = require_positive("lane_change_period", lane_change_period)
    max_steer = ego_body.max_steer
    if steer_amplitude is None:
        a_y = require_positive("lateral_acceleration", lateral_acceleration)
        amplitude = math.atan(a_y * target_body.wheelbase / target_speed**2)
        if amplitude > max_steer:
            raise ScenarioError(f"lateral_acceleration = {lateral_acceleration!r} m/s² at target_speed = "
                                f"{target_speed!r} m/s needs a steering angle of {math.degrees(amplitude):.2f}°, "
                                f"beyond the physical limit ±{max_steer_deg!r}° (max_steer_deg)")
    else:
        amplitude = require_range("steer_amplitude", steer_amplitude, 0.0, max_steer, open_lo=True)
    T = float(t[-1])
    lead_in = require_positive("lead_in", lead_in, allow_zero=True)
    t0 = -lead_in
    braking = RampedBraking(v0=target_speed, decel=decel, t0=t0, ramp=brake_ramp)
    v_end = float(braking(np.array(T)))
    if v_end <= 0:
        raise ScenarioError(f"decel = {decel!r} m/s² stops the target before t = {T!r} s (speed would reach "
                            f"{v_end:.3f} m/s); choose a smaller decel or a shorter duration")
    # one full sine period: steer right (δ < 0), then counter-steer; the scenario window may cover part of it
    first_half = SinePulse(amplitude=-amplitude, t0=t0, t1=t0 + period / 2)
    second_half = SinePulse(amplitude=amplitude, t0=t0 + period / 2, t1=t0 + period)
    steer = Sum((first_half, second_half))
    ego = straight_ego(ego_body, t, ego_speed)
    # the manoeuvre starts at t0 <= 0 from the lane centre, straight, `gap_start` ahead of the ego's receivers
    start = rear_axle_from_rear_centre(target_body, ego_body.front + ego_speed * t0 + gap_start, lateral_start, 0.0)
    t_sim = np.concatenate([[t0], t]) if lead_in > 0 else t
    target = target_body.model.simulate(t_sim, braking, steer, start)
    if lead_in > 0:
        target = target.select(slice(1, None))
    a_lat = target.speed * target.yaw_rate
    a_long = braking.acceleration(t)
    params = dict(rate_hz=float(rate_hz), duration=float(duration), ego_speed=ego_speed, target_speed=target_speed,
                  gap_start=gap_start, lateral_start=lateral_start, decel=decel, brake_ramp=brake_ramp,
                  lane_change_period=period, steer_amplitude=amplitude,
                  peak_lateral_acceleration=float(np.max(np.abs(a_lat))),
                  peak_combined_acceleration=float(np.max(np.hypot(a_lat, a_long))),
                  L=ego_body.light_separation, D=target_body.light_separation)
    return _finish("lane-change", rate_hz, ego, target, ego_body, target_body, fov_deg, parallel_tol,
                   heading_step_tol, min_distance, params)

