"""EKF, IEKF and UKF on stacks of B runs: numpy over a leading run axis, the algebra of filterpy.

The one filter loop (:func:`tracking.filters.loop.run_filters`) keeps the state of every run in stacks, x (B, nx)
and P (B, nx, nx), and advances a subset of runs (``rows``: an index array, or ``slice(None)`` for all of them)
per call; a single run is a stack of one. Each class reproduces, run by run, the algebra of the filterpy adapters
of :mod:`tracking.filters.filterpy_adapter` and :mod:`tracking.filters.iterated` — the same equations in the same
order, on stacks (``np.matmul``, ``np.linalg.inv`` / ``cholesky`` on (r, n, n) stacks); only the rounding of the
BLAS kernels differs (≈ 1e-16 relative, amplified by the condition number of P), which
``tests/tracking/test_batched.py`` bounds at 1e-9 over whole studies against a per-run filterpy reference (1e-8
for a UKF after a forced re-initiation, whose inflated prior leaves cond(P) ≈ 1e8). Every product is one per run
(stacked ``matmul``, never one BLAS call across runs), so a run's numbers do not depend on the other runs of its
stack, bit for bit:

* **EKF** (filterpy ``ExtendedKalmanFilter``): x⁻ = F x (+ u), P⁻ = F P Fᵀ + Q; S = H P Hᵀ + R,
  K = P Hᵀ S⁻¹, x⁺ = x + K y, P⁺ = (I − K H) P (I − K H)ᵀ + K R Kᵀ (Joseph form), y = z − h(x) with angles
  wrapped;
* **IEKF** (:mod:`tracking.filters.iterated`): the EKF's prediction; the update iterates the Gauss-Newton step
  x_{i+1} = x⁻ + K_i (z − h(x_i) − H_i (x⁻ − x_i)) per run until it is below ``IEKF_TOLERANCE`` prior standard
  deviations (at most ``IEKF_ITERATIONS``), then the Joseph form at the last iterate;
* **UKF** (filterpy ``UnscentedKalmanFilter`` with ``MerweScaledSigmaPoints``, the same weights): sigma points
  χ = [x, x + Uᵢ, x − Uᵢ] with Uᵀ U = (λ + n) P (upper Cholesky factor; on failure the counted fallbacks of
  :class:`tracking.filters.numerics.RobustSqrt`, run by run); the linear process χ Fᵀ (+ u); the prior's sigma
  points redrawn after the prediction; the angle-aware unscented transform about the central point
  (:func:`tracking.filters.filterpy_adapter.angle_unscented_transform`); x⁺ = x + K y, P⁺ = P − K S Kᵀ.

A model that declares its sparsity — an observation's ``jacobian_columns``, a process's ``copies`` (AoA1's delayed
state, 9 of 66 Jacobian columns and 60 copy rows) — has the same equations evaluated on the nonzero blocks
(:mod:`tracking.filters.structure`; equal to rounding); without a declaration the products are the dense ones.

R is per run and step: the observations' variances (r, q) (R diagonal) or full matrices (r, q, q) (AoA1's
correlated α̂ and d̂_tr). A prior may be positive semi-definite to rounding (a delayed-state prior,
:mod:`tracking.models.delayed_state`).

A step where a run's linear algebra fails (a non-finite or singular S, an observation kernel that refuses the
state) is reported for the failing runs with the exception (``failed``), and the loop stops those runs.

The stack interface the loop uses (:class:`StackFilter`; a user's per-run filter is wrapped into it by
:class:`tracking.filters.per_run.PerRunStack`): ``x``, ``P``, ``cholesky_fallbacks``, ``eigen_clips`` (B,),
``predict(rows, u)``, ``update(rows, z, R, cols, offsets)`` → :class:`Update` (computed, not applied) and
``set_state(rows, x, P)``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

from measurement.angles import wrap_angle
from tracking.errors import TrackingError
from tracking.filters.filterpy_import import MerweScaledSigmaPoints
from tracking.filters.iterated import IEKF_ITERATIONS, IEKF_TOLERANCE
from tracking.filters.numerics import RobustSqrt, psd_to_rounding
from tracking.filters.structure import CopyPredict, as_slice, column_observer, jacobian_columns, joseph_columns

ALL = slice(None)
"""``rows`` selecting every run of a stack (basic slicing: views, no index arrays)."""


def as_index(rows, B: int) -> np.ndarray:
    """``rows`` as an index array (``ALL`` → 0..B−1; a list of run indices → its array)."""
    if isinstance(rows, slice):
        return np.arange(B)
    rows = np.asarray(rows)
    return np.flatnonzero(rows) if rows.dtype == bool else rows.astype(np.intp, copy=False)


def observe_each(obs, X: np.ndarray, offsets) -> tuple[np.ndarray, np.ndarray]:
    """(h (r, m), H (r, m, nx)) by the single-state ``obs.h_and_jacobian``, state by state."""
    if X.shape[0] == 1:
        h, H = obs.h_and_jacobian(X[0], None if offsets is None else offsets[0])
        return h[None], H[None]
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
    """The checks of the prior, run by run (those of :class:`tracking.filters.filterpy_adapter.FilterpyAdapter`)."""
    B = x0.shape[0]
    if x0.shape != (B, nx) or not np.all(np.isfinite(x0)):
        raise TrackingError(f"x0 must be a finite array of shape (B, {nx}), got shape {x0.shape}")
    if P0.shape != (B, nx, nx) or not np.all(np.isfinite(P0)) or not np.allclose(P0, np.swapaxes(P0, 1, 2)):
        raise TrackingError(f"P0 must be a finite symmetric (B, {nx}, {nx}) stack, got shape {P0.shape}")
    try:
        np.linalg.cholesky(P0)
        return
    except np.linalg.LinAlgError:
        pass
    for b in range(B):
        if b and np.array_equal(P0[b], P0[b - 1]):
            continue                        # the runs of a study share their prior covariance: one verdict
        if not psd_to_rounding(P0[b]):
            raise TrackingError(f"P0 of run {b} must be positive definite (or semi-definite to rounding), got "
                                f"eigenvalues {np.linalg.eigvalsh(P0[b]).tolist()!r}")


def add_noise(S: np.ndarray, R: np.ndarray) -> np.ndarray:
    """S + R in place, S a C-contiguous (r, q, q) stack, R (r, q) variances (diagonal) or (r, q, q) matrices."""
    if R.ndim == 2:
        q = R.shape[1]
        S.reshape(S.shape[0], q * q)[:, ::q + 1] += R        # the diagonal as a strided view
    else:
        S += R
    return S


def inverse(S: np.ndarray, failed: dict) -> np.ndarray:
    """S⁻¹ of a stack; where the stack cannot be inverted, per run as filterpy (scipy's ``inv``, which refuses NaN
    and inf), the runs that fail entered in ``failed`` (row position → exception). An S that numpy inverts but
    scipy refuses (non-finite, singular) gives a NaN NIS, and the loop stops that run as scipy would."""
    try:
        return np.linalg.inv(S)
    except np.linalg.LinAlgError:
        pass
    SI = np.full_like(S, np.nan)
    for i in range(S.shape[0]):        # the stack's routine per run (a run's numbers do not depend on the others)
        try:
            SI[i] = np.linalg.inv(S[i])
        except np.linalg.LinAlgError:
            try:
                SI[i] = scipy.linalg.inv(S[i])
            except (ValueError, np.linalg.LinAlgError) as exc:
                failed[i] = exc
    return SI


def joseph(P: np.ndarray, K: np.ndarray, H: np.ndarray, R: np.ndarray, eye: np.ndarray) -> np.ndarray:
    """(I − K H) P (I − K H)ᵀ + K R Kᵀ on stacks (R variances (r, q) or matrices (r, q, q))."""
    I_KH = eye - K @ H
    KR = K * R[:, None, :] if R.ndim == 2 else K @ R
    return (I_KH @ P) @ I_KH.swapaxes(1, 2) + KR @ K.swapaxes(1, 2)


class Update(NamedTuple):
    """A measurement update of r runs, not yet applied (the loop applies it to the runs its gate accepts).

    Attributes
    ----------
    y : (r, q)
        Innovations (angles wrapped).
    S : (r, q, q)
        Their covariances.
    SI : (r, q, q)
        S⁻¹.
    x : (r, nx)
        Posterior means.
    P : (r, nx, nx)
        Posterior covariances.
    failed : dict
        Row position → the exception the per-run filter raises there (those rows' other entries are meaningless).
    """

    y: np.ndarray
    S: np.ndarray
    SI: np.ndarray
    x: np.ndarray
    P: np.ndarray
    failed: dict


class StackFilter:
    """What the EKF, IEKF and UKF on stacks share: the stacks ``x`` (B, nx), ``P`` (B, nx, nx), the process, the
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
        self.eye = np.eye(nx)
        self.angular = np.asarray(obs.angular, dtype=bool)
        self.any_angular = bool(self.angular.any())
        # the angular observations as a slice when they are consecutive (a view, not a masked copy)
        self.angular_index = as_slice(np.flatnonzero(self.angular)) if 0 < self.angular.sum() < self.angular.size \
            else None
        batch = getattr(obs, "h_and_jacobian_batch", None)
        self.observe = batch if batch is not None else (lambda X, offsets: observe_each(obs, X, offsets))
        # declared sparsity (tracking.filters.structure): H's nonzero columns, F's copy rows
        self.columns = jacobian_columns(obs, nx)
        if self.columns is not None:
            self.observe = column_observer(obs, self.columns)
        copies = getattr(process, "copies", None)
        self.copy_predict = None if copies is None else CopyPredict(self.F, self.Q, *copies)
        self.x, self.P = x0, P0
        self.cholesky_fallbacks = np.zeros(self.B, dtype=int)
        self.eigen_clips = np.zeros(self.B, dtype=int)

    def residual(self, d: np.ndarray, cols) -> np.ndarray:
        """d (…, q) with its angular entries (of the observations ``cols``, None: all) wrapped to (−π, π]."""
        if cols is None:
            if self.angular_index is not None:
                d[..., self.angular_index] = wrap_angle(d[..., self.angular_index])
                return d
            return wrap_columns(d, self.angular) if self.any_angular else d
        angular = self.angular[cols]
        return wrap_columns(d, angular) if angular.any() else d

    def set_state(self, rows, x: np.ndarray, P: np.ndarray) -> None:
        """x[rows], P[rows] = x, P (an accepted update, the gate's restored prior, a re-initiation); every run's
        new stacks in arrays of their own (an update's posterior) are adopted instead of copied."""
        if (isinstance(rows, slice) and rows == ALL and x.shape == self.x.shape and P.shape == self.P.shape
                and x.dtype == P.dtype == float and x.flags.owndata and P.flags.owndata
                and x.flags.c_contiguous and P.flags.c_contiguous and x.flags.writeable and P.flags.writeable):
            self.x, self.P = x, P
            return
        self.x[rows], self.P[rows] = x, P

class StackEKF(StackFilter):
    """filterpy's ``ExtendedKalmanFilter`` on stacks (module docstring)."""

    def predict(self, rows, u=None) -> dict:
        """x = F x (+ u (r, nx)), P = F P Fᵀ + Q for the runs ``rows``; returns the runs that failed (none: {})."""
        if self.copy_predict is not None:
            x, P = self.copy_predict(self.x[rows], self.P[rows], u)
            if isinstance(rows, slice) and rows == ALL:
                self.x, self.P = x, P                # new arrays of the stacks' shape: no copy into the old ones
            else:
                self.x[rows], self.P[rows] = x, P
            return {}
        x = (self.x[rows][:, None, :] @ self.FT)[:, 0]       # one (1, n) product per run: no cross-run BLAS
        if u is not None:
            x = x + u
        self.x[rows] = x
        self.P[rows] = (self.F @ self.P[rows]) @ self.FT + self.Q
        return {}

    def posterior(self, P: np.ndarray, K: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
        """The Joseph form; H (r, q, nx), or its declared columns (r, q, c) (:mod:`tracking.filters.structure`)."""
        if self.columns is None:
            return joseph(P, K, H, R, self.eye)
        return joseph_columns(P, K, H, self.columns, R)

    def gain_terms(self, PC: np.ndarray, H: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P Hᵀ, S = H P Hᵀ + R) from PC = P (r, nx, nx) and H (r, q, nx), or, with declared columns c,
        PC = P[:, :, c] and H_c (r, q, c)."""
        PHT = PC @ H.swapaxes(1, 2)
        return PHT, add_noise(H @ (PHT if self.columns is None else PHT[:, self.columns]), R)

    def on_columns(self, d: np.ndarray) -> np.ndarray:
        """A state-space stack (r, nx) on the columns H acts on (all, or the declared ones)."""
        return d if self.columns is None else d[:, self.columns]

    def update(self, rows, z: np.ndarray, R: np.ndarray, cols, offsets=None):
        """Measurement update of the runs ``rows`` with z (r, q) and R (variances (r, q) or matrices (r, q, q)) on
        the observations ``cols`` ((q,) indices, or None for all).

        Returns
        -------
        Update
            The posterior of each run, not applied: the stacks are left unchanged.
        """
        x, P = self.x[rows], self.P[rows]
        h, H = self.observe(x, offsets)
        if cols is not None:
            h, H = h[:, cols], H[:, cols]
        PHT, S = self.gain_terms(P if self.columns is None else P[:, :, self.columns], H, R)
        failed: dict[int, Exception] = {}
        SI = inverse(S, failed)
        K = PHT @ SI
        y = self.residual(z - h, cols)
        x_new = x + (K @ y[:, :, None])[:, :, 0]
        return Update(y, S, SI, x_new, self.posterior(P, K, H, R), failed)


class StackIEKF(StackEKF):
    """The iterated EKF of :mod:`tracking.filters.iterated` on stacks (module docstring): each run iterates until
    its own step is small, the runs not yet converged together."""

    def update(self, rows, z: np.ndarray, R: np.ndarray, cols, offsets=None):
        """As :meth:`StackEKF.update`, by the Gauss-Newton iteration; y and S are linearised at the last iterate."""
        x_prior, P = self.x[rows], self.P[rows]
        r = x_prior.shape[0]
        scale = np.sqrt(np.maximum(np.diagonal(P, axis1=1, axis2=2), np.finfo(float).tiny))
        tol = IEKF_TOLERANCE * scale
        xi = x_prior.copy()
        todo = np.arange(r)
        failed: dict[int, Exception] = {}
        c = self.columns
        PC = P if c is None else P[:, :, c]
        xc_prior = self.on_columns(x_prior)
        # with declared columns the iterate moves by P[:, c] (H_cᵀ S⁻¹ y) and S = H_c (P[c, c] H_cᵀ) + R: no
        # n × q product per iteration, P Hᵀ once for the gain at the last iterate
        PCC = None if c is None else PC[:, c, :]

        def linearise(at, X):
            h, H = self.observe(X, None if offsets is None else offsets[at])
            if cols is not None:
                h, H = h[:, cols], H[:, cols]
            if PCC is None:
                G, S = self.gain_terms(PC[at], H, R[at])
            else:
                G = H.swapaxes(1, 2)
                S = add_noise(H @ (PCC[at] @ G), R[at])
            dz = z[at] - h
            y = self.residual(dz, cols) - (H @ (xc_prior[at] - self.on_columns(X))[:, :, None])[:, :, 0]
            return H, G, S, y

        def move(at, G, step):
            """P Hᵀ S⁻¹ y from G = P Hᵀ, or from G = H_cᵀ (declared columns)."""
            return (G @ step)[:, :, 0] if PCC is None else (PC[at] @ (G @ step))[:, :, 0]

        for _ in range(IEKF_ITERATIONS):
            at = ALL if todo.size == r else todo          # every run still iterating: views, no gathers
            X = xi[at]
            H, G, S, y = linearise(at, X)
            try:
                step = np.linalg.solve(S, y[:, :, None])
            except np.linalg.LinAlgError:
                step = np.full(y.shape + (1,), np.nan)
                for i in range(todo.size):      # the stack's routine per run, then cho_factor's refusal
                    try:
                        step[i] = np.linalg.solve(S[i], y[i][:, None])
                    except np.linalg.LinAlgError:
                        try:
                            scipy.linalg.cho_factor(S[i])
                            raise np.linalg.LinAlgError("singular innovation covariance S")
                        except (ValueError, np.linalg.LinAlgError) as exc:
                            failed[int(todo[i])] = exc
            x_new = x_prior[at] + move(at, G, step)
            done = (np.abs(x_new - X) <= tol[at]).all(axis=1)
            xi[at] = x_new
            todo = todo[~done] if not failed else todo[~done & ~np.isin(todo, list(failed))]
            if not todo.size:
                break
        H, G, S, y = linearise(ALL, xi)
        SI = inverse(S, failed)
        K = (G if PCC is None else PC @ G) @ SI
        x_new = x_prior + (K @ y[:, :, None])[:, :, 0]
        return Update(y, S, SI, x_new, self.posterior(P, K, H, R), failed)


class StackUKF(StackFilter):
    """filterpy's ``UnscentedKalmanFilter`` with Van der Merwe points on stacks (module docstring)."""

    def __init__(self, obs, process, config, x0, P0) -> None:
        super().__init__(obs, process, config, x0, P0)
        n = self.nx
        if not n + config.ukf_kappa > 0:
            raise TrackingError(f"ukf_kappa must satisfy n + kappa > 0 (n = {n}), got {config.ukf_kappa!r}")
        points = MerweScaledSigmaPoints(n, alpha=config.ukf_alpha, beta=config.ukf_beta, kappa=config.ukf_kappa)
        self.Wm, self.Wc = points.Wm, points.Wc
        self.Wc_col = self.Wc[None, :, None]
        lambda_ = config.ukf_alpha**2 * (n + config.ukf_kappa) - n
        self.scale = lambda_ + n                    # as filterpy forms it
        self.sqrts = [RobustSqrt(config.eig_floor) for _ in range(self.B)]
        self.sigmas_f = np.empty((self.B, 2 * n + 1, n))
        failed = self.sigma_points(ALL, self.x, self.P)
        if failed:
            raise next(iter(failed.values()))

    def sigma_points(self, rows, x: np.ndarray, P: np.ndarray) -> dict:
        """``sigmas_f[rows]`` = [x, x + Uᵢ, x − Uᵢ], Uᵀ U = (λ + n) P (upper factor; RobustSqrt run by run when
        a factorisation of the stack fails). Returns {row position: exception} of runs whose square root raised."""
        A = self.scale * P
        failed: dict[int, Exception] = {}
        try:
            U = np.swapaxes(np.linalg.cholesky(A.swapaxes(1, 2)), 1, 2)   # upper triangle of A, as dpotrf
        except np.linalg.LinAlgError:
            rows = as_index(rows, self.B)
            U = np.full_like(A, np.nan)
            for i, b in enumerate(rows):
                try:                            # the stack's factorisation, run by run, then the fallbacks
                    U[i] = np.linalg.cholesky(A[i].T).T
                    continue
                except np.linalg.LinAlgError:
                    pass
                try:
                    U[i] = self.sqrts[b](A[i])
                except (ValueError, np.linalg.LinAlgError) as exc:
                    failed[i] = exc
            self.cholesky_fallbacks[rows] = [self.sqrts[b].fallbacks for b in rows]
            self.eigen_clips[rows] = [self.sqrts[b].eigen_clips for b in rows]
        xc = x[:, None, :]
        self.sigmas_f[rows] = np.concatenate([xc, xc + U, xc - U], axis=1)
        return failed

    def predict(self, rows, u=None) -> dict:
        """The sigma points through x = F x (+ u); unscented mean and covariance + Q; sigma points redrawn.
        Returns {row position: exception} of runs that failed (their state is left unchanged)."""
        failed = self.sigma_points(rows, self.x[rows], self.P[rows])
        pos = None
        if failed:
            ok = np.ones(self.x[rows].shape[0], dtype=bool)
            ok[list(failed)] = False
            pos = np.flatnonzero(ok)
            rows, u = as_index(rows, self.B)[ok], (None if u is None else u[ok])
        sig = self.sigmas_f[rows] @ self.FT
        if u is not None:
            sig = sig + u[:, None, :]
        x = np.matmul(self.Wm, sig)
        d = sig - x[:, None, :]
        P = d.swapaxes(1, 2) @ (d * self.Wc_col) + self.Q
        self.x[rows], self.P[rows] = x, P
        again = self.sigma_points(rows, x, P)
        if again:
            failed.update({int(i if pos is None else pos[i]): exc for i, exc in again.items()})
        return failed

    def update(self, rows, z: np.ndarray, R: np.ndarray, cols, offsets=None):
        """As :meth:`StackEKF.update`, by the unscented transform of the prior's sigma points."""
        sig = self.sigmas_f[rows]
        r, ns, n = sig.shape
        if offsets is None:
            hz = self.obs.h_batch(sig.reshape(r * ns, n))
        else:
            hz = self.obs.h_batch(sig.reshape(r * ns, n), np.repeat(offsets, ns, axis=0))
        hz = hz.reshape(r, ns, -1)
        angular = self.angular
        any_angular = self.any_angular
        if cols is not None:
            hz, angular = hz[:, :, cols], angular[cols]
            any_angular = bool(angular.any())
        Wm = self.Wm
        if any_angular:
            ref = hz[:, 0, :]
            d = wrap_columns(hz - ref[:, None, :], angular)
            dbar = np.matmul(Wm, d)
            res = d - dbar[:, None, :]
            zp = ref + dbar
        else:
            zp = np.matmul(Wm, hz)
            res = hz - zp[:, None, :]
        S = add_noise(res.swapaxes(1, 2) @ (res * self.Wc_col), R)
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
        Pxz = np.swapaxes(dx * self.Wc_col, 1, 2) @ res
        K = Pxz @ SI
        y = self.residual(z - zp, cols)
        x_new = x + (K @ y[:, :, None])[:, :, 0]
        P_new = self.P[rows] - K @ (S @ K.swapaxes(1, 2))
        return Update(y, S, SI, x_new, P_new, failed)
