"""Ground truth at 200 Hz: Ackermann vehicles on a highway (000 Section IV) and robots in a room (001 Ch. 4).

Registry (:mod:`scenarios.registry`, re-exported here)::

    import scenarios
    scenarios.names()                               # ('platoon', 'join', 'lane-change', 'robot', ...)
    sc = scenarios.get("platoon", rate_hz=100.0)    # VehicleScenario
    robot = scenarios.get("robot")                  # RobotScenario
    scenarios.parameter_table("platoon")            # each parameter: default, unit, valid range, meaning

``get`` passes keyword overrides to the scenario's builder (:mod:`scenarios.highway`, :mod:`scenarios.indoor`),
which validates them; an unknown name or an unknown override raises :class:`ScenarioError` listing the valid ones.
Modules: ``errors``, ``profiles`` (input profiles), ``kinematics`` (kinematic bicycle), ``vehicles`` (bodies, light
units, ego-frame geometry), ``highway``, ``chain`` (a platoon of N vehicles), ``indoor``, ``registry``,
``plotting`` (matplotlib, imported on demand). This package imports neither ``measurement`` nor ``tracking``.
"""

from __future__ import annotations

from .chain import ChainScenario
from .errors import ScenarioError
from .indoor import Concentric, CustomLayout, RobotScenario, UniformCircular, proposition1_layout
from .registry import (
    CHAIN_SCENARIOS,
    ROBOT_SCENARIOS,
    VEHICLE_SCENARIOS,
    get,
    names,
    parameter_table,
    parameters,
    parse_overrides,
)
from .vehicles import VehicleBody, VehicleScenario

__all__ = ["CHAIN_SCENARIOS", "ChainScenario", "Concentric", "CustomLayout", "ROBOT_SCENARIOS", "RobotScenario",
           "ScenarioError", "UniformCircular", "VEHICLE_SCENARIOS", "VehicleBody", "VehicleScenario", "get", "names",
           "parameter_table", "parameters", "parse_overrides", "proposition1_layout"]
