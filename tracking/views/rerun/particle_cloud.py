"""The particle filter's cloud in a recording: per step, the thinned particles of ``RunResult.particles`` as points
of the tracked point (vehicles: TX1 in the ego frame ``/world``; the robot: the receiver in ``/room``) and as errors
(particle − truth) in the error plane ``/error``, next to the filter's ellipse drawn from the cloud's moments."""

from __future__ import annotations

import numpy as np

from tracking.methods.registry import scenario_platform
from tracking.models.vehicle import tx_from_state
from tracking.views.rerun.columns import send_points2d, style_points2d, time_column, ui_radius
from tracking.views.rerun.entities import COLORS

CLOUD_RADIUS = 1.5
"""Radius of a particle [UI points]."""


def log_particle_cloud(rec, result, scn) -> bool:
    """Log ``result.particles`` (n, k, nx) if the run has them (module docstring); returns whether it did."""
    cloud = getattr(result, "particles", None)
    if cloud is None:
        return False
    import rerun as rr
    t = np.asarray(result.t, dtype=float)
    cloud = np.asarray(cloud, dtype=float)
    n, k, nx = cloud.shape
    xt = np.asarray(result.x_true, dtype=float)
    if scenario_platform(result.config.scenario) == "robot":
        known = bool(getattr(result, "known_height", xt.shape[1] == 4))
        k0 = int(np.searchsorted(scn.t, t[0] - 1e-9))
        height = np.asarray(scn.receiver, dtype=float)[k0:k0 + n, 2]
        pts = (np.concatenate([cloud[..., :2], np.broadcast_to(height[:, None, None], (n, k, 1))], axis=2)
               if known else cloud[..., :3])
        ok = np.all(np.isfinite(pts), axis=(1, 2))
        rec.log("room/estimate/particles", rr.Points3D.from_fields(colors=[COLORS["particles"]],
                                                                    radii=ui_radius(CLOUD_RADIUS)), static=True)
        if ok.any():
            rec.send_columns("room/estimate/particles", indexes=time_column(t[ok]),
                             columns=rr.Points3D.columns(positions=pts[ok].reshape(-1, 3)).partition(
                                 np.full(int(ok.sum()), k)))
        err = cloud[..., :2] - xt[:, None, :2]
    else:
        tx1 = tx_from_state(cloud.reshape(n * k, nx), scn.D)[:, 0].reshape(n, k, 2)
        style_points2d(rec, "world/estimate/particles", [COLORS["particles"]], CLOUD_RADIUS)
        send_points2d(rec, "world/estimate/particles", t, tx1, k)
        err = tx1 - tx_from_state(xt, scn.D)[:, None, 0]
    style_points2d(rec, "error/particles", [COLORS["particles"]], CLOUD_RADIUS)
    send_points2d(rec, "error/particles", t, err, k)
    return True
