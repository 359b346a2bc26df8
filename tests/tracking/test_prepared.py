"""One prepared-run type and one finish for every platform (tracking.studies.prepared, tracking.studies.finish)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tracking.methods.registry import METHODS
from tracking.studies.config import StudyConfig
from tracking.studies.finish import finish_run, result_fields
from tracking.studies.platforms import PLATFORMS
from tracking.studies.prepared import FilteredRun, PreparedRun, RunBounds
from tracking.studies.results import RobotRunResult, RunResult
from tracking.studies.robot_run import RobotPart
from tracking.studies.variances import VarianceCache
from tracking.studies.vehicle_run import VehiclePart

CONFIGS = {
    "vehicle": StudyConfig(scenario="platoon", method="rtof", truth="matched", duration=0.2, trials=20),
    "robot": StudyConfig(scenario="robot", method="rss", truth="matched", duration=0.05),
}
PARTS = {"vehicle": VehiclePart, "robot": RobotPart}
RESULTS = {"vehicle": RunResult, "robot": RobotRunResult}


def stages(name, runs=1):
    """Prepared runs of the platform's study, their filter outputs and their bounds (as a chunk)."""
    platform, config = PLATFORMS[name], CONFIGS[name]
    cache = VarianceCache()
    setup = platform.setup(config, cache, METHODS)
    preps = [platform.prepare(config, s, cache, METHODS, setup) for s in np.random.SeedSequence(4).spawn(runs)]
    return preps, platform.filter(preps, False), platform.bounds(preps, False)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_every_platform_prepares_the_one_type(name):
    preps, filtered, bounds = stages(name, runs=2)
    assert all(type(p) is PreparedRun and type(p.part) is PARTS[name] for p in preps)
    assert all(type(f) is FilteredRun for f in filtered) and all(type(b) is RunBounds for b in bounds)
    # the part holds only what differs: nothing the common prepared run has
    common = {f.name for f in dataclasses.fields(PreparedRun)}
    assert not common & {f.name for f in dataclasses.fields(PARTS[name])}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_the_finish_sets_every_result_field(name):
    # a field added to RunResult reaches both platforms' results only if the one finish sets it: none of them
    # may be left at its default
    preps, filtered, bounds = stages(name)
    fields = result_fields(preps[0], filtered[0], bounds[0])
    expected = {f.name for f in dataclasses.fields(RESULTS[name])}
    assert set(fields) == expected
    result = finish_run(preps[0], filtered[0], bounds[0])
    assert type(result) is RESULTS[name]
    assert result.x0 is not None and result.valid_obs is not None and result.used is not None
    assert result.reinitialised is not None and result.dropped is not None and result.whitened is not None


def test_the_platforms_share_the_common_fields():
    vehicle = set(result_fields(*(s[0] for s in stages("vehicle"))))
    robot = set(result_fields(*(s[0] for s in stages("robot"))))
    base = {f.name for f in dataclasses.fields(RunResult)}
    assert vehicle == base and base < robot
    assert robot - base == {f.name for f in dataclasses.fields(RobotRunResult)} - base


def test_a_part_may_not_set_a_common_field():
    preps, filtered, bounds = stages("vehicle")

    class Overreaching(VehiclePart):
        def result_extras(self, prep, filtered, bounds):
            return {"selection": None, "nees": np.zeros(prep.t.shape[0])}

    prep = dataclasses.replace(preps[0], part=Overreaching(preps[0].part.setup))
    with pytest.raises(TypeError, match="nees"):
        finish_run(prep, filtered[0], bounds[0])
