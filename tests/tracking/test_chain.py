"""The platoon chain: scenario, pose composition (Jacobians by finite differences), the N = 2 chain equal to the
pair study bit for bit, the composed bound growing along the chain, and the ``run`` / ``mc`` CLI output."""

from __future__ import annotations

import json

import numpy as np
import pytest

import scenarios
from scenarios.errors import ScenarioError
from tracking import cli
from tracking.models.pose_composition import compose_chain, composed_covariance
from tracking.studies.chain import LINK_SEED_CHILD, link_config, link_seed, run_chain
from tracking.studies.config import StudyConfig
from tracking.studies.tracked_run import run_study


@pytest.fixture(autouse=True)
def _no_analytics(monkeypatch):
    monkeypatch.setenv("RERUN_ANALYTICS", "off")


def test_composition_jacobians_match_finite_differences(rng):
    n, K = 3, 4
    poses = np.concatenate([rng.normal(0.0, 1.0, (n, K, 1)), rng.uniform(4.0, 20.0, (n, K, 1)),
                            rng.normal(0.0, 0.3, (n, K, 1))], axis=-1)
    o = np.array([-0.1, 5.0])
    Q, J = compose_chain(poses, o)
    h = 1e-6
    for i in range(K):
        for a in range(3):
            d = np.zeros_like(poses)
            d[:, i, a] = h
            fd = (compose_chain(poses + d, o)[0] - compose_chain(poses - d, o)[0]) / (2 * h)
            np.testing.assert_allclose(J[:, :, i, :, a], fd, rtol=1e-7, atol=1e-7)
    # links ahead of a follower do not move its composed point... links behind it do not enter at all
    assert np.all(J[:, 0, 1:] == 0.0)
    # the composed covariance is the sum over independent links
    P = np.stack([np.diag(rng.uniform(0.1, 1.0, 3)) for _ in range(K)])[None].repeat(n, axis=0)
    S = composed_covariance(J, P)
    k = K - 1
    expect = sum(J[0, k, i] @ P[0, i] @ J[0, k, i].T for i in range(K))
    np.testing.assert_allclose(S[0, k], expect, rtol=1e-12)


def test_composed_truth_is_the_road_geometry():
    sc = scenarios.get("platoon-chain", n_vehicles=5, duration=1.0, lateral_offset=0.4, gap_step=2.0)
    poses = np.stack([np.concatenate([link.tx[:, 0], link.relative_heading[:, None]], axis=1) for link in sc.links],
                     axis=1)
    Q, _ = compose_chain(poses, sc.rx1_from_tx1)
    np.testing.assert_allclose(Q, np.transpose(sc.leader_tx1, (1, 0, 2)), atol=1e-9)
    assert sc.rx1_from_tx1 == pytest.approx([0.0, 5.0])
    assert sc.links[3].gap[0] == pytest.approx(5.0 + 3 * 2.0)


def test_chain_scenario_validates_its_parameters():
    for bad in (1, 11, 2.5, True):
        with pytest.raises(ScenarioError, match="n_vehicles"):
            scenarios.get("platoon-chain", n_vehicles=bad)
    with pytest.raises(ScenarioError, match="link"):
        scenarios.get("platoon-chain", n_vehicles=3, link=3)
    with pytest.raises(ScenarioError, match="gap_step"):
        scenarios.get("platoon-chain", n_vehicles=4, gap_step=-10.0, duration=0.5)


def test_two_vehicle_chain_is_the_pair_study_bit_for_bit():
    kw = dict(method="rtof", duration=0.5, trials=20)
    chain = run_chain(StudyConfig(scenario="platoon-chain", scenario_overrides={"n_vehicles": 2}, **kw), seed=3)
    pair = run_study(StudyConfig(scenario="platoon", **kw), seed=3)
    (link,) = chain.links
    for name in ("x_true", "x_est", "P_est", "nees", "nis", "z", "R", "pcrlb", "sqrt_crlb_x"):
        np.testing.assert_array_equal(getattr(link, name), getattr(pair, name), err_msg=name)
    # one link: the composed point is the link's own TX1, its covariance and bound the link's (x, y) blocks
    np.testing.assert_array_equal(chain.estimate[:, 0], pair.x_est[:, :2])
    np.testing.assert_array_equal(chain.covariance[:, 0], pair.P_est[:, :2, :2])
    np.testing.assert_array_equal(chain.bound[:, 0], pair.pcrlb[:, :2, :2])


def test_link_seeds_are_the_run_seed_then_disjoint_children():
    ss = np.random.SeedSequence(7)
    assert link_seed(ss, 1) is ss
    s2, s3 = link_seed(ss, 2), link_seed(ss, 3)
    assert s2.spawn_key == (LINK_SEED_CHILD + 2,) and s3.spawn_key == (LINK_SEED_CHILD + 3,)
    cfg = link_config(StudyConfig(scenario="platoon-chain", scenario_overrides={"n_vehicles": 3}), 2)
    assert dict(cfg.scenario_overrides) == {"n_vehicles": 3, "link": 2}


def test_composed_bound_grows_along_the_chain():
    res = run_chain(StudyConfig(scenario="platoon-chain", method="rtof", duration=1.0, trials=20,
                                scenario_overrides={"n_vehicles": 4}), seed=0)
    f = res.followers()
    bounds = [x["sqrt_pcrlb_composed"] for x in f]
    assert bounds[0] < bounds[1] < bounds[2]
    # every link alone is as good as the first (identical geometry), the chain adds them up
    assert f[0]["sqrt_pcrlb"] == pytest.approx(f[2]["sqrt_pcrlb"], rel=1e-6)
    assert res.nees.shape == (res.t.size, 3) and np.all(np.isfinite(res.nees))
    # without heading errors, equal independent parallel links add up: tr B_k = k tr B_1 (√k)
    tr = np.trace(res.bound_translation, axis1=-2, axis2=-1)
    np.testing.assert_allclose(tr, tr[:, :1] * np.arange(1, 4), rtol=1e-9)
    assert np.all(np.trace(res.bound, axis1=-2, axis2=-1)[:, 1:] > tr[:, 1:])


def test_run_cli_prints_every_follower_and_writes_chain(tmp_path, capsys):
    out_json = tmp_path / "chain.json"
    assert cli.main(["run", "--scenario", "platoon-chain", "--method", "rtof", "--duration", "0.5", "--trials", "20",
                     "--no-rrd", "--json", str(out_json)]) == 0
    out = capsys.readouterr().out
    doc = json.loads(out_json.read_text())
    assert doc["n_vehicles"] == 4 and [f["follower"] for f in doc["chain"]] == [1, 2, 3]
    for f in doc["chain"]:
        assert {"rmse", "rmse_composed", "sqrt_pcrlb_composed"} <= set(f)
    rows = [line for line in out.splitlines() if line[:2] in ("1 ", "2 ", "3 ")]
    assert len(rows) == 3
    assert float(rows[2].split()[3]) == pytest.approx(100 * doc["chain"][2]["rmse_composed"], abs=6e-3)


def test_mc_cli_writes_each_followers_anees(tmp_path, capsys):
    out_json = tmp_path / "mc.json"
    assert cli.main(["mc", "--scenario", "platoon-chain", "--method", "rtof", "--filter", "ekf", "--truth", "matched",
                     "--runs", "2", "--duration", "0.3", "--trials", "20", "--no-progress",
                     "--json", str(out_json)]) == 0
    doc = json.loads(out_json.read_text())
    assert [f["follower"] for f in doc["chain"]] == [1, 2, 3]
    assert doc["consistent"] == all(f["anees_inside"] and not f["diverged"] for f in doc["chain"])
    for f in doc["chain"]:
        lo, hi = f["anees_interval"]
        assert 0 < lo < 2 < hi and f["anees"] > 0
    text = capsys.readouterr().out
    assert "ANEES" in text and "verdict:" in text
    assert cli.main(["mc", "--scenario", "platoon-chain", "--runs", "2", "--out", str(tmp_path / "d"),
                     "--method", "rtof", "--filter", "ekf"]) == 2


def test_scenario_cli_summarises_and_exports_the_chain(tmp_path, capsys):
    out_json = tmp_path / "chain.json"
    assert cli.main(["scenario", "platoon-chain", "--json", str(out_json)]) == 0
    text = capsys.readouterr().out
    assert "4 vehicles" in text and "link 3:" in text
    doc = json.loads(out_json.read_text())
    assert doc["n_vehicles"] == 4 and len(doc["links"]) == 3
    assert np.asarray(doc["poses"]).shape == (4, doc["links"][0]["t"].__len__(), 3)
    assert np.asarray(doc["leader_tx1"])[2, -1, 1] == pytest.approx(3 * 18.0 + 2 * 5.0)


def test_run_cli_sets_the_number_of_vehicles(tmp_path):
    out_json = tmp_path / "chain.json"
    assert cli.main(["run", "--scenario", "platoon-chain", "--set", "n_vehicles=3", "--duration", "0.3", "--trials",
                     "20", "--no-rrd", "--json", str(out_json)]) == 0
    assert [f["follower"] for f in json.loads(out_json.read_text())["chain"]] == [1, 2]
    assert cli.main(["run", "--scenario", "platoon-chain", "--set", "n_vehicles=2.5", "--no-rrd"]) == 2
