"""CLI subcommands: each module has ``add_parser(subparsers)`` and ``run(args) -> int``."""

COMMANDS = ("scenario", "bounds", "run", "mc", "figures")


def choice(option: str, value, valid) -> str:
    """``value`` normalised (stripped, lower case) if it is one of ``valid``; else a TrackingError listing them."""
    from tracking.errors import TrackingError

    v = str(value).strip().lower()
    if v not in valid:
        raise TrackingError(f"{option} must be one of {', '.join(valid)}; got {value!r}")
    return v


VEHICLE_METHODS = ("pdoa", "rtof", "aoa2", "aoa1")
ROBOT_METHODS = ("rss",)


def check_method(method: str, scenario: str, robot: bool, allow_invalid: bool) -> str:
    """The normalised ``--method`` (members joined by '+') if it may run in ``scenario``; else a TrackingError.

    Unknown members are listed with the valid names; the robot takes only ``rss`` and vehicles never do; a vehicle
    method outside its assumptions (000 Section IV) is refused with the reason unless ``allow_invalid``.
    """
    from tracking.errors import TrackingError
    from tracking.methods.registry import check_scenario, method_names

    members = method_names(method)
    valid = VEHICLE_METHODS + ROBOT_METHODS
    for m in members:
        if m not in valid:
            raise TrackingError(f"--method {method!r}: unknown method {m!r}; valid: {', '.join(valid)} or a fusion "
                                f"of vehicle methods joined by '+' (e.g. rtof+aoa2)")
    method = "+".join(members)
    if robot and members != ROBOT_METHODS:
        raise TrackingError(f"--method {method!r} is not possible in --scenario {scenario}: the robot has no target "
                            "vehicle; use --method rss (SIMO RSS, 001/002)")
    if not robot and "rss" in members:
        raise TrackingError(f"--method {method!r} is not possible in --scenario {scenario}: rss is the robot's "
                            f"SIMO RSS method; use {', '.join(VEHICLE_METHODS)} or a fusion of them")
    if not robot:
        ok, why = check_scenario(method, scenario)
        if not ok and not allow_invalid:
            raise TrackingError(f"--method {method} is not valid in --scenario {scenario}: {why}; pass "
                                "--allow-invalid to study the resulting bias")
    return method
