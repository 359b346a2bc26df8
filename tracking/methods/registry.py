"""The method registry: the single place that knows which localization methods exist.

The CLI's ``--method`` choices, bound sweeps, the fused snapshot bound, figure styles, the scenarios where a method's
assumptions fail and the loosely coupled fix all read the registered :class:`~tracking.methods.spec.MethodSpec`.
Built in: the vehicle methods of 000 (:mod:`tracking.methods.vehicle`) and the robot's SIMO RSS (``rss``,
:mod:`tracking.methods.rss`). A user's package adds methods without editing this one through the entry point group
``vlp_track.methods``: each entry point loads a :class:`MethodSpec`, a sequence of them, or a callable
``register(register_method)``; they are read on the first lookup.

A *fusion* is a name of registered methods joined by ``+`` (``"rtof+aoa2"``): the members' observations are stacked
(in the order given) with a block-diagonal R, and the snapshot Fisher information is the sum of theirs.
"""

from __future__ import annotations

from collections.abc import Mapping

from scenarios.registry import ROBOT_SCENARIOS
from tracking.errors import TrackingError
from tracking.methods.rss import RSS_METHOD
from tracking.methods.selection import expand_alias, is_alias
from tracking.methods.spec import MethodSpec
from tracking.methods.vehicle import VEHICLE_METHODS
from tracking.registry import Registry

ENTRY_POINT_GROUP = "vlp_track.methods"


def check_method(name: str, spec: MethodSpec) -> None:
    """Refuse an entry that is not a :class:`MethodSpec` registered under its own name."""
    if not isinstance(spec, MethodSpec):
        raise TrackingError(f"register_method takes a MethodSpec, got {type(spec).__name__}")
    if name != spec.name:
        raise TrackingError(f"method {spec.name!r} must be registered under its own name, got {name!r}")


def adopt_method(registry: Registry, name: str, obj) -> None:
    """Register what an entry point of :data:`ENTRY_POINT_GROUP` loaded: a :class:`MethodSpec`, a sequence of them
    or a callable ``register(register_method)``."""
    def register(spec, *, replace=False):
        return registry.register(getattr(spec, "name", None), spec, replace=replace)
    if isinstance(obj, MethodSpec):
        register(obj)
    elif isinstance(obj, (list, tuple)):
        for spec in obj:
            register(spec)
    elif callable(obj):
        obj(register)
    else:
        raise TrackingError(f"entry point {name!r} of {ENTRY_POINT_GROUP} must give a MethodSpec, a sequence of "
                            f"them or a callable, got {type(obj).__name__}")


def method_registry(builtins: Mapping[str, MethodSpec]) -> Registry:
    """A method registry holding ``builtins`` and, from the first lookup, the methods of the entry points."""
    return Registry("method", ENTRY_POINT_GROUP, builtins, check_method, adopt_method)


METHODS = method_registry({**VEHICLE_METHODS, RSS_METHOD.name: RSS_METHOD})
"""The process's method registry (built-ins first, then registrations in order)."""


def register_method(spec: MethodSpec, *, replace: bool = False) -> MethodSpec:
    """Add a method to :data:`METHODS` (and so to the CLI, studies, bounds and Monte Carlo); returns ``spec``."""
    if not isinstance(spec, MethodSpec):
        raise TrackingError(f"register_method takes a MethodSpec, got {type(spec).__name__}")
    return METHODS.register(spec.name, spec, replace=replace)


def unregister_method(name: str) -> None:
    """Remove a method (no error if absent): for tests that register a method of their own."""
    METHODS.unregister(name)


def method_names(platform: str | None = None, registry: Mapping[str, MethodSpec] = METHODS) -> tuple[str, ...]:
    """Names of the registered methods (of one ``platform``, ``"vehicle"`` or ``"robot"``, if given)."""
    return tuple(name for name, spec in registry.items() if platform is None or spec.platform == platform)


def fusion_members(name: str) -> tuple[str, ...]:
    """Split a method or fusion name (``"rtof+aoa2"``) into its members, rejecting empty or repeated members."""
    if not isinstance(name, str) or not name:
        raise TrackingError(f"method must be a non-empty string such as 'rtof' or 'rtof+aoa2', got {name!r}")
    parts = tuple(p.strip().lower() for p in name.split("+"))
    if any(not p for p in parts) or len(set(parts)) != len(parts):
        raise TrackingError(f"method {name!r}: members must be non-empty and distinct, e.g. 'rtof+aoa2'")
    return parts


def get_method(name: str, registry: Mapping[str, MethodSpec] = METHODS) -> MethodSpec:
    """The :class:`MethodSpec` of one method name; unknown names list the valid ones."""
    key = name.strip().lower() if isinstance(name, str) else name
    try:
        return registry[key]
    except (KeyError, TypeError):
        raise TrackingError(f"method must be one of {', '.join(sorted(registry))} (or a fusion such as 'rtof+aoa2'), "
                            f"got {name!r}") from None


def method_specs(name: str, registry: Mapping[str, MethodSpec] = METHODS) -> tuple[MethodSpec, ...]:
    """The specs of a method or fusion (an alias of :mod:`tracking.methods.selection`: its members); a fusion's
    members share one platform."""
    specs = tuple(get_method(part, registry) for part in fusion_members(expand_alias(name)))
    platforms = {s.platform for s in specs}
    if len(platforms) > 1:
        raise TrackingError(f"method {name!r} mixes platforms ({', '.join(sorted(platforms))}): a fusion's members "
                            "must track the same state")
    return specs


def scenario_platform(scenario: str) -> str:
    """``"robot"`` for the indoor robot scenarios of :mod:`scenarios.registry`, ``"vehicle"`` otherwise."""
    return "robot" if scenario in ROBOT_SCENARIOS else "vehicle"


def check_scenario(method: str, scenario: str, registry: Mapping[str, MethodSpec] = METHODS) -> tuple[bool, str]:
    """(valid, reason) for a method or fusion in a named scenario; a fusion is invalid if any member is.

    A method of another platform than the scenario's (a vehicle method in a robot scenario) is invalid, and so is
    a method in a scenario its :attr:`~MethodSpec.invalid_scenarios` names (000 Section IV), except inside the
    aliases ``all`` / ``best``, which use each member only at its valid steps.
    """
    platform = scenario_platform(scenario)
    reasons = []
    for spec in method_specs(method, registry):
        if spec.platform != platform:
            reasons.append(f"{spec.name}: a {spec.platform} method, and {scenario!r} is a {platform} scenario")
            continue
        if is_alias(method):
            continue        # its members' observations are used only where valid (tracking.methods.selection)
        ok, why = spec.validity_in(scenario)
        if not ok:
            reasons.append(f"{spec.name}: {why}")
    return (not reasons), "; ".join(reasons)
