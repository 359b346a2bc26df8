"""The measured claims of docs/CHAIN.md, at their full size (slow: run with ``-m slow``)."""

from __future__ import annotations

import pytest

from tracking.studies.chain import chain_monte_carlo, run_chain
from tracking.studies.config import StudyConfig
from tracking.studies.method_comparison import common_window, compare_methods


@pytest.mark.slow
def test_five_vehicle_chain_bound_grows_and_the_last_follower_is_near_it():
    f = run_chain(StudyConfig(scenario="platoon-chain", method="rtof", scenario_overrides={"n_vehicles": 5}),
                  seed=0).followers()
    assert len(f) == 4
    bounds = [x["sqrt_pcrlb_composed"] for x in f]
    assert all(a < b for a, b in zip(bounds, bounds[1:]))
    assert 0.5 <= f[-1]["rmse_composed"] / bounds[-1] <= 2.0


@pytest.mark.slow
def test_composed_anees_of_every_follower_is_inside_its_interval():
    mc = chain_monte_carlo(StudyConfig(scenario="platoon-chain", method="rtof", filter="ekf", truth="matched",
                                       scenario_overrides={"n_vehicles": 4}), runs=20, seed=0)
    for f in mc.followers():
        assert f["anees_inside"], f


@pytest.mark.slow
def test_in_join_best_is_near_the_best_single_method_and_all_is_not_worse_than_best():
    rmse = {m: v[0] for m, v in common_window(compare_methods("join", runs=5)).items()}
    single = min(rmse[m] for m in ("rtof", "aoa2", "aoa1"))
    assert rmse["best"] <= 1.1 * single
    assert rmse["all"] <= rmse["best"]
