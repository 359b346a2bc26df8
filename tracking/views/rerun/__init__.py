"""Rerun recordings (.rrd) of one tracked run: what a researcher opens to look at a run.

:func:`write_recording` builds the recording of a :class:`tracking.studies.tracked_run.RunResult` in memory (an explicit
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

Modules, lowest first (arrows one way): :mod:`.entities` (names, colours, the entity table, trails),
:mod:`.geometry` (pure numpy shapes), :mod:`.columns` (senders and styles), :mod:`.series`, :mod:`.error_plane`,
:mod:`.vehicle_scene`, :mod:`.robot_room`, :mod:`.blueprint`, :mod:`.writer`. rerun itself is imported only
inside the functions that log, so importing this package does not import rerun.
"""

from tracking.views.rerun.blueprint import run_blueprint
from tracking.views.rerun.entities import (
    APP_ID,
    COLORS,
    DEFAULT_CONFIDENCE,
    DEFAULT_N_SIGMA,
    ELLIPSE_POINTS,
    ENTITY_TABLE,
    HEADING_ARROW_LENGTH,
    ROBOT_TRAILS,
    TIMELINE,
    VEHICLE_TRAILS,
    EntityDoc,
    entity_name,
    entity_table_markdown,
    sigma_tag,
    trail_paths,
)
from tracking.views.rerun.error_plane import log_error_plane
from tracking.views.rerun.geometry import covariance_ellipses, ego_to_road, ellipsoid_axes, target_outline
from tracking.views.rerun.robot_room import log_room_3d
from tracking.views.rerun.series import log_power_snr, log_time_series
from tracking.views.rerun.vehicle_scene import log_vehicle_scene
from tracking.views.rerun.writer import RecordingInfo, log_run, recording_bytes, write_recording

__all__ = [
    "APP_ID", "COLORS", "DEFAULT_CONFIDENCE", "DEFAULT_N_SIGMA", "ELLIPSE_POINTS", "ENTITY_TABLE",
    "HEADING_ARROW_LENGTH", "ROBOT_TRAILS", "TIMELINE", "VEHICLE_TRAILS", "EntityDoc", "RecordingInfo",
    "covariance_ellipses", "ego_to_road", "ellipsoid_axes", "entity_name", "entity_table_markdown",
    "log_error_plane", "log_power_snr", "log_room_3d", "log_run", "log_time_series", "log_vehicle_scene",
    "recording_bytes", "run_blueprint", "sigma_tag", "target_outline", "trail_paths", "write_recording",
]
