"""A filter with filterpy's names, one object per run, as a stack for the one filter loop.

A user registers a factory ``(obs, process, config, x0, P0)`` returning an object with filterpy's names (``x``,
``P``, ``predict(u=None)``, ``update(z, R=R[, mask=, offset=])``, then ``y``, ``S`` and optionally ``SI``;
:mod:`tracking.filters.protocol`). :class:`PerRunStack` builds B of them and presents them to
:func:`tracking.filters.loop.run_filters` through the stack interface of :mod:`tracking.filters.kalman`
(``x`` (B, nx), ``P`` (B, nx, nx), ``predict(rows, u)``, ``update(rows, z, R, cols, offsets)``,
``set_state(rows, x, P)``), calling each object as the per-run loop always did: ``update(z, R=R)`` with every
observation, ``update(z, R=R, mask=mask, offset=offset)`` with some, ``offset=`` only when the method observes an
earlier instant. The stacks mirror the objects' states after every call. An update is computed by the object and
read; the stack keeps showing the prior until the loop applies the update (:meth:`PerRunStack.set_state` with the
object's own posterior keeps the object as the update left it: a filter with hidden state, such as the IMM's modes
and their probabilities, is not reset by an assignment of what it already holds), and an update the loop does not
apply (the gate's rejection) is undone by assigning the prior back before the object's next call.
"""

from __future__ import annotations

import numpy as np

from tracking.filters.kalman import Update, as_index

FILTER_ERRORS = (ValueError, np.linalg.LinAlgError)
"""What a per-run filter raises where its run stops (scipy's ``inv`` refuses NaN / inf)."""


class PerRunStack:
    """B per-run filters behind the stack interface (module docstring).

    Parameters
    ----------
    factory
        The registered factory ``(obs, process, config, x0 (nx,), P0 (nx, nx))``.
    obs, process, config
        As for the factory.
    x0 : (B, nx)
    P0 : (B, nx, nx)
    """

    def __init__(self, factory, obs, process, config, x0, P0) -> None:
        x0 = np.asarray(x0, dtype=float)
        P0 = np.asarray(P0, dtype=float)
        self.B, self.nx = x0.shape
        self.m = obs.n_obs
        self.filters = [factory(obs, process, config, x0[b], P0[b]) for b in range(self.B)]
        self.x = np.array([np.asarray(f.x, dtype=float).reshape(self.nx) for f in self.filters])
        self.P = np.array([np.asarray(f.P, dtype=float) for f in self.filters])
        self.si = None                                       # whether the filters keep SI = S⁻¹
        self.pending: dict[int, tuple] = {}                  # run → (prior x, prior P, posterior x, posterior P)

    @property
    def cholesky_fallbacks(self) -> np.ndarray:
        return np.array([int(getattr(f, "cholesky_fallbacks", 0)) for f in self.filters])

    @property
    def eigen_clips(self) -> np.ndarray:
        return np.array([int(getattr(f, "eigen_clips", 0)) for f in self.filters])

    def mirror(self, b: int) -> None:
        f = self.filters[b]
        self.x[b], self.P[b] = np.reshape(f.x, self.nx), f.P

    def settle(self) -> None:
        """Undo the updates the loop did not apply: the objects get their priors back (module docstring)."""
        for b, (x0, P0, _, _) in self.pending.items():
            f = self.filters[b]
            f.x, f.P = x0.copy(), P0.copy()
            self.mirror(b)
        self.pending.clear()

    def set_state(self, rows, x: np.ndarray, P: np.ndarray) -> None:
        """Assign x, P through the objects' names (an accepted update, a repaired covariance, a re-initiation); an
        object that already holds exactly that state from its own update keeps it untouched."""
        rows = as_index(rows, self.B)
        for i, b in enumerate(rows.tolist()):
            f = self.filters[b]
            held = self.pending.pop(b, None)
            if held is not None and np.array_equal(held[2], x[i]) and np.array_equal(held[3], P[i]):
                self.mirror(b)
                continue
            f.x, f.P = x[i].copy(), P[i].copy()
            self.mirror(b)
        self.settle()

    @property
    def mode_probability(self) -> np.ndarray | None:
        """(B, r): each object's ``mode_probability`` (the IMM's), None when the objects have none."""
        self.settle()
        if getattr(self.filters[0], "mode_probability", None) is None:
            return None
        return np.array([np.asarray(f.mode_probability, dtype=float) for f in self.filters])

    def predict(self, rows, u=None) -> dict:
        """``predict(u)`` of each run ``rows``; {row position: exception} of those that raised."""
        self.settle()
        failed = {}
        for i, b in enumerate(as_index(rows, self.B).tolist()):
            try:
                self.filters[b].predict(None if u is None else u[i])
            except FILTER_ERRORS as exc:
                failed[i] = exc
                continue
            self.mirror(b)
        return failed

    def update(self, rows, z: np.ndarray, R: np.ndarray, cols, offsets=None) -> Update:
        """``update`` of each run ``rows`` with z (r, q), R (variances (r, q) or matrices (r, q, q)) on the
        observations ``cols``; the objects are set back to their priors (the loop applies the posteriors its gate
        accepts, :meth:`set_state`)."""
        r, q = z.shape
        y, S, SI = np.full((r, q), np.nan), np.full((r, q, q), np.nan), np.full((r, q, q), np.nan)
        x_new, P_new = np.full((r, self.nx), np.nan), np.full((r, self.nx, self.nx), np.nan)
        mask = None
        if cols is not None:
            mask = np.zeros(self.m, dtype=bool)
            mask[cols] = True
        failed = {}
        for i, b in enumerate(as_index(rows, self.B).tolist()):
            f = self.filters[b]
            Ri = np.diag(R[i]) if R.ndim == 2 else R[i]
            off = None if offsets is None else offsets[i]
            try:
                if mask is None and off is None:
                    f.update(z[i], R=Ri)
                elif mask is None:
                    f.update(z[i], R=Ri, offset=off)
                else:
                    f.update(z[i], R=Ri, mask=mask, offset=off)
                y[i], S[i] = np.reshape(f.y, q), f.S
                if self.si is None:
                    self.si = getattr(f, "SI", None) is not None
                SI[i] = f.SI if self.si else np.linalg.inv(S[i])
            except FILTER_ERRORS as exc:
                failed[i] = exc
                continue
            x_new[i], P_new[i] = np.reshape(f.x, self.nx), f.P
            self.pending[b] = (self.x[b].copy(), self.P[b].copy(), x_new[i].copy(), P_new[i].copy())
        return Update(y, S, SI, x_new, P_new, failed)
