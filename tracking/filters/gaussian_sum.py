"""Gaussian-sum filter (GSF) on the filter protocol: a bank of registered filters (EKF, UKF, IEKF) whose means are
spread along the least observed direction of the state, weighted by their measurements' likelihoods.

Why. A single EKF linearises h at its estimate; along a direction that the measurements observe only weakly (the
range of a bearing, AoA1's range and range-heading directions: docs/TRACKERS.md) the estimate is far from the
truth on the scale of h's curvature for a long time, and the linearisation error makes the filter over-confident.
A range-parameterised bank (Peach, "Bearings-only tracking using a set of range-parameterised extended Kalman
filters", IEE Proc. Control Theory Appl. 142(1), 1995; Arulampalam & Ristic, "Comparison of the particle filter
with range-parameterised and modified polar EKFs for angle-only tracking", SPIE 4048, 2000) splits the prior along
that direction into components that are each narrow there, so that each one's linearisation holds over its own
spread.

Split (:meth:`GaussianSumFilter.update`, at the first update and at the first update after the loop assigned a new
state: a track (re)initiation). The one Gaussian N(x, P) is split along a scalar s = aᵀ(X − x) of unit prior
variance (aᵀ P a = 1). Conditioning on s is exact, X | s ~ N(x + g s, P − g gᵀ) with g = P a, so with a Gaussian sum
of s, N(0, 1) ≈ Σ_i w_i N(u_i, τ²)::

    x_i = x + g u_i,   P_i = P − (1 − τ²) g gᵀ,   Σ_i w_i u_i = 0,   Σ_i w_i u_i² = 1 − τ²,

whose mixture has the moments x and P exactly. The nodes u_i are evenly spaced over ±``span`` √(1 − τ²) with
w_i ∝ exp(−u_i² / (2 (1 − τ²))), then scaled so that the second moment is exact. The direction a is the one the
step's measurement informs least, relative to the prior: with P = U Λ Uᵀ on its range (eigenvalues above
``RANK_TOLERANCE`` λ_max; a delayed-state prior is singular), T = U Λ^{-1/2} and the linearised update at x
(H = ∂h/∂x (x), S = H P Hᵀ + R, G = H P T), the posterior in the whitened prior coordinates is
I − Gᵀ S⁻¹ G; a = T m with m the eigenvector of the smallest eigenvalue of Gᵀ S⁻¹ G (the largest posterior /
prior variance ratio: a scale-free choice, no state units enter).

Update. Every component i runs its own filter's update; its weight becomes w_i ← w_i Λ_i / Σ_l w_l Λ_l with
Λ_i = N(y_i; 0, S_i) of its innovation (Alspach & Sorenson, IEEE TAC 17(4), 1972). Components whose weight falls
below ``prune_weight`` are dropped (the rest renormalised); two whose means are within the Mahalanobis distance
``merge_distance`` (in the sum of their covariances) are merged by moment matching. The mixture's ``x``, ``P`` and
its innovation ``y``, ``S`` (the NIS and the χ² gate of the loop) are moment matched
(:mod:`tracking.filters.mixture`, angles wrapped about the heaviest component); the predicted weights weigh the
innovation. Prediction runs every component's own prediction; the weights do not change (no mode switching).

Assignments through the protocol, as for the IMM (:mod:`tracking.filters.imm`): assigning the ``x`` and ``P``
reported before the last update (by value) undoes that update (components, their priors and weights restored);
any other assignment collapses the bank into one component N(x, P) that is split again at the next update.

With ``n_components = 1`` no split happens and the filter is its one component, number for number.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import attrgetter

import numpy as np

from measurement.angles import wrap_angle
from tracking.errors import TrackingError
from tracking.filters.mixture import ComponentBank, bank_factory, mix

RANK_TOLERANCE = 1e-9
"""Eigenvalues of P below this fraction of the largest are its null space (a delayed-state prior's clones are
exact copies of the state: :mod:`tracking.models.delayed_state`)."""

DEFAULT_N_COMPONENTS = 7
"""Seven components: with τ = 0.35 and ``span`` 2.5 the nodes are 2.2 τ apart, close enough for a unimodal sum
(nodes more than ≈ 2 τ apart leave dips between components) while covering ±2.3 prior σ along the split."""

DEFAULT_COMPONENT_SIGMA = 0.35
"""τ: each component's standard deviation along the split, relative to the prior's. Peach's bank keeps each
filter's range σ a fixed fraction (≈ 0.3) of its range; here the fraction of the prior σ. The linearisation error
(second-order term ∝ variance) along that direction falls by τ² ≈ 1/8."""

DEFAULT_SPAN = 2.5
"""The outermost nodes sit at ±2.5 √(1 − τ²) prior σ: 99 % of the prior along the split is covered."""

DEFAULT_PRUNE_WEIGHT = 1e-4
"""A component below 1e-4 of the total weight changes the mixture's moments by less than 1e-4 of its spread and
costs a full filter per step."""

DEFAULT_MERGE_DISTANCE = 0.1
"""Merge two components whose means are closer than 0.1 in the Mahalanobis distance of P_i + P_j: they are the
same Gaussian to the precision of the moments, and a bank of duplicates costs without spreading."""


@dataclass(frozen=True)
class GsfConfig:
    """The bank of the Gaussian-sum filter (module docstring).

    Parameters
    ----------
    n_components : int
        Components at a split (>= 1; 1: the component filter itself).
    component_sigma : float
        τ in (0, 1): the components' standard deviation along the split relative to the prior's.
    span : float
        > 0: the outermost nodes at ±span √(1 − τ²) prior standard deviations.
    prune_weight : float
        In [0, 1): components of smaller weight are dropped after an update.
    merge_distance : float
        >= 0: components closer than this Mahalanobis distance are merged (0: never).
    component_filter : str
        The registered filter of every component (``"ekf"``, ``"ukf"``, ``"iekf"``; not ``"gsf"``).
    direction : tuple of float, optional
        A state-space direction d of the split instead of the least informed one: its k entries are the first k
        state entries (a delayed state's current state; the rest follow by the prior's regression,
        :func:`given_direction`), e.g. the centred platoon's range-heading direction (0, −D, 0, 0, 1, 0).
    """

    n_components: int = DEFAULT_N_COMPONENTS
    component_sigma: float = DEFAULT_COMPONENT_SIGMA
    span: float = DEFAULT_SPAN
    prune_weight: float = DEFAULT_PRUNE_WEIGHT
    merge_distance: float = DEFAULT_MERGE_DISTANCE
    component_filter: str = "ekf"
    direction: tuple | None = None

    def __post_init__(self) -> None:
        n = self.n_components
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise TrackingError(f"n_components must be an integer >= 1, got {n!r}")
        if not 0.0 < self.component_sigma < 1.0:
            raise TrackingError(f"component_sigma must lie in (0, 1), got {self.component_sigma!r}")
        if not (math.isfinite(self.span) and self.span > 0.0):
            raise TrackingError(f"span must be finite and > 0, got {self.span!r}")
        if not 0.0 <= self.prune_weight < 1.0:
            raise TrackingError(f"prune_weight must lie in [0, 1), got {self.prune_weight!r}")
        if not (math.isfinite(self.merge_distance) and self.merge_distance >= 0.0):
            raise TrackingError(f"merge_distance must be finite and >= 0, got {self.merge_distance!r}")
        if not isinstance(self.component_filter, str) or self.component_filter == "gsf":
            raise TrackingError(f"component_filter must name a registered filter other than 'gsf', got "
                                f"{self.component_filter!r}")
        if self.direction is not None:
            d = np.asarray(self.direction, dtype=float)
            if d.ndim != 1 or d.size < 1 or not np.all(np.isfinite(d)) or not np.any(d):
                raise TrackingError(f"direction must be a non-zero finite vector or None, got {self.direction!r}")
            object.__setattr__(self, "direction", tuple(float(v) for v in d))

    def nodes(self) -> tuple[np.ndarray, np.ndarray]:
        """(u (n,), w (n,)): the split's nodes in prior standard deviations and their weights (module docstring)."""
        n, tau2 = self.n_components, self.component_sigma ** 2
        if n == 1:
            return np.zeros(1), np.ones(1)
        u = np.linspace(-self.span, self.span, n) * math.sqrt(1.0 - tau2)
        w = np.exp(-0.5 * u ** 2 / (1.0 - tau2))
        w /= w.sum()
        return u * math.sqrt((1.0 - tau2) / float(w @ u ** 2)), w


def split_direction(P: np.ndarray, H: np.ndarray, R: np.ndarray) -> np.ndarray:
    """g = P a, the split's direction in state space (module docstring): aᵀ P a = 1 and a the dual direction the
    linearised update (H, R) informs least relative to the prior P."""
    lam, U = np.linalg.eigh(0.5 * (P + P.T))
    keep = lam > RANK_TOLERANCE * lam.max()
    T = U[:, keep] / np.sqrt(lam[keep])
    G = H @ P @ T
    S = H @ P @ H.T + R
    info = G.T @ np.linalg.solve(S, G)
    _, m = np.linalg.eigh(0.5 * (info + info.T))
    return P @ (T @ m[:, 0])


def given_direction(P: np.ndarray, d) -> np.ndarray:
    """g = P a with aᵀ P a = 1 along a given direction d of the first k = len(d) state entries: a = [P_kk⁻¹ d; 0],
    so that g's first k entries are ∝ d and the others (a delayed state's clones) are their regression on them."""
    d = np.asarray(d, dtype=float)
    k = d.size
    if k > P.shape[0]:
        raise TrackingError(f"direction has {k} entries, more than the state's {P.shape[0]}")
    a = np.zeros(P.shape[0])
    a[:k] = np.linalg.lstsq(P[:k, :k], d, rcond=None)[0]
    return P @ a / math.sqrt(float(a @ P @ a))


def mahalanobis2(d: np.ndarray, C: np.ndarray) -> float:
    """dᵀ C⁺ d (pseudo-inverse: the components' covariances share a delayed state's null space)."""
    return float(d @ np.linalg.lstsq(C, d, rcond=None)[0])


class GaussianSumFilter(ComponentBank):
    """The Gaussian-sum filter (module docstring) with filterpy's names: ``x``, ``P`` (the mixture's moments),
    ``predict(u=None)``, ``update(z, R=R, mask=None, offset=None)``, then ``y``, ``S``, ``SI`` (the mixture's
    innovation), ``weights`` (the components' weights) and ``n_components``.

    The constructor's arguments are a bank's (:class:`tracking.filters.mixture.ComponentBank`); ``config.gsf`` is
    the :class:`GsfConfig`, whose ``component_filter`` the component factory builds.
    """

    def __init__(self, obs, process, config, x0, P0, component_factory) -> None:
        self.obs, self.process, self.config = obs, process, config
        self.factory = component_factory
        self.gsf = config.gsf
        self.split_pending = self.gsf.n_components > 1
        super().__init__(process, [component_factory(obs, process, config, x0, P0)], np.ones(1))

    @property
    def n_components(self) -> int:
        return len(self.filters)

    def _collapse(self, x, P) -> None:
        """One component N(x, P), split again at the next update (a re-initiation, a covariance repair)."""
        self.forget()
        f = self.filters[int(self.weights.argmax())]
        f.x, f.P = np.array(x, dtype=float), np.array(P, dtype=float)
        self.filters, self.weights = [f], np.ones(1)
        self.split_pending = self.gsf.n_components > 1
        self._x, self._P = f.x, f.P

    def assign_x(self, value: np.ndarray) -> None:
        self._collapse(value, self._P)

    def assign_P(self, value: np.ndarray) -> None:
        self._collapse(self._x, value)

    def snapshot_extra(self):
        return self.split_pending

    def restore_extra(self, extra) -> None:
        self.split_pending = extra

    # --- the bank ---------------------------------------------------------------------------------------------

    def split(self, R, mask=None, offset=None) -> None:
        """Replace the one component N(x, P) by the split bank (module docstring) along ``GsfConfig.direction``, or
        along the direction the next update (R, ``mask``, ``offset`` as for :meth:`update`) informs least;
        :meth:`update` calls it when a split is pending."""
        x, P = np.array(self._x, dtype=float), np.array(self._P, dtype=float)
        if self.gsf.direction is None:
            H = self.obs.h_and_jacobian(x, offset)[1]
            if mask is not None:
                H = H[np.asarray(mask, dtype=bool)]
            g = split_direction(P, H, np.asarray(R, dtype=float))
        else:
            g = given_direction(P, self.gsf.direction)
        u, w = self.gsf.nodes()
        Pi = P - (1.0 - self.gsf.component_sigma ** 2) * np.outer(g, g)
        Pi = 0.5 * (Pi + Pi.T)
        self.filters = [self.factory(self.obs, self.process, self.config, x + g * ui, Pi.copy()) for ui in u]
        self.weights = w.copy()
        self.split_pending = False

    def _prune_and_merge(self) -> None:
        w = self.weights
        keep = w >= self.gsf.prune_weight * w.sum()
        keep[int(w.argmax())] = True
        filters, w = [f for f, k in zip(self.filters, keep) if k], w[keep] / w[keep].sum()
        limit = self.gsf.merge_distance ** 2
        if limit > 0 and len(filters) > 1:
            i = 0
            while i < len(filters):
                j = i + 1
                while j < len(filters):
                    fi, fj = filters[i], filters[j]
                    d = np.asarray(fi.x, dtype=float) - np.asarray(fj.x, dtype=float)
                    if self.angular.size:
                        d[self.angular] = wrap_angle(d[self.angular])
                    if mahalanobis2(d, np.asarray(fi.P) + np.asarray(fj.P)) < limit:
                        X = np.array([fi.x, fj.x], dtype=float)
                        Pij = np.array([fi.P, fj.P], dtype=float)
                        wij = np.array([w[i], w[j]])
                        xm, Pm = mix(X, Pij, (wij / wij.sum())[:, None], self.angular, int(wij.argmax()))
                        fi.x, fi.P = xm[0], Pm[0]
                        w[i] += w[j]
                        del filters[j]
                        w = np.delete(w, j)
                        continue
                    j += 1
                i += 1
        self.filters, self.weights = filters, w

    # --- the protocol -----------------------------------------------------------------------------------------

    def predict(self, u=None) -> None:
        """Every component's prediction; the weights stay."""
        self.forget()
        for f in self.filters:
            f.predict(u)
        self.end()

    def before_update(self, R, mask, offset) -> None:
        """The split, if one is pending (at the first update and after an assignment)."""
        if self.split_pending:
            self.split(R, mask, offset)

    def after_update(self) -> None:
        """Pruning and merging of the reweighted components."""
        if len(self.filters) > 1:
            self._prune_and_merge()


def gsf_factory(component_factory_of):
    """A filter factory ``(obs, process, config, x0, P0)`` building the GSF, whose components come from
    ``component_factory_of(name)`` (the registry's lookup: this module does not import the registry)."""
    return bank_factory(GaussianSumFilter, attrgetter("gsf.component_filter"), component_factory_of)
