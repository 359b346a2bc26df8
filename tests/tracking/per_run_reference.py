"""An independent per-run reference for the one filter loop (:mod:`tracking.filters.loop`): the per-run loop the
project had before the loop over stacks, kept here, for tests only, with its own per-run divergence monitor. It
drives one registered per-run filter object (filterpy's names) step by step: predict-only steps, partial updates,
the χ² gate, covariance checks, the divergence test and track (re)initiation.

(Re)initiation hook
-------------------
``run_filter(..., initiator=...)`` takes any callable ``initiator(k, x, P, z_k, variances_k, usable_k, forced)``
returning a new ``(x, P)`` or None (keep the filter's). The loop asks it at the first step with a measurement
(a track starts), at the first measured step after steps without an accepted update (a predict-only or gated gap,
after which the prior may be useless) and, with ``forced=True``, at the first measured step after the divergence
test fired. A returned ``(x, P)`` is assigned through the protocol's names (``filt.x``, ``filt.P``), so every
registered filter gets it; that step's measurement is consumed by the initiator (no second update with it), the
step counts as updated and re-initialised, and the divergence test starts afresh. The vehicle's initiator, from
the two-step position fix, is :class:`tracking.filters.initiation.FixInitiator`.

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
from collections import deque

import numpy as np
from scipy.linalg.lapack import dpotrf

from tracking.errors import TrackingError
from tracking.filters.chi2 import chi2_isf
from tracking.filters.numerics import gate_thresholds, psd_to_rounding, repair_covariance
from tracking.filters.protocol import FilterConfig, FilterRun, finished_run
from tracking.filters.registry import get_filter


class DivergenceMonitor:
    """Online divergence test of a filter loop, robust to gated outliers.

    Two rules, checked as the loop runs:

    1. **NIS of the accepted updates.** The sum of the NIS over the last ``window`` *accepted* updates exceeds
       the ``1 − probability`` quantile of χ²(Σ dof). A consistent filter's innovations are white, so the windowed
       sum is χ²(Σ dof) and the false-alarm probability per window is ``probability``. Updates rejected by the χ²
       gate do not enter: a gated outlier is an outlier of the measurement, not evidence against the state (the
       test over attempted updates, :func:`nis_divergence`, called every run with gated outliers diverged).
    2. **A run of gated updates.** ``gated_run`` consecutive attempted updates all rejected by the gate: the
       measurements persistently disagree with the state (a bias, a lost track), which rule 1 cannot see since
       nothing is accepted. Without outliers a consistent filter gates an update with probability 1 − p_gate
       (1e-4), so a run of N has probability 1e-4^N; if gross outliers make a step gated with probability g, a run
       has probability g^N, below ``probability`` = 1e-6 for N = 20 as long as g ≤ 0.5 (outliers in fewer than
       16 % of the observations of a 4-observation step, 11 % of a 6-observation one). A persistent bias is
       detected after N = 20 steps (0.1 s at 200 Hz).

    :meth:`accepted` / :meth:`gated` return True when a rule fires; :meth:`reset` starts afresh (after a
    re-initialisation, or after reporting).
    """

    def __init__(self, window: int, probability: float, gated_run: int = 20) -> None:
        self.window = int(window)
        self.probability = float(probability)
        self.gated_run = int(gated_run)
        self._thresholds: dict[int, float] = {}
        self.reset()

    def reset(self) -> None:
        self._nis: deque = deque()
        self._dof: deque = deque()
        self._sum = 0.0
        self._dof_sum = 0
        self._run = 0

    def _threshold(self, dof: int) -> float:
        thr = self._thresholds.get(dof)
        if thr is None:
            thr = self._thresholds[dof] = float(chi2_isf(self.probability, dof))
        return thr

    def accepted(self, nis: float, dof: int) -> bool:
        """An accepted update with NIS ``nis`` on ``dof`` observations; True if rule 1 fires."""
        self._run = 0
        self._nis.append(nis)
        self._dof.append(dof)
        self._sum += nis
        self._dof_sum += dof
        if len(self._nis) > self.window:
            self._sum -= self._nis.popleft()
            self._dof_sum -= self._dof.popleft()
        return len(self._nis) == self.window and self._sum > self._threshold(self._dof_sum)

    def gated(self) -> bool:
        """An update rejected by the gate; True if rule 2 fires."""
        self._run += 1
        return self._run >= self.gated_run


def run_filter(obs, process, config: FilterConfig, x0, P0, z, variances, inputs=None, offsets=None,
               initiator=None, correlations=None) -> FilterRun:
    """Filter a whole measurement sequence: update at step 0, then predict + update at every step.

    The filter is the registered factory ``config.kind`` (:func:`tracking.filters.registry.get_filter`). The χ²
    gate is applied here, for every filter alike: an update whose NIS = yᵀ S⁻¹ y exceeds
    ``chi2.ppf(gate_probability, dof)`` is undone (x and P are set back to the prior) and counted. Divergence is
    tested online (:class:`DivergenceMonitor`: NIS of the accepted updates, runs of
    gated ones), besides non-PD covariances and non-finite states.

    Parameters
    ----------
    obs
        Observation function (:class:`tracking.methods.observation.ObservationFunction` or any object with its
        names: ``name``, ``n_obs``, ``angular``, ``h_and_jacobian``, ``h_batch``).
    process
        ``F``, ``Q``, ``dt`` of any state dimension nx.
    config : FilterConfig
    x0 : (nx,)
        Prior mean at step 0.
    P0 : (nx, nx)
        Prior covariance at step 0.
    z : (n, m)
        Measurements [m or rad]; NaN entries are missing (a row of NaN gives a predict-only step).
    variances : (n, m)
        σ_w² per observation, R = diag(variances); entries that are not finite and > 0 are left out too.
    inputs : (n, nx), optional
        Known additive input of the process model: the prediction to step k is F x + inputs[k] (row 0 unused).
    offsets : (n, nx), optional
        Known previous-state offsets per step for methods observing the previous instant (AoA1): with a known
        input, x_{k−1} = F⁻¹ x_k − F⁻¹ u_k (+ noise), so ``offsets[k] = F⁻¹ inputs[k]``.
    correlations : (n, m, m), optional
        Correlation matrices of the observations' errors (AoA1's α̂ and d̂_tr share one sensed displacement):
        R = diag(σ) ρ diag(σ), σ² = ``variances``; None: R = diag(variances).

    Returns
    -------
    FilterRun
    """
    z = np.asarray(z, dtype=float)
    variances = np.asarray(variances, dtype=float)
    m = obs.n_obs
    if z.ndim != 2 or z.shape[1] != m or variances.shape != z.shape:
        raise TrackingError(f"z and variances must have shape (n, {m}) for method {obs.name!r}, got {z.shape} and "
                            f"{variances.shape}")
    n = z.shape[0]
    nx = int(np.shape(process.F)[0])
    if inputs is not None:
        inputs = np.asarray(inputs, dtype=float)
        if inputs.shape != (n, nx) or not np.all(np.isfinite(inputs[1:])):
            raise TrackingError(f"inputs must be a finite array of shape ({n}, {nx}), got shape {inputs.shape}")
    if offsets is not None:
        offsets = np.asarray(offsets, dtype=float)
        if offsets.shape != (n, nx) or not np.all(np.isfinite(offsets)):
            raise TrackingError(f"offsets must be a finite array of shape ({n}, {nx}), got shape {offsets.shape}")
    if correlations is not None:
        correlations = np.asarray(correlations, dtype=float)
        if correlations.shape != (n, m, m):
            raise TrackingError(f"correlations must have shape ({n}, {m}, {m}), got {correlations.shape}")
    filt = get_filter(config.kind)(obs, process, config, x0, P0)
    # a filter with mode probabilities (the IMM) has them recorded after every step
    modes = getattr(filt, "mode_probability", None)
    mode_p = None if modes is None else np.full((n, np.size(modes)), np.nan)
    gate = gate_thresholds(config.gate_probability, m)
    R_full = np.zeros((m, m))
    usable = np.isfinite(z) & np.isfinite(variances) & (variances > 0)
    full = usable.all(axis=1)
    some = usable.any(axis=1) & ~full

    xs = np.full((n, nx), np.nan)
    Ps = np.full((n, nx, nx), np.nan)
    innov = np.full((n, m), np.nan)
    innov_var = np.full((n, m), np.nan)
    nis = np.full(n, np.nan)
    dof = np.where(full, m, usable.sum(axis=1) * some)
    updated = np.zeros(n, dtype=bool)
    gated = np.zeros(n, dtype=bool)
    not_pd = np.zeros(n, dtype=bool)
    reinit = np.zeros(n, dtype=bool)
    divergence_step, reason = -1, ""
    monitor = DivergenceMonitor(config.divergence_window, config.divergence_probability,
                                config.divergence_gated_run)
    ask = initiator is not None                         # ask the initiator at the next measured step
    forced = False
    attempt = (full | some).tolist()
    full_l = full.tolist()
    diag = slice(None, None, m + 1)
    stopped = -1
    started = False
    tentative = False                                   # the track's start is not yet confirmed by a later update
    has_si = None
    t0 = time.perf_counter()
    for k in range(n):
        try:
            if k:
                filt.predict(None if inputs is None else inputs[k])
            if attempt[k] and ask:
                new = initiator(k, filt.x, filt.P, z[k], variances[k], usable[k], forced)
                if new is not None:
                    filt.x, filt.P = new
                    reinit[k] = updated[k] = True
                    monitor.reset()
                    ask = forced = False
                    started = tentative = True
                    xs[k], Ps[k] = filt.x, filt.P
                    if mode_p is not None:
                        mode_p[k] = filt.mode_probability
                    continue
                ask = forced
            if attempt[k]:
                off = None if offsets is None else offsets[k]
                x_prior, P_prior = filt.x, filt.P
                if full_l[k]:
                    R_full.flat[diag] = variances[k]     # the filters read R within update and keep no reference
                    if correlations is not None:
                        sd = np.sqrt(variances[k])
                        R_full[:] = correlations[k] * sd[:, None] * sd[None, :]
                    if off is None:
                        filt.update(z[k], R=R_full)
                    else:
                        filt.update(z[k], R=R_full, offset=off)
                    zdim = m
                else:
                    mask = usable[k]
                    zz = z[k][mask]
                    if correlations is None:
                        Rm = np.diag(variances[k][mask])
                    else:
                        sd = np.sqrt(variances[k][mask])
                        Rm = correlations[k][np.ix_(mask, mask)] * sd[:, None] * sd[None, :]
                    filt.update(zz, R=Rm, mask=mask, offset=off)
                    zdim = zz.shape[0]
                y, S = filt.y, filt.S
                if has_si is None:
                    has_si = getattr(filt, "SI", None) is not None
                value = float(y @ (filt.SI if has_si else np.linalg.inv(S)) @ y)
                if full_l[k]:
                    innov[k] = y
                    innov_var[k] = S.ravel()[diag]
                else:
                    innov[k, mask] = y
                    innov_var[k, mask] = np.diagonal(S)
                nis[k] = value
                if value <= gate[zdim]:                 # also rejects a NaN NIS
                    updated[k] = True
                    tentative = not started
                    started = True
                    P = filt.P
                    if dpotrf(P, lower=1, clean=0)[1] != 0 and not psd_to_rounding(P):
                        not_pd[k] = True
                        filt.P = repair_covariance(P, config.eig_floor)
                        if divergence_step < 0:
                            divergence_step, reason = k, "covariance P lost positive definiteness (repaired)"
                    fired = monitor.accepted(value, zdim)
                    why = (f"NIS persistently excessive: its sum over the last {config.divergence_window} accepted "
                           f"updates exceeds the {1 - config.divergence_probability:.6g} quantile of chi2(sum dof)")
                else:
                    filt.x, filt.P = x_prior, P_prior
                    gated[k] = True
                    fired = monitor.gated()
                    ask = initiator is not None         # no accepted update: a gap
                    forced = forced or (tentative and ask)   # the start took an outlier: re-initiate at once
                    why = f"{config.divergence_gated_run} consecutive updates rejected by the chi2 gate"
                if fired:
                    if divergence_step < 0:
                        divergence_step, reason = k, why
                    monitor.reset()
                    ask = forced = initiator is not None
            elif initiator is not None:
                ask = True                              # a step without measurement: a gap
        except (ValueError, np.linalg.LinAlgError) as exc:   # scipy's inv refuses NaN / inf
            stopped = k
            reason = f"filter failed at step {k} ({type(exc).__name__}: {exc}); filtering stopped"
            break
        xs[k] = filt.x
        Ps[k] = filt.P
        if mode_p is not None:
            mode_p[k] = filt.mode_probability
    wall = time.perf_counter() - t0
    return finished_run(xs, Ps, innov, innov_var, nis, dof, updated, gated, not_pd, reinit, usable, stopped,
                        divergence_step, reason, int(getattr(filt, "cholesky_fallbacks", 0)),
                        int(getattr(filt, "eigen_clips", 0)), wall, mode_p)
