"""What the subcommands share: one choice check, the noise check of a platform, the method check against the
registry, and the help texts of
``--scenario``, ``--method``, ``--filter`` listed from the registries (so a registered filter or method is named)."""

from scenarios.registry import CHAIN_SCENARIOS, ROBOT_SCENARIOS, VEHICLE_SCENARIOS
from tracking.errors import TrackingError
from tracking.filters.registry import filter_names
from tracking.methods.registry import check_scenario, fusion_members, method_names, method_specs
from tracking.methods.selection import ALL_VEHICLE_METHODS, is_alias
from tracking.studies.config import noise_choices


def scenario_help(robot: bool = True) -> str:
    """``--scenario``'s help: the registered scenarios by platform."""
    text = f"one of {', '.join(VEHICLE_SCENARIOS + CHAIN_SCENARIOS)} (vehicles)"
    return text + (f" or {', '.join(ROBOT_SCENARIOS)} (robot)" if robot else "")


def method_help(robot: bool = True, fusion: bool = True) -> str:
    """``--method``'s help: the registered methods by platform."""
    text = f"one of {', '.join(method_names('vehicle'))}"
    if fusion:
        text += (", or a fusion of them joined by '+' (e.g. rtof+aoa2), all (every valid observation of "
                 f"{'+'.join(ALL_VEHICLE_METHODS)} fused) or best (per step the valid method with the smallest "
                 "snapshot bound)")
    return text + (f"; the robot: {', '.join(method_names('robot'))}" if robot else "")


def filter_help() -> str:
    """``--filter``'s help: every registered filter (built-ins and users'), the ones with a batched form marked."""
    names = filter_names()
    return (f"a registered filter: {', '.join(names)} (ekf, ukf: filterpy's; iekf: the iterated EKF; pf: the "
            "particle filter, --particles; imm: the interacting multiple model; others registered with "
            "tracking.register_filter or the entry point group vlp_track.filters)")


def choice(option: str, value, valid) -> str:
    """``value`` normalised (stripped, lower case) if it is one of ``valid``; else a TrackingError listing them."""
    v = str(value).strip().lower()
    if v not in valid:
        raise TrackingError(f"{option} must be one of {', '.join(valid)}; got {value!r}")
    return v


def noise_choice(value, platform: str, scenario: str) -> str:
    """``--noise`` normalised: the platform's first noise condition when None (vehicles ``low``, robot
    ``signal-dependent``), else one of the platform's conditions; a TrackingError naming them and ``scenario``."""
    valid = noise_choices(platform)
    noise = valid[0] if value is None else str(value).strip().lower()
    if noise not in valid:
        raise TrackingError(f"--noise must be one of {', '.join(valid)} for the {platform} scenario {scenario}; "
                            f"got {value!r}")
    return noise


def check_method(method: str, scenario: str, robot: bool, allow_invalid: bool) -> str:
    """The normalised ``--method`` (members joined by '+') if it may run in ``scenario``; else a TrackingError.

    The valid names are the registered methods (:mod:`tracking.methods.registry`, entry points included). A method
    of the other platform (a vehicle method in a robot scenario, ``rss`` on the road) is refused, naming the
    scenario's methods; a method outside its assumptions (000 Section IV) is refused with the reason unless
    ``allow_invalid``.
    """
    if is_alias(method):
        alias = method.strip().lower()
        if robot:
            raise TrackingError(f"--method {alias} combines the vehicle methods of 000; --scenario {scenario} is a "
                                "robot scenario: use rss")
        return alias
    members = fusion_members(method)
    valid = method_names()
    for m in members:
        if m not in valid:
            raise TrackingError(f"--method {method!r}: unknown method {m!r}; valid: {', '.join(valid)} or a fusion "
                                f"of vehicle methods joined by '+' (e.g. rtof+aoa2)")
    method = "+".join(members)
    platform = "robot" if robot else "vehicle"
    mine = method_names(platform)
    for spec in method_specs(method):
        if spec.platform != platform:
            raise TrackingError(f"--method {method!r} is not possible in --scenario {scenario}: {spec.name} is a "
                                f"{spec.platform} method and {scenario} a {platform} scenario; use "
                                f"{', '.join(mine)}" + (" or a fusion of them" if platform == "vehicle" else ""))
    ok, why = check_scenario(method, scenario)
    if not ok and not allow_invalid:
        raise TrackingError(f"--method {method} is not valid in --scenario {scenario}: {why}; pass "
                            "--allow-invalid to study the resulting bias")
    return method
