"""The filter registry: a name → factory map that every study, the CLI and the Monte Carlo runner read.

``register_filter(name, factory)`` adds a filter (``factory(obs, process, config, x0, P0)`` returns an object with
filterpy's names, :mod:`tracking.filters.protocol`); ``get_filter(name)`` returns the factory; ``filter_names()``
lists them. The built-ins are filterpy's EKF and UKF (:mod:`tracking.filters.filterpy_adapter`), the iterated
EKF on filterpy's EKF (:mod:`tracking.filters.iterated`), the particle filter ``pf``
(:mod:`tracking.filters.particle`), the interacting multiple model ``imm`` (:mod:`tracking.filters.imm`) and the
Gaussian-sum filter ``gsf`` (:mod:`tracking.filters.gaussian_sum`), whose modes and components are registered
filters looked up here. A package can add
filters without editing this one through the entry point group ``vlp_track.filters`` (each entry point loads a
callable ``register(register_filter)`` or a ``(name, factory)`` pair), read on the first lookup.

Stacks
------
The one filter loop (:func:`tracking.filters.loop.run_filters`) advances B runs at once through a filter on
stacks, :func:`stack_factory`: the built-ins are written on stacks (:mod:`tracking.filters.kalman`, paired with
their per-run factory in :data:`STACK_FILTERS`, used only while the name still maps to that factory); any other
registered factory is built once per run and wrapped (:class:`tracking.filters.per_run.PerRunStack`), unless it
names its own class on stacks in a ``stack_class`` attribute (a filter registered by a study, such as
:class:`tracking.filters.particle_cloud.CloudParticleFilter`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from functools import partial

from tracking.errors import TrackingError
from tracking.filters.filterpy_adapter import FilterpyEKF, FilterpyUKF
from tracking.filters.gaussian_sum import gsf_factory
from tracking.filters.imm import imm_factory
from tracking.filters.iterated import IteratedEKF
from tracking.filters.kalman import StackEKF, StackIEKF, StackUKF
from tracking.filters.particle import ParticleFilter, StackParticleFilter
from tracking.filters.per_run import PerRunStack
from tracking.registry import Registry

ENTRY_POINT_GROUP = "vlp_track.filters"

FilterFactory = Callable[..., object]
"""``factory(obs, process, config, x0, P0)`` → an object with filterpy's names (:class:`~.protocol.Filter`)."""


def check_filter(name: str, factory: FilterFactory) -> None:
    """Refuse a filter name that is not lower case, empty or a fusion-like ``a+b``, and a factory that is not
    callable."""
    if not isinstance(name, str) or not name.strip() or name != name.strip().lower() or "+" in name:
        raise TrackingError(f"filter name must be a non-empty lower-case string without '+', got {name!r}")
    if not callable(factory):
        raise TrackingError(f"factory of filter {name!r} must be callable, got {type(factory).__name__}")


def adopt_filter(registry: Registry, name: str, obj) -> None:
    """Register what an entry point of :data:`ENTRY_POINT_GROUP` loaded: a ``(name, factory)`` pair or a callable
    ``register(register_filter)``."""
    if isinstance(obj, tuple) and len(obj) == 2:
        registry.register(*obj)
    elif callable(obj):
        obj(registry.register)
    else:
        raise TrackingError(f"entry point {name!r} of {ENTRY_POINT_GROUP} must give a (name, factory) pair or a "
                            f"callable, got {type(obj).__name__}")


def filter_registry(builtins: Mapping[str, FilterFactory]) -> Registry:
    """A filter registry holding ``builtins`` and, from the first lookup, the filters of the entry points."""
    return Registry("filter", ENTRY_POINT_GROUP, builtins, check_filter, adopt_filter)


FILTERS = filter_registry({"ekf": FilterpyEKF, "ukf": FilterpyUKF, "iekf": IteratedEKF, "pf": ParticleFilter})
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
    return FILTERS.lookup(name)


def filter_names() -> tuple[str, ...]:
    """Names of the registered filters, built-ins first."""
    return FILTERS.names()


FILTERS.register("imm", imm_factory(get_filter))
FILTERS.register("gsf", gsf_factory(get_filter))


STACK_FILTERS: dict = {FilterpyEKF: StackEKF, FilterpyUKF: StackUKF, IteratedEKF: StackIEKF,
                       ParticleFilter: StackParticleFilter}
"""Per-run factory → the same filter on stacks, ``cls(obs, process, config, x0 (B, nx), P0 (B, nx, nx))``."""


def draws_at_random(name: str) -> bool:
    """Whether filter ``name`` draws from a generator of its own (its class on stacks sets ``takes_seeds``: the
    particle filters), which the one loop seeds per run (:func:`tracking.filters.loop.run_filters`)."""
    return bool(getattr(stack_factory(name), "takes_seeds", False))


def stack_factory(name: str):
    """``factory(obs, process, config, x0 (B, nx), P0 (B, nx, nx))`` of filter ``name`` on stacks (module
    docstring): a built-in's stacked class, or the registered per-run factory wrapped once per run."""
    factory = get_filter(name)
    stacked = getattr(factory, "stack_class", None)
    if stacked is not None:
        return stacked
    try:
        return STACK_FILTERS[factory]
    except (KeyError, TypeError):
        return partial(PerRunStack, factory)
