"""The robot's room in 3-D (001 Chapter 4; ``/room``): room box, LED, the receiver's path, photodiode layout and
n-σ covariance ellipsoids, fed with plain arrays (:func:`log_room_3d`), plus the error plane of a robot run
(:func:`log_robot_run`).
"""

from __future__ import annotations

import numpy as np

from tracking.errors import TrackingError
from tracking.methods.rss import NOISE_DESCRIPTIONS
from tracking.studies.robot_truth import recording_geometry
from tracking.views.rerun.columns import time_column, ui_radius
from tracking.views.rerun.entities import COLORS, DEFAULT_N_SIGMA, sigma_tag
from tracking.views.rerun.error_plane import log_error_plane
from tracking.views.rerun.geometry import ellipsoid_axes


def log_room_3d(rec, t, receiver_true, receiver_est, cov, led, room, pd_offsets, n_sigma: float = DEFAULT_N_SIGMA,
                pd_normals=None, root: str = "room") -> list[str]:
    """The robot's room in 3-D (001 Chapter 4): room box, LED, path, photodiode layout, n-σ ellipsoids.

    Parameters
    ----------
    rec : rerun.RecordingStream
    t : (n,) [s]
    receiver_true, receiver_est : (n, 3) [m]
        Receiver reference point l_R, true and estimated (room frame: origin at the floor centre, z up).
    cov : (n, 3, 3) or (n, 2, 2) [m²]
        Filter covariance of the receiver position ((n, 2, 2): known height).
    led : (3,) [m]
        LED position l_T (facing down).
    room : (3,) [m]
        Room size (x, y, z), the floor centred on the origin.
    pd_offsets : (N, 3) or (n, N, 3) [m]
        Photodiode positions relative to l_R (constant, or per step when the layout turns with the robot).
    n_sigma : float
    pd_normals : (N, 3) or (n, N, 3), optional
        Photodiode normals (drawn as short arrows when given).
    root : str
        Entity path of the room frame.

    Returns
    -------
    list of str
        The entity paths drawn as trails (for the blueprint).
    """
    import rerun as rr
    t = np.asarray(t, dtype=float)
    n = t.shape[0]
    rt = np.asarray(receiver_true, dtype=float)
    re_ = np.asarray(receiver_est, dtype=float)
    room = np.asarray(room, dtype=float)
    led = np.asarray(led, dtype=float)
    if rt.shape != (n, 3) or re_.shape != (n, 3):
        raise TrackingError(f"receiver_true and receiver_est must be ({n}, 3), got {rt.shape} and {re_.shape}")
    if room.shape != (3,) or led.shape != (3,) or not np.all(room > 0):
        raise TrackingError(f"room must be 3 sizes > 0 and led a 3-vector, got {room!r} and {led!r}")
    off = np.asarray(pd_offsets, dtype=float)
    if off.ndim == 2:
        off = np.broadcast_to(off, (n,) + off.shape)
    if off.ndim != 3 or off.shape[0] != n or off.shape[2] != 3:
        raise TrackingError(f"pd_offsets must be (N, 3) or ({n}, N, 3), got {np.shape(pd_offsets)}")
    N = off.shape[1]

    rec.log(root, rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    rec.log(f"{root}/box", rr.Boxes3D(centers=[[0.0, 0.0, room[2] / 2]], half_sizes=[room / 2],
                                      colors=[COLORS["room"]], radii=ui_radius(1.0), fill_mode="MajorWireframe"),
            static=True)
    rec.log(f"{root}/led", rr.Points3D([led], colors=[COLORS["led"]], radii=ui_radius(8.0), labels=["LED"]),
            static=True)
    rec.log(f"{root}/led/axis", rr.Arrows3D(origins=[led], vectors=[[0.0, 0.0, -0.5]], colors=[COLORS["led"]]),
            static=True)
    ok = np.all(np.isfinite(rt), axis=1)
    rec.log(f"{root}/path/true", rr.LineStrips3D([rt[ok]], colors=[COLORS["truth"]], radii=ui_radius(1.0)), static=True)
    for kind, pts, color in (("true", rt, COLORS["truth"]), ("estimate", re_, COLORS["estimate"])):
        path = f"{root}/receiver/{kind}"
        rec.log(path, rr.Points3D.from_fields(colors=[color], radii=ui_radius(5.0)), static=True)
        good = np.all(np.isfinite(pts), axis=1)
        if good.any():
            rec.send_columns(path, indexes=time_column(t[good]), columns=rr.Points3D.columns(positions=pts[good]))
    good = np.all(np.isfinite(re_), axis=1)
    trail = f"{root}/track/estimate"
    rec.log(trail, rr.Points3D.from_fields(colors=[COLORS["estimate"]], radii=ui_radius(1.5)), static=True)
    if good.any():
        rec.send_columns(trail, indexes=time_column(t[good]), columns=rr.Points3D.columns(positions=re_[good]))
    pd = rt[:, None, :] + off
    good = np.all(np.isfinite(pd), axis=(1, 2))
    rec.log(f"{root}/receiver/photodiodes",
            rr.Points3D.from_fields(colors=[COLORS["photodiode"]], radii=ui_radius(3.0)), static=True)
    if good.any():
        rec.send_columns(f"{root}/receiver/photodiodes", indexes=time_column(t[good]),
                         columns=rr.Points3D.columns(positions=pd[good].reshape(-1, 3)).partition(
                             np.full(int(good.sum()), N)))
    if pd_normals is not None:
        nrm = np.asarray(pd_normals, dtype=float)
        if nrm.ndim == 2:
            nrm = np.broadcast_to(nrm, (n,) + nrm.shape)
        if nrm.shape != pd.shape:
            raise TrackingError(f"pd_normals must match pd_offsets, got {np.shape(pd_normals)}")
        ok2 = good & np.all(np.isfinite(nrm), axis=(1, 2))
        rec.log(f"{root}/receiver/normals", rr.Arrows3D.from_fields(colors=[COLORS["photodiode"]]), static=True)
        if ok2.any():
            rec.send_columns(f"{root}/receiver/normals", indexes=time_column(t[ok2]),
                             columns=rr.Arrows3D.columns(origins=pd[ok2].reshape(-1, 3),
                                                         vectors=0.1 * nrm[ok2].reshape(-1, 3)).partition(
                                 np.full(int(ok2.sum()), N)))
    C = np.asarray(cov, dtype=float)
    if C.ndim != 3 or C.shape[0] != n:
        raise TrackingError(f"cov must be ({n}, 3, 3) or ({n}, 2, 2), got {C.shape}")
    half, quat, keep = ellipsoid_axes(C, n_sigma)
    keep &= np.all(np.isfinite(re_), axis=1)
    half_k, quat_k, _ = ellipsoid_axes(C[keep], n_sigma)
    path = f"{root}/estimate/ellipsoid_{sigma_tag(n_sigma)}"
    rec.log(path, rr.Ellipsoids3D.from_fields(colors=[COLORS["estimate"]], line_radii=ui_radius(0.75),
                                              fill_mode="MajorWireframe"), static=True)
    if keep.any():
        rec.send_columns(path, indexes=time_column(t[keep]),
                         columns=rr.Ellipsoids3D.columns(centers=re_[keep], half_sizes=half_k, quaternions=quat_k))
    return [trail]


def log_robot_run(rec, result, scn, n_sigma, robot_geometry) -> list[str]:
    """The room view (:func:`log_room_3d`) and the error plane of a robot run (:mod:`tracking.studies.robot_run`).

    ``robot_geometry``: keyword arguments of :func:`log_room_3d` (``led``, ``room``, ``pd_offsets``,
    ``pd_normals``), or None to take them from the run (:func:`tracking.studies.robot_truth.recording_geometry`).
    The robot's noise model (``signal-dependent`` or ``constant``) is logged once, static, at ``/log/noise``.
    Returns the trail entity paths.
    """
    import rerun as rr

    if robot_geometry is None:
        robot_geometry = recording_geometry(result)
    noise = str(result.config.noise)
    rec.log("log/noise", rr.TextLog(f"noise model: {noise}: {NOISE_DESCRIPTIONS.get(noise, noise)}",
                                    level="INFO"), static=True)
    t = np.asarray(result.t, dtype=float)
    k0 = int(np.searchsorted(scn.t, t[0] - 1e-9))
    win = slice(k0, k0 + t.shape[0])
    xt = np.asarray(result.x_true, dtype=float)
    xe = np.asarray(result.x_est, dtype=float)
    P = np.asarray(result.P_est, dtype=float)
    known = bool(getattr(result, "known_height", xt.shape[1] == 4))
    if known:
        # state [x, y, vx, vy] at the scenario's (known, constant) height
        z = np.asarray(scn.receiver, dtype=float)[win, 2]
        rt = np.column_stack([xt[:, :2], z])
        re_ = np.column_stack([xe[:, :2], z])
        cov = P[:, :2, :2]
    else:
        rt, re_, cov = xt[:, :3], xe[:, :3], P[:, :3, :3]
    trails = log_room_3d(rec, t, rt, re_, cov, n_sigma=n_sigma, **dict(robot_geometry))
    pc = None if result.pcrlb is None else np.asarray(result.pcrlb, dtype=float)[:, :2, :2]
    trails += log_error_plane(rec, t, xe[:, :2] - xt[:, :2], P[:, :2, :2], pc, n_sigma)
    return trails
