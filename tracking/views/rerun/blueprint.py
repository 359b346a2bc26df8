"""The layout stored in a recording (a rerun blueprint): spatial views on the left (ego frame, road frame and
error plane, or the robot's room and error plane), bounds and consistency in the middle, residuals and power /
SNR on the right.

The 2-D views look at their root from ``/`` so that the static y-flip logged on the root applies. Trails are
given per entity (``overrides``): a view-level time range would turn every ellipse into a trail as well.
rerun.blueprint is imported inside the functions.
"""

from __future__ import annotations

import numpy as np

from tracking.methods.registry import scenario_platform
from tracking.views.rerun.entities import (
    DEFAULT_CONFIDENCE,
    DEFAULT_N_SIGMA,
    TIMELINE,
    entity_name,
    point_name,
    series_axes,
)


def _trail():
    import rerun.blueprint as rrb
    return rrb.VisibleTimeRanges(timeline=TIMELINE, start=rrb.TimeRangeBoundary.infinite(),
                                 end=rrb.TimeRangeBoundary.cursor_relative())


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
    and power on the right. ``trails``: the entities drawn with their history up to the time cursor."""
    import rerun.blueprint as rrb

    point = point_name(result)
    pct = f"{100 * confidence:g} %"
    overrides = {f"/{p}": _trail() for p in trails}
    cloud = ", particle cloud" if getattr(result, "particles", None) is not None else ""
    if scenario_platform(result.config.scenario) == "robot":
        spatial = rrb.Vertical(
            rrb.Spatial3DView(origin="/room", name=f"Room (3-D) [m] ({n_sigma:g}σ ellipsoids{cloud})",
                              overrides={k: v for k, v in overrides.items() if k.startswith("/room")}),
            _flipped_view("/error", f"{point} error plane (estimate − truth{cloud}) [m]", overrides),
            row_shares=[3, 2])
    else:
        spatial = rrb.Vertical(
            _flipped_view("/world", f"Top view, ego frame [m] ({n_sigma:g}σ ellipses{cloud})", overrides),
            _flipped_view("/road", "Road frame [m]", overrides),
            _flipped_view("/error", f"{point} error plane (estimate − truth{cloud}) [m]", overrides),
            row_shares=[3, 1, 2])
    nx = int(np.asarray(result.x_est).shape[1])
    bounds = [_series_view(f"/series/{ax}", f"{ax} of {point}: error, ±σ, ±√CRLB, ±√PCRLB [m]")
              for ax, _ in series_axes(result)]
    bounds += [_series_view("/series/nees", f"NEES, χ²({nx}) {pct} bounds"),
               _series_view("/series/nis", f"NIS, χ²(n_z) {pct} bounds")]
    if getattr(result, "selection", None) is not None:
        bounds.append(_series_view("/series/method", "best: the member used (switches in the Validity log)"))
    if getattr(result, "mode_probability", None) is not None:
        bounds.append(_series_view("/filter/mode_probability", "mode probabilities (IMM)"))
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
