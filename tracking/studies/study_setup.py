"""The work every run of a study shares, done once: :func:`prepare_study` (config) → :class:`StudyShared`.

A Monte Carlo study runs one configuration with many seeds. Whatever a run computes that does not depend on its
seed is the same for every run, so the study computes it once and passes the same immutable object to each run
(``run_study(config, seed, cache=..., shared=...)``; on Dask it is scattered to every worker once). For a vehicle
method (:mod:`tracking.studies.vehicle_setup`, the vehicle part of :mod:`tracking.studies.platforms`):

* every truth: the scenario window, the observation function and procedures, the nominal link geometry and state
  path, the process model, the matched model's known input and back-step offsets, the prior and the R factor;
* ``truth="scenario"``: also the sampled variances σ_w² (000 eq. 17's input and the filter's R), the validity masks
  and reasons, the true G, the fused snapshot CRLB along the truth (000 eq. 15-17) and, for a study without
  dropouts, the measurement information J_z and the PCRLB on the truth (Tichavský et al. 1998);
* ``truth="matched"``: the truth, the variances at it and the bounds depend on the run's draw; only the set-up
  above is shared (and, with ``matched_variances="nominal"``, the nominal variances).

The robot's runs (method ``rss``) share nothing yet: their :class:`StudyShared` carries no set-up and each run
computes its own.

A run with ``shared`` gives bit-for-bit the numbers of a run without it: a run without computes the same set-up
itself, with the same code (``tests/tracking/test_study_setup.py``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from tracking.errors import TrackingError
from tracking.methods.registry import METHODS
from tracking.methods.spec import MethodSpec
from tracking.studies.config import StudyConfig
from tracking.studies.platforms import platform_of
from tracking.studies.variances import VarianceCache
from tracking.studies.vehicle_setup import VehicleSetup


@dataclass(frozen=True)
class StudyShared:
    """The seed-independent work of a study (module docstring).

    Attributes
    ----------
    config : StudyConfig
        The configuration it was prepared for (its ``seed`` plays no part: every run passes its own).
    platform : str
        ``"vehicle"`` or ``"robot"``.
    setup : VehicleSetup or None
        The vehicle set-up; None for the robot (nothing shared).
    variance_computations : int
        Sampled-variance computations (cache misses) its preparation cost.
    """

    config: StudyConfig
    platform: str
    setup: VehicleSetup | None
    variance_computations: int = 0

    def check(self, config: StudyConfig) -> None:
        """Refuse to share this with a run of another configuration (any field but ``seed``)."""
        if not isinstance(config, StudyConfig):
            raise TrackingError(f"config must be a tracking.studies.config.StudyConfig, got {type(config).__name__}")
        config.check_prepared_for(self.config)


def prepare_study(config: StudyConfig, cache: VarianceCache | None = None,
                  registry: Mapping[str, MethodSpec] = METHODS) -> StudyShared:
    """The shared work of every run of ``config`` (module docstring).

    Parameters
    ----------
    config : StudyConfig
    cache : VarianceCache, optional
        Memo of the shared sampled variances (default: a new one for this call).
    registry : mapping
        Method registry.

    Returns
    -------
    StudyShared

    Raises
    ------
    TrackingError
        What the run would raise for this configuration (a method outside its assumptions, a bad window, ...).
    """
    if not isinstance(config, StudyConfig):
        raise TrackingError(f"config must be a tracking.studies.config.StudyConfig, got {type(config).__name__}")
    cache = VarianceCache() if cache is None else cache
    platform = platform_of(config, registry)
    misses = cache.misses
    setup = platform.setup(config, cache, registry)
    return StudyShared(config=config, platform=platform.name, setup=setup,
                       variance_computations=cache.misses - misses)
