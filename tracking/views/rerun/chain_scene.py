"""The recording of a platoon chain run (:class:`tracking.studies.chain.ChainResult`): the whole platoon on the road,
the estimated chain and each follower's composed ellipse.

Entities (road frame ``/road``: X along the road, Y left, drawn y-up through a static ``Transform3D(scale=[1, -1,
1])``): ``road/lanes``; ``road/vehicle_j/outline`` (j = 0 the leader … N − 1 the tail, truth); ``road/link_k/tx1``
the TX1 of vehicle k − 1 as link k estimates it (mapped from follower k's ego frame with follower k's true pose);
``road/chain`` the estimated chain, a polyline through every link's estimate; ``road/composed/follower_k/{estimate,
ellipse_Nsigma, pcrlb_ellipse_Nsigma}`` the leader's TX1 composed by follower k, the filter's composed n-σ ellipse
Σ_k and the composed PCRLB's n-σ ellipse B_k (at the truth); ``road/leader/tx1`` the true leader TX1 (a trail).
Time series ``series/chain/follower_k``: |Q̂_k − Q_k|, √tr Σ_k and √tr B_k [m]; ``series/chain/nees``: every
follower's composed NEES (dof 2).
"""

from __future__ import annotations

import time
import uuid

import numpy as np

from scenarios.highway import LANE_WIDTH
from scenarios.registry import parameters
from tracking.errors import TrackingError
from tracking.io import atomic_write_bytes, check_writable
from tracking.models.vehicle import IX, IY
from tracking.studies.scenario_input import scenario_by_name
from tracking.views.rerun.columns import (
    send_points2d,
    send_scalars,
    send_strips2d,
    style_lines,
    style_points2d,
    style_strips2d,
    ui_radius,
)
from tracking.views.rerun.entities import APP_ID, COLORS, DEFAULT_N_SIGMA, TIMELINE, sigma_tag
from tracking.views.rerun.geometry import check_n_sigma, covariance_ellipses, ego_to_road

__all__ = ["chain_blueprint", "chain_recording_bytes", "log_chain", "write_chain_recording"]

FOLLOWER_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
                   (227, 119, 194), (127, 127, 127), (188, 189, 34))
"""One colour per follower (matplotlib's tab10 without cyan)."""


def _color(k: int):
    return FOLLOWER_COLORS[(k - 1) % len(FOLLOWER_COLORS)]


def _chain_scenario(result):
    overrides = {k: v for k, v in result.config.scenario_overrides if k != "link"}
    return scenario_by_name(result.config.scenario, tuple(sorted(overrides.items())))


def _outlines(poses, length: float, rear_overhang: float, width: float) -> np.ndarray:
    """(n, 5, 2) closed road-frame outline of a body of ``length`` whose rear face is ``width`` wide."""
    h = poses[:, 2]
    f = np.stack([np.cos(h), np.sin(h)], axis=-1)
    left = np.stack([-np.sin(h), np.cos(h)], axis=-1)
    corners = [(-rear_overhang, 0.5 * width), (length - rear_overhang, 0.5 * width),
               (length - rear_overhang, -0.5 * width), (-rear_overhang, -0.5 * width), (-rear_overhang, 0.5 * width)]
    return np.stack([poses[:, :2] + a * f + b * left for a, b in corners], axis=1)


def _to_road_cov(cov, heading) -> np.ndarray:
    """Ego-frame covariances (n, 2, 2) → road frame: ego +x = (sin h, −cos h), +y = (cos h, sin h)."""
    M = np.stack([np.stack([np.sin(heading), np.cos(heading)], axis=-1),
                  np.stack([-np.cos(heading), np.sin(heading)], axis=-1)], axis=-2)
    return M @ cov @ np.swapaxes(M, -1, -2)


def log_chain(rec, result, scn=None, n_sigma: float = DEFAULT_N_SIGMA) -> list[str]:
    """Log a chain run to ``rec`` (module docstring); returns the trail entities."""
    import rerun as rr
    n_sigma = check_n_sigma(n_sigma)
    scn = _chain_scenario(result) if scn is None else scn
    t = np.asarray(result.t, dtype=float)
    k0 = int(np.searchsorted(scn.t, t[0] - 1e-9))
    win = slice(k0, k0 + t.shape[0])
    if scn.t[win].shape != t.shape:
        raise TrackingError(f"scenario {scn.name!r} does not cover the run's time base ({t[0]} .. {t[-1]} s)")
    poses = np.asarray(scn.poses[:, win], dtype=float)                 # (N, n, 3)
    params = {**parameters(result.config.scenario), **dict(result.config.scenario_overrides)}
    length, rear_overhang = float(params["vehicle_length"]), float(params["rear_overhang"])
    L = float(scn.links[0].L)
    front = length - rear_overhang
    tag = sigma_tag(n_sigma)
    trails = []
    rec.log("road", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    x_min = float(np.min(poses[..., 0])) - 10.0
    x_max = float(np.max(poses[..., 0])) + 10.0
    ys = (-1.5 * LANE_WIDTH, -0.5 * LANE_WIDTH, 0.5 * LANE_WIDTH, 1.5 * LANE_WIDTH)
    rec.log("road/lanes", rr.LineStrips2D([[[x_min, y], [x_max, y]] for y in ys], colors=[COLORS["lanes"]],
                                          radii=ui_radius(0.75)), static=True)
    N = poses.shape[0]
    for j in range(N):
        name = "leader" if j == 0 else (f"follower {j} (tail)" if j == N - 1 else f"follower {j}")
        style_strips2d(rec, f"road/vehicle_{j}/outline", COLORS["target"] if j == 0 else COLORS["ego"], 1.5, name)
        send_strips2d(rec, f"road/vehicle_{j}/outline", t, _outlines(poses[j], length, rear_overhang, L))
    links_est = []
    for k, link in enumerate(result.links, start=1):
        ix = np.searchsorted(link.t, t)
        est = ego_to_road(np.asarray(link.x_est, dtype=float)[ix][:, [IX, IY]], poses[k], front, L)
        links_est.append(est)
        style_points2d(rec, f"road/link_{k}/tx1", [_color(k)], 3.0)
        send_points2d(rec, f"road/link_{k}/tx1", t, est, 1)
    chain = np.stack(links_est[::-1], axis=1)                        # tail's estimate first, up to the leader
    style_strips2d(rec, "road/chain", COLORS["estimate"], 1.0, "estimated chain")
    send_strips2d(rec, "road/chain", t, chain)
    for k in range(1, N):
        h = poses[k, :, 2]
        base = f"road/composed/follower_{k}"
        est_road = ego_to_road(result.estimate[:, k - 1], poses[k], front, L)
        style_points2d(rec, f"{base}/estimate", [_color(k)], 4.0, [f"leader by {k}"])
        send_points2d(rec, f"{base}/estimate", t, est_road, 1)
        strips, keep = covariance_ellipses(est_road, _to_road_cov(result.covariance[:, k - 1], h), n_sigma)
        style_strips2d(rec, f"{base}/ellipse_{tag}", _color(k), 1.0, f"{n_sigma:g}σ composed, follower {k}")
        send_strips2d(rec, f"{base}/ellipse_{tag}", t[keep], strips)
        if result.bound is not None:
            true_road = ego_to_road(result.truth[:, k - 1], poses[k], front, L)
            strips, keep = covariance_ellipses(true_road, _to_road_cov(result.bound[:, k - 1], h), n_sigma)
            style_strips2d(rec, f"{base}/pcrlb_ellipse_{tag}", COLORS["pcrlb_ellipse"], 0.75,
                           f"{n_sigma:g}σ composed PCRLB, follower {k}")
            send_strips2d(rec, f"{base}/pcrlb_ellipse_{tag}", t[keep], strips)
        err = np.linalg.norm(result.error[:, k - 1], axis=-1)
        sig = np.sqrt(np.trace(result.covariance[:, k - 1], axis1=-2, axis2=-1))
        bnd = (np.full_like(err, np.nan) if result.bound is None
               else np.sqrt(np.trace(result.bound[:, k - 1], axis1=-2, axis2=-1)))
        path = f"series/chain/follower_{k}"
        style_lines(rec, path, ["|error|", "√tr Σ (filter)", "√tr PCRLB"],
                    [COLORS["error"], COLORS["sigma"], COLORS["pcrlb"]])
        send_scalars(rec, path, t, np.stack([err, sig, bnd], axis=1))
    truth_road = ego_to_road(result.truth[:, 0], poses[1], front, L)
    style_points2d(rec, "road/leader/tx1", [COLORS["truth"]], 1.0)
    send_points2d(rec, "road/leader/tx1", t, truth_road, 1)
    trails.append("road/leader/tx1")
    style_lines(rec, "series/chain/nees", [f"follower {k}" for k in range(1, N)], [_color(k) for k in range(1, N)])
    send_scalars(rec, "series/chain/nees", t, result.nees)
    return trails


def chain_blueprint(result, trails=(), n_sigma: float = DEFAULT_N_SIGMA):
    """Road view on the left, each follower's composed error / σ / bound and the composed NEES on the right."""
    import rerun.blueprint as rrb
    trail = rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                  end=rrb.TimeRangeBoundary.cursor_relative())
    road = rrb.Spatial2DView(origin="/", contents=["+ /road/**"], name=f"Platoon on the road [m] ({n_sigma:g}σ "
                             "composed ellipses)", overrides={f"/{p}": trail for p in trails})
    series = [rrb.TimeSeriesView(origin=f"/series/chain/follower_{k}", name=f"follower {k}: leader TX1 [m]")
              for k in range(1, len(result.links) + 1)]
    series.append(rrb.TimeSeriesView(origin="/series/chain/nees", name="composed NEES (dof 2)"))
    return rrb.Blueprint(rrb.Horizontal(road, rrb.Grid(*series, grid_columns=2), column_shares=[3.0, 2.0]),
                         rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
                         rrb.TimePanel(state="expanded", timeline=TIMELINE))


def chain_recording_bytes(result, *, n_sigma: float = DEFAULT_N_SIGMA, recording_id=None) -> tuple[bytes, str]:
    """The .rrd of a chain run (recording + stored blueprint) in memory, and its recording id."""
    import rerun as rr
    rid = str(recording_id) if recording_id is not None else str(uuid.uuid4())
    rec = rr.RecordingStream(APP_ID, recording_id=rid)
    if not rec.is_enabled():
        raise TrackingError("rerun logging is disabled (environment variable RERUN=off?); unset it to write a "
                            "recording, or pass --no-rrd")
    mem = rec.memory_recording()
    trails = ["road/leader/tx1"]
    rec.send_blueprint(chain_blueprint(result, trails, n_sigma), make_active=True, make_default=True)
    logged = log_chain(rec, result, None, n_sigma)
    if set(logged) != set(trails):
        raise TrackingError(f"internal: trail entities {sorted(logged)} differ from {sorted(trails)}")
    rec.flush()
    return mem.drain_as_bytes(), rid


def write_chain_recording(result, path, *, n_sigma: float = DEFAULT_N_SIGMA, recording_id=None):
    """Write the chain run's recording atomically to ``path``; returns (path, bytes written, wall time [s])."""
    p = check_writable(path, "recording path")
    start = time.perf_counter()
    data, _ = chain_recording_bytes(result, n_sigma=n_sigma, recording_id=recording_id)
    atomic_write_bytes(p, data)
    return p, len(data), time.perf_counter() - start
