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


def method_entropy(base: int, method: str, extra=()) -> list[int]:
    """Entropy of one method's variance draw: the same for the method alone and inside a fusion."""
    return [int(base), zlib.crc32(method.encode())] + [int(e) for e in extra]
