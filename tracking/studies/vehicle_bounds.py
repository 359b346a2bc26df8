"""The bounds of prepared vehicle runs (:mod:`tracking.studies.vehicle_run`, module docstring step 5): the snapshot
√CRLB of (x11, y11) at each step from the same step's σ_w² (000 eq. 15-17, :mod:`tracking.studies.snapshot`) and the
PCRLB with J_z on the truth (:mod:`tracking.metrics.pcrlb`), as :class:`tracking.studies.prepared.RunBounds`.

They depend only on the truth, σ_w² and the masks (:func:`bounds_key`): the runs of a chunk with equal keys (a
scenario-truth study without injected dropouts: every run) share one computation, and the PCRLB recursions of the
distinct ones run together (:func:`tracking.metrics.pcrlb.pcrlb_batched`, :func:`shared_bounds`). ``--method best``
reports the bound of the member each step used (:func:`vehicle_bounds`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tracking.methods.delayed_observation import DelayedObservation
from tracking.methods.vehicle import TX1_NOW
from tracking.metrics.pcrlb import pcrlb, pcrlb_batched, pcrlb_covariance
from tracking.models.vehicle import IX, IY
from tracking.studies.prepared import PreparedRun, RunBounds
from tracking.studies.snapshot import snapshot_bound, true_measurement_information
from tracking.studies.vehicle_setup import pcrlb_on_truth

__all__ = ["bounds_key", "run_bounds", "shared_bounds", "vehicle_bounds"]


def bounds_key(prep: PreparedRun) -> bytes:
    """What :func:`run_bounds` depends on: runs with equal keys have equal bounds (a scenario-truth study without
    injected dropouts: every run)."""
    return b"|".join(np.ascontiguousarray(a).tobytes() for a in
                     (prep.X_true, prep.sigma_w2, np.isfinite(prep.z), prep.valid_obs, prep.P0, prep.process.F,
                      prep.process.Q)) + repr(prep.config.compute_pcrlb).encode()


def run_bounds(prep: PreparedRun) -> RunBounds:
    """The bounds of one run (module docstring). A scenario truth takes them from its set-up (the same computation
    on the same truth and σ_w²), the PCRLB only where the run measured wherever σ_w² is finite (no injected
    dropout)."""
    config, sm, n = prep.config, prep.part.setup.measurement, prep.t.shape[0]
    if config.truth != "scenario":
        crlb_xy, Jz = snapshot_and_information(prep)
        return bounds_from(prep, crlb_xy, None if Jz is None else posterior_bound(prep, Jz))
    crlb_xy = sm.sqrt_crlb_xy.copy()
    if not config.compute_pcrlb:
        return RunBounds(crlb_xy, None, np.full((n, 2), np.nan))
    if sm.pcrlb is not None and bool(np.all(np.isfinite(prep.z) | ~np.isfinite(prep.sigma_w2))):
        return RunBounds(crlb_xy, sm.pcrlb.copy(), sm.sqrt_pcrlb_xy.copy())
    pc, sp = pcrlb_on_truth(prep.obs, prep.X_true, np.where(np.isfinite(prep.z), prep.sigma_w2, np.nan),
                            prep.valid_obs, prep.process, prep.P0, prep.part.setup.delayed, prep.correlations)
    return RunBounds(crlb_xy, pc, sp)


def snapshot_and_information(prep: PreparedRun):
    """The run's snapshot √CRLB of (x11, y11) (n, 2) and J_z (n, nx, nx) on the truth (None without PCRLB)."""
    obs, X_true, z, R, valid_obs = prep.obs, prep.X_true, prep.z, prep.sigma_w2, prep.valid_obs
    setup = prep.part.setup
    members = [(spec.snapshot_names, model, spec.truth(X_true, obs.D, obs.dt, setup.lag), R[:, sl])
               for spec, model, sl in zip(obs.specs, obs.models, obs.slices)]
    crlb_xy = snapshot_bound(members, valid_obs.any(axis=1)).sqrt_diag(TX1_NOW)
    if not prep.config.compute_pcrlb:
        return crlb_xy, None
    R_meas = np.where(np.isfinite(z), R, np.nan)
    if setup.delayed is None:
        return crlb_xy, true_measurement_information(obs, X_true, R_meas, valid_obs.any(axis=1))
    return crlb_xy, DelayedObservation(obs, setup.delayed).measurement_information(
        setup.delayed.true_states(X_true), R_meas, valid_obs.any(axis=1), prep.correlations)


def posterior_bound(prep: PreparedRun, Jz) -> np.ndarray:
    """The run's PCRLB (n, nx, nx) from J_z of :func:`snapshot_and_information` (the delayed-state model's in
    covariance form, current block, for AoA1)."""
    delayed = prep.part.setup.delayed
    if delayed is None:
        return pcrlb(prep.process.F, prep.process.Q, prep.P0, Jz).bound
    nx = prep.P0.shape[0]
    return pcrlb_covariance(delayed.F, delayed.Q, delayed.prior(prep.X_true[0], prep.P0)[1], Jz)[:, :nx, :nx]


def bounds_from(prep: PreparedRun, crlb_xy, pc) -> RunBounds:
    """The run's bounds from its snapshot bound and its PCRLB ((n, nx, nx), or None)."""
    if pc is None:
        return RunBounds(crlb_xy, None, np.full((prep.t.shape[0], 2), np.nan))
    return RunBounds(crlb_xy, pc, np.sqrt(np.diagonal(pc, axis1=1, axis2=2)[:, [IX, IY]]))


def shared_bounds(preps: Sequence[PreparedRun]) -> dict[bytes, RunBounds]:
    """:func:`bounds_key` → :func:`run_bounds` for the distinct keys among ``preps``: the snapshot bound and J_z per
    distinct run, the PCRLB recursions of all of them together (:func:`tracking.metrics.pcrlb.pcrlb_batched`)."""
    reps: dict = {}
    for p in preps:
        reps.setdefault(bounds_key(p), p)
    if preps[0].part.setup.delayed is not None:       # AoA1's delayed-state bound: in covariance form, per run
        return {key: run_bounds(p) for key, p in reps.items()}
    parts = {key: snapshot_and_information(p) for key, p in reps.items()}
    keys = list(reps)
    if not preps[0].config.compute_pcrlb:
        return {key: bounds_from(reps[key], parts[key][0], None) for key in keys}
    process = preps[0].process
    posts = pcrlb_batched(process.F, process.Q, np.stack([reps[key].P0 for key in keys]),
                          np.stack([parts[key][1] for key in keys]))
    return {key: bounds_from(reps[key], parts[key][0], post.bound) for key, post in zip(keys, posts)}


def vehicle_bounds(preps: Sequence[PreparedRun], single: bool = False) -> list[RunBounds]:
    """Each run's bounds (module docstring): shared among runs of equal :func:`bounds_key`; a single run
    (``single``) computes its own. With a per-step member choice the snapshot bound is the chosen member's."""
    if single and len(preps) == 1:
        out = [run_bounds(preps[0])]
    else:
        memo = shared_bounds(preps)
        out = [memo[bounds_key(p)].copy() for p in preps]
    return [b if p.part.selection is None else
            RunBounds(p.part.selection.chosen_sqrt_crlb_xy, b.pcrlb, b.sqrt_pcrlb, b.extras)
            for p, b in zip(preps, out)]
