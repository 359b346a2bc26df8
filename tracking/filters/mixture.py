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
from abc import ABC, abstractmethod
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


def bank_factory(bank_class, component_name, component_factory_of):
    """A filter factory ``(obs, process, config, x0, P0)`` building ``bank_class`` (the IMM, the GSF), whose
    components are the registered filter ``component_name(config)``, found by ``component_factory_of(name)`` (the
    registry's lookup: the banks' modules do not import the registry)."""
    def factory(obs, process, config, x0, P0):
        return bank_class(obs, process, config, x0, P0, component_factory_of(component_name(config)))
    factory.__name__ = bank_class.__name__
    return factory


@dataclass(frozen=True)
class BankState:
    """A bank as it was before an update (:class:`ComponentBank`): its components, their (x, P), the weights, the
    reported mixture x, P, and what a subclass keeps beside them (``extra``)."""

    filters: list
    priors: list
    weights: np.ndarray
    x: np.ndarray
    P: np.ndarray
    extra: object = None


class ComponentBank(ABC):
    """What the IMM and the Gaussian-sum filter share: a bank of registered filters (``filters``) with weights
    (``weights``), reported as their moment-matched mixture ``x``, ``P`` (angles wrapped, :func:`mix`), and the
    loop's assignments. The x and P the bank reported before its last update, assigned back (the χ² gate's
    rejection: x first, then P), restore the whole bank as it was; any other x or P is the subclass's
    :meth:`assign_x` / :meth:`assign_P` (a re-initiation, a covariance repair).

    A subclass starts the bank (``__init__``), calls :meth:`forget` before and :meth:`end` after its own predict,
    and adds to the one :meth:`update` through :meth:`before_update` and :meth:`after_update`."""

    _saved: BankState | None = None
    _restoring: bool = False

    def __init__(self, process, filters: list, weights: np.ndarray) -> None:
        """The first ``filters`` of the bank with their ``weights``; the angles of ``process``'s state; no
        innovation yet. A subclass's constructor takes the arguments of every filter factory (``obs, process,
        config, x0, P0``: :mod:`tracking.filters.protocol`) and the registered factory of its components (the
        registry passes it: :func:`bank_factory`)."""
        self.angular = np.flatnonzero(state_angles(process, np.asarray(process.F).shape[0]))
        self.filters, self.weights = filters, weights
        self._x, self._P = self._combine()
        self.y = self.S = self.SI = None
        self.likelihood = None

    def _combine(self):
        if len(self.filters) == 1:
            return self.filters[0].x, self.filters[0].P
        X = np.array([np.asarray(f.x, dtype=float) for f in self.filters])
        P = np.array([np.asarray(f.P, dtype=float) for f in self.filters])
        x, Pm = mix(X, P, self.weights[:, None], self.angular, int(self.weights.argmax()))
        return x[0], Pm[0]

    def snapshot(self) -> BankState:
        """The bank before an update; :meth:`end` keeps it for the gate's restore."""
        filters = list(self.filters)
        priors = [(np.array(f.x, dtype=float), np.array(f.P, dtype=float)) for f in filters]
        return BankState(filters, priors, self.weights.copy(), self._x, self._P, self.snapshot_extra())

    def snapshot_extra(self):
        """What a subclass keeps beside the components (nothing here)."""
        return None

    def restore_extra(self, extra) -> None:
        """Put back what :meth:`snapshot_extra` kept (nothing here)."""
        return None

    def forget(self) -> None:
        """No restore after this (a predict, an assignment)."""
        self._saved = None
        self._restoring = False

    def end(self, saved: BankState | None = None) -> None:
        """After a predict (``saved`` None) or an update (the bank before it): the mixture's moments."""
        self._x, self._P = self._combine()
        self._saved = saved
        self._restoring = False

    @property
    def x(self) -> np.ndarray:
        return self._x

    @x.setter
    def x(self, value) -> None:
        value = np.asarray(value, dtype=float)
        saved = self._saved
        if saved is not None and (value is saved.x or np.array_equal(value, saved.x)):
            self._restoring = True          # the gate undoes the update: P follows
            return
        self.forget()
        self.assign_x(value)

    @property
    def P(self) -> np.ndarray:
        return self._P

    @P.setter
    def P(self, value) -> None:
        value = np.asarray(value, dtype=float)
        saved = self._saved
        if self._restoring and saved is not None and (value is saved.P or np.array_equal(value, saved.P)):
            self.filters = saved.filters
            for f, (xj, Pj) in zip(self.filters, saved.priors):
                f.x, f.P = xj, Pj
            self.weights = saved.weights
            self.restore_extra(saved.extra)
            self._x, self._P = saved.x, saved.P
            self.forget()
            return
        self.forget()
        self.assign_P(value)

    def update(self, z, R=None, mask=None, offset=None) -> None:
        """:meth:`before_update`, every component's update with the measurement and the weights by Bayes' rule on
        their innovations' likelihoods (:func:`update_bank`), :meth:`after_update`, the mixture's moments; the bank
        as it was is kept for the gate's restore."""
        saved = self.snapshot()
        self.before_update(R, mask, offset)
        bank = update_bank(self.filters, z, R, mask, offset, self.weights)
        self.y, self.S, self.SI, self.weights = bank.y, bank.S, bank.SI, bank.weights
        self.after_update()
        self.likelihood = bank.loglik
        self.end(saved)

    def before_update(self, R, mask, offset) -> None:
        """What a subclass does to its bank before the components' update (nothing here)."""
        return None

    def after_update(self) -> None:
        """What a subclass does to its bank after the weights' update (nothing here)."""
        return None

    @abstractmethod
    def assign_x(self, value: np.ndarray) -> None:
        """An x that is not a restore (a re-initiation)."""

    @abstractmethod
    def assign_P(self, value: np.ndarray) -> None:
        """A P that is not a restore (a covariance repair)."""

    @property
    def cholesky_fallbacks(self) -> int:
        return sum(int(getattr(f, "cholesky_fallbacks", 0)) for f in self.filters)

    @property
    def eigen_clips(self) -> int:
        return sum(int(getattr(f, "eigen_clips", 0)) for f in self.filters)
