"""Method names that stand for every vehicle method of 000 at once: ``all`` (fused) and ``best`` (one per step).

``all`` is the fusion ``pdoa+rtof+aoa2+aoa1`` (:mod:`tracking.methods.registry`): each member's observations are
stacked with their own σ_w², and at each step only the valid observations of each member enter the update (the
procedures' per-step validity: PDoA where the vehicles are parallel, AoA1 where the relative heading is constant,
every method inside its FOV, SNR and far-field limits). ``best`` tracks with the same four members but uses, at each
step, only the observations of the one valid member whose snapshot bound of TX1 is smallest
(:mod:`tracking.studies.selection`). Neither is refused in a scenario where one member's assumptions fail (PDoA in
``join``): that member's observations are simply never valid there.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

ALL_VEHICLE_METHODS = ("pdoa", "rtof", "aoa2", "aoa1")
"""The members of ``all`` and ``best``, in 000's order."""

METHOD_ALIASES: Mapping[str, tuple[str, ...]] = MappingProxyType({"all": ALL_VEHICLE_METHODS,
                                                                 "best": ALL_VEHICLE_METHODS})
"""Alias → its members (module docstring)."""

SELECTION_METHODS = ("best",)
"""Aliases that use one member per step (the others fuse every valid member)."""

__all__ = ["ALL_VEHICLE_METHODS", "METHOD_ALIASES", "SELECTION_METHODS", "expand_alias", "is_alias", "is_selection"]


def _key(name) -> str | None:
    return name.strip().lower() if isinstance(name, str) else None


def is_alias(name) -> bool:
    """True for ``all`` and ``best``."""
    return _key(name) in METHOD_ALIASES


def is_selection(name) -> bool:
    """True for ``best`` (one member per step)."""
    return _key(name) in SELECTION_METHODS


def expand_alias(name):
    """The fusion name of an alias (``"pdoa+rtof+aoa2+aoa1"``); any other name unchanged."""
    key = _key(name)
    return "+".join(METHOD_ALIASES[key]) if key in METHOD_ALIASES else name
