"""The scenario registry: ``get(name, **overrides)``, ``names()``, ``parameters(name)`` (defaults),
``parameter_table(name)`` (defaults, units, ranges) and ``parse_overrides(name, ["NAME=VALUE", ...])``.

Re-exported by the package (``scenarios.get``). Builders live in :mod:`scenarios.highway`,
:mod:`scenarios.indoor` and :mod:`scenarios.chain`; each validates its own keyword arguments, and :func:`get`
rejects unknown ones first.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable

from . import chain, highway, indoor
from .chain import ChainScenario
from .errors import ScenarioError
from .indoor import RobotScenario
from .parameters import Parameter, describe
from .vehicles import VehicleScenario

_BUILDERS: dict[str, Callable] = {
    "platoon": highway.platoon,
    "join": highway.join,
    "lane-change": highway.lane_change,
    "platoon-chain": chain.platoon_chain,
    "robot": indoor.robot_diagonal,
    "robot-loop": indoor.robot_loop,
    "robot-3d": indoor.robot_3d,
}

VEHICLE_SCENARIOS = ("platoon", "join", "lane-change")
"""Names whose :func:`get` returns a :class:`~scenarios.vehicles.VehicleScenario`."""

CHAIN_SCENARIOS = ("platoon-chain",)
"""Names whose :func:`get` returns a :class:`~scenarios.chain.ChainScenario` (``link=i``: its link i, a
:class:`~scenarios.vehicles.VehicleScenario`)."""

ROBOT_SCENARIOS = ("robot", "robot-loop", "robot-3d")
"""Names whose :func:`get` returns a :class:`~scenarios.indoor.RobotScenario`."""


def names() -> tuple[str, ...]:
    """Names of the registered scenarios."""
    return tuple(_BUILDERS)


def _builder(name: str) -> Callable:
    try:
        return _BUILDERS[name]
    except (KeyError, TypeError):
        raise ScenarioError(f"unknown scenario {name!r}; valid names: {', '.join(_BUILDERS)}") from None


def parameters(name: str) -> dict[str, object]:
    """The overridable parameters of scenario ``name`` and their defaults (SI units unless suffixed)."""
    return {p.name: p.default for p in inspect.signature(_builder(name)).parameters.values()}


def parameter_table(name: str) -> tuple[Parameter, ...]:
    """The parameters of scenario ``name`` with default, unit, valid range and meaning
    (:mod:`scenarios.parameters`), in the builder's order."""
    return describe(name, parameters(name))


def parse_overrides(name: str, assignments) -> dict:
    """``NAME=VALUE`` strings (``--set``) as keyword overrides of :func:`get`, each value parsed as its parameter's
    kind; an unknown name raises ScenarioError listing the valid ones."""
    table = {p.name: p for p in parameter_table(name)}
    out = {}
    for text in assignments:
        key, sep, value = str(text).partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(f"--set must be NAME=VALUE, got {text!r}")
        if key not in table:
            raise ScenarioError(f"--set {text!r}: scenario {name!r} has no parameter {key!r}; valid: "
                                f"{', '.join(p for p, d in table.items() if d.kind != 'object')}")
        out[key] = table[key].parse(value)
    return out


def get(name: str, **overrides) -> VehicleScenario | RobotScenario | ChainScenario:
    """Build scenario ``name`` with its documented defaults, changed by ``overrides``.

    Parameters
    ----------
    name : str
        One of :func:`names`.
    **overrides
        Builder keyword arguments (e.g. ``rate_hz``, ``duration``, ``L``, ``D``, ``ego_speed``); see
        :func:`parameters`.

    Raises
    ------
    ScenarioError
        Unknown name or parameter, or an invalid value (the message names the parameter).
    """
    builder = _builder(name)
    valid = parameters(name)
    unknown = sorted(set(overrides) - set(valid))
    if unknown:
        raise ScenarioError(f"unknown parameter(s) {', '.join(unknown)} for scenario {name!r}; valid: "
                            f"{', '.join(valid)}")
    return builder(**overrides)
