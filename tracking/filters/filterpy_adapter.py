"""Thin adapters over filterpy's ``ExtendedKalmanFilter`` and ``UnscentedKalmanFilter`` for the VLP trackers.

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

import numpy as np

from measurement.angles import wrap_angle
from tracking.errors import TrackingError
from tracking.filters.filterpy_import import ExtendedKalmanFilter, MerweScaledSigmaPoints, UnscentedKalmanFilter
from tracking.filters.forwarding import forwarded
from tracking.filters.numerics import RobustSqrt, psd_to_rounding


class FastSigmaPoints(MerweScaledSigmaPoints):
    """filterpy's Van der Merwe points, computed without a Python loop (same points, same order)."""

    def sigma_points(self, x, P):
        n = self.n
        lambda_ = self.alpha**2 * (n + self.kappa) - n
        U = self.sqrt((lambda_ + n) * P)
        return np.concatenate([x[None, :], x + U, x - U], axis=0)


class LinearProcessUKF(UnscentedKalmanFilter):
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


def angle_unscented_transform(angular: np.ndarray, owner: LinearProcessUKF):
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
            d = wrap_angle(d)
        else:
            d[:, angular] = wrap_angle(d[:, angular])
        dbar = Wm @ d
        r = d - dbar
        P = (r.T * Wc) @ r
        if noise_cov is not None:
            P = P + noise_cov
        owner._ut_residual = (sigmas, r)
        return ref + dbar, P

    return ut


def residual_function(angular: np.ndarray):
    """z − ẑ with the entries ``angular`` wrapped (``np.subtract`` itself when none is: filterpy's fast path)."""
    if not angular.any():
        return np.subtract
    if angular.all():
        def residual(a, b):
            return wrap_angle(a - b)
    else:
        def residual(a, b):
            r = a - b
            r[..., angular] = wrap_angle(r[..., angular])
            return r
    return residual


class FilterpyAdapter:
    """What the EKF and UKF adapters share: checks of the prior, filterpy's names (``x``, ``P``, ``y``, ``S``,
    ``SI``) read through to the wrapped filterpy object ``f``, and the angle-aware residual.

    Parameters
    ----------
    obs
        Observation function: ``n_obs``, ``angular`` ((m,) bool), ``any_angular``, ``h_and_jacobian(x, offset=None)``
        and ``h_batch(X, offset=None)`` (:class:`tracking.methods.observation.ObservationFunction`, the robot's
        :class:`tracking.methods.rss.SimoObservation`, ...).
    process
        ``F`` (nx, nx), ``Q`` (nx, nx), ``dt``: any state dimension.
    config : tracking.filters.protocol.FilterConfig
    x0 : (nx,)
        Prior mean at the first step.
    P0 : (nx, nx)
        Prior covariance (symmetric positive definite, or positive semi-definite to rounding: a delayed-state prior,
        :mod:`tracking.models.delayed_state`).
    """

    def __init__(self, obs, process, config, x0, P0) -> None:
        x0 = np.asarray(x0, dtype=float)
        P0 = np.asarray(P0, dtype=float)
        nx = self.nx = int(np.shape(process.F)[0])
        if x0.shape != (nx,) or not np.all(np.isfinite(x0)):
            raise TrackingError(f"x0 must be a finite vector of shape ({nx},), got {x0.tolist()!r}")
        if P0.shape != (nx, nx) or not np.all(np.isfinite(P0)) or not np.allclose(P0, P0.T):
            raise TrackingError(f"P0 must be a finite symmetric ({nx}, {nx}) matrix, got shape {P0.shape}")
        if not psd_to_rounding(P0):
            raise TrackingError(f"P0 must be positive definite (or semi-definite to rounding), got eigenvalues "
                                f"{np.linalg.eigvalsh(P0).tolist()!r}")
        self.obs = obs
        self.process = process
        self.config = config
        self.m = obs.n_obs
        self.angular = np.asarray(obs.angular, dtype=bool)
        self.residual_full = residual_function(self.angular)
        self.sqrt = None
        self.f = self.build(x0.copy(), P0.copy())

    def build(self, x0: np.ndarray, P0: np.ndarray):
        raise NotImplementedError

    x = forwarded("f", "x", writable=True)
    P = forwarded("f", "P", writable=True)
    y = forwarded("f", "y")
    S = forwarded("f", "S")
    SI = forwarded("f", "SI")

    @property
    def cholesky_fallbacks(self) -> int:
        return self.sqrt.fallbacks if self.sqrt is not None else 0

    @property
    def eigen_clips(self) -> int:
        return self.sqrt.eigen_clips if self.sqrt is not None else 0


class FilterpyEKF(FilterpyAdapter):
    """filterpy's ``ExtendedKalmanFilter`` with (n,) shapes and one evaluation of (h, H) per update."""

    def build(self, x0, P0):
        f = ExtendedKalmanFilter(dim_x=self.nx, dim_z=self.m)
        f.F, f.Q = self.process.F, self.process.Q
        f.x, f.P = x0, P0
        self._eye = np.eye(self.nx)
        self._h_cache = None
        self._offset = None
        return f

    # one pass computes h and H; filterpy asks for them separately
    def _H(self, x, mask=None):
        h, H = self.obs.h_and_jacobian(x, self._offset)
        if mask is not None:
            h, H = h[mask], H[mask]
        self._h_cache = h
        return H

    def _hx(self, x, mask=None):
        return self._h_cache

    def predict(self, u=None) -> None:
        """x = F x (+ u, a known input), P = F P Fᵀ + Q."""
        if u is None:
            self.f.predict()
        else:
            self.f.B = self._eye       # filterpy's EKF adds B u; B stays 0 for runs without input
            self.f.predict(u=u)

    def update(self, z, R=None, mask=None, offset=None) -> None:
        """filterpy's update with z, R restricted to ``mask`` (the observations used); ``offset`` is the known
        previous-state offset of methods observing the previous instant (AoA1)."""
        self._offset = offset
        if mask is None:
            self.f.update(z, self._H, self._hx, R=R, residual=self.residual_full)
        else:
            self.f.update(z, self._H, self._hx, R=R, args=(mask,), hx_args=(mask,),
                          residual=residual_function(self.angular[mask]))


class FilterpyUKF(FilterpyAdapter):
    """filterpy's ``UnscentedKalmanFilter`` with a linear process on all sigma points at once, angle-aware unscented
    transform, and the counted robust square root (module docstring)."""

    def build(self, x0, P0):
        c = self.config
        if not self.nx + c.ukf_kappa > 0:
            raise TrackingError(f"ukf_kappa must satisfy n + kappa > 0 (n = {self.nx}), got {c.ukf_kappa!r}")
        self.sqrt = RobustSqrt(c.eig_floor)
        points = FastSigmaPoints(self.nx, alpha=c.ukf_alpha, beta=c.ukf_beta, kappa=c.ukf_kappa,
                                 sqrt_method=self.sqrt)
        f = LinearProcessUKF(dim_x=self.nx, dim_z=self.m, dt=self.process.dt, hx=None, fx=None, points=points,
                             sqrt_fn=self.sqrt)
        f.set_linear_process(self.process.F)
        f.Q = self.process.Q
        self._ut_full = angle_unscented_transform(self.angular, f) if self.angular.any() else None
        f.x, f.P = x0, P0
        # filterpy draws the prior's sigma points in predict(); step 0 has no predict
        f.sigmas_f = f.points_fn.sigma_points(f.x, f.P)
        return f

    def predict(self, u=None) -> None:
        """The sigma points through x = F x (+ u)."""
        if u is None:
            self.f.predict()
        else:
            self.f.predict(u=u)

    def update(self, z, R=None, mask=None, offset=None) -> None:
        """filterpy's update with z, R restricted to ``mask``; ``offset`` as for :class:`FilterpyEKF`."""
        f = self.f
        rows = self.obs.h_batch(f.sigmas_f, offset)
        if mask is None:
            residual = self.residual_full
        else:
            rows = rows[:, mask]
            residual = residual_function(self.angular[mask])
        it = iter(rows)
        f.residual_z = residual
        if residual is np.subtract:
            f.update(z, R=R, hx=lambda s: next(it))
        else:
            ut = self._ut_full if mask is None else angle_unscented_transform(self.angular[mask], f)
            f.update(z, R=R, UT=ut, hx=lambda s: next(it))
