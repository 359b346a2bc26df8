"""The vehicle scene of a run: top views in the ego frame (``/world``: 000 Fig. 1, origin RX1, +x towards RX2,
+y forward, drawn y-up through a static ``Transform3D(scale=[1, -1, 1])``) and in the road frame (``/road``: X
along the road, Y to the left, lane lines), then the TX1 error plane (:mod:`tracking.views.rerun.error_plane`).

Drawn per step: the ego and target outlines, the light units (RX1, RX2, TX1, TX2), the true and estimated TX
tracks as trails, the true and estimated target heading arrows, the filter's n-σ covariance ellipse of TX1 and
the √PCRLB ellipse of the same n.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from scenarios.highway import LANE_WIDTH
from scenarios.registry import parameters
from tracking.errors import TrackingError
from tracking.models.vehicle import IPSI, IX, IY, tx_from_state
from tracking.views.rerun.columns import (
    send_arrows2d,
    send_points2d,
    send_strips2d,
    style_points2d,
    style_strips2d,
    ui_radius,
)
from tracking.views.rerun.entities import COLORS, DEFAULT_N_SIGMA, HEADING_ARROW_LENGTH, sigma_tag
from tracking.views.rerun.error_plane import log_error_plane
from tracking.views.rerun.geometry import covariance_ellipses, ego_to_road, target_outline


@dataclass(frozen=True)
class _VehicleGeometry:
    t: np.ndarray
    tx_true: np.ndarray       # (n, 2, 2) ego frame
    tx_est: np.ndarray        # (n, 2, 2)
    psi_true: np.ndarray
    psi_est: np.ndarray
    P_xy: np.ndarray          # (n, 2, 2)
    pcrlb_xy: np.ndarray | None
    ego_pose: np.ndarray      # (n, 3) road
    L: float
    D: float
    length: float
    front: float


def _vehicle_geometry(result, scn) -> _VehicleGeometry:
    t = np.asarray(result.t, dtype=float)
    k0 = int(np.searchsorted(scn.t, t[0] - 1e-9))
    win = slice(k0, k0 + t.shape[0])
    if scn.t[win].shape != t.shape or not np.allclose(scn.t[win], t, atol=1e-9):
        raise TrackingError(f"scenario {scn.name!r} does not cover the run's time base ({t[0]} .. {t[-1]} s)")
    params = {**parameters(result.config.scenario), **dict(result.config.scenario_overrides)}
    length = float(params.get("vehicle_length", 5.0))
    rear_overhang = float(params.get("rear_overhang", 1.1))
    xt = np.asarray(result.x_true, dtype=float)
    xe = np.asarray(result.x_est, dtype=float)
    pc = None
    if result.pcrlb is not None:
        pc = np.asarray(result.pcrlb, dtype=float)[:, [IX, IY]][:, :, [IX, IY]]
    P = np.asarray(result.P_est, dtype=float)[:, [IX, IY]][:, :, [IX, IY]]
    return _VehicleGeometry(t=t, tx_true=tx_from_state(xt, scn.D), tx_est=tx_from_state(xe, scn.D),
                            psi_true=xt[:, IPSI], psi_est=xe[:, IPSI], P_xy=P, pcrlb_xy=pc,
                            ego_pose=np.asarray(scn.ego_pose[win], dtype=float), L=float(scn.L), D=float(scn.D),
                            length=length, front=length - rear_overhang)


def _lane_lines_road(x_min: float, x_max: float) -> np.ndarray:
    ys = (-1.5 * LANE_WIDTH, -0.5 * LANE_WIDTH, 0.5 * LANE_WIDTH, 1.5 * LANE_WIDTH, 2.5 * LANE_WIDTH)
    return np.array([[[x_min, y], [x_max, y]] for y in ys])


def log_vehicle_scene(rec, result, scn, n_sigma: float = DEFAULT_N_SIGMA) -> list[str]:
    """Top views (ego frame ``/world``, road frame ``/road``) and the error plane (``/error``).

    Returns the entity paths that are trails (for :func:`run_blueprint`).
    """
    import rerun as rr
    g = _vehicle_geometry(result, scn)
    t = g.t
    tag = sigma_tag(n_sigma)
    trails = []

    # ---- ego frame
    rec.log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    ego = np.array([[[0.0, 0.0], [g.L, 0.0], [g.L, -g.length], [0.0, -g.length], [0.0, 0.0]]])
    rec.log("world/ego/outline", rr.LineStrips2D(ego, colors=[COLORS["ego"]], radii=ui_radius(1.5), labels=["ego"]),
            static=True)
    rec.log("world/ego/rx", rr.Points2D([[0.0, 0.0], [g.L, 0.0]], colors=[COLORS["rx"]], radii=ui_radius(5.0),
                                        labels=["RX1", "RX2"]), static=True)
    all_y = np.concatenate([g.tx_true[..., 1].ravel(), g.tx_est[..., 1].ravel()])
    all_y = all_y[np.isfinite(all_y)]
    y_max = float(np.max(all_y)) + g.length + 2.0 if all_y.size else 30.0
    if np.max(np.abs(g.ego_pose[:, 2])) < 1e-9 and np.ptp(g.ego_pose[:, 1]) < 1e-9:
        # an ego driving straight along the road's X: road lines parallel to X are static lines x = const of
        # the ego frame, x = (P − RX1) · r with r = (0, −1)
        road_lines = _lane_lines_road(0.0, 1.0)
        xs = -(road_lines[:, 0, 1] - (g.ego_pose[0, 1] + 0.5 * g.L))
        lanes = np.array([[[x, -g.length - 3.0], [x, y_max]] for x in xs])
        rec.log("world/lanes", rr.LineStrips2D(lanes, colors=[COLORS["lanes"]], radii=ui_radius(0.75)), static=True)
    outline = target_outline(g.tx_true, g.psi_true, g.length)
    style_strips2d(rec, "world/target/outline", COLORS["target"], 1.5, "target (truth)")
    send_strips2d(rec, "world/target/outline", t, outline)
    style_points2d(rec, "world/target/tx", [COLORS["tx"]], 5.0, ["TX1", "TX2"])
    send_points2d(rec, "world/target/tx", t, g.tx_true, 2)
    style_points2d(rec, "world/estimate/tx", [COLORS["estimate"]], 3.0)
    send_points2d(rec, "world/estimate/tx", t, g.tx_est, 2)
    for name, tx, psi, color in (("target", g.tx_true, g.psi_true, COLORS["truth"]),
                                 ("estimate", g.tx_est, g.psi_est, COLORS["estimate"])):
        mid = 0.5 * (tx[:, 0] + tx[:, 1])
        fwd = HEADING_ARROW_LENGTH * np.stack([-np.sin(psi), np.cos(psi)], axis=-1)
        rec.log(f"world/{name}/heading", rr.Arrows2D.from_fields(colors=[color], radii=ui_radius(1.0)), static=True)
        send_arrows2d(rec, f"world/{name}/heading", t, mid, fwd)
    strips, keep = covariance_ellipses(g.tx_est[:, 0], g.P_xy, n_sigma)
    style_strips2d(rec, f"world/estimate/ellipse_{tag}", COLORS["estimate"], 1.0, f"{n_sigma:g}σ filter")
    send_strips2d(rec, f"world/estimate/ellipse_{tag}", t[keep], strips)
    if g.pcrlb_xy is not None:
        strips, keep = covariance_ellipses(g.tx_true[:, 0], g.pcrlb_xy, n_sigma)
        style_strips2d(rec, f"world/estimate/pcrlb_ellipse_{tag}", COLORS["pcrlb_ellipse"], 1.0,
                        f"{n_sigma:g}σ PCRLB")
        send_strips2d(rec, f"world/estimate/pcrlb_ellipse_{tag}", t[keep], strips)
    for j in range(2):
        for kind, tx, color in (("true", g.tx_true, COLORS["truth"]), ("estimate", g.tx_est, COLORS["estimate"])):
            path = f"world/track/tx{j + 1}_{kind}"
            style_points2d(rec, path, [color], 1.5)
            send_points2d(rec, path, t, tx[:, j], 1)
            trails.append(path)

    # ---- road frame
    rec.log("road", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    ego_road = ego_to_road(np.broadcast_to(ego, (t.shape[0],) + ego.shape[1:]), g.ego_pose, g.front, g.L)
    x_min = float(np.min(ego_road[..., 0])) - 5.0
    tgt_road = ego_to_road(outline, g.ego_pose, g.front, g.L)
    x_max = float(np.nanmax(tgt_road[..., 0])) + 5.0 if np.isfinite(tgt_road).any() else x_min + 50.0
    rec.log("road/lanes", rr.LineStrips2D(_lane_lines_road(x_min, x_max), colors=[COLORS["lanes"]],
                                          radii=ui_radius(0.75)), static=True)
    style_strips2d(rec, "road/ego/outline", COLORS["ego"], 1.5, "ego")
    send_strips2d(rec, "road/ego/outline", t, ego_road)
    style_strips2d(rec, "road/target/outline", COLORS["target"], 1.5, "target (truth)")
    send_strips2d(rec, "road/target/outline", t, tgt_road)
    rx_road = ego_to_road(np.broadcast_to(np.array([[0.0, 0.0], [g.L, 0.0]]), (t.shape[0], 2, 2)), g.ego_pose,
                          g.front, g.L)
    style_points2d(rec, "road/ego/rx", [COLORS["rx"]], 3.0)
    send_points2d(rec, "road/ego/rx", t, rx_road, 2)
    tx_road = ego_to_road(g.tx_true, g.ego_pose, g.front, g.L)
    est_road = ego_to_road(g.tx_est, g.ego_pose, g.front, g.L)
    style_points2d(rec, "road/target/tx", [COLORS["tx"]], 3.0)
    send_points2d(rec, "road/target/tx", t, tx_road, 2)
    style_points2d(rec, "road/estimate/tx", [COLORS["estimate"]], 2.0)
    send_points2d(rec, "road/estimate/tx", t, est_road, 2)
    for kind, pts, color in (("true", tx_road, COLORS["truth"]), ("estimate", est_road, COLORS["estimate"])):
        path = f"road/track/tx1_{kind}"
        style_points2d(rec, path, [color], 1.0)
        send_points2d(rec, path, t, pts[:, 0], 1)
        trails.append(path)

    # ---- error plane of TX1
    pc = g.pcrlb_xy
    trails += log_error_plane(rec, t, g.tx_est[:, 0] - g.tx_true[:, 0], g.P_xy, pc, n_sigma)
    return trails
