"""Which linearisation point makes AoA1's delayed-state Kalman filter over-confident (000 eqs. 10-13): the same
matched runs filtered with the Jacobian H of h taken at

* ``ekf``: the estimate (reproduces the registered EKF);
* ``oracle``: the truth (``tests/tracking/test_aoa1_oracle.py``);
* ``fej``: first estimates (Huang, Mourikis & Roumeliotis, "A first-estimates Jacobian EKF for improving SLAM
  consistency", 2008): the current block at its prediction, the clone at the prediction of the state it copies,
  made at the step that state was current; ``fej_created``: the clone at its value when it was made (the
  posterior; with AoA1's default lag of one step this is the EKF itself); ``fej_linear``: ``fej`` with the
  predicted measurement linearised too;
* ``truth_clone`` / ``truth_now``: the truth for the clone only / for the current block only;
* ``true_point``: the truth for the current block, the clone displaced from it by the estimate's own
  clone − current; ``true_displacement``: the estimate's current block, the clone displaced by the true one;
* ``oc``: the observability-constrained EKF (Huang, Mourikis & Roumeliotis, IJRR 2010): the EKF's H projected,
  H (I − N Nᵀ / NᵀN), so that the centred platoon's unobservable direction N (δy11 = −D cos ψ̂, δψ = 1 on x_k and
  on the clone, ``tests/tracking/test_delayed_state.py``) stays unobservable.

The clone the measurement uses (the oldest, S x_{k−d}) and the current block x_k are linearised separately:
H = [H_now(x_lin), 0, …, 0, H_prev(x_lin)] at x_lin = [current point; …; clone point]. The predicted measurement is
h(x̂) (``ekf``, ``fej``, ``fej_created``, ``oc``) or h(x_lin) + H (x̂ − x_lin) (the others, as the oracle). A
re-initiation resets the first estimates to the re-initiated state.

Usage: ``python tools/aoa1_linearisation.py --scenario join --runs 30 --seed 0 [--variants ekf,oracle,fej]``;
prints the time-averaged ANEES of every variant on the same matched runs (6 degrees of freedom), and its mean over
each fifth of the run; ``--pairs``: the clone − current displacements of the EKF's and of FEJ's linearisation
pairs on the first run against the truth's. Measured: docs/TRACKERS.md, "What was tried for AoA1".
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from tracking import StudyConfig, VarianceCache, run_study
from tracking.filters.filterpy_adapter import residual_function
from tracking.filters.registry import register_filter, unregister_filter
from tracking.metrics.consistency import anees

VARIANTS = {                     # name: (current block at, clone at, predicted measurement)
    "ekf": ("estimate", "estimate", "estimate"),
    "oracle": ("truth", "truth", "linear"),
    "fej": ("estimate", "first", "estimate"),
    "fej_created": ("estimate", "created", "estimate"),
    "fej_linear": ("estimate", "first", "linear"),
    "truth_clone": ("estimate", "truth", "linear"),
    "truth_now": ("truth", "estimate", "linear"),
    "oc": ("estimate", "estimate", "projected"),
    "true_displacement": ("estimate", "displacement", "linear"),
    "true_point": ("truth", "displacement", "linear"),
}


class LinearisedKF:
    """A Kalman filter on the delayed state with a chosen linearisation point (module docstring)."""

    def __init__(self, obs, process, config, x0, P0, truth, variant):
        self.obs = obs
        self.F, self.Q = np.asarray(process.F, float), np.asarray(process.Q, float)
        self.clone, self.lag, self.n = list(process.clone), int(process.lag), int(process.n_base)
        self.c = len(self.clone)
        self.truth = truth
        self.now_at, self.clone_at, self.zhat = VARIANTS[variant]
        self._x = np.array(x0, dtype=float)
        self.P = np.array(P0, dtype=float)
        self.lin = self._x.copy()          # first estimates, in the layout of x_aug
        self.post = self.prior = None
        self.angular = np.asarray(obs.angular, dtype=bool)
        self.k = 0

    @property
    def x(self):
        return self._x

    @x.setter
    def x(self, value):
        value = np.array(value, dtype=float)
        own = any(v is not None and np.array_equal(value, v) for v in (self.post, self.prior, self._x))
        if not own:
            self.lin = value.copy()        # a re-initiation: its state is every block's new first estimate
        self._x = value

    def predict(self, u=None):
        n, c = self.n, self.c
        old = self.lin
        self._x = self.F @ self._x + (0.0 if u is None else u)
        self.P = self.F @ self.P @ self.F.T + self.Q
        lin = np.empty_like(old)
        lin[:n] = self._x[:n]
        lin[n:n + c] = old[:n][self.clone] if self.clone_at == "first" else self._x[n:n + c]
        lin[n + c:] = old[n:-c]
        self.lin = lin
        self.post = self.prior = None
        self.k += 1

    def true_state(self):
        X, k = self.truth, self.k
        return np.concatenate([X[k]] + [X[max(k - j, 0)][self.clone] for j in range(1, self.lag + 1)])

    def point(self):
        n = self.n
        xl = self._x.copy()
        if "truth" in (self.now_at, self.clone_at) or self.clone_at == "displacement":
            xt = self.true_state()
        if self.now_at == "truth":
            xl[:n] = xt[:n]
        if self.clone_at == "truth":
            xl[n:] = xt[n:]
        elif self.clone_at == "displacement":      # clone − current of the other one (truth ↔ estimate)
            other = self._x if self.now_at == "truth" else xt
            xl[n:] = other[n:] - np.tile(other[:n][self.clone], self.lag) + np.tile(xl[:n][self.clone], self.lag)
        elif self.clone_at in ("first", "created"):
            xl[n:] = self.lin[n:]
        return xl

    def null_direction(self):
        """The centred platoon's unobservable direction (δy11 = −D cos ψ, δψ = 1) on x_k and on every clone
        (``test_delayed_state.py``), at the estimate's ψ: the OC-EKF keeps H N = 0 along it."""
        delta = np.zeros(self.n)
        delta[1], delta[4] = -self.obs.D * np.cos(self._x[4]), 1.0
        return np.concatenate([delta] + [delta[self.clone]] * self.lag)

    def update(self, z, R=None, mask=None, offset=None):
        xl = self.point()
        h, H = self.obs.h_and_jacobian(xl, offset)
        angular = self.angular
        self.prior = self._x.copy()
        if self.zhat == "projected":
            N = self.null_direction()
            H = H - np.outer(H @ N, N) / (N @ N)
        if self.zhat in ("estimate", "projected"):
            h = self.obs.h_and_jacobian(self._x, offset)[0]
        else:
            h = h + H @ (self._x - xl)
        if mask is not None:
            h, H, angular = h[mask], H[mask], angular[mask]
        S = H @ self.P @ H.T + R
        SI = np.linalg.inv(S)
        K = self.P @ H.T @ SI
        y = residual_function(angular)(np.asarray(z, dtype=float), h)
        IKH = np.eye(self._x.size) - K @ H
        self._x = self._x + K @ y
        self.P = IKH @ self.P @ IKH.T + K @ R @ K.T
        self.post = self._x.copy()
        self.y, self.S, self.SI = y, S, SI


def measure(scenario: str, seed: int, runs: int, variants) -> dict:
    """ANEES (time average) of the registered EKF and of every variant on the same ``runs`` matched runs."""
    truth = {}
    out = {"EKF (registered)": []} | {v: [] for v in variants}
    for v in variants:
        register_filter(f"lin_{v}", lambda obs, process, config, x0, P0, v=v:
                        LinearisedKF(obs, process, config, x0, P0, truth["x"], v))
    cache = VarianceCache()                  # each run's σ_w² drawn once for all the variants
    try:
        for s in np.random.SeedSequence(seed).spawn(runs):
            r = run_study(StudyConfig(scenario=scenario, method="aoa1", filter="ekf", truth="matched"), seed=s,
                          cache=cache)
            truth["x"] = r.x_true
            out["EKF (registered)"].append(r.nees)
            for v in variants:
                o = run_study(StudyConfig(scenario=scenario, method="aoa1", filter=f"lin_{v}", truth="matched"),
                              seed=s, cache=cache)
                assert np.array_equal(o.x_true, r.x_true) and np.array_equal(o.z, r.z, equal_nan=True)
                out[v].append(o.nees)
    finally:
        for v in variants:
            unregister_filter(f"lin_{v}")
    return {name: anees(np.stack(nees), 6) for name, nees in out.items()}


class PairRecorder(LinearisedKF):
    """``fej`` that records, at every update from step 2 on, the clone − current (S x_{k−1} − S x_k) of the FEJ
    pair, of the EKF's pair (both blocks of the prior) and of the truth."""

    def __init__(self, *args, pairs):
        super().__init__(*args)
        self.pairs = pairs

    def update(self, z, R=None, mask=None, offset=None):
        n, c = self.n, self.c
        if self.k >= 2:
            xt = self.true_state()
            now = self._x[:n][self.clone]
            self.pairs["fej"].append(self.lin[n:n + c] - now)
            self.pairs["ekf"].append(self._x[n:n + c] - now)
            self.pairs["truth"].append(xt[n:n + c] - xt[:n][self.clone])
        return super().update(z, R, mask, offset)


def pair_displacements(scenario: str, seed: int) -> dict:
    """On the first matched run of ``seed``: median |clone − current| of the truth, and the median error of the EKF's
    and of FEJ's pair displacement, per cloned component (x11, y11, ψ)."""
    truth, pairs = {}, {"fej": [], "ekf": [], "truth": []}
    register_filter("lin_pairs", lambda obs, process, config, x0, P0:
                    PairRecorder(obs, process, config, x0, P0, truth["x"], "fej", pairs=pairs))
    try:
        s = np.random.SeedSequence(seed).spawn(1)[0]
        truth["x"] = run_study(StudyConfig(scenario=scenario, method="aoa1", filter="ekf", truth="matched"),
                               seed=s).x_true
        run_study(StudyConfig(scenario=scenario, method="aoa1", filter="lin_pairs", truth="matched"), seed=s)
    finally:
        unregister_filter("lin_pairs")
    true = np.array(pairs["truth"])
    return {"truth": np.median(np.abs(true), axis=0),
            "ekf error": np.median(np.abs(np.array(pairs["ekf"]) - true), axis=0),
            "fej error": np.median(np.abs(np.array(pairs["fej"]) - true), axis=0)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="join")
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--variants", default=",".join(VARIANTS))
    p.add_argument("--pairs", action="store_true", help="the pair displacements of the first run instead")
    a = p.parse_args()
    if a.pairs:
        for name, v in pair_displacements(a.scenario, a.seed).items():
            print(f"{a.scenario} {name:10s} |x11| {v[0] * 1e3:.3f} mm  |y11| {v[1] * 1e3:.3f} mm  "
                  f"|psi| {v[2] * 1e3:.3f} mrad")
        return
    variants = [v for v in a.variants.split(",") if v]
    t0 = time.perf_counter()
    res = measure(a.scenario, a.seed, a.runs, variants)
    print(f"{a.scenario}, seed {a.seed}, M = {a.runs} ({time.perf_counter() - t0:.0f} s)")
    for name, r in res.items():
        fifths = [float(np.nanmean(f)) for f in np.array_split(r.per_step, 5)]
        print(f"  {name:18s} ANEES {r.time_average:7.3f}   by fifth " + " ".join(f"{f:6.2f}" for f in fifths))


if __name__ == "__main__":
    main()
