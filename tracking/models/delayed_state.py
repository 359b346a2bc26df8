"""Delayed-state (stochastic cloning) augmentation of a linear process model, for observations of two instants.

AoA1 (000 eq. 12-13, 24) observes bearings at t − Δt and at t, and the displacement between them: its
measurement at step k is a function of the states at two instants, h(x_k, x_{k−d}) with Δt = d steps. The
state at k − d given x_k is not a deterministic function of x_k (x_k = F^d x_{k−d} + Σ F^i w: the process noise
between the instants), and its error is correlated with that of x_k. Stochastic cloning (Roumeliotis & Burdick,
"Stochastic cloning: a generalized framework for processing relative state measurements", ICRA 2002) keeps a
copy of the earlier state in the filter state, so that its covariance and its cross-covariance with the current
state are propagated exactly and enter the update of a relative measurement correctly.

Shift-register form (this module)
---------------------------------
With updates at every step, the measurements of steps k+1, …, k+d need the clones of steps k+1−d, …, k: d clones
are held at once, the minimum. Only the components the observation needs are cloned, the selection S (for the
vehicle: x11, y11, ψ, so that TX1 and TX2 at t − Δt are defined; c = 3 per clone)::

    x_aug,k = [x_k; S x_{k−1}; S x_{k−2}; …; S x_{k−d}]          (n + c d entries)

    x_aug,k+1 = F_aug x_aug,k + [u_k; 0] + [w_k; 0],

    F_aug = [[F, 0, 0, …, 0],        Q_aug = blockdiag(Q, 0, …, 0)
             [S, 0, 0, …, 0],
             [0, I, 0, …, 0],
             [0, 0, I, …, 0],
             …              ]

i.e. x_{k+1} = F x_k + u_k + w_k, the newest clone is S x_k and every clone moves down one slot; the oldest
(S x_{k−d}) drops out. This is exact: the clones are copies, so P_aug = F_aug P_aug F_augᵀ + Q_aug propagates their
covariance Cov(S x_{k−j}) and the cross-covariances Cov(x_k, S x_{k−j}) = F^j … with the process noise in between, which
is precisely what the back-step x_{k−d} ≈ F^{−d} x_k of a plain state drops. The model is linear and time-invariant,
with a known input on the first block only, so every registered filter (EKF, UKF, a batched filter generic in n_x) runs
it unchanged; the observation function evaluates h on (x_k, S x_{k−d})
(:class:`tracking.methods.delayed_observation.DelayedObservation`). The explicit clone / marginalise scheme of
Roumeliotis & Burdick (clone at k − d, update at k, drop the clone) costs the same here: with a measurement at every
step, d clones are pending at any time, which is this register.

P_aug is positive *semi*-definite in general: when Q has zero blocks (a matched AoA1 model: no lateral or yaw
noise) the lateral position and heading at k − d are exact functions of x_k, and P_aug is singular in those
directions; the filters' covariance checks accept a covariance that is PSD to rounding
(:func:`tracking.filters.numerics.psd_to_rounding`).

Prior. At the first step the clones stand for x_{−1}, …, x_{−d}; they are set to the back-step S F^{−j} x̂₀ with
the covariance T P₀ Tᵀ, T = [I; S F^{−1}; …; S F^{−d}] (fully correlated with x₀, rank n). No measurement uses
them: the first AoA1 measurement is at step d, when the oldest clone is S x₀ itself, propagated exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from tracking.errors import TrackingError
from tracking.models.linear import LinearGaussianProcess


@dataclass(frozen=True)
class DelayedStateProcess(LinearGaussianProcess):
    """The shift-register augmentation of a linear process model (module docstring).

    Parameters
    ----------
    base
        The linear process model of one state: ``F`` (n, n), ``Q`` (n, n), ``dt`` [s].
    lag : int
        d >= 1, the number of steps between the two instants observed (Δt = d dt).
    clone : tuple[int, ...]
        Indices of the state components S x that are cloned (c of them, distinct, in [0, n)).
    """

    base: object
    lag: int
    clone: tuple

    def __post_init__(self) -> None:
        F0 = np.asarray(self.base.F, dtype=float)
        n = F0.shape[0]
        if isinstance(self.lag, bool) or not isinstance(self.lag, (int, np.integer)) or self.lag < 1:
            raise TrackingError(f"lag must be an integer >= 1 (steps between the observed instants), got {self.lag!r}")
        clone = tuple(int(i) for i in self.clone)
        if not clone or len(set(clone)) != len(clone) or not all(0 <= i < n for i in clone):
            raise TrackingError(f"clone must list distinct state indices in [0, {n}), got {self.clone!r}")
        object.__setattr__(self, "lag", int(self.lag))
        object.__setattr__(self, "clone", clone)
        c, d = len(clone), int(self.lag)
        N = n + c * d
        S = np.zeros((c, n))
        S[np.arange(c), list(clone)] = 1.0
        F = np.zeros((N, N))
        F[:n, :n] = F0
        F[n:n + c, :n] = S
        for j in range(1, d):
            a = n + c * j
            F[a:a + c, a - c:a] = np.eye(c)
        Q = np.zeros((N, N))
        Q[:n, :n] = np.asarray(self.base.Q, dtype=float)
        object.__setattr__(self, "_F", F)
        object.__setattr__(self, "_Q", Q)
        object.__setattr__(self, "_S", S)

    @property
    def n_base(self) -> int:
        """n, the dimension of one state."""
        return int(np.shape(self.base.F)[0])

    @property
    def nx(self) -> int:
        """n + c d, the augmented dimension."""
        return self._F.shape[0]

    @property
    def dt(self) -> float:
        return float(self.base.dt)

    @property
    def copies(self) -> tuple[np.ndarray, np.ndarray]:
        """(rows, sources): row rows[i] of F_aug is the unit row e_{sources[i]}ᵀ and Q_aug is zero there — every
        clone row (the newest clone copies S x_k, each older one the clone before it); the stack filters predict
        with this structure (:class:`tracking.filters.structure.CopyPredict`)."""
        n, c = self.n_base, len(self.clone)
        rows = np.arange(n, self.nx)
        return rows, np.concatenate([np.asarray(self.clone, dtype=np.intp), rows[:-c]])

    @property
    def angular_state(self) -> np.ndarray | None:
        """Which entries of x_aug are angles, (nx,) bool: the base model's ``angular_state`` and the same entries
        of every clone (None when the base model has none)."""
        base = getattr(self.base, "angular_state", None)
        if base is None:
            return None
        base = np.asarray(base, dtype=bool)
        return np.concatenate([base] + [base[list(self.clone)]] * self.lag)

    @property
    def selection(self) -> np.ndarray:
        """S, (c, n)."""
        return self._S.copy()

    @property
    def current(self) -> slice:
        """Where x_k sits in x_aug."""
        return slice(0, self.n_base)

    def clone_slice(self, j: int) -> slice:
        """Where S x_{k−j} sits in x_aug (1 <= j <= lag)."""
        if not 1 <= j <= self.lag:
            raise TrackingError(f"clone j must lie in [1, {self.lag}], got {j!r}")
        c = len(self.clone)
        a = self.n_base + c * (j - 1)
        return slice(a, a + c)

    @property
    def oldest(self) -> slice:
        """Where S x_{k−d} sits in x_aug."""
        return self.clone_slice(self.lag)

    def augment_input(self, inputs):
        """Known inputs (n_steps, n) of the base model → (n_steps, nx) with zeros on the clones; None stays None."""
        if inputs is None:
            return None
        inputs = np.asarray(inputs, dtype=float)
        out = np.zeros(inputs.shape[:-1] + (self.nx,))
        out[..., :self.n_base] = inputs
        return out

    def prior(self, x0, P0) -> tuple[np.ndarray, np.ndarray]:
        """(x_aug,0, P_aug,0) from the prior N(x0, P0) of x_0: clones S F^{−j} x0, fully correlated (module
        docstring)."""
        x0 = np.asarray(x0, dtype=float)
        P0 = np.asarray(P0, dtype=float)
        T = self.back_map()
        P = T @ P0 @ T.T
        return T @ x0, 0.5 * (P + P.T)

    def back_map(self) -> np.ndarray:
        """T = [I; S F^{−1}; …; S F^{−d}], (nx, n)."""
        n = self.n_base
        Finv = np.linalg.inv(np.asarray(self.base.F, dtype=float))
        blocks, M = [np.eye(n)], np.eye(n)
        for _ in range(self.lag):
            M = Finv @ M
            blocks.append(self._S @ M)
        return np.concatenate(blocks, axis=0)

    def true_states(self, X) -> np.ndarray:
        """The augmented truth [x_k; S x_{k−1}; …; S x_{k−d}] along a state sequence X (n_steps, n) → (n_steps, nx);
        before the first step the base model's back-step F^{−j} x_0 stands in (never observed)."""
        X = np.asarray(X, dtype=float)
        m, n, d = X.shape[0], self.n_base, self.lag
        Finv = np.linalg.inv(np.asarray(self.base.F, dtype=float))
        past = [X[0]]
        for _ in range(d):
            past.append(Finv @ past[-1])
        ext = np.concatenate([np.array(past[:0:-1]), X], axis=0)     # x_{−d}, …, x_{−1}, x_0, …
        out = np.empty((m, self.nx))
        out[:, :n] = X
        for j in range(1, d + 1):
            out[:, self.clone_slice(j)] = ext[d - j:d - j + m][:, list(self.clone)]
        return out


BASELINE_TOLERANCE = 1e-9
"""How close [s] a baseline must be to a whole number of steps (:func:`baseline_steps`)."""


def baseline_steps(value, dt: float, name: str = "aoa1_dt") -> int:
    """The number of steps d of a baseline Δt = ``value`` [s] at the step ``dt`` [s]: Δt must be a positive multiple
    of dt within :data:`BASELINE_TOLERANCE`, else a :class:`~tracking.errors.TrackingError` naming ``name``."""
    ok = (not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
          and np.isfinite(value) and value > 0)
    d = int(round(float(value) / dt)) if ok else 0
    if not ok or d < 1 or abs(d * dt - float(value)) > BASELINE_TOLERANCE:
        raise TrackingError(f"{name} must be a positive multiple of the step {dt:g} s (within "
                            f"{BASELINE_TOLERANCE:g} s): {dt:g}, {2 * dt:g}, {3 * dt:g}, ... s; got {value!r}")
    return d
