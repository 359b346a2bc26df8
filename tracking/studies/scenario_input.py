"""A scenario as a run reads it: memoised by name, the window of a run, and the link geometry it presents to the
measurement procedures (the glue between ``scenarios``, ground truth, and ``measurement``)."""

from __future__ import annotations

import functools

import numpy as np

import scenarios
from measurement.link import LinkGeometry, link_geometry
from tracking.errors import TrackingError


@functools.lru_cache(maxsize=16)
def scenario_by_name(name: str, overrides: tuple):
    """``scenarios.get`` memoised per process (a deterministic function of its arguments; results are read-only)."""
    return scenarios.get(name, **dict(overrides))


def scenario_window(scenario, start: float, duration: float | None) -> slice:
    t = scenario.t
    k0 = int(np.searchsorted(t, start - 1e-9))
    if k0 >= t.shape[0]:
        raise TrackingError(f"start must lie in [0, {float(t[-1])}] s for scenario {scenario.name!r}, got {start!r}")
    k1 = t.shape[0] if duration is None else int(np.searchsorted(t, start + duration - 1e-9))
    k1 = max(k1, k0 + 1)
    return slice(k0, min(k1, t.shape[0]))



def link_from_scenario(scenario) -> LinkGeometry:
    """The :class:`~measurement.link.LinkGeometry` a vehicle scenario presents to the measurement procedures.

    Built from the scenario's TX positions, relative heading and odometry; the scenario's own distances and angles
    are checked against it in ``tests/scenarios`` (two implementations of the same geometry).
    """
    return link_geometry(scenario.t, scenario.tx, scenario.relative_heading, scenario.L,
                         ego_step_distance=scenario.ego_step_distance,
                         target_step_distance=scenario.target_step_distance)
