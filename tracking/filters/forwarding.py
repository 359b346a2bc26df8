"""Attributes of a wrapper filter that are its wrapped filter's, under filterpy's names (``x``, ``P``, ``y``, ``S``,
``SI``): the per-run adapters of filterpy's filters (:mod:`tracking.filters.filterpy_adapter`) and the one-run
particle filter (:class:`tracking.filters.particle.ParticleFilter`) read and assign them on what they wrap, so the
loop and a user's code see one filter."""

from __future__ import annotations

from operator import attrgetter


def forwarded(inner: str, name: str, writable: bool = False) -> property:
    """``self.<inner>.<name>`` as the property ``name`` (assignable with ``writable``); the getter is
    :func:`operator.attrgetter`, as cheap as a plain attribute chain on the per-step path."""
    def assign(self, value) -> None:
        setattr(getattr(self, inner), name, value)

    return property(attrgetter(f"{inner}.{name}"), assign if writable else None,
                    doc=f"The wrapped filter's ``{name}`` (``{inner}.{name}``).")


def first_row(inner: str, name: str) -> property:
    """Row 0 of the stack ``self.<inner>.<name>`` as the assignable property ``name`` (a stack filter of one run
    under a per-run filter's names)."""
    def get(self):
        return getattr(getattr(self, inner), name)[0]

    def assign(self, value) -> None:
        getattr(getattr(self, inner), name)[0] = value

    return property(get, assign, doc=f"Run 0 of the wrapped stack's ``{name}``.")
