"""tracking.cli.recorder.ForkedRecorder: the forked child's recording is the in-process one (same entities and
values, read back), its info comes back, its errors are raised in the parent, and an aborted recorder writes
nothing and leaves no child behind."""

from __future__ import annotations

import os

import numpy as np
import pytest

from tracking.cli.recorder import ForkedRecorder, idle_cpus
from tracking.errors import TrackingError
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.views.rerun import write_recording

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


@pytest.fixture(scope="module")
def result():
    return run_study(StudyConfig(scenario="platoon", method="rtof", duration=0.5), 0)


def _series(path, entity):
    from rerun.chunk import RrdReader
    chunks = RrdReader(str(path)).store().stream().filter(content=entity, is_static=False).to_chunks()
    return np.concatenate([np.concatenate(c.to_record_batch().column("Scalars:scalars").to_pylist())
                           for c in chunks])


def test_forked_recording_equals_in_process(tmp_path, result):
    forked = ForkedRecorder(tmp_path / "forked.rrd", 3.0, 0.95).finish(result)
    direct = write_recording(result, tmp_path / "direct.rrd", n_sigma=3.0, confidence=0.95)
    assert forked.path == tmp_path / "forked.rrd" and forked.n_bytes == forked.path.stat().st_size
    assert forked.import_time >= 0 and forked.wall_time > 0
    assert abs(forked.n_bytes - direct.n_bytes) <= 0.01 * direct.n_bytes      # recording ids, timestamps differ
    for entity in ("/series/x/error", "/series/nis/value", "/series/y/sqrt_pcrlb"):
        np.testing.assert_array_equal(_series(forked.path, entity), _series(direct.path, entity))
    assert not list(tmp_path.glob("*.tmp*"))


def test_child_error_is_raised_in_the_parent(tmp_path, result):
    rec = ForkedRecorder(tmp_path / "bad.rrd", -1.0, 0.95)               # n_sigma <= 0: refused by the child
    with pytest.raises(TrackingError, match="n_sigma"):
        rec.finish(result)
    assert not (tmp_path / "bad.rrd").exists()


def test_abort_writes_nothing_and_reaps_the_child(tmp_path):
    rec = ForkedRecorder(tmp_path / "never.rrd", 3.0, 0.95)
    rec.abort()
    with pytest.raises(ChildProcessError):
        os.waitpid(rec.pid, 0)
    assert not list(tmp_path.iterdir())


def test_idle_cpus_is_a_number():
    assert isinstance(idle_cpus(), float) and idle_cpus() <= len(os.sched_getaffinity(0))
