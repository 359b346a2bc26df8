"""The filter registry: a name → factory map that every study, the CLI and the Monte Carlo runner read.

``register_filter(name, factory)`` adds a filter (``factory(obs, process, config, x0, P0)`` returns an object with
filterpy's names, :mod:`tracking.filters.protocol`); ``get_filter(name)`` returns the factory; ``filter_names()``
lists them. The built-ins are filterpy's EKF and UKF (:mod:`tracking.filters.filterpy_adapter`) and the iterated
EKF on filterpy's EKF (:mod:`tracking.filters.iterated`) and the resample-move particle filter ``pf``
(:mod:`tracking.filters.particle`). A package can add
filters without editing this one through the entry point group ``vlp_track.filters`` (each entry point loads a
callable ``register(register_filter)`` or a ``(name, factory)`` pair), read on the first lookup.

The batched path
----------------
The *filter* (``"ekf"``, ``"ukf"``) and the *path* that computes it are separate choices. A filter has a batched
form (:mod:`tracking.filters.batched`: all runs of a Monte Carlo chunk advanced together, equal to the per-run
filter to rounding) when :data:`BATCHED_FILTERS` pairs its per-run factory with a batched class:
:func:`get_batched_filter` returns that class only while the name still maps to that same per-run factory, so a
filter registered (or re-registered with ``replace=True``) by a user always runs per run.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib.metadata import entry_points

from tracking.errors import TrackingError
from tracking.filters.batched import BatchedEKF, BatchedUKF
from tracking.filters.filterpy_adapter import FilterpyEKF, FilterpyUKF
from tracking.filters.iterated import IteratedEKF
from tracking.filters.particle import ParticleFilter

ENTRY_POINT_GROUP = "vlp_track.filters"

FilterFactory = Callable[..., object]
"""``factory(obs, process, config, x0, P0)`` → an object with filterpy's names (:class:`~.protocol.Filter`)."""


class FilterRegistry:
    """Name → filter factory, with the entry points of :data:`ENTRY_POINT_GROUP` loaded once, on first use."""

    def __init__(self, builtins: dict[str, FilterFactory]) -> None:
        self._factories = dict(builtins)
        self._entry_points_loaded = False

    def _load_entry_points(self) -> None:
        if self._entry_points_loaded:
            return
        self._entry_points_loaded = True
        for ep in entry_points(group=ENTRY_POINT_GROUP):
            obj = ep.load()
            if isinstance(obj, tuple) and len(obj) == 2:
                self.register(*obj)
            else:
                obj(self.register)

    def register(self, name: str, factory: FilterFactory, *, replace: bool = False) -> None:
        if not isinstance(name, str) or not name.strip() or name != name.strip().lower() or "+" in name:
            raise TrackingError(f"filter name must be a non-empty lower-case string without '+', got {name!r}")
        if not callable(factory):
            raise TrackingError(f"factory of filter {name!r} must be callable, got {type(factory).__name__}")
        if name in self._factories and not replace and self._factories[name] is not factory:
            raise TrackingError(f"a filter named {name!r} is already registered (pass replace=True to replace it)")
        self._factories[name] = factory

    def unregister(self, name: str) -> None:
        self._factories.pop(name, None)

    def get(self, name: str) -> FilterFactory:
        self._load_entry_points()
        key = name.strip().lower() if isinstance(name, str) else name
        try:
            return self._factories[key]
        except (KeyError, TypeError):
            raise TrackingError(f"filter must be one of {', '.join(self.names())}, got {name!r}") from None

    def names(self) -> tuple[str, ...]:
        self._load_entry_points()
        return tuple(self._factories)


FILTERS = FilterRegistry({"ekf": FilterpyEKF, "ukf": FilterpyUKF, "iekf": IteratedEKF, "pf": ParticleFilter})
"""The process's filter registry (built-ins first, then registrations in order)."""


def register_filter(name: str, factory: FilterFactory, *, replace: bool = False) -> None:
    """Add filter ``name``; ``factory(obs, process, config, x0, P0)`` returns a :class:`~tracking.filters.protocol.
    Filter`. Re-registering a name with another factory needs ``replace=True``."""
    FILTERS.register(name, factory, replace=replace)


def unregister_filter(name: str) -> None:
    """Remove filter ``name`` (no error if absent): for tests that register a filter of their own."""
    FILTERS.unregister(name)


def get_filter(name: str) -> FilterFactory:
    """The factory of a registered filter; unknown names list the valid ones."""
    return FILTERS.get(name)


def filter_names() -> tuple[str, ...]:
    """Names of the registered filters, built-ins first."""
    return FILTERS.names()


BATCHED_FILTERS: dict = {FilterpyEKF: BatchedEKF, FilterpyUKF: BatchedUKF}
"""Per-run factory → its batched class ``cls(obs, process, config, x0 (B, nx), P0 (B, nx, nx))``."""

FILTER_PATHS = ("batched", "filterpy")
"""Ways to compute a Monte Carlo study's runs: all runs of a chunk at once (``batched``, built-in filters only) or
one at a time through the registered per-run filter (``filterpy``)."""


def has_batched_filter(name: str) -> bool:
    """True if filter ``name`` has a batched form (a built-in that has not been replaced)."""
    return get_filter(name) in BATCHED_FILTERS


def get_batched_filter(name: str):
    """The batched class of filter ``name``; a filter without one (registered by a user) raises TrackingError."""
    factory = get_filter(name)
    try:
        return BATCHED_FILTERS[factory]
    except (KeyError, TypeError):
        batched = [n for n in filter_names() if has_batched_filter(n)]
        raise TrackingError(f"filter {name!r} has no batched path (filters with one: {', '.join(batched)}); use the "
                            f"filterpy path") from None
