"""``--method best`` (one member per step, the smallest snapshot bound of TX1) and ``--method all`` (every valid
member fused)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tracking import cli
from tracking.errors import TrackingError
from tracking.methods.registry import check_scenario, method_specs
from tracking.methods.selection import ALL_VEHICLE_METHODS, expand_alias
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study

KW = dict(scenario="join", duration=0.7, trials=20)


@pytest.fixture(autouse=True)
def _no_analytics(monkeypatch):
    monkeypatch.setenv("RERUN_ANALYTICS", "off")


@pytest.fixture(scope="module")
def best():
    return run_study(StudyConfig(method="best", **KW), seed=1)


def test_aliases_name_every_vehicle_method():
    assert expand_alias("best") == expand_alias("all") == "pdoa+rtof+aoa2+aoa1"
    assert tuple(s.name for s in method_specs("all")) == ALL_VEHICLE_METHODS
    # PDoA alone is refused in join; inside all / best it is only masked where invalid
    assert not check_scenario("pdoa", "join")[0] and check_scenario("all", "join")[0]
    assert not check_scenario("best", "robot")[0]


def test_the_choice_is_the_argmin_of_the_reported_bounds(best):
    sel = best.selection
    b = sel.bound
    have = np.isfinite(b).any(axis=1)
    assert have.sum() > 0.9 * best.n_steps
    np.testing.assert_array_equal(sel.choice[have], np.nanargmin(b[have], axis=1))
    assert np.all(sel.choice[~have] == -1)
    # the geometry changes during the join: more than one member is used, and the choice switches
    steps = best.summary()["method_steps"]
    assert sum(steps.values()) == best.n_steps and sum(v > 0 for k, v in steps.items() if k != "none") >= 2
    assert sel.switches().size >= 1
    # only the chosen member's observations entered the update at a step
    for j, sl in enumerate(_member_slices(best.observation_names)):
        assert not np.any(best.used[sel.choice != j, sl])
    # the reported snapshot bound is the chosen member's
    k = np.flatnonzero(have)
    np.testing.assert_array_equal(best.sqrt_crlb_x[k], sel.sqrt_crlb_xy[k, sel.choice[k], 0])


def _member_slices(names):
    sizes = {"pdoa": 2, "rtof": 4, "aoa2": 4, "aoa1": 6}
    out, start = [], 0
    for m in ALL_VEHICLE_METHODS:
        out.append(slice(start, start + sizes[m]))
        start += sizes[m]
    assert start == len(names)
    return out


def test_all_fuses_the_valid_members_only():
    r = run_study(StudyConfig(method="all", **KW), seed=1)
    pdoa = _member_slices(r.observation_names)[0]
    assert not np.any(r.used & ~r.valid_obs)           # only valid observations, member by member
    assert not np.any(r.used[:, pdoa.start])           # Δd_A: never parallel enough in join (biased eq. 6)
    assert r.n_updated > 0.9 * r.n_steps and not r.diverged
    assert r.selection is None and "method_steps" not in r.summary()


def test_run_cli_writes_method_steps(tmp_path):
    out = tmp_path / "best.json"
    assert cli.main(["run", "--scenario", "join", "--method", "best", "--duration", "0.5", "--trials", "20",
                     "--no-rrd", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert set(doc["method_steps"]) == {*ALL_VEHICLE_METHODS, "none"}
    assert len(doc["method_choice"]) == doc["n_steps"] == sum(doc["method_steps"].values())


def test_the_cli_refuses_an_alias_for_the_robot(capsys):
    assert cli.main(["run", "--scenario", "robot", "--method", "best", "--no-rrd"]) == 2
    assert "rss" in capsys.readouterr().err
    with pytest.raises(TrackingError):
        StudyConfig(method="best", noise="constant")
