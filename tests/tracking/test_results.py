"""Results over named axes: the R a run reports is the R its filter used (an independent textbook EKF on the run's
own z, R, F, Q, x0, P0 reproduces its estimates), ``sigma_w2`` is the sampled σ_w², and ``to_xarray()`` holds the
same numbers as the per-axis names."""

import numpy as np
import pytest

from tracking import MonteCarloResult, RunResult, StudyConfig, run_monte_carlo, run_study
from tracking.studies.config import r_correction_factor
from tracking.studies.study_setup import prepare_study
from tracking.studies.variances import VarianceCache

CACHE = VarianceCache()
R_SCALE = 1.5


def textbook_ekf(h, jacobian, F, Q, x0, P0, z, R):
    """The EKF of Bar-Shalom et al. (2001) §10.3 on a time-major sequence: update at step 0, then predict + update;
    only the finite entries of z[k] enter, R_k = diag(R[k]); the Joseph form keeps P symmetric."""
    n, nx = z.shape[0], x0.shape[0]
    x, P = x0.copy(), P0.copy()
    xs, Ps = np.empty((n, nx)), np.empty((n, nx, nx))
    for k in range(n):
        if k:
            x = F @ x
            P = F @ P @ F.T + Q
        use = np.isfinite(z[k]) & np.isfinite(R[k])
        if use.any():
            H = jacobian(x)[use]
            y = z[k][use] - h(x)[use]
            S = H @ P @ H.T + np.diag(R[k][use])
            K = np.linalg.solve(S, H @ P).T
            x = x + K @ y
            A = np.eye(nx) - K @ H
            P = A @ P @ A.T + K @ np.diag(R[k][use]) @ K.T
        xs[k], Ps[k] = x, P
    return xs, Ps


@pytest.fixture(scope="module")
def platoon_run():
    # no re-initiation from the position fix and no gate: the run is the plain EKF from (x0, P0)
    config = StudyConfig(scenario="platoon", method="rtof", filter="ekf", duration=2.0, r_scale=R_SCALE,
                         reinitiate=False, gate_probability=None)
    return run_study(config, seed=4, cache=CACHE)


def _sigma_error(run: RunResult, xs) -> float:
    return float(np.max(np.abs(xs - run.x_est) / np.sqrt(np.diagonal(run.P_est, axis1=1, axis2=2))))


def test_an_independent_ekf_on_the_runs_own_r_reproduces_its_estimates(platoon_run):
    run = platoon_run
    obs = prepare_study(run.config, CACHE).setup.obs
    F, Q = run.process.F, run.process.Q
    xs, _ = textbook_ekf(obs.h, obs.jacobian, F, Q, run.x0, run.P0, run.z, run.R)
    assert run.updated.all() and not run.diverged
    assert _sigma_error(run, xs) < 1e-6
    # the sampled σ_w² is not what the filter used: the same EKF on it is off by far more
    xs_raw, _ = textbook_ekf(obs.h, obs.jacobian, F, Q, run.x0, run.P0, run.z, run.sigma_w2)
    assert _sigma_error(run, xs_raw) > 1e-3


def test_r_is_the_sampled_variance_times_c_k_and_r_scale(platoon_run):
    run = platoon_run
    ok = np.isfinite(run.sigma_w2)
    assert ok.any() and np.array_equal(ok, np.isfinite(run.R))
    ratio = run.R[ok] / run.sigma_w2[ok]
    np.testing.assert_allclose(ratio, r_correction_factor(run.config.trials) * R_SCALE, rtol=1e-14)
    raw = run_study(run.config.with_(r_correction=False), seed=4, cache=CACHE)
    np.testing.assert_array_equal(raw.sigma_w2, run.sigma_w2)
    np.testing.assert_allclose(raw.R[ok] / raw.sigma_w2[ok], R_SCALE, rtol=1e-14)


def test_per_axis_names_are_views_of_the_axis_arrays(platoon_run):
    run = platoon_run
    assert run.axis_names == ("x", "y") and run.error.shape == (run.n_steps, 2)
    for name in ("error", "sigma", "sqrt_crlb", "sqrt_pcrlb"):
        for axis in ("x", "y"):
            np.testing.assert_array_equal(getattr(run, f"{name}_{axis}"), getattr(run, name)[:, run.axis_index(axis)])
        assert getattr(run, f"{name}_z") is None
    np.testing.assert_allclose(run.error, run.x_est[:, :2] - run.x_true[:, :2], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="axis"):
        run.axis_index("z")
    with pytest.raises(AttributeError):
        run.error_x = run.error_y


def test_run_to_xarray(platoon_run):
    run = platoon_run
    ds = run.to_xarray()
    assert ds.sizes["step"] == run.n_steps and list(ds["axis"].values) == ["x", "y"]
    assert list(ds["obs"].values) == list(run.observation_names)
    np.testing.assert_array_equal(ds["error"].sel(axis="y").values, run.error_y)
    np.testing.assert_array_equal(ds["R"].values, run.R)
    np.testing.assert_array_equal(ds["sigma_w2"].values, run.sigma_w2)
    np.testing.assert_array_equal(ds["P_est"].values, run.P_est)
    np.testing.assert_array_equal(ds["t"].values, run.t)
    assert ds.attrs["method"] == "rtof" and ds.attrs["r_scale"] == R_SCALE


def test_monte_carlo_to_xarray():
    config = StudyConfig(scenario="platoon", method="rtof", duration=0.5, trials=20)
    mc = run_monte_carlo(config, runs=3, seed=1, progress=False)
    assert isinstance(mc, MonteCarloResult)
    ds = mc.to_xarray()
    assert ds.sizes["run"] == 3 and ds.sizes["axis"] == 2 and ds.sizes["step"] == mc.t.size
    for i, rec in enumerate(mc.records):
        np.testing.assert_array_equal(ds["error"].isel(run=i).sel(axis="x").values, rec.error_x)
        np.testing.assert_array_equal(ds["nees"].isel(run=i).values, rec.nees)
    np.testing.assert_array_equal(ds["rmse_t"].sel(axis="y").values, mc.rmse_y_t)
    np.testing.assert_array_equal(ds["anees_t"].values, mc.nees)
    assert ds.attrs["anees"] == mc.anees and ds.attrs["runs"] == 3


def test_a_3d_robot_run_has_three_axes():
    run = run_study(StudyConfig(scenario="robot-3d", method="rss", duration=0.3), seed=1)
    assert run.axis_names == ("x", "y", "z") and run.error.shape == (run.n_steps, 3)
    np.testing.assert_array_equal(run.error_z, run.x_est[:, 2] - run.x_true[:, 2])
    ds = run.to_xarray()
    assert list(ds["axis"].values) == ["x", "y", "z"] and list(ds["state"].values) == list(run.state_names)
    np.testing.assert_array_equal(ds["sqrt_pcrlb"].sel(axis="z").values, run.sqrt_pcrlb_z)
    # the robot's filter R is r_scale · σ_n² at its predicted power, σ_w² the σ_n² at the true power
    np.testing.assert_array_equal(run.sigma_w2, run.R_true)
