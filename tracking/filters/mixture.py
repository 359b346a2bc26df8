"""Moments of Gaussian mixtures, shared by the filters that hold a bank of Gaussians (the IMM,
:mod:`tracking.filters.imm`; the Gaussian-sum filter, :mod:`tracking.filters.gaussian_sum`).

Angles. The state entries that are angles (the process model's ``angular_state``: the vehicle's relative heading
ψ, :data:`tracking.models.vehicle.ANGULAR_STATE`, and its clones in a delayed state) are averaged about a
reference component: x̄ = x_ref + Σ_i w_i wrap(x_i − x_ref) (the one wrap, :func:`measurement.angles.wrap_angle`),
and the spread terms use the same wrapped differences; the result is left unwrapped, as the vehicle state
carries ψ (:mod:`tracking.models.vehicle`). A process model without ``angular_state`` has no angles (the robot).

The innovation of a mixture whose predicted measurement density is Σ_j w_j N(ẑ_j, S_j) is moment matched::

    y = Σ_j w_j y_j,   S = Σ_j w_j [S_j + (y_j − y)(y_j − y)ᵀ],   y_j = z ⊖ ẑ_j (angle residuals wrapped).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dpotrf

from measurement.angles import wrap_angle
from tracking.errors import TrackingError

LOG_2PI = math.log(2.0 * math.pi)


def state_angles(process, nx: int) -> np.ndarray:
    """Which of the nx state entries are angles: the process model's ``angular_state``, or none."""
    a = getattr(process, "angular_state", None)
    if a is None:
        return np.zeros(nx, dtype=bool)
    a = np.asarray(a, dtype=bool)
    if a.shape != (nx,):
        raise TrackingError(f"process.angular_state must have shape ({nx},), got {a.shape}")
    return a


def mix(X, P, W, angular, ref: int):
    """Moment-matched mixtures of r Gaussians N(X_i, P_i): column j of the weights W (r, q) gives mixture j,
    x_j = X_ref + Σ_i W_ij wrap(X_i − X_ref) and P_j = Σ_i W_ij [P_i + (X_i − x_j)(X_i − x_j)ᵀ] (module
    docstring; one reference for all columns: the modes lie within π of each other).

    X (r, n), P (r, n, n), W (r, q) with columns summing to 1, angular: integer indices of the angle entries.
    Returns (x (q, n), P (q, n, n)).
    """
    r, n = X.shape
    D = X - X[ref]
    if angular.size:
        D[:, angular] = wrap_angle(D[:, angular])
    Wt = W.T
    dbar = Wt @ D                                                      # (q, n)
    second = P + D[:, :, None] * D[:, None, :]                         # P_i + d_i d_iᵀ
    Pm = (Wt @ second.reshape(r, n * n)).reshape(-1, n, n) - dbar[:, :, None] * dbar[:, None, :]
    return X[ref] + dbar, Pm


def moment_match(X, P, w, angular, ref: int):
    """The one mixture Σ_i w_i N(X_i, P_i) of :func:`mix`: (x (n,), P (n, n))."""
    x, Pm = mix(X, P, np.asarray(w, dtype=float)[:, None], np.flatnonzero(np.asarray(angular, dtype=bool))
                if np.asarray(angular).dtype == bool else np.asarray(angular), ref)
    return x[0], Pm[0]


def mixture_innovation(Y, S, w):
    """Moment-matched innovation (y, S) of Σ_j w_j N(Y_j, S_j) (module docstring)."""
    y = w @ Y
    E = Y - y
    return y, (w[:, None, None] * S).sum(axis=0) + (E.T * w) @ E


def log_likelihood(y, S, SI=None) -> float:
    """log N(y; 0, S) [log of 1/unit^m] (−inf if S is not positive definite); ``SI`` = S⁻¹ when the filter has it."""
    L, info = dpotrf(S, lower=1, clean=0)
    if info != 0:
        return -math.inf
    nis = float(y @ (np.linalg.inv(S) if SI is None else SI) @ y)
    return -0.5 * nis - float(np.log(np.diagonal(L)).sum()) - 0.5 * y.shape[0] * LOG_2PI


@dataclass(frozen=True)
class BankUpdate:
    """A bank's update with one measurement (:func:`update_bank`): the mixture's innovation ``y`` and covariance
    ``S`` (``SI`` its inverse; a single component's own), the posterior ``weights`` and each component's
    ``loglik``, log N(y_j; 0, S_j)."""

    y: np.ndarray
    S: np.ndarray
    SI: np.ndarray | None
    weights: np.ndarray
    loglik: np.ndarray


def update_bank(filters, z, R, mask, offset, prior: np.ndarray) -> BankUpdate:
    """Every component (an IMM's mode, a Gaussian sum's term) updated with the same measurement, and Bayes' rule on
    the weights: w_j ∝ prior_j N(y_j; 0, S_j) (Bar-Shalom, Li & Kirubarajan 2001, §11.6.6, for the
    IMM's modes); the prior is kept where no likelihood is finite or every one underflows. ``mask`` and ``offset``
    are passed only when given (a filter of filterpy's names takes neither)."""
    kwargs = {}
    if mask is not None:
        kwargs["mask"] = mask
    if offset is not None:
        kwargs["offset"] = offset
    Y, S, loglik = [], [], []
    for f in filters:
        f.update(z, R=R, **kwargs)
        y, Sj = np.asarray(f.y, dtype=float).ravel(), np.asarray(f.S, dtype=float)
        Y.append(y)
        S.append(Sj)
        loglik.append(log_likelihood(y, Sj, getattr(f, "SI", None)))
    loglik = np.array(loglik)
    if len(filters) == 1:
        return BankUpdate(Y[0], S[0], getattr(filters[0], "SI", None), prior, loglik)
    y, Sm = mixture_innovation(np.array(Y), np.array(S), prior)
    weights = prior
    top = float(np.max(loglik))
    if math.isfinite(top):
        post = prior * np.exp(loglik - top)
        if post.sum() > 0:
            weights = post / post.sum()
    return BankUpdate(y, Sm, np.linalg.inv(Sm), weights, loglik)
