"""EKF and UKF that advance B Monte Carlo runs at once: numpy over a leading run axis, the algebra of filterpy.

The batched filter path of a Monte Carlo study (:func:`tracking.filters.batched_run.run_filter_batched`) keeps
the state of every run in stacks, x (B, nx) and P (B, nx, nx), and advances a subset of runs (``rows``, an index
array) per call. Each class reproduces, run by run, the algebra of the per-run adapter of
:mod:`tracking.filters.filterpy_adapter` — the same equations in the same order, on stacks (``np.matmul``,
``np.linalg.inv`` / ``cholesky`` on (r, n, n) stacks); only the rounding of the BLAS kernels differs (≈ 1e-16
relative, amplified by the condition number of P), which ``tests/tracking/test_batched.py`` bounds at 1e-9 over
whole studies (1e-8 for a UKF after a forced re-initiation, whose inflated prior leaves cond(P) ≈ 1e8). Every
product is one per run (stacked ``matmul``, never one BLAS call across runs), so a run's numbers do not depend on
the other runs of its batch, bit for bit:

* **EKF** (filterpy ``ExtendedKalmanFilter``): x⁻ = F x (+ u), P⁻ = F P Fᵀ + Q; S = H P Hᵀ + R,
  K = P Hᵀ S⁻¹, x⁺ = x + K y, P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ (Joseph form), y = z − h(x) with angles
  wrapped;
* **UKF** (filterpy ``UnscentedKalmanFilter`` with ``MerweScaledSigmaPoints``, the same weights): sigma points
  χ = [x, x + Uᵢ, x − Uᵢ] with Uᵀ U = (λ + n) P (upper Cholesky factor; on failure the counted fallbacks of
  :class:`tracking.filters.numerics.RobustSqrt`, run by run); the linear process χ Fᵀ (+ u); the prior's sigma
  points redrawn after the prediction; the angle-aware unscented transform about the central point
  (:func:`tracking.filters.filterpy_adapter.angle_unscented_transform`); x⁺ = x + K y, P⁺ = P − K S Kᵀ.

A step where a run's linear algebra fails (a non-finite or singular S, an observation kernel that refuses the
state) is redone for the failing runs alone with the per-run calls (scipy's ``inv`` for the EKF, as filterpy),
and those runs are reported as failed with the exception, as :func:`tracking.filters.run.run_filter` stops them.

Registration: :data:`tracking.filters.registry.BATCHED_FILTERS` pairs each built-in per-run factory with its
batched class; a filter registered by a user has no batched form and runs per run.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from measurement.angles import wrap_angle
from tracking.errors import TrackingError
from tracking.filters.filterpy_import import MerweScaledSigmaPoints
from tracking.filters.numerics import RobustSqrt


def observe_batch(obs, X: np.ndarray, offsets) -> tuple[np.ndarray, np.ndarray]:
    """(h (r, m), H (r, m, nx)) at a stack of states: ``obs.h_and_jacobian_batch`` when the observation function
    has it, else its single-state ``h_and_jacobian`` looped over the stack."""
    fn = getattr(obs, "h_and_jacobian_batch", None)
    if fn is not None:
        return fn(X, offsets)
    rows = [obs.h_and_jacobian(x, None if offsets is None else offsets[i]) for i, x in enumerate(X)]
    return np.array([r[0] for r in rows]), np.array([r[1] for r in rows])


def wrap_columns(r: np.ndarray, angular: np.ndarray) -> np.ndarray:
    """r with its angular last-axis entries wrapped to (−π, π] (in place where some are; a new array if all)."""
    if angular.all():
        return wrap_angle(r)
    if angular.any():
        r[..., angular] = wrap_angle(r[..., angular])
    return r


def check_priors(nx: int, x0: np.ndarray, P0: np.ndarray) -> None:
    """The per-run adapter's checks of the prior, run by run (:class:`tracking.filters.filterpy_adapter.
    FilterpyAdapter`)."""
    B = x0.shape[0]
    if x0.shape != (B, nx) or not np.all(np.isfinite(x0)):
        raise TrackingError(f"x0 must be a finite array of shape (B, {nx}), got shape {x0.shape}")
    if P0.shape != (B, nx, nx) or not np.all(np.isfinite(P0)) or not np.allclose(P0, np.swapaxes(P0, 1, 2)):
        raise TrackingError(f"P0 must be a finite symmetric (B, {nx}, {nx}) stack, got shape {P0.shape}")
    for b in range(B):
        try:
            np.linalg.cholesky(P0[b])
        except np.linalg.LinAlgError:
            raise TrackingError(f"P0 of run {b} must be positive definite, got eigenvalues "
                                f"{np.linalg.eigvalsh(P0[b]).tolist()!r}") from None


class BatchedFilter:
    """What the batched EKF and UKF share: the stacks ``x`` (B, nx), ``P`` (B, nx, nx), the process, the
    observation function and per-run counters ``cholesky_fallbacks``, ``eigen_clips`` (B,).

    Parameters
    ----------
    obs
        Observation function (``n_obs``, ``angular``, ``h_batch``; ``h_and_jacobian_batch`` or ``h_and_jacobian``).
    process
        ``F``, ``Q``, ``dt``.
    config : tracking.filters.protocol.FilterConfig
    x0 : (B, nx)
    P0 : (B, nx, nx)
    """

    def __init__(self, obs, process, config, x0, P0) -> None:
        self.nx = nx = int(np.shape(process.F)[0])
        x0 = np.array(x0, dtype=float)
        P0 = np.array(P0, dtype=float)
        check_priors(nx, x0, P0)
        self.B = x0.shape[0]
        self.obs = obs
        self.config = config
        self.F = np.asarray(process.F, dtype=float)
        self.FT = np.ascontiguousarray(self.F.T)
        self.Q = np.asarray(process.Q, dtype=float)
        self.angular = np.asarray(obs.angular, dtype=bool)
        self.x, self.P = x0, P0
        self.cholesky_fallbacks = np.zeros(self.B, dtype=int)
        self.eigen_clips = np.zeros(self.B, dtype=int)


class BatchedEKF(BatchedFilter):
    """filterpy's ``ExtendedKalmanFilter`` on stacks (module docstring)."""

    def predict(self, rows: np.ndarray, u=None) -> dict:
        """x = F x (+ u (r, nx)), P = F P Fᵀ + Q for the runs ``rows``; returns the runs that failed (none: {})."""
        x = (self.x[rows][:, None, :] @ self.FT)[:, 0]       # one (1, n) product per run: no cross-run BLAS
        if u is not None:
            x = x + u
        self.x[rows] = x
        self.P[rows] = (self.F @ self.P[rows]) @ self.FT + self.Q
        return {}

    def update(self, rows: np.ndarray, z: np.ndarray, var: np.ndarray, cols, offsets=None):
        """Measurement update of the runs ``rows`` with z (r, q), R = diag(var (r, q)) on the observations ``cols``
        ((q,) indices, or None for all).

        Returns
        -------
        (y (r, q), S (r, q, q), SI (r, q, q), failed): ``failed`` maps a row position to the exception the per-run
        filter raises there; those runs keep their state.
        """
        x, P = self.x[rows], self.P[rows]
        h, H = observe_batch(self.obs, x, offsets)
        angular = self.angular
        if cols is not None:
            h, H, angular = h[:, cols], H[:, cols], angular[cols]
        PHT = P @ np.swapaxes(H, 1, 2)
        S = H @ PHT
        idx = np.arange(var.shape[1])
        S[:, idx, idx] += var
        failed: dict[int, Exception] = {}
        good = np.isfinite(S).all(axis=(1, 2))
        try:
            SI = np.linalg.inv(S) if good.all() else None
        except np.linalg.LinAlgError:
            SI = None
        if SI is None:                       # per run, as filterpy's scipy.linalg.inv (it refuses NaN / inf)
            SI = np.full_like(S, np.nan)
            for i in range(rows.size):
                try:
                    SI[i] = scipy.linalg.inv(S[i])
                except (ValueError, np.linalg.LinAlgError) as exc:
                    failed[i] = exc
        K = PHT @ SI
        y = wrap_columns(z - h, angular) if angular.any() else z - h
        x_new = x + (K @ y[:, :, None])[:, :, 0]
        I_KH = np.eye(self.nx) - K @ H
        KR = K * var[:, None, :]
        P_new = (I_KH @ P) @ np.swapaxes(I_KH, 1, 2) + KR @ np.swapaxes(K, 1, 2)
        ok = np.ones(rows.size, dtype=bool)
        ok[list(failed)] = False
        self.x[rows[ok]] = x_new[ok]
        self.P[rows[ok]] = P_new[ok]
        return y, S, SI, failed


class BatchedUKF(BatchedFilter):
    """filterpy's ``UnscentedKalmanFilter`` with Van der Merwe points on stacks (module docstring)."""

    def __init__(self, obs, process, config, x0, P0) -> None:
        super().__init__(obs, process, config, x0, P0)
        n = self.nx
        if not n + config.ukf_kappa > 0:
            raise TrackingError(f"ukf_kappa must satisfy n + kappa > 0 (n = {n}), got {config.ukf_kappa!r}")
        points = MerweScaledSigmaPoints(n, alpha=config.ukf_alpha, beta=config.ukf_beta, kappa=config.ukf_kappa)
        self.Wm, self.Wc = points.Wm, points.Wc
        lambda_ = config.ukf_alpha**2 * (n + config.ukf_kappa) - n
        self.scale = lambda_ + n                    # as filterpy forms it
        self.sqrts = [RobustSqrt(config.eig_floor) for _ in range(self.B)]
        self.sigmas_f = np.empty((self.B, 2 * n + 1, n))
        rows = np.arange(self.B)
        failed = self.sigma_points(rows, self.x, self.P)
        if failed:
            raise next(iter(failed.values()))

    def sigma_points(self, rows: np.ndarray, x: np.ndarray, P: np.ndarray) -> dict:
        """``sigmas_f[rows]`` = [x, x + Uᵢ, x − Uᵢ], Uᵀ U = (λ + n) P (upper factor; RobustSqrt run by run when
        a factorisation of the stack fails). Returns {row position: exception} of runs whose square root raised."""
        A = self.scale * P
        failed: dict[int, Exception] = {}
        try:
            U = np.swapaxes(np.linalg.cholesky(np.swapaxes(A, 1, 2)), 1, 2)   # upper triangle of A, as dpotrf
        except np.linalg.LinAlgError:
            U = np.full_like(A, np.nan)
            for i, b in enumerate(rows):
                try:
                    U[i] = self.sqrts[b](A[i])
                except (ValueError, np.linalg.LinAlgError) as exc:
                    failed[i] = exc
            self.cholesky_fallbacks[rows] = [self.sqrts[b].fallbacks for b in rows]
            self.eigen_clips[rows] = [self.sqrts[b].eigen_clips for b in rows]
        self.sigmas_f[rows] = np.concatenate([x[:, None, :], x[:, None, :] + U, x[:, None, :] - U], axis=1)
        return failed

    def predict(self, rows: np.ndarray, u=None) -> dict:
        """The sigma points through x = F x (+ u); unscented mean and covariance + Q; sigma points redrawn.
        Returns {row position: exception} of runs that failed (their state is left unchanged)."""
        failed = self.sigma_points(rows, self.x[rows], self.P[rows])
        ok = np.ones(rows.size, dtype=bool)
        ok[list(failed)] = False
        if not ok.all():
            rows, u = rows[ok], (None if u is None else u[ok])
        sig = self.sigmas_f[rows] @ self.FT
        if u is not None:
            sig = sig + u[:, None, :]
        x = np.matmul(self.Wm, sig)
        d = sig - x[:, None, :]
        P = np.swapaxes(d, 1, 2) @ (d * self.Wc[None, :, None]) + self.Q
        self.x[rows], self.P[rows] = x, P
        pos = np.flatnonzero(ok)
        failed.update({int(pos[i]): exc for i, exc in self.sigma_points(rows, x, P).items()})
        return failed

    def update(self, rows: np.ndarray, z: np.ndarray, var: np.ndarray, cols, offsets=None):
        """As :meth:`BatchedEKF.update`, by the unscented transform of the prior's sigma points."""
        sig = self.sigmas_f[rows]
        r, ns, n = sig.shape
        if offsets is None:
            hz = self.obs.h_batch(sig.reshape(r * ns, n))
        else:
            hz = self.obs.h_batch(sig.reshape(r * ns, n), np.repeat(offsets, ns, axis=0))
        hz = hz.reshape(r, ns, -1)
        angular = self.angular
        if cols is not None:
            hz, angular = hz[:, :, cols], angular[cols]
        Wm, Wc = self.Wm, self.Wc
        if angular.any():
            ref = hz[:, 0, :]
            d = wrap_columns(hz - ref[:, None, :], angular)
            dbar = np.matmul(Wm, d)
            res = d - dbar[:, None, :]
            zp = ref + dbar
        else:
            zp = np.matmul(Wm, hz)
            res = hz - zp[:, None, :]
        S = np.swapaxes(res, 1, 2) @ (res * Wc[None, :, None])
        idx = np.arange(var.shape[1])
        S[:, idx, idx] += var
        failed: dict[int, Exception] = {}
        try:
            SI = np.linalg.inv(S)
        except np.linalg.LinAlgError:
            SI = np.full_like(S, np.nan)
            for i in range(r):
                try:
                    SI[i] = np.linalg.inv(S[i])
                except np.linalg.LinAlgError as exc:
                    failed[i] = exc
        x = self.x[rows]
        dx = sig - x[:, None, :]
        Pxz = np.swapaxes(dx * Wc[None, :, None], 1, 2) @ res
        K = Pxz @ SI
        y = wrap_columns(z - zp, angular) if angular.any() else z - zp
        x_new = x + (K @ y[:, :, None])[:, :, 0]
        P_new = self.P[rows] - K @ (S @ np.swapaxes(K, 1, 2))
        ok = np.ones(r, dtype=bool)
        ok[list(failed)] = False
        self.x[rows[ok]] = x_new[ok]
        self.P[rows[ok]] = P_new[ok]
        return y, S, SI, failed
