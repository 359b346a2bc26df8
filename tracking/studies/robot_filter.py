"""The robot's filter with R at its own predicted state: R_k = diag σ_n²(f_n(x̂_k⁻)) as a fixed point over whole
runs of a registered filter (:mod:`tracking.studies.robot_run`, "How the filter and the bound treat the
state-dependent variance")."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tracking.filters.loop import run_filter, run_filters
from tracking.filters.protocol import FilterRun
from tracking.methods.rss import SimoObservation
from tracking.models.robot import RobotProcessModel

R_RTOL = 1e-9
"""Relative tolerance of the predicted-state R fixed point."""

MAX_R_PASSES = 4


@dataclass(frozen=True)
class PredictedNoiseRun:
    """:func:`filter_with_predicted_noise` output: the filter run, the R it used (NaN where a photodiode was not
    used), the (n, N) mask of photodiodes used, and the fixed-point record."""

    run: FilterRun
    R: np.ndarray
    used: np.ndarray
    passes: int
    mismatch: float
    converged: bool


def predicted_states(process: RobotProcessModel, x_post: np.ndarray, x0: np.ndarray, inputs) -> np.ndarray:
    """x̂_k⁻ = F x̂_{k−1} (+ u_k), x̂_0⁻ = x0 (physical states, (n, nx))."""
    prior = np.empty_like(x_post)
    prior[0] = x0
    prior[1:] = x_post[:-1] @ process.F.T
    if inputs is not None:
        prior[1:] += inputs[1:]
    return prior


def next_noise(obs: SimoObservation, process: RobotProcessModel, fr: FilterRun, x0, inputs, R, used, observed):
    """One step of the fixed point for one run: (R (n, N) = σ_n²(f_n(x̂_k⁻)) at the priors of the pass ``fr``, the
    photodiodes to use (observed and seen from the prior), max |R_new − R| / R_new over those used in both).
    Steps whose prior is not finite keep ``R`` and ``used``."""
    prior = predicted_states(process, fr.x, x0, inputs)
    good = np.all(np.isfinite(prior), axis=1)
    R_new = R.copy()
    used_new = used.copy()
    if np.any(good):
        f_prior, _, vis_prior = obs.terms(obs.position(prior[good]))
        R_new[good] = obs.noise.variance(f_prior)
        used_new[good] = observed[good] & vis_prior
    R_new = np.where(used_new, R_new, np.nan)
    both = used_new & used
    mismatch = float(np.max(np.abs(R_new[both] - R[both]) / R_new[both])) if np.any(both) else 0.0
    return R_new, used_new, mismatch


def filter_with_predicted_noise(obs: SimoObservation, process: RobotProcessModel, fconfig, x0, P0, z,
                                inputs=None, rtol: float = R_RTOL, max_passes: int = MAX_R_PASSES,
                                r_scale: float = 1.0, seed=None) -> PredictedNoiseRun:
    """A registered filter (:func:`tracking.filters.loop.run_filter`) with R_k = diag σ_n²(f_n(x̂_k⁻)) at the
    filter's own priors.

    Fixed point (module docstring): pass 1 with the signal-independent σ_T² part, then R from the previous pass's
    priors, until max |R_new − R_used| / R_new <= ``rtol`` and the set of photodiodes used is unchanged (or
    ``max_passes``; ``converged`` says which). A photodiode is used at step k if it was observed (in its FOV at the
    truth) *and* the LED is in its FOV at the prior x̂_k⁻: across a FOV edge f_n jumps between 0 and > 0.3 µW
    (≈ 500 σ_n), which no linearised update can absorb, so the filter leaves out a photodiode that it predicts
    not to see (prior information only).

    Parameters
    ----------
    obs : SimoObservation
    process : RobotProcessModel
    fconfig : tracking.filters.protocol.FilterConfig
    x0, P0 : (nx,), (nx, nx)
        Prior at step 0 (physical state).
    z : (n, N) [W]
        RSS, NaN where a photodiode gives no observation.
    inputs : (n, nx), optional
        Known input u_k of the process (row 0 unused).
    r_scale : float
        The filter's R is ``r_scale`` × σ_n² (a mistuned filter; the fixed point is on σ_n²).
    seed : int or numpy.random.SeedSequence, optional
        The run's filter seed (a filter with its own generator: ``pf``); every pass starts from it.
    """
    z = np.asarray(z, dtype=float)
    observed = np.isfinite(z)
    used = observed.copy()
    x0 = np.asarray(x0, dtype=float)
    R = np.where(used, obs.noise.constant_variance(), np.nan)
    mismatch, passes, converged = math.inf, 0, False
    for passes in range(1, int(max_passes) + 1):
        R_filter = R * r_scale if r_scale != 1.0 else R
        fr = run_filter(obs, process, fconfig, x0, P0, np.where(used, z, np.nan), R_filter, inputs, seed=seed)
        R_new, used_new, mismatch = next_noise(obs, process, fr, x0, inputs, R, used, observed)
        if mismatch <= rtol and np.array_equal(used_new, used):
            converged = True
            break
        if passes < max_passes:
            R, used = R_new, used_new
    return PredictedNoiseRun(run=fr, R=R, used=used, passes=passes, mismatch=mismatch, converged=converged)


def filter_with_predicted_noise_batched(obs: SimoObservation, process: RobotProcessModel, fconfig, x0, P0, z,
                                        inputs=None, rtol: float = R_RTOL, max_passes: int = MAX_R_PASSES,
                                        r_scale: float = 1.0, seeds=None) -> list[PredictedNoiseRun]:
    """:func:`filter_with_predicted_noise` for B runs at once: each pass filters the runs whose fixed point has not
    converged together (:func:`tracking.filters.loop.run_filters`), and each run follows its own
    sequence of passes, the one of the per-run function.

    Parameters
    ----------
    x0 : (B, nx)
    P0 : (B, nx, nx)
    z : (B, n, N) [W]
    inputs : (B, n, nx), optional
    seeds : sequence of B seeds, optional
        The runs' filter seeds (:func:`filter_with_predicted_noise`'s ``seed``).
    """
    z = np.asarray(z, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    P0 = np.asarray(P0, dtype=float)
    B = z.shape[0]
    observed = np.isfinite(z)
    used = observed.copy()
    R = np.where(used, obs.noise.constant_variance(), np.nan)
    mismatch = np.full(B, math.inf)
    passes = np.zeros(B, dtype=int)
    converged = np.zeros(B, dtype=bool)
    runs: list = [None] * B
    R_used, used_out = R.copy(), used.copy()
    todo = np.arange(B)
    for p in range(1, int(max_passes) + 1):
        R_filter = R[todo] * r_scale if r_scale != 1.0 else R[todo]
        frs = run_filters(obs, process, fconfig, x0[todo], P0[todo], np.where(used[todo], z[todo], np.nan),
                        R_filter, None if inputs is None else inputs[todo],
                        seeds=None if seeds is None else [seeds[b] for b in todo.tolist()])
        keep = []
        for b, fr in zip(todo.tolist(), frs):
            runs[b], passes[b] = fr, p
            R_used[b], used_out[b] = R[b], used[b]
            R_new, used_new, mismatch[b] = next_noise(obs, process, fr, x0[b], None if inputs is None else inputs[b],
                                                      R[b], used[b], observed[b])
            if mismatch[b] <= rtol and np.array_equal(used_new, used[b]):
                converged[b] = True
                continue
            if p < max_passes:
                R[b], used[b] = R_new, used_new
                keep.append(b)
        todo = np.array(keep, dtype=int)
        if not todo.size:
            break
    return [PredictedNoiseRun(run=runs[b], R=R_used[b], used=used_out[b], passes=int(passes[b]),
                              mismatch=float(mismatch[b]), converged=bool(converged[b])) for b in range(B)]
