"""The robot's truth and process model per study: the scenario state and its Q tuning, the matched path scaled
inside the room, the initial error, the noise survey over the room, and the geometry a recording draws
(:mod:`tracking.studies.robot_run`)."""

from __future__ import annotations

import numpy as np

from tracking.errors import TrackingError
from tracking.methods.rss import SimoObservation
from tracking.models.robot import RobotProcessModel
from tracking.studies.config import DEFAULT_INITIAL_SIGMA, SCENARIO_Q_FLOOR, SCENARIO_Q_TAU

WALL_SIGMAS = 4.0
"""Width of the matched deviation envelope kept inside the room, in σ_δ."""

ROBOT_INITIAL_SIGMA_2D = (0.01, 0.01, 0.3, 0.3)
"""σ of the initial error of [x, y, vx, vy] [m, m, m/s, m/s]."""

ROBOT_INITIAL_SIGMA_3D = (0.01, 0.01, 0.01, 0.3, 0.3, 0.1)
"""σ of the initial error of [x, y, z, vx, vy, vz] [m, m, m, m/s, m/s, m/s]."""


def initial_sigma(config, dim: int) -> np.ndarray:
    """σ of the initial error on the robot state: the robot defaults unless ``config.initial_sigma`` was changed
    from the vehicle default, then its entries in the robot state order (2-D: the first four)."""
    sig = tuple(float(s) for s in config.initial_sigma)
    if sig == tuple(DEFAULT_INITIAL_SIGMA):
        return np.array(ROBOT_INITIAL_SIGMA_2D if dim == 2 else ROBOT_INITIAL_SIGMA_3D)
    return np.array(sig[:4] if dim == 2 else sig)


def scenario_process_robot(scenario, dt: float, window=slice(None), dim: int = 2) -> RobotProcessModel:
    """q_h, q_z from the scenario's peak accelerations (module docstring; the rule of
    :func:`tracking.studies.vehicle_process.scenario_process`)."""
    v = np.asarray(scenario.velocity, dtype=float)[window]
    if v.shape[0] >= 2:
        a = np.gradient(v, dt, axis=0)
        a_h = float(np.max(np.hypot(a[:, 0], a[:, 1])))
        a_z = float(np.max(np.abs(a[:, 2])))
    else:
        a_h = a_z = 0.0
    floor = SCENARIO_Q_FLOOR["q_long"]
    return RobotProcessModel(dim=dim, q_h=max(a_h**2 * SCENARIO_Q_TAU, floor),
                             q_z=max(a_z**2 * SCENARIO_Q_TAU, floor), dt=dt)


def scenario_state(scenario, window, dim: int) -> np.ndarray:
    """The true physical state [x, y, (z,) vx, vy, (vz)] of a robot scenario over ``window``, (n, nx)."""
    pos = np.asarray(scenario.receiver, dtype=float)[window]
    vel = np.asarray(scenario.velocity, dtype=float)[window]
    return np.concatenate([pos[:, :dim], vel[:, :dim]], axis=1)


def matched_scale(X_mean: np.ndarray, t: np.ndarray, q_h: float, half_width, layout_radius: float) -> float:
    """Largest s in (0, 1] with |s x̄_k| + WALL_SIGMAS σ_δ(t_k) <= half_width − layout_radius per axis and step.

    σ_δ(t)² = q_h t³ / 3 is the position variance of the deviation drawn from δ₀ = 0 (CWNA, t from the window's
    start). Raises :class:`TrackingError` if no s > 0 fits (window too long for q_h).
    """
    tau = np.asarray(t, dtype=float) - float(t[0])
    env = WALL_SIGMAS * np.sqrt(q_h * tau**3 / 3.0)
    room = np.asarray(half_width, dtype=float) - layout_radius
    free = room[None, :] - env[:, None]                              # (n, 2)
    if np.any(free <= 0):
        k = int(np.argmax(np.any(free <= 0, axis=1)))
        raise TrackingError(
            f"matched truth: q_h = {q_h!r} m²/s³ gives a {WALL_SIGMAS:g}σ deviation of {env[k]:.3f} m after "
            f"{tau[k]:.2f} s, more than the room leaves ({float(np.min(room)):.3f} m from the centre to a wall "
            f"minus the layout radius); lower q_long or the duration")
    reach = np.abs(X_mean[:, :2])
    with np.errstate(divide="ignore"):
        ratio = np.where(reach > 0, free / np.maximum(reach, 1e-300), np.inf)
    return float(min(1.0, np.min(ratio)))


def noise_survey(obs: SimoObservation, half_width: float | None = None, n_grid: int = 41) -> dict:
    """σ_n over a square grid of receiver positions at the known height (or ``obs.height``) [W, W²].

    Returns the extremes of σ_n² and σ_n over every photodiode and grid point, the largest RSN share of σ_n², the
    relative spread (max − min)/mean of σ_n², and the largest relative weight of the variance term
    (½ slope² / σ_n²).

    Parameters
    ----------
    obs : SimoObservation
    half_width : float [m], optional
        Grid over |x|, |y| <= half_width (default: 2 m minus the layout radius).
    n_grid : int
        Points per axis (>= 2).
    """
    r = obs.receiver
    if half_width is None:
        half_width = 2.0 - float(np.max(np.hypot(r.offsets[:, 0], r.offsets[:, 1])))
    if int(n_grid) < 2:
        raise TrackingError(f"n_grid must be >= 2, got {n_grid!r}")
    g = np.linspace(-half_width, half_width, int(n_grid))
    X, Y = np.meshgrid(g, g)
    L = np.stack([X.ravel(), Y.ravel(), np.full(X.size, obs.height)], axis=1)
    f = r.h(L)
    comps = obs.noise.components(f)
    v = comps["total"]
    return {
        "sigma2_min": float(v.min()), "sigma2_max": float(v.max()),
        "sigma_min": float(np.sqrt(v.min())), "sigma_max": float(np.sqrt(v.max())),
        "rsn_share_max": float(np.max(comps["signal"] / v)),
        "relative_spread": float((v.max() - v.min()) / v.mean()),
        "variance_term_ratio_max": float(np.max(0.5 * obs.noise.slope**2 / v)),
        "power_min": float(f.min()), "power_max": float(f.max()),
    }


def recording_geometry(result) -> dict:
    """Keyword arguments of :func:`tracking.views.rerun.robot_room.log_room_3d` from a robot run: led, room, pd_offsets,
    pd_normals."""
    return {"led": np.asarray(result.led), "room": np.asarray(result.room), "pd_offsets": np.asarray(result.pd_offsets),
            "pd_normals": np.asarray(result.pd_normals)}
