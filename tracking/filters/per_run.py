"""A filter with filterpy's names, one object per run, as a stack for the one filter loop.

A user registers a factory ``(obs, process, config, x0, P0)`` returning an object with filterpy's names (``x``,
``P``, ``predict(u=None)``, ``update(z, R=R[, mask=, offset=])``, then ``y``, ``S`` and optionally ``SI``;
:mod:`tracking.filters.protocol`). :class:`PerRunStack` builds B of them and presents them to
:func:`tracking.filters.loop.run_filters` through the stack interface of :mod:`tracking.filters.kalman`
(``x`` (B, nx), ``P`` (B, nx, nx), ``predict(rows, u)``, ``update(rows, z, R, cols, offsets)``,
``set_state(rows, x, P)``), calling each object as the per-run loop always did: ``update(z, R=R)`` with every
observation, ``update(z, R=R, mask=mask, offset=offset)`` with some, ``offset=`` only when the method observes an
earlier instant. The stacks mirror the objects' states after every call; an update is computed by the object,
read, and undone until the loop applies it (so the gate's rejection restores the object's own prior).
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

    @property
    def cholesky_fallbacks(self) -> np.ndarray:
        return np.array([int(getattr(f, "cholesky_fallbacks", 0)) for f in self.filters])

    @property
    def eigen_clips(self) -> np.ndarray:
        return np.array([int(getattr(f, "eigen_clips", 0)) for f in self.filters])

    def mirror(self, b: int) -> None:
        f = self.filters[b]
        self.x[b], self.P[b] = np.reshape(f.x, self.nx), f.P

    def set_state(self, rows, x: np.ndarray, P: np.ndarray) -> None:
        """Assign x, P through the objects' names (the gate's restored prior, a re-initiation)."""
        rows = as_index(rows, self.B)
        for i, b in enumerate(rows.tolist()):
            f = self.filters[b]
            f.x, f.P = x[i].copy(), P[i].copy()
            self.mirror(b)

    def predict(self, rows, u=None) -> dict:
        """``predict(u)`` of each run ``rows``; {row position: exception} of those that raised."""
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
            f.x, f.P = self.x[b].copy(), self.P[b].copy()
        return Update(y, S, SI, x_new, P_new, failed)
