"""Filter the measurement sequences of B runs at once: :func:`run_filter_batched`, run by run the same loop as
:func:`tracking.filters.run.run_filter` (predict-only steps, partial updates, the χ² gate, covariance checks, the
divergence test, track (re)initiation and stops on failure), with the filter algebra of all runs of a step done
on stacks (:mod:`tracking.filters.batched`).

What is vectorised and what is not
----------------------------------
* predict, update, NIS, the χ² gate, the positive-definiteness check and the online divergence test
  (:class:`BatchedDivergenceMonitor`, the rules of :class:`tracking.filters.numerics.DivergenceMonitor` on arrays)
  run on all runs of a step together;
* a step's runs are grouped by their mask of usable observations: the runs with every observation form one group,
  each distinct partial mask another, and each group updates with its own restricted H, R and y — exactly the
  partial update of the per-run path (no zero-gain rows, no infinite variances);
* the initiator hook is called per run, at the steps where that run asks for it (a track start, a gap, a start
  that took an outlier, after a divergence): rare, and the initiator (:class:`tracking.filters.initiation.FixInitiator`)
  is itself per run;
* the covariance repair and the UKF's square-root fallbacks run per run, only for the runs that need them.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.linalg.lapack import dpotrf

from tracking.errors import TrackingError
from tracking.filters.chi2 import chi2_isf
from tracking.filters.numerics import gate_thresholds, repair_covariance
from tracking.filters.protocol import FilterConfig, FilterRun, finished_run
from tracking.filters.registry import get_batched_filter

FILTER_ERRORS = (ValueError, np.linalg.LinAlgError)
"""What stops a run (as in :func:`tracking.filters.run.run_filter`)."""


class BatchedDivergenceMonitor:
    """:class:`tracking.filters.numerics.DivergenceMonitor` for B runs: per-run ring buffers of the last
    ``window`` accepted NIS and their dof, the running sums (same order of additions as the per-run deque) and the
    run length of gated updates."""

    def __init__(self, B: int, window: int, probability: float, gated_run: int = 20) -> None:
        self.window = int(window)
        self.probability = float(probability)
        self.gated_run = int(gated_run)
        self.nis = np.zeros((B, self.window))
        self.dof = np.zeros((B, self.window), dtype=np.int64)
        self.count = np.zeros(B, dtype=np.int64)
        self.head = np.zeros(B, dtype=np.int64)
        self.sum = np.zeros(B)
        self.dof_sum = np.zeros(B, dtype=np.int64)
        self.run = np.zeros(B, dtype=np.int64)
        self.thresholds: dict[int, float] = {}

    def reset(self, rows) -> None:
        self.count[rows] = self.head[rows] = self.dof_sum[rows] = self.run[rows] = 0
        self.sum[rows] = 0.0

    def threshold(self, dof: np.ndarray) -> np.ndarray:
        out = np.empty(dof.shape)
        for i, d in enumerate(dof.tolist()):
            thr = self.thresholds.get(d)
            if thr is None:
                thr = self.thresholds[d] = float(chi2_isf(self.probability, d))
            out[i] = thr
        return out

    def accepted(self, rows: np.ndarray, nis: np.ndarray, dof: int) -> np.ndarray:
        """Accepted updates of the runs ``rows`` (NIS (r,), ``dof`` each); True where rule 1 fires."""
        self.run[rows] = 0
        pos = self.head[rows]
        full = self.count[rows] == self.window
        s = self.sum[rows] + nis
        ds = self.dof_sum[rows] + dof
        s = np.where(full, s - self.nis[rows, pos], s)
        ds = np.where(full, ds - self.dof[rows, pos], ds)
        self.nis[rows, pos] = nis
        self.dof[rows, pos] = dof
        self.head[rows] = (pos + 1) % self.window
        count = np.minimum(self.count[rows] + 1, self.window)
        self.count[rows] = count
        self.sum[rows], self.dof_sum[rows] = s, ds
        fired = np.zeros(rows.size, dtype=bool)
        at = np.flatnonzero(count == self.window)
        if at.size:
            fired[at] = s[at] > self.threshold(ds[at])
        return fired

    def gated(self, rows: np.ndarray) -> np.ndarray:
        """Gated updates of the runs ``rows``; True where rule 2 fires."""
        self.run[rows] += 1
        return self.run[rows] >= self.gated_run


def safe_predict(filt, rows: np.ndarray, u) -> dict:
    """``filt.predict(rows, u)``; if the stack raises, run by run. Returns {row position: exception}."""
    try:
        return filt.predict(rows, u)
    except FILTER_ERRORS:
        pass
    failed = {}
    for i in range(rows.size):
        try:
            f = filt.predict(rows[i:i + 1], None if u is None else u[i:i + 1])
        except FILTER_ERRORS as exc:
            f = {0: exc}
        if f:
            failed[i] = f[0]
    return failed


def safe_update(filt, rows: np.ndarray, z, var, cols, offsets):
    """``filt.update(...)``; if the stack raises (an observation kernel refusing a state), run by run.
    Returns (y, S, SI, {row position: exception})."""
    try:
        return filt.update(rows, z, var, cols, offsets)
    except FILTER_ERRORS:
        pass
    r, q = z.shape
    y, S, SI = np.full((r, q), np.nan), np.full((r, q, q), np.nan), np.full((r, q, q), np.nan)
    failed = {}
    for i in range(r):
        try:
            yi, Si, SIi, fi = filt.update(rows[i:i + 1], z[i:i + 1], var[i:i + 1], cols,
                                          None if offsets is None else offsets[i:i + 1])
        except FILTER_ERRORS as exc:
            fi = {0: exc}
        if fi:
            failed[i] = fi[0]
        else:
            y[i], S[i], SI[i] = yi[0], Si[0], SIi[0]
    return y, S, SI, failed


def check_inputs(obs, nx: int, z, variances, inputs, offsets):
    z = np.asarray(z, dtype=float)
    variances = np.asarray(variances, dtype=float)
    m = obs.n_obs
    if z.ndim != 3 or z.shape[2] != m or variances.shape != z.shape:
        raise TrackingError(f"z and variances must have shape (B, n, {m}) for method {obs.name!r}, got {z.shape} "
                            f"and {variances.shape}")
    B, n = z.shape[:2]
    if inputs is not None:
        inputs = np.asarray(inputs, dtype=float)
        if inputs.shape != (B, n, nx) or not np.all(np.isfinite(inputs[:, 1:])):
            raise TrackingError(f"inputs must be a finite array of shape ({B}, {n}, {nx}), got shape "
                                f"{inputs.shape}")
    if offsets is not None:
        offsets = np.asarray(offsets, dtype=float)
        if offsets.shape != (B, n, nx) or not np.all(np.isfinite(offsets)):
            raise TrackingError(f"offsets must be a finite array of shape ({B}, {n}, {nx}), got shape "
                                f"{offsets.shape}")
    return z, variances, inputs, offsets


def run_filter_batched(obs, process, config: FilterConfig, x0, P0, z, variances, inputs=None, offsets=None,
                       initiators=None) -> list[FilterRun]:
    """:func:`tracking.filters.run.run_filter` for B runs at once (module docstring); one :class:`FilterRun` per run.

    Parameters
    ----------
    obs, process, config
        As for :func:`~tracking.filters.run.run_filter`; ``config.kind`` must have a batched form
        (:func:`tracking.filters.registry.get_batched_filter`).
    x0 : (B, nx)
    P0 : (B, nx, nx) or (nx, nx)
    z, variances : (B, n, m)
    inputs, offsets : (B, n, nx), optional
    initiators : sequence of B initiator hooks (or None entries), optional

    Returns
    -------
    list of FilterRun
        Run b's equals ``run_filter`` on run b's arguments (to rounding); its ``wall_time`` is the batch's over B.
    """
    nx = int(np.shape(process.F)[0])
    z, variances, inputs, offsets = check_inputs(obs, nx, z, variances, inputs, offsets)
    B, n, m = z.shape
    x0 = np.asarray(x0, dtype=float)
    P0 = np.asarray(P0, dtype=float)
    if P0.ndim == 2:
        P0 = np.broadcast_to(P0, (B, nx, nx))
    if initiators is None:
        initiators = [None] * B
    if len(initiators) != B:
        raise TrackingError(f"initiators must hold one hook (or None) per run ({B}), got {len(initiators)}")
    filt = get_batched_filter(config.kind)(obs, process, config, x0, P0)
    gate = gate_thresholds(config.gate_probability, m)
    usable = np.isfinite(z) & np.isfinite(variances) & (variances > 0)
    full = usable.all(axis=2)
    some = usable.any(axis=2) & ~full
    attempt = full | some

    xs = np.full((B, n, nx), np.nan)
    Ps = np.full((B, n, nx, nx), np.nan)
    innov = np.full((B, n, m), np.nan)
    innov_var = np.full((B, n, m), np.nan)
    nis = np.full((B, n), np.nan)
    dof = np.where(full, m, usable.sum(axis=2) * some)
    updated = np.zeros((B, n), dtype=bool)
    gated = np.zeros((B, n), dtype=bool)
    not_pd = np.zeros((B, n), dtype=bool)
    reinit = np.zeros((B, n), dtype=bool)
    div_step = np.full(B, -1)
    reasons = [""] * B
    stopped = np.full(B, -1)
    alive = np.ones(B, dtype=bool)
    has_init = np.array([h is not None for h in initiators])
    ask = has_init.copy()
    forced = np.zeros(B, dtype=bool)
    started = np.zeros(B, dtype=bool)
    tentative = np.zeros(B, dtype=bool)                  # run_filter's tentative track start
    monitor = BatchedDivergenceMonitor(B, config.divergence_window, config.divergence_probability,
                                       config.divergence_gated_run)
    why_nis = (f"NIS persistently excessive: its sum over the last {config.divergence_window} accepted "
               f"updates exceeds the {1 - config.divergence_probability:.6g} quantile of chi2(sum dof)")
    why_gated = f"{config.divergence_gated_run} consecutive updates rejected by the chi2 gate"

    def stop(b: int, k: int, exc: Exception) -> None:
        alive[b] = False
        stopped[b] = k
        reasons[b] = f"filter failed at step {k} ({type(exc).__name__}: {exc}); filtering stopped"

    def diverge(rows, k: int, why: str) -> None:
        for b in rows.tolist():
            if div_step[b] < 0:
                div_step[b], reasons[b] = k, why
        monitor.reset(rows)
        ask[rows] = forced[rows] = has_init[rows]

    t0 = time.perf_counter()
    for k in range(n):
        if k:
            rows = np.flatnonzero(alive)
            failed = safe_predict(filt, rows, None if inputs is None else inputs[rows, k])
            for i, exc in failed.items():
                stop(int(rows[i]), k, exc)
        att = attempt[:, k] & alive
        done = np.zeros(B, dtype=bool)
        for b in np.flatnonzero(att & ask).tolist():
            try:
                new = initiators[b](k, filt.x[b].copy(), filt.P[b].copy(), z[b, k], variances[b, k],
                                    usable[b, k], bool(forced[b]))
            except FILTER_ERRORS as exc:
                stop(b, k, exc)
                continue
            if new is not None:
                filt.x[b], filt.P[b] = new
                reinit[b, k] = updated[b, k] = done[b] = True
                monitor.reset([b])
                ask[b] = forced[b] = False
                started[b] = tentative[b] = True
            else:
                ask[b] = forced[b]
        upd = att & ~done & alive
        groups = []
        rows_full = np.flatnonzero(upd & full[:, k])
        if rows_full.size:
            groups.append((rows_full, None))
        rows_part = np.flatnonzero(upd & ~full[:, k])
        if rows_part.size:
            patterns, inverse = np.unique(usable[rows_part, k], axis=0, return_inverse=True)
            for g, pattern in enumerate(patterns):
                groups.append((rows_part[inverse.ravel() == g], np.flatnonzero(pattern)))
        for rows, cols in groups:
            update_group(filt, rows, cols, k, z, variances, offsets, gate, m, config, monitor, stop, diverge,
                         (innov, innov_var, nis, updated, gated, not_pd, div_step, reasons, ask, has_init,
                          forced, started, tentative),
                         why_nis, why_gated)
        if has_init.any():
            ask[~att & alive & has_init] = True           # a step without measurement: a gap
        live = np.flatnonzero(alive)
        xs[live, k] = filt.x[live]
        Ps[live, k] = filt.P[live]
    wall = (time.perf_counter() - t0) / max(B, 1)
    return [finished_run(xs[b], Ps[b], innov[b], innov_var[b], nis[b], dof[b], updated[b], gated[b], not_pd[b],
                         reinit[b], usable[b], int(stopped[b]), int(div_step[b]), reasons[b],
                         int(filt.cholesky_fallbacks[b]), int(filt.eigen_clips[b]), wall) for b in range(B)]


def update_group(filt, rows, cols, k, z, variances, offsets, gate, m, config, monitor, stop, diverge, out,
                 why_nis, why_gated) -> None:
    """One measurement update of the runs ``rows`` on the observations ``cols`` (None: all), with the gate, the
    PD check and the divergence rules (the body of :func:`tracking.filters.run.run_filter`'s update)."""
    innov, innov_var, nis, updated, gated, not_pd, div_step, reasons, ask, has_init, forced, started, tentative = out
    zz, vv = z[rows, k], variances[rows, k]
    if cols is not None:
        zz, vv = zz[:, cols], vv[:, cols]
    q = m if cols is None else cols.size
    x_prior, P_prior = filt.x[rows].copy(), filt.P[rows].copy()
    y, S, SI, failed = safe_update(filt, rows, zz, vv, cols, None if offsets is None else offsets[rows, k])
    ok = np.ones(rows.size, dtype=bool)
    ok[list(failed)] = False
    y, S, SI = y[ok], S[ok], SI[ok]
    for i, exc in failed.items():
        stop(int(rows[i]), k, exc)
    rows, x_prior, P_prior = rows[ok], x_prior[ok], P_prior[ok]
    value = ((y[:, None, :] @ SI) @ y[:, :, None])[:, 0, 0]
    diag = np.diagonal(S, axis1=1, axis2=2)
    if cols is None:
        innov[rows, k] = y
        innov_var[rows, k] = diag
    else:
        innov[rows[:, None], k, cols[None, :]] = y
        innov_var[rows[:, None], k, cols[None, :]] = diag
    nis[rows, k] = value
    acc = value <= gate[q]                              # also rejects a NaN NIS
    ra = rows[acc]
    updated[ra, k] = True
    tentative[ra] = ~started[ra]
    started[ra] = True
    bad = not_positive_definite(filt.P[ra])
    keep = np.ones(ra.size, dtype=bool)
    for i in np.flatnonzero(bad).tolist():
        b = int(ra[i])
        not_pd[b, k] = True
        try:
            filt.P[b] = repair_covariance(filt.P[b], config.eig_floor)
        except FILTER_ERRORS as exc:
            stop(b, k, exc)
            keep[i] = False
            continue
        if div_step[b] < 0:
            div_step[b], reasons[b] = k, "covariance P lost positive definiteness (repaired)"
    fired = monitor.accepted(ra[keep], value[acc][keep], q)
    if fired.any():
        diverge(ra[keep][fired], k, why_nis)
    rg = rows[~acc]
    if rg.size:
        filt.x[rg], filt.P[rg] = x_prior[~acc], P_prior[~acc]
        gated[rg, k] = True
        fired = monitor.gated(rg)
        ask[rg] = has_init[rg]                          # no accepted update: a gap
        forced[rg] |= tentative[rg] & has_init[rg]      # the start took an outlier: re-initiate at once
        if fired.any():
            diverge(rg[fired], k, why_gated)


def not_positive_definite(P: np.ndarray) -> np.ndarray:
    """(r,) bool: the Cholesky factorisation (LAPACK ``dpotrf``, lower triangle) of P[i] fails."""
    bad = np.zeros(P.shape[0], dtype=bool)
    if not P.shape[0]:
        return bad
    try:
        np.linalg.cholesky(P)
        return bad
    except np.linalg.LinAlgError:
        pass
    for i in range(P.shape[0]):
        bad[i] = dpotrf(P[i], lower=1, clean=0)[1] != 0
    return bad
