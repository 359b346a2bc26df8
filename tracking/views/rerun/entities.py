"""What a recording contains and what it is called: application id, timeline, defaults, colours, the entity
table (:data:`ENTITY_TABLE`, rendered for the README by :func:`entity_table_markdown`), entity-path names and
the trail entities of a run.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

# submodule import: works where a tests/scenarios directory makes ``scenarios`` a namespace package
from tracking.methods.registry import scenario_platform
from tracking.studies.axes import tracked_point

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
    "event_dropped": (127, 127, 127),
    "event_outliers": (255, 127, 14),
    "event_gated": (214, 39, 40),
    "event_reinitialised": (44, 160, 44),
    "led": (255, 200, 0),
    "particles": (188, 128, 189),
    "photodiode": (31, 119, 180),
    "room": (150, 150, 150),
}
"""RGB colours of the logged entities (the browser test looks for some of them in the screenshot)."""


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
    EntityDoc("/series/residual/{obs}/sigma_w", "Scalars (2)", "±σ_w of the same observation (its sampled σ_w²)"),
    EntityDoc("/series/power/rx{i}/tx{j}", "Scalars", "received power at RX i from TX j [W]"),
    EntityDoc("/series/snr/rx{i}/tx{j}", "Scalars", "SNR at RX i from TX j [dB]"),
    EntityDoc("/series/{power,snr}/pd{i}", "Scalars", "robot: received power [W] / SNR [dB] of photodiode i"),
    EntityDoc("/series/{power,snr}/invalid", "Scalars (SeriesPoints)", "steps where the measurement is invalid"),
    EntityDoc("/log/validity", "TextLog", "reason whenever the validity of the measurement changes"),
    EntityDoc("/log/noise", "TextLog (static)", "robot: which noise model the run used (signal-dependent: 002 eq. 5; "
              "constant: 001 Chapter 4's σ²)"),
    EntityDoc("/series/events/{dropped,outliers}", "Scalars (SeriesPoints)",
              "number of injected dropouts / outliers at the step (--dropout, --outliers)"),
    EntityDoc("/series/events/gated", "Scalars (SeriesPoints)", "1 at an update rejected by the χ² gate"),
    EntityDoc("/series/events/reinitialised", "Scalars (SeriesPoints)",
              "1 where the track was (re)initiated from the two-step position fix"),
    EntityDoc("/log/tracking", "TextLog", "each track (re)initiation and the detected divergence"),
    EntityDoc("/filter/mode_probability/{mode}", "Scalars", "IMM: probability of mode {mode} after each step"),
    EntityDoc("/world/estimate/particles, /room/estimate/particles", "Points2D, Points3D",
              "pf: a thinned particle cloud (100 particles) of the tracked point after each step"),
    EntityDoc("/error/particles", "Points2D", "pf: the same particles' errors (particle − truth) in the error plane"),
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


def series_axes(result) -> list[tuple[str, str]]:
    """(entity part, legend label) of the tracked point's axes: x, y, and z when the run has ``error_z``."""
    axes = [("x", "x"), ("y", "y")]
    if getattr(result, "error_z", None) is not None:
        axes.append(("z", "z"))
    return axes


def point_name(result) -> str:
    """The tracked point in legends and view names (``"TX1"``, ``"receiver"`` or the run's ``tracked_point``)."""
    return tracked_point(result.config)


VEHICLE_TRAILS = ("world/track/tx1_true", "world/track/tx1_estimate", "world/track/tx2_true",
                  "world/track/tx2_estimate", "road/track/tx1_true", "road/track/tx1_estimate", "error/estimate")
"""Entities drawn as trails (history up to the time cursor) in a vehicle recording."""

ROBOT_TRAILS = ("room/track/estimate", "error/estimate")
"""Entities drawn as trails in a robot recording."""


def trail_paths(result) -> tuple[str, ...]:
    """The trail entities of a run's recording (:data:`VEHICLE_TRAILS` or :data:`ROBOT_TRAILS`)."""
    return ROBOT_TRAILS if scenario_platform(result.config.scenario) == "robot" else VEHICLE_TRAILS
