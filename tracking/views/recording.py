"""Rerun recordings (.rrd) of one tracked run: what a researcher opens to look at a run.

:func:`write_recording` builds the recording of a :class:`tracking.studies.run.RunResult` in memory (an explicit
``rerun.RecordingStream`` with ``memory_recording()``), stores the layout (a blueprint, :func:`run_blueprint`) in
the same file and writes it atomically (:func:`tracking.io.atomic_write_bytes`), so an interrupted run leaves no
half file. Opening the file (``rerun FILE``) shows, on the timeline ``time`` (seconds, one row per filter step,
200 Hz):

* a **top view in the ego frame** (000 Fig. 1: origin RX1, +x towards RX2, +y forward; drawn y-up through a static
  ``Transform3D(scale=[1, -1, 1])`` on ``/world``, metres): the ego and target outlines, the light units (RX1, RX2,
  TX1, TX2), the true and estimated TX tracks as trails (history up to the time cursor), the true and estimated
  target heading arrows and the filter's n-σ covariance ellipse of TX1 (n in the entity name,
  ``ellipse_3sigma``) with the √PCRLB ellipse of the same n;
* the same scene in the **road frame** (``/road``: X along the road, Y to the left, lane lines);
* the **TX1 error plane** (``/error``: estimate − truth, with the filter's and the PCRLB's n-σ ellipses): the
  truth sits at the origin, so whether the origin lies inside the filter ellipse is visible at any zoom;
* time series per axis of the error, ±filter σ, ±√CRLB (snapshot, 000 eq. 15-17) and ±√PCRLB; NEES and NIS with
  their per-step two-sided χ² bounds (:func:`tracking.metrics.consistency.chi2_interval` with one run, at
  ``confidence``); per-observation residuals (innovations) against ±σ_w = ±√R_jj; received power and SNR per
  receiver, with the invalid steps marked and the reason logged when it changes (``/log/validity``).

A robot run (SIMO RSS, 001) gets a 3-D room view instead (:func:`log_room_3d`: room box, LED, path, photodiode
layout, n-σ covariance ellipsoids), fed with plain arrays.

Every time series goes through ``send_columns`` (one call per entity) with its style logged once as static data;
per-step geometry (outlines, points, ellipses) is also sent as columns, so building a recording costs a few tens
of milliseconds for a 6 s run (``tests/bench/bench_recording.py``). Samples that are not finite (predict-only
steps have no residual, invalid steps no √CRLB) are left out of a series rather than logged as NaN.

The entity paths are listed in :data:`ENTITY_TABLE` (``entity_table_markdown()`` renders it for the README).
"""

from __future__ import annotations

import math
import re
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tracking.errors import TrackingError

APP_ID = "vlp-track"
"""Rerun application id of every recording (the viewer groups recordings and blueprints by it)."""

TIMELINE = "time"
"""The timeline: seconds of simulated time (a rerun *duration* timeline)."""

DEFAULT_N_SIGMA = 3.0
"""n of the n-σ ellipses / ellipsoids."""

DEFAULT_CONFIDENCE = 0.95
"""Two-sided confidence of the per-step χ² bounds of NEES and NIS."""

ELLIPSE_POINTS = 41
"""Points per sampled ellipse (closed: the first point is repeated)."""

HEADING_ARROW_LENGTH = 2.0
"""Length of the heading arrows [m]."""

COLORS = {
    "truth": (40, 160, 40),
    "estimate": (230, 85, 13),
    "pcrlb_ellipse": (110, 110, 110),
    "ego": (70, 130, 220),
    "target": (40, 160, 40),
    "rx": (31, 119, 180),
    "tx": (214, 39, 40),
    "lanes": (150, 150, 150),
    "error": (230, 85, 13),
    "sigma": (31, 119, 180),
    "crlb": (148, 103, 189),
    "pcrlb": (44, 160, 44),
    "bound": (127, 127, 127),
    "residual": (230, 85, 13),
    "sigma_w": (31, 119, 180),
    "invalid": (214, 39, 40),
    "gated": (214, 39, 40),
    "led": (255, 200, 0),
    "photodiode": (31, 119, 180),
    "room": (150, 150, 150),
}
"""RGB colours of the logged entities (the browser test looks for some of them in the screenshot)."""

_LINK_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (148, 103, 189), (140, 86, 75), (227, 119, 194),
                (127, 127, 127), (188, 189, 34), (23, 190, 207), (0, 0, 128))
"""Series colours of the links (no red: red marks invalid steps)."""


@dataclass(frozen=True)
class EntityDoc:
    """One row of :data:`ENTITY_TABLE`: an entity path (``{...}`` are placeholders), its archetype, its content."""

    path: str
    archetype: str
    content: str


ENTITY_TABLE: tuple[EntityDoc, ...] = (
    EntityDoc("/world", "Transform3D (static)", "ego frame (000 Fig. 1: origin RX1, +x to RX2, +y forward) drawn y-up "
              "(scale [1, -1, 1]) [m]"),
    EntityDoc("/world/lanes", "LineStrips2D (static)", "lane lines (when the ego drives straight)"),
    EntityDoc("/world/ego/outline", "LineStrips2D (static)", "ego outline (front face = RX line, length of the car)"),
    EntityDoc("/world/ego/rx", "Points2D (static)", "receivers RX1, RX2"),
    EntityDoc("/world/target/outline", "LineStrips2D", "true target outline (rear face = TX line)"),
    EntityDoc("/world/target/tx", "Points2D", "true transmitters TX1, TX2"),
    EntityDoc("/world/target/heading", "Arrows2D", "true target heading, from its rear centre"),
    EntityDoc("/world/estimate/tx", "Points2D", "estimated TX1, TX2 (TX2 = TX1 + D (cos ψ, sin ψ))"),
    EntityDoc("/world/estimate/heading", "Arrows2D", "estimated target heading"),
    EntityDoc("/world/estimate/ellipse_{n}sigma", "LineStrips2D", "filter n-σ covariance ellipse of TX1"),
    EntityDoc("/world/estimate/pcrlb_ellipse_{n}sigma", "LineStrips2D", "n-σ ellipse of the PCRLB of TX1, centred "
              "on the truth"),
    EntityDoc("/world/track/{tx1,tx2}_{true,estimate}", "Points2D", "TX tracks, shown as trails up to the cursor"),
    EntityDoc("/road", "Transform3D (static)", "road frame (X along the road, Y left) drawn y-up [m]"),
    EntityDoc("/road/lanes", "LineStrips2D (static)", "lane lines (3.5 m lanes)"),
    EntityDoc("/road/ego/outline, /road/target/outline", "LineStrips2D", "vehicle outlines"),
    EntityDoc("/road/ego/rx, /road/target/tx, /road/estimate/tx", "Points2D", "light units, true and estimated"),
    EntityDoc("/road/track/{tx1_true,tx1_estimate}", "Points2D", "TX1 tracks (trails)"),
    EntityDoc("/error", "Transform3D (static)", "TX1 error plane, estimate − truth, drawn y-up [m]"),
    EntityDoc("/error/truth", "Points2D (static)", "the origin (the truth)"),
    EntityDoc("/error/estimate", "Points2D", "TX1 estimation error (trail)"),
    EntityDoc("/error/ellipse_{n}sigma", "LineStrips2D", "filter n-σ ellipse around the error"),
    EntityDoc("/error/pcrlb_ellipse_{n}sigma", "LineStrips2D", "PCRLB n-σ ellipse around the origin"),
    EntityDoc("/series/{x,y,z}/error", "Scalars", "estimate − truth of the tracked point's axis [m]"),
    EntityDoc("/series/{x,y,z}/sigma", "Scalars (2)", "+σ, −σ of the filter [m]"),
    EntityDoc("/series/{x,y,z}/sqrt_crlb", "Scalars (2)", "±√CRLB, snapshot bound from the step's σ_w² [m]"),
    EntityDoc("/series/{x,y,z}/sqrt_pcrlb", "Scalars (2)", "±√PCRLB, posterior bound (Tichavský 1998) [m]"),
    EntityDoc("/series/nees/value", "Scalars", "NEES of the full state"),
    EntityDoc("/series/nees/bounds", "Scalars (2)", "per-step two-sided χ²(n_x) interval (one run)"),
    EntityDoc("/series/nis/value", "Scalars", "NIS at attempted updates"),
    EntityDoc("/series/nis/bounds", "Scalars (2)", "per-step two-sided χ²(n_z,k) interval (one run)"),
    EntityDoc("/series/nis/gated", "Scalars (SeriesPoints)", "NIS of updates rejected by the χ² gate"),
    EntityDoc("/series/residual/{obs}/value", "Scalars", "innovation z − h(x̂⁻) of observation {obs} [m or rad]"),
    EntityDoc("/series/residual/{obs}/sigma_w", "Scalars (2)", "±σ_w = ±√R_jj of the same observation"),
    EntityDoc("/series/power/rx{i}/tx{j}", "Scalars", "received power at RX i from TX j [W]"),
    EntityDoc("/series/snr/rx{i}/tx{j}", "Scalars", "SNR at RX i from TX j [dB]"),
    EntityDoc("/series/{power,snr}/pd{i}", "Scalars", "robot: received power [W] / SNR [dB] of photodiode i"),
    EntityDoc("/series/{power,snr}/invalid", "Scalars (SeriesPoints)", "steps where the measurement is invalid"),
    EntityDoc("/log/validity", "TextLog", "reason whenever the validity of the measurement changes"),
    EntityDoc("/room", "ViewCoordinates (static)", "robot room frame, z up (001 Ch. 4, origin at the floor centre) "
              "[m]"),
    EntityDoc("/room/box, /room/led", "Boxes3D, Points3D (static)", "room walls, the LED"),
    EntityDoc("/room/led/axis", "Arrows3D (static)", "the LED's axis (facing down)"),
    EntityDoc("/room/path/true", "LineStrips3D (static)", "the receiver's true path"),
    EntityDoc("/room/receiver/{true,estimate}", "Points3D", "receiver reference point"),
    EntityDoc("/room/receiver/photodiodes", "Points3D", "photodiode layout around the true receiver"),
    EntityDoc("/room/receiver/normals", "Arrows3D", "photodiode normals (10 cm arrows), when given"),
    EntityDoc("/room/track/estimate", "Points3D", "estimated receiver track (trail)"),
    EntityDoc("/room/estimate/ellipsoid_{n}sigma", "Ellipsoids3D", "filter n-σ covariance ellipsoid"),
)
"""The entity paths of a recording (README table)."""


def entity_table_markdown() -> str:
    """:data:`ENTITY_TABLE` as a Markdown table."""
    lines = ["| entity path | archetype | content |", "| --- | --- | --- |"]
    lines += [f"| `{e.path}` | {e.archetype} | {e.content} |" for e in ENTITY_TABLE]
    return "\n".join(lines)


def sigma_tag(n_sigma: float) -> str:
    """``3`` → ``'3sigma'``, ``2.5`` → ``'2p5sigma'`` (entity-path safe)."""
    return f"{float(n_sigma):g}".replace(".", "p") + "sigma"


def entity_name(name: str) -> str:
    """An observation name as an entity path part (``'rtof.d11'`` → ``'rtof_d11'``)."""
    return re.sub(r"[^A-Za-z0-9_-]", "_", str(name)) or "_"


@dataclass(frozen=True)
class RecordingInfo:
    """What :func:`write_recording` wrote.

    Attributes
    ----------
    path : Path
    n_bytes : int
    wall_time : float [s]
        Building (logging + encoding) and writing the recording, without importing rerun.
    import_time : float [s]
        Importing rerun in this call (0 when it was already imported): a once-per-process cost.
    recording_id : str
    """

    path: Path
    n_bytes: int
    wall_time: float
    import_time: float
    recording_id: str


# ---------------------------------------------------------------------------------------------------------------
# geometry helpers (pure numpy, tested on their own)


def _check_n_sigma(n_sigma: float) -> float:
    n = float(n_sigma)
    if not (math.isfinite(n) and n > 0):
        raise TrackingError(f"n_sigma must be finite and > 0, got {n_sigma!r}")
    return n


def covariance_ellipses(centers, cov, n_sigma: float = DEFAULT_N_SIGMA, n_points: int = ELLIPSE_POINTS
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Closed n-σ ellipses {c + n A u : |u| = 1}, A Aᵀ = C, sampled as polylines.

    Every point p satisfies (p − c)ᵀ C⁻¹ (p − c) = n²: the boundary of the region holding the Gaussian's mass
    1 − exp(−n²/2) (98.9 % for n = 3).

    Parameters
    ----------
    centers : (k, 2) [m]
    cov : (k, 2, 2) [m²]
        Symmetric positive semi-definite (negative eigenvalues from round-off are clipped to 0).
    n_sigma : float
    n_points : int
        Points per ellipse including the repeated first point (>= 4).

    Returns
    -------
    strips : (k', n_points, 2) [m]
        One ellipse per finite row.
    keep : (k,) bool
        Rows with finite center and covariance.
    """
    n = _check_n_sigma(n_sigma)
    c = np.asarray(centers, dtype=float)
    C = np.asarray(cov, dtype=float)
    if c.ndim != 2 or c.shape[1] != 2 or C.shape != (c.shape[0], 2, 2):
        raise TrackingError(f"centers must be (k, 2) and cov (k, 2, 2), got {c.shape} and {C.shape}")
    if int(n_points) < 4:
        raise TrackingError(f"n_points must be >= 4, got {n_points!r}")
    keep = np.all(np.isfinite(c), axis=1) & np.all(np.isfinite(C), axis=(1, 2))
    Cs = 0.5 * (C[keep] + np.swapaxes(C[keep], 1, 2))
    w, V = np.linalg.eigh(Cs)
    A = V * np.sqrt(np.clip(w, 0.0, None))[:, None, :]
    ang = np.linspace(0.0, 2.0 * np.pi, int(n_points))
    ang[-1] = 0.0
    u = np.stack([np.cos(ang), np.sin(ang)], axis=0)            # (2, m)
    strips = c[keep][:, None, :] + n * np.einsum("kij,jm->kmi", A, u)
    return strips, keep


def ellipsoid_axes(cov, n_sigma: float = DEFAULT_N_SIGMA) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Half sizes and orientation of n-σ covariance ellipsoids (``rr.Ellipsoids3D``).

    Parameters
    ----------
    cov : (k, 3, 3) or (k, 2, 2) [m²]
        A (k, 2, 2) covariance (known height, 001 eq. 3.11) is padded with a zero z variance (a flat ellipse).
    n_sigma : float

    Returns
    -------
    half_sizes : (k', 3) [m]
        n √λ along the principal axes.
    quaternions : (k', 4)
        Rotation from the ellipsoid's axes to the frame, (x, y, z, w).
    keep : (k,) bool
        Rows with a finite covariance.
    """
    from scipy.spatial.transform import Rotation

    n = _check_n_sigma(n_sigma)
    C = np.asarray(cov, dtype=float)
    if C.ndim != 3 or C.shape[1:] not in ((2, 2), (3, 3)):
        raise TrackingError(f"cov must be (k, 3, 3) or (k, 2, 2), got {C.shape}")
    if C.shape[1] == 2:
        C3 = np.zeros((C.shape[0], 3, 3))
        C3[:, :2, :2] = C
        C = C3
    keep = np.all(np.isfinite(C), axis=(1, 2))
    Cs = 0.5 * (C[keep] + np.swapaxes(C[keep], 1, 2))
    w, V = np.linalg.eigh(Cs)
    # a rotation needs det +1: flip the last axis of left-handed eigenbases (an ellipsoid is symmetric)
    V[np.linalg.det(V) < 0, :, 2] *= -1.0
    half = n * np.sqrt(np.clip(w, 0.0, None))
    quat = Rotation.from_matrix(V).as_quat() if V.shape[0] else np.zeros((0, 4))
    return half, quat, keep


def ego_to_road(points, ego_pose, front: float, L: float) -> np.ndarray:
    """Ego-frame points → road frame, per step.

    The ego frame has its origin at RX1 (the ego's front-left light unit) with +x to its right, r = (sin h, −cos h),
    and +y forward, f = (cos h, sin h) (docs/ARCHITECTURE.md); RX1 = rear axle + front · f + (L/2) · left in the
    road frame (:mod:`scenarios.vehicles`).

    Parameters
    ----------
    points : (n, ..., 2) [m]
    ego_pose : (n, 3) [m, m, rad]
        Rear-axle centre and heading of the ego in the road frame.
    front : float [m]
        Front face ahead of the rear axle (length − rear overhang).
    L : float [m]
        Receiver separation.
    """
    p = np.asarray(points, dtype=float)
    pose = np.asarray(ego_pose, dtype=float)
    h = pose[:, 2]
    f = np.stack([np.cos(h), np.sin(h)], axis=-1)
    r = np.stack([np.sin(h), -np.cos(h)], axis=-1)
    rx1 = pose[:, :2] + front * f - 0.5 * L * r
    shape = (pose.shape[0],) + (1,) * (p.ndim - 2) + (2,)
    return (rx1.reshape(shape) + p[..., :1] * r.reshape(shape) + p[..., 1:2] * f.reshape(shape))


def target_outline(tx: np.ndarray, psi: np.ndarray, length: float) -> np.ndarray:
    """Closed outline (n, 5, 2) of a target whose rear corners are TX1 (left), TX2 (right), in the ego frame.

    The target's forward direction in the ego frame is (−sin ψ, cos ψ) (docs/ARCHITECTURE.md).
    """
    fwd = np.stack([-np.sin(psi), np.cos(psi)], axis=-1)[:, None, :] * length
    t1, t2 = tx[:, 0:1], tx[:, 1:2]
    return np.concatenate([t1, t1 + fwd, t2 + fwd, t2, t1], axis=1)


# ---------------------------------------------------------------------------------------------------------------
# low-level logging


def _rr():
    import rerun as rr
    return rr


def _time_column(t):
    rr = _rr()
    return [rr.TimeColumn(TIMELINE, duration=np.asarray(t, dtype=float))]


def _send_scalars(rec, path: str, t: np.ndarray, values, keep=None) -> int:
    """Send one series (values (n,)) or several in one entity (values (n, k)); rows not all finite are left out."""
    rr = _rr()
    v = np.asarray(values, dtype=float)
    if v.ndim == 1:
        v = v[:, None]
    ok = np.all(np.isfinite(v), axis=1)
    if keep is not None:
        ok &= keep
    count = int(np.count_nonzero(ok))
    if count == 0:
        return 0
    cols = rr.Scalars.columns(scalars=v[ok].ravel())
    if v.shape[1] > 1:
        cols = cols.partition(np.full(count, v.shape[1]))
    rec.send_columns(path, indexes=_time_column(t[ok]), columns=cols)
    return count


def _style_lines(rec, path: str, names, colors, widths=None) -> None:
    rr = _rr()
    rec.log(path, rr.SeriesLines(names=list(names), colors=list(colors),
                                 widths=list(widths) if widths is not None else None), static=True)


def _style_points(rec, path: str, name: str, color, marker: str = "cross", size: float = 4.0) -> None:
    rr = _rr()
    rec.log(path, rr.SeriesPoints(names=[name], colors=[color], markers=[marker], marker_sizes=[size]), static=True)


def _send_points2d(rec, path: str, t, positions, per_row: int, keep=None) -> None:
    """positions (n, per_row, 2); rows with a non-finite point are left out."""
    rr = _rr()
    p = np.asarray(positions, dtype=float).reshape(len(t), per_row, 2)
    ok = np.all(np.isfinite(p), axis=(1, 2))
    if keep is not None:
        ok &= keep
    if not ok.any():
        return
    cols = rr.Points2D.columns(positions=p[ok].reshape(-1, 2))
    if per_row > 1:
        cols = cols.partition(np.full(int(ok.sum()), per_row))
    rec.send_columns(path, indexes=_time_column(t[ok]), columns=cols)


def _send_strips2d(rec, path: str, t, strips, keep=None) -> None:
    """strips (n, m, 2): one polyline per row; rows with a non-finite point are left out."""
    rr = _rr()
    s = np.asarray(strips, dtype=float)
    ok = np.all(np.isfinite(s), axis=(1, 2))
    if keep is not None:
        ok &= keep
    if not ok.any():
        return
    cols = rr.LineStrips2D.columns(strips=s[ok]).partition(np.ones(int(ok.sum()), dtype=int))
    rec.send_columns(path, indexes=_time_column(t[ok]), columns=cols)


def _send_arrows2d(rec, path: str, t, origins, vectors) -> None:
    rr = _rr()
    o = np.asarray(origins, dtype=float)
    v = np.asarray(vectors, dtype=float)
    ok = np.all(np.isfinite(o), axis=1) & np.all(np.isfinite(v), axis=1)
    if not ok.any():
        return
    rec.send_columns(path, indexes=_time_column(t[ok]),
                     columns=rr.Arrows2D.columns(origins=o[ok], vectors=v[ok]))


def _ui(radius: float):
    return _rr().components.Radius.ui_points(radius)


def _style_points2d(rec, path, colors, radius=4.0, labels=None) -> None:
    rr = _rr()
    rec.log(path, rr.Points2D.from_fields(colors=colors, radii=_ui(radius), labels=labels,
                                          show_labels=labels is not None), static=True)


def _style_strips2d(rec, path, color, radius=1.0, label=None) -> None:
    rr = _rr()
    rec.log(path, rr.LineStrips2D.from_fields(colors=[color], radii=_ui(radius),
                                              labels=[label] if label else None, show_labels=False), static=True)


# ---------------------------------------------------------------------------------------------------------------
# the run's contents


def _axes_of(result) -> list[tuple[str, str]]:
    axes = [("x", "x"), ("y", "y")]
    if getattr(result, "error_z", None) is not None:
        axes.append(("z", "z"))
    return axes


def _point_name(result) -> str:
    return getattr(result, "tracked_point", None) or ("receiver" if _is_robot(result) else "TX1")


def _is_robot(result) -> bool:
    # submodule import: works where a tests/scenarios directory makes ``scenarios`` a namespace package
    from scenarios.registry import ROBOT_SCENARIOS
    return result.config.scenario in ROBOT_SCENARIOS


def log_time_series(rec, result, confidence: float = DEFAULT_CONFIDENCE) -> None:
    """Error, ±σ, ±√CRLB, ±√PCRLB per axis; NEES, NIS with χ² bounds; residuals vs ±σ_w (``/series``)."""
    from tracking.metrics.consistency import chi2_interval

    t = np.asarray(result.t, dtype=float)
    point = _point_name(result)
    for ax, label in _axes_of(result):
        base = f"series/{ax}"
        err = getattr(result, f"error_{ax}")
        sig = getattr(result, f"sigma_{ax}")
        crlb = getattr(result, f"sqrt_crlb_{ax}")
        pcrlb = getattr(result, f"sqrt_pcrlb_{ax}")
        _style_lines(rec, f"{base}/error", [f"{label} error ({point}) [m]"], [COLORS["error"]], [1.5])
        _style_lines(rec, f"{base}/sigma", ["+σ filter", "−σ filter"], [COLORS["sigma"]] * 2)
        _style_lines(rec, f"{base}/sqrt_crlb", ["+√CRLB", "−√CRLB"], [COLORS["crlb"]] * 2)
        _style_lines(rec, f"{base}/sqrt_pcrlb", ["+√PCRLB", "−√PCRLB"], [COLORS["pcrlb"]] * 2)
        _send_scalars(rec, f"{base}/error", t, err)
        _send_scalars(rec, f"{base}/sigma", t, np.stack([sig, -np.asarray(sig)], axis=1))
        _send_scalars(rec, f"{base}/sqrt_crlb", t, np.stack([crlb, -np.asarray(crlb)], axis=1))
        _send_scalars(rec, f"{base}/sqrt_pcrlb", t, np.stack([pcrlb, -np.asarray(pcrlb)], axis=1))

    nx = int(np.asarray(result.x_est).shape[1])
    iv = chi2_interval(nx, 1, confidence)
    pct = f"{100 * confidence:g} %"
    _style_lines(rec, "series/nees/value", ["NEES"], [COLORS["error"]], [1.5])
    _style_lines(rec, "series/nees/bounds", [f"χ²({nx}) {pct} lower", f"χ²({nx}) {pct} upper"],
                 [COLORS["bound"]] * 2)
    _send_scalars(rec, "series/nees/value", t, result.nees)
    ones = np.ones_like(t)
    _send_scalars(rec, "series/nees/bounds", t, np.stack([iv.lower * ones, iv.upper * ones], axis=1))

    dof = np.asarray(result.nis_dof)
    lo = np.full(t.shape, np.nan)
    hi = np.full(t.shape, np.nan)
    for d in np.unique(dof[dof > 0]):
        ivd = chi2_interval(int(d), 1, confidence)
        lo[dof == d] = ivd.lower
        hi[dof == d] = ivd.upper
    _style_lines(rec, "series/nis/value", ["NIS"], [COLORS["error"]], [1.5])
    _style_lines(rec, "series/nis/bounds", [f"χ²(n_z) {pct} lower", f"χ²(n_z) {pct} upper"], [COLORS["bound"]] * 2)
    _send_scalars(rec, "series/nis/value", t, result.nis)
    _send_scalars(rec, "series/nis/bounds", t, np.stack([lo, hi], axis=1))
    gated = np.asarray(result.gated, dtype=bool)
    if gated.any():
        _style_points(rec, "series/nis/gated", "gated (rejected) update", COLORS["gated"])
        _send_scalars(rec, "series/nis/gated", t, result.nis, keep=gated)

    for j, name in enumerate(result.observation_names):
        base = f"series/residual/{entity_name(name)}"
        sw = np.sqrt(np.asarray(result.R, dtype=float)[:, j])
        _style_lines(rec, f"{base}/value", [f"residual {name}"], [COLORS["residual"]], [1.5])
        _style_lines(rec, f"{base}/sigma_w", ["+σ_w", "−σ_w"], [COLORS["sigma_w"]] * 2)
        _send_scalars(rec, f"{base}/value", t, np.asarray(result.residual, dtype=float)[:, j])
        _send_scalars(rec, f"{base}/sigma_w", t, np.stack([sw, -sw], axis=1))


def _link_labels(shape, robot: bool) -> list[tuple[tuple[int, ...], str, str]]:
    """(index, entity suffix, legend) for each link of a (n, a[, b]) power array."""
    out = []
    if len(shape) == 2:
        for i in range(shape[1]):
            out.append(((i,), f"pd{i + 1}" if robot else f"rx{i + 1}", f"PD {i + 1}" if robot else f"RX{i + 1}"))
        return out
    for i in range(shape[1]):
        for j in range(shape[2]):
            if robot:
                out.append(((i, j), f"pd{i + 1}/led{j + 1 if shape[2] > 1 else ''}",
                            f"PD {i + 1} ← LED{j + 1 if shape[2] > 1 else ''}"))
            else:
                out.append(((i, j), f"rx{i + 1}/tx{j + 1}", f"RX{i + 1} ← TX{j + 1}"))
    return out


def log_power_snr(rec, result) -> None:
    """Received power [W] and SNR [dB] per receiver and transmitter, invalid steps marked (``/series/power``,
    ``/series/snr``); the reason logged as text whenever the validity changes (``/log/validity``)."""
    rr = _rr()
    t = np.asarray(result.t, dtype=float)
    robot = _is_robot(result)
    valid = np.asarray(result.valid, dtype=bool)
    power = None if result.received_power is None else np.asarray(result.received_power, dtype=float)
    snr = None if result.snr is None else np.asarray(result.snr, dtype=float)
    for kind, arr in (("power", power), ("snr", snr)):
        if arr is None or arr.ndim < 2:
            continue
        if kind == "snr":
            with np.errstate(divide="ignore", invalid="ignore"):
                arr = 10.0 * np.log10(np.where(arr > 0, arr, np.nan))
        unit = "W" if kind == "power" else "dB"
        links = _link_labels(arr.shape, robot)
        for c, (idx, suffix, legend) in enumerate(links):
            path = f"series/{kind}/{suffix}"
            _style_lines(rec, path, [f"{legend} [{unit}]"], [_LINK_COLORS[c % len(_LINK_COLORS)]])
            _send_scalars(rec, path, t, arr[(slice(None),) + idx])
        if (~valid).any():
            flat = arr.reshape(arr.shape[0], -1)
            finite = np.isfinite(flat)
            floor = float(np.min(flat[finite])) if finite.any() else 0.0
            with np.errstate(invalid="ignore"):
                at = np.where(finite.any(axis=1), np.nanmin(np.where(finite, flat, np.nan), axis=1), floor)
            _style_points(rec, f"series/{kind}/invalid", "invalid step", COLORS["invalid"])
            _send_scalars(rec, f"series/{kind}/invalid", t, at, keep=~valid)
    # the reason, whenever it changes (a handful of rows)
    reason = np.asarray(result.reason, dtype=str)
    change = np.flatnonzero(np.concatenate([[True], reason[1:] != reason[:-1]]))
    if change.size and not (change.size == 1 and reason[0] == ""):
        texts = [reason[k] or "valid" for k in change]
        levels = ["WARN" if reason[k] else "INFO" for k in change]
        rec.send_columns("log/validity", indexes=_time_column(t[change]),
                         columns=rr.TextLog.columns(text=texts, level=levels))


VEHICLE_TRAILS = ("world/track/tx1_true", "world/track/tx1_estimate", "world/track/tx2_true",
                  "world/track/tx2_estimate", "road/track/tx1_true", "road/track/tx1_estimate", "error/estimate")
"""Entities drawn as trails (history up to the time cursor) in a vehicle recording."""

ROBOT_TRAILS = ("room/track/estimate", "error/estimate")
"""Entities drawn as trails in a robot recording."""


def trail_paths(result) -> tuple[str, ...]:
    """The trail entities of a run's recording (:data:`VEHICLE_TRAILS` or :data:`ROBOT_TRAILS`)."""
    return ROBOT_TRAILS if _is_robot(result) else VEHICLE_TRAILS


def _trail():
    import rerun.blueprint as rrb
    return rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative())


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
    from scenarios.registry import parameters
    from tracking.models.vehicle import IPSI, IX, IY, tx_from_state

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
    from scenarios.highway import LANE_WIDTH
    ys = (-1.5 * LANE_WIDTH, -0.5 * LANE_WIDTH, 0.5 * LANE_WIDTH, 1.5 * LANE_WIDTH, 2.5 * LANE_WIDTH)
    return np.array([[[x_min, y], [x_max, y]] for y in ys])


def log_vehicle_scene(rec, result, scn, n_sigma: float = DEFAULT_N_SIGMA) -> list[str]:
    """Top views (ego frame ``/world``, road frame ``/road``) and the error plane (``/error``).

    Returns the entity paths that are trails (for :func:`run_blueprint`).
    """
    rr = _rr()
    g = _vehicle_geometry(result, scn)
    t = g.t
    tag = sigma_tag(n_sigma)
    trails = []

    # ---- ego frame
    rec.log("world", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    ego = np.array([[[0.0, 0.0], [g.L, 0.0], [g.L, -g.length], [0.0, -g.length], [0.0, 0.0]]])
    rec.log("world/ego/outline", rr.LineStrips2D(ego, colors=[COLORS["ego"]], radii=_ui(1.5), labels=["ego"]),
            static=True)
    rec.log("world/ego/rx", rr.Points2D([[0.0, 0.0], [g.L, 0.0]], colors=[COLORS["rx"]], radii=_ui(5.0),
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
        rec.log("world/lanes", rr.LineStrips2D(lanes, colors=[COLORS["lanes"]], radii=_ui(0.75)), static=True)
    outline = target_outline(g.tx_true, g.psi_true, g.length)
    _style_strips2d(rec, "world/target/outline", COLORS["target"], 1.5, "target (truth)")
    _send_strips2d(rec, "world/target/outline", t, outline)
    _style_points2d(rec, "world/target/tx", [COLORS["tx"]], 5.0, ["TX1", "TX2"])
    _send_points2d(rec, "world/target/tx", t, g.tx_true, 2)
    _style_points2d(rec, "world/estimate/tx", [COLORS["estimate"]], 3.0)
    _send_points2d(rec, "world/estimate/tx", t, g.tx_est, 2)
    for name, tx, psi, color in (("target", g.tx_true, g.psi_true, COLORS["truth"]),
                                 ("estimate", g.tx_est, g.psi_est, COLORS["estimate"])):
        mid = 0.5 * (tx[:, 0] + tx[:, 1])
        fwd = HEADING_ARROW_LENGTH * np.stack([-np.sin(psi), np.cos(psi)], axis=-1)
        rec.log(f"world/{name}/heading", rr.Arrows2D.from_fields(colors=[color], radii=_ui(1.0)), static=True)
        _send_arrows2d(rec, f"world/{name}/heading", t, mid, fwd)
    strips, keep = covariance_ellipses(g.tx_est[:, 0], g.P_xy, n_sigma)
    _style_strips2d(rec, f"world/estimate/ellipse_{tag}", COLORS["estimate"], 1.0, f"{n_sigma:g}σ filter")
    _send_strips2d(rec, f"world/estimate/ellipse_{tag}", t[keep], strips)
    if g.pcrlb_xy is not None:
        strips, keep = covariance_ellipses(g.tx_true[:, 0], g.pcrlb_xy, n_sigma)
        _style_strips2d(rec, f"world/estimate/pcrlb_ellipse_{tag}", COLORS["pcrlb_ellipse"], 1.0,
                        f"{n_sigma:g}σ PCRLB")
        _send_strips2d(rec, f"world/estimate/pcrlb_ellipse_{tag}", t[keep], strips)
    for j in range(2):
        for kind, tx, color in (("true", g.tx_true, COLORS["truth"]), ("estimate", g.tx_est, COLORS["estimate"])):
            path = f"world/track/tx{j + 1}_{kind}"
            _style_points2d(rec, path, [color], 1.5)
            _send_points2d(rec, path, t, tx[:, j], 1)
            trails.append(path)

    # ---- road frame
    rec.log("road", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    ego_road = ego_to_road(np.broadcast_to(ego, (t.shape[0],) + ego.shape[1:]), g.ego_pose, g.front, g.L)
    x_min = float(np.min(ego_road[..., 0])) - 5.0
    tgt_road = ego_to_road(outline, g.ego_pose, g.front, g.L)
    x_max = float(np.nanmax(tgt_road[..., 0])) + 5.0 if np.isfinite(tgt_road).any() else x_min + 50.0
    rec.log("road/lanes", rr.LineStrips2D(_lane_lines_road(x_min, x_max), colors=[COLORS["lanes"]],
                                          radii=_ui(0.75)), static=True)
    _style_strips2d(rec, "road/ego/outline", COLORS["ego"], 1.5, "ego")
    _send_strips2d(rec, "road/ego/outline", t, ego_road)
    _style_strips2d(rec, "road/target/outline", COLORS["target"], 1.5, "target (truth)")
    _send_strips2d(rec, "road/target/outline", t, tgt_road)
    rx_road = ego_to_road(np.broadcast_to(np.array([[0.0, 0.0], [g.L, 0.0]]), (t.shape[0], 2, 2)), g.ego_pose,
                          g.front, g.L)
    _style_points2d(rec, "road/ego/rx", [COLORS["rx"]], 3.0)
    _send_points2d(rec, "road/ego/rx", t, rx_road, 2)
    tx_road = ego_to_road(g.tx_true, g.ego_pose, g.front, g.L)
    est_road = ego_to_road(g.tx_est, g.ego_pose, g.front, g.L)
    _style_points2d(rec, "road/target/tx", [COLORS["tx"]], 3.0)
    _send_points2d(rec, "road/target/tx", t, tx_road, 2)
    _style_points2d(rec, "road/estimate/tx", [COLORS["estimate"]], 2.0)
    _send_points2d(rec, "road/estimate/tx", t, est_road, 2)
    for kind, pts, color in (("true", tx_road, COLORS["truth"]), ("estimate", est_road, COLORS["estimate"])):
        path = f"road/track/tx1_{kind}"
        _style_points2d(rec, path, [color], 1.0)
        _send_points2d(rec, path, t, pts[:, 0], 1)
        trails.append(path)

    # ---- error plane of TX1
    pc = g.pcrlb_xy
    trails += log_error_plane(rec, t, g.tx_est[:, 0] - g.tx_true[:, 0], g.P_xy, pc, n_sigma)
    return trails


def log_error_plane(rec, t, error, P_xy, pcrlb_xy=None, n_sigma: float = DEFAULT_N_SIGMA) -> list[str]:
    """The tracked point's error plane (``/error``, y-up): estimate − truth as a trail, the filter's n-σ ellipse
    around it and the PCRLB's around the origin (the truth).

    Parameters
    ----------
    rec : rerun.RecordingStream
    t : (n,) [s]
    error : (n, 2) [m]
        x̂ − x, ŷ − y of the tracked point.
    P_xy : (n, 2, 2) [m²]
        Filter covariance of (x, y).
    pcrlb_xy : (n, 2, 2) [m²], optional
    n_sigma : float

    Returns
    -------
    list of str
        The trail entities.
    """
    rr = _rr()
    t = np.asarray(t, dtype=float)
    e = np.asarray(error, dtype=float)
    tag = sigma_tag(n_sigma)
    rec.log("error", rr.Transform3D(scale=[1.0, -1.0, 1.0]), static=True)
    rec.log("error/truth", rr.Points2D([[0.0, 0.0]], colors=[COLORS["truth"]], radii=_ui(5.0), labels=["truth"]),
            static=True)
    _style_points2d(rec, "error/estimate", [COLORS["estimate"]], 1.5)
    _send_points2d(rec, "error/estimate", t, e, 1)
    strips, keep = covariance_ellipses(e, P_xy, n_sigma)
    _style_strips2d(rec, f"error/ellipse_{tag}", COLORS["estimate"], 1.0, f"{n_sigma:g}σ filter")
    _send_strips2d(rec, f"error/ellipse_{tag}", t[keep], strips)
    if pcrlb_xy is not None:
        strips, keep = covariance_ellipses(np.zeros_like(e), pcrlb_xy, n_sigma)
        _style_strips2d(rec, f"error/pcrlb_ellipse_{tag}", COLORS["pcrlb_ellipse"], 1.0, f"{n_sigma:g}σ PCRLB")
        _send_strips2d(rec, f"error/pcrlb_ellipse_{tag}", t[keep], strips)
    return ["error/estimate"]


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
    rr = _rr()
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
                                      colors=[COLORS["room"]], radii=_ui(1.0), fill_mode="MajorWireframe"),
            static=True)
    rec.log(f"{root}/led", rr.Points3D([led], colors=[COLORS["led"]], radii=_ui(8.0), labels=["LED"]), static=True)
    rec.log(f"{root}/led/axis", rr.Arrows3D(origins=[led], vectors=[[0.0, 0.0, -0.5]], colors=[COLORS["led"]]),
            static=True)
    ok = np.all(np.isfinite(rt), axis=1)
    rec.log(f"{root}/path/true", rr.LineStrips3D([rt[ok]], colors=[COLORS["truth"]], radii=_ui(1.0)), static=True)
    for kind, pts, color in (("true", rt, COLORS["truth"]), ("estimate", re_, COLORS["estimate"])):
        path = f"{root}/receiver/{kind}"
        rec.log(path, rr.Points3D.from_fields(colors=[color], radii=_ui(5.0)), static=True)
        good = np.all(np.isfinite(pts), axis=1)
        if good.any():
            rec.send_columns(path, indexes=_time_column(t[good]), columns=rr.Points3D.columns(positions=pts[good]))
    good = np.all(np.isfinite(re_), axis=1)
    trail = f"{root}/track/estimate"
    rec.log(trail, rr.Points3D.from_fields(colors=[COLORS["estimate"]], radii=_ui(1.5)), static=True)
    if good.any():
        rec.send_columns(trail, indexes=_time_column(t[good]), columns=rr.Points3D.columns(positions=re_[good]))
    pd = rt[:, None, :] + off
    good = np.all(np.isfinite(pd), axis=(1, 2))
    rec.log(f"{root}/receiver/photodiodes", rr.Points3D.from_fields(colors=[COLORS["photodiode"]], radii=_ui(3.0)),
            static=True)
    if good.any():
        rec.send_columns(f"{root}/receiver/photodiodes", indexes=_time_column(t[good]),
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
            rec.send_columns(f"{root}/receiver/normals", indexes=_time_column(t[ok2]),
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
    rec.log(path, rr.Ellipsoids3D.from_fields(colors=[COLORS["estimate"]], line_radii=_ui(0.75),
                                              fill_mode="MajorWireframe"), static=True)
    if keep.any():
        rec.send_columns(path, indexes=_time_column(t[keep]),
                         columns=rr.Ellipsoids3D.columns(centers=re_[keep], half_sizes=half_k, quaternions=quat_k))
    return [trail]


# ---------------------------------------------------------------------------------------------------------------
# blueprint


def _series_view(origin: str, name: str):
    import rerun.blueprint as rrb
    return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=rrb.PlotLegend(corner="RightTop"))


def _flipped_view(root: str, name: str, overrides: dict):
    """A 2-D view of the entities under ``root`` seen from the root frame ``/``, so that the static y-flip
    logged on ``root`` applies (a view's own origin frame is never transformed) and +y points up."""
    import rerun.blueprint as rrb
    return rrb.Spatial2DView(origin="/", contents=[f"+ {root}/**"], name=name,
                             overrides={k: v for k, v in overrides.items() if k.startswith(root + "/")})


def run_blueprint(result, trails=(), n_sigma: float = DEFAULT_N_SIGMA, confidence: float = DEFAULT_CONFIDENCE):
    """The layout stored in the recording: spatial views left, bounds and consistency in the middle, residuals
    and power on the right."""
    import rerun.blueprint as rrb

    point = _point_name(result)
    pct = f"{100 * confidence:g} %"
    overrides = {f"/{p}": _trail() for p in trails}
    if _is_robot(result):
        spatial = rrb.Vertical(
            rrb.Spatial3DView(origin="/room", name=f"Room (3-D) [m] ({n_sigma:g}σ ellipsoids)",
                              overrides={k: v for k, v in overrides.items() if k.startswith("/room")}),
            _flipped_view("/error", f"{point} error plane (estimate − truth) [m]", overrides),
            row_shares=[3, 2])
    else:
        spatial = rrb.Vertical(
            _flipped_view("/world", f"Top view, ego frame [m] ({n_sigma:g}σ ellipses)", overrides),
            _flipped_view("/road", "Road frame [m]", overrides),
            _flipped_view("/error", f"{point} error plane (estimate − truth) [m]", overrides),
            row_shares=[3, 1, 2])
    nx = int(np.asarray(result.x_est).shape[1])
    bounds = [_series_view(f"/series/{ax}", f"{ax} of {point}: error, ±σ, ±√CRLB, ±√PCRLB [m]")
              for ax, _ in _axes_of(result)]
    bounds += [_series_view("/series/nees", f"NEES, χ²({nx}) {pct} bounds"),
               _series_view("/series/nis", f"NIS, χ²(n_z) {pct} bounds")]
    residuals = [_series_view(f"/series/residual/{entity_name(o)}", f"residual {o} vs ±σ_w")
                 for o in result.observation_names]
    right = rrb.Tabs(
        rrb.Grid(*residuals, name="Residuals", grid_columns=2 if len(residuals) > 3 else 1),
        rrb.Vertical(_series_view("/series/power", "Received power [W]"),
                     _series_view("/series/snr", "SNR [dB]"),
                     rrb.TextLogView(origin="/log", name="Validity"), row_shares=[2, 2, 1],
                     name="Power / SNR"),
        active_tab=0)
    return rrb.Blueprint(
        rrb.Horizontal(spatial, rrb.Vertical(*bounds), right, column_shares=[2.0, 2.0, 1.5]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline=TIMELINE))


# ---------------------------------------------------------------------------------------------------------------
# whole recordings


def _scenario_of(result):
    try:
        # the study's per-process memo: the run just built this scenario (scenarios are read-only)
        from tracking.studies.common import scenario_by_name as _scenario
    except ImportError:
        from scenarios.registry import get
        return get(result.config.scenario, **dict(result.config.scenario_overrides))
    return _scenario(result.config.scenario, tuple(result.config.scenario_overrides))


def log_run(rec, result, scenario=None, n_sigma: float = DEFAULT_N_SIGMA, confidence: float = DEFAULT_CONFIDENCE,
            robot_geometry=None) -> list[str]:
    """Log a run's contents to ``rec`` (any sink); returns the trail entity paths.

    Parameters
    ----------
    rec : rerun.RecordingStream
    result : RunResult
    scenario : VehicleScenario or RobotScenario, optional
        Rebuilt from the run's configuration if None.
    n_sigma : float
    confidence : float
    robot_geometry : mapping, optional
        For robot runs: keyword arguments of :func:`log_room_3d` other than ``rec``/``t``/``receiver_*``/``cov``
        (``led``, ``room``, ``pd_offsets``, ``pd_normals``); taken from the scenario and the robot tracker if None.
    """
    n_sigma = _check_n_sigma(n_sigma)
    scn = _scenario_of(result) if scenario is None else scenario
    if _is_robot(result):
        trails = _log_robot(rec, result, scn, n_sigma, robot_geometry)
    else:
        trails = log_vehicle_scene(rec, result, scn, n_sigma)
    log_time_series(rec, result, confidence)
    log_power_snr(rec, result)
    return trails


def _log_robot(rec, result, scn, n_sigma, robot_geometry) -> list[str]:
    """The room view (:func:`log_room_3d`) and the error plane of a robot run (:mod:`tracking.studies.robot`)."""
    if robot_geometry is None:
        from tracking.studies.robot_run import recording_geometry
        robot_geometry = recording_geometry(result)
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


def _new_stream(recording_id):
    rr = _rr()
    rid = str(recording_id) if recording_id is not None else str(uuid.uuid4())
    rec = rr.RecordingStream(APP_ID, recording_id=rid)
    if not rec.is_enabled():
        raise TrackingError("rerun logging is disabled (environment variable RERUN=off?); unset it to write a "
                            "recording, or pass --no-rrd")
    return rec, rid


def recording_bytes(result, *, scenario=None, n_sigma: float = DEFAULT_N_SIGMA,
                    confidence: float = DEFAULT_CONFIDENCE, recording_id=None, robot_geometry=None
                    ) -> tuple[bytes, str]:
    """The .rrd of a run (recording + stored blueprint) as bytes, and its recording id."""
    rec, rid = _new_stream(recording_id)
    mem = rec.memory_recording()
    # The blueprint goes through the recording's own sink *before* any data, as ``save(path,
    # default_blueprint=...)`` does: a viewer that sees data first builds a heuristic layout and keeps it.
    rec.send_blueprint(run_blueprint(result, trail_paths(result), n_sigma, confidence), make_active=True,
                       make_default=True)
    trails = log_run(rec, result, scenario, n_sigma, confidence, robot_geometry)
    if set(trails) != set(trail_paths(result)):
        raise TrackingError(f"internal: trail entities {sorted(trails)} differ from {sorted(trail_paths(result))}")
    rec.flush()
    data = mem.drain_as_bytes()
    return data, rid


def write_recording(result, path, *, scenario=None, n_sigma: float = DEFAULT_N_SIGMA,
                    confidence: float = DEFAULT_CONFIDENCE, recording_id=None, robot_geometry=None
                    ) -> RecordingInfo:
    """Build the run's recording in memory and write it atomically to ``path`` (:func:`recording_bytes`)."""
    from tracking.io import atomic_write_bytes, check_writable

    p = check_writable(path, "recording path")
    t_import = time.perf_counter()
    import rerun  # noqa: F401
    import rerun.blueprint  # noqa: F401
    start = time.perf_counter()
    data, rid = recording_bytes(result, scenario=scenario, n_sigma=n_sigma, confidence=confidence,
                                recording_id=recording_id, robot_geometry=robot_geometry)
    atomic_write_bytes(p, data)
    return RecordingInfo(path=p, n_bytes=len(data), wall_time=time.perf_counter() - start,
                         import_time=start - t_import, recording_id=rid)
