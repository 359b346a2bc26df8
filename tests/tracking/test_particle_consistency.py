"""The particle filter ``pf`` on a matched study where the Kalman filters are consistent: platoon / RToF, M = 30,
the default N (:data:`tracking.filters.protocol.DEFAULT_PARTICLES`), the command of docs/TRACKERS.md::

    vlp-track mc --scenario platoon --method rtof --filter pf --truth matched --runs 30

Some minutes of CPU (30 runs of 1201 steps): ``-m study``.
"""

from __future__ import annotations

import pytest

from tracking.studies.config import StudyConfig
from tracking.studies.montecarlo.runner import run_monte_carlo


@pytest.mark.study
@pytest.mark.parametrize("seed", [0, 1])
def test_rtof_platoon_pf_is_consistent(seed):
    """The family-wise check (ANEES at the last step, ANIS, RMSE/√PCRLB per axis) passes and the time-averaged
    ANEES lies in the 30-run interval."""
    config = StudyConfig(scenario="platoon", method="rtof", filter="pf", truth="matched")
    result = run_monte_carlo(config, 30, seed=seed, progress=False)
    report = result.consistency
    assert report is not None and report.passed, report
    iv = result.anees_interval
    assert iv.lower <= result.anees <= iv.upper, (result.anees, iv)
    assert result.diverged == 0
