"""Seeds of a run and of its parts: a run's SeedSequence, its children by index (so a run's numbers do not
depend on scheduling), the entropy of a method's variance draw."""

from __future__ import annotations

import zlib

import numpy as np

from tracking.errors import TrackingError


def seed_sequence(seed) -> np.random.SeedSequence:
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if isinstance(seed, (int, np.integer)) and seed >= 0:
        return np.random.SeedSequence(int(seed))
    raise TrackingError(f"seed must be an integer >= 0 or a numpy.random.SeedSequence, got {seed!r}")


def child_generator(ss: np.random.SeedSequence, i: int) -> np.random.Generator:
    """The i-th child of ``ss`` without mutating it (same as ``ss.spawn``'s i-th child from a fresh sequence)."""
    return np.random.default_rng(np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (i,),
                                                        pool_size=ss.pool_size))


FILTER_CHILD = 5
"""Child of a run's SeedSequence that seeds its filter's own generators (the particle filter's): disjoint from the
children drawing the truth (0), the initial error (1), the measurements (2), the injected faults (4,
:data:`tracking.studies.faults.FAULT_CHILD`) and a chain's links (1000 + i)."""


def filter_seed(ss: np.random.SeedSequence) -> np.random.SeedSequence:
    """The seed of a run's filter: child :data:`FILTER_CHILD` of ``ss`` without mutating it, so that the filter's
    draws depend on the run alone, not on how runs are scheduled or chunked."""
    return np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (FILTER_CHILD,), pool_size=ss.pool_size)


def method_entropy(base: int, method: str, extra=()) -> list[int]:
    """Entropy of one method's variance draw: the same for the method alone and inside a fusion."""
    return [int(base), zlib.crc32(method.encode())] + [int(e) for e in extra]
