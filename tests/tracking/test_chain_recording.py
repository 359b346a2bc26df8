"""Recordings of the platoon chain (the platoon, the estimated chain, each composed ellipse) and of ``best``
(the member used per step, a log line at each switch)."""

from __future__ import annotations

import numpy as np
import pytest

from tracking.studies.chain import run_chain
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study
from tracking.views.rerun.chain_scene import write_chain_recording
from tracking.views.rerun.writer import write_recording

RrdReader = pytest.importorskip("rerun.chunk").RrdReader


@pytest.fixture(autouse=True)
def _no_analytics(monkeypatch):
    monkeypatch.setenv("RERUN_ANALYTICS", "off")


def entities(path) -> set[str]:
    return {ch.entity_path for ch in RrdReader(path).store().stream().to_chunks()}


def test_chain_recording_holds_the_platoon_and_every_composed_ellipse(tmp_path):
    res = run_chain(StudyConfig(scenario="platoon-chain", method="rtof", duration=0.3, trials=20,
                                scenario_overrides={"n_vehicles": 3}), seed=0)
    path, n_bytes, _ = write_chain_recording(res, tmp_path / "chain.rrd")
    assert n_bytes > 0 and path.stat().st_size == n_bytes
    have = entities(path)
    for e in ("/road/vehicle_0/outline", "/road/vehicle_2/outline", "/road/chain", "/road/link_2/tx1",
              "/road/composed/follower_1/ellipse_3sigma", "/road/composed/follower_2/ellipse_3sigma",
              "/road/composed/follower_2/pcrlb_ellipse_3sigma", "/series/chain/follower_2", "/series/chain/nees"):
        assert e in have, e
    assert sorted(p.name for p in tmp_path.iterdir()) == ["chain.rrd"]


def test_best_recording_marks_the_switches(tmp_path):
    r = run_study(StudyConfig(scenario="join", method="best", duration=0.7, trials=20), seed=0)
    assert r.selection.switches().size >= 1
    info = write_recording(r, tmp_path / "best.rrd")
    have = entities(info.path)
    assert {"/series/method", "/log/method"} <= have
    chunks = RrdReader(info.path).store().stream().filter(content="/log/method", is_static=False).to_chunks()
    n_lines = sum(ch.to_record_batch().num_rows for ch in chunks)
    assert n_lines == r.selection.switches().size
    assert np.all(r.selection.choice[r.selection.switches()] != r.selection.choice[r.selection.switches() - 1])
