"""The one filter loop: B runs' measurement sequences filtered together (:func:`run_filters`; a single run,
:func:`run_filter`, is a stack of one), with predict-only steps, partial updates, the χ² gate, covariance checks,
the divergence test, track (re)initiation and stops on failure written once, for every registered filter.

The filter algebra of a step runs on stacks (:mod:`tracking.filters.kalman` for the built-ins; a user's per-run
filter wrapped by :class:`tracking.filters.per_run.PerRunStack`, :func:`tracking.filters.registry.stack_factory`):

* predict, update, NIS, the χ² gate, the positive-definiteness check and the online divergence test
  (:class:`tracking.filters.numerics.DivergenceMonitor`) run on all runs of a step together; a step where every
  run updates with every observation passes ``rows = slice(None)`` (no index arrays), the common case;
* a step's runs are grouped by their mask of usable observations: the runs with every observation form one group,
  each distinct partial mask another, and each group updates with its own restricted H, R and y (no zero-gain
  rows, no infinite variances);
* R is diag(σ²) or, with ``correlations``, diag(σ) ρ diag(σ) (AoA1's α̂ and d̂_tr share one sensed displacement);
* after an accepted update P must pass a Cholesky factorisation or be positive semi-definite to rounding
  (:func:`tracking.filters.numerics.psd_to_rounding`: a delayed-state covariance is singular by construction);
  otherwise it is repaired and the run is reported diverged;
* the initiator hook is called per run, at the steps where that run asks for it (rare).

(Re)initiation hook
-------------------
``initiators[b]`` is any callable ``initiator(k, x, P, z_k, variances_k, usable_k, forced)`` returning a new
``(x, P)`` or None (keep the filter's). The loop asks it at the first step with a measurement (a track starts), at
the first measured step after steps without an accepted update (a predict-only or gated gap, after which the prior
may be useless) and, with ``forced=True``, at the first measured step after the divergence test fired. A returned
``(x, P)`` replaces the run's state; that step's measurement is consumed by the initiator (no second update with
it), the step counts as updated and re-initialised, and the divergence test starts afresh. The vehicle's
initiator, from the two-step position fix, is :class:`tracking.filters.initiation.FixInitiator`.

A track is *tentative* from the step that starts it (its first accepted update, or a (re)initiation) until an
update at a later step is accepted. A gated update of a tentative track means that its start took an outlier: one
step carries no redundancy against it (four RToF ranges for the four coordinates of two lamps; a wide prior, or
the ungated re-initiation after a divergence, lets the measurement decide), so the outlier was absorbed and the
next, correct measurement is rejected. The loop then asks the initiator with ``forced=True`` at the next measured
step, as after a divergence, instead of waiting for ``divergence_gated_run`` rejected updates; the step is counted
as re-initialised, not as a divergence. For a consistent filter it fires with the gate's own false-alarm
probability, once per track start.
"""

from __future__ import annotations

import time
import warnings

import numpy as np
import scipy.linalg

from tracking.errors import TrackingError
from tracking.filters.kalman import ALL, Update, as_index
from tracking.filters.numerics import DivergenceMonitor, gate_thresholds, not_positive_definite, repair_covariance
from tracking.filters.protocol import FilterConfig, FilterRun, finished_run
from tracking.filters.registry import stack_factory
from tracking.filters.sequences import Sequences, check_sequences

FILTER_ERRORS = (ValueError, np.linalg.LinAlgError)
"""What stops a run (scipy's ``inv`` refuses NaN / inf; a kernel refuses a state)."""


def run_filter(obs, process, config: FilterConfig, x0, P0, z, variances, inputs=None, offsets=None,
               initiator=None, correlations=None, seed=None) -> FilterRun:
    """One run through the one loop (a stack of one): the arguments of :func:`run_filters` without the run axis.

    Parameters
    ----------
    x0 : (nx,)
    P0 : (nx, nx)
    z, variances : (n, m)
    inputs, offsets : (n, nx), optional
    initiator : callable, optional
    correlations : (n, m, m), optional
    seed : int or numpy.random.SeedSequence, optional
        The run's seed of a filter with its own generator (``seeds`` of :func:`run_filters`).
    """
    def one(a):
        return None if a is None else np.asarray(a, dtype=float)[None]

    z = np.asarray(z, dtype=float)
    m = obs.n_obs
    if z.ndim != 2 or z.shape[1] != m or np.shape(variances) != z.shape:
        raise TrackingError(f"z and variances must have shape (n, {m}) for method {obs.name!r}, got {z.shape} and "
                            f"{np.shape(variances)}")
    return run_filters(obs, process, config, one(x0), one(P0), z[None], one(variances), one(inputs), one(offsets),
                       [initiator], one(correlations), per_state=True, seeds=None if seed is None else [seed])[0]


def run_filters(obs, process, config: FilterConfig, x0, P0, z, variances, inputs=None, offsets=None,
                initiators=None, correlations=None, per_state: bool = False, seeds=None,
                keep: int | None = None) -> list[FilterRun]:
    """Filter B measurement sequences together (module docstring): update at step 0, then predict + update.

    Parameters
    ----------
    obs
        Observation function (:class:`tracking.methods.observation.ObservationFunction` or any object with its
        names: ``name``, ``n_obs``, ``angular``, ``h_and_jacobian``, ``h_batch``).
    process
        ``F``, ``Q``, ``dt`` of any state dimension nx.
    config : FilterConfig
        ``config.kind`` is any registered filter (:func:`tracking.filters.registry.stack_factory`).
    x0 : (B, nx)
        Prior means at step 0.
    P0 : (B, nx, nx) or (nx, nx)
        Prior covariances (positive definite, or semi-definite to rounding).
    z : (B, n, m)
        Measurements [m or rad]; NaN entries are missing (a row of NaN gives a predict-only step).
    variances : (B, n, m)
        σ_w² per observation; entries that are not finite and > 0 are left out too.
    inputs : (B, n, nx), optional
        Known additive input of the process model: the prediction to step k is F x + inputs[k] (row 0 unused).
    offsets : (B, n, nx), optional
        Known previous-state offsets per step for methods observing the previous instant (AoA1 without a delayed
        state): ``offsets[k] = F⁻¹ inputs[k]``.
    initiators : sequence of B initiator hooks (or None entries), optional
    correlations : (B, n, m, m), optional
        Correlation matrices of the observations' errors: R = diag(σ) ρ diag(σ), σ² = ``variances``.
    per_state : bool
        Linearise with the observation function's single-state ``h_and_jacobian`` per run instead of its stacked
        ``h_and_jacobian_batch`` (:class:`PerState`): the faster call for a stack of one (a single tracked run).
        The two agree to rounding (≈ 1e-14), not bit for bit, so a Monte Carlo study, whose runs must not depend on
        the chunk they are computed in, leaves it False for every chunk, a chunk of one included. A filter whose
        class sets ``stacked_observation`` (the particle filter: its particles are a stack) keeps the stacked
        calls; a filter with a ``particle_cloud()`` has it recorded after every step (``FilterRun.particles``)
        only here, for the recording of a single tracked run.
    seeds : sequence of B seeds (int or numpy.random.SeedSequence), optional
        Each run's seed, given to a filter whose class sets ``takes_seeds`` (the particle filter's per-run
        generators; the studies pass each run's filter child, :func:`tracking.studies.seeds.filter_seed`, so a
        run's numbers do not depend on its chunk); the deterministic filters take none.
    keep : int, optional
        Record only the first ``keep`` state components (x[:keep], P[:keep, :keep], and of the particle cloud) per
        step; None: all. A delayed-state filter keeps its current state: its clones are what the filter needs, not
        what a run reports, and recording them costs (B, n, nx, nx) memory (AoA1 at a 100 ms baseline on `join`:
        nx = 66).

    Returns
    -------
    list of FilterRun
        One per run; a run's numbers do not depend on the other runs of the stack; ``wall_time`` is the loop's
        over B.
    """
    nx = int(np.shape(process.F)[0])
    seq = check_sequences(obs, nx, z, variances, inputs, offsets, correlations)
    B = seq.z.shape[0]
    x0 = np.asarray(x0, dtype=float)
    P0 = np.asarray(P0, dtype=float)
    if P0.ndim == 2:
        P0 = np.broadcast_to(P0, (B, nx, nx))
    if initiators is None:
        initiators = [None] * B
    if len(initiators) != B:
        raise TrackingError(f"initiators must hold one hook (or None) per run ({B}), got {len(initiators)}")
    if keep is not None and not 1 <= int(keep) <= nx:
        raise TrackingError(f"keep must lie in 1..{nx} (the state dimension), got {keep!r}")
    cls = stack_factory(config.kind)
    stacked = getattr(cls, "stacked_observation", False)
    args = (PerState(obs) if per_state and not stacked else obs, process, config, x0, P0)
    if getattr(cls, "takes_seeds", False):
        if seeds is not None and len(seeds) != B:
            raise TrackingError(f"seeds must hold one seed per run ({B}), got {len(seeds)}")
        filt = cls(*args, seeds=seeds)
    else:
        filt = cls(*args)
    return FilterLoop(filt, obs, config, seq, list(initiators), nx if keep is None else int(keep),
                      cloud=per_state).run()


class PerState:
    """An observation function without its stacked linearisation (``run_filters(..., per_state=True)``): the
    filters then call its single-state ``h_and_jacobian`` per run; every other name is the wrapped one's."""

    def __init__(self, obs) -> None:
        self.obs = obs
        self.h_and_jacobian = obs.h_and_jacobian          # bound once: the per-step call skips __getattr__

    def __getattr__(self, name: str):
        if name in ("h_and_jacobian_batch", "h_and_jacobian_columns"):
            raise AttributeError(name)
        return getattr(self.obs, name)


class FilterLoop:
    """The state and outputs of one :func:`run_filters` call, and its step."""

    def __init__(self, filt, obs, config: FilterConfig, seq: Sequences, initiators: list, keep: int,
                 cloud: bool = False) -> None:
        self.filt, self.config, self.seq, self.initiators = filt, config, seq, initiators
        z, variances = seq.z, seq.variances
        B, n, m = z.shape
        nx = self.keep = keep
        self.B, self.n, self.m = B, n, m
        self.arange = np.arange(B)
        self.gate = gate_thresholds(config.gate_probability, m)
        self.usable = usable = np.isfinite(z) & np.isfinite(variances) & (variances > 0)
        self.full = usable.all(axis=2)
        some = usable.any(axis=2) & ~self.full
        self.attempt = self.full | some
        self.dof = np.where(self.full, m, usable.sum(axis=2) * some)
        self.xs = np.full((B, n, nx), np.nan)
        self.Ps = np.full((B, n, nx, nx), np.nan)
        self.innov = np.full((B, n, m), np.nan)
        self.innov_var = np.full((B, n, m), np.nan)
        # the full S (not only its diagonal): the whiteness test whitens ν_k with S_k's Cholesky factor afterwards,
        # once per run, which costs less than a factorisation per step here
        self.innov_cov = np.full((B, n, m, m), np.nan)
        self.nis = np.full((B, n), np.nan)
        self.updated = np.zeros((B, n), dtype=bool)
        self.gated = np.zeros((B, n), dtype=bool)
        self.not_pd = np.zeros((B, n), dtype=bool)
        self.reinit = np.zeros((B, n), dtype=bool)
        self.div_step = np.full(B, -1)
        self.reasons = [""] * B
        self.stopped = np.full(B, -1)
        self.alive = np.ones(B, dtype=bool)
        self.n_alive = B
        self.has_init = np.array([h is not None for h in initiators])
        self.any_init = bool(self.has_init.any())
        self.ask = self.has_init.copy()
        self.forced = np.zeros(B, dtype=bool)
        self.started = np.zeros(B, dtype=bool)
        self.tentative = np.zeros(B, dtype=bool)     # the track's start is not yet confirmed by a later update
        self.n_started = 0
        self.monitor = DivergenceMonitor(B, config.divergence_window, config.divergence_probability,
                                         config.divergence_gated_run)
        self.why_nis = (f"NIS persistently excessive: its sum over the last {config.divergence_window} accepted "
                        f"updates exceeds the {1 - config.divergence_probability:.6g} quantile of chi2(sum dof)")
        self.why_gated = f"{config.divergence_gated_run} consecutive updates rejected by the chi2 gate"
        # a filter with modes (the IMM) has its mode probabilities recorded after every step
        modes = getattr(filt, "mode_probability", None)
        self.mode_p = None if modes is None else np.full((B, n, np.shape(modes)[1]), np.nan)
        # a particle filter's thinned cloud, for a single tracked run's recording only (run_filters' per_state)
        self.cloud = None
        if cloud and hasattr(filt, "particle_cloud"):
            self.cloud = np.full((B, n, filt.particle_cloud().shape[1], keep), np.nan)

    def run(self) -> list[FilterRun]:
        filt, seq = self.filt, self.seq
        inputs = seq.inputs
        every = self.full.all(axis=0).tolist()               # every run has every observation
        t0 = time.perf_counter()
        for k in range(self.n):
            if k:
                rows = ALL if self.n_alive == self.B else np.flatnonzero(self.alive)
                failed = filt.predict(rows, None if inputs is None else inputs[rows, k])
                for i, exc in failed.items():
                    self.stop(int(as_index(rows, self.B)[i]), k, exc)
            if every[k] and self.n_alive == self.B and not np.count_nonzero(self.ask):
                self.update_group(ALL, None, k)                  # the common step: no index arrays
            else:
                self.step(k)
            if self.keep == filt.x.shape[1]:
                self.xs[:, k] = filt.x
                self.Ps[:, k] = filt.P
            else:
                self.xs[:, k] = filt.x[:, :self.keep]
                self.Ps[:, k] = filt.P[:, :self.keep, :self.keep]
            if self.mode_p is not None:
                self.mode_p[:, k] = filt.mode_probability
            if self.cloud is not None:
                self.cloud[:, k] = filt.particle_cloud()[:, :, :self.keep]
        wall = (time.perf_counter() - t0) / max(self.B, 1)
        fallbacks, clips = filt.cholesky_fallbacks, filt.eigen_clips
        return [finished_run(self.xs[b], self.Ps[b], self.innov[b], self.innov_var[b], self.nis[b], self.dof[b],
                             self.updated[b], self.gated[b], self.not_pd[b], self.reinit[b], self.usable[b],
                             int(self.stopped[b]), int(self.div_step[b]), self.reasons[b], int(fallbacks[b]),
                             int(clips[b]), wall, None if self.mode_p is None else self.mode_p[b],
                             self.innov_cov[b], None if self.cloud is None else self.cloud[b])
                for b in range(self.B)]

    def step(self, k: int) -> None:
        """Step k's initiations and updates of the live runs, grouped by their masks of usable observations."""
        alive, filt, seq = self.alive, self.filt, self.seq
        att = self.attempt[:, k] & alive
        done = np.zeros(self.B, dtype=bool)
        for b in np.flatnonzero(att & self.ask).tolist():
            try:
                new = self.initiators[b](k, filt.x[b].copy(), filt.P[b].copy(), seq.z[b, k], seq.variances[b, k],
                                         self.usable[b, k], bool(self.forced[b]))
            except FILTER_ERRORS as exc:
                self.stop(b, k, exc)
                continue
            if new is not None:
                filt.set_state([b], np.asarray(new[0], dtype=float)[None], np.asarray(new[1], dtype=float)[None])
                self.reinit[b, k] = self.updated[b, k] = done[b] = True
                self.monitor.reset([b])
                self.ask[b] = self.forced[b] = False
                self.started[b] = self.tentative[b] = True
                self.n_started = int(np.count_nonzero(self.started))
            else:
                self.ask[b] = self.forced[b]
        upd = att & ~done & alive
        rows_full = np.flatnonzero(upd & self.full[:, k])
        if rows_full.size:
            self.update_group(rows_full, None, k)
        rows_part = np.flatnonzero(upd & ~self.full[:, k])
        if rows_part.size == 1:
            self.update_group(rows_part, np.flatnonzero(self.usable[rows_part[0], k]), k)
        elif rows_part.size:
            patterns, inverse = np.unique(self.usable[rows_part, k], axis=0, return_inverse=True)
            for g, pattern in enumerate(patterns):
                self.update_group(rows_part[inverse.ravel() == g], np.flatnonzero(pattern), k)
        if self.any_init:
            self.ask[~att & alive & self.has_init] = True           # a step without measurement: a gap

    def noise(self, rows, cols, k: int):
        """z (r, q) and R (variances (r, q), or matrices (r, q, q) with correlations) of step k."""
        seq = self.seq
        zz, vv = seq.z[rows, k], seq.variances[rows, k]
        if cols is not None:
            zz, vv = zz[:, cols], vv[:, cols]
        if seq.correlations is None:
            return zz, vv
        rho = seq.correlations[rows, k]
        if cols is not None:
            rho = rho[:, cols][:, :, cols]
        sd = np.sqrt(vv)
        return zz, rho * sd[:, :, None] * sd[:, None, :]

    def update_group(self, rows, cols, k: int) -> None:
        """One measurement update of the runs ``rows`` (index array, or ALL) on the observations ``cols`` (None:
        all), with the gate, the covariance check and the divergence rules."""
        seq = self.seq
        zz, R = self.noise(rows, cols, k)
        q = self.m if cols is None else cols.size
        up = self.safe_update(rows, zz, R, cols, None if seq.offsets is None else seq.offsets[rows, k])
        y, S, SI, x_new, P_new = up.y, up.S, up.SI, up.x, up.P
        if up.failed:
            rows = as_index(rows, self.B)
            ok = np.ones(rows.size, dtype=bool)
            ok[list(up.failed)] = False
            for i, exc in up.failed.items():
                self.stop(int(rows[i]), k, exc)
            rows, y, S, SI, x_new, P_new = rows[ok], y[ok], S[ok], SI[ok], x_new[ok], P_new[ok]
        value = ((y[:, None, :] @ SI) @ y[:, :, None])[:, 0, 0]
        diag = S.diagonal(0, 1, 2)
        if cols is None:
            self.innov[rows, k] = y
            self.innov_var[rows, k] = diag
            self.innov_cov[rows, k] = S
        else:
            self.innov[rows[:, None], k, cols[None, :]] = y
            self.innov_var[rows[:, None], k, cols[None, :]] = diag
            self.innov_cov[rows[:, None, None], k, cols[None, :, None], cols[None, None, :]] = S
        self.nis[rows, k] = value
        acc = value <= self.gate[q]                         # also rejects a NaN NIS
        every = np.count_nonzero(acc) == acc.size
        if every:
            ra, va = rows, value
        else:
            rows = as_index(rows, self.B)
            keep = self.refused(rows, S, value, k)
            if keep is not None:
                acc, rows, value, x_new, P_new = acc[keep], rows[keep], value[keep], x_new[keep], P_new[keep]
            ra, va, x_new, P_new = rows[acc], value[acc], x_new[acc], P_new[acc]
        self.updated[ra, k] = True
        if self.n_started < self.B:
            self.tentative[ra] = ~self.started[ra]
            self.started[ra] = True
            self.n_started = int(np.count_nonzero(self.started))
        else:
            self.tentative[ra] = False
        bad = not_positive_definite(P_new)
        if bad is not None:
            ra, va, x_new, P_new = self.repair(as_index(ra, self.B), va, x_new, P_new, bad, k)
        self.filt.set_state(ra, x_new, P_new)
        fired = self.monitor.accepted(ra, va, q)
        if fired is not None:
            self.diverge(as_index(ra, self.B)[fired], k, self.why_nis)
        if every or np.count_nonzero(acc) == acc.size:
            return
        rg = rows[~acc]                                     # gated: the prior stays
        self.gated[rg, k] = True
        fired = self.monitor.gated(rg)
        self.ask[rg] = self.has_init[rg]                    # no accepted update: a gap
        self.forced[rg] |= self.tentative[rg] & self.has_init[rg]   # the start took an outlier: re-initiate at once
        if fired.any():
            self.diverge(rg[fired], k, self.why_gated)

    def refused(self, rows: np.ndarray, S: np.ndarray, value: np.ndarray, k: int):
        """Stop the runs whose NIS is not finite: S is non-finite or singular to working precision (where
        filterpy's ``inv`` raises, scipy's reason is given); returns the mask of the others, or None if every run
        stays."""
        keep = None
        for i in np.flatnonzero(~np.isfinite(value)).tolist():
            exc = np.linalg.LinAlgError("the innovation covariance S is singular to working precision (NIS not "
                                        "finite)")
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    scipy.linalg.inv(S[i])
            except (ValueError, np.linalg.LinAlgError) as refusal:
                exc = refusal
            self.stop(int(rows[i]), k, exc)
            if keep is None:
                keep = np.ones(rows.size, dtype=bool)
            keep[i] = False
        return keep

    def repair(self, ra: np.ndarray, va: np.ndarray, x_new: np.ndarray, P_new: np.ndarray, bad: np.ndarray,
               k: int):
        """Repair the covariances that lost positive definiteness; returns the runs, NIS and posteriors of those
        still alive."""
        keep = np.ones(ra.size, dtype=bool)
        P_new = P_new.copy()
        for i in np.flatnonzero(bad).tolist():
            b = int(ra[i])
            self.not_pd[b, k] = True
            try:
                P_new[i] = repair_covariance(P_new[i], self.config.eig_floor)
            except FILTER_ERRORS as exc:
                self.stop(b, k, exc)
                keep[i] = False
                continue
            if self.div_step[b] < 0:
                self.div_step[b], self.reasons[b] = k, "covariance P lost positive definiteness (repaired)"
        return ra[keep], va[keep], x_new[keep], P_new[keep]

    def safe_update(self, rows, z, R, cols, offsets) -> Update:
        """``filt.update(...)``; if the stack raises (an observation kernel refusing a state), run by run."""
        try:
            return self.filt.update(rows, z, R, cols, offsets)
        except FILTER_ERRORS:
            pass
        rows = as_index(rows, self.B)
        r, q = z.shape
        nx = self.xs.shape[2]
        y, S, SI = np.full((r, q), np.nan), np.full((r, q, q), np.nan), np.full((r, q, q), np.nan)
        x_new, P_new = np.full((r, nx), np.nan), np.full((r, nx, nx), np.nan)
        failed = {}
        for i in range(r):
            try:
                one = self.filt.update(rows[i:i + 1], z[i:i + 1], R[i:i + 1], cols,
                                       None if offsets is None else offsets[i:i + 1])
            except FILTER_ERRORS as exc:
                failed[i] = exc
                continue
            if one.failed:
                failed[i] = one.failed[0]
            else:
                y[i], S[i], SI[i], x_new[i], P_new[i] = one.y[0], one.S[0], one.SI[0], one.x[0], one.P[0]
        return Update(y, S, SI, x_new, P_new, failed)

    def stop(self, b: int, k: int, exc: Exception) -> None:
        if self.alive[b]:
            self.n_alive -= 1
        self.alive[b] = False
        self.stopped[b] = k
        self.reasons[b] = f"filter failed at step {k} ({type(exc).__name__}: {exc}); filtering stopped"

    def diverge(self, rows: np.ndarray, k: int, why: str) -> None:
        for b in rows.tolist():
            if self.div_step[b] < 0:
                self.div_step[b], self.reasons[b] = k, why
        self.monitor.reset(rows)
        self.ask[rows] = self.forced[rows] = self.has_init[rows]
