"""Interacting multiple model (IMM) filter on the filter protocol: a bank of registered filters (EKF or UKF), one
per motion mode, mixed through a Markov chain of modes.

Algorithm (Blom & Bar-Shalom, IEEE TAC 33(8), 1988; Bar-Shalom, Li & Kirubarajan 2001, §11.6.6), modes
j = 1 … r with transition probabilities p_ij = P(mode j at k | mode i at k − 1) and mode probabilities μ_i:

1. mixing (:meth:`InteractingMultipleModel.predict`)::

       c̄_j = Σ_i p_ij μ_i,    μ_i|j = p_ij μ_i / c̄_j,
       x⁰_j = Σ_i μ_i|j x_i,  P⁰_j = Σ_i μ_i|j [P_i + (x_i − x⁰_j)(x_i − x⁰_j)ᵀ];

2. mode-matched prediction of every mode's filter from (x⁰_j, P⁰_j) with its own Q_j; the predicted mode
   probabilities are c̄ (they stay so at a predict-only step);
3. mode-matched update (:meth:`InteractingMultipleModel.update`) with the likelihood Λ_j = N(y_j; 0, S_j) of the
   mode's innovation, and μ_j = Λ_j c̄_j / Σ_l Λ_l c̄_l;
4. combination (moment matching): x = Σ_j μ_j x_j, P = Σ_j μ_j [P_j + (x_j − x)(x_j − x)ᵀ].

Angles. The state entries that are angles (the process model's ``angular_state``: the vehicle's relative heading
ψ, :data:`tracking.models.vehicle.ANGULAR_STATE`, and its clones in a delayed state) are averaged about a
reference, the state of the most probable mode: x̄ = x_ref + Σ_i w_i wrap(x_i − x_ref) (the one wrap,
:func:`measurement.angles.wrap_angle`), and the spread terms use the same wrapped differences. So two modes at
ψ = ±(π − ε) mix to π, not to 0; the result is left unwrapped, as the vehicle state carries ψ
(:mod:`tracking.models.vehicle`). A process model without ``angular_state`` has no angles (the robot).

Innovation of the mixture (``y``, ``S``: the NIS and the χ² gate of :func:`tracking.filters.loop.run_filter` use
them). The predictive density of z is the mixture Σ_j c̄_j N(ẑ_j, S_j); ``y`` and ``S`` are its moment-matched
innovation mean and covariance::

    y = Σ_j c̄_j y_j,   S = Σ_j c̄_j [S_j + (y_j − y)(y_j − y)ᵀ],   y_j = z ⊖ ẑ_j (angle residuals wrapped).

With one mode they are that filter's y and S.

Modes (:class:`ImmConfig`). Mode j runs the filter ``mode_filter`` of the registry on the study's process model
with Q_j = s_j Q (``q_scales``): a scale of the tuned Q, so that the modes are defined for any state dimension
(the robot, a delayed state) and follow the study's own tuning. The transition matrix is built from mean sojourn
times T_j [s] (``sojourn_s``) at the model's dt: p_jj = exp(−dt / T_j) (a mode's duration is then geometric with
mean ≈ T_j / dt steps), the rest spread evenly over the other modes; an explicit ``transition`` overrides it. The
initial mode probabilities are the chain's stationary distribution unless ``initial_probability`` is given.

Assignments through the protocol (the loop's χ² gate and track re-initiation assign ``x`` and ``P``): assigning
the ``x`` and ``P`` this filter reported before its last update (compared by value) undoes that update: every
mode's filter gets its own saved prior back and the mode probabilities their predicted values. Any other
assignment of ``x`` (re-initiation) sets every mode to the given x and the mode probabilities to the initial ones;
of ``P`` (with it, or alone: a covariance repair), every mode to the combined x and the given P.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import attrgetter

import numpy as np

from tracking.errors import TrackingError
from tracking.filters.mixture import ComponentBank, bank_factory, mix

DEFAULT_MODE_NAMES = ("quiet", "moderate", "manoeuvre")

DEFAULT_Q_SCALES = (1e-4, 0.1, 1.0)
"""Q_j / Q, a ladder of relative acceleration levels. The manoeuvre mode is the study's own Q: the scenario tuning
covers the *peak* relative acceleration, q = a_peak² τ (:mod:`tracking.studies.vehicle_process`). The moderate mode
(0.1: an acceleration of √0.1 ≈ 30 % of the peak) is the typical level of a smooth manoeuvre, whose acceleration
is mostly well below its peak (``platoon``'s sinusoidal bump, the ego frame's rotation in ``lane-change``). The
quiet mode (1e-4: 1 % of the peak) is a nearly constant relative velocity: a steady gap on a straight road, where
any larger Q makes the filter claim more velocity uncertainty than it has (``join``). Two modes of scales 0.01 and 1
leave a smooth manoeuvre between them: the quiet mode, fed by mixing, follows it with a lag while claiming 10 % of
the peak (measured: ``lane-change`` ANEES 11.8 with (0.01, 1); docs/TRACKERS.md)."""

DEFAULT_SOJOURN_S = (10.0, 2.0, 1.0)
"""Mean sojourn times [s]: quiet stretches of highway driving between lane or speed changes last ten seconds and
more; a smooth manoeuvre (the 2 s steer of ``lane-change``) about 2 s; a peak of acceleration about τ = 1 s, the
time scale of the scenario Q tuning. Long quiet sojourns also limit what mixing leaks from the wider modes into the
quiet one (p_ij μ_i / c̄_j per step), which otherwise acts as extra process noise of the quiet mode."""


@dataclass(frozen=True)
class ImmConfig:
    """The modes and the Markov chain of the IMM (module docstring).

    Parameters
    ----------
    mode_names : tuple of str
        One name per mode (r >= 1 modes; names in JSON keys and the recording's entity paths).
    q_scales : tuple of float
        s_j > 0: mode j's process noise is s_j Q (default :data:`DEFAULT_Q_SCALES`).
    sojourn_s : tuple of float [s]
        Mean sojourn time T_j > 0 of each mode; p_jj = exp(−dt / T_j) (default :data:`DEFAULT_SOJOURN_S`).
    transition : tuple of tuples, optional
        An explicit r × r transition matrix (rows: from, columns: to; rows sum to 1), overriding ``sojourn_s``.
    initial_probability : tuple of float, optional
        μ at the first step and after a re-initiation (sums to 1); None: the chain's stationary distribution.
    mode_filter : str
        The registered filter of every mode (``"ekf"``, ``"ukf"``, ``"iekf"``, any but ``"imm"``).
    """

    mode_names: tuple = DEFAULT_MODE_NAMES
    q_scales: tuple = DEFAULT_Q_SCALES
    sojourn_s: tuple = DEFAULT_SOJOURN_S
    transition: tuple | None = None
    initial_probability: tuple | None = None
    mode_filter: str = "ekf"

    def __post_init__(self) -> None:
        names = tuple(str(s) for s in self.mode_names)
        r = len(names)
        if r < 1 or len(set(names)) != r or not all(s.strip() and "/" not in s for s in names):
            raise TrackingError(f"mode_names must be distinct non-empty names without '/', got {self.mode_names!r}")
        object.__setattr__(self, "mode_names", names)
        for field_name, lo in (("q_scales", 0.0), ("sojourn_s", 0.0)):
            v = tuple(float(s) for s in getattr(self, field_name))
            if len(v) != r or not all(math.isfinite(s) and s > lo for s in v):
                raise TrackingError(f"{field_name} must hold {r} finite values > 0 (one per mode), got "
                                    f"{getattr(self, field_name)!r}")
            object.__setattr__(self, field_name, v)
        if self.transition is not None:
            T = np.asarray(self.transition, dtype=float)
            if T.shape != (r, r) or not np.all(np.isfinite(T)) or np.any(T < 0) or not np.allclose(T.sum(axis=1), 1):
                raise TrackingError(f"transition must be a {r} x {r} matrix of probabilities whose rows sum to 1, got "
                                    f"{self.transition!r}")
            object.__setattr__(self, "transition", tuple(tuple(float(v) for v in row) for row in T))
        if self.initial_probability is not None:
            p = np.asarray(self.initial_probability, dtype=float)
            if p.shape != (r,) or np.any(~np.isfinite(p)) or np.any(p < 0) or not math.isclose(p.sum(), 1.0):
                raise TrackingError(f"initial_probability must hold {r} probabilities summing to 1, got "
                                    f"{self.initial_probability!r}")
            object.__setattr__(self, "initial_probability", tuple(float(v) for v in p))
        if not isinstance(self.mode_filter, str) or self.mode_filter == "imm":
            raise TrackingError(f"mode_filter must name a registered filter other than 'imm', got {self.mode_filter!r}")

    @property
    def n_modes(self) -> int:
        return len(self.mode_names)

    def transition_matrix(self, dt: float) -> np.ndarray:
        """p_ij, (r, r): ``transition`` if given, else from the sojourn times at ``dt`` [s] (module docstring)."""
        if self.transition is not None:
            return np.array(self.transition, dtype=float)
        r = self.n_modes
        if r == 1:
            return np.ones((1, 1))
        stay = np.exp(-float(dt) / np.asarray(self.sojourn_s))
        T = np.repeat(((1.0 - stay) / (r - 1))[:, None], r, axis=1)
        T[np.diag_indices(r)] = stay
        return T

    def initial(self, dt: float) -> np.ndarray:
        """μ₀, (r,): ``initial_probability``, else the stationary distribution π = π T of the chain."""
        if self.initial_probability is not None:
            return np.array(self.initial_probability, dtype=float)
        T = self.transition_matrix(dt)
        w, v = np.linalg.eig(T.T)
        pi = np.abs(np.real(v[:, int(np.argmin(np.abs(w - 1.0)))]))
        return pi / pi.sum()


@dataclass(frozen=True)
class ModeProcess:
    """The process model of one mode: the study's F and dt with Q_j = s_j Q (what the mode filters read)."""

    F: np.ndarray
    Q: np.ndarray
    dt: float


class InteractingMultipleModel(ComponentBank):
    """The IMM filter (module docstring) with filterpy's names: ``x``, ``P`` (the moment-matched mixture),
    ``predict(u=None)``, ``update(z, R=R, mask=None, offset=None)``, then ``y``, ``S``, ``SI`` (the mixture's
    innovation), and ``mode_probability`` (r,) (the mode probabilities after the last step) with ``mode_names``.

    The constructor's arguments are a bank's (:class:`tracking.filters.mixture.ComponentBank`); ``config.imm`` is
    the :class:`ImmConfig`, whose ``mode_filter`` the mode factory builds.
    """

    def __init__(self, obs, process, config, x0, P0, mode_factory) -> None:
        imm = config.imm
        F = np.asarray(process.F, dtype=float)
        Q = np.asarray(process.Q, dtype=float)
        dt = float(process.dt)
        self.mode_names = imm.mode_names
        self.transition = imm.transition_matrix(dt)
        self.initial_probability = imm.initial(dt)
        super().__init__(process, [mode_factory(obs, ModeProcess(F=F, Q=s * Q, dt=dt), config, x0, P0)
                                   for s in imm.q_scales], self.initial_probability.copy())

    @property
    def mu(self) -> np.ndarray:
        """The mode probabilities μ: the bank's weights."""
        return self.weights

    @mu.setter
    def mu(self, value) -> None:
        self.weights = value

    def assign_x(self, value: np.ndarray) -> None:
        """A re-initiation: every mode at x, keeping its own P; the initial mode probabilities."""
        for f in self.filters:
            f.x = value.copy()
        self.mu = self.initial_probability.copy()
        self._x = value.copy()

    def assign_P(self, value: np.ndarray) -> None:
        """A covariance repair: every mode at the combined x and this P."""
        for f in self.filters:
            f.x = self._x.copy()
            f.P = value.copy()
        self._P = value.copy()

    @property
    def mode_probability(self) -> np.ndarray:
        """μ (r,): after an update the posterior mode probabilities, after a predict-only step the predicted."""
        return self.mu.copy()

    # --- the protocol -----------------------------------------------------------------------------------------

    def predict(self, u=None) -> None:
        """Mixing (steps 1-2 of the module docstring), then every mode's prediction; μ ← c̄."""
        self.forget()
        T, mu = self.transition, self.mu
        cbar = T.T @ mu
        if len(self.filters) > 1:
            # μ_i|j: column j mixes mode j's prior; a mode of zero predicted probability keeps its own state
            X = np.array([np.asarray(f.x, dtype=float) for f in self.filters])
            P = np.array([np.asarray(f.P, dtype=float) for f in self.filters])
            W = T * mu[:, None]
            live = cbar > 0
            W[:, live] /= cbar[live]
            X0, P0 = mix(X, P, W, self.angular, int(mu.argmax()))
            for j, f in enumerate(self.filters):
                if live[j]:
                    f.x, f.P = X0[j].copy(), P0[j].copy()
        for f in self.filters:
            f.predict(u)
        self.mu = cbar / cbar.sum()
        self.end()


def imm_factory(mode_factory_of):
    """A filter factory ``(obs, process, config, x0, P0)`` building the IMM, whose mode filters come from
    ``mode_factory_of(name)`` (the registry's lookup: this module does not import the registry)."""
    return bank_factory(InteractingMultipleModel, attrgetter("imm.mode_filter"), mode_factory_of)


def mode_labels(config, n_modes: int) -> tuple[str, ...]:
    """Names of a run's ``n_modes`` mode probabilities: the :class:`ImmConfig` of the filter configuration
    ``config`` when it has that many modes, else ``mode1``, ``mode2``, … (a user's filter with modes)."""
    names = getattr(getattr(config, "imm", None), "mode_names", ())
    return tuple(names) if len(names) == n_modes else tuple(f"mode{i + 1}" for i in range(n_modes))
