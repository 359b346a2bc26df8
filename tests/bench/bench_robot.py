"""Robot SIMO RSS tracker (tracking.studies.robot_run): per-step filter cost and the real-time factor of a full run.

Run: ``pytest tests/bench/bench_robot.py --benchmark-only -n 0 -s``.

* ``test_kernel_cost``: one h + H evaluation (12 photodiodes) by the filters' kernel against the validated
  ``measurement.rss.simo_rss`` + ``simo_rss_jacobian`` pair.
* ``test_cost_per_step``: one pass of the one filter loop (:func:`tracking.filters.loop.run_filter`, on the 2-D state
  padded to 6) over 1000 steps of the ``robot`` diagonal against bare filterpy on the 4-state model with the same
  kernel (EKF; UKF with κ = 2, the padded filter's exact equivalent).
* ``test_real_time_factor``: a whole ``robot`` run (12 s, 2401 steps, scenario truth): measurement draw, the
  predicted-state R fixed point (two filter passes as a rule), NEES, snapshot CRLB with and without the variance
  term, both PCRLBs. Real-time factor = simulated time / CPU time (``time.process_time``, best of ``REPEATS``).
  The issue's targets (≥ 50× EKF, ≥ 15× UKF) are for ``platoon``; the robot's cost is dominated by its two filter
  passes over 12 observations, so its floor is set at 10× (EKF) and 4× (UKF).

All timings are CPU time of this process, so the ratios are robust to other load on a shared machine.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter

from measurement.rss import simo_rss, simo_rss_jacobian
from tracking.filters.loop import run_filter
from tracking.filters.protocol import FilterConfig
from tracking.methods.rss import RobotNoise, SimoObservation, robot_receiver
from tracking.models.robot import RobotProcessModel
from tracking.studies.config import StudyConfig
from tracking.studies.robot_run import run_robot_study
from tracking.studies.scenario_input import scenario_by_name as _scenario

N = 1000
REPEATS = 5
TARGET = {"ekf": 10.0, "ukf": 4.0}


def problem():
    scn = _scenario("robot", ())
    obs = SimoObservation(robot_receiver(scn), RobotNoise(), True, 0.5)
    X = scn.receiver[600:600 + N]
    f = obs.receiver.h(X)
    R = obs.noise.variance(f)
    z = f + np.sqrt(R) * np.random.default_rng(3).standard_normal(f.shape)
    pm = RobotProcessModel(dim=2, q_h=0.6, dt=0.005)
    x0 = np.array([*X[0, :2], *scn.velocity[600, :2]])
    P0 = np.diag([1e-3, 1e-3, 0.1, 0.1]) ** 2
    return obs, pm, x0, P0, z, R


def cpu(fn, *args, **kw):
    t0 = time.process_time()
    fn(*args, **kw)
    return time.process_time() - t0


def bare(kind, obs, pm, x0, P0, z, R):
    def hx(x):
        return obs.h_batch(pm.pad(np.atleast_2d(x)))[0]

    if kind == "ekf":
        f = ExtendedKalmanFilter(dim_x=4, dim_z=z.shape[1])
        cache = {}

        def HJ(x):
            h, H = obs.h_and_jacobian(pm.pad(x))
            cache["h"] = h
            return H[:, :4]
    else:
        pts = MerweScaledSigmaPoints(4, alpha=1.0, beta=2.0, kappa=2.0)
        f = UnscentedKalmanFilter(dim_x=4, dim_z=z.shape[1], dt=pm.dt, hx=hx, fx=lambda x, dt: pm.F @ x, points=pts)
    f.x, f.P, f.F, f.Q = x0.copy(), P0.copy(), pm.F, pm.Q
    if kind == "ukf":
        f.sigmas_f = pts.sigma_points(f.x, f.P)
    for k in range(z.shape[0]):
        if k:
            f.predict()
        if kind == "ekf":
            f.update(z[k], HJ, lambda x: cache["h"], R=np.diag(R[k]))
        else:
            f.update(z[k], R=np.diag(R[k]))


def test_kernel_cost(benchmark):
    obs, *_ = problem()
    r = obs.receiver
    x = np.array([1.0, 0.5, 0.1, 0.1, 0.0, 0.0])
    L = obs.position(x)
    reps = 2000
    fast = min(cpu(lambda: [obs.h_and_jacobian(x) for _ in range(reps)]) for _ in range(REPEATS)) / reps
    ref = min(cpu(lambda: [(simo_rss(L, r.l_T, r.offsets, r.normals, r.m, r.P_T, r.areas, r.fov),
                            simo_rss_jacobian(L, r.l_T, r.offsets, r.normals, r.m, r.P_T, r.areas, r.fov))
                           for _ in range(reps)]) for _ in range(REPEATS)) / reps
    benchmark.pedantic(obs.h_and_jacobian, args=(x,), rounds=200, iterations=10)
    benchmark.extra_info.update({"kernel_us": fast * 1e6, "validated_us": ref * 1e6})
    print(f"\nh + H (12 PDs): kernel {fast * 1e6:.1f} us, validated simo_rss + simo_rss_jacobian {ref * 1e6:.1f} us "
          f"({ref / fast:.1f}x)")
    assert fast < ref


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
def test_cost_per_step(benchmark, kind):
    obs, pm, x0, P0, z, R = problem()
    cfg = FilterConfig(kind=kind)
    ours, theirs = [], []
    for _ in range(REPEATS):
        theirs.append(cpu(bare, kind, obs, pm, x0, P0, z, R))
        ours.append(cpu(run_filter, obs, pm.filter_model(), cfg, pm.pad(x0), pm.pad_covariance(P0), z, R))
    benchmark.pedantic(run_filter, args=(obs, pm.filter_model(), cfg, pm.pad(x0), pm.pad_covariance(P0), z, R),
                       rounds=3, iterations=1)
    ratio = min(ours) / min(theirs)
    benchmark.extra_info.update({"adapter_us_per_step": min(ours) / N * 1e6,
                                 "bare_us_per_step": min(theirs) / N * 1e6, "ratio": ratio})
    print(f"\nrobot {kind}: adapter (padded 6-state) {min(ours) / N * 1e6:6.1f} us/step, bare filterpy 4-state "
          f"{min(theirs) / N * 1e6:6.1f} us/step, ratio {ratio:.2f}")
    assert ratio <= 2.0


@pytest.mark.parametrize("kind", ["ekf", "ukf"])
@pytest.mark.parametrize("scenario", ["robot", "robot-3d"])
def test_real_time_factor(benchmark, scenario, kind):
    cfg = StudyConfig(scenario=scenario, method="rss", filter=kind, truth="scenario")
    run_robot_study(cfg, seed=0)                              # imports, scenario memo
    best = None
    for seed in range(1, REPEATS + 1):
        t0, c0 = time.perf_counter(), time.process_time()
        r = run_robot_study(cfg, seed=seed)
        wall, c = time.perf_counter() - t0, time.process_time() - c0
        if best is None or c < best[0]:
            best = (c, r, wall)
    benchmark.pedantic(run_robot_study, args=(cfg, 99), rounds=3, iterations=1)
    c, r, wall = best
    rtf = r.duration / c
    benchmark.extra_info.update({"real_time_factor": rtf, "wall_real_time_factor": r.duration / wall, "cpu_s": c,
                                 "filter_last_pass_s": r.filter_wall_time, "r_passes": r.r_passes})
    print(f"\n{scenario} {kind}: {r.n_steps} steps ({r.duration:.2f} s) in {c * 1e3:.0f} ms CPU -> {rtf:.1f}x real "
          f"time ({r.duration / wall:.1f}x by wall clock); {r.r_passes} filter passes, last "
          f"{r.filter_wall_time * 1e3:.0f} ms wall")
    assert rtf >= TARGET[kind]
