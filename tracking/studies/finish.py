"""The one finish of a run on any platform: :func:`finish_run` (prepared run, its filter, its bounds) → its result.

Consistency against the truth (NEES, errors, σ on the tracked point's axes) and every field of
:class:`tracking.studies.results.RunResult`, written once; the platform part of the prepared run
(:class:`tracking.studies.prepared.PlatformPart`) names the result class, the axes and the fields only it has.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from tracking.metrics.consistency import nees_of, state_difference
from tracking.metrics.whiteness import filter_whitened
from tracking.studies.prepared import FilteredRun, PreparedRun, RunBounds
from tracking.studies.results import RunResult

__all__ = ["finish_run", "result_fields"]


def result_fields(prep: PreparedRun, filtered: FilteredRun, bounds: RunBounds) -> dict[str, Any]:
    """Every field of the run's result (``prep.part.result_class``), keyword → value: the common ones here, the
    platform's from its part (:meth:`tracking.studies.prepared.PlatformPart.result_extras`)."""
    part, fr, faults, ss = prep.part, filtered.run, prep.faults, prep.ss
    n = prep.t.shape[0]
    axes = list(part.axes)
    reinit = fr.reinitialised if fr.reinitialised is not None else np.zeros(n, dtype=bool)
    # x − x̂ (angles wrapped) once, for the NEES and, negated, for the errors (x̂ − x: an error of exactly ±π keeps
    # the sign the state difference gives it)
    diff = state_difference(prep.X_true, fr.x, part.angular_states)
    common = dict(
        config=prep.config, seed_entropy=ss.entropy, seed_spawn_key=tuple(ss.spawn_key), t=prep.t,
        x_true=prep.X_true, x_est=fr.x, P_est=fr.P, nees=nees_of(diff, fr.P),
        nis=fr.nis, nis_dof=fr.nis_dof, axis_names=part.axis_names, error=-diff[:, axes],
        sigma=np.sqrt(fr.P[:, axes, axes]), sqrt_crlb=bounds.sqrt_crlb, sqrt_pcrlb=bounds.sqrt_pcrlb,
        pcrlb=bounds.pcrlb, z=prep.z, R=filtered.R, sigma_w2=prep.sigma_w2, bias=prep.bias,
        residual=filtered.residual, residual_var=filtered.residual_var,
        observation_names=prep.obs.observation_names, angular=np.asarray(prep.obs.angular).copy(), valid=prep.valid,
        reason=prep.reason, received_power=prep.received_power, snr=prep.member_snr[0],
        member_snr=tuple(prep.member_snr), updated=fr.updated, gated=fr.gated, n_invalid=prep.n_invalid,
        n_predict_only=int(np.count_nonzero((fr.nis_dof == 0) & ~reinit)), n_gated=fr.n_gated,
        n_not_pd=int(np.count_nonzero(fr.not_pd)), cholesky_fallbacks=fr.cholesky_fallbacks,
        eigen_clips=fr.eigen_clips, diverged=fr.diverged, divergence_step=fr.divergence_step,
        divergence_reason=fr.divergence_reason, process=prep.process, P0=prep.P0, notes=tuple(prep.notes),
        wall_time=time.perf_counter() - prep.t_start, filter_wall_time=fr.wall_time,
        measurement_wall_time=prep.measurement_wall, x0=prep.x_hat0.copy(), state_names=part.state_names,
        valid_obs=prep.valid_obs, used=filtered.used, reinitialised=reinit,
        dropped=None if faults is None else faults.dropped, outlier=None if faults is None else faults.outlier,
        mode_probability=fr.mode_probability, whitened=filter_whitened(fr), particles=fr.particles)
    extras = part.result_extras(prep, filtered, bounds)
    overlap = sorted(set(common) & set(extras))
    if overlap:
        raise TypeError(f"the platform part sets result fields the common finish sets: {overlap}")
    return {**common, **extras}


def finish_run(prep: PreparedRun, filtered: FilteredRun, bounds: RunBounds) -> RunResult:
    """A filtered run with its bounds → its result (``prep.part.result_class``; module docstring)."""
    return prep.part.result_class(**result_fields(prep, filtered, bounds))
