"""The scenario registry and the validation of overrides (every error names the parameter)."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from scenarios.errors import ScenarioError
from scenarios.indoor import RobotScenario
from scenarios.registry import CHAIN_SCENARIOS, ROBOT_SCENARIOS, VEHICLE_SCENARIOS, get, names, parameters
from scenarios.vehicles import VehicleScenario


def test_names_and_result_types():
    assert {"platoon", "join", "lane-change", "platoon-chain", "robot", "robot-loop", "robot-3d"} == set(names())
    assert set(VEHICLE_SCENARIOS) | set(ROBOT_SCENARIOS) | set(CHAIN_SCENARIOS) == set(names())
    for name in VEHICLE_SCENARIOS:
        assert isinstance(get(name, duration=0.5), VehicleScenario)
    for name in ROBOT_SCENARIOS:
        assert isinstance(get(name, duration=4.0), RobotScenario)
    assert parameters("platoon")["gap_end"] == 18.0


def test_package_level_api_in_a_fresh_interpreter():
    """``scenarios.get`` / ``scenarios.names`` as documented (a subprocess: under pytest the tests/scenarios
    directory can shadow the package's ``__init__``)."""
    code = ("import scenarios; s = scenarios.get('platoon', duration=1.0); "
            "print(len(scenarios.names()), s.n_steps, type(s).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.split() == [str(len(names())), "201", "VehicleScenario"]


def test_unknown_name_lists_the_valid_ones():
    with pytest.raises(ScenarioError) as err:
        get("overtake")
    assert isinstance(err.value, ValueError)
    for name in names():
        assert name in str(err.value)


def test_unknown_parameter_is_rejected():
    with pytest.raises(ScenarioError, match="speeed") as err:
        get("platoon", speeed=30.0)
    assert "gap_start" in str(err.value)


@pytest.mark.parametrize("name", VEHICLE_SCENARIOS)
@pytest.mark.parametrize("param, value", [("rate_hz", 0.0), ("rate_hz", -200.0), ("duration", 0.0),
                                          ("duration", -1.0), ("L", 0.0), ("L", -1.6), ("D", 0.0), ("D", -1.6),
                                          ("ego_speed", 0.0), ("rate_hz", math.inf)])
def test_bad_vehicle_overrides_name_the_parameter(name, param, value):
    with pytest.raises(ScenarioError, match=param) as err:
        get(name, **{param: value})
    assert repr(value) in str(err.value) or str(value) in str(err.value)


@pytest.mark.parametrize("name", ROBOT_SCENARIOS)
@pytest.mark.parametrize("param, value", [("rate_hz", 0.0), ("duration", 0.0), ("duration", -3.0)])
def test_bad_robot_overrides_name_the_parameter(name, param, value):
    with pytest.raises(ScenarioError, match=param):
        get(name, **{param: value})


def test_steering_beyond_the_physical_limit():
    with pytest.raises(ScenarioError, match="steer_amplitude"):
        get("lane-change", steer_amplitude=math.radians(40.0))
    # a lateral acceleration that needs more steering than the 35° lock at low speed
    with pytest.raises(ScenarioError, match="lateral_acceleration.*physical limit"):
        get("lane-change", target_speed=2.0, lateral_acceleration=9.0)
    with pytest.raises(ScenarioError, match="max_steer_deg"):
        get("platoon", max_steer_deg=90.0)
    # a smaller physical limit makes the default manoeuvre infeasible
    with pytest.raises(ScenarioError, match="physical limit"):
        get("lane-change", max_steer_deg=1.0)


def test_other_scenario_specific_checks():
    with pytest.raises(ScenarioError, match="lateral_end"):
        get("join", lateral_end=3.5)                       # zero heading difference: not a join
    with pytest.raises(ScenarioError, match="decel"):
        get("lane-change", decel=40.0)                     # the target would stop inside the window
    with pytest.raises(ScenarioError, match="gap_start"):
        get("platoon", gap_start=0.0)
    with pytest.raises(ScenarioError, match="gap_end"):
        get("platoon", gap_end=-60.0, duration=1.0)
    with pytest.raises(ScenarioError, match="lead_in"):
        get("lane-change", lead_in=-0.1)
    with pytest.raises(ScenarioError, match="fov_deg"):
        get("join", fov_deg=100.0)
