"""The filter protocol (filterpy's names), the filter settings and the output of a filtered sequence.

A filter is any object with filterpy's attribute names (rlabbe/filterpy; STYLE.md):

* ``x`` (nx,), ``P`` (nx, nx): the state estimate and its covariance (readable and assignable: the χ² gate of
  one loop, :mod:`tracking.filters.loop`, sets a state through them);
* ``predict(u=None)``: x = F x (+ u), P = F P Fᵀ + Q;
* ``update(z, R=R)``: the measurement update with a per-step R (VLC noise depends on the received power); when
  only some observations are used or a known previous-state offset applies, ``update(z, R=R, mask=mask,
  offset=offset)``, z and R restricted to ``mask``;
* after an update: ``y`` (the innovation), ``S`` (its covariance) and, optionally, ``SI`` = S⁻¹ (filterpy keeps
  it; S is inverted otherwise).

A *factory* builds one from ``(obs, process, config, x0, P0)``: the observation function (``n_obs``, ``angular``,
``any_angular``, ``h_and_jacobian(x, offset=None)``, ``h_batch(X, offset=None)``), the process model (``F``,
``Q``, ``dt``; its state dimension is F's: nothing is padded), the :class:`FilterConfig`, the prior mean and
covariance. Factories are registered by name (:mod:`tracking.filters.registry`); the built-in ``ekf`` and ``ukf``
wrap filterpy (:mod:`tracking.filters.filterpy_adapter`), and a user's own filterpy object, or a filter that
advances several runs at once, plugs in through the same names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from tracking.errors import TrackingError
from tracking.filters.gaussian_sum import GsfConfig
from tracking.filters.imm import ImmConfig
from tracking.filters.registry import draws_at_random, filter_names

DEFAULT_PARTICLES = 500
"""Particles of ``pf`` by default (docs/TRACKERS.md: consistent on platoon / RToF matched at this N, ≤ 20× an EKF)."""

PARTICLES_RANGE = (50, 1_000_000)
"""Valid particle counts: below 50 the cloud's covariance in 9 dimensions is noise; above 10⁶ one run's step
arrays exceed ~100 MB."""


@runtime_checkable
class Filter(Protocol):
    """What the one filter loop needs of a per-run filter (module docstring; :class:`tracking.filters.per_run.
    PerRunStack` wraps B of them as a stack)."""

    x: np.ndarray
    P: np.ndarray

    def predict(self, u=None) -> None:
        """Advance one step (``u``: known additive input, or None)."""

    def update(self, z, R=None, **kwargs) -> None:
        """Measurement update with ``z`` (m,) and ``R`` (m, m); sets ``y`` and ``S``."""


@dataclass(frozen=True)
class FilterConfig:
    """Filter choice and its numerical / consistency settings.

    Parameters
    ----------
    kind : str
        Name of a registered filter (:func:`tracking.filters.registry.filter_names`: ``"ekf"``, ``"ukf"`` and any
        filter registered with :func:`~tracking.filters.registry.register_filter`).
    ukf_alpha, ukf_beta, ukf_kappa : float
        Van der Merwe scaled sigma points (α ∈ (0, 1], β ≥ 0, n + κ > 0). Default α = 1, β = 2, κ = 0: the
        central weight W₀ᵐ = 0 and the points sit at ±√n σ, avoiding the large negative W₀ of small α.
    gate_probability : float or None
        NIS gate: χ²(dof) quantile in (0, 1); None disables gating.
    divergence_window : int
        Attempted updates per window of the NIS divergence test (>= 1).
    divergence_probability : float
        False-alarm probability per window of the NIS divergence test, in (0, 1).
    divergence_gated_run : int
        Consecutive gated updates that declare divergence (>= 1; default 20, derived in
        :class:`tracking.filters.numerics.DivergenceMonitor`).
    eig_floor : float
        Relative eigenvalue floor of the covariance repair (> 0).
    imm : ImmConfig
        Modes, transition matrix and mode filter of the ``imm`` filter (:class:`tracking.filters.imm.ImmConfig`;
        read by no other filter).
    particles : int
        N, particles of the particle filter ``pf`` (:data:`PARTICLES_RANGE`, default :data:`DEFAULT_PARTICLES`);
        read by no other filter. Its generators are seeded per run (``seeds`` of
        :func:`tracking.filters.loop.run_filters`), not here: a configuration is shared by the runs of a study.
    gsf : GsfConfig
        Components of the ``gsf`` filter (:class:`tracking.filters.gaussian_sum.GsfConfig`; read by no other
        filter).
    """

    kind: str = "ekf"
    ukf_alpha: float = 1.0
    ukf_beta: float = 2.0
    ukf_kappa: float = 0.0
    gate_probability: float | None = 0.9999
    divergence_window: int = 200
    divergence_probability: float = 1e-6
    eig_floor: float = 1e-12
    divergence_gated_run: int = 20
    imm: ImmConfig = ImmConfig()
    particles: int = DEFAULT_PARTICLES
    gsf: GsfConfig = GsfConfig()

    def __post_init__(self) -> None:
        if self.kind not in filter_names():
            raise TrackingError(f"filter must be one of {', '.join(filter_names())}, got {self.kind!r}")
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
        if not isinstance(self.divergence_gated_run, (int, np.integer)) or self.divergence_gated_run < 1:
            raise TrackingError(f"divergence_gated_run must be an integer >= 1, got {self.divergence_gated_run!r}")
        if not (math.isfinite(self.eig_floor) and self.eig_floor > 0):
            raise TrackingError(f"eig_floor must be finite and > 0, got {self.eig_floor!r}")
        lo, hi = PARTICLES_RANGE
        if (isinstance(self.particles, bool) or not isinstance(self.particles, (int, np.integer))
                or not lo <= self.particles <= hi):
            raise TrackingError(f"particles must be an integer in [{lo}, {hi}], got {self.particles!r}")
        if not isinstance(self.imm, ImmConfig):
            raise TrackingError(f"imm must be an ImmConfig, got {type(self.imm).__name__}")
        check_bank_member("imm.mode_filter", self.imm.mode_filter, "imm")
        if not isinstance(self.gsf, GsfConfig):
            raise TrackingError(f"gsf must be a GsfConfig, got {type(self.gsf).__name__}")
        check_bank_member("gsf.component_filter", self.gsf.component_filter, "gsf")


def check_bank_member(field: str, name: str, bank: str) -> None:
    """Refuse a bank's (the IMM's, the GSF's) component filter ``name`` that is not registered, or that draws at
    random: a bank builds its components itself, once per run, and cannot give each run's components their own
    generator, so every run would repeat the same draws."""
    if name in filter_names() and not draws_at_random(name):
        return
    valid = ", ".join(n for n in filter_names() if n != bank and not draws_at_random(n))
    if name not in filter_names():
        raise TrackingError(f"{field} must be one of {valid}, got {name!r}")
    raise TrackingError(f"{field} must be one of {valid}, got {name!r}: it draws from a generator of its own, which "
                        f"a bank's components cannot be given per run (every run would repeat the same draws)")



@dataclass(frozen=True)
class FilterRun:
    """Output of :func:`run_filter`, time-major.

    Attributes
    ----------
    x : (n, nx)
        Posterior state (the prior at predict-only / gated steps).
    P : (n, nx, nx)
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
    reinitialised : (n,) bool or None
        The track was (re)initiated at this step (:mod:`tracking.filters.loop`, the initiator hook).
    used : (n, m) bool or None
        Observations that entered an accepted update (or a re-initialisation).
    mode_probability : (n, r) or None
        The filter's ``mode_probability`` after each step, for a filter that has one (the IMM,
        :mod:`tracking.filters.imm`); NaN where the filter stopped.
    innovation_cov : (n, m, m) or None
        S, the innovation covariance over the observations of each attempted update (NaN elsewhere): what the
        whiteness test needs to whiten ``innovation`` (:mod:`tracking.metrics.whiteness`).
    particles : (n, k, nx) or None
        A thinned particle cloud after each step, for a filter that has one (``pf``) in a single tracked run
        (``run_filters(..., per_state=True)``; a Monte Carlo chunk keeps none); NaN where the filter stopped.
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
    reinitialised: np.ndarray | None = None
    used: np.ndarray | None = None
    mode_probability: np.ndarray | None = None
    innovation_cov: np.ndarray | None = None
    particles: np.ndarray | None = None

    @property
    def n_reinitialised(self) -> int:
        return 0 if self.reinitialised is None else int(np.count_nonzero(self.reinitialised))

    @property
    def n_gated(self) -> int:
        return int(np.count_nonzero(self.gated))

    @property
    def n_updates(self) -> int:
        return int(np.count_nonzero(self.updated))


def finished_run(xs, Ps, innov, innov_var, nis, dof, updated, gated, not_pd, reinit, usable, stopped, div_step,
                 reason, fallbacks, clips, wall, mode_probability=None, innovation_cov=None,
                 particles=None) -> FilterRun:
    """A filtered sequence's :class:`FilterRun` after the end-of-loop checks shared by every filter loop
    (:func:`tracking.filters.loop.run_filters`): a
    non-finite state stops the run there, a stopped run is NaN from that step and diverged, eigenvalue clipping of
    the UKF's square root declares divergence, and a re-initialised step has no NIS dof. ``xs``, ``Ps`` and
    ``mode_probability`` ((n, r) or None) and ``particles`` ((n, k, nx) or None) are modified in place."""
    finite = np.isfinite(xs).all(axis=1) & np.isfinite(Ps).all(axis=(1, 2))
    if stopped < 0 and not finite.all():
        stopped = int(np.argmin(finite))
        reason = f"non-finite state or covariance from step {stopped}"
    if stopped >= 0:
        xs[stopped:], Ps[stopped:] = np.nan, np.nan
        if mode_probability is not None:
            mode_probability[stopped:] = np.nan
        if particles is not None:
            particles[stopped:] = np.nan
        div_step = stopped if div_step < 0 else min(div_step, stopped)
    if clips and div_step < 0:
        div_step, reason = 0, "UKF sigma-point square root needed eigenvalue clipping (P not PD)"
    if reinit.any():
        dof = np.where(reinit, 0, dof)
    return FilterRun(
        x=xs, P=Ps, innovation=innov, innovation_var=innov_var, nis=nis, nis_dof=dof, updated=updated,
        gated=gated, not_pd=not_pd, cholesky_fallbacks=fallbacks, eigen_clips=clips,
        diverged=div_step >= 0, divergence_step=div_step, divergence_reason=reason, wall_time=wall,
        reinitialised=reinit, used=updated[:, None] & usable, mode_probability=mode_probability,
        innovation_cov=innovation_cov, particles=particles)
