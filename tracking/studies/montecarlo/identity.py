"""What identifies a Monte Carlo study's numbers: the configuration (minus :data:`HASH_EXCLUDED`) and the seed, its
hash, and two properties of a configuration the runner needs (robot or vehicle, shared variances)."""

from __future__ import annotations

import dataclasses
import hashlib
import json

from tracking.io import to_jsonable
from tracking.methods.registry import scenario_platform

HASH_EXCLUDED = ("cache_dir", "seed")
"""StudyConfig fields that change no number of a run here (the runner always passes the run's seed)."""

FILTER_FIELDS = {"particles": ("pf",)}
"""StudyConfig fields read only by some filters: left out of the identity of a study with another filter (its
numbers do not depend on them, and a study stored before the field existed stays resumable)."""


def config_identity(config) -> dict:
    """The JSON form of ``config`` that identifies a study's numbers (every field but :data:`HASH_EXCLUDED`, and
    :data:`FILTER_FIELDS` unless the study's filter reads them)."""
    d = {f.name: getattr(config, f.name) for f in dataclasses.fields(config) if f.name not in HASH_EXCLUDED
         and getattr(config, "filter", None) in FILTER_FIELDS.get(f.name, (getattr(config, "filter", None),))}
    # through JSON text so that a stored and a fresh identity compare equal (tuples become lists, ...)
    return json.loads(json.dumps(to_jsonable(d), sort_keys=True, allow_nan=False))


def config_hash(config, seed: int) -> str:
    """Hex digest of the configuration identity and the study seed."""
    text = json.dumps({"config": config_identity(config), "seed": int(seed)}, sort_keys=True)
    return hashlib.blake2b(text.encode(), digest_size=16).hexdigest()


def identity_differences(stored: dict, current: dict) -> list[str]:
    """One phrase per field in which two identities differ (``"trials (stored 20, requested 30)"``), sorted."""
    out = []
    for key in sorted(set(stored) | set(current)):
        if key not in current:
            out.append(f"{key} (stored {stored[key]!r}; not a field of this version's StudyConfig)")
        elif key not in stored:
            out.append(f"{key} (not stored; requested {current[key]!r})")
        elif stored[key] != current[key]:
            out.append(f"{key} (stored {stored[key]!r}, requested {current[key]!r})")
    return out


def shares_variances(config) -> bool:
    """Whether all runs of the study use the same sampled variances (scenario truth or nominal matched
    variances, :mod:`tracking.studies.tracked_run`); the robot's variances are analytic (nothing to share)."""
    if scenario_platform(config.scenario) == "robot":
        return False
    return config.truth == "scenario" or config.matched_variances == "nominal"
