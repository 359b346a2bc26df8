"""What each scenario's parameters mean: unit, valid range and a one-line description (:func:`describe`).

The builders (:mod:`scenarios.highway`, :mod:`scenarios.chain`, :mod:`scenarios.indoor`) validate their
arguments; the declarations here say the same thing to a user before a call (``vlp-track scenario NAME --params``,
``--set NAME=VALUE``). Every builder parameter is declared (a test checks it), with its kind: ``float``, ``bool``,
``float or none`` (None: the builder's own rule), or ``object`` (a Python value, e.g. a receiver layout: not
settable from a command line).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import ScenarioError


@dataclass(frozen=True)
class Declaration:
    """Unit, range and meaning of one builder parameter (default from the builder's signature)."""

    unit: str
    valid: str
    description: str
    kind: str = "float"


@dataclass(frozen=True)
class Parameter:
    """One parameter of a scenario: its name, default and :class:`Declaration` fields."""

    name: str
    default: object
    unit: str
    valid: str
    description: str
    kind: str

    def parse(self, text: str):
        """``text`` (a command-line value) as this parameter's kind; a ScenarioError naming it otherwise."""
        t = str(text).strip()
        if self.kind == "bool":
            if t.lower() in ("true", "1", "yes"):
                return True
            if t.lower() in ("false", "0", "no"):
                return False
            raise ScenarioError(f"{self.name} must be true or false, got {text!r}")
        if self.kind == "object":
            raise ScenarioError(f"{self.name} ({self.description}) is a Python object, not settable from the command "
                                "line; pass it to scenarios.get()")
        if self.kind == "float or none" and t.lower() == "none":
            return None
        try:
            value = float(t)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise ScenarioError(f"{self.name} must be a finite number ({self.unit}, {self.valid}), got {text!r}")
        return value


_COMMON_VEHICLE = {
    "rate_hz": Declaration("Hz", "> 0", "sampling rate (000 Section IV: 200)"),
    "duration": Declaration("s", "> 0, at least one sample period", "scenario length T"),
    "ego_speed": Declaration("m/s", "> 0", "constant ego speed (27.78 = 100 km/h)"),
    "L": Declaration("m", "> 0", "ego receiver separation RX1-RX2"),
    "D": Declaration("m", "> 0", "target transmitter separation TX1-TX2"),
    "fov_deg": Declaration("deg", "(0, 90]", "receiver half field of view"),
    "vehicle_length": Declaration("m", "> 0, >= wheelbase + rear_overhang", "car body length"),
    "wheelbase": Declaration("m", "> 0", "car wheelbase"),
    "rear_overhang": Declaration("m", ">= 0", "rear axle to rear face"),
    "max_steer_deg": Declaration("deg", "(0, 90)", "physical steering limit"),
    "parallel_tol": Declaration("rad", "> 0", "|relative heading| below which the vehicles count as parallel"),
    "heading_step_tol": Declaration("rad/step", "> 0", "heading change per step below which it counts as constant"),
    "min_distance": Declaration("m", "> 0", "far-field limit of the TX-RX distance (000 A4)"),
}

_LATERAL = "[-10.5, 10.5] (three lanes)"

_COMMON_ROBOT = {
    "rate_hz": Declaration("Hz", "> 0", "sampling rate"),
    "duration": Declaration("s", "> 0", "path length in time"),
    "height": Declaration("m", "(0, 3) (the room's height)", "receiver height above the floor"),
    "known_height": Declaration("", "true or false", "the receiver height is known (2-D state)", "bool"),
    "margin": Declaration("m", ">= 0 and < 2, or none (the layout's radius)", "clearance from the walls",
                          "float or none"),
    "layout": Declaration("", "a UniformCircular, Concentric or CustomLayout", "receiver photodiode layout",
                          "object"),
    "semi_major": Declaration("m", "> 0", "semi-major axis of the loop"),
    "semi_minor": Declaration("m", "> 0, <= semi_major", "semi-minor axis of the loop"),
    "orientation": Declaration("rad", "finite", "orientation of the loop's major axis"),
}

DECLARATIONS: dict[str, dict[str, Declaration]] = {
    "platoon": {**_COMMON_VEHICLE,
                "gap_start": Declaration("m", "> 0", "gap at t = 0"),
                "gap_end": Declaration("m", "> 0 (the target must keep a positive speed)", "gap at t = T"),
                "lateral_offset": Declaration("m", "finite", "lateral offset of the target's centre line "
                                                             "(positive left)")},
    "join": {**_COMMON_VEHICLE,
             "gap_start": Declaration("m", "> 0", "gap at t = 0"),
             "gap_end": Declaration("m", "> 0", "gap at t = T"),
             "lateral_start": Declaration("m", _LATERAL, "lateral offset of the target at t = 0"),
             "lateral_end": Declaration("m", _LATERAL + ", != lateral_start", "lateral offset at t = T")},
    "lane-change": {**_COMMON_VEHICLE,
                    "target_speed": Declaration("m/s", "> 0", "target speed before braking"),
                    "gap_start": Declaration("m", "> 0", "gap at the start of the manoeuvre"),
                    "lateral_start": Declaration("m", _LATERAL, "lateral offset at the start of the manoeuvre"),
                    "decel": Declaration("m/s^2", ">= 0 (the target must not stop)", "full braking deceleration"),
                    "brake_ramp": Declaration("s", "> 0", "build-up time of the deceleration"),
                    "lane_change_period": Declaration("s", "> 0", "period P of the steering sine"),
                    "lateral_acceleration": Declaration("m/s^2", "> 0, within the steering limit",
                                                        "peak lateral acceleration that sets the steering amplitude"),
                    "steer_amplitude": Declaration("rad", "(0, max_steer], or none (from lateral_acceleration)",
                                                   "steering amplitude", "float or none"),
                    "lead_in": Declaration("s", ">= 0", "manoeuvre start before t = 0")},
    "platoon-chain": {**_COMMON_VEHICLE,
                      "n_vehicles": Declaration("", "a whole number in [2, 10]", "vehicles in the platoon (N)"),
                      "link": Declaration("", "a whole number in [0, n_vehicles - 1]",
                                          "0: the whole chain; i: link i alone (follower i tracking vehicle i - 1)"),
                      "ego_speed": Declaration("m/s", "> 0", "constant speed of the tail vehicle (27.78 = 100 km/h)"),
                      "gap_start": Declaration("m", "> 0", "gap of link 1 at t = 0"),
                      "gap_end": Declaration("m", "> 0 (every vehicle must keep a positive speed)",
                                             "gap of link 1 at t = T"),
                      "gap_step": Declaration("m", "finite, every link's gap > 0",
                                              "added to both gaps of each link further back"),
                      "lateral_offset": Declaration("m", "finite", "lateral offset of each vehicle's centre line "
                                                                   "from the one behind it (positive left)")},
    "robot": {**_COMMON_ROBOT,
              "ramp": Declaration("s", "> 0, duration > 2 ramp", "acceleration / deceleration time")},
    "robot-loop": dict(_COMMON_ROBOT),
    "robot-3d": {**_COMMON_ROBOT,
                 "height_amplitude": Declaration("m", "> 0", "amplitude of the height oscillation"),
                 "height_cycles": Declaration("", "a whole number >= 0", "height oscillations per loop")},
}
"""Scenario name → parameter name → :class:`Declaration`."""


def describe(name: str, defaults: dict) -> tuple[Parameter, ...]:
    """The parameters of scenario ``name`` with their ``defaults`` (builder order) and declarations."""
    table = DECLARATIONS.get(name, {})
    missing = [p for p in defaults if p not in table]
    if missing:
        raise ScenarioError(f"scenario {name!r} does not declare its parameter(s) {', '.join(missing)}")
    return tuple(Parameter(p, default, table[p].unit, table[p].valid, table[p].description, table[p].kind)
                 for p, default in defaults.items())
