"""Track initiation and re-initiation: the iterated (Gauss-Newton) update of the prior with the step's measurement,
started from the prior and from the two-step position fix (000 Fig. 2) of the measured parameters.

:class:`FixInitiator` is the initiator hook of :func:`tracking.filters.loop.run_filters` for the vehicle methods.
When it initiates (the rule below), the new state is the maximum a posteriori estimate of the prior N(x⁻, P_b)
and the step's measurement z ~ N(h(x), R) (the usable observations, R = diag(σ_w²)), found by Gauss-Newton: the
iterated EKF update (Bell & Cathey, IEEE TAC 38(2), 1993)::

    x_{i+1} = x⁻ + K_i (z − h(x_i) − H_i (x⁻ − x_i)),   K_i = P_b H_iᵀ (H_i P_b H_iᵀ + R)⁻¹,   H_i = ∂h/∂x (x_i),
    P⁺ = (I − K H) P_b (I − K H)ᵀ + K R Kᵀ   at the last iterate,

(angle residuals wrapped), which relinearises h at the estimate instead of at the prior point and is the
Bayesian update whenever h is linear over the posterior's spread. Least squares can have local minima (close to
the receivers the ranges' least squares has a second minimum a metre away, and a wide prior may lie nearer to
it), so the iterations are started from x⁻ and from the state that each member's position fix gives with the
prior: the member's fix P̂ with covariance C = F(P̂)⁻¹ (:func:`measurement.estimators.position_fix`, the
two-step estimator of :mod:`tracking.filters.loose`, started from 000's geometric guess and from the prior's
parameters), combined with the prior by the same Gauss-Newton in parameter space (:func:`iterated_fix_update`,
P(x) the method's state → parameter map, linear in x11, y11, nonlinear only through ψ). The run with the smallest
MAP cost J = (x − x⁻)ᵀ P_b⁻¹ (x − x⁻) + r(x)ᵀ R⁻¹ r(x) wins. The fix is only a starting point, not a
measurement: its linearised covariance F(P̂)⁻¹ is consistent where the fix is nearly linear (AoA2 with the lens QRX
of 000 ref. [9]; ``tests/tracking/test_initiation.py``), but not for AoA1 in ``join``, whose one-step fix has
metres of range error (a 1 cm parallax baseline) with a CRLB at P̂ that claims decimetres.

Except after a divergence, the update is refused when the measurement is inconsistent with the prior even at the
MAP, J > the gate quantile of χ²(m) (for a linear h, J is the NIS of the Kalman update): the step then goes to
the filter's own update and its χ² gate (an outlier at a track's start is gated, not initiated from).

When (the rule)
---------------
* **a track starts** or **after a gap** (steps without an accepted update): the prior is useless *for a Kalman
  update* when the measurement function is no longer linear over it. The EKF predicts the measurement by
  h(x⁻) + H e for a state error e ~ N(0, P⁻); the neglected second-order term of observation j is
  q_j = ½ eᵀ A_j e (A_j = ∇²h_j), whose mean and variance over the prior are (Gaussian quadratic forms)

      b_j = E q_j = ½ tr(A_j P⁻),     v_j = Var q_j = ½ tr((A_j P⁻)²)

  (the mean and the extra innovation variance of the second-order EKF, Bar-Shalom et al. 2001, Ch. 10). With
  P⁻ = S Sᵀ (S = V √Λ, the eigen-decomposition) both follow from the matrix M_j = Sᵀ A_j S, b_j = ½ tr M_j and
  v_j = ½ ‖M_j‖²_F, whose entries are central differences of h at the prior's own scale:
  M_ii = h(x + s_i) − 2 h(x) + h(x − s_i) and M_il = ¼ (h(x + s_i + s_l) − h(x + s_i − s_l) − h(x − s_i + s_l)
  + h(x − s_i − s_l)) (exact for a quadratic h; one batched call of ``h_batch`` on 2 n_x² + 1 points). The track
  is initiated from the fix when the RMS of the second-order term exceeds the measurement's noise,
  η = max_j √(b_j² + v_j) / σ_w,j > 1: the innovation is then dominated by the linearisation, and a single update
  at the prior point is not the Bayesian one. The spread v_j matters as much as the mean: a bearing
  θ = atan2(Δy, Δx) is harmonic in the TX position (∇²θ = 0), so with an isotropic positional prior of σ its
  b_j vanishes, while its second-order error has RMS σ²/r² at range r (the Hessian's eigenvalues are ±1/r²).
  With 000 Table I and the lens QRX of 000 ref. [9] (σ_θ ≈ 65 µrad at 5 m), the default 10 cm prior gives
  4e-4 rad, six σ_θ: the mean alone (η ≈ 0.9) let the EKF and UKF update at the prior point, and two of four
  matched ``platoon`` runs had their first updates gated and diverged. A well-tracked filter has η ≪ 1
  (10 cm of lateral prior at 10 m gives ≈ 0.5 mm on a range); η grows with the gap as σ², so short gaps
  (dropouts, a gated outlier) do not re-initiate. The prior is kept in the iterated update (P_b = P⁻): nothing
  is thrown away, the result is the posterior without the linearisation error.
  Why not the fix alone: the first lens QRX version initiated from the fix (prior + fix) only when one was
  accepted; in matched ``join`` AoA1 runs whose metre-off fix the prior's gate refused, the EKF then updated at the
  prior point (η ≈ 3.5) and ended with NEES ≈ 80.
* **after the divergence test fired** (``forced``): the prior is wrong, not merely wide; P_b = P⁻ + diag(s²)
  with s = ``divergence_sigma`` (by default ten times the initial σ of the study), so that the measurement
  decides the observed directions; no gate.

A step where no member has a complete observation set (or every fix fails) starts from x⁻ alone. The known
previous-state offsets of AoA1 in matched studies (:func:`tracking.filters.loop.run_filters`'s ``offsets``) enter
h (``offsets`` of :class:`FixInitiator`); they are not applied to the fix's parameter map (as in
:mod:`tracking.filters.loose`), which only gives a starting point.
"""

from __future__ import annotations

import numpy as np

from measurement.angles import wrap_angle
from measurement.errors import MeasurementError
from measurement.estimators import position_fix
from tracking.errors import TrackingError
from tracking.filters.numerics import gate_thresholds

MAX_LINEARISATION_ERROR = 1.0
"""Initiate from the fix when the RMS second-order (linearisation) error over the prior exceeds this many σ_w
(module docstring)."""


COST_MARGIN = 1e-9
"""Relative decrease of the MAP cost that makes an iterate (or a start) better than the best so far
(:func:`iterated_update`): far above rounding of the cost, far below any decrease that matters."""


def iterated_fix_update(x, P_b, fixes, iterations: int = 20, tol: float = 1e-10):
    """MAP state of the prior N(x, P_b) and the fixes (module docstring), by Gauss-Newton.

    Parameters
    ----------
    x : (nx,)
    P_b : (nx, nx)
    fixes : sequence of (parameters, P_hat (p,), C (p, p))
        ``parameters(X (1, nx)) -> (P (1, p), ∂P/∂x (1, p, nx))`` and the fix with its covariance.

    Returns
    -------
    (x (nx,), P (nx, nx))
    """
    x_prior = np.asarray(x, dtype=float)
    P_b = np.asarray(P_b, dtype=float)
    z = np.concatenate([f[1] for f in fixes])
    sizes = [f[2].shape[0] for f in fixes]
    C = np.zeros((z.size, z.size))
    a = 0
    for (_, _, Cj), p in zip(fixes, sizes):
        C[a:a + p, a:a + p] = Cj
        a += p
    xi = x_prior.copy()
    for _ in range(iterations):
        hs, Hs = zip(*(f[0](xi[None, :]) for f in fixes))
        h = np.concatenate([v[0] for v in hs])
        H = np.concatenate([v[0] for v in Hs], axis=0)
        S = H @ P_b @ H.T + C
        K = np.linalg.solve(S, H @ P_b).T
        x_new = x_prior + K @ (z - h - H @ (x_prior - xi))
        done = np.max(np.abs(x_new - xi)) <= tol * (1.0 + np.max(np.abs(xi)))
        xi = x_new
        if done:
            break
    hs, Hs = zip(*(f[0](xi[None, :]) for f in fixes))
    H = np.concatenate([v[0] for v in Hs], axis=0)
    K = np.linalg.solve(H @ P_b @ H.T + C, H @ P_b).T
    A = np.eye(xi.size) - K @ H
    P = A @ P_b @ A.T + K @ C @ K.T
    return xi, 0.5 * (P + P.T)


def iterated_update(obs, x_prior, P_b, z, variances, usable, offset=None, x_start=None, iterations: int = 30,
                     tol: float = 1e-10):
    """MAP state of the prior N(x⁻, P_b) and the usable observations of z (module docstring), by Gauss-Newton.

    Parameters
    ----------
    obs
        ``h_and_jacobian(x, offset) -> (h (m,), H (m, nx))`` and ``angular`` ((m,) bool).
    x_prior : (nx,)
    P_b : (nx, nx)
    z, variances : (m,)
        Measurement and σ_w²; only ``usable`` entries are used.
    usable : (m,) bool
    offset : (nx,), optional
        Known previous-state offset (AoA1).
    x_start : (nx,), optional
        First iterate (default x⁻).

    An iterate replaces the best one only if its cost is lower by more than :data:`COST_MARGIN` (relative): near
    the optimum Gauss-Newton iterates wander by rounding (~1e-9 m here) at costs equal to ~1e-13, and picking the
    lowest of such near-ties would make the result jump by that wander for inputs equal to rounding (the batched
    and per-run filter paths).

    Returns
    -------
    (x (nx,), P (nx, nx), J float)
        The iterate of smallest MAP cost J = (x − x⁻)ᵀ P_b⁻¹ (x − x⁻) + rᵀ R⁻¹ r, its covariance (Joseph form at
        that iterate) and J.
    """
    x_prior = np.asarray(x_prior, dtype=float)
    P_b = np.asarray(P_b, dtype=float)
    use = np.asarray(usable, dtype=bool)
    zz = np.asarray(z, dtype=float)[use]
    var = np.asarray(variances, dtype=float)[use]
    ang = np.asarray(obs.angular, dtype=bool)[use]
    Pinv = np.linalg.inv(P_b)

    def linearise(x):
        h, H = obs.h_and_jacobian(x, offset)
        r = zz - h[use]
        r[ang] = wrap_angle(r[ang])
        dx = x - x_prior
        return r, H[use], float(dx @ Pinv @ dx + np.sum(r * r / var))

    xi = x_prior.copy() if x_start is None else np.asarray(x_start, dtype=float).copy()
    r, H, cost = linearise(xi)
    best = (xi, r, H, cost)
    for _ in range(iterations):
        S = H @ P_b @ H.T + np.diag(var)
        K = np.linalg.solve(S, H @ P_b).T
        x_new = x_prior + K @ (r - H @ (x_prior - xi))
        done = np.max(np.abs(x_new - xi)) <= tol * (1.0 + np.max(np.abs(xi)))
        xi = x_new
        r, H, cost = linearise(xi)
        if cost < best[3] - COST_MARGIN * (1.0 + best[3]):
            best = (xi, r, H, cost)
        if done:
            break
    xi, _, H, cost = best
    K = np.linalg.solve(H @ P_b @ H.T + np.diag(var), H @ P_b).T
    A = np.eye(xi.size) - K @ H
    P = A @ P_b @ A.T + (K * var) @ K.T
    return xi, 0.5 * (P + P.T), cost


def second_order_moments(obs, x, P, offset=None) -> tuple[np.ndarray, np.ndarray]:
    """Mean b_j = ½ tr(A_j P) and variance v_j = ½ tr((A_j P)²) of the second-order term ½ eᵀ A_j e, e ~ N(0, P).

    A_j = ∇²h_j at ``x``, by central differences of ``obs.h_batch`` at the scale of P (module docstring; exact for
    a quadratic h), angular differences wrapped.

    Parameters
    ----------
    obs
        ``h_batch(X (N, nx), offset) -> (N, m)`` and ``angular`` ((m,) bool).
    x : (nx,)
    P : (nx, nx)
        Symmetric positive semi-definite.

    Returns
    -------
    (b (m,), v (m,)) [unit of h, unit of h²]
    """
    x = np.asarray(x, dtype=float)
    w, V = np.linalg.eigh(0.5 * (P + P.T))
    s = (V * np.sqrt(np.maximum(w, 0.0))).T                     # rows: the columns s_i of S
    n = x.size
    iu, ju = np.triu_indices(n, 1)
    X = np.concatenate([x[None, :], x + s, x - s, x + s[iu] + s[ju], x + s[iu] - s[ju], x - s[iu] + s[ju],
                        x - s[iu] - s[ju]], axis=0)
    d = obs.h_batch(X, offset)
    d = d - d[0]
    ang = np.asarray(obs.angular, dtype=bool)
    if ang.any():
        d[:, ang] = wrap_angle(d[:, ang])
    q = iu.size
    pp, pm, mp, mm = (d[1 + 2 * n + i * q:1 + 2 * n + (i + 1) * q] for i in range(4))
    diag = d[1:n + 1] + d[n + 1:2 * n + 1]                      # M_ii, (n, m)
    off = 0.25 * (pp - pm - mp + mm)                           # M_il for i < l, (q, m)
    b = 0.5 * diag.sum(axis=0)
    v = 0.5 * (np.sum(diag * diag, axis=0) + 2.0 * np.sum(off * off, axis=0))
    return b, v


class FixInitiator:
    """Initiator hook (:func:`tracking.filters.loop.run_filters`) from per-member position fixes (module docstring).

    Parameters
    ----------
    obs : ObservationFunction
        The vehicle method or fusion (``specs``, ``models``, ``slices``, ``D``, ``dt``).
    divergence_sigma : (nx,) [SI]
        σ added to the prior after a divergence.
    max_error : float
        Threshold of η, the linearisation error over the prior in units of σ_w (> 0; module docstring).
    gate_probability : float
        Quantile of the χ²(m) gate on the MAP cost (module docstring).
    offsets : (n, nx), optional
        Known previous-state offsets per step (AoA1 in matched studies; :func:`tracking.filters.loop.run_filters`).
    """

    def __init__(self, obs, divergence_sigma, max_error: float = MAX_LINEARISATION_ERROR,
                 gate_probability: float = 0.9999, offsets=None) -> None:
        if not (np.isfinite(max_error) and max_error > 0.0):
            raise TrackingError(f"max_error must be finite and > 0, got {max_error!r}")
        self.obs = obs
        self.divergence_var = np.square(np.asarray(divergence_sigma, dtype=float))
        self.max_error = float(max_error)
        self.gate = gate_thresholds(gate_probability, obs.n_obs)
        self.offsets = None if offsets is None else np.asarray(offsets, dtype=float)
        D, dt = obs.D, obs.dt
        self.members = [(model, sl, (lambda X, s=spec: s.parameters(X, D, dt)))
                        for spec, model, sl in zip(obs.specs, obs.models, obs.slices)]

    @staticmethod
    def _best_fix(model, z, variances, guess):
        """The position fix from 000's geometric guess and from the prior's P, whichever has the smaller weighted
        residual (least squares has local minima near the receivers); None if both fail."""
        best, best_cost = None, np.inf
        for P0 in (None, guess):
            try:
                fix = position_fix(model, z, variances, P0=P0)
            except MeasurementError:
                continue
            if not (fix.success and np.all(np.isfinite(fix.cov)) and np.all(np.linalg.eigvalsh(fix.cov) > 0)):
                continue
            r = np.asarray(z, dtype=float) - model.h(fix.P_hat[None, :])[0]
            ang = np.asarray(model.angular, dtype=bool)
            if ang.any():
                r[ang] = wrap_angle(r[ang])
            cost = float(np.sum(r * r / variances))
            if cost < best_cost - 1e-9:
                best, best_cost = fix, cost
        return best

    def linearisation_error(self, x, P, variances, usable, offset=None) -> float:
        """η = max_j √(b_j² + v_j) / σ_w,j over the usable observations (module docstring)."""
        b, v = second_order_moments(self.obs, x, P, offset)
        sig = np.sqrt(np.where(usable, variances, np.nan))
        with np.errstate(invalid="ignore"):
            eta = np.sqrt(b[usable] ** 2 + v[usable]) / sig[usable]
        return float(np.max(eta)) if eta.size and np.all(np.isfinite(eta)) else float("inf")

    def __call__(self, k, x, P, z, variances, usable, forced):
        offset = None if self.offsets is None else self.offsets[k]
        if not forced and not self.linearisation_error(x, P, variances, usable, offset) > self.max_error:
            return None
        x = np.asarray(x, dtype=float)
        P_b = P + np.diag(self.divergence_var) if forced else P
        starts = [x]
        for model, sl, parameters in self.members:
            if not usable[sl].all():
                continue
            fix = self._best_fix(model, z[sl], variances[sl], parameters(x[None, :])[0][0])
            if fix is not None:
                starts.append(iterated_fix_update(x, P_b, [(parameters, fix.P_hat, fix.cov)])[0])
        best = None
        for x_start in starts:
            try:
                out = iterated_update(self.obs, x, P_b, z, variances, usable, offset, x_start)
            except np.linalg.LinAlgError:
                continue
            if np.all(np.isfinite(out[0])) and (best is None or out[2] < best[2] - COST_MARGIN * (1.0 + best[2])):
                best = out
        if best is None or not (forced or best[2] <= self.gate[int(np.count_nonzero(usable))]):
            return None
        return best[0], best[1]
