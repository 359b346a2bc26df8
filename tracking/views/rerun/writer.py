"""Whole recordings: :func:`log_run` logs a run's contents to any sink; :func:`recording_bytes` builds the .rrd
(recording + stored blueprint) in memory with an explicit ``rerun.RecordingStream``; :func:`write_recording` writes
it atomically (:func:`tracking.io.atomic_write_bytes`), so an interrupted run leaves no half file.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from tracking.errors import TrackingError
from tracking.io import atomic_write_bytes, check_writable
from tracking.methods.registry import scenario_platform
from tracking.studies.scenario_input import scenario_by_name
from tracking.views.rerun.blueprint import run_blueprint
from tracking.views.rerun.entities import APP_ID, DEFAULT_CONFIDENCE, DEFAULT_N_SIGMA, trail_paths
from tracking.views.rerun.geometry import check_n_sigma
from tracking.views.rerun.particle_cloud import log_particle_cloud
from tracking.views.rerun.robot_room import log_robot_run
from tracking.views.rerun.selection_series import log_selection
from tracking.views.rerun.series import log_power_snr, log_time_series
from tracking.views.rerun.vehicle_scene import log_vehicle_scene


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


def _scenario_of(result):
    """The run's scenario (the studies' per-process memo: the run built it already)."""
    return scenario_by_name(result.config.scenario, tuple(result.config.scenario_overrides))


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
    n_sigma = check_n_sigma(n_sigma)
    scn = _scenario_of(result) if scenario is None else scenario
    if scenario_platform(result.config.scenario) == "robot":
        trails = log_robot_run(rec, result, scn, n_sigma, robot_geometry)
    else:
        trails = log_vehicle_scene(rec, result, scn, n_sigma)
    log_particle_cloud(rec, result, scn)
    log_time_series(rec, result, confidence)
    log_power_snr(rec, result)
    log_selection(rec, result)
    return trails


def _new_stream(recording_id):
    import rerun as rr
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
