"""One thin adapter over filterpy's ``ExtendedKalmanFilter`` and ``UnscentedKalmanFilter`` for the VLP trackers.

What the adapter adds to filterpy 2.0 (and nothing more):

* fixed ``(n,)`` state / measurement shapes (filterpy's EKF defaults to column vectors);
* a per-step R = diag(σ_w²) passed to ``update`` (VLC noise depends on the received power);
* angle residuals wrapped to (−π, π]: the EKF's ``residual`` argument; for the UKF ``residual_z`` and an
  unscented transform whose mean of angular observations is taken about the central sigma point
  (z̄ = h(χ₀) + Σ Wᵢ wrap(h(χᵢ) − h(χ₀))), so sigma points straddling ±π average correctly;
* predict-only steps where the measurement is missing (NaN) or its variance is not finite and positive; a fusion
  step where only some members are valid updates with the valid observations only;
* χ² gating: an update whose NIS = yᵀ S⁻¹ y exceeds ``chi2.ppf(gate_probability, dof)`` is undone (the prior is
  kept, a predict-only step) and counted; the NIS is still recorded;
* positive-definiteness: after every update P is checked with a Cholesky factorisation (LAPACK ``dpotrf``). A
  failure is repaired (symmetrise, clip the eigenvalues at ``eig_floor`` · λ_max) and reported as a non-PD step,
  which marks the run diverged;
* the UKF's matrix square root. filterpy 2.0 redraws the sigma points in ``predict`` (after the unscented
  transform of the process) and takes ``scipy.linalg.cholesky`` of (λ + n) P, which raises on a covariance that
  rounding has left slightly asymmetric or indefinite (upstream issues #218, #62). :class:`RobustSqrt` tries a
  Cholesky factorisation; on failure it symmetrises and retries (``cholesky_fallbacks``), and if that fails too it
  clips the eigenvalues (``eigen_clips``, which also marks the run diverged). Both are counted;
* divergence: a non-PD P (above), a non-finite state, or NIS persistently above its bound — the sum of the NIS
  over the last ``divergence_window`` attempted updates exceeds the ``1 − divergence_probability`` quantile of
  χ²(Σ dof) (for a consistent filter the innovations are white, so the windowed sum is χ²). It is reported with
  the first step and the reason, never hidden; the filter keeps running.

Vectorisation (no change to filterpy's algorithm): the UKF's process and measurement functions are evaluated on
all 2n + 1 sigma points at once (the process model is linear: χ Fᵀ), and the sigma points / cross covariance are
computed without Python loops. filterpy's UKF still performs the predict / update algebra.

The benchmark ``tests/bench/bench_filters.py`` compares the per-step cost with bare filterpy.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter
from scipy.linalg.lapack import dpotrf
from scipy.stats import chi2

from tracking.errors import TrackingError
from tracking.methods.registry import ObservationFunction
from tracking.models.vehicle import ProcessModel

FILTER_KINDS = ("ekf", "ukf")


@dataclass(frozen=True)
class FilterConfig:
    """Filter choice and its numerical / consistency settings.

    Parameters
    ----------
    kind : str
        ``"ekf"`` or ``"ukf"``.
    ukf_alpha, ukf_beta, ukf_kappa : float
        Van der Merwe scaled sigma points (α ∈ (0, 1], β ≥ 0, n + κ > 0). Default α = 1, β = 2, κ = 0: the
        central weight W₀ᵐ = 0 and the points sit at ±√n σ, avoiding the large negative W₀ of small α.
    gate_probability : float or None
        NIS gate: χ²(dof) quantile in (0, 1); None disables gating.
    divergence_window : int
        Attempted updates per window of the NIS divergence test (>= 1).
    divergence_probability : float
        False-alarm probability per window of the NIS divergence test, in (0, 1).
    eig_floor : float
        Relative eigenvalue floor of the covariance repair (> 0).
    """

    kind: str = "ekf"
    ukf_alpha: float = 1.0
    ukf_beta: float = 2.0
    ukf_kappa: float = 0.0
    gate_probability: float | None = 0.9999
    divergence_window: int = 200
    divergence_probability: float = 1e-6
    eig_floor: float = 1e-12

    def __post_init__(self) -> None:
        if self.kind not in FILTER_KINDS:
            raise TrackingError(f"filter must be one of {list(FILTER_KINDS)}, got {self.kind!r}")
        if not 0.0 < self.ukf_alpha <= 1.0:
            raise TrackingError(f"ukf_alpha must lie in (0, 1], got {self.ukf_alpha!r}")
        if not (math.isfinite(self.ukf_beta) and self.ukf_beta >= 0.0):
            raise TrackingError(f"ukf_beta must be finite and >= 0, got {self.ukf_beta!r}")
        if not math.isfinite(self.ukf_kappa):
            raise TrackingError(f"ukf_kappa must be finite, got {self.ukf_kappa!r}")
        if self.gate_probability is not None and not 0.0 < self.gate_probability < 1.0:
            raise TrackingError(f"gate_probability must lie in (0, 1) or be None, got {self.gate_probability!r}")
        if not isinstance(self.divergence_window, (int, np.integer)) or self.divergence_window < 1:
            raise TrackingError(f"divergence_window must be an integer >= 1, got {self.divergence_window!r}")
        if not 0.0 < self.divergence_probability < 1.0:
            raise TrackingError(f"divergence_probability must lie in (0, 1), got {self.divergence_probability!r}")
        if not (math.isfinite(self.eig_floor) and self.eig_floor > 0):
            raise TrackingError(f"eig_floor must be finite and > 0, got {self.eig_floor!r}")


@dataclass(frozen=True)
class FilterRun:
    """Output of :func:`run_filter`, time-major.

    Attributes
    ----------
    x : (n, 6)
        Posterior state (the prior at predict-only / gated steps).
    P : (n, 6, 6)
        Its covariance.
    innovation : (n, m)
        y = z − ẑ (angles wrapped) at attempted updates; NaN elsewhere (and for observations left out).
    innovation_var : (n, m)
        diag(S), the innovation variances; NaN where ``innovation`` is.
    nis : (n,)
        yᵀ S⁻¹ y at attempted updates (gated ones included); NaN at predict-only steps.
    nis_dof : (n,) int
        Observations used (0 at predict-only steps).
    updated : (n,) bool
        The measurement was applied.
    gated : (n,) bool
        An update was attempted and rejected by the NIS gate.
    not_pd : (n,) bool
        P after the update was not positive definite and was repaired.
    cholesky_fallbacks, eigen_clips : int
        UKF square-root fallbacks (symmetrise-and-retry, eigenvalue clipping).
    diverged : bool
    divergence_step : int
        First step where divergence was detected (−1 if none).
    divergence_reason : str
    wall_time : float [s]
        Time spent in the filter loop.
    """

    x: np.ndarray
    P: np.ndarray
    innovation: np.ndarray
    innovation_var: np.ndarray
    nis: np.ndarray
    nis_dof: np.ndarray
    updated: np.ndarray
    gated: np.ndarray
    not_pd: np.ndarray
    cholesky_fallbacks: int
    eigen_clips: int
    diverged: bool
    divergence_step: int
    divergence_reason: str
    wall_time: float

    @property
    def n_gated(self) -> int:
        return int(np.count_nonzero(self.gated))

    @property
    def n_updates(self) -> int:
        return int(np.count_nonzero(self.updated))


def repair_covariance(P: np.ndarray, floor: float = 1e-12) -> np.ndarray:
    """Nearest-ish symmetric positive-definite matrix: symmetrise, clip eigenvalues at ``floor`` · λ_max."""
    P = 0.5 * (P + P.T)
    w, V = np.linalg.eigh(P)
    top = max(float(w[-1]), np.finfo(float).tiny)
    w = np.maximum(w, floor * top)
    return (V * w) @ V.T


class RobustSqrt:
    """Matrix square root U (upper, Uᵀ U = A) for the sigma points, with a counted, documented fallback.

    1. the upper Cholesky factor by LAPACK ``dpotrf`` (what filterpy's default ``scipy.linalg.cholesky`` computes);
    2. on failure: symmetrise A and retry (``fallbacks`` += 1);
    3. on failure again: clip the eigenvalues of the symmetrised A at ``floor`` · λ_max and return
       diag(√w) Vᵀ (``eigen_clips`` += 1: A was not positive definite).
    """

    def __init__(self, floor: float = 1e-12) -> None:
        self.floor = float(floor)
        self.fallbacks = 0
        self.eigen_clips = 0

    def __call__(self, A: np.ndarray) -> np.ndarray:
        U, info = dpotrf(A, lower=0, clean=1)
        if info == 0:
            return U
        self.fallbacks += 1
        A = 0.5 * (A + A.T)
        U, info = dpotrf(A, lower=0, clean=1)
        if info == 0:
            return U
        self.eigen_clips += 1
        w, V = np.linalg.eigh(A)
        top = max(float(w[-1]), np.finfo(float).tiny)
        w = np.maximum(w, self.floor * top)
        return (V * np.sqrt(w)).T


class _SigmaPoints(MerweScaledSigmaPoints):
    """filterpy's Van der Merwe points, computed without a Python loop (same points, same order)."""

    def sigma_points(self, x, P):
        n = self.n
        lambda_ = self.alpha**2 * (n + self.kappa) - n
        U = self.sqrt((lambda_ + n) * P)
        return np.concatenate([x[None, :], x + U, x - U], axis=0)


class _UKF(UnscentedKalmanFilter):
    """filterpy's UKF with the process function and the cross covariance evaluated on all sigma points at once.

    The process model is linear (:class:`tracking.models.vehicle.ProcessModel`), so the transformed sigma points are
    χ Fᵀ (+ uᵀ with a known input, passed as ``predict(u=u)``). ``cross_variance`` is filterpy's
    Σ Wc (χ − x)(Z − z̄)ᵀ with the angle-aware residual.
    """

    def set_linear_process(self, F: np.ndarray) -> None:
        self._FT = np.ascontiguousarray(F.T)

    def compute_process_sigmas(self, dt, fx=None, u=None, **fx_args):
        sigmas = self.points_fn.sigma_points(self.x, self.P)
        self.sigmas_f = sigmas @ self._FT if u is None else sigmas @ self._FT + u

    def cross_variance(self, x, z, sigmas_f, sigmas_h):
        dx = sigmas_f - x
        cached = getattr(self, "_ut_residual", None)
        if cached is not None and cached[0] is sigmas_h:
            dz = cached[1]                      # the residuals the measurement transform just computed
        else:
            dz = self.residual_z(sigmas_h, z)
        self._ut_residual = None
        return (dx.T * self.Wc) @ dz


def _angle_ut(angular: np.ndarray, owner: _UKF):
    """Unscented transform for observations with angular entries.

    Angles are averaged about the central sigma point: d = wrap(Z − Z₀), z̄ = Z₀ + Σ Wᵐ d (left unwrapped: it is
    only used through wrapped residuals), residuals r = d − Σ Wᵐ d, P = Σ Wᶜ r rᵀ + R. The residuals are handed
    to ``owner.cross_variance`` so they are not recomputed.
    """
    all_angular = bool(np.all(angular))

    def ut(sigmas, Wm, Wc, noise_cov=None, mean_fn=None, residual_fn=None):
        ref = sigmas[0]
        d = sigmas - ref
        if all_angular:
            d = np.pi - np.mod(np.pi - d, 2.0 * np.pi)
        else:
            d[:, angular] = np.pi - np.mod(np.pi - d[:, angular], 2.0 * np.pi)
        dbar = Wm @ d
        r = d - dbar
        P = (r.T * Wc) @ r
        if noise_cov is not None:
            P = P + noise_cov
        owner._ut_residual = (sigmas, r)
        return ref + dbar, P

    return ut


def _wrap(a):
    return np.pi - np.mod(np.pi - a, 2.0 * np.pi)


def gate_thresholds(probability: float | None, m: int) -> np.ndarray:
    """χ²(dof) quantiles at ``probability`` for dof = 0..m (index = dof); +inf everywhere if gating is off."""
    out = np.full(m + 1, np.inf)
    if probability is not None:
        out[1:] = chi2.ppf(probability, np.arange(1, m + 1))
    return out


def nis_divergence(nis: np.ndarray, dof: np.ndarray, window: int, probability: float) -> int:
    """First step where the NIS summed over the last ``window`` attempted updates exceeds its χ² bound, or −1.

    Parameters
    ----------
    nis : (n,)
        NIS per step (NaN where no update was attempted).
    dof : (n,) int
        Its degrees of freedom (0 where no update).
    window : int
        Attempted updates per window.
    probability : float
        Upper-tail probability of the bound: χ²(Σ dof).sf(Σ NIS) < ``probability`` flags divergence.
    """
    attempted = np.flatnonzero(dof > 0)
    if attempted.size < window:
        return -1
    s = np.concatenate([[0.0], np.cumsum(nis[attempted])])
    d = np.concatenate([[0], np.cumsum(dof[attempted])])
    win_nis = s[window:] - s[:-window]
    win_dof = d[window:] - d[:-window]
    bad = chi2.sf(win_nis, win_dof) < probability
    if not np.any(bad):
        return -1
    return int(attempted[window - 1 + int(np.argmax(bad))])


class Tracker:
    """EKF or UKF on the vehicle state with a method's (or a fusion's) observation function.

    Parameters
    ----------
    obs : ObservationFunction
        h(x) and H(x) (:func:`tracking.methods.registry.observation_function`). Any object with ``n_obs``, ``angular``
        ((m,) bool), ``any_angular``, ``h_and_jacobian(x, offset=None)`` and ``h_batch(X, offset=None)`` works (the
        robot's SIMO tracker can reuse the adapter with its own state).
    process : ProcessModel
        F, Q and dt (any object with those attributes; the state dimension is F's).
    config : FilterConfig
    x0 : (6,)
        Prior mean at the first step.
    P0 : (6, 6)
        Prior covariance (symmetric positive definite).
    """

    def __init__(self, obs: ObservationFunction, process: ProcessModel, config: FilterConfig, x0, P0) -> None:
        x0 = np.asarray(x0, dtype=float)
        P0 = np.asarray(P0, dtype=float)
        nx = self.nx = int(np.shape(process.F)[0])
        if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
            raise TrackingError(f"x0 must be a finite vector of shape ({nx},), got {x0.tolist()!r}")
        if P0.shape != (nx, nx) or not np.all(np.isfinite(P0)) or not np.allclose(P0, P0.T):
            raise TrackingError(f"P0 must be a finite symmetric ({nx}, {nx}) matrix, got shape {P0.shape}")
        if config.kind == "ukf" and not nx + config.ukf_kappa > 0:
            raise TrackingError(f"ukf_kappa must satisfy n + kappa > 0 (n = {nx}), got {config.ukf_kappa!r}")
        try:
            np.linalg.cholesky(P0)
        except np.linalg.LinAlgError:
            raise TrackingError(f"P0 must be positive definite, got eigenvalues {np.linalg.eigvalsh(P0).tolist()!r}"
                                ) from None
        self.obs = obs
        self.process = process
        self.config = config
        self.m = obs.n_obs
        self._angular = obs.angular
        self._any_angular = obs.any_angular
        self._gate = gate_thresholds(config.gate_probability, self.m)
        F, Q = process.F, process.Q
        if config.kind == "ekf":
            f = ExtendedKalmanFilter(dim_x=nx, dim_z=self.m)
            f.F, f.Q = F, Q
            self.sqrt = None
        else:
            self.sqrt = RobustSqrt(config.eig_floor)
            points = _SigmaPoints(nx, alpha=config.ukf_alpha, beta=config.ukf_beta, kappa=config.ukf_kappa,
                                  sqrt_method=self.sqrt)
            f = _UKF(dim_x=nx, dim_z=self.m, dt=process.dt, hx=None, fx=None, points=points, sqrt_fn=self.sqrt)
            f.set_linear_process(F)
            f.Q = Q
            self._ut_full = _angle_ut(self._angular, f) if self._any_angular else None
        f.x = x0.copy()
        f.P = P0.copy()
        if config.kind == "ukf":
            # filterpy draws the prior's sigma points in predict(); step 0 has no predict
            f.sigmas_f = f.points_fn.sigma_points(f.x, f.P)
        self.f = f
        self._ekf = config.kind == "ekf"
        self._eye = np.eye(nx)
        self._residual_full = self._residual_fn(self._angular)
        self._h_cache = None
        self._offset = None
        self._R = np.zeros((self.m, self.m))
        self._m1 = self.m + 1

    # --- EKF callbacks: one pass computes h and H; filterpy asks for them separately -------------------------
    def _ekf_H(self, x, mask=None):
        h, H = self.obs.h_and_jacobian(x, self._offset)
        if mask is not None:
            h, H = h[mask], H[mask]
        self._h_cache = h
        return H

    def _ekf_hx(self, x, mask=None):
        return self._h_cache

    def predict(self, u: np.ndarray | None = None) -> None:
        """filterpy's predict: x = F x (+ u, a known input), P = F P Fᵀ + Q (UKF: through the sigma points)."""
        if u is None:
            self.f.predict()
        elif self._ekf:
            self.f.B = self._eye       # filterpy's EKF adds B u; B stays 0 for runs without input
            self.f.predict(u=u)
        else:
            self.f.predict(u=u)

    @property
    def x(self) -> np.ndarray:
        return self.f.x

    @property
    def P(self) -> np.ndarray:
        return self.f.P

    def _residual_fn(self, ang: np.ndarray):
        """z − ẑ with the entries ``ang`` wrapped (np.subtract itself when none is angular: filterpy's fast path)."""
        if not ang.any():
            return np.subtract
        if ang.all():
            def residual(a, b):
                return np.pi - np.mod(np.pi - (a - b), 2.0 * np.pi)
        else:
            def residual(a, b):
                r = a - b
                r[..., ang] = _wrap(r[..., ang])
                return r
        return residual

    def update(self, z: np.ndarray, variances: np.ndarray, mask: np.ndarray | None = None,
               offset: np.ndarray | None = None) -> tuple[float, bool]:
        """Update with measurement z and R = diag(variances); ``mask`` selects the observations to use; ``offset``
        is the known previous-state offset of methods that observe the previous instant (AoA1, see
        :meth:`tracking.methods.registry.ObservationFunction.h_batch`).

        Returns
        -------
        (nis, accepted) : (float, bool)
            The NIS of the attempted update and whether it passed the gate (if not, x and P are the prior).
        """
        f = self.f
        x_prior, P_prior = f.x, f.P
        self._offset = offset
        if mask is None:
            R = self._R
            R.flat[::self._m1] = variances         # filterpy reads R within update and keeps no reference
            zz, residual = z, self._residual_full
        else:
            ang = self._angular[mask]
            zz, R, residual = z[mask], np.diag(variances[mask]), self._residual_fn(ang)
        if self._ekf:
            if mask is None:
                f.update(zz, self._ekf_H, self._ekf_hx, R=R, residual=residual)
            else:
                f.update(zz, self._ekf_H, self._ekf_hx, R=R, args=(mask,), hx_args=(mask,), residual=residual)
        else:
            rows = self.obs.h_batch(f.sigmas_f, offset)
            if mask is not None:
                rows = rows[:, mask]
            it = iter(rows)
            f.residual_z = residual
            if residual is np.subtract:
                f.update(zz, R=R, hx=lambda s: next(it))
            else:
                ut = self._ut_full if mask is None else _angle_ut(self._angular[mask], f)
                f.update(zz, R=R, UT=ut, hx=lambda s: next(it))
        y = f.y
        nis = float(y @ f.SI @ y)
        if not nis <= self._gate[zz.shape[0]]:           # also rejects a NaN NIS
            f.x, f.P = x_prior, P_prior
            return nis, False
        return nis, True


def run_filter(obs: ObservationFunction, process: ProcessModel, config: FilterConfig, x0, P0, z, variances,
               inputs=None, offsets=None) -> FilterRun:
    """Filter a whole measurement sequence: update at step 0, then predict + update at every step.

    Parameters
    ----------
    obs : ObservationFunction
    process : ProcessModel
    config : FilterConfig
    x0 : (6,)
        Prior mean at step 0.
    P0 : (6, 6)
        Prior covariance at step 0.
    z : (n, m)
        Measurements [m or rad]; NaN entries are missing (a row of NaN gives a predict-only step).
    variances : (n, m)
        σ_w² per observation, R = diag(variances); entries that are not finite and > 0 are left out too.
    inputs : (n, 6), optional
        Known additive input of the process model: the prediction to step k is F x + inputs[k] (row 0 unused).
    offsets : (n, 6), optional
        Known previous-state offsets per step for methods observing the previous instant (AoA1): with a known
        input, x_{k−1} = F⁻¹ x_k − F⁻¹ u_k (+ noise), so ``offsets[k] = F⁻¹ inputs[k]``.

    Returns
    -------
    FilterRun
    """
    z = np.asarray(z, dtype=float)
    variances = np.asarray(variances, dtype=float)
    m = obs.n_obs
    if z.ndim != 2 or z.shape[1] != m or variances.shape != z.shape:
        raise TrackingError(f"z and variances must have shape (n, {m}) for method {obs.name!r}, got {z.shape} and "
                            f"{variances.shape}")
    n = z.shape[0]
    nx = int(np.shape(process.F)[0])
    if inputs is not None:
        inputs = np.asarray(inputs, dtype=float)
        if inputs.shape != (n, nx) or not np.all(np.isfinite(inputs[1:])):
            raise TrackingError(f"inputs must be a finite array of shape ({n}, {nx}), got shape {inputs.shape}")
    if offsets is not None:
        offsets = np.asarray(offsets, dtype=float)
        if offsets.shape != (n, nx) or not np.all(np.isfinite(offsets)):
            raise TrackingError(f"offsets must be a finite array of shape ({n}, {nx}), got shape {offsets.shape}")
    tracker = Tracker(obs, process, config, x0, P0)
    usable = np.isfinite(z) & np.isfinite(variances) & (variances > 0)
    full = usable.all(axis=1)
    some = usable.any(axis=1) & ~full

    xs = np.full((n, nx), np.nan)
    Ps = np.full((n, nx, nx), np.nan)
    innov = np.full((n, m), np.nan)
    innov_var = np.full((n, m), np.nan)
    nis = np.full(n, np.nan)
    dof = np.where(full, m, usable.sum(axis=1) * some)
    updated = np.zeros(n, dtype=bool)
    gated = np.zeros(n, dtype=bool)
    not_pd = np.zeros(n, dtype=bool)
    divergence_step, reason = -1, ""
    f = tracker.f
    attempt = (full | some).tolist()
    full_l = full.tolist()
    diag = slice(None, None, m + 1)
    stopped = -1
    t0 = time.perf_counter()
    for k in range(n):
        try:
            if k:
                tracker.predict(None if inputs is None else inputs[k])
            if attempt[k]:
                off = None if offsets is None else offsets[k]
                if full_l[k]:
                    value, ok = tracker.update(z[k], variances[k], None, off)
                    innov[k] = f.y
                    innov_var[k] = f.S.ravel()[diag]
                else:
                    mask = usable[k]
                    value, ok = tracker.update(z[k], variances[k], mask, off)
                    innov[k, mask] = f.y
                    innov_var[k, mask] = np.diagonal(f.S)
                nis[k] = value
                if ok:
                    updated[k] = True
                    if dpotrf(f.P, lower=1, clean=0)[1] != 0:
                        not_pd[k] = True
                        f.P = repair_covariance(f.P, config.eig_floor)
                        if divergence_step < 0:
                            divergence_step, reason = k, "covariance P lost positive definiteness (repaired)"
                else:
                    gated[k] = True
        except (ValueError, np.linalg.LinAlgError) as exc:   # scipy's inv refuses NaN / inf
            stopped = k
            reason = f"filter failed at step {k} ({type(exc).__name__}: {exc}); filtering stopped"
            break
        xs[k] = f.x
        Ps[k] = f.P
    wall = time.perf_counter() - t0
    finite = np.isfinite(xs).all(axis=1) & np.isfinite(Ps).all(axis=(1, 2))
    if stopped < 0 and not finite.all():
        stopped = int(np.argmin(finite))
        reason = f"non-finite state or covariance from step {stopped}"
    if stopped >= 0:
        xs[stopped:], Ps[stopped:] = np.nan, np.nan
        divergence_step = stopped if divergence_step < 0 else min(divergence_step, stopped)
    clips = tracker.sqrt.eigen_clips if tracker.sqrt is not None else 0
    if clips and divergence_step < 0:
        divergence_step, reason = 0, "UKF sigma-point square root needed eigenvalue clipping (P not PD)"
    k_nis = nis_divergence(nis, dof, config.divergence_window, config.divergence_probability)
    if k_nis >= 0 and (divergence_step < 0 or k_nis < divergence_step):
        divergence_step = k_nis
        reason = (f"NIS persistently excessive: its sum over {config.divergence_window} updates exceeds the "
                  f"{1 - config.divergence_probability:.6g} quantile of chi2(sum dof)")
    return FilterRun(
        x=xs, P=Ps, innovation=innov, innovation_var=innov_var, nis=nis, nis_dof=dof, updated=updated,
        gated=gated, not_pd=not_pd,
        cholesky_fallbacks=tracker.sqrt.fallbacks if tracker.sqrt is not None else 0, eigen_clips=clips,
        diverged=divergence_step >= 0, divergence_step=divergence_step, divergence_reason=reason, wall_time=wall)
