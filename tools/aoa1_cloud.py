"""AoA1 alone (000 Section III-D, eqs. 12-13, 24; the delayed state) with the cloud-carrying particle filter
(:mod:`tracking.filters.particle_cloud`) against the EKF on the same matched runs.

Usage::

    python tools/aoa1_cloud.py --scenario join --runs 30 --seed 0 --particles 1000,4000 --jitter 0.01

prints, per filter, the time-averaged ANEES (6 degrees of freedom) against its M-run interval, the ANEES at the last
step, the time-averaged ANIS, the family-wise check's √mean(e²/PCRLB) of x and y, the ratio of the time-averaged
RMSE to √PCRLB, the median and the largest of the runs' time-averaged NEES, the runs the loop's divergence test
flagged and the CPU time per run (the whole study's process time over M, measurement simulation included).
Each cloud filter is registered for the study as ``cpf`` (``cloud_filter(jitter)``) and unregistered afterwards.

``--diagnose``: on the first ``--runs`` matched runs with ``run_study``, the cloud's health after each update (ESS,
resampling rate, Metropolis-Hastings acceptance, distinct values of (ψ, ω), the states without process noise), its
spread and shape along the range-heading direction δ = (0, −D, 0, 0, 1, 0) (whitened by the cloud's variance along
δ: skewness and excess kurtosis, 0 for a Gaussian), and by fifth of the run the NEES, the heading's σ_ψ against
the EKF's on the same runs and e_ψ² / σ_ψ². ``--pf-shape``: the same shape of the Gaussian particle filter
``pf``'s posterior at each update (what its re-projection onto a Gaussian discards). Measured: docs/TRACKERS.md, "Cloud
particle filter".
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np

from tracking import StudyConfig, run_monte_carlo, run_study
from tracking.filters.particle import ParticleFilter, StackParticleFilter
from tracking.filters.particle_cloud import cloud_filter
from tracking.filters.particle_moves import effective_sample_size
from tracking.filters.registry import register_filter, unregister_filter

NAME = "cpf"
"""The name each cloud filter is registered under for one study."""

LAMP_SPACING = 1.6
"""D [m], the lamp spacing of the scenarios: δ = (0, −D, 0, 0, 1, 0)."""


@contextlib.contextmanager
def registered(factory):
    """``factory`` registered as :data:`NAME` for the block, unregistered after it (None: nothing registered)."""
    if factory is not None:
        register_filter(NAME, factory)
    try:
        yield
    finally:
        if factory is not None:
            unregister_filter(NAME)


def matched_config(scenario: str, filt: str, particles: int, duration) -> StudyConfig:
    """The study of AoA1 alone with matched truth in ``scenario`` with filter ``filt`` (``duration`` None: the
    scenario's)."""
    return StudyConfig(scenario=scenario, method="aoa1", filter=filt, truth="matched", particles=particles,
                       **({} if duration is None else {"duration": duration}))


def study(scenario: str, runs: int, seed: int, filt: str, particles: int, jitter: float, duration) -> dict:
    """One Monte Carlo study of ``filt`` (``cpf``: the cloud filter with ``jitter``) and its numbers."""
    with registered(cloud_filter(jitter) if filt == NAME else None):
        t0 = time.process_time()
        res = run_monte_carlo(matched_config(scenario, filt, particles, duration), runs, seed=seed, progress=False)
        cpu = (time.process_time() - t0) / runs
    a = res.aggregates
    check = {s.name: s.value for s in a.consistency.statistics} if a.consistency is not None else {}
    ratio = [check.get(k, np.nan) for k in check if k.startswith("RMSE")]
    return {"anees": a.anees, "interval": (a.anees_interval.lower, a.anees_interval.upper), "final": a.anees_final,
            "anis": a.anis, "check_ratio": ratio, "ratio": (a.rmse_x / a.sqrt_pcrlb_x, a.rmse_y / a.sqrt_pcrlb_y),
            "diverged": a.diverged, "cpu": cpu, "passed": res.consistent,
            "per_run": np.array([np.nanmean(r.nees) for r in res.records])}


def fifths(values: np.ndarray) -> list[float]:
    """Means of ``values`` (finite entries) over each fifth of the run."""
    return [float(np.mean(p)) for p in np.array_split(values[np.isfinite(values)], 5)]


def diagnose(scenario: str, runs: int, seed: int, particles: int, jitter: float, duration) -> None:
    """The cloud's health and shape per update on ``runs`` matched runs, and its heading's spread against the
    EKF's and the actual error on the same runs (module docstring)."""
    base = cloud_filter(jitter)
    rows: list = []

    class Watched(base.stack_class):
        def update(self, rows_, z, R, cols, offsets=None):
            up = super().update(rows_, z, R, cols, offsets)
            if self.nx > 6:                              # the delayed state (not the initiation's filter)
                X, w = self.posterior[1][0], self.posterior[2][0]
                rows.append((len(fifth_rows), float(self.ess[0]), int(self.stages[0]), float(self.acceptance[0]),
                             len(np.unique(X[:, 4:6], axis=0))) + shape_along_delta(X, w))
            return up

    class Factory(base):
        stack_class = Watched

    fifth_rows: list = []
    with registered(Factory):
        config = matched_config(scenario, NAME, particles, duration)
        for child in np.random.SeedSequence(seed).spawn(runs):
            ekf = run_study(config.with_(filter="ekf"), seed=child)
            try:
                r = run_study(config, seed=child)
            except np.linalg.LinAlgError as exc:         # the NEES of a collapsed cloud (a singular P)
                print(f"run {len(fifth_rows)} failed: {exc}")
                fifth_rows.append(None)
                continue
            e2 = (r.x_est[:, 4] - r.x_true[:, 4]) ** 2
            fifth_rows.append((fifths(r.nees), fifths(np.sqrt(r.P_est[:, 4, 4])),
                               fifths(np.sqrt(ekf.P_est[:, 4, 4])), fifths(e2 / r.P_est[:, 4, 4]),
                               fifths(ekf.nees)))
    d = np.array(rows)
    resampled = np.isfinite(d[:, 3])
    print(f"{len(d)} updates: ESS/N mean {d[:, 1].mean() / particles:.3f} (min {d[:, 1].min() / particles:.3f}), "
          f"tempering stages mean {d[:, 2].mean():.2f}, resampled {100 * resampled.mean():.1f} %, "
          f"MH acceptance {np.nanmean(d[:, 3]):.3f}, distinct (ψ, ω)/N {d[:, 4].mean() / particles:.3f}")
    first = [np.flatnonzero(d[:, 0] == i) for i in range(runs)]
    for q in (0, 2, 10, 50, 100, 200, 400, 800):
        at = np.array([d[f[q]] for f in first if f.size > q])
        if at.size:
            print(f"update {q:4d}: σ along δ {at[:, 5].mean():.3e}, skewness {at[:, 6].mean():+.3f}, excess "
                  f"kurtosis {at[:, 7].mean():+.3f}, distinct/N {at[:, 4].mean() / particles:.3f}")
    ok = [f for f in fifth_rows if f is not None]
    if ok:
        m = np.mean(np.array(ok), axis=0)
        for name, row in zip(("NEES (cloud)", "σ_ψ cloud [rad]", "σ_ψ EKF [rad]", "e_ψ²/σ_ψ² (cloud)",
                              "NEES (EKF)"), m):
            print(f"by fifth of the run, {name:<18}" + " ".join(f"{v:10.3g}" for v in row))


def shape_along_delta(X: np.ndarray, w: np.ndarray) -> tuple[float, float, float]:
    """σ, skewness and excess kurtosis of a weighted cloud X (N, ≥ 6), w (N,) along δ (module docstring)."""
    delta = np.zeros(X.shape[1])
    delta[1], delta[4] = -LAMP_SPACING, 1.0
    s = X @ delta
    m = w @ s
    v = w @ (s - m) ** 2
    u = (s - m) / np.sqrt(max(v, 1e-300))
    return float(np.sqrt(v)), float(w @ u**3), float(w @ u**4 - 3.0)


def pf_shape(scenario: str, runs: int, seed: int, particles: int, duration) -> None:
    """The shape along δ of the Gaussian particle filter ``pf``'s posterior at each update (its tempered
    resample-move sample of the exact posterior given its Gaussian prior): what its re-projection onto a Gaussian
    discards."""
    rows: list = []

    class Watched(StackParticleFilter):
        def update(self, rows_, z, R, cols, offsets=None):
            up = super().update(rows_, z, R, cols, offsets)
            if self.nx > 6:
                _, X, w = self.posterior
                rows.append((len(done),) + shape_along_delta(X[0], w[0]) + (float(effective_sample_size(w)[0]),))
            return up

    class Factory(ParticleFilter):
        stack_class = Watched

    done: list = []
    with registered(Factory):
        config = matched_config(scenario, NAME, particles, duration)
        for child in np.random.SeedSequence(seed).spawn(runs):
            run_study(config, seed=child)
            done.append(child)
    d = np.array(rows)
    first = [np.flatnonzero(d[:, 0] == i) for i in range(runs)]
    for q in (0, 1, 2, 5, 10, 50, 100, 200, 400, 800):
        at = np.array([d[f[q]] for f in first if f.size > q])
        if at.size:
            print(f"pf update {q:4d}: σ along δ {at[:, 1].mean():.3e}, skewness {at[:, 2].mean():+.3f}, excess "
                  f"kurtosis {at[:, 3].mean():+.3f}, ESS/N {at[:, 4].mean() / particles:.3f}")
    print(f"pf, all {len(d)} updates: |skewness| mean {np.abs(d[:, 2]).mean():.3f}, max {np.abs(d[:, 2]).max():.3f}; "
          f"excess kurtosis mean {d[:, 3].mean():+.3f}, range {d[:, 3].min():+.3f} … {d[:, 3].max():+.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default="join")
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--particles", default="1000,4000", help="comma-separated N")
    ap.add_argument("--jitter", default="0.01", help="comma-separated Liu-West h²")
    ap.add_argument("--duration", type=float, default=None, help="[s] (default: the scenario's)")
    ap.add_argument("--no-ekf", action="store_true", help="leave out the EKF on the same runs")
    ap.add_argument("--diagnose", action="store_true")
    ap.add_argument("--pf-shape", action="store_true", help="the shape along δ of pf's posterior at each update")
    args = ap.parse_args()
    Ns = [int(n) for n in args.particles.split(",")]
    hs = [float(h) for h in args.jitter.split(",")]
    if args.pf_shape:
        for n in Ns:
            print(f"--- {args.scenario} seed {args.seed} pf N = {n} ({args.runs} runs)")
            pf_shape(args.scenario, args.runs, args.seed, n, args.duration)
        return
    if args.diagnose:
        for n in Ns:
            for h in hs:
                print(f"--- {args.scenario} seed {args.seed} N = {n} h² = {h} ({args.runs} runs)")
                diagnose(args.scenario, args.runs, args.seed, n, h, args.duration)
        return
    todo = ([] if args.no_ekf else [("ekf", 500, 0.0)]) + [(NAME, n, h) for n in Ns for h in hs]
    for filt, n, h in todo:
        r = study(args.scenario, args.runs, args.seed, filt, n, h, args.duration)
        label = filt if filt != NAME else f"cpf N={n} h2={h:g}"
        lo, hi = r["interval"]
        print(f"{args.scenario} seed {args.seed} {label:<22} ANEES {r['anees']:8.3f} [{lo:.3f}, {hi:.3f}]  last "
              f"{r['final']:8.3f}  ANIS {r['anis']:.3f}  check RMSE/√PCRLB "
              + ", ".join(f"{v:.3f}" for v in r["check_ratio"])
              + f"  RMSE/√PCRLB {r['ratio'][0]:.3f}, {r['ratio'][1]:.3f}  per-run NEES median "
              f"{np.median(r['per_run']):.2f} max {np.max(r['per_run']):.4g}  diverged {r['diverged']}  "
              f"CPU/run {r['cpu']:.2f} s  {'consistent' if r['passed'] else 'not consistent'}", flush=True)


if __name__ == "__main__":
    main()
