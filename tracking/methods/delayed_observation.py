"""The measurement function of a delayed-state (stochastic cloning) filter: h(x_aug) for a vehicle method or a fusion
whose members observe two instants (AoA1, 000 eq. 12-13, 24), on the augmented state of
:class:`tracking.models.delayed_state.DelayedStateProcess`.

A member with :attr:`~tracking.methods.spec.MethodSpec.previous_instant` is evaluated on the current block x_k and
the oldest clone S x_{k−d} (its ``delayed_kernel``, :mod:`tracking.methods.kernels`: h and both Jacobians, exact, no
back-step); every other member of a fusion on x_k alone (its own kernel), with zero Jacobian columns for the
clones. The Jacobian of the stacked h with respect to x_aug is therefore H_aug = [H_now, 0, …, 0, H_prev]: its
nonzero columns are declared (``jacobian_columns``) and returned alone by :meth:`DelayedObservation.
h_and_jacobian_columns`, so that the stack filters form P Hᵀ, S and the Joseph form on them
(:mod:`tracking.filters.structure`).

:class:`DelayedInitiator` adapts a (re)initiator of the current state (:class:`tracking.filters.initiation.
FixInitiator`) to the augmented state: the returned (x_k⁺, P_kk⁺) replaces the current block and the clones are
updated by Gaussian conditioning on it (the clones' conditional law given x_k is kept):
G = P_ck P_kk⁻¹, x_c⁺ = x_c + G (x_k⁺ − x_k), P_ck⁺ = G P_kk⁺, P_cc⁺ = P_cc − G P_kc + G P_kk⁺ Gᵀ.
"""

from __future__ import annotations

import numpy as np

from tracking.errors import TrackingError
from tracking.methods.information import measurement_information


class DelayedObservation:
    """h(x_aug), H_aug of a vehicle method or fusion on a delayed state (module docstring).

    Parameters
    ----------
    obs : tracking.methods.observation.ObservationFunction
        The method on one state (its ``dt`` is the methods' Δt).
    process : tracking.models.delayed_state.DelayedStateProcess
        The augmentation (its ``clone`` must be the previous-instant members' ``clone``).
    """

    def __init__(self, obs, process) -> None:
        for spec in obs.specs:
            if spec.previous_instant:
                if spec.delayed_kernel is None:
                    raise TrackingError(f"method {spec.name!r} observes two instants but has no delayed_kernel "
                                        "for the delayed-state filter")
                if tuple(spec.clone) != tuple(process.clone):
                    raise TrackingError(f"method {spec.name!r} needs the clone {spec.clone!r}, the process clones "
                                        f"{process.clone!r}")
        self.base = obs
        self.process = process
        self.nx = process.nx
        self.n = process.n_base
        self.prev = process.oldest
        self.name = obs.name
        self.methods = obs.methods
        self.specs = obs.specs
        self.models = obs.models
        self.slices = obs.slices
        self.observation_names = obs.observation_names
        self.angular = obs.angular
        self.L, self.D, self.dt = obs.L, obs.D, obs.dt
        self.lag = process.lag
        self.jacobian_columns = np.r_[np.arange(self.n), np.arange(self.nx)[self.prev]]
        """The columns of x_aug h depends on: x_k and the oldest clone (:mod:`tracking.filters.structure`)."""
        self._members = [(spec, obs.member(spec.name) if len(obs.specs) > 1 else obs, sl)
                         for spec, sl in zip(obs.specs, obs.slices)]
        # one previous-instant method alone: its kernel's stacked call is the whole of h_and_jacobian_columns
        one = obs.specs[0] if len(obs.specs) == 1 else None
        self._columns = one.delayed_kernel.columns if one is not None and one.previous_instant else None

    @property
    def n_obs(self) -> int:
        return self.base.n_obs

    @property
    def any_angular(self) -> bool:
        return self.base.any_angular

    def residual(self, z, zhat) -> np.ndarray:
        return self.base.residual(z, zhat)

    def h_and_jacobian(self, X, offset=None) -> tuple[np.ndarray, np.ndarray]:
        """(h (…, m), H_aug (…, m, nx)) at one augmented state (nx,) or a stack (n, nx): the EKF's per-step call and
        a Monte Carlo chunk's linearisation (:meth:`h_and_jacobian_batch`). ``offset`` is not used: the clones hold
        the earlier state itself."""
        X = np.asarray(X, dtype=float)
        now, prev = X[..., :self.n], X[..., self.prev]
        h = np.empty(X.shape[:-1] + (self.n_obs,))
        H = np.zeros(X.shape[:-1] + (self.n_obs, self.nx))
        for spec, member, sl in self._members:
            if spec.previous_instant:
                h[..., sl], H[..., sl, :self.n], H[..., sl, self.prev] = spec.delayed_kernel.h_and_jacobian(
                    now, prev, self.L, self.D)
            else:
                h[..., sl], H[..., sl, :self.n] = member.h_and_jacobian(now)
        return h, H

    def h_and_jacobian_columns(self, X, offsets=None) -> tuple[np.ndarray, np.ndarray]:
        """(h (k, m), H_aug[:, :, jacobian_columns] = [H_now, H_prev] (k, m, n + c)) on a stack of augmented
        states (k, nx): :meth:`h_and_jacobian_batch` without its zero columns."""
        X = np.asarray(X, dtype=float)
        now, prev = X[:, :self.n], X[:, self.prev]
        if self._columns is not None:
            return self._columns(now, prev, self.L, self.D)
        h = np.empty((X.shape[0], self.n_obs))
        H = np.zeros((X.shape[0], self.n_obs, self.jacobian_columns.size))
        for spec, member, sl in self._members:
            if spec.previous_instant:
                h[:, sl], H[:, sl, :self.n], H[:, sl, self.n:] = spec.delayed_kernel.h_and_jacobian(
                    now, prev, self.L, self.D)
            else:
                h[:, sl], H[:, sl, :self.n] = member.h_and_jacobian(now)
        return h, H

    def h_and_jacobian_batch(self, X, offsets=None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`h_and_jacobian` on a stack of augmented states (n, nx) (the batched EKF's call)."""
        return self.h_and_jacobian(X)

    def h_batch(self, X, offset=None) -> np.ndarray:
        """h on a stack of augmented states (k, nx) → (k, m) (the UKF's sigma points)."""
        X = np.asarray(X, dtype=float)
        now, prev = X[:, :self.n], X[:, self.prev]
        out = np.empty((X.shape[0], self.n_obs))
        for spec, member, sl in self._members:
            if spec.previous_instant:
                out[:, sl] = spec.delayed_kernel.h(now, prev, self.L, self.D)
            else:
                out[:, sl] = member.h_batch(now)
        return out

    def measurement_information(self, X_aug: np.ndarray, variances: np.ndarray, valid: np.ndarray,
                                correlations=None) -> np.ndarray:
        """J_z,k = H_aug(x_aug,k)ᵀ R_k⁻¹ H_aug(x_aug,k) on the augmented truth over the observations with a finite,
        positive σ_w², zero at invalid steps, (n, nx, nx) (the PCRLB of the delayed-state model); R_k =
        diag(σ) ρ_k diag(σ) with ``correlations`` ρ (n, m, m), diag(σ²) if None.

        The Jacobians of every informative step are one stacked call (:meth:`h_and_jacobian_columns`) and J_z is
        formed on the columns h depends on (zero elsewhere); an observation whose Jacobian row is not finite there
        is left out.
        """
        var = np.where(np.asarray(valid, dtype=bool)[:, None], variances, np.nan)
        n, cols = X_aug.shape[0], self.jacobian_columns
        steps = np.flatnonzero(np.any(np.isfinite(var), axis=1))
        Hc = np.zeros((n, self.n_obs, cols.size))
        if steps.size:
            with np.errstate(invalid="ignore", divide="ignore"):
                Hs = self.h_and_jacobian_columns(np.asarray(X_aug, dtype=float)[steps])[1]
            bad = ~np.all(np.isfinite(Hs), axis=2)
            var[steps] = np.where(bad, np.nan, var[steps])
            Hc[steps] = np.where(bad[..., None], 0.0, Hs)
        if correlations is None:
            Jc = measurement_information(Hc, var)
        else:
            Jc = np.zeros((n, cols.size, cols.size))
            with np.errstate(invalid="ignore"):
                ok = np.isfinite(var) & (var > 0)
            used = np.flatnonzero(ok.any(axis=1))
            patterns, which = np.unique(ok[used], axis=0, return_inverse=True)
            for g, o in enumerate(patterns):              # one stacked solve per set of usable observations
                ks = used[which.ravel() == g]
                sd = np.sqrt(var[ks][:, o])
                R = correlations[ks][:, o][:, :, o] * sd[:, :, None] * sd[:, None, :]
                Ho = Hc[ks][:, o]
                Jc[ks] = Ho.swapaxes(1, 2) @ np.linalg.solve(R, Ho)
            Jc = 0.5 * (Jc + np.swapaxes(Jc, 1, 2))
        J = np.zeros((n, self.nx, self.nx))
        J[:, cols[:, None], cols] = Jc
        return J


class DelayedInitiator:
    """A (re)initiator of the current state applied to the delayed state by conditioning (module docstring).

    Parameters
    ----------
    initiator
        ``initiator(k, x, P, z, variances, usable, forced)`` on one state (n,), returning (x, P) or None.
    n : int
        Dimension of the current block x_k (the first n entries of x_aug).
    """

    def __init__(self, initiator, n: int) -> None:
        self.initiator = initiator
        self.n = int(n)

    def __call__(self, k, x, P, z, variances, usable, forced):
        n = self.n
        x = np.asarray(x, dtype=float)
        P = np.asarray(P, dtype=float)
        new = self.initiator(k, x[:n], P[:n, :n], z, variances, usable, forced)
        if new is None:
            return None
        xk, Pk = new
        G = np.linalg.solve(P[:n, :n], P[:n, n:]).T                  # P_ck P_kk⁻¹ (P_kk symmetric)
        x_out = x.copy()
        x_out[:n] = xk
        x_out[n:] = x[n:] + G @ (xk - x[:n])
        P_out = np.empty_like(P)
        P_out[:n, :n] = Pk
        P_out[n:, :n] = G @ Pk
        P_out[:n, n:] = P_out[n:, :n].T
        P_out[n:, n:] = P[n:, n:] - G @ P[:n, n:] + G @ Pk @ G.T
        return x_out, 0.5 * (P_out + P_out.T)
