"""What every run shares, whatever its platform: scenarios memoised by name, seeds and their children, the
scenario window of a run, the entropy of a method's variance draw."""

from __future__ import annotations

import functools
import zlib

import numpy as np

import scenarios
from tracking.errors import TrackingError


@functools.lru_cache(maxsize=16)
def scenario_by_name(name: str, overrides: tuple):
    """``scenarios.get`` memoised per process (a deterministic function of its arguments; results are read-only)."""
    return scenarios.get(name, **dict(overrides))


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
"""Child of a run's SeedSequence that seeds its filter's own generator (children 0-2 draw the truth, the initial
error and the measurements; 4 the injected faults)."""


def filter_seed(ss: np.random.SeedSequence) -> np.random.SeedSequence:
    """The seed of a run's filter (the particle filter's generator): child :data:`FILTER_CHILD` of ``ss``, without
    mutating it, so that the filter's draws do not depend on how runs are scheduled."""
    return np.random.SeedSequence(ss.entropy, spawn_key=tuple(ss.spawn_key) + (FILTER_CHILD,), pool_size=ss.pool_size)


def method_entropy(base: int, method: str, extra=()) -> list[int]:
    """Entropy of one method's variance draw: the same for the method alone and inside a fusion."""
    return [int(base), zlib.crc32(method.encode())] + [int(e) for e in extra]


def scenario_window(scenario, start: float, duration: float | None) -> slice:
    t = scenario.t
    k0 = int(np.searchsorted(t, start - 1e-9))
    if k0 >= t.shape[0]:
        raise TrackingError(f"start must lie in [0, {float(t[-1])}] s for scenario {scenario.name!r}, got {start!r}")
    k1 = t.shape[0] if duration is None else int(np.searchsorted(t, start + duration - 1e-9))
    k1 = max(k1, k0 + 1)
    return slice(k0, min(k1, t.shape[0]))
