"""Sparsity the stack filters exploit when a model declares it: observation Jacobians with few nonzero columns and
transitions whose rows copy state entries (the clones of a delayed state, :mod:`tracking.models.delayed_state`).

Both declarations are optional and leave the equations of :mod:`tracking.filters.kalman` unchanged; only the
products are evaluated on the nonzero blocks (the results equal the dense products to rounding, ≈ 1e-16 relative;
``tests/tracking/test_structure.py`` compares them on random stacks):

* **Jacobian columns.** An observation function with a ``jacobian_columns`` attribute (c,) states that h depends on
  those state entries only, so H = [0 … H_c … 0] and, with P (r, n, n),

      P Hᵀ = P[:, c] H_cᵀ,   S = H_c P[c, c] H_cᵀ + R,
      (I − K H) P (I − K H)ᵀ + K R Kᵀ = M + (K R − M[:, c] H_cᵀ) Kᵀ,   M = P − K (H_c P[c, :])

  (the Joseph form, since (I − K H) P (I − K H)ᵀ = M (I − K H)ᵀ): O(n² q) instead of O(n³). Its
  ``h_and_jacobian_columns(X, offsets)`` returns (h, H_c) without the full H; without it H_c is sliced from H.
* **Copy rows** (:class:`CopyPredict`). A process with ``copies`` = (rows, sources) states that row i of F is the
  unit row e_{sources[i]}ᵀ and that Q is zero in those rows and columns (a clone takes the value of another entry,
  with no noise). With the other rows d ("dynamic", F_d their rows on the columns f where F_d is nonzero),

      (F x)_d = F_d x_f,  (F x)_i = x_{s(i)},
      (F P Fᵀ)_dd = (F_d P_f:) F_dᵀ,  (F P Fᵀ)_di = (F_d P_f:)_{s(i)},  (F P Fᵀ)_id = (P_:f F_dᵀ)_{s(i)},
      (F P Fᵀ)_ij = P_{s(i) s(j)},

  the copy blocks by slicing (runs of consecutive rows with consecutive sources), products only for the d rows.
"""

from __future__ import annotations

import numpy as np

from tracking.errors import TrackingError


def as_slice(index: np.ndarray):
    """A sorted index array as the equal ``slice`` when it is a run of consecutive integers (views, no gathers)."""
    index = np.asarray(index, dtype=np.intp)
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


def jacobian_columns(obs, nx: int) -> np.ndarray | None:
    """The declared nonzero Jacobian columns of ``obs`` (sorted, distinct, in [0, nx)), or None if it declares none
    or all of them."""
    cols = getattr(obs, "jacobian_columns", None)
    if cols is None:
        return None
    cols = np.asarray(cols, dtype=np.intp)
    if cols.ndim != 1 or not cols.size or np.any(np.diff(cols) <= 0) or cols[0] < 0 or cols[-1] >= nx:
        raise TrackingError(f"jacobian_columns must be distinct increasing state indices in [0, {nx}), got "
                            f"{cols.tolist()!r}")
    return None if cols.size == nx else cols


def column_observer(obs, cols: np.ndarray):
    """``observe(X, offsets)`` → (h (r, m), H_c (r, m, c)): the observation's ``h_and_jacobian_columns`` if it has
    one, else the columns ``cols`` of its full (batched, or state-by-state) Jacobian."""
    compact = getattr(obs, "h_and_jacobian_columns", None)
    if compact is not None:
        return compact
    batch = getattr(obs, "h_and_jacobian_batch", None)

    def observe(X, offsets):
        if batch is not None:
            h, H = batch(X, offsets)
        else:
            rows = [obs.h_and_jacobian(x, None if offsets is None else offsets[i]) for i, x in enumerate(X)]
            h, H = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
        return h, H[:, :, cols]
    return observe


def joseph_columns(P: np.ndarray, K: np.ndarray, Hc: np.ndarray, cols: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(I − K H) P (I − K H)ᵀ + K R Kᵀ on stacks with H nonzero only in the columns ``cols`` (module docstring).

    Parameters
    ----------
    P : (r, n, n)
    K : (r, n, q)
    Hc : (r, q, c)
        H[:, :, cols].
    cols : (c,) int
    R : (r, q) variances or (r, q, q) matrices
    """
    M = K @ (Hc @ P[:, cols, :])
    np.subtract(P, M, out=M)                                # M = P − K (H P), in place: no n × n temporaries
    KR = K * R[:, None, :] if R.ndim == 2 else K @ R
    out = (KR - M[:, :, cols] @ Hc.swapaxes(1, 2)) @ K.swapaxes(1, 2)
    out += M
    return out


def clone_rows(F: np.ndarray, Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, sources) of the rows of F that copy another entry: row i = e_sᵀ with s ≠ i, and Q zero in row and
    column i (a clone of a delayed state); empty if none. A row copying its own entry (a constant state, e.g. ω
    without yaw noise) is not a clone: models without clones keep their dense products."""
    F = np.asarray(F, dtype=float)
    Q = np.asarray(Q, dtype=float)
    n = F.shape[0]
    ones = F == 1.0
    unit = (np.count_nonzero(F, axis=1) == 1) & ones.any(axis=1)
    sources = np.argmax(ones, axis=1)
    keep = unit & (sources != np.arange(n)) & ~np.any(Q != 0, axis=1) & ~np.any(Q != 0, axis=0)
    return np.flatnonzero(keep), sources[keep]


def copy_runs(rows: np.ndarray, sources: np.ndarray) -> list[tuple[slice, slice]]:
    """(rows, sources) as maximal runs (row slice, source slice) of consecutive rows with consecutive sources."""
    order = np.argsort(rows, kind="stable")
    rows, sources = rows[order], sources[order]
    runs, start = [], 0
    for i in range(1, rows.size + 1):
        if i == rows.size or rows[i] != rows[i - 1] + 1 or sources[i] != sources[i - 1] + 1:
            runs.append((slice(int(rows[start]), int(rows[i - 1]) + 1),
                         slice(int(sources[start]), int(sources[i - 1]) + 1)))
            start = i
    return runs


class CopyPredict:
    """x = F x (+ u), P = F P Fᵀ + Q on stacks for an F whose rows ``rows`` copy the entries ``sources`` (module
    docstring).

    Parameters
    ----------
    F, Q : (n, n)
    rows, sources : (k,) int
        Row i = rows[j] of F is e_{sources[j]}ᵀ; Q is zero in the rows and columns ``rows``.

    Raises
    ------
    TrackingError
        If F or Q does not have that structure.
    """

    def __init__(self, F: np.ndarray, Q: np.ndarray, rows, sources) -> None:
        n = F.shape[0]
        rows = np.asarray(rows, dtype=np.intp)
        sources = np.asarray(sources, dtype=np.intp)
        unit = np.zeros((rows.size, n))
        unit[np.arange(rows.size), sources] = 1.0
        if (rows.shape != sources.shape or rows.ndim != 1 or np.unique(rows).size != rows.size
                or not np.array_equal(F[rows], unit) or np.any(Q[rows] != 0) or np.any(Q[:, rows] != 0)):
            raise TrackingError("copies must name rows of F that are unit rows e_source with zero process noise, "
                                f"got rows {rows.tolist()!r}, sources {sources.tolist()!r}")
        dyn = np.setdiff1d(np.arange(n), rows)
        used = np.flatnonzero(np.any(F[dyn] != 0, axis=0))
        self.dyn, self.used = as_slice(dyn), as_slice(used)
        self.dyn_rows = self.dyn if isinstance(self.dyn, slice) else self.dyn[:, None]   # the d × d block
        Fd = F[dyn][:, used]
        self.Fd = np.ascontiguousarray(Fd)
        self.FdT = np.ascontiguousarray(Fd.T)
        self.Qd = np.ascontiguousarray(Q[dyn][:, dyn])
        self.runs = copy_runs(rows, sources)

    def __call__(self, x: np.ndarray, P: np.ndarray, u=None) -> tuple[np.ndarray, np.ndarray]:
        """(F x (+ u), F P Fᵀ + Q) of stacks x (r, n), P (r, n, n)."""
        d, f, runs = self.dyn, self.used, self.runs
        x_new = np.empty_like(x)
        x_new[:, d] = (x[:, None, f] @ self.FdT)[:, 0]        # one (1, n) product per run: no cross-run BLAS
        P_new = np.empty_like(P)
        FP = self.Fd @ P[:, f, :]                             # F_d P_f: (r, d, n)
        PF = P[:, :, f] @ self.FdT                            # P_:f F_dᵀ (r, n, d)
        P_new[:, self.dyn_rows, d] = FP[:, :, f] @ self.FdT + self.Qd
        for r, s in runs:
            x_new[:, r] = x[:, s]
            P_new[:, d, r] = FP[:, :, s]
            P_new[:, r, d] = PF[:, s, :]
            for r2, s2 in runs:
                P_new[:, r, r2] = P[:, s, s2]
        if u is not None:
            x_new += u
        return x_new, P_new
