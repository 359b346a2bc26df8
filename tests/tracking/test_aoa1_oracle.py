"""Where AoA1's over-confidence comes from: a Kalman filter linearised about the *truth* (an oracle, which no real
filter can be) on the same matched runs as the EKF.

The oracle runs the delayed-state model (:mod:`tracking.models.delayed_state`), the measurements, R and the track
initiation exactly as the EKF does; only its Jacobians and predicted measurements, ẑ = h(x_true) + H(x_true)(x⁻ −
x_true), are taken at the true augmented state. Its covariance is the PCRLB recursion on the truth, so if it is
consistent the models (truth, measurement, noise, clones) are right, and what the EKF lacks is a linearisation
point close enough to the truth along the weakly observed range-heading direction. Measured, M = 30 runs of
``matched_runs`` (time-averaged ANEES, interval [4.82, 7.30]):

=========================  =====  ======
runs                        EKF   oracle
=========================  =====  ======
``join``, seed 0            7.89   6.82
``join``, grid seed         6.81   5.96
``platoon``, seed 0        11.01   7.59
``platoon``, grid seed     14.34   6.12
=========================  =====  ======

(the grid seed is ``test_consistency_defaults.SEED``.) The oracle removes most of the excess in ``platoon``, all of
it in ``join``; ``platoon`` at seed 0 stays above the interval even so, which is the weak, second-order
information along the centred platoon's unobservable direction (``test_delayed_state.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

from tracking import StudyConfig, run_study
from tracking.filters.filterpy_adapter import residual_function
from tracking.filters.registry import register_filter, unregister_filter
from tracking.metrics.consistency import anees

RUNS = 30


class TruthLinearisedKF:
    """The Kalman filter of h linearised about the true augmented state (module docstring); ``truth`` (n, 6) is the
    run's true state, the augmented truth is [x_k, S x_{k−1}, …, S x_{k−d}] with the process's clone selection."""

    def __init__(self, obs, process, config, x0, P0, truth):
        self.obs = obs
        self.F, self.Q = np.asarray(process.F, float), np.asarray(process.Q, float)
        self.clone, self.lag = list(process.clone), int(process.lag)
        self.truth = truth
        self.x, self.P = np.array(x0, dtype=float), np.array(P0, dtype=float)
        self.angular = np.asarray(obs.angular, dtype=bool)
        self.k = 0

    def predict(self, u=None):
        self.x = self.F @ self.x + (0.0 if u is None else u)
        self.P = self.F @ self.P @ self.F.T + self.Q
        self.k += 1

    def true_state(self):
        X, k = self.truth, self.k
        return np.concatenate([X[k]] + [X[max(k - j, 0)][self.clone] for j in range(1, self.lag + 1)])

    def update(self, z, R=None, mask=None, offset=None):
        xt = self.true_state()
        h, H = self.obs.h_and_jacobian(xt, offset)
        angular = self.angular
        if mask is not None:
            h, H, angular = h[mask], H[mask], angular[mask]
        S = H @ self.P @ H.T + R
        SI = np.linalg.inv(S)
        K = self.P @ H.T @ SI
        y = residual_function(angular)(np.asarray(z, dtype=float), h + H @ (self.x - xt))
        IKH = np.eye(self.x.size) - K @ H
        self.x = self.x + K @ y
        self.P = IKH @ self.P @ IKH.T + K @ R @ K.T
        self.y, self.S, self.SI = y, S, SI


def ekf_and_oracle(scenario: str, seed: int) -> tuple[float, float]:
    """ANEES of the EKF and of the oracle on the same M matched runs of AoA1 in ``scenario``."""
    truth = {}

    def factory(obs, process, config, x0, P0):
        return TruthLinearisedKF(obs, process, config, x0, P0, truth["x"])

    register_filter("oracle", factory)
    try:
        ekf, oracle = [], []
        for s in np.random.SeedSequence(seed).spawn(RUNS):
            r = run_study(StudyConfig(scenario=scenario, method="aoa1", filter="ekf", truth="matched"), seed=s)
            truth["x"] = r.x_true
            o = run_study(StudyConfig(scenario=scenario, method="aoa1", filter="oracle", truth="matched"), seed=s)
            assert np.array_equal(o.x_true, r.x_true) and np.array_equal(o.z, r.z, equal_nan=True)
            ekf.append(r.nees)
            oracle.append(o.nees)
    finally:
        unregister_filter("oracle")
    return anees(np.stack(ekf), 6).time_average, anees(np.stack(oracle), 6).time_average


INTERVAL = (4.82, 7.30)


@pytest.mark.slow
def test_join_the_oracle_is_consistent_where_the_ekf_is_not():
    ekf, oracle = ekf_and_oracle("join", 0)
    assert ekf > INTERVAL[1], ekf
    assert INTERVAL[0] <= oracle <= INTERVAL[1], oracle


@pytest.mark.slow
def test_platoon_the_oracle_removes_most_of_the_excess():
    ekf, oracle = ekf_and_oracle("platoon", 0)
    assert ekf > INTERVAL[1] and oracle - 6.0 < 0.5 * (ekf - 6.0), (ekf, oracle)
