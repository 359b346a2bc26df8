"""Glue between ``scenarios`` (ground truth) and ``measurement`` (link geometry, procedures, models)."""

from __future__ import annotations

from measurement.link import LinkGeometry, link_geometry


def link_from_scenario(scenario) -> LinkGeometry:
    """The :class:`~measurement.link.LinkGeometry` a vehicle scenario presents to the measurement procedures.

    Built from the scenario's TX positions, relative heading and odometry; the scenario's own distances and angles
    are checked against it in ``tests/scenarios`` (two implementations of the same geometry).
    """
    return link_geometry(scenario.t, scenario.tx, scenario.relative_heading, scenario.L,
                         ego_step_distance=scenario.ego_step_distance,
                         target_step_distance=scenario.target_step_distance)
