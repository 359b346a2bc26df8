"""The vehicle tracking state and its linear process model (one state for every method, so they can be fused).

State (ego frame of 000 Fig. 1 / docs/ARCHITECTURE.md: origin RX1, +x towards RX2, +y forward)::

    x = [x11, y11, vx, vy, ψ, ω]

* (x11, y11) [m] — TX1, the target's rear-left light;
* (vx, vy) [m/s] — d/dt of (x11, y11) as seen in the rotating ego frame (the scenario's
  ``tx1_relative_velocity``);
* ψ [rad] — relative heading, target heading − ego heading (counter-clockwise), carried *unwrapped* (the filter
  never wraps it: it only enters through cos ψ and sin ψ; estimation errors in ψ are wrapped, see
  :func:`state_error`);
* ω [rad/s] — relative yaw rate dψ/dt.

TX2 follows from the rigid body: TX2 = TX1 + D (cos ψ, sin ψ) (:func:`tx_from_state`).

Process model (linear, time-invariant, dt = 1/200 s by default)
---------------------------------------------------------------
Nearly-constant velocity for TX1 and nearly-constant turn rate for ψ, each driven by continuous-time white noise
(the *continuous white-noise acceleration* model, Bar-Shalom, Li & Kirubarajan 2001, §6.2.2; filterpy's
``Q_continuous_white_noise``)::

    x_{k+1} = F x_k + w_k,  w_k ~ N(0, Q)

    F = [[I₂, dt I₂, 0], [0, I₂, 0], [0, 0, [[1, dt], [0, 1]]]]

    Q = [[dt³/3 Σ_a, dt²/2 Σ_a, 0], [dt²/2 Σ_a, dt Σ_a, 0], [0, 0, q_yaw [[dt³/3, dt²/2], [dt²/2, dt]]]]

Σ_a [m²/s³] is the 2 × 2 power spectral density of the relative acceleration of TX1. It is diagonal in the
*target's* axes, at the reference heading ψ_ref: ``q_long`` along the target's forward direction
u = (−sin ψ_ref, cos ψ_ref) and ``q_lat`` across it, n = (cos ψ_ref, sin ψ_ref)::

    Σ_a = q_lat n nᵀ + q_long u uᵀ

For ψ_ref = 0 (target ahead, same lane direction) these are simply the ego-frame x (lateral) and y (longitudinal)
axes. Vehicles cannot slide sideways: a method whose odometry assumes it (AoA1, 000 eq. 11) needs ``q_lat = 0`` in
a matched study, and PDoA / AoA1 (parallel / constant relative heading, 000 Section IV) need ``q_yaw = 0``.
``q_yaw`` [rad²/s³] is the PSD of the relative yaw acceleration.

This Q is positive definite for positive q's (each 2 × 2 block has determinant q² dt⁴ / 12) and has the closed-form
Cholesky factor used by :func:`sample_trajectory` (exact also for zero q's)::

    chol [[dt³/3, dt²/2], [dt²/2, dt]] = [[√(dt³/3), 0], [√(3 dt)/2, √(dt/4)]].

The relative motion in the rotating ego frame is not exactly nearly-constant-velocity when the ego turns (the
frame's rotation adds ω_e × p terms); this enters a scenario study as model error, absorbed by the Q tuning of
:mod:`tracking.studies.tracked_run`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from measurement.angles import wrap_angle
from tracking.errors import TrackingError, require_nonnegative
from tracking.models.linear import LinearGaussianProcess
from tracking.models.white_noise import cwna_block, cwna_block_cholesky

STATE_NAMES = ("x11", "y11", "vx", "vy", "psi", "omega")
"""Names of the state entries, in order."""

STATE_UNITS = ("m", "m", "m/s", "m/s", "rad", "rad/s")

NX = 6
"""State dimension."""

IX, IY, IVX, IVY, IPSI, IOMEGA = range(6)

ANGULAR_STATE = np.array([False, False, False, False, True, False])
"""Which state entries are angles (their errors wrap to (−π, π])."""

DEFAULT_DT = 1.0 / 200.0
"""Time step [s] (000 Section IV: 200 Hz estimation rate)."""


@dataclass(frozen=True)
class ProcessModel(LinearGaussianProcess):
    """Nearly-constant velocity / turn-rate model of the relative target motion (module docstring).

    Parameters
    ----------
    dt : float [s]
        Time step (> 0); 1/200 s by default.
    q_long : float [m²/s³]
        PSD of the relative acceleration along the target's forward direction at ``ref_heading`` (>= 0).
    q_lat : float [m²/s³]
        PSD across it (>= 0).
    q_yaw : float [rad²/s³]
        PSD of the relative yaw acceleration (>= 0).
    ref_heading : float [rad]
        ψ_ref, the heading that defines the longitudinal / lateral axes of Σ_a (finite).
    """

    dt: float = DEFAULT_DT
    q_long: float = 0.1
    q_lat: float = 0.01
    q_yaw: float = 1e-4
    ref_heading: float = 0.0

    def __post_init__(self) -> None:
        dt = float(self.dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise TrackingError(f"dt must be finite and > 0 s, got {self.dt!r}")
        object.__setattr__(self, "dt", dt)
        for name in ("q_long", "q_lat", "q_yaw"):
            object.__setattr__(self, name, require_nonnegative(name, getattr(self, name)))
        if not math.isfinite(float(self.ref_heading)):
            raise TrackingError(f"ref_heading must be finite, got {self.ref_heading!r}")
        object.__setattr__(self, "ref_heading", float(self.ref_heading))
        # derived matrices are cached on the frozen instance (they are used at every step)
        object.__setattr__(self, "_F", self._build_F())
        object.__setattr__(self, "_Q", self._build_Q())

    @property
    def nx(self) -> int:
        return NX

    @property
    def angular_state(self) -> np.ndarray:
        """Which state entries are angles, (6,) bool (:data:`ANGULAR_STATE`: ψ), for filters that average states
        (:mod:`tracking.filters.imm`)."""
        return ANGULAR_STATE.copy()

    @property
    def accel_psd(self) -> np.ndarray:
        """Σ_a = q_lat n nᵀ + q_long u uᵀ, (2, 2) [m²/s³] (module docstring)."""
        n = np.array([math.cos(self.ref_heading), math.sin(self.ref_heading)])
        u = np.array([-math.sin(self.ref_heading), math.cos(self.ref_heading)])
        return self.q_lat * np.outer(n, n) + self.q_long * np.outer(u, u)

    def _build_F(self) -> np.ndarray:
        F = np.eye(NX)
        F[IX, IVX] = F[IY, IVY] = F[IPSI, IOMEGA] = self.dt
        return F

    def _build_Q(self) -> np.ndarray:
        B = cwna_block(self.dt)
        Q = np.zeros((NX, NX))
        Q[:4, :4] = np.kron(B, self.accel_psd)
        Q[4:, 4:] = self.q_yaw * B
        return Q

    def noise_factor(self) -> np.ndarray:
        """A (6, 6) matrix G with G Gᵀ = Q, exact also when some q's are zero (closed-form Cholesky blocks)."""
        C = cwna_block_cholesky(self.dt)
        n = np.array([math.cos(self.ref_heading), math.sin(self.ref_heading)])
        u = np.array([-math.sin(self.ref_heading), math.cos(self.ref_heading)])
        S = np.stack([n * math.sqrt(self.q_lat), u * math.sqrt(self.q_long)], axis=1)     # S Sᵀ = Σ_a
        G = np.zeros((NX, NX))
        G[:4, :4] = np.kron(C, S)
        G[4:, 4:] = math.sqrt(self.q_yaw) * C
        return G

    def predict_state(self, X) -> np.ndarray:
        """F x for a state (6,) or a stack (n, 6)."""
        return np.asarray(X, dtype=float) @ self._F.T

    def backstep(self, X) -> np.ndarray:
        """F⁻¹ x: the deterministic previous state (constant velocity / turn rate back one step); (6,) or (n, 6).

        Used for AoA1's previous-instant positions (:mod:`tracking.methods.registry`). For a state drawn from this
        model,
        x_{k−1} = F⁻¹ x_k − F⁻¹ w_{k−1}; the position part of F⁻¹ w has covariance dt³/3 · Σ_a (it is
        w_p − dt w_v), the approximation error of the back-step.
        """
        X = np.asarray(X, dtype=float)
        out = X.copy()
        out[..., IX] -= self.dt * X[..., IVX]
        out[..., IY] -= self.dt * X[..., IVY]
        out[..., IPSI] -= self.dt * X[..., IOMEGA]
        return out

    def with_(self, **changes) -> ProcessModel:
        """A copy with some fields changed (validated again)."""
        fields = {name: getattr(self, name) for name in ("dt", "q_long", "q_lat", "q_yaw", "ref_heading")}
        fields.update(changes)
        return ProcessModel(**fields)

    def __reduce__(self):
        # pickling re-runs __post_init__ (the cached matrices are private, derived data)
        return (ProcessModel, (self.dt, self.q_long, self.q_lat, self.q_yaw, self.ref_heading))


def sample_trajectory(x0, n: int, rng: np.random.Generator, model: ProcessModel) -> np.ndarray:
    """Draw a truth trajectory from the process model: x_0 = ``x0``, x_{k+1} = F x_k + w_k, w_k ~ N(0, Q).

    Nothing is rejected or reflected: a drawn truth may leave a method's validity (far field, FOV, parallel
    vehicles); the study reports such steps through the procedure's validity, never hides them.

    Parameters
    ----------
    x0 : array_like, (6,)
        Initial state [SI, :data:`STATE_NAMES`].
    n : int
        Number of steps (>= 1), including x0.
    rng : numpy.random.Generator
    model : ProcessModel

    Returns
    -------
    ndarray, (n, 6)
        Time-major truth.
    """
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (NX,) or not np.all(np.isfinite(x0)):
        raise TrackingError(f"x0 must be a finite vector of shape ({NX},), got {x0.tolist()!r}")
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise TrackingError(f"n must be an integer >= 1, got {n!r}")
    if not isinstance(model, ProcessModel):
        raise TrackingError(f"model must be a ProcessModel, got {type(model).__name__}")
    n = int(n)
    W = rng.standard_normal((n - 1, NX)) @ model.noise_factor().T         # (n−1, 6) process noise
    X = np.empty((n, NX))
    X[0] = x0
    # velocities / yaw rate are random walks; positions / heading integrate the previous rate plus their own
    # noise, which is exactly x_{k+1} = F x_k + w_k unrolled
    rates = np.array([IVX, IVY, IOMEGA])
    levels = np.array([IX, IY, IPSI])
    R = np.empty((n, 3))
    R[0] = x0[rates]
    R[1:] = x0[rates] + np.cumsum(W[:, rates], axis=0)
    X[:, rates] = R
    X[0, levels] = x0[levels]
    X[1:, levels] = x0[levels] + np.cumsum(model.dt * R[:-1] + W[:, levels], axis=0)
    return X


def tx_from_state(X, D: float) -> np.ndarray:
    """TX positions from states: TX1 = (x11, y11), TX2 = TX1 + D (cos ψ, sin ψ).

    Parameters
    ----------
    X : array_like, (6,) or (n, 6)
    D : float [m]
        Target light separation.

    Returns
    -------
    ndarray, (2, 2) or (n, 2, 2) [m]
        ``tx[..., j, :] = (x1j, y1j)``.
    """
    X = np.asarray(X, dtype=float)
    tx1 = X[..., [IX, IY]]
    tx2 = tx1 + D * np.stack([np.cos(X[..., IPSI]), np.sin(X[..., IPSI])], axis=-1)
    return np.stack([tx1, tx2], axis=-2)


def state_from_scenario(scenario) -> np.ndarray:
    """The true state at every step of a vehicle scenario, (n, 6).

    (x11, y11) = ``tx[:, 0]``; (vx, vy) = ``tx1_relative_velocity`` (analytic, in the rotating ego frame);
    ψ = unwrapped ``relative_heading``; ω = ``relative_yaw_rate``.
    """
    X = np.empty((scenario.n_steps, NX))
    X[:, [IX, IY]] = scenario.tx[:, 0]
    X[:, [IVX, IVY]] = scenario.tx1_relative_velocity
    X[:, IPSI] = np.unwrap(scenario.relative_heading)
    X[:, IOMEGA] = scenario.relative_yaw_rate
    return X


def state_error(x_true, x_est) -> np.ndarray:
    """x_true − x_est with the heading error wrapped to (−π, π]; shapes (..., 6) broadcast."""
    e = np.asarray(x_true, dtype=float) - np.asarray(x_est, dtype=float)
    e[..., IPSI] = wrap_angle(e[..., IPSI])
    return e
